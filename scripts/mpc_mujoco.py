#!/usr/bin/env python3
"""Model-predictive control in MuJoCo with the segment NLP (issue 22).

    PY=$(scripts/setup_venv.sh | tail -n1)
    $PY scripts/mpc_mujoco.py experiments/ci/draco_segment.yaml --ctbench target/release/ctbench \\
        [--scenarios nominal,push,mass_p10,mu_m10] [--controllers open_loop,tracking,qp,mpc] \\
        [--duration 1.0] [--tick 0.05] [--horizon 15] [--warm shift|cold] [--barrier 1e-4] \\
        [--push-force 60 --push-at 0.25 --push-for 0.1 --push-body body] [--json FILE] \\
        [--figures DIR] [--check]

**The plan.** The experiment's segment is posed and solved from Python (`ctbench.Segment`, the
same NLP as `ctbench run`: scripts/../python/), and replayed in the MuJoCo scene of
scripts/replay_mujoco.py (the same URDF, a floor under the soles, the run's friction; its
`replay` loop and measurements, with the plan's last knot held after its end until
`--duration`).

**The controllers** (`--controllers`): `open_loop` (the planned torques), `tracking` (the plan
through the joint PD), `qp` (the plan through the whole-body QP tracker of
scripts/tracker_qp.py) and `mpc`: every `--tick` seconds of simulated time it re-solves a
segment of `--horizon` knots (the plan's `dt`) from the measured MuJoCo state toward the
plan's target, and between solves the QP tracker tracks that solution. The re-solve:
- starts at the measured `[q; qd]`, the contacts re-planned at the soles' measured poses and
  the contact velocity removed (`Segment.solve(anchor_contacts=True)`: the NLP's start must lie
  on its contact manifold);
- has the plan's rest end (every horizon ends at rest and holdable: a viable plan to fall back
  on), a coarser step (`dt` 0.025: 16 knots see 0.4 s ahead), the target in the final cost only
  (`terminal_tolerance` 1 m), no margins (`margins: {}`) and at most 40 iterations
  (`nlp.max_iterations`); `--mpc-set PATH=JSON` changes any of them. Measured on the CI Draco
  segment under 30-70 N pushes (2026-12-20, 3 s simulated): with the plan's own `dt` 0.01 and
  15 knots, a rest end is infeasible after the push (it cannot stop within 0.15 s with the
  centre of pressure on the sole) and a free end (`q_v` 10) converges but falls like the
  tracker; with the margins, the re-solves after the push are infeasible; without an iteration
  cap the failing solves take 0.3-1.5 s; a cap of 20 leaves most re-solves unconverged near the
  hip's joint stop, 40 converges 58 of 60;
- clips the measured q into the model's joint limits (MuJoCo's limits are soft: a joint at its
  stop sits beyond it, which the start check refuses);
- with `--warm shift`, starts from the previous solution advanced by the tick (in knots) with
  the interior point's initial barrier `--barrier` and bound push `--bound-push`; `cold` starts
  from the NLP's own guess with the default barrier 0.1;
- a solve that fails (start rejected, or not converged) keeps the previous solution, advanced
  (`mpc_failures`).
The solution of the solve at tick `t` is applied from `t` on (no latency is simulated: the
solve time is measured and compared with the tick, a deadline miss when it is longer).

**Scenarios** (`--scenarios`): `nominal`; `push`: a horizontal force `--push-force` N on
`--push-body` from `--push-at` for `--push-for` s (an impulse, on the body of Draco, the pelvis
of Valkyrie); `mass_p10`: every body's mass and inertia +10 %; `mu_m10`: the friction -10 %
(the controllers, the NLP included, keep the nominal model).

**Reported** per scenario and controller: `fell` (replay_mujoco's rule), the output error
against the plan (max over the knots and the hold), the slip and lift of the soles, and for the
MPC the solve time per tick (median, p99, max), its iterations and the deadline misses. With
`--json` the whole table; with `--figures DIR` `mpc_push_paths.png` (the output path of each
controller under the push) and `mpc_solve_times.png` (solve time per tick against the tick).
`--check` exits 1 unless, under the push, the tracker `--check-against` (default the QP)
alone falls and the MPC does not (the CI check, against the joint PD: see the results below).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import mujoco  # noqa: E402

import ctbench  # noqa: E402
from replay_mujoco import (Plan, ReplayModel, Settings, joint_pd, last_valid, reference, replay,  # noqa: E402
                           run_spec)
from tracker_qp import QPTracker  # noqa: E402

SCENARIOS = ("nominal", "push", "mass_p10", "mu_m10")
# The horizon segment's settings beside the experiment's (module doc; --mpc-set overrides).
MPC_OVERRIDES = {
    "stages.nlp.trajopt.terminal_tolerance": 1.0,
    "stages.nlp.trajopt.dt": 0.025,
    "stages.nlp.trajopt.margins": {},
    "stages.nlp.trajopt.nlp.max_iterations": 40,
}
CONTROLLERS = ("open_loop", "tracking", "qp", "mpc")


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip() + f" ({os.cpu_count()} cores)"
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def plan_of(sol: ctbench.Solution, name="segment") -> Plan:
    return Plan(name=name, t=sol.t, q=sol.q, qd=sol.qd, u=sol.u, f=sol.f, y=sol.y)


def spec_of(seg: ctbench.Segment):
    spec = run_spec(seg.experiment)
    spec.joints = list(seg.joint_names)
    spec.actuated = list(seg.robot.actuated_joint_names)
    return spec


@dataclasses.dataclass
class MpcSettings:
    horizon: int = 16
    tick: float = 0.05
    warm: str = "shift"  # shift | cold
    barrier: float = 1e-4
    bound_push: float = 1e-6


class Mpc:
    """The `mpc` controller: `command(q, qd, ref)` re-solves every tick (see the module doc)."""

    def __init__(self, rm: ReplayModel, horizon_segment: ctbench.Segment, target, settings: MpcSettings, dt):
        self.rm, self.seg, self.target, self.s = rm, horizon_segment, np.asarray(target, float), settings
        self.sub = int(round(dt / rm.settings.timestep))
        self.tick_steps = int(round(settings.tick / rm.settings.timestep))
        self.shift = int(round(settings.tick / dt))
        if abs(self.tick_steps * rm.settings.timestep - settings.tick) > 1e-9 or self.shift * dt != settings.tick:
            raise ValueError(f"--tick {settings.tick} must be a multiple of the plan's dt {dt}")
        self.tracker = QPTracker(rm, rm.settings.qp, joint_pd(rm))
        limits = horizon_segment.robot.limits
        self.lower, self.upper = limits["lower"], limits["upper"]
        self.step = 0
        self.current = None  # (solution, the step it applies from)
        self.ticks = []  # per tick: dict(t, solve_s, wall_s, iterations, status)
        self.failures = 0

    def resolve(self, q, qd):
        t = self.step * self.rm.settings.timestep
        # MuJoCo's joint limits are soft: a joint at its stop sits a little beyond it, which the
        # NLP's start check refuses. The measured q is clipped into the model's limits.
        x = np.concatenate([np.clip(q, self.lower, self.upper), qd])
        previous = self.current[0] if self.current is not None else None
        warm = {}
        if previous is not None and self.s.warm == "shift":
            shift = min(self.shift, previous.knots)
            warm = dict(warm_start=previous, shift=shift, barrier=self.s.barrier, bound_push=self.s.bound_push)
        t0 = time.perf_counter()
        try:
            sol = self.seg.solve(start=x, target=self.target, anchor_contacts=True, **warm)
            status, iters, solve_s = sol.status, sol.iterations, sol.solve_time
        except ctbench.Error as e:
            sol, status, iters, solve_s = None, f"rejected: {e}", 0, time.perf_counter() - t0
        wall = time.perf_counter() - t0
        self.ticks.append(dict(t=t, solve_s=solve_s, wall_s=wall, iterations=iters, status=status))
        if sol is not None and sol.converged:
            self.current = (sol, self.step)
        else:
            self.failures += 1

    def command(self, q, qd, ref):
        if self.step % self.tick_steps == 0:
            self.resolve(np.array(q), np.array(qd))
        if self.current is None:  # no solve has succeeded yet: the plan's own reference
            local = ref
        else:
            sol, since = self.current
            plan = plan_of(sol, "mpc")
            hold = (last_valid(plan.u), last_valid(plan.f))
            _, _, local = reference(plan, self.step - since, self.sub, self.rm.settings.timestep, hold)
        self.step += 1
        return self.tracker.command(q, qd, local)


def pusher(args, rm: ReplayModel):
    body = mujoco.mj_name2id(rm.m, mujoco.mjtObj.mjOBJ_BODY, args.push_body)
    if body < 0:
        raise SystemExit(f"--push-body {args.push_body}: no such body in the MuJoCo model")
    force = np.array([args.push_force, 0.0, 0.0])

    def perturb(step, t, d):
        d.xfrc_applied[body, :3] = force if args.push_at <= t < args.push_at + args.push_for else 0.0
    return perturb


def percentiles(values):
    v = np.asarray(values, float)
    if not len(v):
        return dict(median=float("nan"), p99=float("nan"), max=float("nan"))
    return dict(median=float(np.median(v)), p99=float(np.percentile(v, 99)), max=float(v.max()))


def run_scenario(args, seg, plan_sol, horizon_seg, scenario, controllers):
    plan = plan_of(plan_sol)
    base = Settings(hold=max(0.0, args.duration - float(plan.t[-1])))
    if scenario == "mass_p10":
        base = dataclasses.replace(base, mass_scale=1.1)
    elif scenario == "mu_m10":
        base = dataclasses.replace(base, friction_scale=0.9)
    rows, series = [], {}
    for mode in controllers:
        rm = ReplayModel(spec_of(seg), args.ctbench, base, plan.q[0])
        perturb = pusher(args, rm) if scenario == "push" else None
        mpc = None
        command = None
        if mode == "mpc":
            # The controller's state at the plan's first knot (as replay() resets it).
            mujoco.mj_resetData(rm.m, rm.d)
            rm.d.qpos[rm.qadr], rm.d.qvel[rm.dadr] = plan.q[0], plan.qd[0]
            mujoco.mj_forward(rm.m, rm.d)
            mpc = Mpc(rm, horizon_seg, plan_sol.target, args.mpc, horizon_seg.dt)
            command = mpc.command
        metrics, s = replay(rm, plan, "qp" if mode == "mpc" else mode, command=command, perturb=perturb)
        row = dict(scenario=scenario, controller=mode, fell=bool(metrics["fell"]),
                   replayed_s=metrics["replayed_s"], output_error_m=metrics["output_error_m"],
                   hold_error_m=metrics["hold_error_m"], slip_m=metrics["slip_m"], lift_m=metrics["lift_m"])
        if mpc is not None:
            times = [t["solve_s"] for t in mpc.ticks]
            row.update(ticks=len(mpc.ticks), mpc_failures=mpc.failures,
                       deadline_misses=int(sum(t["wall_s"] > args.mpc.tick for t in mpc.ticks)),
                       solve_s=percentiles(times), wall_s=percentiles([t["wall_s"] for t in mpc.ticks]),
                       iterations=percentiles([t["iterations"] for t in mpc.ticks]),
                       statuses=[t["status"] for t in mpc.ticks])
            s["ticks"] = mpc.ticks
        rows.append(row)
        series[mode] = s
    return rows, series


def print_rows(rows, tick):
    print(f"{'scenario':9} {'controller':10} {'fell':5} {'out err mm':>10} {'end err mm':>10} {'slip mm':>8} {'lift mm':>8} "
          f"{'solve ms med/p99/max':>22} {'iters med':>9} {'misses':>7}")
    for r in rows:
        solve = ""
        if "solve_s" in r:
            p = r["solve_s"]
            solve = f"{p['median'] * 1e3:.1f}/{p['p99'] * 1e3:.1f}/{p['max'] * 1e3:.1f}"
        fell = f"yes@{r['replayed_s']:.2f}" if r["fell"] else "no"
        print(f"{r['scenario']:9} {r['controller']:10} {fell:5} {r['output_error_m'] * 1e3:10.2f} "
              f"{r['hold_error_m'] * 1e3:10.2f} "
              f"{r['slip_m'] * 1e3:8.3f} {r['lift_m'] * 1e3:8.3f} {solve:>22} "
              f"{r.get('iterations', {}).get('median', float('nan')):9.0f} "
              f"{str(r.get('deadline_misses', '')) + ('/' + str(r['ticks']) if 'ticks' in r else ''):>7}")
    print(f"(tick {tick * 1e3:g} ms; solve times on {cpu_name()})")


def figures(out_dir, push_series, tick, plan_sol, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    os.makedirs(out_dir, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    y = plan_sol.y
    ax.plot(y[:, 0], y[:, 1], "k--", lw=2, label="plan")
    for mode, s in push_series.items():
        if len(s["y"]):
            ax.plot(s["y"][:, 0], s["y"][:, 1], label=mode)
    ax.plot(*plan_sol.target, "r*", ms=12, label="target")
    ax.set_xlabel("output x (m)")
    ax.set_ylabel("output z (m)")
    ax.set_title(f"{title}: output path under the push")
    ax.legend()
    ax.axis("equal")
    fig.tight_layout()
    paths = os.path.join(out_dir, "mpc_push_paths.png")
    fig.savefig(paths, dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for mode, s in push_series.items():
        if "ticks" in s:
            t = [k["t"] for k in s["ticks"]]
            ax.plot(t, [k["wall_s"] * 1e3 for k in s["ticks"]], "o-", ms=3, label=f"{mode}: solve per tick")
    ax.axhline(tick * 1e3, color="r", ls="--", label=f"deadline (tick {tick * 1e3:g} ms)")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("solve time (ms)")
    ax.set_title(f"{title}: solve time per tick, {cpu_name()}", fontsize=8)
    ax.legend()
    fig.tight_layout()
    times = os.path.join(out_dir, "mpc_solve_times.png")
    fig.savefig(times, dpi=120)
    plt.close(fig)
    return paths, times


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("experiment", help="an experiment file with a segment plan (stages.nlp.plan: segment)")
    p.add_argument("--ctbench", default="target/release/ctbench", help="the CLI (for `inspect`)")
    p.add_argument("--scenarios", default=",".join(SCENARIOS))
    p.add_argument("--controllers", default=",".join(CONTROLLERS))
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds per replay")
    p.add_argument("--tick", type=float, default=0.05, help="the MPC's re-solve period (s)")
    p.add_argument("--horizon", type=int, default=16, help="the MPC's knots per solve")
    p.add_argument("--warm", choices=("shift", "cold"), default="shift")
    p.add_argument("--barrier", type=float, default=1e-4, help="initial barrier of a warm start")
    p.add_argument("--bound-push", type=float, default=1e-6, help="bound push of a warm start")
    p.add_argument("--push-force", type=float, default=40.0, help="N, along world x")
    p.add_argument("--push-at", type=float, default=0.25)
    p.add_argument("--push-for", type=float, default=0.1)
    p.add_argument("--push-body", default="body")
    p.add_argument("--mpc-set", action="append", default=[], metavar="PATH=JSON",
                   help="a dotted override of the MPC's horizon segment (repeatable)")
    p.add_argument("--json", help="write the table here")
    p.add_argument("--figures", help="write the two figures into this directory")
    p.add_argument("--check", action="store_true",
                   help="exit 1 unless under the push the --check-against tracker falls and the MPC does not")
    p.add_argument("--check-against", default="qp", choices=("open_loop", "tracking", "qp"))
    args = p.parse_args(argv)
    args.mpc = MpcSettings(horizon=args.horizon, tick=args.tick, warm=args.warm, barrier=args.barrier,
                           bound_push=args.bound_push)
    seg = ctbench.Segment(args.experiment)
    plan_sol = seg.solve()
    if not plan_sol.converged:
        raise SystemExit(f"the plan did not converge: {plan_sol.status} ({plan_sol.message})")
    overrides = dict(MPC_OVERRIDES, **{"stages.nlp.trajopt.knots": args.horizon})
    for item in args.mpc_set:
        path, value = item.split("=", 1)
        overrides[path] = json.loads(value)
    horizon_seg = ctbench.Segment(args.experiment, overrides)
    scenarios = [s for s in args.scenarios.split(",") if s]
    controllers = [c for c in args.controllers.split(",") if c]
    for s in scenarios:
        if s not in SCENARIOS:
            raise SystemExit(f"--scenarios: unknown scenario {s!r} (expected {', '.join(SCENARIOS)})")
    for c in controllers:
        if c not in CONTROLLERS:
            raise SystemExit(f"--controllers: unknown controller {c!r} (expected {', '.join(CONTROLLERS)})")
    print(f"plan: {plan_sol.knots} knots, cost {plan_sol.cost:.6g}, {plan_sol.iterations} iterations, "
          f"{plan_sol.solve_time * 1e3:.1f} ms; MPC: horizon {args.horizon} knots, tick {args.tick * 1e3:g} ms, "
          f"warm {args.warm}" + (f" (barrier {args.barrier:g}, bound push {args.bound_push:g})"
                                 if args.warm == "shift" else ""))
    rows, push_series = [], None
    for scenario in scenarios:
        r, series = run_scenario(args, seg, plan_sol, horizon_seg, scenario, controllers)
        rows += r
        if scenario == "push":
            push_series = series
    print_rows(rows, args.tick)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(dict(experiment=args.experiment, cpu=cpu_name(), tick=args.tick, horizon=args.horizon,
                           warm=args.warm, barrier=args.barrier, push_force=args.push_force, rows=rows), fh,
                      indent=1)
    if args.figures and push_series:
        for path in figures(args.figures, push_series, args.tick, plan_sol, seg.experiment["experiment"]):
            print(f"wrote {path}")
    if args.check:
        fell = {(r["scenario"], r["controller"]): r["fell"] for r in rows}
        other = args.check_against
        ok = fell.get(("push", other)) is True and fell.get(("push", "mpc")) is False
        if not ok:
            print(f"check failed: under the push the {other} tracker must fall and the MPC must not "
                  f"({other} fell: {fell.get(('push', other))}, mpc fell: {fell.get(('push', 'mpc'))})",
                  file=sys.stderr)
            return 1
        print(f"check passed: under the push the {other} tracker falls and the MPC does not")
    return 0


if __name__ == "__main__":
    sys.exit(main())
