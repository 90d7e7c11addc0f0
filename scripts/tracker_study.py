#!/usr/bin/env python3
"""The gains study of the replay's `qp` tracker (scripts/tracker_qp.py): which tracking
frequency and wrench weight make the defaults of scripts/replay_mujoco.py.

    PY=$(scripts/setup_venv.sh | tail -n1)
    $PY scripts/tracker_study.py RUN_DIR... --ctbench target/release/ctbench
        [--kp-hz 5,10,20] [--w-force 1e-3,1e-2,1e-1] [--contact-hz 10] [--json FILE]

Every plan of every run is replayed in mode `qp` (the replay's default MuJoCo settings and
hold) for each grid point (tracking frequency x wrench weight x contact-task frequency),
nominal and with friction and masses x0.9 and x1.1, the other gains at their defaults. Per
grid point and plan the table gives the worst value over the five variants of each goal of
replay_mujoco.py (slip, lift, output error at the knots, hold error), the variants that fell
and the QP failures; `pass` says whether the plan meets every goal with the QP (the PD mode's
share of the goals does not depend on these gains). The winner passes the most plans, then has
the smallest sum over plans of the worst goal ratio (value over limit). The model of each
variant is built once; a grid point only changes the replay's `Settings.qp`.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
import time

import replay_mujoco as rp
from tracker_qp import QPGains

GOAL_KEYS = tuple(rp.GOALS)


def variant_models(spec, ctbench, settings):
    """(name, ReplayModel) of the nominal model and each robustness variant."""
    variants = [("nominal", settings)] + [(name, dataclasses.replace(settings, **{key: val}))
                                          for name, (key, val) in rp.PERTURBATIONS.items()]
    return [(name, rp.ReplayModel(spec, ctbench, vs, spec.plans[0].q[0])) for name, vs in variants]


def worst(results):
    """The worst value of each goal (and falls, QP failures) over a plan's variants."""
    row = {key: max(r[key] for r in results) for key in GOAL_KEYS}
    row["fell"] = sum(r["fell"] for r in results)
    row["qp_failures"] = sum(r["qp_failures"] for r in results)
    row["ratio"] = max(row[key] / limit for key, limit in rp.GOALS.items())
    row["pass"] = row["fell"] == 0 and row["ratio"] <= 1.0
    return row


def study(runs, ctbench, grid):
    """Rows {kp_hz, w_force, plan, worst values..., seconds} of every grid point and plan."""
    base = rp.Settings()
    models = [(label, spec, variant_models(spec, ctbench, base)) for label, spec in runs]
    rows = []
    for kp_hz, w_force, contact_hz in grid:
        gains = dataclasses.replace(base.qp, kp_hz=kp_hz, w_force=w_force, contact_hz=contact_hz)
        for label, spec, variants in models:
            for plan in spec.plans:
                t0 = time.time()
                results = []
                for _, rm in variants:
                    rm.settings = dataclasses.replace(rm.settings, qp=gains)  # gains only: the model stays
                    results.append(rp.replay(rm, plan, "qp")[0])
                rows.append({"kp_hz": kp_hz, "w_force": w_force, "contact_hz": contact_hz,
                             "plan": f"{label}/{plan.name}", **worst(results), "seconds": time.time() - t0})
                print_row(rows[-1])
    return rows


def print_row(r):
    print(f"| {r['kp_hz']:g} | {r['w_force']:g} | {r['contact_hz']:g} | {r['plan']} | {r['slip_m'] * 1e3:.3g} "
          f"| {r['lift_m'] * 1e3:.3g} | {r['output_error_m'] * 1e3:.3g} | {r['hold_error_m'] * 1e3:.3g} "
          f"| {r['fell']:g} | {r['qp_failures']:g} "
          f"| {'yes' if r['pass'] else 'no'} | {r['seconds']:.1f} |", flush=True)


def winner(rows):
    """The grid point that passes the most plans, then the smallest summed worst ratio."""
    points = {}
    for r in rows:
        p = points.setdefault((r["kp_hz"], r["w_force"], r["contact_hz"]), [0, 0.0])
        p[0] += r["pass"]
        p[1] += r["ratio"]
    return min(points.items(), key=lambda kv: (-kv[1][0], kv[1][1]))


def floats(text):
    return [float(x) for x in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dirs", nargs="+")
    ap.add_argument("--ctbench", required=True)
    ap.add_argument("--kp-hz", type=floats, default=[5.0, 10.0, 20.0])
    ap.add_argument("--w-force", type=floats, default=[1e-3, 1e-2, 1e-1])
    ap.add_argument("--contact-hz", type=floats, default=[QPGains().contact_hz])
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    runs = [(rp.load_yaml(f"{d}/resolved.yaml")["experiment"], rp.load_run(d)) for d in args.run_dirs]
    print(f"defaults besides the grid: {QPGains()}")
    print("| Kp Hz | w_f | contact Hz | plan | slip mm | lift mm | out err mm | hold err mm | fell | QP fail | pass "
          "| s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = study(runs, args.ctbench, list(itertools.product(args.kp_hz, args.w_force, args.contact_hz)))
    (kp_hz, w_force, contact_hz), (passed, ratio) = winner(rows)
    print(f"winner: Kp {kp_hz:g} Hz, w_f {w_force:g}, contact {contact_hz:g} Hz ({passed} plan(s) pass, summed worst "
          f"ratio {ratio:.3g})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
