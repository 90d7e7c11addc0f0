#!/usr/bin/env python3
"""Tests of the MuJoCo replay (scripts/replay_mujoco.py) and of `ctbench verify`.

    PY=$(scripts/setup_venv.sh | tail -n1)
    $PY scripts/test_replay.py --ctbench target/release/ctbench

1. Draco at its balanced start (the `start` stage of experiments/ci/draco_segment.yaml, the
   first knot of its trajectory), holding its static torques (eq. 38, `ctbench inspect
   --contact`; for Draco n_u = n_c and they are the unique holding torques), keeps the foot
   within 1 mm (slip and lift) for 1 s in tracking mode and in qp mode, and MuJoCo's contact
   wrench there is ours (the KKT solve) within 1 % of the weight.
2. Valkyrie standing at the q_init of experiments/ci/valkyrie_reach.yaml (locked joints as there),
   holding its eq. 38 torques, keeps both feet within 1 mm for 1 s in tracking and qp mode.
3. The QP tracker (scripts/tracker_qp.py) on the Draco segment's own knots, the state on the
   plan: the plan's dynamics hold in MuJoCo's M, b and J_c (the wrench convention), the QP's
   equality residual is below 1e-8, its wrench satisfies the cone and its torque the limits (to
   1e-8), and its torque is the plan's to TAU_TOL of the largest torque (the plan's contact
   acceleration is O(dt), not 0: see tracker_qp's doc); at rest on the balanced start (a
   consistent plan) to 1e-6 (measured 7e-12).
4. The Draco segment trajectory meets the goals (replay_mujoco's doc: tracking and qp), and
   the open-loop replay is reported beside it.
5. `ctbench verify` on that run adds a `verify` stage to record.json and stages.parquet; on a
   copy whose torques are halved it names the plan that fell and exits 3; it exits non-zero
   with one line on a missing directory and on a run without a trajectory.

Prints 'N passed, N failed'; exit status 1 on a failure.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import pandas as pd

import replay_mujoco as rp
from ctbench_models import REPO, ctbench_inspect, fmt_vec
from tracker_qp import QPTracker, Reference

RESULTS = []


def check(name, ok, detail):
    RESULTS.append(ok)
    print(f"{'PASS' if ok else 'FAIL'} {name}: {detail}")


def hold_test(name, spec, q0, ctbench, duration=1.0, dt=0.01):
    """Replays `q0` held at rest with its eq. 38 torques for `duration` in tracking mode."""
    extra = [f"--locked={k}={float(v)!r}" for k, v in spec.locked.items()]
    extra += [f"--q={fmt_vec(q0)}"]
    for c in spec.contacts:
        extra += ["--contact", f"{c.frame}:{c.cone}"]
    js = ctbench_inspect(ctbench, spec.robot, spec.base, extra)
    u, f = js["hold_torques"], js["constrained"]["wrench"]
    plan = rp.static_plan(q0, u, f, dt, duration)
    settings = rp.Settings(hold=0.0)
    rm = rp.ReplayModel(spec, ctbench, settings, plan.q[0])
    res = {}
    for mode in rp.MODES:
        res[mode], _ = rp.replay(rm, plan, mode)
    ol = res["open_loop"]
    for mode in ("tracking", "qp"):
        tr = res[mode]
        check(f"{name} holds its feet for {duration:g} s ({mode})",
              tr["slip_m"] <= 1e-3 and tr["lift_m"] <= 1e-3 and not tr["fell"],
              f"slip {tr['slip_m'] * 1e3:.4f} mm, lift {tr['lift_m'] * 1e3:.4f} mm, sink {tr['sink_m'] * 1e3:.3f} mm, "
              f"joint error {tr['joint_error_rad']:.2e} rad, QP failures {tr.get('qp_failures', 0):g}; MuJoCo wrench "
              f"vs ours {tr['wrench_error']:.2e} of the weight (open loop: slip {ol['slip_m'] * 1e3:.3g} mm, lift "
              f"{ol['lift_m'] * 1e3:.3g} mm, joint error {ol['joint_error_rad']:.2e} rad, fell {bool(ol['fell'])})")
    return res["tracking"], rm, plan


# QP torque vs the plan's on its knots, of the largest torque: the plan's contact acceleration is
# O(dt), not zero (measured 2026-12-20: 5.6e-4 without margins, 1.02e-2 on the CI segment with
# its margins and wrench-rate cost, whose wrench moves more smoothly than its contact points).
TAU_TOL = 2e-2
DYN_TOL = 1e-7  # the plan's dynamics residual in MuJoCo, of the largest torque (measured 6.3e-9)


def knot_reference(plan, k):
    dt = plan.t[k + 1] - plan.t[k]
    return Reference(q=plan.q[k], qd=plan.qd[k], qdd=(plan.qd[k + 1] - plan.qd[k]) / dt, u=plan.u[k], f=plan.f[k])


def qp_on_knots(rm, plan):
    """Per knot of the plan, the state on it: (plan's dynamics residual, QP equality residual,
    cone/limit violation, |tau - u_k|), as maxima over the knots."""
    tracker = QPTracker(rm, rm.settings.qp, fallback=None)
    kin = tracker.kin
    dyn = eq = viol = dtau = 0.0
    for k in range(len(plan.t) - 1):
        ref = knot_reference(plan, k)
        x = tracker.solve(plan.q[k], plan.qd[k], ref)
        _, a, b, c = tracker.last
        mass, bias = kin.mass_and_bias()
        jac = a[tracker.nv:, :tracker.nv]
        plan_side = mass @ ref.qdd + bias - tracker.s_t @ ref.u - jac.T @ ref.f
        dyn = max(dyn, float(np.abs(plan_side).max()))
        if x is None:
            return None
        eq = max(eq, float(np.abs(a @ x - b).max()))
        cx = c @ x
        viol = max(viol, float(np.maximum(cx - tracker.upper, tracker.lower - cx).max()))
        dtau = max(dtau, float(np.abs(x[tracker.nv:tracker.nv + tracker.nu] - ref.u).max()))
    return dyn, eq, viol, dtau


def qp_tests(rm, plan, hold_plan):
    """Test 3 on the plan's knots and at rest (hold_plan, a consistent plan)."""
    scale = float(np.abs(plan.u[:-1]).max())
    res = qp_on_knots(rm, plan)
    if res is None:
        check("qp on the segment's knots", False, "proxsuite did not solve a knot's QP")
        return
    dyn, eq, viol, dtau = res
    check("the plan's dynamics in MuJoCo's M, b, J_c (wrench convention)", dyn <= DYN_TOL * scale,
          f"max |M qdd_k + b - S^T u_k - J_c^T f_k| = {dyn:.2e} (largest torque {scale:.3g} N m)")
    check("qp on the segment's knots: equalities, cone and torque limits", eq <= 1e-8 and viol <= 1e-8,
          f"equality residual {eq:.2e}, largest cone/limit row violation {viol:.2e}")
    check(f"qp on the segment's knots: tau is the plan's to {TAU_TOL:g} of the largest torque",
          dtau <= TAU_TOL * scale, f"max |tau - u_k| = {dtau:.3g} N m = {dtau / scale:.3g} of {scale:.3g} N m")
    _, _, _, dtau_rest = qp_on_knots(rm, hold_plan)
    scale_rest = float(np.abs(hold_plan.u).max())
    check("qp at rest on the balanced start: tau is the holding torque", dtau_rest <= 1e-6 * scale_rest,
          f"max |tau - u| = {dtau_rest:.2e} N m (of {scale_rest:.3g} N m)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ctbench", required=True)
    args = ap.parse_args()
    ctbench = os.path.abspath(args.ctbench)
    with tempfile.TemporaryDirectory() as out:
        subprocess.run([ctbench, "run", os.path.join(REPO, "experiments/ci/draco_segment.yaml"), "--out", out,
                        "--no-progress"], check=True, capture_output=True)
        runs = os.path.join(out, "draco_segment_ci", "runs")
        run_dir = os.path.join(runs, os.listdir(runs)[0])

        # 1. Draco holding its balanced start.
        draco = rp.load_run(run_dir)
        q0 = draco.plans[0].q[0]
        static = rp.run_spec(rp.load_yaml(os.path.join(run_dir, "resolved.yaml")))
        tr, _, hold_plan = hold_test("draco_one_leg at its balanced start", static, q0, ctbench)
        check("draco_one_leg: MuJoCo's contact wrench at rest is the KKT solve's", tr["wrench_error"] <= 0.01,
              f"{tr['wrench_error']:.2e} of the weight")

        # 2. Valkyrie standing at q_init.
        config = rp.load_yaml(os.path.join(REPO, "experiments/ci/valkyrie_reach.yaml"))
        valk = rp.run_spec(config)
        hold_test("valkyrie standing at q_init", valk, np.array(config["robot"]["q_init"], float), ctbench)

        # 3. The QP tracker on the segment's knots.
        rm = rp.ReplayModel(draco, ctbench, rp.Settings(), q0)
        qp_tests(rm, draco.plans[0], hold_plan)

        # 4. The segment trajectory, tracking, qp and open loop.
        both = ("tracking", "qp")
        counters, _, table = rp.replay_run(draco, ctbench, rp.Settings(), robustness=False, judged_modes=both)
        for plan, mode, _, mt in table:
            print(f"  {plan} {mode}: slip {mt['slip_m'] * 1e3:.4f} mm, lift {mt['lift_m'] * 1e3:.4f} mm, "
                  f"output error {mt['output_error_m'] * 1e3:.3f} mm, hold error {mt['hold_error_m'] * 1e3:.3f} mm, "
                  f"joint error {mt['joint_error_rad']:.2e} rad, friction use {mt['friction_use']:.3f}, "
                  f"CoP use {mt['cop_use']:.3f}")
        verdict = rp.verdicts(draco.plans, table, both)[0]
        check("draco segment: the goals (tracking and qp)", counters["segment_goals_met"] == 1.0,
              "met" if verdict["goals_met"] else "; ".join(verdict["failed"]))

        # 5. ctbench verify.
        proc = subprocess.run([ctbench, "verify", run_dir, "--python", sys.executable, "--", "--no-robustness"],
                              capture_output=True, text=True)
        record = json.load(open(os.path.join(run_dir, "record.json")))
        stages = [s["stage"] for s in record["stages"]]
        table = pd.read_parquet(os.path.join(out, "draco_segment_ci", "stages.parquet"))
        verify_row = table[table["stage"] == "verify"]
        ok = (proc.returncode == 0 and stages[-1] == "verify" and stages.count("verify") == 1 and len(verify_row) == 1
              and verify_row["counter.segment_goals_met"].iloc[0] == 1.0
              and all(os.path.isfile(os.path.join(run_dir, f)) for f in
                      ("verify_paths.png", "verify_contact.png", "replay.parquet")))
        check("ctbench verify adds the verify stage, its row and its figures", ok,
              f"exit {proc.returncode}, stages {stages}, {len(verify_row)} verify row(s)")
        # A plan made to fall (its torques halved): verify names it and exits 3.
        weak = os.path.join(out, "draco_segment_ci", "runs", "weak")
        shutil.copytree(run_dir, weak)
        traj = pd.read_parquet(os.path.join(weak, "trajectory.parquet"))
        ucols = [c for c in traj.columns if c.startswith("u.")]
        traj[ucols] = traj[ucols] * 0.5
        traj.to_parquet(os.path.join(weak, "trajectory.parquet"), index=False)
        # (The QP tracker follows the planned accelerations and wrench, not the torques: the
        # joint PD, whose feedforward they are, is judged.)
        proc = subprocess.run([ctbench, "verify", weak, "--python", sys.executable, "--", "--no-robustness",
                               "--no-figures", "--controllers", "tracking", "--judge", "tracking"],
                              capture_output=True, text=True)
        named = [line for line in proc.stderr.splitlines() if "plan segment: replay goals missed" in line]
        status = [st["status"] for st in json.load(open(os.path.join(weak, "record.json")))["stages"]
                  if st["stage"] == "verify"]
        check("ctbench verify exits 3 on a plan whose torques are halved, naming the plan and the goal",
              proc.returncode == 3 and len(named) == 1 and "tracking/nominal" in named[0]
              and status == ["replay_failed"],
              f"exit {proc.returncode}, status {status}, lines {named}")
        shutil.rmtree(weak)
        empty = os.path.join(out, "empty_run")
        os.makedirs(empty)
        json.dump(record, open(os.path.join(empty, "record.json"), "w"))
        for what, path in (("a missing directory", os.path.join(out, "nope")), ("a run without a trajectory", empty)):
            proc = subprocess.run([ctbench, "verify", path, "--python", sys.executable], capture_output=True, text=True)
            lines = proc.stderr.strip().splitlines()
            check(f"ctbench verify on {what}", proc.returncode != 0 and len(lines) == 1 and path in lines[0],
                  f"exit {proc.returncode}: {proc.stderr.strip()!r}")
    passed = sum(RESULTS)
    print(f"{passed} passed, {len(RESULTS) - passed} failed")
    return 0 if all(RESULTS) else 1


if __name__ == "__main__":
    sys.exit(main())
