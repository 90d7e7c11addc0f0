#!/usr/bin/env python3
"""Times our dynamics kernels and Pinocchio's on the same robots in one run, and reports ratios.

Runs Pinocchio's C++ kernels (scripts/pinocchio_bench), then our criterion benchmarks
(robots/benches/dynamics.rs), then Pinocchio again, so that a drift of the machine's speed
during the run shows up. The ratio is ours / Pinocchio (below 1: we are faster), with
Pinocchio's time taken as the mean of its two passes. Goals: RNEA and CRBA on Valkyrie within
1.5x of Pinocchio (the foundation issue), and the analytic RNEA derivatives
(`robots::analytic::rnea_derivatives` against `computeRNEADerivatives`) within 1.5x (issue 12).

Usage: python scripts/bench_vs_pinocchio.py [--measurement-time S] [--json FILE]
"""
import argparse
import json
import os
import pathlib
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parent.parent
KERNELS = ("rnea", "crba", "frame_jacobian", "rnea_derivatives")
ROBOTS = ("draco_one_leg", "valkyrie")


def pinocchio_pass():
    env = dict(os.environ, PINOCCHIO_BENCH_BUILDS="headers")
    out = subprocess.run([str(REPO / "scripts/pinocchio_bench/build_and_run.sh")], env=env,
                         check=True, capture_output=True, text=True).stdout
    times = {}
    for line in out.splitlines():
        line = line.strip()
        if not line.startswith("{"):
            continue
        row = json.loads(line)
        robot = row["robot"]
        robot = "draco_one_leg" if robot.startswith("draco") else robot
        times[(robot, row["kernel"])] = row["ns_per_call"]
    return times


def ours(measurement_time):
    subprocess.run(["cargo", "bench", "-p", "robots", "--bench", "dynamics", "--",
                    "--warm-up-time", "1", "--measurement-time", str(measurement_time),
                    "rnea|crba|frame_jacobian|rnea_derivatives"], cwd=REPO, check=True,
                   stdout=subprocess.DEVNULL)
    times = {}
    for robot in ROBOTS:
        for kernel in KERNELS:
            est = REPO / "target/criterion" / robot / kernel / "new/estimates.json"
            times[(robot, kernel)] = json.loads(est.read_text())["mean"]["point_estimate"]
    return times


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--measurement-time", type=float, default=3.0)
    p.add_argument("--json", type=pathlib.Path)
    args = p.parse_args()
    before = pinocchio_pass()
    rust = ours(args.measurement_time)
    after = pinocchio_pass()
    rows = []
    print(f"{'robot':<15} {'kernel':<16} {'ours ns':>10} {'pinocchio ns':>13} {'drift':>7} {'ratio':>7}")
    for robot in ROBOTS:
        for kernel in KERNELS:
            b, a = before.get((robot, kernel)), after.get((robot, kernel))
            if b is None or a is None:
                print(f"{robot:<15} {kernel:<16} missing from the Pinocchio bench", file=sys.stderr)
                continue
            pin = 0.5 * (a + b)
            ratio = rust[(robot, kernel)] / pin
            rows.append({"robot": robot, "kernel": kernel, "ours_ns": rust[(robot, kernel)],
                         "pinocchio_ns": pin, "pinocchio_drift": abs(a - b) / pin, "ratio": ratio})
            print(f"{robot:<15} {kernel:<16} {rust[(robot, kernel)]:>10.1f} {pin:>13.1f} "
                  f"{100 * abs(a - b) / pin:>6.1f}% {ratio:>7.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
