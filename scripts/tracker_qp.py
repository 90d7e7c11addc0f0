"""The whole-body inverse-dynamics QP tracker of the MuJoCo replay (mode `qp`), in the manner
of TSID (Del Prete et al.), used by scripts/replay_mujoco.py.

Every control tick (every MuJoCo step), from the measured state `(q, qd)`, one dense QP in
`x = (qdd, tau, F)` (`nv + nu + nc` unknowns; proxsuite's dense ProxQP, warm-started from the
previous tick):

    min   w_a |qdd - qdd_des|^2 + w_f |F - F_ref|^2 + w_u |tau - u_ff|^2
    s.t.  M qdd - S^T tau - J_c^T F = -b                          (equations of motion, nv rows)
          J_c qdd = -Jdot_c qd - K_pc e_c - K_dc J_c qd           (stabilised contact, nc rows)
          W_c F <= 0                                              (the CWC, per contact)
          -effort <= tau <= effort                                (the URDF torque limits)

- `qdd_des = qdd_ref + K_p (q_ref - q) + K_d (qd_ref - qd)` on every coordinate, the floating
  base's virtual joints included (they are part of the state: a base pose error is corrected
  through the contact wrench), `K_p = omega^2`, `K_d = 2 zeta omega`, `omega = 2 pi --qp-hz`;
  `q_ref`, `qd_ref` linear between the knots, `qdd_ref = (qd_{k+1} - qd_k) / dt` of the
  current interval (0 in the hold), `F_ref = f_k` the planned wrench and `u_ff = u_k` the
  planned torque (the last knot's in the hold). `w_u` is a small regularisation toward the
  plan's torque; it makes the Hessian positive definite with `w_a, w_f > 0`.
- `M` is MuJoCo's `qM` (mj_fullM) and `b` its `qfrc_bias` (URDF joint damping is zeroed in the
  model), of the *nominal* model: in the mass variants of the replay the controller keeps the
  unscaled masses, as the plan does.
- `F` is the contact wrench at the contact frame (the sole centre) in world axes, the plan's
  convention: `[f_x, f_z, tau_y]` for a planar contact (rows x, z, pitch of the 6-D
  world-aligned site Jacobian `J = [jacp; jacr]`), `[f; tau]` for a rectangle contact (all six
  rows). `Jdot_c qd` is `mj_jacDot` times `qd` (the classical acceleration of the frame).
- The contact is an **equality** (rigid contact as the plan has it), Baumgarte-stabilised with
  `K_pc = omega_c^2`, `K_dc = 2 omega_c` (`omega_c = 2 pi --qp-contact-hz`); `e_c` is the
  frame's error against its planned pose: the position difference and the rotation vector of
  `R R_plan^T`, in world axes (rows selected as for `J`).
- The CWC is the plan's cone `W_local` (`replay_mujoco.cone_matrix`, the planned friction and
  sole, less `--qp-cop-inset` on every side of the sole) turned by the *measured* contact rotation as `robots::contact` does:
  `W_c = W_local blockdiag(R^T, R^T)` (for a planar contact, `R^T` restricted to x, z and the
  pitch row unchanged).
- If proxsuite does not return `PROXQP_SOLVED` (infeasible, or the iteration limit), the tick
  falls back to the joint-PD command of the `tracking` mode and the replay's `qp_failures`
  counts it.

With zero tracking error, `qdd_ref` and `f_k` consistent with `u_k` (the plan's dynamics
defect is zero) and the contact acceleration of the plan zero, the optimum is
`(qdd_ref, u_k, f_k)`. The NLP imposes the contact at position level at the knots, so on a
plan's knots `J_c qdd_ref + Jdot_c qd` is `O(dt)` and `tau` differs from `u_k` by that much
(scripts/test_replay.py measures it: on the CI segment, 0.11 N m, 5.6e-4 of the
largest torque).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import proxsuite

PLANAR_ROWS = [0, 2, 4]  # x, z, pitch of [jacp; jacr]


@dataclass(frozen=True)
class QPGains:
    """The QP's gains and weights (defaults from the study in scripts/tracker_study.py)."""
    kp_hz: float = 10.0  # tracking task's natural frequency
    zeta: float = 1.0
    contact_hz: float = 10.0  # Baumgarte frequency of the contact task
    w_acc: float = 1.0
    w_force: float = 1e-2
    w_tau: float = 1e-6
    cop_inset: float = 0.0  # the QP's soles are this much smaller on every side (m)


@dataclass
class Reference:
    """What the controller tracks at one tick (plan coordinates)."""
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    f: np.ndarray


def rotation_vector(r):
    """The rotation vector (axis times angle) of the rotation matrix r."""
    cos = np.clip((np.trace(r) - 1) / 2, -1.0, 1.0)
    angle = math.acos(cos)
    v = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return v if angle < 1e-8 else v * angle / math.sin(angle)


def rotated_cone(w_local, r, planar):
    """`W_local blockdiag(R^T, R^T)` (the planar cone: R^T on (x, z), the pitch row unchanged)."""
    if planar:
        rt = np.array([[r[0, 0], r[2, 0], 0.0], [r[0, 2], r[2, 2], 0.0], [0.0, 0.0, 1.0]])
        return w_local @ rt
    return np.hstack([w_local[:, :3] @ r.T, w_local[:, 3:] @ r.T])


class ContactKinematics:
    """Per tick, on the controller's model: `M`, `b`, and the stacked contact terms."""

    def __init__(self, m, dadr, sites, planar, planned):
        self.m, self.d = m, mujoco.MjData(m)
        self.dadr, self.sites, self.planar, self.planned = dadr, sites, planar, planned

    def update(self, qadr, q, qd):
        """Runs MuJoCo's position and velocity stages at (q, qd) (plan coordinates)."""
        d = self.d
        d.qpos[qadr] = q
        d.qvel[self.dadr] = qd
        mujoco.mj_fwdPosition(self.m, d)
        mujoco.mj_fwdVelocity(self.m, d)

    def mass_and_bias(self):
        mm = np.zeros((self.m.nv, self.m.nv))
        mujoco.mj_fullM(self.m, self.d, mm)
        ix = np.ix_(self.dadr, self.dadr)
        return mm[ix], self.d.qfrc_bias[self.dadr].copy()

    def contact(self, ci):
        """(J, Jdot qd, e, R) of contact ci, rows as the plan's wrench."""
        m, d, sid = self.m, self.d, self.sites[ci]
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, sid)
        jdp, jdr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacDot(m, d, jdp, jdr, d.site_xpos[sid], m.site_bodyid[sid])
        r = d.site_xmat[sid].reshape(3, 3).copy()
        p_plan, r_plan = self.planned[ci]
        jac = np.vstack([jp, jr])[:, self.dadr]
        jdot_qd = np.vstack([jdp, jdr])[:, self.dadr] @ d.qvel[self.dadr]
        err = np.concatenate([d.site_xpos[sid] - p_plan, rotation_vector(r @ r_plan.T)])
        rows = PLANAR_ROWS if self.planar[ci] else slice(None)
        return jac[rows], jdot_qd[rows], err[rows], r


class QPTracker:
    """The mode `qp` controller of one replay model (see the module doc)."""

    def __init__(self, rm, gains: QPGains, fallback):
        spec = rm.spec
        self.fallback, self.qadr = fallback, rm.qadr
        self.planar = [c.cone == "planar" for c in spec.contacts]
        self.kin = ContactKinematics(rm.m_control, rm.dadr, rm.sites, self.planar, rm.planned)
        # W_local: the planned friction, on the sole less `cop_inset` on every side.
        self.cones = rm.inset_cones(gains.cop_inset)
        self.nv, self.nu = len(spec.joints), len(spec.actuated)
        self.nc = sum(c.dim for c in spec.contacts)
        self.s_t = np.zeros((self.nv, self.nu))
        self.s_t[rm.act, np.arange(self.nu)] = 1.0
        n_cone = sum(len(w) for w in self.cones)
        big = 1e20  # proxsuite's infinite bound
        self.lower = np.clip(np.concatenate([np.full(n_cone, -big), -rm.effort]), -big, big)
        self.upper = np.clip(np.concatenate([np.zeros(n_cone), rm.effort]), -big, big)
        self.weights = np.concatenate([np.full(self.nv, gains.w_acc), np.full(self.nu, gains.w_tau),
                                       np.full(self.nc, gains.w_force)])
        self.hessian = np.diag(2 * self.weights)
        self.qp = dense_qp(self.nv + self.nu + self.nc, self.nv + self.nc, n_cone + self.nu)
        self.started = False
        self.failures = 0
        omega, omega_c = 2 * math.pi * gains.kp_hz, 2 * math.pi * gains.contact_hz
        self.kp, self.kd = omega ** 2, 2 * gains.zeta * omega
        self.kpc, self.kdc = omega_c ** 2, 2 * omega_c
        self.last = None  # (x, A, b, C) of the last solve, for the tests

    def problem(self, q, qd, ref: Reference):
        """(g, A, b, C) of the QP at the state (q, qd): the cost's linear term, the equalities
        `A x = b` and the inequality rows `C x` (bounds `lower <= C x <= upper`)."""
        kin = self.kin
        kin.update(self.qadr, q, qd)
        mass, bias = kin.mass_and_bias()
        terms = [kin.contact(ci) for ci in range(len(self.planar))]
        jac = np.vstack([t[0] for t in terms])
        a_c = -np.concatenate([t[1] + self.kpc * t[2] for t in terms]) - self.kdc * jac @ qd
        nv, nu, nc = self.nv, self.nu, self.nc
        a = np.zeros((nv + nc, nv + nu + nc))
        a[:nv, :nv], a[:nv, nv:nv + nu], a[:nv, nv + nu:] = mass, -self.s_t, -jac.T
        a[nv:, :nv] = jac
        b = np.concatenate([-bias, a_c])
        cones = [rotated_cone(w, t[3], p) for w, t, p in zip(self.cones, terms, self.planar)]
        c = np.zeros((len(self.lower), nv + nu + nc))
        c[:-nu, nv + nu:] = block_diag(cones)
        c[-nu:, nv:nv + nu] = np.eye(nu)
        qdd_des = ref.qdd + self.kp * (ref.q - q) + self.kd * (ref.qd - qd)
        target = np.concatenate([qdd_des, ref.u, ref.f])
        return -2 * self.weights * target, a, b, c

    def solve(self, q, qd, ref: Reference):
        """The QP's solution x, or None when proxsuite did not solve it."""
        g, a, b, c = self.problem(q, qd, ref)
        if self.started:
            self.qp.update(self.hessian, g, a, b, c, self.lower, self.upper)
        else:
            self.qp.init(self.hessian, g, a, b, c, self.lower, self.upper)
            self.started = True
        self.qp.solve()
        x = self.qp.results.x.copy()
        self.last = (x, a, b, c)
        ok = self.qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED and np.all(np.isfinite(x))
        return x if ok else None

    def command(self, q, qd, ref: Reference):
        """The actuated torques of this tick (the PD fallback's when the QP fails)."""
        x = self.solve(q, qd, ref)
        if x is None:
            self.failures += 1
            return self.fallback(q, qd, ref)
        return x[self.nv:self.nv + self.nu]


def dense_qp(n, n_eq, n_in):
    """proxsuite's dense QP, solved to 1e-10 (absolute) and warm-started from its last result."""
    qp = proxsuite.proxqp.dense.QP(n, n_eq, n_in)
    qp.settings.eps_abs = 1e-10
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 200
    qp.settings.verbose = False
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    return qp


def block_diag(blocks):
    rows, cols = sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols))
    r = c = 0
    for blk in blocks:
        out[r:r + blk.shape[0], c:c + blk.shape[1]] = blk
        r, c = r + blk.shape[0], c + blk.shape[1]
    return out
