#!/usr/bin/env python3
"""Tests of scripts/check_outputs.py's check of a peer's staged plan (issue 26), on small
synthetic tables in the schema of `peers_trajectory.parquet`:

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
from check_outputs import check_staged_handover  # noqa: E402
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


def main() -> int:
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
