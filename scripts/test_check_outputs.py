#!/usr/bin/env python3
"""Tests of scripts/check_outputs.py's checks of the peers stage (issue 26).

A peer's row, on synthetic counters in the peers stage's names:

- a Crocoddyl-family row that stopped (not converged, not verified) with all its counters
  passes; the same with `converged = 1` fails; without `obstacle_max` it fails, naming it;
  above its iteration cap it fails, naming the cap;
- a CasADi row that did not converge fails;
- a staged Crocoddyl row (issue 26: its chain goes on past an unconverged segment) with 4 of
  12 segments converged and 221 iterations under a cap of 20 per segment passes; the same
  counted as solver-converged fails, naming the counts; without its segment counts it fails;
  past 20 iterations per segment it fails, naming the cap.

A peer's staged plan, on small synthetic tables in the schema of `peers_trajectory.parquet`:

- a chain of three segments, each starting at its previous one's last state, with ctbench's
  three segments, passes;
- the same chain with one hand-over velocity moved by 1e-6 fails, naming the segment;
- a chain with a segment fewer than ctbench's fails, naming the counts.
Exit status 1 on any failure.
"""

import os
import sys

import pandas as pd

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from check_outputs import YARDSTICK, check_peer_row, check_staged_handover  # noqa: E402
from test_check_trajectory import FAILURES, expect  # noqa: E402  (the tests' shared helper)


def chain(plan: str, segments: int) -> pd.DataFrame:
    """`segments` segments of 3 knots along q = t, qd = 1: each starts where the last ended."""
    rows = []
    for s in range(segments):
        for k in range(3):
            t = 0.02 * s + 0.01 * k
            rows.append({"plan": plan, "segment": s, "knot": k, "t": t, "q.j": t, "qd.j": 1.0})
    return pd.DataFrame(rows)


def failures_of(peer: pd.DataFrame, ours: pd.DataFrame) -> list:
    out = []
    check_staged_handover("peers_trajectory.parquet", peer, ours, out)
    return out


def stopped_row(solver: str, plan: str) -> dict:
    """The counters of a row that returned a trajectory, stopped at 10 iterations unverified."""
    c = {"converged": 0.0, "solver_converged": 0.0, "verified": 0.0, "iterations": 10.0,
         "check_max": 1.4e-5, "obstacle_max": 0.0}
    c.update({f"yardstick_{k}": 1.0 for k in YARDSTICK})
    return {f"{solver}_{plan}_{k}": v for k, v in c.items()}


def row_failures(c: dict, solver: str, cap=None, plan="segment") -> list:
    out = []
    check_peer_row("run", c, solver, plan, out, cap)
    return out


def test_staged_rows() -> None:
    row = dict(stopped_row("crocoddyl", "staged"), crocoddyl_staged_iterations=221.0,
               crocoddyl_staged_segments=12.0, crocoddyl_staged_converged_segments=4.0)
    found = row_failures(row, "crocoddyl", 20, "staged")
    expect(found == [], f"a continued chain with 4 of 12 segments converged, within its cap, passes: {found}")
    claimed = dict(row, crocoddyl_staged_solver_converged=1.0)
    found = row_failures(claimed, "crocoddyl", 20, "staged")
    expect(any("counts as converged with 4 of 12 segments converged" in f for f in found),
           f"a chain with unconverged segments counted as converged fails: {found}")
    bare = {k: v for k, v in row.items() if not k.endswith("_segments")}
    found = row_failures(bare, "crocoddyl", 20, "staged")
    expect(any("lacks its segment counts" in f for f in found), f"a staged row without its counts fails: {found}")
    found = row_failures(dict(row, crocoddyl_staged_iterations=241.0), "crocoddyl", 20, "staged")
    expect(len(found) == 1 and "above its cap 20 per segment (12 segments)" in found[0],
           f"a chain past its cap per segment fails: {found}")


def test_peer_rows() -> None:
    row = stopped_row("csqp", "segment")
    expect(row_failures(row, "csqp", 10) == [], "a stopped CSQP row with every counter passes")
    claimed = dict(row, csqp_segment_converged=1.0)
    found = row_failures(claimed, "csqp")
    expect(len(found) == 1 and "converged is not solver_converged and verified" in found[0],
           f"a stopped row counted as converged fails: {found}")
    blind = {k: v for k, v in row.items() if k != "csqp_segment_obstacle_max"}
    found = row_failures(blind, "csqp")
    expect(len(found) == 1 and "lacks obstacle_max" in found[0], f"a row without the obstacle depth fails: {found}")
    found = row_failures(row, "csqp", 5)
    expect(len(found) == 1 and "above its cap 5" in found[0], f"a row past its iteration cap fails: {found}")
    casadi = stopped_row("casadi", "segment")
    found = row_failures(casadi, "casadi")
    expect(any("did not converge and verify" in f for f in found), f"an unconverged CasADi row fails: {found}")


def main() -> int:
    test_peer_rows()
    test_staged_rows()
    ours = chain("staged", 3)
    peer = chain("casadi/staged", 3)
    expect(failures_of(peer, ours) == [], "a continuous chain with ctbench's segments passes")
    jumped = peer.copy()
    first = jumped[(jumped["segment"] == 2) & (jumped["knot"] == 0)].index[0]
    jumped.loc[first, "qd.j"] += 1e-6
    found = failures_of(jumped, ours)
    expect(len(found) == 1 and "segment 2 does not start where segment 1 ends" in found[0],
           f"a 1e-6 hand-over jump fails, naming the segment: {found}")
    short = chain("casadi/staged", 2)
    found = failures_of(short, ours)
    expect(len(found) == 1 and "has 2 segments, ctbench's staged plan 3" in found[0],
           f"a missing segment fails, naming the counts: {found}")
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
