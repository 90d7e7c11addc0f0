#!/usr/bin/env python3
"""Peer baseline (issue 15): a reach of ctbench's NLP as Crocoddyl poses it (Draco's segment,
single NLP and staged plan, Valkyrie's segment: issue 26).

The same robot (the URDF through Pinocchio; Pinocchio orders the joints depth first, so every
vector of the problem file is permuted into its order and the result back into ctbench's),
start state, horizon `N`, `dt`, contacts, torque limits, target output, obstacles and weights
as the harness's problem file, written the way a Crocoddyl user would:

- **dynamics**: contact forward dynamics (`DifferentialActionModelContactFwdDynamics`),
  integrated by `IntegratedActionModelEuler` (symplectic Euler: `qd_{k+1} = qd_k + dt qdd_k`,
  `q_{k+1} = q_k + dt qd_{k+1}`, the integrator of ctbench's transcription);
- **contacts** (crocoddyl_contacts.py): Draco's planar sole as three 1-D contacts (toe and
  heel vertical, sole centre horizontal: together exactly `F_c = [f_x, f_z, tau_y]`), a
  rectangular sole (Valkyrie's two) as one 6-D contact, both at the acceleration level with
  Baumgarte gains;
- **cone**: as quadratic-barrier penalties (`ActivationModelQuadraticBarrier`, weight
  `W_CONE`): on the planar sole the CoP rows (`f_toe, f_heel >= 0`, exactly eq. 37's
  `|tau_y| <= d_x f_z`; the friction rows, which couple the three 1-D forces, are not posed
  here: a choice kept from the first rounds for comparable Draco rows (crocoddyl_contacts'
  FrictionResidual could pose them); the check catches them), on a rectangular sole Crocoddyl's wrench cone, ctbench's 16 rows;
- **obstacles**: ctbench's smooth rows `g(y) >= 0` (obstacles.rs) as quadratic barriers of
  weight `W_OBSTACLE` at the knots `k >= 1`: **penalties**, not hard rows (Box-FDDP keeps only
  the control box hard);
- **torque limits**: hard, as control bounds of `SolverBoxFDDP` (the unactuated virtual joints
  get bounds `[0, 0]`). Box-FDDP is chosen because, among the solvers Crocoddyl 3.2.1 ships
  (DDP, FDDP, BoxDDP, BoxFDDP, Intro, KKT), it is the one that keeps inequality constraints
  hard (the control box, through a box QP in the backward pass) while tolerating an infeasible
  start (the feasibility-driven multiple-shooting gaps); `SolverIntro` handles equality
  constraints only and no shipped solver handles state or force inequalities except as costs;
- **cost**: ctbench's eqs. 34-35 with its weights: the running output error `Q_y`, the state
  deviation from the start `Q_x` and the wrench `Q_c` (on the contact forces), divided by `dt`
  since Crocoddyl integrates running costs (`l dt`), and the terminal output error `Q_y`;
  the rest end (`qd_N = 0`) becomes a terminal velocity penalty `W_REST`; the 1 mm terminal box
  a terminal penalty of weight `W_GOAL` on the output error (Crocoddyl has no hard terminal
  constraint).

The initial guess is ctbench's (the held start and its static split). At most `MAX_ITER`
iterations, or `stages.peers.max_iterations.crocoddyl`. The result holds Crocoddyl's own cost
(`own_cost`) and, as `cost`, ctbench's objective of eqs. 34-35 evaluated on Crocoddyl's
trajectory (with `F_f = F_{N-1}`), so the two costs are on one scale. The wrench written per
knot is ctbench's (each sole's wrench in world axes about its centre) fitted to the
trajectory: `J_c^T F = M qdd + b - u` by least squares (exact for the contact forces the
dynamics used; `wrench_fit_residual` its residual).

The **staged plan** (Algorithm 2, `--plan staged`; `solve_staged`, shared with the CSQP peer)
is solved segment by segment, each as ctbench poses it (the problem file's `segments`, from
`algorithms::trajopt::staged_segment`: its settings, target and, with `handover: moving`, its
window: the knots `0..=m` aim at the waypoint, knot `m` lies in the waypoint's set, the window
runs on to the next waypoint at rest, and only the knots `0..=m` are kept and costed as a
free-end segment toward the waypoint). Here the window's set is a penalty (`W_GOAL` on the
output error at knot `m`, as the terminal set's); ctbench's guess of each segment has its first
knot set to this peer's start. **Hand-over:** segment `i + 1` starts from this peer's own last
kept state of segment `i`, **also when segment `i` did not converge** (ctbench's
`solve_staged` stops after such a segment; a Crocoddyl peer converges on few Draco segments,
and going on gives the whole chain one yardstick and one verify). The result lists each
segment's status; the plan counts as converged only when every segment did. Not posed: the
wrench-rate join between segments (as within one, below).

The scene (model, contacts, costs, initial guess, the result's knots) is the class `Scene`,
shared with the CSQP peer (crocoddyl_csqp.py), which poses the same reach with hard
constraints.

Usage: python crocoddyl_reach.py PROBLEM.json --plan segment --out RESULT.json
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import crocoddyl
import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from crocoddyl_contacts import obstacle_residuals, soles  # noqa: E402
from peer_model import load_model, max_iterations, run_peer_cli, weight  # noqa: E402

W_CONE = 1e4  # weight of the cone barrier (chosen)
W_REST = 1e3  # terminal velocity weight standing for qd_N = 0 (chosen)
W_GOAL = 1e5  # terminal output weight standing for the 1 mm box (chosen)
W_OBSTACLE = 1e4  # weight of the obstacle barrier (chosen)
MAX_ITER = 100  # iterations (chosen: measured, Box-FDDP stalls at a stop criterion 1e-6..1e-4)
TH_STOP = 1e-9  # Crocoddyl's default stop threshold


class Scene:
    """The robot, contacts, output and weights of a plan as Crocoddyl poses them (shared with
    the CSQP peer, crocoddyl_csqp.py)."""

    def __init__(self, prob: dict, plan: dict, inset: float = 0.0):
        """`inset`: the soles shrunk by the CoP margin (the CSQP peer's)."""
        self.model = model = load_model(prob["robot"], any_order=True)
        # Pinocchio orders the joints depth first (Valkyrie's legs before its arm): the
        # Pinocchio velocity index of each of ctbench's coordinates (nq = nv: one-DoF joints).
        self.order = np.array([model.joints[model.getJointId(n)].idx_v for n in prob["robot"]["joints"]])
        s = self.settings = plan["settings"]
        self.soles = soles(model, prob["contacts"], inset)
        self.nc = sum(sole.dim for sole in self.soles)
        nv, self.n, self.dt = model.nv, s["knots"], s["dt"]
        self.robot = prob["robot"]
        self.actuated = self.robot["actuated"]
        self.x0 = x0 = self.pin_x(plan["x0"])
        self.data = data = model.createData()
        pin.forwardKinematics(model, data, x0[:nv])
        pin.updateFramePlacements(model, data)
        self.state = crocoddyl.StateMultibody(model)
        self.actuation = crocoddyl.ActuationModelFull(self.state)
        self.nu = self.actuation.nu
        self.out_frame = model.getFrameId(prob["output"]["frame"])
        self.axes = axes = prob["output"]["axes"]
        # The joint order and the model, checked: the output at the start as ctbench computes it
        # (a chained staged segment starts from this peer's own state: no `y0`).
        if plan.get("y0") is not None:
            start_gap = float(np.abs(data.oMf[self.out_frame].translation[axes] - np.asarray(plan["y0"])).max())
            if start_gap > 1e-9:
                raise SystemExit(f"crocoddyl peer: the output at the start differs from ctbench's by {start_gap:.1e} m (model or joint order)")
        self.target3 = self.point3(plan["target"])
        # A staged segment's moving hand-over window (algorithms::trajopt::staged_segment): the
        # knots 0..=m aim at the waypoint, knot m lies in its set, only they are kept.
        self.window = plan.get("window")
        self.window3 = self.point3(self.window["waypoint"]) if self.window else None
        qy = weight(s["q_y"], len(axes))
        self.wy = np.zeros(3)
        for i, a in enumerate(axes):
            self.wy[a] = qy[i]
        self.qx = self.pin_x(weight(s["q_x"], 2 * nv))
        self.obstacles = obstacle_residuals(self.state, self.nu, self.out_frame, axes, prob["obstacles"], s["obstacles"])

    def point3(self, y) -> np.ndarray:
        """An output point (ctbench's axes) as the output frame's translation: the axes not in
        the output keep their value at the start (unweighted in the costs)."""
        p = self.data.oMf[self.out_frame].translation.copy()
        p[self.axes] = y
        return p

    def target_of(self, k: int) -> np.ndarray:
        """The output cost's target at knot `k` (the window's waypoint up to its knot)."""
        return self.window3 if self.window and k <= self.window["knot"] else self.target3

    def pin_v(self, v) -> np.ndarray:
        """A vector over ctbench's coordinates in Pinocchio's order."""
        out = np.empty(len(self.order))
        out[self.order] = v
        return out

    def pin_x(self, x) -> np.ndarray:
        """A state `[q; qd]` in ctbench's order in Pinocchio's."""
        x, nv = np.asarray(x, dtype=float), len(self.order)
        return np.concatenate([self.pin_v(x[:nv]), self.pin_v(x[nv:])])

    def contacts(self):
        """Every sole's contacts (crocoddyl_contacts.py)."""
        cm = crocoddyl.ContactModelMultiple(self.state, self.nu)
        for sole in self.soles:
            sole.add_contacts(cm, self.state, self.nu, self.data)
        return cm

    def output_cost(self, costs, w, scale, target=None, name="output"):
        target = self.target3 if target is None else target
        r = crocoddyl.ResidualModelFrameTranslation(self.state, self.out_frame, target, self.nu)
        costs.addCost(name, crocoddyl.CostModelResidual(self.state, crocoddyl.ActivationModelWeightedQuad(2.0 * w * scale), r), 1.0)

    def running_costs(self, k: int):
        """eqs. 34-35's running terms of knot `k` (divided by dt: Crocoddyl integrates `l dt`)."""
        state, nu, dt = self.state, self.nu, self.dt
        costs = crocoddyl.CostModelSum(state, nu)
        self.output_cost(costs, self.wy, 1.0 / dt, self.target_of(k))
        xr = crocoddyl.ResidualModelState(state, self.x0, nu)
        costs.addCost("state", crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelWeightedQuad(2.0 * self.qx / dt), xr), 1.0)
        qc, start = weight(self.settings["q_c"], self.nc), 0
        for sole in self.soles:
            sole.add_wrench_cost(costs, state, nu, qc[start:start + sole.dim], 1.0 / dt)
            start += sole.dim
        return costs

    def effort(self):
        """The effort limits per velocity coordinate (0 for the unactuated ones)."""
        eff = np.zeros(self.nu)
        for j in self.actuated:
            eff[j] = self.robot["effort"][j]
        return self.pin_v(eff)

    def initial_guess(self, plan):
        """ctbench's initial guess as Crocoddyl's xs, us."""
        nv, n, nu = self.model.nv, self.n, len(self.actuated)
        stride = 2 * nv + nu + self.nc
        guess = np.asarray(plan["guess"])
        xs0 = [self.pin_x(guess[k * stride:k * stride + 2 * nv]) for k in range(n + 1)]
        us0 = []
        for k in range(n):
            u = np.zeros(nv)
            u[self.actuated] = guess[k * stride + 2 * nv:k * stride + 2 * nv + nu]
            us0.append(self.pin_v(u))
        return xs0, us0

    def knots(self, plan, xs, us):
        """The result's `cost` (ctbench's eqs. 34-35), wrench fit residual and `knots` of a
        solution: the soles' wrenches of each interval in ctbench's form (world axes, about each
        sole centre), J_c^T F = M qdd + b - u (least squares). A window's solution keeps its
        knots `0..=m`, costed as a free-end segment toward the waypoint (as ctbench keeps it)."""
        if self.window:
            m = self.window["knot"]
            xs, us = xs[:m + 1], us[:m]
            plan = {**plan, "target": self.window["waypoint"]}
        model, nv, dt = self.model, self.model.nv, self.dt
        data = model.createData()
        fs, lsq = [], 0.0
        for k in range(len(us)):
            q, qd, qd1 = xs[k][:nv], xs[k][nv:], xs[k + 1][nv:]
            tau_c = pin.rnea(model, data, q, qd, (qd1 - qd) / dt) - us[k]
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            jc = np.vstack([sole.jacobian(model, data) for sole in self.soles])
            f, *_ = np.linalg.lstsq(jc.T, tau_c, rcond=None)
            lsq = max(lsq, float(np.max(np.abs(jc.T @ f - tau_c))))
            fs.append(f)
        return {
            "cost": self.ctbench_cost(plan, xs, fs),
            "wrench_fit_residual": lsq,
            "dt": dt,
            "knots": {
                "q": [x[:nv][self.order].tolist() for x in xs],
                "qd": [x[nv:][self.order].tolist() for x in xs],
                "u": [u[self.order][self.actuated].tolist() for u in us],
                "f": [f.tolist() for f in fs],
            },
        }


    def ctbench_cost(self, plan, xs, fs):
        """ctbench's eqs. 34-35 on a trajectory (`xs` in Pinocchio's order, F_f = F_{N-1})."""
        s, model, axes = plan["settings"], self.model, self.axes
        nv = model.nv
        data = model.createData()
        target = np.asarray(plan["target"])
        qy, qc = weight(s["q_y"], len(axes)), weight(s["q_c"], len(fs[0]))
        n = len(xs) - 1
        total = 0.0
        for k, x in enumerate(xs):
            pin.forwardKinematics(model, data, x[:nv])
            pin.updateFramePlacements(model, data)
            e = target - data.oMf[self.out_frame].translation[axes]
            total += float(qy @ (e * e))
            f = fs[min(k, n - 1)]
            total += float(qc @ (f * f))
            if k < n:
                total += float(self.qx @ ((self.x0 - x) ** 2))
        return total


def build(prob: dict, plan: dict):
    sc = Scene(prob, plan)
    state, nu, n, dt, nv, x0 = sc.state, sc.nu, sc.n, sc.dt, sc.model.nv, sc.x0
    running = []
    for k in range(n):
        costs = sc.running_costs(k)
        for sole in sc.soles:
            sole.add_cone_barrier(costs, state, nu, W_CONE / dt)
        if k > 0:
            add_obstacle_barriers(sc, costs, W_OBSTACLE / dt)
        if sc.window and k == sc.window["knot"]:
            # The window's hand-over set at its knot, a penalty as the terminal set's: W_GOAL
            # on the output error toward the waypoint (divided by dt, as every running cost).
            sc.output_cost(costs, W_GOAL * (sc.wy > 0), 1.0 / dt, sc.window3, "window")
        dam = crocoddyl.DifferentialActionModelContactFwdDynamics(state, sc.actuation, sc.contacts(), costs, 0.0, True)
        m = crocoddyl.IntegratedActionModelEuler(dam, dt)
        m.u_lb, m.u_ub = -sc.effort(), sc.effort()
        running.append(m)
    tcosts = crocoddyl.CostModelSum(state, nu)
    sc.output_cost(tcosts, sc.wy + W_GOAL * (sc.wy > 0), 1.0)
    wv = np.concatenate([np.zeros(nv), np.full(nv, 2.0 * W_REST)])
    tcosts.addCost("rest", crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelWeightedQuad(wv), crocoddyl.ResidualModelState(state, x0, nu)), 1.0)
    add_obstacle_barriers(sc, tcosts, W_OBSTACLE)
    tdam = crocoddyl.DifferentialActionModelContactFwdDynamics(state, sc.actuation, sc.contacts(), tcosts, 0.0, True)
    terminal = crocoddyl.IntegratedActionModelEuler(tdam, 0.0)
    return sc, crocoddyl.ShootingProblem(x0, running, terminal)


def add_obstacle_barriers(sc: Scene, costs, w: float):
    """Box-FDDP's obstacles: `g(y) >= 0` as a quadratic barrier (a penalty, not a hard row:
    Box-FDDP keeps only the control box hard)."""
    # Keyed by index: Crocoddyl skips an item whose name is taken (with a warning only).
    for i, (name, r) in enumerate(sc.obstacles):
        barrier = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(np.zeros(1), np.full(1, np.inf)))
        costs.addCost(f"obstacle_{i}_{name}", crocoddyl.CostModelResidual(sc.state, barrier, r), w)


def solve_segment(prob: dict, plan: dict, repeats: int) -> dict:
    """One Box-FDDP solve of `plan` (a segment, single NLP or staged segment), `repeats` times."""
    t0 = time.perf_counter()
    sc, problem = build(prob, plan)
    solver = crocoddyl.SolverBoxFDDP(problem)
    solver.th_stop = TH_STOP
    setup = time.perf_counter() - t0
    xs0, us0 = sc.initial_guess(plan)
    times = []
    for _ in range(repeats):
        t1 = time.perf_counter()
        converged = solver.solve(xs0, us0, max_iterations(prob, "crocoddyl", MAX_ITER), False, 1e-9)
        times.append(time.perf_counter() - t1)
    xs = [np.asarray(x) for x in solver.xs]
    us = [np.asarray(u) for u in solver.us]
    return {
        "status": "converged" if converged else f"stopped (stop criterion {solver.stop:.3e})",
        "converged": bool(converged),
        "iterations": int(solver.iter),
        "own_cost": float(solver.cost),
        "constraint_violation": float(max(solver.ffeas, solver.dfeas if hasattr(solver, "dfeas") else 0.0)),
        "setup_seconds": setup,
        "solve_seconds": times,
        **sc.knots(plan, xs, us),
    }


def solve_plan(prob: dict, plan_name: str, repeats: int, solve_one, solver: str) -> dict:
    """The result file of a Crocoddyl-family peer (`solve_one(prob, plan, repeats)` solves one
    NLP): a segment or single NLP, or a staged plan segment by segment (`solve_staged`)."""
    plan = next((p for p in prob["problems"] if p["plan"] == plan_name), None)
    if plan is None:
        raise SystemExit(f"{solver} peer: no plan '{plan_name}' in the problem file")
    result = solve_staged(prob, plan, repeats, solve_one) if plan.get("segments") else solve_one(prob, plan, repeats)
    versions = {"crocoddyl": crocoddyl.__version__, "pinocchio": pin.__version__}
    return {"solver": solver, "plan": plan_name, "versions": versions, **result}


def solve_staged(prob: dict, plan: dict, repeats: int, solve_one) -> dict:
    """The staged plan segment by segment (`staged_chain`), `repeats` times: the totals of its
    segments (iterations, costs, solve times summed; the violation their largest), each
    segment's own status, and `converged` only when every segment converged."""
    totals = []
    for rep in range(repeats):
        segments = staged_chain(prob, plan, solve_one)
        totals.append(sum(s["solve_seconds"][0] for s in segments))
        if rep == 0:
            first = segments
        else:
            for s, t in zip(first, segments):
                s["solve_seconds"] += t["solve_seconds"]
    segments, expected = first, len(plan["segments"])
    converged = sum(s["converged"] for s in segments)
    status = f"{converged} of {expected} segments converged"
    if len(segments) < expected:
        status += f"; the chain ended after segment {len(segments) - 1} (a non-finite end state)"
    return {
        "status": status,
        "converged": converged == expected,
        "converged_segments": converged,
        "iterations": sum(s["iterations"] for s in segments),
        "cost": sum(s["cost"] for s in segments),
        "own_cost": sum(s["own_cost"] for s in segments),
        "constraint_violation": max(s["constraint_violation"] for s in segments),
        "setup_seconds": sum(s["setup_seconds"] for s in segments),
        "solve_seconds": totals,
        "dt": plan["settings"]["dt"],
        "segments": segments,
    }


def staged_chain(prob: dict, plan: dict, solve_one) -> list:
    """One pass through the staged plan's segments as ctbench poses them (the problem file's
    `segments`: settings, target, window, ctbench's guess with its first knot set to this
    peer's start). Segment `i + 1` starts from **this peer's own** segment `i`'s last kept state,
    **whether or not segment `i` converged** (ctbench stops after a segment that does not
    converge; a Crocoddyl peer converges on few Draco segments, and continuing gives the whole
    chain one yardstick and one verify, with each segment's status kept). Only a non-finite end
    state ends the chain early."""
    nv = len(prob["robot"]["joints"])
    x0, y0, out = list(plan["x0"]), plan.get("y0"), []
    for posed in plan["segments"]:
        guess = np.asarray(posed["guess"], dtype=float)
        guess[:2 * nv] = x0
        seg = solve_one(prob, {**posed, "x0": x0, "y0": y0, "guess": guess.tolist()}, 1)
        out.append(seg)
        end = seg["knots"]["q"][-1] + seg["knots"]["qd"][-1]
        if not np.all(np.isfinite(end)):
            break
        x0, y0 = end, None
    return out


def solve(prob: dict, plan_name: str, repeats: int) -> dict:
    return solve_plan(prob, plan_name, repeats, solve_segment, "crocoddyl_boxfddp")


def main() -> None:
    run_peer_cli(__doc__, solve)


if __name__ == "__main__":
    main()
