"""CasADi expressions of a Pinocchio model's kinematics and inverse dynamics.

The pinned PyPI wheel `pin==4.1.0` does not ship Pinocchio's CasADi bindings
(`pinocchio.casadi` is built only with `BUILD_WITH_CASADI_SUPPORT`, as in the conda-forge
package), so this module walks the model tree that `pinocchio.buildModelFromUrdf` builds (joint
types and axes, `jointPlacements`, `parents`, the fused `inertias`, the frames) and writes the
recursions in CasADi `SX`:

- forward kinematics `oMi = oMparent * jointPlacement * jointMotion(q_i)`;
- the recursive Newton-Euler algorithm (Featherstone, *Rigid Body Dynamics Algorithms*, Table
  5.1, in the joint frames as Pinocchio does): `v_i = iXp v_p + S_i qd_i`,
  `a_i = iXp a_p + S_i qdd_i + v_i x S_i qd_i`, `a_0 = -g`, `f_i = I_i a_i + v_i x* I_i v_i`,
  `tau_i = S_i^T f_i`, `f_p += pXi^* f_i`;
- the world-aligned frame velocity `[R (v + w x p); R w]` (Pinocchio's `LOCAL_WORLD_ALIGNED`,
  linear first), whose `qd`-Jacobian is the frame Jacobian.

Only one-degree-of-freedom joints are handled (revolute and prismatic, on an axis or
unaligned): ctbench's models are chains of them (`robots/src/model.rs`: `nq = nv`, its planar
and spatial bases too). The expressions take `q` in ctbench's joint order.
`check_against_pinocchio` compares every function with Pinocchio's own numbers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _joint_kind(jmodel) -> tuple[str, np.ndarray]:
    """('R' or 'P', unit axis) of a one-degree-of-freedom Pinocchio joint model."""
    name = jmodel.shortname()
    for kind, prefix in (("R", "JointModelR"), ("P", "JointModelP")):
        if name in (prefix + a for a in AXES):
            return kind, np.array(AXES[name[-1]])
    if name == "JointModelRevoluteUnaligned":
        return "R", np.asarray(jmodel.extract().axis).ravel()
    if name == "JointModelPrismaticUnaligned":
        return "P", np.asarray(jmodel.extract().axis).ravel()
    raise ValueError(f"joint model {name} is not a one-degree-of-freedom joint")


def _rotation(axis: np.ndarray, angle):
    """Rodrigues' formula, exact in SX."""
    k = ca.DM(axis)
    kx = ca.skew(k)
    return ca.DM.eye(3) + ca.sin(angle) * kx + (1 - ca.cos(angle)) * (kx @ kx)


class CasadiModel:
    """The recursions of one Pinocchio model (one-degree-of-freedom joints) in CasADi."""

    def __init__(self, model: pin.Model, order: list[str] | None = None):
        """`order`: the joint names in the order of the expressions' `q` (ctbench's joint order,
        which Pinocchio's depth-first one may differ from); default Pinocchio's."""
        if model.nq != model.nv:
            raise ValueError("only nq = nv models (chains of 1-DoF joints) are supported")
        self.model = model
        self.nv = model.nv
        names = [model.names[i] for i in range(1, model.njoints)]
        order = order or names
        if sorted(order) != sorted(names):
            raise ValueError(f"joint names {order} are not the model's {names}")
        # Pinocchio's velocity index of each coordinate of the expressions' q.
        self.pin_index = np.array([model.joints[model.getJointId(n)].idx_v for n in order])
        self.joints = []
        for i in range(1, model.njoints):
            kind, axis = _joint_kind(model.joints[i])
            placement = model.jointPlacements[i]
            inertia = model.inertias[i]
            self.joints.append(
                dict(
                    kind=kind,
                    axis=axis,
                    parent=model.parents[i],
                    idx=order.index(model.names[i]),
                    R=ca.DM(placement.rotation),
                    p=ca.DM(placement.translation),
                    mass=float(inertia.mass),
                    com=ca.DM(inertia.lever),
                    inertia=ca.DM(inertia.inertia),
                )
            )
        self.gravity = ca.DM(np.asarray(model.gravity.linear))

    def _local(self, j, qi):
        """parent_M_child = jointPlacement * jointMotion(q_i): (R, p)."""
        if j["kind"] == "R":
            return j["R"] @ _rotation(j["axis"], qi), j["p"]
        return j["R"], j["p"] + j["R"] @ (ca.DM(j["axis"]) * qi)

    def placements(self, q):
        """World placements (R, p) of every joint frame, index 0 the universe."""
        out = [(ca.DM.eye(3), ca.DM.zeros(3))]
        for j in self.joints:
            R, p = self._local(j, q[j["idx"]])
            Rp, pp = out[j["parent"]]
            out.append((Rp @ R, pp + Rp @ p))
        return out

    def frame_placement(self, q, frame_id: int):
        """World (R, p) of a frame."""
        frame = self.model.frames[frame_id]
        R, p = self.placements(q)[frame.parentJoint]
        return R @ ca.DM(frame.placement.rotation), p + R @ ca.DM(frame.placement.translation)

    def rnea(self, q, qd, qdd):
        """Inverse dynamics tau = M(q) qdd + b(q, qd), in SX."""
        n = len(self.joints)
        v = [None] * (n + 1)
        a = [None] * (n + 1)
        f = [None] * (n + 1)
        local = [None] * (n + 1)
        v[0] = (ca.SX.zeros(3), ca.SX.zeros(3))
        a[0] = (-self.gravity, ca.SX.zeros(3))
        for i, j in enumerate(self.joints, start=1):
            R, p = self._local(j, q[j["idx"]])
            local[i] = (R, p)
            ax = ca.DM(j["axis"])
            s = (ax, ca.DM.zeros(3)) if j["kind"] == "P" else (ca.DM.zeros(3), ax)
            vp, wp = v[j["parent"]]
            ap, alp = a[j["parent"]]
            # Motion transform to the child frame: w' = R^T w, v' = R^T (v - p x w).
            w = R.T @ wp + s[1] * qd[j["idx"]]
            vl = R.T @ (vp - ca.cross(p, wp)) + s[0] * qd[j["idx"]]
            al = R.T @ alp + s[1] * qdd[j["idx"]]
            ll = R.T @ (ap - ca.cross(p, alp)) + s[0] * qdd[j["idx"]]
            # + v x (S qd): [w x s_v + v x s_w; w x s_w] qd.
            ll = ll + (ca.cross(w, s[0]) + ca.cross(vl, s[1])) * qd[j["idx"]]
            al = al + ca.cross(w, s[1]) * qd[j["idx"]]
            v[i] = (vl, w)
            a[i] = (ll, al)
            # f = I a + v x* I v, with I a = [m (a - c x al); I_c al + c x m (a - c x al)].
            m, c, ic = j["mass"], j["com"], j["inertia"]

            def inertia_times(lin, ang):
                h = m * (lin - ca.cross(c, ang))
                return h, ic @ ang + ca.cross(c, h)

            ia = inertia_times(ll, al)
            iv = inertia_times(vl, w)
            f[i] = (ia[0] + ca.cross(w, iv[0]), ia[1] + ca.cross(w, iv[1]) + ca.cross(vl, iv[0]))
        tau = [None] * self.nv
        for i in range(n, 0, -1):
            j = self.joints[i - 1]
            fl, fn = f[i]
            ax = ca.DM(j["axis"])
            tau[j["idx"]] = ca.dot(ax, fl) if j["kind"] == "P" else ca.dot(ax, fn)
            parent = j["parent"]
            if parent > 0:
                R, p = local[i]
                pf = R @ fl
                pn = R @ fn + ca.cross(p, pf)
                f[parent] = (f[parent][0] + pf, f[parent][1] + pn)
        return ca.vertcat(*tau)

    def frame_velocity_world(self, q, qd, frame_id: int):
        """`[linear; angular]` velocity of a frame's origin in world axes (LOCAL_WORLD_ALIGNED)."""
        n = len(self.joints)
        v = [(ca.SX.zeros(3), ca.SX.zeros(3))] + [None] * n
        rot = [ca.DM.eye(3)] + [None] * n
        for i, j in enumerate(self.joints, start=1):
            R, p = self._local(j, q[j["idx"]])
            ax = ca.DM(j["axis"])
            vp, wp = v[j["parent"]]
            w = R.T @ wp + (ax * qd[j["idx"]] if j["kind"] == "R" else 0)
            vl = R.T @ (vp - ca.cross(p, wp)) + (ax * qd[j["idx"]] if j["kind"] == "P" else 0)
            v[i] = (vl, w)
            rot[i] = rot[j["parent"]] @ R
        frame = self.model.frames[frame_id]
        vl, w = v[frame.parentJoint]
        R = rot[frame.parentJoint]
        pf = ca.DM(frame.placement.translation)
        return ca.vertcat(R @ (vl + ca.cross(w, pf)), R @ w)

    def frame_jacobian_world(self, q, frame_id: int):
        """The 6 x nv LOCAL_WORLD_ALIGNED Jacobian of a frame, in SX of q."""
        qd = ca.SX.sym("qd_jac", self.nv)
        vel = self.frame_velocity_world(q, qd, frame_id)
        jac = ca.jacobian(vel, qd)
        # The velocity is linear in qd: the Jacobian does not depend on it.
        return ca.substitute(jac, qd, ca.SX.zeros(self.nv))


def check_against_pinocchio(cm: CasadiModel, frames: list[int], trials: int = 5, seed: int = 0) -> float:
    """Max abs difference of rnea, frame placements and world-aligned frame Jacobians against
    Pinocchio at random states."""
    model = cm.model
    data = model.createData()
    rng = np.random.default_rng(seed)
    q, qd, qdd = (ca.SX.sym(s, cm.nv) for s in ("q", "qd", "qdd"))
    outs = [cm.rnea(q, qd, qdd)]
    for fid in frames:
        R, p = cm.frame_placement(q, fid)
        outs += [ca.reshape(R, 9, 1), p, ca.reshape(cm.frame_jacobian_world(q, fid), -1, 1)]
    fun = ca.Function("check", [q, qd, qdd], outs)
    err = 0.0
    idx = cm.pin_index
    for _ in range(trials):
        qv, qdv, qddv = (rng.uniform(-1.0, 1.0, cm.nv) for _ in range(3))
        got = fun(qv, qdv, qddv)
        # Pinocchio's coordinates of the same state.
        qp, qdp, qddp = (np.empty(cm.nv) for _ in range(3))
        qp[idx], qdp[idx], qddp[idx] = qv, qdv, qddv
        ref = [pin.rnea(model, data, qp, qdp, qddp)[idx]]
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, qp)
        for fid in frames:
            m = data.oMf[fid]
            jac = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:, idx]
            ref += [m.rotation.reshape(-1, order="F"), m.translation, jac.reshape(-1, order="F")]
        for g, r in zip(got, ref):
            err = max(err, float(np.max(np.abs(np.asarray(g).ravel() - np.asarray(r).ravel()))))
    return err
