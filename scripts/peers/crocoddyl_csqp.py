#!/usr/bin/env python3
"""Peer baseline (issue 26): a reach with hard constraints, Crocoddyl's shooting problem solved
by mim-solvers' constrained SQP (`SolverCSQP`): Draco's segment, single NLP and staged plan,
Valkyrie's segment.

The scene is the Box-FDDP peer's (crocoddyl_reach.py: the same robot, start, horizon, `dt`,
contact forward dynamics with the contacts of crocoddyl_contacts.py, symplectic Euler, and the
running costs of eqs. 34-35 with ctbench's weights), but every constraint of ctbench's NLP that
a stagewise residual can state is a hard `ConstraintModelResidual` row, with ctbench's margins
(`settings.margins`) as ctbench poses them:

- **the cone** (crocoddyl_contacts.py, `add_cone_rows`): on the planar sole the toe and heel
  points sit at `+-(d_x - m)` (`m` the CoP margin) and each carries at least `f_min / 2`
  (exactly ctbench's shrunk CoP row `|tau_y| <= (d_x - m)(f_z - f_min)`, margins.rs) and the
  friction rows `|f_x| <= s mu (f_toe + f_heel - f_min)` (`s` the friction scale) are a
  residual written there (Crocoddyl ships no residual that couples 1-D contacts); on a
  rectangular sole `ResidualModelContactWrenchCone` (ctbench's 16 rows and `f_z >= 0`), its
  bounds shifted to the cone of `F - f_min e_z`;
- **torques**: `|u| <= r u_max` (`r` the torque use) on the actuated joints and `u = 0` on the
  virtual ones (lb = ub), as a `ResidualModelControl` row;
- **joint limits**: positions inside the limits moved inward by the joint margin (never past
  the start, as ctbench) and `|qd| <=` the velocity limit, at every knot `k >= 1`
  (`ResidualModelState`);
- **obstacles**: ctbench's smooth rows `g(y) >= 0` (obstacles.rs; `ObstacleResidual`) at the
  knots `k >= 1`;
- **the end**: with `end: rest`, `qd_N = 0` (lb = ub); the terminal output set as a box on the
  output frame's translation, of half-size `tol / sqrt(n_y)` for ctbench's ball (the box lies
  inside the ball) and `tol` for a box;
- **a staged segment's window** (`--plan staged`, chained as the Box-FDDP peer's
  `solve_staged`: from this peer's own end state of every segment, converged or not): the
  waypoint's set at the window's knot `m` as the same box, a hard row at running node `m`.

Not posed (the problem is Crocoddyl's own, so its cost is not ctbench's and the yardstick is
what compares): the wrench-rate term (it couples consecutive knots; no stagewise residual holds
it), the final holding wrench (the terminal node has no control; ctbench's check then requires
the final state's static split to lie in the cone), and the contact's position level
(Crocoddyl imposes the contact acceleration with a Baumgarte velocity gain; the independent
check measures the drift).

Solver settings (chosen): the termination tolerance is ctbench's NLP tolerance
(`settings.nlp.tolerance`), at most `MAX_ITER` SQP iterations (or
`stages.peers.max_iterations.csqp`), filter line search, and the
inner ADMM QP's defaults except `max_qp_iters`. On the 50-interval Draco segment the solve stops
at a KKT residual of 5.5e-3 (the terminal node's stationarity, with the ADMM duals of the rest
end); tighter QP tolerances, other rho updates, the merit line search and ProxQP do not make it
converge (csqp_study.py; docs/src/results/peers.md, "CSQP's stop").

`import mim_solvers` comes after pinocchio and crocoddyl: it needs their Python types
registered. An infeasible instance can end the process; the harness runs this script in a
subprocess with a timeout and records that as the peer's failure.

Usage: python crocoddyl_csqp.py PROBLEM.json --plan segment --out RESULT.json
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import crocoddyl
import numpy as np
import pinocchio  # noqa: F401  (registers its types before mim_solvers)

import mim_solvers  # noqa: E402,I001  (after pinocchio and crocoddyl)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from crocoddyl_reach import Scene, solve_plan  # noqa: E402
from peer_model import joint_bounds, limits, max_iterations, run_peer_cli  # noqa: E402

MAX_ITER = 200  # SQP iterations (chosen)
MAX_QP_ITERS = 1000  # ADMM iterations of each QP (chosen; mim-solvers' default is 1000)


def state_bounds(sc: Scene, margin: float):
    """ctbench's state bounds at the knots k >= 1 (margins.rs `joint_bounds`, and the velocity
    limits), as `x` bounds (in Pinocchio's order)."""
    robot, nv = sc.robot, sc.model.nv
    x0 = np.asarray(sc.x0)[np.concatenate([sc.order, nv + sc.order])]  # ctbench's order
    q_lo, q_hi = joint_bounds(limits(robot["lower"], -1.0), limits(robot["upper"], 1.0), x0[:nv], margin)
    vel = limits(robot["velocity"], 1.0)
    return sc.pin_x(np.concatenate([q_lo, -vel])), sc.pin_x(np.concatenate([q_hi, vel]))


def build(prob: dict, plan: dict):
    s = plan["settings"]
    margins = s.get("margins") or {}
    sc = Scene(prob, plan, inset=margins.get("cop", 0.0))
    state, nu, nv = sc.state, sc.nu, sc.model.nv
    effort = sc.effort() * margins.get("torque_use", 1.0)
    x_lo, x_hi = state_bounds(sc, margins.get("joint_position", 0.0))

    def constraints(first: bool):
        cm = crocoddyl.ConstraintModelManager(state, nu)
        cm.addConstraint("u", crocoddyl.ConstraintModelResidual(state, crocoddyl.ResidualModelControl(state, nu), -effort, effort))
        for sole in sc.soles:
            sole.add_cone_rows(cm, state, nu, margins)
        if not first:
            cm.addConstraint("limits", crocoddyl.ConstraintModelResidual(state, crocoddyl.ResidualModelState(state, np.zeros(2 * nv), nu), x_lo, x_hi))
            add_obstacle_rows(sc, cm)
        return cm

    running = []
    for k in range(sc.n):
        cm = constraints(k == 0)
        if sc.window and k == sc.window["knot"]:
            # The window's hand-over set at its knot (a hard row, as the terminal set).
            add_output_set(sc, cm, "window", sc.window3, sc.window["tolerance"])
        dam = crocoddyl.DifferentialActionModelContactFwdDynamics(state, sc.actuation, sc.contacts(), sc.running_costs(k), cm, 0.0, True)
        running.append(crocoddyl.IntegratedActionModelEuler(dam, sc.dt))
    tcosts = crocoddyl.CostModelSum(state, nu)
    sc.output_cost(tcosts, sc.wy, 1.0)
    tcons = crocoddyl.ConstraintModelManager(state, nu)
    t_lo, t_hi = x_lo.copy(), x_hi.copy()
    if s["end"] == "rest":
        t_lo[nv:], t_hi[nv:] = 0.0, 0.0
    tcons.addConstraint("limits_end", crocoddyl.ConstraintModelResidual(state, crocoddyl.ResidualModelState(state, np.zeros(2 * nv), nu), t_lo, t_hi))
    add_obstacle_rows(sc, tcons)
    if s.get("terminal_tolerance") is not None:
        add_output_set(sc, tcons, "goal", sc.target3, s["terminal_tolerance"])
    tdam = crocoddyl.DifferentialActionModelContactFwdDynamics(state, sc.actuation, sc.contacts(), tcosts, tcons, 0.0, True)
    terminal = crocoddyl.IntegratedActionModelEuler(tdam, 0.0)
    return sc, crocoddyl.ShootingProblem(sc.x0, running, terminal)


def add_output_set(sc: Scene, cm, name: str, target3, tol: float):
    """An output set `|y - target| <= tol` as a box on the output frame's translation: half-size
    `tol / sqrt(n_y)` for ctbench's ball (the box lies inside the ball), `tol` for a box."""
    half = tol if sc.settings.get("goal_shape") == "box" else tol / math.sqrt(len(sc.axes))
    box = np.full(3, np.inf)
    box[sc.axes] = half
    r = crocoddyl.ResidualModelFrameTranslation(sc.state, sc.out_frame, target3, sc.nu)
    cm.addConstraint(name, crocoddyl.ConstraintModelResidual(sc.state, r, -box, box))


def add_obstacle_rows(sc: Scene, cm):
    """The obstacles as hard rows `g(y) >= 0` (crocoddyl_contacts.ObstacleResidual)."""
    # Keyed by index: Crocoddyl skips an item whose name is taken (with a warning only).
    for i, (name, r) in enumerate(sc.obstacles):
        cm.addConstraint(f"obstacle_{i}_{name}", crocoddyl.ConstraintModelResidual(sc.state, r, np.zeros(1), np.full(1, np.inf)))


def solve_segment(prob: dict, plan: dict, repeats: int) -> dict:
    """One CSQP solve of `plan` (a segment, single NLP or staged segment), `repeats` times."""
    t0 = time.perf_counter()
    sc, problem = build(prob, plan)
    solver = mim_solvers.SolverCSQP(problem)
    solver.termination_tolerance = plan["settings"]["nlp"]["tolerance"]
    solver.max_qp_iters = MAX_QP_ITERS
    solver.use_filter_line_search = True
    solver.with_callbacks = False
    setup = time.perf_counter() - t0
    xs0, us0 = sc.initial_guess(plan)
    times = []
    cap = max_iterations(prob, "csqp", MAX_ITER)
    for _ in range(repeats):
        t1 = time.perf_counter()
        converged = solver.solve(xs0, us0, cap, False)
        times.append(time.perf_counter() - t1)
    xs = [np.asarray(x) for x in solver.xs]
    us = [np.asarray(u) for u in solver.us]
    ended = "capped at" if solver.iter >= cap else "stopped after"
    status = "converged" if converged else (
        f"{ended} {solver.iter} iterations (KKT {solver.KKT:.3e}, constraints "
        f"{solver.constraint_norm:.3e}, gaps {solver.gap_norm:.3e})")
    return {
        "status": status,
        "converged": bool(converged),
        "iterations": int(solver.iter),
        "own_cost": float(solver.cost),
        "constraint_violation": float(max(solver.constraint_norm, solver.gap_norm)),
        "setup_seconds": setup,
        "solve_seconds": times,
        **sc.knots(plan, xs, us),
    }


def solve(prob: dict, plan_name: str, repeats: int) -> dict:
    return solve_plan(prob, plan_name, repeats, solve_segment, "mim_solvers_csqp")


def main() -> None:
    run_peer_cli(__doc__, solve)


if __name__ == "__main__":
    main()
