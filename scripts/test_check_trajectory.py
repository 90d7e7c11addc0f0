#!/usr/bin/env python3
"""Tests of scripts/check_trajectory_pinocchio.py.

Usage: test_check_trajectory.py RUN_DIR... [--ctbench target/release/ctbench]
(run directories of the nlp stage, e.g. the CI suite's draco_segment_ci and valkyrie_segment_ci)

- the cones written there against Caron, Pham and Nakamura's construction: the wrench of
  random forces inside the friction pyramids at the four corners of the sole lies inside the
  rectangle cone (all rows <= 0), and a corner force outside its pyramid, or a force applied
  beyond the sole's edge, gives a positive row; the same for the planar cone and its two ends;
- the support polygon's hull and signed margin on the unit square;
- every given run passes;
- a copy of each run with one knot's q shifted by 1e-4 (the first joint, at the middle knot)
  fails, on phi (the soles move) and on the position defect;
- Pinocchio's joint limits equal the Rust model's (`ctbench inspect --json`), and a copy with
  one torque at 1.01 x its effort limit fails, on the limits;
- a copy with one wrench pushed out of its friction cone (f_x += 2 mu |f_z| at the middle knot)
  fails, on the cone and on the dynamics.
Exit status 1 on any failure.
"""

import argparse
import json
import math
import os
import pathlib
import shutil
import sys
import tempfile

import numpy as np
import pandas as pd

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import check_trajectory_pinocchio as ctp  # noqa: E402

FAILURES = []


def expect(cond, msg):
    print(("ok   " if cond else "FAIL ") + msg)
    if not cond:
        FAILURES.append(msg)


def wrench_of(points, forces):
    f = sum(forces)
    tau = sum(np.cross(p, g) for p, g in zip(points, forces))
    return np.concatenate([f, tau])


def test_cones():
    rng = np.random.default_rng(0)
    mu, x, y = 0.7, 0.135, 0.08
    corners = [np.array([sx * x, sy * y, 0.0]) for sx in (1, -1) for sy in (1, -1)]
    worst = -np.inf
    for _ in range(2000):
        forces = []
        for _ in corners:
            fz = rng.uniform(0.0, 100.0)
            forces.append(np.array([rng.uniform(-1, 1) * mu * fz, rng.uniform(-1, 1) * mu * fz, fz]))
        worst = max(worst, ctp.cone_rows("rectangle", mu, x, y, wrench_of(corners, forces)).max())
    expect(worst <= 1e-9, f"rectangle cone: corner forces inside their pyramids give rows <= 0 (max {worst:.2e})")
    # The pyramids' edges span the cone: an edge force at one corner lies on its boundary.
    edge = ctp.cone_rows("rectangle", mu, x, y, wrench_of(corners[:1], [np.array([mu, mu, 1.0])])).max()
    expect(abs(edge) <= 1e-12, f"rectangle cone: a pyramid edge at a corner is on the boundary ({edge:.1e})")
    out = ctp.cone_rows("rectangle", mu, x, y, wrench_of(corners[:1], [np.array([1.1 * mu, 0, 1.0])])).max()
    expect(out > 0, f"rectangle cone: a corner force outside its pyramid is outside ({out:.3f})")
    beyond = ctp.cone_rows("rectangle", mu, x, y,
                           wrench_of([np.array([1.05 * x, 0, 0])], [np.array([0, 0, 1.0])])).max()
    expect(beyond > 0, f"rectangle cone: a normal force beyond the toe is outside ({beyond:.4f})")
    # Planar (eq. 37): F = [f_x, f_z, tau_y], tau_y = z f_x - x f_z about the sole centre.
    d = 0.1
    inside = ctp.cone_rows("planar", 0.4, d, 0.0, np.array([0.3, 1.0, -0.09])).max()
    toe = ctp.cone_rows("planar", 0.4, d, 0.0, np.array([0.0, 1.0, -1.05 * d])).max()
    slip = ctp.cone_rows("planar", 0.4, d, 0.0, np.array([0.41, 1.0, 0.0])).max()
    expect(inside < 0 < toe and slip > 0, f"planar cone: inside {inside:.3f}, beyond the toe {toe:.3f}, slipping {slip:.3f}")


def test_support_polygon():
    hull = ctp.convex_hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [1, 0]], float))
    expect(len(hull) == 4, f"convex hull of a square and an inner point: {len(hull)} vertices")
    margins = [ctp.polygon_margin(hull, np.array(p, float)) for p in ((0.5, 0.5), (0.9, 0.5), (1.5, 0.5), (2, 2))]
    expect(np.allclose(margins, [0.5, 0.1, -0.5, -np.sqrt(2)], atol=1e-15),
           f"signed margins in the unit square: {np.round(margins, 6).tolist()}")


def run_check(ctbench, run_dir, tmp):
    report = pathlib.Path(tmp) / "report.json"
    code = ctp.main([str(run_dir), "--ctbench", ctbench, "--json", str(report)])
    return code, json.loads(report.read_text())["plans"]


def perturbed(run_dir, tmp, name, change):
    dst = pathlib.Path(tmp) / name
    shutil.copytree(run_dir, dst)
    table = pd.read_parquet(dst / "trajectory.parquet")
    change(table)
    table.to_parquet(dst / "trajectory.parquet", index=False)
    return dst


def test_run(ctbench, run_dir):
    run_dir = pathlib.Path(run_dir)
    with tempfile.TemporaryDirectory() as tmp:
        code, plans = run_check(ctbench, run_dir, tmp)
        expect(code == 0 and all(p["ok"] for p in plans), f"{run_dir}: passes")
        _, contacts, _, table = ctp.load_run(run_dir)
        first = table[table["plan"] == table["plan"].iloc[0]]
        k = int(first.index[len(first) // 2])
        qcol = next(c for c in table.columns if c.startswith("q."))

        def shift_q(t):
            t.loc[k, qcol] += 1e-4

        code, plans = run_check(ctbench, perturbed(run_dir, tmp, "q", shift_q), tmp)
        p = plans[0]
        expect(code == 1 and not p["checks"]["phi"] and not p["checks"]["defect"],
               f"{run_dir}: {qcol} + 1e-4 at row {k} fails (phi {p['phi']:.1e}, defect {p['position_defect']:.1e})")

        resolved = ctp.read_resolved(run_dir)
        rm = ctp.RobotModel(ctbench, resolved, contacts)
        # Pinocchio's URDF limits against the Rust model's (`inspect --json`): two URDF readers.
        def rust_limits(j):
            inf = lambda v, sign: sign * math.inf if v is None else v  # noqa: E731
            return (inf(j["lower"], -1), inf(j["upper"], 1), inf(j["velocity"], 1), j["effort"])

        same = all((lo, hi, vel) + ((eff,) if j["actuated"] else ()) == rust_limits(j)[:3 + j["actuated"]]
                   for j, (lo, hi, vel, eff) in zip(rm.joints, rm.limits()) if j["name"] not in rm.base_joints)
        expect(same, f"{run_dir}: Pinocchio's joint limits equal ctbench inspect's")
        a = rm.names[rm.actuated[0]]
        effort = rm.limits()[rm.actuated[0]][3]

        def over_effort(t):
            t.loc[k, f"u.{a}"] = 1.01 * effort

        code, plans = run_check(ctbench, perturbed(run_dir, tmp, "u", over_effort), tmp)
        p = plans[0]
        expect(code == 1 and not p["checks"]["limits"] and p["worst"]["limit"]["where"] == f"u.{a}",
               f"{run_dir}: u.{a} = 1.01 x its effort limit at row {k} fails (excess {p['limit_excess']:.3g})")

        mu = contacts[0]["friction"]
        fz = "f.1" if contacts[0]["cone"] == "planar" else "f.2"

        def push_f(t):
            t.loc[k, "f.0"] += 2 * mu * abs(t.loc[k, fz])

        code, plans = run_check(ctbench, perturbed(run_dir, tmp, "f", push_f), tmp)
        p = plans[0]
        expect(code == 1 and not p["checks"]["cone"] and not p["checks"]["dynamics"],
               f"{run_dir}: f.0 pushed out of the friction cone at row {k} fails "
               f"(cone {p['cone']:.3g} N, dynamics {p['dynamics_rel']:.1e})")

        # The yardstick (issue 26): ctbench's counter moved by 1e-6 relative is caught, and
        # only by the yardstick check.
        plan = table["plan"].iloc[0]
        dst = pathlib.Path(tmp) / "yardstick"
        shutil.copytree(run_dir, dst)
        record = json.loads((dst / "record.json").read_text())
        nlp = next(s for s in record["stages"] if s["stage"] == "nlp")
        nlp["counters"][f"{plan}_yardstick_effort"] *= 1 + 1e-6
        (dst / "record.json").write_text(json.dumps(record))
        code, plans = run_check(ctbench, dst, tmp)
        p = plans[0]
        failed = [name for name, ok in p["checks"].items() if not ok]
        expect(code == 1 and failed == ["yardstick"],
               f"{run_dir}: the record's effort x (1 + 1e-6) fails the yardstick alone "
               f"(failed {failed}, difference {p['yardstick_difference']:.1e})")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dirs", nargs="+")
    p.add_argument("--ctbench", default=os.path.join(ctp.REPO, "target", "release", "ctbench"))
    args = p.parse_args()
    test_cones()
    test_support_polygon()
    for run_dir in args.run_dirs:
        test_run(args.ctbench, run_dir)
    print(f"{len(FAILURES)} failure(s)")
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
