#!/usr/bin/env python3
"""Cross-check the project's rigid-body dynamics against Pinocchio and MuJoCo.

Run with the venv made by scripts/setup_venv.sh:

    PY=$(scripts/setup_venv.sh | tail -n1)
    $PY scripts/cross_check_dynamics.py --ctbench target/release/ctbench \
        [--robots draco_one_leg,valkyrie,talos_reduced,g1_29dof_rev_1_0] [--states 100] [--seed 0] \
        [--json-report FILE]

For every robot and every random state it calls `ctbench inspect --json` once and compares
the mass matrix M, the bias b = RNEA(q, qd, 0), the gravity vector RNEA(q, 0, 0), the COM
and its Jacobian, and per checked frame the world position, the world rotation, the 6 x nv
world-aligned Jacobian (linear rows first) and jdot_qd (classical acceleration of the frame
origin at qdd = 0, linear first) with Pinocchio and MuJoCo, which are also compared with
each other (third column); and the analytic RNEA derivatives dtau/dq and dtau/dqd at a random
qdd (robots::analytic) with Pinocchio's computeRNEADerivatives. Without --ctbench only the Pinocchio-vs-MuJoCo self-check runs.

The error of a quantity at one state is the norm-wise relative error
max|a - b| / max(max|b|, 1e-12) (b = the reference tool); the table shows the maximum over
states (and over frames, for frame quantities). A frame quantity is normalised by its largest
magnitude over all checked frames at that state (the norm-wise error of the stacked quantity),
since some frames have identically zero values (Draco's `body` has jdot_qd = 0).

With --ctbench the binary's description (`inspect --json` without --q) is also checked
against the URDF: base, root link, total mass, nq/nv, joint names and order of the base chain,
joint types/axes/limits, the frame names (every link, every fixed joint named differently
from its child link, and the catalogue's extra frames), and the placement of every frame.

With --ctbench, the contact dynamics themselves (Draco's sole, both Valkyrie soles;
--contact-states random configurations and torques, 20 by default): our constrained
accelerations and contact wrenches (`inspect --contact --tau`, the KKT solve of
`robots::discrete::constrained_forward_dynamics`) against MuJoCo's `mj_forward` with the soles
welded to the world at the sole centres, over the weld's impedance, time constant and
regularisation (see check_contact_dynamics: the floor at MuJoCo's stiffest weld is its
regularisation R; at R x 1e-4 the relative error is at most 1e-4 at rest, 1e-3 moving).

Tolerances: 1e-9 against Pinocchio, 1e-8 against MuJoCo (and between the two tools).
Exit status 1 if any check fails, 2 on misuse.

MuJoCo's model is built by scripts/ctbench_models.py (shared with scripts/replay_mujoco.py):
the URDF without geometry, every link a body, zero damping, tiny inertias as diaginertia.

Both tools are given the project's joint chain: the `spatial` base is six chained virtual
joints base_x, base_y, base_z (prismatic along world x, y, z), base_rz, base_ry, base_rx
(revolute, each in the frame of the previous one) on the URDF root link (a Pinocchio
JointModelComposite PX PY PZ RZ RY RX; six MuJoCo joints on the root body); `planar` is
base_x, base_z, base_ry; `none` keeps the URDF as it is (Draco's URDF has its own virtual
joints). Joints are matched by name, so the tools' coordinate orders do not matter.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import sys
import time
import zlib
from dataclasses import dataclass

import numpy as np

try:
    import mujoco
    import pinocchio as pin
except ImportError as exc:  # pragma: no cover - environment problem
    sys.exit(f"error: {exc}; run this script with the venv of scripts/setup_venv.sh")

from ctbench_models import (BASE_CHAINS, GRAVITY, REPO, CtbenchError, Urdf, add_frame_site,  # noqa: E402
                            ctbench_inspect, example_robot_data_dir, fmt_vec, joint_addresses, mat_quat,
                            mujoco_spec, parse_urdf, sole_from_collision_box)


TOL_PIN = 1e-9
TOL_MJ = 1e-8
TOL_PIN_MJ = 1e-8
TINY = 1e-12

PAIRS = (("ours", "pin"), ("ours", "mj"), ("pin", "mj"))
PAIR_TOL = {("ours", "pin"): TOL_PIN, ("ours", "mj"): TOL_MJ, ("pin", "mj"): TOL_PIN_MJ}
PAIR_LABEL = {("ours", "pin"): "ours-pin", ("ours", "mj"): "ours-mj", ("pin", "mj"): "pin-mj"}

WHOLE_BODY = ("mass_matrix", "bias", "gravity", "com", "com_jacobian")
PER_FRAME = ("position", "rotation", "jacobian", "jdot_qd")
# The analytic RNEA derivatives (robots::analytic, at a random qdd too) against Pinocchio's
# computeRNEADerivatives; MuJoCo has no analytic counterpart, so only ours-pin is compared.
DERIVATIVES = ("dtau_dq", "dtau_dqd")



# --------------------------------------------------------------------------------------
# Robot files and the catalogue
# --------------------------------------------------------------------------------------


@dataclass
class CatalogueEntry:
    urdf: str
    base: str
    frames: list
    extra_frames: callable = None  # Urdf -> {name: (link, translation, rotation)}


def catalogue():
    erd = example_robot_data_dir()
    return {
        "draco_one_leg": CatalogueEntry(
            urdf=os.path.join(REPO, "robots", "urdf", "draco_one_leg.urdf"), base="none",
            frames=["foot_sole", "body", "toe"]),
        "valkyrie": CatalogueEntry(
            urdf=os.path.join(REPO, "robots", "urdf", "valkyrie_simple.urdf"), base="spatial",
            frames=["leftSole", "rightSole", "leftPalm", "head"],
            extra_frames=lambda u: {"leftSole": sole_from_collision_box(u, "leftFoot"),
                                    "rightSole": sole_from_collision_box(u, "rightFoot")}),
        "talos_reduced": CatalogueEntry(
            urdf=os.path.join(erd, "robots", "talos_data", "robots", "talos_reduced.urdf"),
            base="spatial",
            frames=["left_sole_link", "right_sole_link", "gripper_left_base_link", "torso_2_link"]),
    }


def find_erd_urdf(name: str):
    robots = os.path.join(example_robot_data_dir(), "robots")
    for d in sorted(os.listdir(robots)):
        p = os.path.join(robots, d, "robots", name + ".urdf")
        if os.path.isfile(p):
            return p
        p = os.path.join(robots, d, "urdf", name + ".urdf")
        if os.path.isfile(p):
            return p
    return None


def urdf_frames(urdf: Urdf):
    """Frames the URDF itself defines: every link, and every fixed joint whose name differs
    from its child link's (placed at the child link frame). name -> (link, t, R)."""
    frames = {l: (l, np.zeros(3), np.eye(3)) for l in urdf.links}
    for j in urdf.joints:
        if j.type == "fixed" and j.name != j.child and j.name not in frames:
            frames[j.name] = (j.child, np.zeros(3), np.eye(3))
    return frames


# --------------------------------------------------------------------------------------
# Random states
# --------------------------------------------------------------------------------------


def sample_state(rng, joints):
    """joints: list of dicts with name/type/lower/upper, in the reference q order."""
    q = np.empty(len(joints))
    for i, j in enumerate(joints):
        lo, hi = j.get("lower"), j.get("upper")
        if j["name"] == "base_ry":
            lo, hi = -1.0, 1.0  # Euler pitch well inside +-pi/2
        elif j["type"] == "prismatic":
            lo = -1.0 if lo is None else max(lo, -1.0)
            hi = 1.0 if hi is None else min(hi, 1.0)
        else:
            lo = -math.pi if lo is None else max(lo, -math.pi)
            hi = math.pi if hi is None else min(hi, math.pi)
        if not lo < hi:  # a limit range outside the clip box: use the limits as they are
            lo, hi = j.get("lower"), j.get("upper")
        q[i] = rng.uniform(lo, hi)
    qd = rng.uniform(-2.0, 2.0, len(joints))
    qdd = rng.uniform(-5.0, 5.0, len(joints))
    return q, qd, qdd


# --------------------------------------------------------------------------------------
# Pinocchio
# --------------------------------------------------------------------------------------

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class PinocchioSide:
    def __init__(self, urdf_path, base, joint_names, frames, locked=None):
        """frames: list of (name, link, t, R or None); t is None -> use the URDF frame.
        locked: {joint: value} (an experiment's `robot.locked`), fused by pin.buildReducedModel
        at that value, as `robots::model` fuses a locked joint into a fixed one."""
        chain = BASE_CHAINS[base]
        if chain:
            comp = pin.JointModelComposite()
            makers = {"base_x": pin.JointModelPX, "base_y": pin.JointModelPY, "base_z": pin.JointModelPZ,
                      "base_rz": pin.JointModelRZ, "base_ry": pin.JointModelRY, "base_rx": pin.JointModelRX}
            for name, _, _ in chain:
                comp.addJoint(makers[name]())
            model = pin.buildModelFromUrdf(urdf_path, comp, "ctbench_base")
        else:
            model = pin.buildModelFromUrdf(urdf_path)
        if locked:
            qref = pin.neutral(model)
            for name, value in locked.items():
                if not model.existJointName(name) or model.joints[model.getJointId(name)].nq != 1:
                    raise RuntimeError(f"locked joint {name} is not a one-coordinate joint of Pinocchio's model")
                qref[model.joints[model.getJointId(name)].idx_q] = float(value)
            model = pin.buildReducedModel(model, [model.getJointId(n) for n in locked], qref)
        if not np.allclose(model.gravity.linear, GRAVITY, rtol=0, atol=0):
            raise RuntimeError(f"Pinocchio gravity is {model.gravity.linear}")

        # coordinate map: reference joint name -> (idx_q, nq, idx_v)
        coords = {}
        for jid in range(1, model.njoints):
            jm = model.joints[jid]
            jname = model.names[jid]
            if chain and jid == 1:
                for k, (bname, _, _) in enumerate(chain):
                    coords[bname] = (jm.idx_q + k, 1, jm.idx_v + k)
            else:
                if jm.nv != 1:
                    raise RuntimeError(f"unexpected Pinocchio joint {jname} ({jm.shortname()})")
                coords[jname] = (jm.idx_q, jm.nq, jm.idx_v)
        missing = [n for n in joint_names if n not in coords]
        extra = sorted(set(coords) - set(joint_names))
        if missing or extra:
            raise RuntimeError(f"joint sets differ: not in Pinocchio {missing}, only in Pinocchio {extra}")
        self.coords = [coords[n] for n in joint_names]
        self.vidx = np.array([c[2] for c in self.coords])
        self.derivative_model = self._chained_model(urdf_path, chain, locked, joint_names)

        self.frame_ids = {}
        for name, link, t, rot in frames:
            if t is None:
                if model.existFrame(name, pin.FrameType.BODY):
                    self.frame_ids[name] = model.getFrameId(name, pin.FrameType.BODY)
                elif model.existFrame(name):
                    self.frame_ids[name] = model.getFrameId(name)
                else:
                    raise RuntimeError(f"frame {name} not in Pinocchio's model")
            else:
                lf = model.getFrameId(link, pin.FrameType.BODY)
                if lf >= len(model.frames):
                    raise RuntimeError(f"link {link} not in Pinocchio's model")
                parent = model.frames[lf]
                placement = parent.placement * pin.SE3(np.asarray(rot, float), np.asarray(t, float))
                fid = model.addFrame(pin.Frame("ctbench:" + name, parent.parentJoint, lf, placement,
                                               pin.FrameType.OP_FRAME))
                self.frame_ids[name] = fid
        self.model = model
        self.data = [model.createData() for _ in range(3)]
        self.mass = float(sum(inert.mass for inert in model.inertias))

    @staticmethod
    def _chained_model(urdf_path, chain, locked, joint_names):
        """The same robot with the base chain as separate one-DoF joints (massless bodies),
        for computeRNEADerivatives: Pinocchio differentiates a joint's motion subspace as one
        rigid block, which a JointModelComposite of chained joints is not (its inner columns
        move each other), so its dtau/dq differs from the coordinate derivative on the base
        entries. Returns (model, data, [(idx_q, nq, idx_v) in joint_names order])."""
        model = pin.buildModelFromUrdf(urdf_path)
        if chain:
            base = pin.Model()
            makers = {"base_x": pin.JointModelPX, "base_y": pin.JointModelPY, "base_z": pin.JointModelPZ,
                      "base_rz": pin.JointModelRZ, "base_ry": pin.JointModelRY, "base_rx": pin.JointModelRX}
            parent = 0
            for name, _, _ in chain:
                parent = base.addJoint(parent, makers[name](), pin.SE3.Identity(), name)
                base.appendBodyToJoint(parent, pin.Inertia.Zero(), pin.SE3.Identity())
            fid = base.addFrame(pin.Frame("ctbench_base", parent, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
            model = pin.appendModel(base, model, fid, pin.SE3.Identity())
        if locked:
            qref = pin.neutral(model)
            for name, value in locked.items():
                qref[model.joints[model.getJointId(name)].idx_q] = float(value)
            model = pin.buildReducedModel(model, [model.getJointId(n) for n in locked], qref)
        model.gravity.linear = GRAVITY
        coords = {model.names[j]: (model.joints[j].idx_q, model.joints[j].nq, model.joints[j].idx_v)
                  for j in range(1, model.njoints)}
        return model, model.createData(), [coords[n] for n in joint_names]

    def rnea_derivatives(self, q, qd, qdd):
        model, data, coords = self.derivative_model
        qp, vp, ap = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
        for (iq, nq, iv), x, xd, xdd in zip(coords, q, qd, qdd):
            if nq == 2:  # continuous joint: (cos, sin)
                qp[iq], qp[iq + 1] = math.cos(x), math.sin(x)
            else:
                qp[iq] = x
            vp[iv], ap[iv] = xd, xdd
        dtau_dq, dtau_dv, _ = pin.computeRNEADerivatives(model, data, qp, vp, ap)
        vidx = np.array([c[2] for c in coords])
        ix = np.ix_(vidx, vidx)
        return np.array(dtau_dq)[ix], np.array(dtau_dv)[ix]

    def config(self, q, qd):
        qp = pin.neutral(self.model)
        vp = np.zeros(self.model.nv)
        for (iq, nq, iv), x, xd in zip(self.coords, q, qd):
            if nq == 2:  # continuous joint: (cos, sin)
                qp[iq], qp[iq + 1] = math.cos(x), math.sin(x)
            else:
                qp[iq] = x
            vp[iv] = xd
        return qp, vp

    def link_pose(self, link, q):
        """World pose (t, R) of URDF link `link` at reference configuration q."""
        m, d = self.model, self.data[2]
        qp, _ = self.config(q, np.zeros(len(q)))
        pin.framesForwardKinematics(m, d, qp)
        p = d.oMf[m.getFrameId(link, pin.FrameType.BODY)]
        return p.translation.copy(), p.rotation.copy()

    def frame_pose(self, name, q):
        m, d = self.model, self.data[2]
        qp, _ = self.config(q, np.zeros(len(q)))
        pin.framesForwardKinematics(m, d, qp)
        p = d.oMf[self.frame_ids[name]]
        return p.translation.copy(), p.rotation.copy()

    def evaluate(self, q, qd, qdd):
        m = self.model
        dk, dj, dd = self.data
        qp, vp = self.config(q, qd)
        zero = np.zeros(m.nv)
        ix = np.ix_(self.vidx, self.vidx)
        out = {}
        out["dtau_dq"], out["dtau_dqd"] = self.rnea_derivatives(q, qd, qdd)
        mm = pin.crba(m, dd, qp)
        mm = np.triu(mm) + np.triu(mm, 1).T
        out["mass_matrix"] = mm[ix]
        out["bias"] = pin.rnea(m, dd, qp, vp, zero).copy()[self.vidx]
        out["gravity"] = pin.computeGeneralizedGravity(m, dd, qp).copy()[self.vidx]
        out["com"] = pin.centerOfMass(m, dd, qp).copy()
        out["com_jacobian"] = pin.jacobianCenterOfMass(m, dd, qp).copy()[:, self.vidx]
        pin.forwardKinematics(m, dk, qp, vp, zero)
        pin.updateFramePlacements(m, dk)
        frames = {}
        for name, fid in self.frame_ids.items():
            acc = pin.getFrameClassicalAcceleration(m, dk, fid, LWA)
            jac = pin.computeFrameJacobian(m, dj, qp, fid, LWA)
            frames[name] = {
                "position": dk.oMf[fid].translation.copy(),
                "rotation": dk.oMf[fid].rotation.copy(),
                "jacobian": jac[:, self.vidx],
                "jdot_qd": np.concatenate([acc.linear, acc.angular]),
            }
        out["frames"] = frames
        return out


# --------------------------------------------------------------------------------------
# MuJoCo
# --------------------------------------------------------------------------------------


class MujocoSide:
    def __init__(self, urdf: Urdf, base, joint_names, frames):
        """frames: list of (name, link, t, R); the frame is a site on the link's body."""
        spec, self.inertia_notes = mujoco_spec(urdf, base)
        for name, link, t, rot in frames:
            add_frame_site(spec, name, link, t, rot)
        m = spec.compile()
        if not np.array_equal(m.opt.gravity, GRAVITY):
            raise RuntimeError(f"MuJoCo gravity is {m.opt.gravity}")
        self.qadr, self.dadr = joint_addresses(m, joint_names)
        self.site_ids = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ctbench:" + name)
                         for name, _, _, _ in frames}
        self.model, self.data = m, mujoco.MjData(m)
        self.mass = float(m.body_mass.sum())

    def evaluate(self, q, qd, qdd=None):
        m, d = self.model, self.data
        nv = m.nv
        d.qpos[:] = 0.0
        d.qvel[:] = 0.0
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = qd
        mujoco.mj_forward(m, d)
        ix = np.ix_(self.dadr, self.dadr)
        out = {}
        mm = np.zeros((nv, nv))
        mujoco.mj_fullM(m, d, mm)
        out["mass_matrix"] = mm[ix]
        out["bias"] = d.qfrc_bias[self.dadr].copy()
        out["com"] = d.subtree_com[0].copy()
        jc = np.zeros((3, nv))
        mujoco.mj_jacSubtreeCom(m, d, jc, 0)
        out["com_jacobian"] = jc[:, self.dadr]
        frames = {}
        qvel = d.qvel.copy()
        for name, sid in self.site_ids.items():
            jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            dp, dr = np.zeros((3, nv)), np.zeros((3, nv))
            pos = d.site_xpos[sid].copy()
            mujoco.mj_jacDot(m, d, dp, dr, pos, int(m.site_bodyid[sid]))
            frames[name] = {
                "position": pos,
                "rotation": d.site_xmat[sid].reshape(3, 3).copy(),
                "jacobian": np.vstack([jp, jr])[:, self.dadr],
                "jdot_qd": np.concatenate([dp @ qvel, dr @ qvel]),
            }
        out["frames"] = frames
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        out["gravity"] = d.qfrc_bias[self.dadr].copy()
        return out


# --------------------------------------------------------------------------------------
# The project's binary
# --------------------------------------------------------------------------------------


class CtbenchSide:
    def __init__(self, binary, robot, base, frames, env):
        self.binary, self.robot, self.base, self.frames, self.env = binary, robot, base, frames, env

    def run(self, extra):
        return ctbench_inspect(self.binary, self.robot, self.base, extra, self.env)

    def describe(self):
        return self.run([])

    def evaluate(self, q, qd, qdd):
        args = [f"--q={fmt_vec(q)}", f"--qd={fmt_vec(qd)}", f"--qdd={fmt_vec(qdd)}"]
        for f in self.frames:
            args += ["--frame", f]
        js = self.run(args)
        arr = lambda key, obj=js: np.array(obj[key], dtype=float)  # noqa: E731 (null -> nan)
        try:
            out = {k: arr(k) for k in WHOLE_BODY}
            out.update({k: arr(k, js["rnea_derivatives"]) for k in DERIVATIVES})
            by_name = {f["name"]: f for f in js["frames"]}
            out["frames"] = {}
            for name in self.frames:
                f = by_name[name]
                out["frames"][name] = {"position": arr("position", f), "rotation": arr("rotation", f),
                                       "jacobian": arr("jacobian", f), "jdot_qd": arr("jdot_qd", f)}
        except KeyError as exc:
            raise CtbenchError(f"ctbench inspect --json output lacks key {exc}")
        except (ValueError, TypeError) as exc:  # ragged or non-numeric arrays
            raise CtbenchError(f"ctbench inspect --json output is malformed: {exc}")
        return out


# --------------------------------------------------------------------------------------
# Comparison
# --------------------------------------------------------------------------------------

AXES = ("x", "y", "z")
TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")


def index_label(quantity, idx, joint_names):
    if quantity in ("mass_matrix",) + DERIVATIVES:
        return f"({joint_names[idx[0]]}, {joint_names[idx[1]]})"
    if quantity in ("bias", "gravity"):
        return joint_names[idx[0]]
    if quantity in ("com", "position"):
        return AXES[idx[0]]
    if quantity == "com_jacobian":
        return f"({AXES[idx[0]]}, {joint_names[idx[1]]})"
    if quantity == "rotation":
        return f"({idx[0]}, {idx[1]})"
    if quantity == "jacobian":
        return f"({TWIST[idx[0]]}, {joint_names[idx[1]]})"
    if quantity == "jdot_qd":
        return TWIST[idx[0]]
    return str(idx)


class Stat:
    """Worst norm-wise relative error of one quantity for one pair of tools, over states."""

    def __init__(self, tol):
        self.tol = tol
        self.max = 0.0
        self.worst = None
        self.n_fail = 0
        self.pattern = collections.Counter()  # index labels of entries over tolerance

    def add(self, a, b, quantity, state, frame, joint_names, scale=None):
        """scale: the normaliser max(max|b|, 1e-12); given for frame quantities, where it is
        taken over all checked frames at once (see compare_state)."""
        a, b = np.asarray(a, float), np.asarray(b, float)
        if a.shape != b.shape:
            err, idx, scale = math.inf, None, math.nan
        else:
            diff = np.abs(a - b)
            if scale is None:
                scale = max(float(np.max(np.abs(b))) if b.size else 0.0, TINY)
            if not np.all(np.isfinite(diff)):
                err = math.inf
                idx = np.unravel_index(int(np.argmax(~np.isfinite(diff))), diff.shape)
            else:
                idx = np.unravel_index(int(np.argmax(diff)), diff.shape) if diff.size else None
                err = float(diff[idx] / scale) if diff.size else 0.0
        if err > self.tol:
            self.n_fail += 1
            if idx is not None:
                bad = np.argwhere(~(np.abs(a - b) <= self.tol * scale))
                for ix in bad[:50]:
                    self.pattern[index_label(quantity, tuple(ix), joint_names)] += 1
        if err > self.max or self.worst is None:
            self.max = max(err, self.max)
            w = {"state": state, "rel_err": err}
            if frame is not None:
                w["frame"] = frame
            if idx is None:
                w["shapes"] = [list(a.shape), list(b.shape)]
            else:
                w.update(index=index_label(quantity, tuple(idx), joint_names),
                         a=float(a[idx]), b=float(b[idx]), scale=scale)
            if err >= self.max:
                self.worst = w

    def ok(self):
        return self.max <= self.tol

    def report(self):
        r = {"max_rel_err": self.max, "tol": self.tol, "ok": self.ok(), "states_over_tol": self.n_fail,
             "worst": self.worst}
        if self.pattern:
            r["entries_over_tol"] = dict(self.pattern.most_common(12))
        return r


def compare_state(stats, results, state, joint_names, frames):
    for pair in PAIRS:
        a_name, b_name = pair
        if a_name not in results or b_name not in results:
            continue
        a, b = results[a_name], results[b_name]
        for qty in WHOLE_BODY:
            stats[(qty, None, pair)].add(a[qty], b[qty], qty, state, None, joint_names)
        for qty in DERIVATIVES:
            if qty in a and qty in b:
                stats[(qty, None, pair)].add(a[qty], b[qty], qty, state, None, joint_names)
        # A frame quantity is normalised by its largest magnitude over all checked frames, i.e.
        # the norm-wise error of the stacked quantity of every frame, reported per frame. A
        # frame whose own value is identically zero (Draco's `body` has jdot_qd = 0: its origin
        # moves only along the prismatic base axes) would otherwise be divided by 1e-12 and
        # turn rounding noise (1e-16) into a failure.
        for qty in PER_FRAME:
            bs = [np.asarray(b["frames"][f][qty], float) for f in frames]
            scale = max([float(np.nanmax(np.abs(x))) for x in bs if x.size] + [TINY])
            for f in frames:
                stats[(qty, f, pair)].add(a["frames"][f][qty], b["frames"][f][qty], qty, state, f,
                                          joint_names, scale=scale)


# --------------------------------------------------------------------------------------
# Static checks of the binary's description against the URDF
# --------------------------------------------------------------------------------------


def static_checks(desc, urdf: Urdf, base, pin_side: PinocchioSide, extras, q_probe):
    """Compare `ctbench inspect --json` (no --q) with the URDF, Pinocchio and the catalogue.
    Returns a list of (check, ok, detail)."""
    checks = []

    def add(name, ok, detail=""):
        checks.append((name, bool(ok), detail))

    add("base", desc.get("base") == base, f"ours {desc.get('base')!r}, expected {base!r}")
    add("root_link", desc.get("root_link") == urdf.root, f"ours {desc.get('root_link')!r}, tree search {urdf.root!r}")
    add("urdf", os.path.realpath(desc.get("urdf", "")) == os.path.realpath(urdf.path),
        f"ours {desc.get('urdf')!r}")
    gv = np.array(desc.get("gravity_vector", [np.nan] * 3), float)
    add("gravity_vector", np.array_equal(gv, GRAVITY), f"ours {gv.tolist()}")
    mass = float(desc.get("mass", math.nan))
    add("mass", abs(mass - pin_side.mass) <= 1e-12 * pin_side.mass,
        f"ours {mass!r}, Pinocchio {pin_side.mass!r}")

    chain = BASE_CHAINS[base]
    expected = [dict(name=n, type=t, axis=list(a), lower=None, upper=None, velocity=None, effort=None,
                     actuated=False) for n, t, a in chain]
    by_name = {j.name: j for j in urdf.movable()}
    joints = desc.get("joints", [])
    names = [j.get("name") for j in joints]
    add("nq/nv", desc.get("nq") == desc.get("nv") == len(chain) + len(by_name),
        f"ours nq={desc.get('nq')} nv={desc.get('nv')}, expected {len(chain) + len(by_name)}")
    want = [n for n, _, _ in chain] + [j.name for j in urdf.movable()]
    add("joint names", sorted(names) == sorted(want) and names[:len(chain)] == want[:len(chain)],
        f"missing {sorted(set(want) - set(names))}, unexpected {sorted(set(names) - set(want))}")
    bad, notes = [], set()
    for j in joints:
        n = j.get("name")
        if n in by_name:
            u = by_name[n]
            ref = dict(type=u.type, lower=u.lower, upper=u.upper, velocity=u.velocity, effort=u.effort,
                       axis=u.axis, parent_link=u.parent, child_link=u.child)
        elif n in [c[0] for c in chain]:
            ref = next(e for e in expected if e["name"] == n)
            ref = {k: ref[k] for k in ("type", "axis")}
        else:
            continue
        for k, v in ref.items():
            got = j.get(k)
            if k == "type" and n in [c[0] for c in chain] and v == "revolute" and got == "continuous":
                # an unbounded revolute joint: both names describe the same base rotation
                notes.add("base rotations base_rz/ry/rx are typed 'continuous' (the spec says revolute; same joint)")
                continue
            if isinstance(v, list):
                same = got is not None and np.allclose(np.array(got, float), np.array(v) / np.linalg.norm(v),
                                                       rtol=0, atol=1e-12) or got == v
            elif isinstance(v, float):
                same = got is not None and abs(float(got) - v) <= 1e-12 * max(1.0, abs(v))
            else:
                same = got == v
            if not same:
                bad.append(f"{n}.{k}: ours {got!r}, URDF {v!r}")
    add("joint metadata", not bad, "; ".join(bad[:8]) + (f" (+{len(bad) - 8} more)" if len(bad) > 8 else ""))
    for note in sorted(notes):
        checks.append(("note", True, note))

    # Frame names: every link, every fixed joint named differently from its child, the extras.
    frames = desc.get("frames", [])
    fnames = [f.get("name") for f in frames]
    want_frames = set(urdf_frames(urdf)) | set(extras)
    dup = [n for n, c in collections.Counter(fnames).items() if c > 1]
    add("frame names", set(fnames) == want_frames and not dup,
        f"missing {sorted(want_frames - set(fnames))}, unexpected {sorted(set(fnames) - want_frames)}, "
        f"duplicated {dup}")

    # Frame placements (link + translation + rotation), composed in world at a random q, against
    # Pinocchio's frame of the same name, or for catalogue extras against our own derivation.
    worst, bad = 0.0, []
    m = pin_side.model
    for f in frames:
        name, link = f.get("name"), f.get("link")
        try:
            tl, rl = pin_side.link_pose(link, q_probe)
            t = np.array(f["placement"]["translation"], float)
            r = np.array(f["placement"]["rotation"], float)
        except Exception as exc:  # unknown link, malformed entry
            bad.append(f"{name}: {exc}")
            continue
        t_w, r_w = tl + rl @ t, rl @ r
        if name in extras:
            el, et, er = extras[name]
            tl2, rl2 = pin_side.link_pose(el, q_probe)
            ref_t, ref_r = tl2 + rl2 @ et, rl2 @ er
        elif m.existFrame(name):
            fid = m.getFrameId(name, pin.FrameType.BODY) if m.existFrame(name, pin.FrameType.BODY) \
                else m.getFrameId(name)
            d = pin_side.data[2]
            ref_t, ref_r = d.oMf[fid].translation.copy(), d.oMf[fid].rotation.copy()
        else:
            continue
        err = max(float(np.max(np.abs(t_w - ref_t))), float(np.max(np.abs(r_w - ref_r))))
        worst = max(worst, err)
        if not err <= 1e-9:
            bad.append(f"{name}: {err:.2e}")
    add("frame placements", not bad, f"max abs error {worst:.2e}" + (f"; bad: {', '.join(bad[:8])}" if bad else ""))
    return checks


# --------------------------------------------------------------------------------------
# The contact dynamics: our KKT solve against MuJoCo with the soles welded
# --------------------------------------------------------------------------------------

# The contacts of the catalogue robots (frame, cone kind), as their experiments have them.
CONTACTS = {"draco_one_leg": [("foot_sole", "planar")],
            "valkyrie": [("leftSole", "rectangle"), ("rightSole", "rectangle")]}
# The weld's impedance d (solimp dmin = dmax): MuJoCo's constraint force is the KKT force with
# the regularisation R = (1 - d) / d * diag(A) added to A = J M^-1 J^T, so the relative
# disagreement is about (1 - d) / d; 0.9999 is MuJoCo's largest (mjMAXIMP).
WELD_IMPEDANCES = (0.9, 0.99, 0.999, 0.9999)
WELD_TIMECONSTS = (0.02, 0.004)  # s: the reference acceleration's stiffness (no effect at phi = 0, v = 0)
# MuJoCo's regularisation is R = (1 - d) / d * diagApprox, diagApprox of a weld the bodies'
# body_invweight0 (computed once at qpos0); scaling invweight0 scales R and nothing else.
REG_SCALES = (1.0, 1e-2, 1e-4)
WELD_SETTINGS = ([(imp, WELD_TIMECONSTS[0], 1.0) for imp in WELD_IMPEDANCES]
                 + [(WELD_IMPEDANCES[-1], WELD_TIMECONSTS[1], 1.0)]
                 + [(WELD_IMPEDANCES[-1], WELD_TIMECONSTS[0], reg) for reg in REG_SCALES[1:]])
TOL_CONTACT = 1e-4  # at rest, at R x 1e-4 (see check_contact_dynamics)
TOL_MOVING = 1e-3  # moving, at R x 1e-4: a part that does not scale with R remains


def check_contact_dynamics(robot, args, env):
    """At random configurations (at rest) and random torques, our constrained accelerations and
    contact wrenches (`ctbench inspect --contact --tau`: the KKT solve of `M qdd + b = S^T u +
    J_c^T F`, `J_c qdd + Jdot_c qd = 0`) against MuJoCo's `mj_forward` with every sole welded to
    the world at its current pose (a site-to-site weld at the sole centre, so `phi = 0`), over
    the weld's impedance and time constant. MuJoCo's wrench is recovered from its constraint
    force, `J_c^T F = qfrc_constraint` (least squares, `J_c` the world-aligned site Jacobian).

    MuJoCo's soft constraint force is the KKT force with `A = J M^-1 J^T` regularised by
    `R = (1 - d) / d * diagApprox`, `diagApprox` of a weld its bodies' `body_invweight0`: the
    disagreement is linear in `(1 - d) / d` and stops at MuJoCo's largest impedance 0.9999
    (mjMAXIMP). Scaling `body_invweight0` (a runtime field that enters only R) by 1e-2 and 1e-4
    shows that this floor is the regularisation and nothing else: at rest the error falls
    with R. Moving (velocities in the null space of `J_c`, so the weld's reference acceleration
    is 0), a small part that does not fall with R remains (reported, bounded by TOL_MOVING)."""
    report = {"robot": robot, "ok": True, "errors": []}
    contacts = CONTACTS.get(robot)
    if contacts is None or not args.ctbench:
        return None
    desc = ctbench_inspect(args.ctbench, robot, None, [], env)
    base = desc["base"]
    urdf = parse_urdf(desc["urdf"])
    frames = {f["name"]: f for f in desc["frames"]}
    spec, _ = mujoco_spec(urdf, base)
    for name, _ in contacts:
        f = frames[name]
        add_frame_site(spec, name, f["link"], f["placement"]["translation"], f["placement"]["rotation"])
        spec.worldbody.add_site(name="weld:" + name)
        spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_SITE,
                          name1="ctbench:" + name, name2="weld:" + name)
    m = spec.compile()
    d = mujoco.MjData(m)
    joints = desc["joints"]
    names = [j["name"] for j in joints]
    qadr, dadr = joint_addresses(m, names)
    act = [i for i, j in enumerate(joints) if j["actuated"]]
    effort = np.array([joints[i]["effort"] or 100.0 for i in act])
    sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ctbench:" + n) for n, _ in contacts]
    wsites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "weld:" + n) for n, _ in contacts]
    # The world sites are moved at run time: a site made at its body's frame is flagged
    # `sameframe` and would ignore site_pos / site_quat.
    m.site_sameframe[wsites] = 0
    invweight0 = m.body_invweight0.copy()
    rows = [[0, 2, 4] if kind == "planar" else list(range(6)) for _, kind in contacts]
    rng = np.random.default_rng([args.seed, zlib.crc32(("contact:" + robot).encode())])
    results = collections.defaultdict(lambda: {"qdd": 0.0, "wrench": 0.0})
    t0 = time.time()
    for i in range(args.contact_states):
        q, qd_rand, _ = sample_state(rng, joints)
        u = rng.uniform(-0.2, 0.2, len(act)) * effort
        extra = [f"--q={fmt_vec(q)}", f"--tau={fmt_vec(u)}"] + sum((["--contact", f"{n}:{k}"] for n, k in contacts), [])
        # MuJoCo's Jacobians at q, for the wrench and for the null-space velocity.
        d.qpos[:] = 0.0
        d.qpos[qadr] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        jc = []
        for sid, r in zip(sites, rows):
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, sid)
            jc.append(np.vstack([jp, jr])[r][:, dadr])
        jc = np.vstack(jc)
        null = np.eye(len(names)) - np.linalg.pinv(jc) @ jc
        solved = {}
        for case, qd in (("rest", np.zeros(len(names))), ("moving", null @ qd_rand)):
            ours = ctbench_inspect(args.ctbench, robot, None, extra + [f"--qd={fmt_vec(qd)}"], env)
            qdd_ours = np.array(ours["constrained"]["qdd"])
            f_ours = np.array(ours["constrained"]["wrench"])
            for imp, tc, reg in WELD_SETTINGS:
                m.body_invweight0[:] = invweight0 * reg
                m.eq_solimp[:] = [imp, imp, 0.001, 0.5, 2.0]
                m.eq_solref[:] = [tc, 1.0]
                for sid, wid in zip(sites, wsites):
                    m.site_pos[wid] = d.site_xpos[sid]
                    m.site_quat[wid] = mat_quat(d.site_xmat[sid].reshape(3, 3))
                d.qpos[:] = 0.0
                d.qpos[qadr] = q
                d.qvel[:] = 0.0
                d.qvel[dadr] = qd
                d.qfrc_applied[:] = 0.0
                d.qfrc_applied[dadr[act]] = u
                mujoco.mj_forward(m, d)
                qdd_mj = d.qacc[dadr].copy()
                f_mj = np.linalg.lstsq(jc.T, d.qfrc_constraint[dadr], rcond=None)[0]
                solved[(case, imp, tc, reg)] = (qdd_mj, f_mj)
            # The error is linear in eps = (1 - d) / d: Richardson's extrapolation of the two
            # stiffest welds to eps = 0 (d = 1, beyond MuJoCo's mjMAXIMP) cancels that term.
            (e1, e2), tc = [(1 - x) / x for x in WELD_IMPEDANCES[-2:]], WELD_TIMECONSTS[0]
            a, b = solved[(case, WELD_IMPEDANCES[-2], tc, 1.0)], solved[(case, WELD_IMPEDANCES[-1], tc, 1.0)]
            solved[(case, 1.0, tc, 1.0)] = tuple((y2 * e1 - y1 * e2) / (e1 - e2) for y1, y2 in zip(a, b))
            for (c, imp, tc, reg), (qdd_mj, f_mj) in solved.items():
                if c != case:
                    continue
                key = (case, imp, tc, reg)
                results[key]["qdd"] = max(results[key]["qdd"],
                                          float(np.abs(qdd_ours - qdd_mj).max() / max(np.abs(qdd_ours).max(), TINY)))
                results[key]["wrench"] = max(results[key]["wrench"],
                                             float(np.abs(f_ours - f_mj).max() / max(np.abs(f_ours).max(), TINY)))
    print(f"{robot}: contact dynamics, {args.contact_states} random configurations and torques, "
          f"soles {', '.join(n for n, _ in contacts)} welded (site welds at the sole centres)")
    print(f"  {'case':<8}{'impedance d':>12}{'timeconst':>11}{'R scale':>9}{'qdd rel err':>14}"
          f"{'wrench rel err':>16}{'(1-d)/d':>10}")
    table = []
    for (case, imp, tc, reg), r in sorted(results.items(), key=lambda kv: (kv[0][0] != "rest", -kv[0][3], kv[0][1],
                                                                           -kv[0][2])):
        label = f"{imp:>12g}" if imp < 1 else f"{'-> 1':>12}"
        print(f"  {case:<8}{label}{tc:>11g}{reg:>9g}{r['qdd']:>14.2e}{r['wrench']:>16.2e}{(1 - imp) / imp:>10.1e}")
        table.append({"case": case, "impedance": imp, "timeconst": tc, "regularisation_scale": reg, **r})

    def worst(imp, reg, case="rest"):
        return max(max(r["qdd"], r["wrench"]) for (c, i, _, g), r in results.items()
                   if i == imp and g == reg and c == case)

    stiff = WELD_IMPEDANCES[-1]
    floor, scaled = worst(stiff, 1.0), worst(stiff, REG_SCALES[-1])
    moving = worst(stiff, REG_SCALES[-1], "moving")
    # At rest the disagreement must scale with MuJoCo's regularisation R: a hundredfold per step
    # of its scale (then nothing else is left), and be within the tolerance at the smallest.
    # Moving, a part that does not scale with R remains (reported; bounded by TOL_MOVING).
    ratio = worst(stiff, REG_SCALES[-2]) / max(scaled, TINY)
    ok = scaled <= TOL_CONTACT and 50.0 <= ratio <= 200.0 and moving <= TOL_MOVING
    report.update(ok=ok, table=table, seconds=round(time.time() - t0, 2))
    print(f"  {'PASS' if ok else 'FAIL'}: at d = {stiff} (MuJoCo's stiffest weld) the worst relative error is "
          f"{floor:.2e}: MuJoCo's regularisation R = (1-d)/d * invweight; it falls {ratio:.0f}x when R falls 100x, "
          f"to {scaled:.2e} at R x {REG_SCALES[-1]:g} (tolerance {TOL_CONTACT:.0e}); moving (qd in the null space "
          f"of J_c) {moving:.2e} there (tolerance {TOL_MOVING:.0e}); the time constant has no effect at phi = 0, "
          "J_c qd = 0")
    if not ok:
        report["errors"].append(f"contact dynamics: {scaled:.2e} at R x {REG_SCALES[-1]:g}, ratio {ratio:.0f}")
    return report


# --------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------


def fmt_err(stat):
    if stat is None:
        return "-"
    s = "inf" if math.isinf(stat.max) else f"{stat.max:.1e}"
    return s + ("" if stat.ok() else "!")


def check_robot(robot, args, cat, env):
    t0 = time.time()
    entry = cat.get(robot)
    report = {"robot": robot, "ok": True, "errors": []}
    tools = {}

    def fail(msg):
        report["ok"] = False
        report["errors"].append(msg)
        print(f"  ERROR: {msg}")

    # ---- describe the robot: from the binary if given, else from the catalogue
    desc = None
    base = args.base or (entry.base if entry else None)
    if args.ctbench:
        try:
            desc = CtbenchSide(args.ctbench, robot, base, [], env).describe()
        except CtbenchError as exc:
            fail(f"ctbench describe failed: {exc}")
            return report
        base = base or desc.get("base")
        # the catalogue says which file a robot is; the static checks compare the binary's
        urdf_path = entry.urdf if entry else desc.get("urdf")
    else:
        if entry is None:
            urdf_path = find_erd_urdf(robot)
            if urdf_path is None:
                fail(f"unknown robot {robot} (and no --ctbench to ask)")
                return report
            base = base or "spatial"
        else:
            urdf_path = entry.urdf
    urdf = parse_urdf(urdf_path)
    extras = entry.extra_frames(urdf) if entry and entry.extra_frames else {}
    uframes = urdf_frames(urdf)
    if entry:
        check_frames = list(entry.frames)
    else:  # unknown robot: the root link and up to three leaf links
        parents = {j.parent for j in urdf.joints}
        check_frames = [urdf.root] + [l for l in urdf.links if l not in parents][:3]

    # reference joint order: the binary's, else the base chain + URDF movable joints
    if desc is not None:
        joints = desc.get("joints", [])
    else:
        joints = [dict(name=n, type=t, lower=None, upper=None) for n, t, _ in BASE_CHAINS[base]]
        joints += [dict(name=j.name, type=j.type, lower=j.lower, upper=j.upper) for j in urdf.movable()]
    joint_names = [j["name"] for j in joints]

    # frame definitions for the tools: URDF frames by name; extras from the binary's JSON
    # placement (else from our own catalogue derivation)
    json_frames = {f["name"]: f for f in desc.get("frames", [])} if desc else {}
    pin_frames, mj_frames = [], []
    for name in check_frames:
        if name in uframes:
            link, t, r = uframes[name]
            pin_frames.append((name, link, None, None))
            mj_frames.append((name, link, t, r))
        elif name in json_frames:
            f = json_frames[name]
            link = f["link"]
            t = np.array(f["placement"]["translation"], float)
            r = np.array(f["placement"]["rotation"], float)
            pin_frames.append((name, link, t, r))
            mj_frames.append((name, link, t, r))
        elif name in extras:
            link, t, r = extras[name]
            pin_frames.append((name, link, t, r))
            mj_frames.append((name, link, t, r))
        else:
            fail(f"frame {name} is neither in the URDF nor in the binary's output")
            return report
    print(f"{robot}: {os.path.relpath(urdf.path) if urdf.path.startswith(REPO) else urdf.path}, "
          f"base {base}, root link {urdf.root}, nv {len(joint_names)}, frames {', '.join(check_frames)}")
    try:
        tools["pin"] = PinocchioSide(urdf.path, base, joint_names, pin_frames)
    except Exception as exc:
        fail(f"building the Pinocchio model failed: {exc}")
        return report
    report.update(urdf=urdf.path, base=base, root_link=urdf.root, nv=len(joint_names), joints=joint_names,
                  frames=check_frames, mass_pinocchio=tools["pin"].mass)
    try:
        mj_side = tools["mj"] = MujocoSide(urdf, base, joint_names, mj_frames)
    except Exception as exc:
        msg = f"MuJoCo cannot load this model unchanged: {' '.join(str(exc).split())}"
        if entry is not None:  # the catalogue robots must load
            fail(msg)
            return report
        # Another robot whose URDF MuJoCo rejects as is (e.g. go1's inertias violate the
        # triangle inequality): fixing it (balanceinertia) would change the model, so compare
        # with Pinocchio only, and say so.
        print(f"  WARNING: {msg}; comparing with Pinocchio only")
        report["mujoco_unavailable"] = msg
    else:
        if mj_side.inertia_notes:
            print(f"  note: MuJoCo given {len(mj_side.inertia_notes)} tiny inertias as diaginertia "
                  f"(same values): {', '.join(mj_side.inertia_notes)}")
        if abs(tools["pin"].mass - mj_side.mass) > 1e-12 * tools["pin"].mass:
            fail(f"total mass differs: Pinocchio {tools['pin'].mass!r}, MuJoCo {mj_side.mass!r}")
        report.update(mass_mujoco=mj_side.mass, mujoco_diaginertia_bodies=mj_side.inertia_notes)

    rng = np.random.default_rng([args.seed, zlib.crc32(robot.encode())])
    states = [sample_state(rng, joints) for _ in range(args.states)]
    report["states"] = {"q": [q.tolist() for q, _, _ in states], "qd": [qd.tolist() for _, qd, _ in states],
                        "qdd": [qdd.tolist() for _, _, qdd in states]}

    if desc is not None:
        checks = static_checks(desc, urdf, base, tools["pin"], extras, states[0][0] if states else
                               np.zeros(len(joints)))
        report["static_checks"] = [dict(check=c, ok=ok, detail=d) for c, ok, d in checks]
        for c, ok, d in checks:
            if not ok:
                fail(f"static check '{c}' failed: {d}")
            elif c == "note":
                print(f"  note: {d}")
        print(f"  static checks against the URDF: {sum(ok for c, ok, _ in checks if c != 'note')}/"
              f"{sum(c != 'note' for c, _, _ in checks)} pass (base, root link, mass, joints and "
              f"limits, frame names, placements of all {len(desc.get('frames', []))} frames)")
        tools["ours"] = CtbenchSide(args.ctbench, robot, base, check_frames, env)

    stats = collections.defaultdict(lambda: None)
    for pair in PAIRS:
        if all(t in tools for t in pair):
            for qty in WHOLE_BODY:
                stats[(qty, None, pair)] = Stat(PAIR_TOL[pair])
            if "mj" not in pair:
                for qty in DERIVATIVES:
                    stats[(qty, None, pair)] = Stat(PAIR_TOL[pair])
            for f in check_frames:
                for qty in PER_FRAME:
                    stats[(qty, f, pair)] = Stat(PAIR_TOL[pair])
    ours_failures = 0
    for i, (q, qd, qdd) in enumerate(states):
        results = {}
        for name, tool in tools.items():
            try:
                results[name] = tool.evaluate(q, qd, qdd)
            except CtbenchError as exc:
                ours_failures += 1
                if ours_failures <= 3:
                    fail(f"state {i}: {exc}")
        compare_state(stats, results, i, joint_names, check_frames)
    if ours_failures:
        fail(f"ctbench failed on {ours_failures} of {len(states)} states")

    # ---- table
    pairs = [p for p in PAIRS if all(t in tools for t in p)]
    header = f"  {'quantity':<14}" + "".join(f"{PAIR_LABEL[p]:>12}" for p in pairs) + "   worst frame"
    print(header)
    table = {}
    for qty in WHOLE_BODY + DERIVATIVES + PER_FRAME:
        frames_q = [None] if qty not in PER_FRAME else check_frames
        row, worst_frame, worst_val = [], "", -1.0
        table[qty] = {}
        for p in pairs:
            if stats[(qty, frames_q[0], p)] is None:  # a quantity this pair does not compare
                row.append(None)
                continue
            best = None
            per_frame = {}
            for f in frames_q:
                s = stats[(qty, f, p)]
                per_frame[f or "-"] = s.report()
                if best is None or s.max > best.max:
                    best = s
                    if f is not None and s.max > worst_val:
                        worst_val, worst_frame = s.max, f
            row.append(best)
            table[qty][PAIR_LABEL[p]] = per_frame if qty in PER_FRAME else per_frame["-"]
            if not best.ok():
                report["ok"] = False
        print(f"  {qty:<14}" + "".join(f"{fmt_err(s):>12}" for s in row) + f"   {worst_frame}")
    report["errors_table"] = table
    # details of failures
    for qty in WHOLE_BODY + DERIVATIVES + PER_FRAME:
        frames_q = [None] if qty not in PER_FRAME else check_frames
        for p in pairs:
            for f in frames_q:
                s = stats[(qty, f, p)]
                if s is None or s.ok():
                    continue
                w = s.worst
                where = f"{qty}" + (f"[{f}]" if f else "")
                detail = f"    {PAIR_LABEL[p]} {where}: {s.n_fail}/{len(states)} states over {s.tol:.0e}; " \
                         f"worst state {w['state']}"
                if "index" in w:
                    detail += f" at {w['index']}: {w['a']:.12g} vs {w['b']:.12g} (scale {w['scale']:.3g})"
                else:
                    detail += f" shape mismatch {w.get('shapes')}"
                if s.pattern:
                    detail += "; entries over tol (count): " + ", ".join(
                        f"{k} ({v})" for k, v in s.pattern.most_common(6))
                print(detail)
    report["seconds"] = round(time.time() - t0, 2)
    print(f"  {'PASS' if report['ok'] else 'FAIL'} ({len(states)} states, {report['seconds']} s; "
          f"tolerances: ours-pin {TOL_PIN:.0e}, ours-mj {TOL_MJ:.0e}, pin-mj {TOL_PIN_MJ:.0e}; "
          "'!' = over tolerance)")
    return report


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ctbench", help="path to the ctbench binary (omit: Pinocchio-vs-MuJoCo self-check only)")
    ap.add_argument("--robots", default="draco_one_leg,valkyrie,talos_reduced,g1_29dof_rev_1_0")
    ap.add_argument("--states", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--base", choices=sorted(BASE_CHAINS), help="override the catalogue's base for every robot")
    ap.add_argument("--json-report", help="write a detailed JSON report here")
    ap.add_argument("--contact-states", type=int, default=20,
                    help="random states of the contact-dynamics check (0: skip it)")
    args = ap.parse_args(argv)
    if args.states < 1:
        ap.error("--states must be >= 1")
    if args.ctbench:
        args.ctbench = os.path.abspath(args.ctbench)
        if not os.access(args.ctbench, os.X_OK):
            ap.error(f"{args.ctbench} is not an executable")

    env = dict(os.environ)
    env["EXAMPLE_ROBOT_DATA_DIR"] = example_robot_data_dir()
    cat = catalogue()
    reports = []
    for robot in [r.strip() for r in args.robots.split(",") if r.strip()]:
        reports.append(check_robot(robot, args, cat, env))
        print()
        if args.contact_states > 0:
            contact = check_contact_dynamics(robot, args, env)
            if contact is not None:
                reports.append(contact)
                print()
    ok = all(r["ok"] for r in reports)
    print("ALL PASS" if ok else "SOME CHECKS FAILED: " + ", ".join(r["robot"] for r in reports if not r["ok"]))
    if args.json_report:
        doc = {"ok": ok, "seed": args.seed, "states": args.states, "ctbench": args.ctbench,
               "tolerances": {PAIR_LABEL[p]: PAIR_TOL[p] for p in PAIRS},
               "versions": {"mujoco": mujoco.__version__, "pinocchio": pin.__version__, "numpy": np.__version__},
               "robots": reports}
        with open(args.json_report, "w") as fh:
            json.dump(doc, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
