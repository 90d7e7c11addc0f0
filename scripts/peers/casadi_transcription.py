#!/usr/bin/env python3
"""Peer baseline (issue 15): ctbench's trajectory NLP written in CasADi and solved by IPOPT.

The NLP is the one of `algorithms::trajopt` (algorithms/src/trajopt/problem.rs, the direct
transcription of the paper's eq. 36), variable for variable and row for row, so that the two
optima can be compared to 1e-6 in cost:

- decision vector, knot `k < N`: `[q_k, qd_k, u_k, F_k]`; knot `N`: `[q_N, qd_N]` and, when
  the segment ends at rest, `[u_N, F_N]` (the same layout, so ctbench's initial guess is used
  as is);
- per interval `k = 0..N-1`: the position defect `q_{k+1} - q_k - dt qd_{k+1} = 0`; the
  impulse-form dynamics defect `dt (rnea(q_k, qd_k, (qd_{k+1} - qd_k)/dt) - S^T u_k -
  J_c(q_k)^T F_k) = 0` (semi-implicit Euler, eq. 3); the CWC `W_c(q_k) F_k <= 0` (eq. 6: eq. 37
  for Draco's planar sole, the 16-row rectangle cone for Valkyrie's 6-D soles);
  then the knot rows of `k + 1`: `phi(q_{k+1}) = 0` and one smooth obstacle row per obstacle,
  `g_o(f_y(q_{k+1})) >= 0` (algorithms/src/trajopt/obstacles.rs), except on the last interval of
  a rest end (there `q_N = q_{N-1}` through the defect, so they would repeat);
- the terminal rows: `J_c(q_N) qd_N = 0` (free end with `contact.terminal_velocity`); with the
  rest end the static equilibrium `S^T u_N + J_c(q_N)^T F_N - g(q_N) = 0` and `W_c(q_N) F_N <= 0`;
  the terminal output set `|f_y(q_N) - y^f| <= tol (1 - 1e-3)` (a ball, one row scaled by
  `1 / (2 tol)`, or with `goal_shape: box` the max-norm box), as algorithms::trajopt poses it;
- bounds: joint position and velocity limits at every knot, torque limits on every `u_k`, the
  start `x_0` fixed, `qd_N = 0` with the rest end;
- the margins of `settings.margins` as algorithms/src/trajopt/margins.rs poses them: the cone
  of the sole shrunk by `cop` with friction `friction_scale mu`, its rows bounded by
  `W_local f_min e_z`, finite joint limits moved inward by `joint_position` (never past the
  start), torques within `torque_use` of the effort limit;
- cost (eqs. 34-35): `sum_{k=0}^{N} (y^f - f_y(q_k))^T Q_y (.) + sum F^T Q_c F` (`F_0..F_N` with
  the rest end, `F_0..F_{N-1}` and `F_{N-1}` once more with the free end) `+ sum_{k<N} (x_0 -
  x_k)^T Q_x (.) + qd_N^T Q_v qd_N`, plus the wrench rate `sum (F_{k+1} - F_k)^T Q_r (.)` over
  the consecutive wrenches, from the problem's `previous_wrench` (the start's holding wrench,
  written by ctbench) to `F_0` first.

The staged plan (Algorithm 2, `--plan staged`, issue 26) is solved segment by segment with
ctbench's hand-over (algorithms/src/trajopt/mod.rs, `solve_staged`): the problem file holds each
segment as `staged_segment` poses it (settings, target, and with `handover: moving` its window:
knots `0..=m` aim at the waypoint, knot `m` lies in its set, the window ends at the next
waypoint at rest, and only knots `0..=m` are kept, costed by eq. 34 toward the waypoint as a
free-end segment); segment `i + 1` starts from this peer's own segment `i`'s last state, with its
last wrench as the wrench-rate join. Each segment's initial guess is ctbench's (from ctbench's
hand-over state) with its first knot set to this peer's start.

The dynamics and kinematics are CasADi `SX` expressions generated from the URDF through the
Pinocchio model tree (`pinocchio_casadi.py`: the pinned `pin` wheel has no `pinocchio.casadi`),
checked against Pinocchio's numbers at every run (`model_check_error`). A floating base
(Valkyrie's `base: spatial`) is ctbench's chain of six one-DoF joints (`peer_model.load_model`),
the expressions take `q` in ctbench's joint order, and a rectangular contact's pose error is
`[p - p_d; log3(R R_d^T)]` as robots/src/contact.rs writes it (`rotation_error`: `log3` smooth
near the identity). IPOPT (the one CasADi
ships, with MUMPS) gets the exact Hessian of the Lagrangian from CasADi and ctbench's options:
`tol`, `constr_viol_tol`, `max_iter`, `hessian_approximation`.

Usage (the harness's `peers` stage calls it):

    python casadi_transcription.py PROBLEM.json --plan segment --out RESULT.json [--repeats R]

PROBLEM.json is written by the stage from the run's resolved problem (robot, contacts, output,
obstacles, start state, target, settings, initial guess). RESULT.json holds the status,
iterations, cost, constraint violation, the one-time setup time (expressions and solver) apart
from each solve's time, the part of each solve spent in CasADi's function evaluations
(`callback_seconds`, the rest is IPOPT's own), and the trajectory per knot.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ctbench_models import cone_local_matrix  # noqa: E402
from obstacle_rows import row_value, super_ellipse  # noqa: E402
from peer_model import joint_bounds, limits, load_model, run_peer_cli, weight  # noqa: E402
from pinocchio_casadi import CasadiModel, check_against_pinocchio  # noqa: E402

GOAL_BACKOFF = 1e-3  # the terminal set's back-off (algorithms/src/trajopt/problem.rs)
# algorithms::trajopt::Margins' defaults (no margin).
MARGINS_OFF = {"cop": 0.0, "friction_scale": 1.0, "min_normal_force": 0.0, "joint_position": 0.0, "torque_use": 1.0}
EVALS = 21  # evaluations per derivative callback timed at the solution


def cone_local(c: dict, margins: dict) -> np.ndarray:
    """The planning cone in the contact frame (robots/src/contact.rs, `WrenchCone::local_matrix`
    of `shrunk(friction_scale, cop)`, algorithms/src/trajopt/margins.rs): the planar sole's 4
    rows over `[f_x, f_z, tau_y]`, or the rectangular sole's 16 over `[f; tau]`."""
    if c["cone"] not in ("planar", "rectangle"):
        raise SystemExit(f"casadi peer: cone '{c['cone']}' is not supported")
    half_width = c["half_width"] - margins["cop"] if c["cone"] == "rectangle" else None
    return cone_local_matrix(c["cone"], c["friction"] * margins["friction_scale"],
                             c["half_length"] - margins["cop"], half_width)


def normal_axis(c: dict) -> int:
    """The normal force's index in the local wrench (`WrenchCone::normal_axis`)."""
    return 1 if c["cone"] == "planar" else 2


def rotation_error(r):
    """`log3(r)` near the identity (robots/src/spatial.rs): `vee(r - r^T) / 2` times
    `theta / sin(theta) = asin(s) / s`, `s = sin(theta)`, by its series to `s^4` (smooth at 0,
    where CasADi cannot differentiate `acos`; against ctbench's exact value the error is below
    `theta^6 / 10`, and ctbench itself drops the factor below 1e-6 rad)."""
    v = 0.5 * ca.vertcat(r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1])
    s2 = ca.dot(v, v)
    return v * (1.0 + s2 / 6.0 + 3.0 * s2 * s2 / 40.0)


class Transcription:
    """The expressions of one plan's NLP."""

    def __init__(self, cm: CasadiModel, prob: dict, plan: dict):
        self.cm = cm
        model = cm.model
        robot = prob["robot"]
        s = plan["settings"]
        self.margins = {**MARGINS_OFF, **s.get("margins", {})}
        self.nv = nv = cm.nv
        self.actuated = robot["actuated"]
        self.nu = nu = len(self.actuated)
        self.contacts = prob["contacts"]
        self.nc = nc = sum(3 if c["cone"] == "planar" else 6 for c in self.contacts)
        self.frames = [model.getFrameId(c["frame"]) for c in self.contacts]
        self.cones = [cone_local(c, self.margins) for c in self.contacts]
        self.nw = sum(w.shape[0] for w in self.cones)
        # The cone rows' upper bounds `W_local f_min e_z` (normal axis 1 of a planar wrench).
        self.cone_upper = np.concatenate([w[:, normal_axis(c)] * self.margins["min_normal_force"]
                                          for c, w in zip(self.contacts, self.cones)])
        out = prob["output"]
        self.out_frame = model.getFrameId(out["frame"])
        self.axes = out["axes"]
        self.ny = ny = len(self.axes)
        self.n = n = s["knots"]
        self.dt = s["dt"]
        self.rest = s["end"] == "rest"
        self.terminal_velocity = s["contact"]["terminal_velocity"] and not self.rest
        self.terminal_tolerance = s.get("terminal_tolerance")
        self.goal_shape = s.get("goal_shape", "ball")
        self.previous_wrench = plan.get("previous_wrench")
        self.x0 = np.asarray(plan["x0"], dtype=float)
        self.target = np.asarray(plan["target"], dtype=float)
        # The output cost's target per knot; a window's hand-over set (knot, waypoint, tol).
        self.targets = [self.target] * (n + 1)
        self.window = plan.get("window")
        if self.window:
            m = self.window["knot"]
            self.targets[:m + 1] = [np.asarray(self.window["waypoint"], dtype=float)] * (m + 1)
        self.qy = weight(s["q_y"], ny)
        self.qc = weight(s["q_c"], nc)
        self.qx = weight(s["q_x"], 2 * nv)
        self.qv = weight(s["q_v"], nv)
        self.qr = weight(s.get("q_wrench_rate", 0.0), nc)
        self.obstacles = smooth_obstacles(prob["obstacles"], s["obstacles"], ny)
        self.stride = 2 * nv + nu + nc
        self.nvar = n * self.stride + 2 * nv + (nu + nc if self.rest else 0)
        self.robot = robot
        self.prob, self.plan = prob, plan
        self.qsym = ca.SX.sym("q", self.nv)

    # Index helpers (problem.rs, `Layout`).
    def q(self, k):
        return k * self.stride

    def qd(self, k):
        return k * self.stride + self.nv

    def u(self, k):
        return k * self.stride + 2 * self.nv

    def f(self, k):
        return k * self.stride + 2 * self.nv + self.nu

    def contact_terms(self, q):
        """phi(q), J_c(q), W_c(q) (robots/src/contact.rs): a planar contact's rows x, z, pitch;
        a rectangular one's position and `log3` orientation error, all six Jacobian rows (world
        axes, linear first) and the cone over the world wrench turned into the sole's axes."""
        cm = self.cm
        phis, jacs, cones = [], [], []
        for c, fid, local in zip(self.contacts, self.frames, self.cones):
            R, p = cm.frame_placement(q, fid)
            Rd = ca.DM(np.asarray(c["target_rotation"]))
            pd = ca.DM(np.asarray(c["target_translation"]))
            r = R @ Rd.T
            jac = cm.frame_jacobian_world(q, fid)
            rt = R.T
            if c["cone"] == "planar":
                phis += [p[0] - pd[0], p[2] - pd[2], ca.atan2(r[0, 2], r[0, 0])]
                jacs.append(jac[[0, 2, 4], :])
                to_local = ca.vertcat(
                    ca.horzcat(rt[0, 0], rt[0, 2], 0),
                    ca.horzcat(rt[2, 0], rt[2, 2], 0),
                    ca.horzcat(0, 0, 1),
                )
            else:
                phis += [p - pd, rotation_error(r)]
                jacs.append(jac)
                to_local = ca.diagcat(rt, rt)
            cones.append(ca.DM(local) @ to_local)
        return ca.vertcat(*phis), ca.vertcat(*jacs), ca.diagcat(*cones)

    def output(self, q):
        _, p = self.cm.frame_placement(q, self.out_frame)
        return ca.vertcat(*[p[a] for a in self.axes])

    def actuation(self, u):
        tau = [ca.SX(0)] * self.nv
        for a, j in enumerate(self.actuated):
            tau[j] = u[a]
        return ca.vertcat(*tau)

    def knot_rows(self, q):
        phi, _, _ = self.contact_terms(q)
        y = self.output(q)
        return ca.vertcat(phi, *[o(y) for o in self.obstacles])

    def build(self):
        """(w, cost, g, lbg, ubg, lbw, ubw) in SX."""
        nv, nu, nc, n, dt = self.nv, self.nu, self.nc, self.n, self.dt
        w = ca.SX.sym("w", self.nvar)
        # One SX function per kind of row, called on every knot (expanded into the graph).
        qs, qds, us, fs, qd1 = (ca.SX.sym(s, d) for s, d in
                                (("q", nv), ("qd", nv), ("u", nu), ("f", nc), ("qd1", nv)))
        phi, jc, wc = self.contact_terms(qs)
        rnea = self.cm.rnea(qs, qds, (qd1 - qds) / dt)
        defect = dt * (rnea - self.actuation(us) - jc.T @ fs)
        interval = ca.Function("interval", [qs, qds, us, fs, qd1], [defect, wc @ fs])
        knot = ca.Function("knot", [qs], [self.knot_rows(qs)])
        outf = ca.Function("output", [qs], [self.output(qs)])
        grav = self.cm.rnea(qs, ca.SX.zeros(nv), ca.SX.zeros(nv))
        rest_rows = ca.Function(
            "rest", [qs, us, fs], [self.actuation(us) + jc.T @ fs - grav, wc @ fs]
        )
        tvel = ca.Function("tvel", [qs, qds], [jc @ qds])
        no = len(self.obstacles)

        g, lbg, ubg = [], [], []

        def rows(expr, lo, hi):
            g.append(expr)
            m = expr.shape[0]
            lbg.extend([lo] * m if np.isscalar(lo) else lo)
            ubg.extend([hi] * m if np.isscalar(hi) else hi)

        seg = lambda a, m: w[a:a + m]  # noqa: E731
        for k in range(n):
            qk, qdk = seg(self.q(k), nv), seg(self.qd(k), nv)
            q1, qd1k = seg(self.q(k + 1), nv), seg(self.qd(k + 1), nv)
            rows(q1 - qk - dt * qd1k, 0.0, 0.0)
            d, c = interval(qk, qdk, seg(self.u(k), nu), seg(self.f(k), nc), qd1k)
            rows(d, 0.0, 0.0)
            rows(c, -np.inf, self.cone_upper)
            if not (self.rest and k + 1 == n):
                rows(knot(q1), [0.0] * nc + [0.0] * no, [0.0] * nc + [np.inf] * no)
        qn, qdn = seg(self.q(n), nv), seg(self.qd(n), nv)
        if self.terminal_velocity:
            rows(tvel(qn, qdn), 0.0, 0.0)
        if self.rest:
            e, c = rest_rows(qn, seg(self.u(n), nu), seg(self.f(n), nc))
            rows(e, 0.0, 0.0)
            rows(c, -np.inf, self.cone_upper)
        # algorithms::trajopt's Terminal, then a window's hand-over set (the same rows).
        if self.terminal_tolerance is not None:
            rows(*self.output_set(outf(qn), self.target, self.terminal_tolerance))
        if self.window:
            m = self.window["knot"]
            rows(*self.output_set(outf(seg(self.q(m), nv)), self.targets[m], self.window["tolerance"]))
        cost = self.cost(w, outf)
        lbw, ubw = np.zeros(self.nvar), np.zeros(self.nvar)
        r = self.robot
        q_lo, q_hi = joint_bounds(limits(r["lower"], -1.0), limits(r["upper"], 1.0), self.x0[:nv],
                                  self.margins["joint_position"])
        for k in range(n + 1):
            lbw[self.q(k):self.q(k) + nv] = q_lo
            ubw[self.q(k):self.q(k) + nv] = q_hi
            lbw[self.qd(k):self.qd(k) + nv] = -limits(r["velocity"], 1.0)
            ubw[self.qd(k):self.qd(k) + nv] = limits(r["velocity"], 1.0)
            if k < n or self.rest:
                eff = limits(r["effort"], 1.0)[self.actuated] * self.margins["torque_use"]
                lbw[self.u(k):self.u(k) + nu] = -eff
                ubw[self.u(k):self.u(k) + nu] = eff
                lbw[self.f(k):self.f(k) + nc] = -np.inf
                ubw[self.f(k):self.f(k) + nc] = np.inf
        lbw[:2 * nv] = self.x0
        ubw[:2 * nv] = self.x0
        if self.rest:
            lbw[self.qd(n):self.qd(n) + nv] = 0.0
            ubw[self.qd(n):self.qd(n) + nv] = 0.0
        return w, cost, ca.vertcat(*g), np.asarray(lbg), np.asarray(ubg), lbw, ubw

    def output_set(self, y, target, tolerance):
        """`|y - target| <= tolerance (1 - 1e-3)`, as Terminal poses it: a ball (one row scaled by
        1 / (2 tolerance)) or a max-norm box. (expression, lower, upper)."""
        tol = tolerance * (1.0 - GOAL_BACKOFF)
        e = y - ca.DM(target)
        if self.goal_shape == "ball":
            return ca.dot(e, e) / (2.0 * tolerance), -np.inf, tol / 2.0
        return e, -tol, tol

    def cost(self, w, outf):
        """eqs. 34-35 with `Q_v` and the wrench rate (SegmentProblem::objective)."""
        nv, nc, n = self.nv, self.nc, self.n
        cost = 0
        for k in range(n + 1):
            e = self.targets[k] - outf(w[self.q(k):self.q(k) + nv])
            cost += ca.dot(self.qy * e, e)
            fk = k if (k < n or self.rest) else n - 1
            fv = w[self.f(fk):self.f(fk) + nc]
            cost += ca.dot(self.qc * fv, fv)
            if k == n:
                v = w[self.qd(k):self.qd(k) + nv]
                cost += ca.dot(self.qv * v, v)
            if k < n:
                ex = self.x0 - w[self.q(k):self.q(k) + 2 * nv]
                cost += ca.dot(self.qx * ex, ex)
        return cost + self.wrench_rate_cost(w)

    def kept_cost(self, x: np.ndarray) -> float:
        """A window's kept part `x` (knots `0..=m`) costed as a free-end segment of `m` intervals
        toward the waypoint (kept_cost in algorithms/src/trajopt/mod.rs)."""
        m = self.window["knot"]
        s = {**self.plan["settings"], "knots": m, "end": "free", "terminal_tolerance": None}
        kept = Transcription(self.cm, self.prob, {**self.plan, "settings": s,
                                                  "target": self.window["waypoint"], "window": None})
        w = ca.SX.sym("w", kept.nvar)
        outf = ca.Function("output", [self.qsym], [self.output(self.qsym)])
        return float(ca.Function("kept", [w], [kept.cost(w, outf)])(x[:kept.nvar]))

    def wrench_rate_cost(self, w):
        """`sum (F_{k+1} - F_k)^T Q_r (F_{k+1} - F_k)` over the consecutive wrenches, and from the
        wrench before the plan (`previous_wrench`) to the first (SegmentProblem::wrench_rate_cost)."""
        if not np.any(self.qr):
            return 0
        nc, n = self.nc, self.n
        wrenches = [w[self.f(k):self.f(k) + nc] for k in range(n + 1 if self.rest else n)]
        if self.previous_wrench is not None:
            wrenches.insert(0, ca.DM(self.previous_wrench))
        return sum(ca.dot(self.qr * (b - a), b - a) for a, b in zip(wrenches, wrenches[1:]))

    def knots(self, x: np.ndarray) -> dict:
        nv, nu, nc, n = self.nv, self.nu, self.nc, self.n
        out = {"q": [], "qd": [], "u": [], "f": []}
        for k in range(n + 1):
            out["q"].append(x[self.q(k):self.q(k) + nv].tolist())
            out["qd"].append(x[self.qd(k):self.qd(k) + nv].tolist())
            if k < n or self.rest:
                out["u"].append(x[self.u(k):self.u(k) + nu].tolist())
                out["f"].append(x[self.f(k):self.f(k) + nc].tolist())
        return out


def smooth_obstacles(obstacles: list, rule: dict, ny: int) -> list:
    """The rows g(y) of obstacles.rs (obstacle_rows.py), as functions of the output."""
    if not rule["enabled"]:
        return []
    rows = []
    for o in obstacles:
        centre, semi, p = super_ellipse(o, rule, ny, "casadi peer")
        rows.append(lambda y, centre=centre, semi=semi, p=p: row_value(y, centre, semi, p))
    return rows


def violation(g, lbg, ubg, x, lbw, ubw) -> float:
    """The max-norm violation of the rows and bounds."""
    v = np.concatenate([lbg - g, g - ubg, lbw - x, x - ubw, [0.0]])
    return float(np.max(v[np.isfinite(v)]))


def ipopt_solver(tr: Transcription):
    """The expressions of `tr` and IPOPT with ctbench's options: (solver, lbg, ubg, lbw, ubw)."""
    w, cost, g, lbg, ubg, lbw, ubw = tr.build()
    nlp = tr.plan["settings"]["nlp"]
    hessian = {"exact": "exact", "limited_memory": "limited-memory"}[nlp["hessian"]]
    opts = {
        "ipopt.tol": nlp["tolerance"],
        "ipopt.constr_viol_tol": nlp["constraint_violation_tolerance"],
        "ipopt.max_iter": int(nlp["max_iterations"]),
        "ipopt.hessian_approximation": hessian,
        "ipopt.print_level": int(nlp.get("print_level", 0)),
        "ipopt.sb": "yes",
        "print_time": False,
    }
    if hessian == "limited-memory":
        opts["ipopt.limited_memory_max_history"] = int(nlp["lbfgs_memory"])
    solver = ca.nlpsol("peer", "ipopt", {"x": w, "f": cost, "g": g}, opts)
    return solver, lbg, ubg, lbw, ubw


def run_ipopt(built, guess: np.ndarray) -> tuple:
    """One solve from `guess`: (solution, stats, solve seconds, callback seconds)."""
    solver, lbg, ubg, lbw, ubw = built
    t1 = time.perf_counter()
    sol = solver(x0=guess, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    seconds = time.perf_counter() - t1
    stats = solver.stats()
    # The time in CasADi's function evaluations (objective, rows, their derivatives, the
    # Hessian of the Lagrangian); the rest of a solve is IPOPT's own (linear algebra).
    callbacks = sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_"))
    return sol, stats, seconds, callbacks


def eval_seconds(solver, sol) -> dict:
    """One evaluation of the constraint Jacobian (with the rows) and of the Lagrangian's Hessian
    at the solution, median of EVALS (the harness times ctbench's callbacks the same way)."""
    x = np.asarray(sol["x"]).ravel()
    jac, hess = solver.get_function("nlp_jac_g"), solver.get_function("nlp_hess_l")
    lam = np.asarray(sol["lam_g"]).ravel()
    evals = {}
    for name, call in (("jacobian", lambda: jac(x, [])), ("hessian", lambda: hess(x, [], 1.0, lam))):
        ts = []
        for _ in range(EVALS):
            t2 = time.perf_counter()
            call()
            ts.append(time.perf_counter() - t2)
        evals[name] = float(np.median(ts))
    return evals


def checked_model(prob: dict) -> CasadiModel:
    return CasadiModel(load_model(prob["robot"], any_order=True), prob["robot"]["joints"])


def model_check(cm: CasadiModel, tr: Transcription) -> float:
    check = check_against_pinocchio(cm, tr.frames + [tr.out_frame])
    if check > 1e-9:
        raise SystemExit(f"casadi peer: the CasADi model differs from Pinocchio by {check:.3e}")
    return check


def solve(prob: dict, plan_name: str, repeats: int) -> dict:
    plan = next((p for p in prob["problems"] if p["plan"] == plan_name), None)
    if plan is None:
        raise SystemExit(f"casadi peer: no plan '{plan_name}' in the problem file")
    if plan.get("segments"):
        return solve_staged(prob, plan, repeats)
    t0 = time.perf_counter()
    cm = checked_model(prob)
    tr = Transcription(cm, prob, plan)
    built = ipopt_solver(tr)
    setup = time.perf_counter() - t0
    guess = np.asarray(plan["guess"], dtype=float)
    times, callbacks = [], []
    for _ in range(repeats):
        sol, stats, seconds, callback = run_ipopt(built, guess)
        times.append(seconds)
        callbacks.append(callback)
    x = np.asarray(sol["x"]).ravel()
    solver, lbg, ubg, lbw, ubw = built
    return {
        "solver": "casadi_ipopt",
        "plan": plan_name,
        "versions": {"casadi": ca.__version__, "pinocchio": pin.__version__},
        "status": stats["return_status"],
        "converged": bool(stats["success"]),
        "iterations": int(stats["iter_count"]),
        "cost": float(sol["f"]),
        "constraint_violation": violation(np.asarray(sol["g"]).ravel(), lbg, ubg, x, lbw, ubw),
        "setup_seconds": setup,
        "solve_seconds": times,
        "callback_seconds": callbacks,
        "eval_seconds": eval_seconds(solver, sol),
        "size": [int(tr.nvar), len(lbg)],
        "model_check_error": model_check(cm, tr),
        "dt": tr.dt,
        "knots": tr.knots(x),
    }


def solve_staged(prob: dict, plan: dict, repeats: int) -> dict:
    """The staged plan segment by segment with ctbench's hand-over (see the module's docs):
    each repeat solves the whole chain; setup is the expressions and solvers of its segments."""
    t0 = time.perf_counter()
    cm = checked_model(prob)
    setup = time.perf_counter() - t0
    totals, callbacks = [], []
    for rep in range(repeats):
        segments, total, callback = staged_chain(cm, prob, plan)
        if rep == 0:
            setup += sum(s.pop("setup_seconds") for s in segments)
            first = segments
        else:
            for s, t in zip(first, segments):
                s["solve_seconds"] += t["solve_seconds"]
        totals.append(total)
        callbacks.append(callback)
    segments = first
    failed = next((s for s in segments if not s["converged"]), None)
    return {
        "solver": "casadi_ipopt",
        "plan": plan["plan"],
        "versions": {"casadi": ca.__version__, "pinocchio": pin.__version__},
        "status": (failed or segments[-1])["status"],
        "converged": failed is None and len(segments) == len(plan["segments"]),
        "iterations": sum(s["iterations"] for s in segments),
        "cost": sum(s["cost"] for s in segments),
        "constraint_violation": max(s["constraint_violation"] for s in segments),
        "setup_seconds": setup,
        "solve_seconds": totals,
        "callback_seconds": callbacks,
        "model_check_error": model_check(cm, Transcription(cm, prob, {**plan, **plan["segments"][0]})),
        "dt": plan["settings"]["dt"],
        "segments": segments,
    }


def staged_chain(cm: CasadiModel, prob: dict, plan: dict) -> tuple:
    """One pass through the staged plan's segments: (segments, total solve s, callback s). Stops
    after the first segment that does not converge, as `solve_staged` does."""
    nv = cm.nv
    x0, previous = np.asarray(plan["x0"], dtype=float), plan.get("previous_wrench")
    out, total, callbacks = [], 0.0, 0.0
    for posed in plan["segments"]:
        t0 = time.perf_counter()
        tr = Transcription(cm, prob, {**posed, "x0": x0.tolist(), "previous_wrench": previous})
        built = ipopt_solver(tr)
        setup = time.perf_counter() - t0
        guess = np.asarray(posed["guess"], dtype=float)
        guess[:2 * nv] = x0
        sol, stats, seconds, callback = run_ipopt(built, guess)
        total += seconds
        callbacks += callback
        x = np.asarray(sol["x"]).ravel()
        _, lbg, ubg, lbw, ubw = built
        knots = tr.knots(x)
        cost = float(sol["f"])
        if tr.window:
            # Keep the knots up to the hand-over (a free-end segment toward the waypoint).
            m = tr.window["knot"]
            knots = {"q": knots["q"][:m + 1], "qd": knots["qd"][:m + 1],
                     "u": knots["u"][:m], "f": knots["f"][:m]}
            cost = tr.kept_cost(x)
        out.append({
            "status": stats["return_status"],
            "converged": bool(stats["success"]),
            "iterations": int(stats["iter_count"]),
            "cost": cost,
            "constraint_violation": violation(np.asarray(sol["g"]).ravel(), lbg, ubg, x, lbw, ubw),
            "setup_seconds": setup,
            "solve_seconds": [seconds],
            "knots": knots,
        })
        if not stats["success"]:
            break
        x0 = np.concatenate([knots["q"][-1], knots["qd"][-1]])
        previous = knots["f"][-1]
    return out, total, callbacks


def main() -> None:
    run_peer_cli(__doc__, solve)


if __name__ == "__main__":
    main()
