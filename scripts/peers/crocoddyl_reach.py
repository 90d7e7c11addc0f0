#!/usr/bin/env python3
"""Peer baseline (issue 15): the Draco reach of ctbench's NLP as Crocoddyl poses it.

The same robot (the URDF through Pinocchio, ctbench's joint order), start state, horizon `N`,
`dt`, contact, torque limits, target output and weights as the harness's problem file, written
the way a Crocoddyl user would:

- **dynamics**: contact forward dynamics (`DifferentialActionModelContactFwdDynamics`),
  integrated by `IntegratedActionModelEuler` (symplectic Euler: `qd_{k+1} = qd_k + dt qdd_k`,
  `q_{k+1} = q_k + dt qd_{k+1}`, the integrator of ctbench's transcription);
- **planar contact**: ctbench's planar sole contact constrains the sole's `x`, `z` and pitch.
  Crocoddyl's 3-D and 6-D contacts would add rows that are identically zero on a planar model
  (a rank-deficient `J M^-1 J^T`), so the sole is held by three 1-D contacts in world axes
  (`ContactModel1D`, `LOCAL_WORLD_ALIGNED`): the vertical force at the toe and at the heel
  (the sole's ends, `x = +-d_x`) and the horizontal force at the sole centre. Together they
  span exactly `F_c = [f_x, f_z, tau_y]`; Baumgarte gains `[KP, KD]` (chosen) correct the
  acceleration-level constraint's drift;
- **CoP and friction**: with toe and heel at `+-d_x`, the CoP row `|tau_y| <= d_x f_z` of eq. 37
  is exactly `f_toe >= 0, f_heel >= 0`: imposed as quadratic-barrier penalties on the contact
  forces (`ResidualModelContactForce` + `ActivationModelQuadraticBarrier`, weight `W_CONE`).
  The friction rows `|f_x| <= mu f_z` couple the three contacts' forces, which no shipped
  force residual of Crocoddyl 3.2 does for 1-D contacts: they are not in the problem and are
  checked afterwards, like everything else, by ctbench's independent check;
- **torque limits**: hard, as control bounds of `SolverBoxFDDP` (the unactuated virtual joints
  get bounds `[0, 0]`). Box-FDDP is chosen because, among the solvers Crocoddyl 3.2.1 ships
  (DDP, FDDP, BoxDDP, BoxFDDP, Intro, KKT), it is the one that keeps inequality constraints
  hard (the control box, through a box QP in the backward pass) while tolerating an infeasible
  start (the feasibility-driven multiple-shooting gaps); `SolverIntro` handles equality
  constraints only and no shipped solver handles state or force inequalities except as costs;
- **cost**: ctbench's eqs. 34-35 with its weights: the running output error `Q_y`, the state
  deviation from the start `Q_x` and the wrench `Q_c` (on the three 1-D forces), divided by `dt`
  since Crocoddyl integrates running costs (`l dt`), and the terminal output error `Q_y`;
  the rest end (`qd_N = 0`) becomes a terminal velocity penalty `W_REST`; the 1 mm terminal box
  a terminal penalty of weight `W_GOAL` on the output error (Crocoddyl has no hard terminal
  constraint).

The initial guess is ctbench's (the held start and its static split). The result holds
Crocoddyl's own cost (`own_cost`) and, as `cost`, ctbench's objective of eqs. 34-35 evaluated
on Crocoddyl's trajectory (with `F_f = F_{N-1}`), so the two costs are on one scale. The wrench
written per knot is the sole-centre wrench `F = [f_x, f_z, tau_y]` that the three 1-D forces
make (`J_c^T F = sum_i J_i^T lambda_i`).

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
from peer_model import load_model, run_peer_cli  # noqa: E402

KP, KD = 0.0, 50.0  # Baumgarte gains (chosen; Crocoddyl's examples use [0, 50])
W_CONE = 1e4  # weight of the CoP barrier (chosen)
W_REST = 1e3  # terminal velocity weight standing for qd_N = 0 (chosen)
W_GOAL = 1e5  # terminal output weight standing for the 1 mm box (chosen)
MAX_ITER = 100  # iterations (chosen: measured, Box-FDDP stalls at a stop criterion 1e-6..1e-4)
TH_STOP = 1e-9  # Crocoddyl's default stop threshold


def weight(w, n: int) -> np.ndarray:
    return np.full(n, float(w)) if np.isscalar(w) else np.asarray(w, dtype=float)


class Scene:
    """The robot, contacts, output and weights of a plan as Crocoddyl poses them (shared with
    the CSQP peer, crocoddyl_csqp.py)."""

    def __init__(self, prob: dict, plan: dict, inset: float = 0.0):
        """`inset`: the toe and heel points sit at `+-(d_x - inset)` (the CSQP peer's CoP margin)."""
        if len(prob["contacts"]) != 1 or prob["contacts"][0]["cone"] != "planar":
            raise SystemExit("crocoddyl peer: one planar contact only (the one-leg Draco)")
        if plan.get("segments"):
            raise SystemExit("crocoddyl peer: a staged plan's moving hand-over windows are not posed")
        self.model = model = load_model(prob["robot"])
        s = self.settings = plan["settings"]
        self.contact = contact = prob["contacts"][0]
        nv, self.n, self.dt = model.nv, s["knots"], s["dt"]
        self.robot = prob["robot"]
        self.actuated = self.robot["actuated"]
        self.x0 = x0 = np.asarray(plan["x0"], dtype=float)
        data = model.createData()
        pin.forwardKinematics(model, data, x0[:nv])
        pin.updateFramePlacements(model, data)
        self.sole = sole = model.getFrameId(contact["frame"])
        d = contact["half_length"] - inset
        # The sole's ends: the toe and heel points at +-d_x along the sole's x axis, as frames.
        self.ends = []
        for name, sign in (("peer_toe", 1.0), ("peer_heel", -1.0)):
            f = model.frames[sole]
            placement = f.placement * pin.SE3(np.eye(3), np.array([sign * d, 0.0, 0.0]))
            self.ends.append(model.addFrame(pin.Frame(name, f.parentJoint, f.parentFrame, placement, pin.FrameType.OP_FRAME)))
        self.data = data = model.createData()
        pin.forwardKinematics(model, data, x0[:nv])
        pin.updateFramePlacements(model, data)
        self.state = crocoddyl.StateMultibody(model)
        self.actuation = crocoddyl.ActuationModelFull(self.state)
        self.nu = self.actuation.nu
        self.out_frame = model.getFrameId(prob["output"]["frame"])
        self.axes = axes = prob["output"]["axes"]
        self.target3 = data.oMf[self.out_frame].translation.copy()
        for i, a in enumerate(axes):
            self.target3[a] = plan["target"][i]
        qy = weight(s["q_y"], len(axes))
        self.wy = np.zeros(3)
        for i, a in enumerate(axes):
            self.wy[a] = qy[i]
        self.qx, self.qc = weight(s["q_x"], 2 * nv), weight(s["q_c"], 3)

    def contacts(self):
        """The sole as three 1-D contacts: toe and heel vertical, sole centre horizontal."""
        state, nu, data = self.state, self.nu, self.data
        ry = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # its z axis is world x
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        gains = np.array([KP, KD])
        cm = crocoddyl.ContactModelMultiple(state, nu)
        for fid, name in zip(self.ends, ("toe_z", "heel_z")):
            cm.addContact(name, crocoddyl.ContactModel1D(state, fid, data.oMf[fid].translation[2], lwa, np.eye(3), nu, gains))
        cm.addContact("sole_x", crocoddyl.ContactModel1D(state, self.sole, data.oMf[self.sole].translation[0], lwa, ry, nu, gains))
        return cm

    def force(self, name: str):
        """The 1-D force of contact `name` as a residual."""
        fid = {"toe_z": self.ends[0], "heel_z": self.ends[1], "sole_x": self.sole}[name]
        return crocoddyl.ResidualModelContactForce(self.state, fid, pin.Force.Zero(), 1, self.nu)

    def output_cost(self, costs, w, scale):
        r = crocoddyl.ResidualModelFrameTranslation(self.state, self.out_frame, self.target3, self.nu)
        costs.addCost("output", crocoddyl.CostModelResidual(self.state, crocoddyl.ActivationModelWeightedQuad(2.0 * w * scale), r), 1.0)

    def running_costs(self):
        """eqs. 34-35's running terms (divided by dt: Crocoddyl integrates `l dt`)."""
        state, nu, dt = self.state, self.nu, self.dt
        costs = crocoddyl.CostModelSum(state, nu)
        self.output_cost(costs, self.wy, 1.0 / dt)
        xr = crocoddyl.ResidualModelState(state, self.x0, nu)
        costs.addCost("state", crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelWeightedQuad(2.0 * self.qx / dt), xr), 1.0)
        for name in ("toe_z", "heel_z", "sole_x"):
            w = crocoddyl.ActivationModelWeightedQuad(np.full(1, 2.0 * self.qc[1] / dt))
            costs.addCost(name + "_force", crocoddyl.CostModelResidual(state, w, self.force(name)), 1.0)
        return costs

    def effort(self):
        """The effort limits per velocity coordinate (0 for the unactuated ones)."""
        eff = np.zeros(self.nu)
        for j in self.actuated:
            eff[j] = self.robot["effort"][j]
        return eff

    def initial_guess(self, plan):
        """ctbench's initial guess as Crocoddyl's xs, us."""
        nv, n, nu = self.model.nv, self.n, len(self.actuated)
        stride = 2 * nv + nu + 3
        guess = np.asarray(plan["guess"])
        xs0 = [guess[k * stride:k * stride + 2 * nv].copy() for k in range(n + 1)]
        us0 = []
        for k in range(n):
            u = np.zeros(nv)
            u[self.actuated] = guess[k * stride + 2 * nv:k * stride + 2 * nv + nu]
            us0.append(u)
        return xs0, us0

    def knots(self, plan, xs, us):
        """The result's `cost` (ctbench's eqs. 34-35), wrench fit residual and `knots` of a
        solution: the sole-centre wrench of each interval, J_c^T F = M qdd + b - u (least
        squares)."""
        model, nv, dt = self.model, self.model.nv, self.dt
        data = model.createData()
        fs, lsq = [], 0.0
        for k in range(self.n):
            q, qd, qd1 = xs[k][:nv], xs[k][nv:], xs[k + 1][nv:]
            tau_c = pin.rnea(model, data, q, qd, (qd1 - qd) / dt) - us[k]
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            jc = pin.getFrameJacobian(model, data, self.sole, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[[0, 2, 4], :]
            f, *_ = np.linalg.lstsq(jc.T, tau_c, rcond=None)
            lsq = max(lsq, float(np.max(np.abs(jc.T @ f - tau_c))))
            fs.append(f)
        return {
            "cost": ctbench_cost(model, plan, xs, fs, self.out_frame, self.axes),
            "wrench_fit_residual": lsq,
            "dt": dt,
            "knots": {
                "q": [x[:nv].tolist() for x in xs],
                "qd": [x[nv:].tolist() for x in xs],
                "u": [u[self.actuated].tolist() for u in us],
                "f": [f.tolist() for f in fs],
            },
        }


def build(prob: dict, plan: dict):
    sc = Scene(prob, plan)
    s = sc.settings
    if prob["obstacles"] and s["obstacles"]["enabled"]:
        raise SystemExit("crocoddyl peer: obstacles are not posed (segment reach only)")
    state, nu, n, dt, nv, x0 = sc.state, sc.nu, sc.n, sc.dt, sc.model.nv, sc.x0
    actuation, contacts = sc.actuation, sc.contacts
    running = []
    for _ in range(n):
        costs = sc.running_costs()
        for name in ("toe_z", "heel_z"):
            barrier = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(np.zeros(1), np.full(1, np.inf)))
            costs.addCost(name + "_cop", crocoddyl.CostModelResidual(state, barrier, sc.force(name)), W_CONE / dt)
        dam = crocoddyl.DifferentialActionModelContactFwdDynamics(state, actuation, contacts(), costs, 0.0, True)
        m = crocoddyl.IntegratedActionModelEuler(dam, dt)
        m.u_lb, m.u_ub = -sc.effort(), sc.effort()
        running.append(m)
    tcosts = crocoddyl.CostModelSum(state, nu)
    sc.output_cost(tcosts, sc.wy + W_GOAL * (sc.wy > 0), 1.0)
    wv = np.concatenate([np.zeros(nv), np.full(nv, 2.0 * W_REST)])
    tcosts.addCost("rest", crocoddyl.CostModelResidual(state, crocoddyl.ActivationModelWeightedQuad(wv), crocoddyl.ResidualModelState(state, x0, nu)), 1.0)
    tdam = crocoddyl.DifferentialActionModelContactFwdDynamics(state, actuation, contacts(), tcosts, 0.0, True)
    terminal = crocoddyl.IntegratedActionModelEuler(tdam, 0.0)
    return sc, crocoddyl.ShootingProblem(x0, running, terminal)


def ctbench_cost(model, plan, xs, fs, out_frame, axes):
    """ctbench's eqs. 34-35 on a trajectory (F_f = F_{N-1})."""
    s = plan["settings"]
    nv = model.nv
    data = model.createData()
    x0, target = np.asarray(plan["x0"]), np.asarray(plan["target"])
    qy, qc, qx = weight(s["q_y"], len(axes)), weight(s["q_c"], 3), weight(s["q_x"], 2 * nv)
    n = len(xs) - 1
    total = 0.0
    for k, x in enumerate(xs):
        pin.forwardKinematics(model, data, x[:nv])
        pin.updateFramePlacements(model, data)
        e = target - data.oMf[out_frame].translation[axes]
        total += float(qy @ (e * e))
        f = fs[min(k, n - 1)]
        total += float(qc @ (f * f))
        if k < n:
            total += float(qx @ ((x0 - x) ** 2))
    return total


def solve(prob: dict, plan_name: str, repeats: int) -> dict:
    plan = next((p for p in prob["problems"] if p["plan"] == plan_name), None)
    if plan is None:
        raise SystemExit(f"crocoddyl peer: no plan '{plan_name}' in the problem file")
    t0 = time.perf_counter()
    sc, problem = build(prob, plan)
    solver = crocoddyl.SolverBoxFDDP(problem)
    solver.th_stop = TH_STOP
    setup = time.perf_counter() - t0
    xs0, us0 = sc.initial_guess(plan)
    times = []
    for _ in range(repeats):
        t1 = time.perf_counter()
        converged = solver.solve(xs0, us0, MAX_ITER, False, 1e-9)
        times.append(time.perf_counter() - t1)
    xs = [np.asarray(x) for x in solver.xs]
    us = [np.asarray(u) for u in solver.us]
    return {
        "solver": "crocoddyl_boxfddp",
        "plan": plan_name,
        "versions": {"crocoddyl": crocoddyl.__version__, "pinocchio": pin.__version__},
        "status": "converged" if converged else f"stopped (stop criterion {solver.stop:.3e})",
        "converged": bool(converged),
        "iterations": int(solver.iter),
        "own_cost": float(solver.cost),
        "constraint_violation": float(max(solver.ffeas, solver.dfeas if hasattr(solver, "dfeas") else 0.0)),
        "setup_seconds": setup,
        "solve_seconds": times,
        **sc.knots(plan, xs, us),
    }


def main() -> None:
    run_peer_cli(__doc__, solve)


if __name__ == "__main__":
    main()
