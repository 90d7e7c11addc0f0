"""Shared model code of the Python checks: the URDF reader, the project's base joint chains,
the MuJoCo model of a robot as the Rust crate sees it, and the `ctbench inspect` call.

Used by scripts/cross_check_dynamics.py (the dynamics against Pinocchio and MuJoCo) and by
scripts/replay_mujoco.py (the replay of optimised trajectories with real contact), so that both
build MuJoCo's model the same way:

- the URDF without its visual and collision geometry (no meshes needed), with
  fusestatic="false" (every link stays a body; frames are sites on them),
  inertiafromgeom="false", no balanceinertia or mass/inertia bounds;
- zero joint damping, friction loss, armature and stiffness (the Rust model has none);
- inertias whose eigenvalues are below MuJoCo's 1e-15 (Valkyrie's 1e-7 kg IMU frames) passed as
  the same principal moments (diaginertia) instead of a full inertia, which MuJoCo accepts;
- the project's joint chain: the `spatial` base is six chained virtual joints base_x, base_y,
  base_z (prismatic along world x, y, z), base_rz, base_ry, base_rx (revolute, each in the frame
  of the previous one) on the URDF root link; `planar` is base_x, base_z, base_ry; `none` keeps
  the URDF as it is (Draco's URDF has its own virtual joints);
- locked joints (an experiment's `robot.locked`) removed and their bodies turned by the locked
  value, as `robots::model` fuses them.
"""

from __future__ import annotations

import collections
import json
import math
import os
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from cones import cone_local_matrix  # noqa: F401  (re-exported: the replay and the CasADi peer import it from here)

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - environment problem
    sys.exit(f"error: {exc}; run this script with the venv of scripts/setup_venv.sh")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GRAVITY = np.array([0.0, 0.0, -9.81])

BASE_CHAINS = {
    "spatial": [
        ("base_x", "prismatic", (1.0, 0.0, 0.0)),
        ("base_y", "prismatic", (0.0, 1.0, 0.0)),
        ("base_z", "prismatic", (0.0, 0.0, 1.0)),
        ("base_rz", "revolute", (0.0, 0.0, 1.0)),
        ("base_ry", "revolute", (0.0, 1.0, 0.0)),
        ("base_rx", "revolute", (1.0, 0.0, 0.0)),
    ],
    "planar": [
        ("base_x", "prismatic", (1.0, 0.0, 0.0)),
        ("base_z", "prismatic", (0.0, 0.0, 1.0)),
        ("base_ry", "revolute", (0.0, 1.0, 0.0)),
    ],
    "none": [],
}


def example_robot_data_dir() -> str:
    """The `.../cmeel.prefix/share/example-robot-data` directory of this interpreter."""
    candidates = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]] + sys.path
    for base in candidates:
        d = os.path.join(base, "cmeel.prefix", "share", "example-robot-data")
        if os.path.isdir(os.path.join(d, "robots")):
            return d
    sys.exit("error: example-robot-data not found in this Python's site-packages "
             "(install it with scripts/setup_venv.sh)")


def rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _floats(text, default):
    return [float(x) for x in text.split()] if text is not None else list(default)


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    xyz: list
    rpy: list
    axis: list
    lower: float | None
    upper: float | None
    velocity: float | None
    effort: float | None


@dataclass
class Urdf:
    path: str
    links: list
    joints: list
    root: str
    collision_boxes: dict = field(default_factory=dict)  # link -> [(xyz, rpy, size)]

    def movable(self):
        return [j for j in self.joints if j.type != "fixed"]


def parse_urdf(path: str) -> Urdf:
    root = ET.parse(path).getroot()
    links = [l.get("name") for l in root.findall("link")]
    joints = []
    for j in root.findall("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        limit = j.find("limit")

        def lim(key):
            if limit is None or limit.get(key) is None:
                return None
            return float(limit.get(key))

        jt = j.get("type")
        lower, upper = lim("lower"), lim("upper")
        if jt == "continuous":
            lower = upper = None
        joints.append(UrdfJoint(
            name=j.get("name"), type=jt,
            parent=j.find("parent").get("link"), child=j.find("child").get("link"),
            xyz=_floats(origin.get("xyz") if origin is not None else None, (0, 0, 0)),
            rpy=_floats(origin.get("rpy") if origin is not None else None, (0, 0, 0)),
            axis=_floats(axis.get("xyz") if axis is not None else None, (1, 0, 0)),
            lower=lower, upper=upper, velocity=lim("velocity"), effort=lim("effort")))
    children = {j.child for j in joints}
    roots = [l for l in links if l not in children]
    if len(roots) != 1:
        raise ValueError(f"{path}: expected one root link, found {roots}")
    boxes = collections.defaultdict(list)
    for l in root.findall("link"):
        for c in l.findall("collision"):
            box = c.find("geometry/box")
            if box is None:
                continue
            origin = c.find("origin")
            boxes[l.get("name")].append((
                _floats(origin.get("xyz") if origin is not None else None, (0, 0, 0)),
                _floats(origin.get("rpy") if origin is not None else None, (0, 0, 0)),
                _floats(box.get("size"), (0, 0, 0))))
    return Urdf(path=path, links=links, joints=joints, root=roots[0], collision_boxes=dict(boxes))


def sole_from_collision_box(urdf: Urdf, link: str):
    """Bottom centre of the link's (single) collision box: (link, translation, rotation)."""
    boxes = urdf.collision_boxes.get(link, [])
    if len(boxes) != 1:
        raise ValueError(f"{link}: expected one collision box, found {len(boxes)}")
    xyz, rpy, size = boxes[0]
    rot = rpy_matrix(rpy)
    return link, np.array(xyz) + rot @ np.array([0.0, 0.0, -size[2] / 2]), rot



# --------------------------------------------------------------------------------------
# MuJoCo
# --------------------------------------------------------------------------------------


def mat_quat(rot) -> np.ndarray:
    """A rotation matrix as MuJoCo's unit quaternion (w, x, y, z)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(np.asarray(rot, float).reshape(9)))
    return quat


def fix_tiny_inertias(spec):
    """MuJoCo rejects a full inertia with an eigenvalue below mjMINVAL (1e-15) (Valkyrie's
    1e-7 kg IMU frames have 3e-22 kg m^2). Give such bodies the same inertia as principal
    moments + principal axes (diaginertia/iquat), which MuJoCo accepts for bodies without
    degrees of freedom: the inertia is unchanged, only its encoding differs. Returns the names
    of the bodies changed."""
    notes = []
    for b in spec.bodies:
        fi = np.asarray(b.fullinertia, float)
        if np.isnan(fi[0]):
            continue
        inertia = np.array([[fi[0], fi[3], fi[4]], [fi[3], fi[1], fi[5]], [fi[4], fi[5], fi[2]]])
        evals, evecs = np.linalg.eigh(inertia)
        if evals.min() >= 1e-13:
            continue
        if np.count_nonzero(fi[3:]) == 0:
            b.inertia = fi[:3]
        else:
            if np.linalg.det(evecs) < 0:
                evecs[:, 0] = -evecs[:, 0]
            q_new = np.zeros(4)
            mujoco.mju_mulQuat(q_new, np.asarray(b.iquat, float), mat_quat(evecs))
            b.iquat = q_new
            b.inertia = evals
        b.fullinertia = [np.nan] * 6
        notes.append(b.name)
    return notes


def lock_joints(spec, locked):
    """Removes each joint of `locked` ({name: value}) and turns (revolute) or moves (prismatic)
    its body by the value about or along the joint axis, which MuJoCo's URDF import places at
    the body origin: the child frame becomes `origin * joint(value)`, as `robots::model` fuses a
    locked joint into a fixed one."""
    for name, value in (locked or {}).items():
        joint = spec.joint(name)
        if joint is None:
            raise RuntimeError(f"locked joint {name} is not in the MuJoCo model")
        if np.any(np.asarray(joint.pos, float) != 0.0):
            raise RuntimeError(f"locked joint {name} is not at its body's origin")
        body = joint.parent
        axis = np.asarray(joint.axis, float)
        axis = axis / np.linalg.norm(axis)
        quat = np.asarray(body.quat, float)
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            turn = np.zeros(4)
            mujoco.mju_axisAngle2Quat(turn, axis, float(value))
            new = np.zeros(4)
            mujoco.mju_mulQuat(new, quat, turn)
            body.quat = new
        elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, quat / np.linalg.norm(quat))
            body.pos = np.asarray(body.pos, float) + rot.reshape(3, 3) @ axis * float(value)
        else:
            raise RuntimeError(f"locked joint {name}: only hinge and slide joints can be locked")
        spec.delete(joint)


def mujoco_spec(urdf: Urdf, base: str, locked=None):
    """The MuJoCo spec of the URDF as the Rust model sees it (see the module doc): no geometry,
    zero damping, the base chain on the root link, locked joints removed. Returns
    (spec, names of the bodies given diaginertia)."""
    root = ET.parse(urdf.path).getroot()
    for link in root.findall("link"):
        # Geometry is irrelevant for the dynamics; dropping it removes mesh files and
        # (with inertiafromgeom="false") any inertia computed from geoms.
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for e in root.findall("mujoco"):
        root.remove(e)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", fusestatic="false", inertiafromgeom="false",
                  discardvisual="true", balanceinertia="false", boundmass="0",
                  boundinertia="0", angle="radian")
    spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    notes = fix_tiny_inertias(spec)
    for j in spec.joints:
        j.damping = np.zeros_like(np.asarray(j.damping, float))
        j.frictionloss = 0.0
        j.armature = 0.0
        j.stiffness = np.zeros_like(np.asarray(j.stiffness, float))
    chain = BASE_CHAINS[base]
    if chain:
        body = spec.body(urdf.root)
        if body is None or body.name == "world":
            raise RuntimeError(f"cannot put a {base} base on root link {urdf.root}")
        if list(body.joints):
            raise RuntimeError(f"MuJoCo root body {urdf.root} already has joints")
        for name, kind, axis in chain:
            jtype = mujoco.mjtJoint.mjJNT_SLIDE if kind == "prismatic" else mujoco.mjtJoint.mjJNT_HINGE
            body.add_joint(name=name, type=jtype, axis=list(axis), pos=[0, 0, 0])
    lock_joints(spec, locked)
    return spec, notes


def add_frame_site(spec, name, link, translation, rotation):
    """A site named `ctbench:<name>` on the link's body at the frame's placement."""
    body = spec.body(link)
    if body is None:
        raise RuntimeError(f"link {link} (of frame {name}) is not a MuJoCo body")
    body.add_site(name="ctbench:" + name, pos=list(np.asarray(translation, float)),
                  quat=list(mat_quat(rotation)))


def joint_addresses(m, joint_names):
    """(qpos addresses, dof addresses) of the named joints, after checking that MuJoCo has
    exactly these one-DoF joints."""
    if m.nq != m.nv:
        raise RuntimeError(f"MuJoCo nq={m.nq} != nv={m.nv}")
    names = [m.joint(i).name for i in range(m.njnt)]
    missing = [n for n in joint_names if n not in names]
    extra = sorted(set(names) - set(joint_names))
    if missing or extra:
        raise RuntimeError(f"joint sets differ: not in MuJoCo {missing}, only in MuJoCo {extra}")
    jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
    return np.array([m.jnt_qposadr[j] for j in jids]), np.array([m.jnt_dofadr[j] for j in jids])


# --------------------------------------------------------------------------------------
# The project's binary
# --------------------------------------------------------------------------------------


class CtbenchError(RuntimeError):
    pass


def fmt_vec(x):
    return ",".join(repr(float(v)) for v in x)


def ctbench_inspect(binary, robot, base, extra, env=None):
    """`ctbench inspect --robot ROBOT [--base BASE] --json EXTRA...` as a dict."""
    cmd = [binary, "inspect", "--robot", robot, "--json"] + list(extra)
    if base is not None:  # None: the binary's default base for this robot
        cmd[4:4] = ["--base", base]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise CtbenchError(f"`{' '.join(cmd)}` exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
    try:
        return json.loads(proc.stdout)
    except json.JSONDecodeError as exc:
        raise CtbenchError(f"`{' '.join(cmd)}` printed no JSON ({exc}): {proc.stdout[:500]!r}")
