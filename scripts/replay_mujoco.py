#!/usr/bin/env python3
"""Replays a run's optimised trajectory in MuJoCo with real contact (`ctbench verify`).

    PY=$(scripts/setup_venv.sh | tail -n1)
    $PY scripts/replay_mujoco.py RUN_DIR --ctbench target/release/ctbench [--json FILE]
        [--timestep 0.001] [--integrator implicitfast] [--cone elliptic] [--geometry box]
        [--solref 0.005,1] [--solimp 0.9,0.95,0.001] [--hold 0.5] [--pd-hz 5] [--study]
        [--controllers tracking,qp,open_loop] [--qp-hz 10] [--qp-w-force 0.01] ...

An optimised trajectory is a claim about the model `f_D` (semi-implicit Euler of
`M qdd + b = S^T u + J_c^T F`, the contact imposed as an equality, `robots::discrete`). This
script runs it in a physics engine whose contact is unilateral, soft and frictional.

**The model.** From the run's `resolved.yaml`: the robot (catalogue name or URDF, base,
locked joints), its contacts (frame, cone, friction, half-sizes) and output. MuJoCo's model is
the one of `scripts/ctbench_models.py` (the same URDF and joint chain as the Rust model, joint
damping zeroed; the cross-check of the dynamics shows M, b and the Jacobians agree to 1e-15),
plus
- a floor: a plane through the first contact's planned pose (its sole plane at the first knot;
  every other contact must lie on it);
- the soles: per contact a box of the cone's half-sizes (`half_length` x `half_width`; a planar
  contact gets `--planar-half-width`, 0.05 m, chosen: the sagittal model has no width) and
  `--sole-thickness` (1 cm) whose bottom face is the contact frame (`--geometry box`), or four
  spheres of radius `--corner-radius` touching the sole plane at its corners
  (`--geometry corners`). Only sole-floor pairs collide (contype/conaffinity); the URDF's own
  collision geometry is dropped;
- the run's friction coefficient on the soles and the floor (condim 3, `--cone` elliptic or
  pyramidal), `--solref`/`--solimp` on both.

**The replay.** From the trajectory's first state `(q_0, qd_0)`, each interval's torque `u_k`
is held (zero-order hold) over `[t_k, t_k + dt)` with MuJoCo steps of `--timestep` (a divisor
of the plan's `dt`), and afterwards the last knot's holding torque for `--hold` seconds. Torques
are clipped to the URDF effort limits and applied as generalized forces on the actuated joints.
Three modes (`--controllers`, default all three):
- `open_loop`: `tau = u_k`;
- `tracking`: `tau = u_k + K_p (q_ref - q) + K_d (qd_ref - qd)` on the actuated joints, with
  `q_ref`, `qd_ref` linear between the knots (the hold keeps the last knot), and per joint
  `K_p = M_jj omega^2`, `K_d = 2 zeta omega M_jj`, `M_jj` the joint's diagonal entry of MuJoCo's
  mass matrix at `q_0`, `omega = 2 pi --pd-hz` (5 Hz) and `zeta = --pd-zeta` (1). A
  decentralised joint PD, chosen here (the paper's whole-body controller is not specified
  beyond eq. 38).
- `qp`: a whole-body inverse-dynamics QP in `(qdd, tau, F)` solved every MuJoCo step, in the
  manner of TSID: track `qdd_des = qdd_ref + K_p (q_ref - q) + K_d (qd_ref - qd)` on every
  coordinate (the floating base's included) and the planned wrench, subject to the equations of
  motion, the stabilised rigid contact, the CWC and the torque limits; a tick whose QP is not
  solved falls back to the `tracking` command (`qp_failures`). scripts/tracker_qp.py states
  the QP; its gains and weights are `--qp-hz`, `--qp-zeta`, `--qp-contact-hz`, `--qp-w-acc`,
  `--qp-w-force`, `--qp-w-tau`, the defaults chosen by the study below.
Each plan of `trajectory.parquet` (`segment`, `staged`, `single`) is replayed on its own; its
segments are joined (a segment's last knot is the next one's first).

**What is measured**, per plan and mode (the `verify` stage's counters,
`<plan>_<mode>_<name>`):
- `slip_m`: the largest tangential displacement of a contact frame from its planned position;
- `lift_m`: the largest height of a sole corner above the floor (a sole that tips or leaves);
  `sink_m`: the largest penetration of a sole corner (MuJoCo's contact is soft);
  `tilt_rad`: the largest rotation of a contact frame from its planned orientation;
- `output_error_m`: the largest Euclidean error of the output `f_y` at the knots (and every
  10 ms of the hold) against the plan; `hold_error_m`: the output error against the plan's
  last knot at the end of the hold; `joint_error_rad`: the largest actuated-joint error;
- the contact wrench MuJoCo computes (the sum of a sole's contact forces, as `[f; tau]` in world
  axes about the contact frame, `[f_x, f_z, tau_y]` for a planar contact), against the planned
  cone `W_c F <= 0` at the planned contact pose (paper eq. 6; eq. 37, and the rectangle cone of
  `robots::contact`, written here again): `cone_max_n` the largest row value (N; > 0 is outside),
  `friction_use` the largest `|f_t| / (mu f_n)` and `cop_use` the largest centre of pressure
  over the half-size; `wrench_error` the largest difference, averaged over each interval,
  between MuJoCo's wrench and the planned `F_k`, over the robot's weight;
- `fell`: 1 when the replay diverged (output error over 0.5 m, a sole slid or lifted by 0.1 m,
  or a MuJoCo warning) and was stopped; `replayed_s` is how long it ran;
- `qp_failures` (mode `qp`): the ticks whose QP proxsuite did not solve (PD fallback).
With `--robustness` (on by default) every replay is repeated with the friction coefficient and
every body's mass and inertia scaled by 0.9 and 1.1 (`<plan>_<mode>_<mu|mass>_<m10|p10>_<name>`;
the controllers keep the nominal model: the QP's `M`, `b` and cone are the plan's).

**Goals** (issues 13 and 21): a plan meets them (`<plan>_goals_met` = 1) when, with every
controller of `--judge` (default: the `qp` tracker; `--judge tracking,qp` adds the joint PD),
it does not fall, slip <= 1 mm, lift <= 1 mm, output error <= 1 cm at the knots, and
`hold_error_m` <= 1 cm: the QP nominal and in every variant replayed, the PD nominal and
under the friction errors. The PD is a baseline, not a goal by default: it knows nothing of
the contact. On plans longer than about 1 s it diverges (measured 2026-12-20 on the CI staged
Draco plan, whose friction ratio stays below 0.08 and whose CoP stays 3.6 cm inside the sole:
the joint error grows exponentially from 0.4 s, doubling about every 0.15 s, and the foot tips
at 1.9-2.1 s; the main job's plans fall at 1.9-2.3 s, with or without margins). Its ankle gain
is the foot's own inertia `M_jj` while the ankle carries the whole body; gains from the
contact-constrained inertia instead make the foot slide by 10 cm (tried, not kept). Its mass
variants are reported, never judged: it keeps the nominal feedforward and has no integral
action, so a 10 % mass error is a steady sag of centimetres that no plan removes (measured on
the CI segment: output error 78 mm at mass +10 %). A goal controller left out by
`--controllers` fails the plan; `--no-robustness` judges the nominal replays only. `--json` adds `"verdicts"`: per plan `{"plan", "goals_met",
"failed": ["<controller>/<variant>: <goal> <value> > <limit>", ...]}`.

**The QP's gains** (`--qp-*` defaults: 10 Hz tracking, zeta 1, contact task 10 Hz, w_a 1,
w_f 1e-2, w_u 1e-6) come from the study of scripts/tracker_study.py, 2026-12-20, AMD EPYC
(2 cores, shared with a cargo build), MuJoCo 4.0.1, proxsuite 0.8.0:

    ctbench run experiments/ci/draco_segment.yaml --out /tmp/trk; ctbench run experiments/draco.yaml --out /tmp/trk
    $PY scripts/tracker_study.py /tmp/trk/draco_segment_ci/runs/*/ /tmp/trk/draco/runs/*/ \\
        --ctbench target/release/ctbench
    $PY scripts/tracker_study.py ... --kp-hz 10 --w-force 0.01 --contact-hz 5,20

Mode `qp` only, nominal and the four +-10 % variants; per plan the goal worst off over the five
(its worst value) or the falls, and the ticks the QP failed (PD fallback):

    Kp Hz  w_f    contact Hz | CI segment        | staged            | single
    5      0.001  10         | FAIL lift 2.9 mm, 5 QP fail | FAIL lift 3.56 mm, 93 QP fail | FAIL fell 5/5, 238 QP fail
    5      0.01   10         | pass lift 0.401 mm | FAIL lift 2.91 mm, 160 QP fail | FAIL fell 5/5, 179 QP fail
    5      0.1    10         | pass out 6.75 mm  | FAIL lift 5.16 mm | FAIL fell 5/5, 181 QP fail
    10     0.001  10         | pass lift 0.43 mm | FAIL out 10.6 mm  | FAIL fell 5/5, 69 QP fail
    10     0.01   5          | FAIL lift 1.02 mm | FAIL lift 3.04 mm, 52 QP fail | FAIL fell 5/5, 6 QP fail
    10     0.01   10         | pass lift 0.43 mm | pass lift 0.695 mm | FAIL fell 5/5, 78 QP fail
    10     0.01   20         | pass slip 0.168 mm | FAIL lift 2.88 mm, 359 QP fail | FAIL fell 5/5, 372 QP fail
    10     0.1    10         | pass lift 0.43 mm | FAIL slip 2.67 mm | FAIL fell 5/5, 96 QP fail
    20     0.001  10         | pass lift 0.438 mm | FAIL fell 1/5, 1144 QP fail | FAIL fell 5/5, 403 QP fail
    20     0.01   10         | pass lift 0.438 mm | FAIL lift 7.69 mm, 70 QP fail | FAIL fell 5/5, 662 QP fail
    20     0.1    10         | pass lift 0.437 mm | FAIL lift 4.06 mm, 16 QP fail | FAIL fell 5/5, 186 QP fail

10 Hz with w_f 1e-2 is the only point that passes the CI segment and the staged plan. The
single plan falls at every point (also with the PD and open loop): its knots hold the centre
of pressure on the sole edge, the friction cone and a joint at its 200 N m limit (DESIGN 7),
and the QP, left no margin, drifts from 0.1 s on and tips the foot at about 1.1 s.

Outputs: `verify.json` (with `--json`; `ctbench verify` turns it into the `verify` stage),
`replay.parquet` (the replayed states at the knots: plan, mode, t, q.<joint>, qd.<joint>),
`replay.mcap` (the replayed robot for Foxglove: see write_replay_mcap),
`verify_paths.png` (planned against replayed output paths), `verify_contact.png` (slip, lift
and friction use over time), `verify_robustness.png`. With `--study` it also replays the
nominal plans over a grid of time steps, contact stiffness, integrators and sole geometries and
prints the table (`verify_study.json`).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ctbench_models import (GRAVITY, REPO, add_frame_site, cone_local_matrix, ctbench_inspect,  # noqa: E402
                            joint_addresses, mat_quat, mujoco_spec, parse_urdf)
from tracker_qp import QPGains, QPTracker, Reference  # noqa: E402

import mujoco  # noqa: E402

try:
    import pandas as pd
    import yaml
except ImportError as exc:  # pragma: no cover - environment problem
    sys.exit(f"error: {exc}; run this script with the venv of scripts/setup_venv.sh")


# --------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------


class _Loader(yaml.SafeLoader):
    """yaml's safe loader that reads the experiment files' tags (`!around_start_goal`) as
    plain mappings."""


_Loader.add_multi_constructor("!", lambda loader, suffix, node: loader.construct_mapping(node)
                              if isinstance(node, yaml.MappingNode) else loader.construct_scalar(node))


def load_yaml(path):
    with open(path) as fh:
        return yaml.load(fh, Loader=_Loader)


@dataclass
class ContactSpec:
    frame: str
    cone: str  # planar | rectangle
    friction: float
    half_length: float
    half_width: float | None

    @property
    def dim(self):
        return 3 if self.cone == "planar" else 6


@dataclass
class OutputSpec:
    kind: str  # frame_position | com
    frame: str | None
    axes: list


@dataclass
class Plan:
    """One plan's knots: t (N+1), q and qd (N+1 x nv, `joints` order), u (N+1 x nu, `actuated`
    order; the last row is the holding torque, NaN when the plan has none), f (N+1 x nc)."""
    name: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    f: np.ndarray
    y: np.ndarray | None = None


@dataclass
class RunSpec:
    robot: str
    base: str | None
    locked: dict
    contacts: list
    output: OutputSpec | None
    joints: list = field(default_factory=list)
    actuated: list = field(default_factory=list)
    plans: list = field(default_factory=list)


def run_spec(config: dict) -> RunSpec:
    """The robot, contacts and output of an experiment's (resolved) configuration."""
    robot = config["robot"]
    contacts = [ContactSpec(frame=c["frame"], cone=c.get("cone", "rectangle"), friction=float(c["friction"]),
                            half_length=float(c["half_length"]),
                            half_width=None if c.get("half_width") is None else float(c["half_width"]))
                for c in config.get("contacts", [])]
    out = config.get("output")
    output = None if out is None else OutputSpec(kind=out.get("kind", "frame_position"), frame=out.get("frame"),
                                                 axes=list(out["axes"]))
    return RunSpec(robot=robot["name"], base=robot.get("base"), locked=dict(robot.get("locked") or {}),
                   contacts=contacts, output=output)


def load_run(run_dir: str) -> RunSpec:
    """The run's configuration and every plan of its `trajectory.parquet`."""
    spec = run_spec(load_yaml(os.path.join(run_dir, "resolved.yaml")))
    table = pd.read_parquet(os.path.join(run_dir, "trajectory.parquet"))
    spec.joints = [c[2:] for c in table.columns if c.startswith("q.")]
    spec.actuated = [c[2:] for c in table.columns if c.startswith("u.")]
    fcols = sorted((c for c in table.columns if c.startswith("f.")), key=lambda c: int(c[2:]))
    ycols = sorted((c for c in table.columns if c.startswith("y.")), key=lambda c: int(c[2:]))
    for name in dict.fromkeys(table["plan"]):
        rows = table[table["plan"] == name].sort_values(["segment", "knot"])
        parts = []
        segments = list(dict.fromkeys(rows["segment"]))
        for i, seg in enumerate(segments):
            r = rows[rows["segment"] == seg]
            parts.append(r if i + 1 == len(segments) else r.iloc[:-1])
        r = pd.concat(parts)
        col = lambda names: r[[*names]].to_numpy(float) if names else np.zeros((len(r), 0))  # noqa: E731
        spec.plans.append(Plan(name=str(name), t=r["t"].to_numpy(float),
                               q=col([f"q.{j}" for j in spec.joints]), qd=col([f"qd.{j}" for j in spec.joints]),
                               u=col([f"u.{j}" for j in spec.actuated]), f=col(fcols),
                               y=col(ycols) if ycols else None))
    return spec


def static_plan(q0, u, f, dt, duration, name="hold"):
    """A plan that holds `q0` at rest with torque `u` (and planned wrench `f`) for `duration`."""
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    rep = lambda v: np.tile(np.asarray(v, float), (n + 1, 1))  # noqa: E731
    return Plan(name=name, t=t, q=rep(q0), qd=np.zeros((n + 1, len(q0))), u=rep(u), f=rep(f))


# --------------------------------------------------------------------------------------
# The MuJoCo model with contact
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Settings:
    timestep: float = 0.001
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    geometry: str = "box"  # box | corners
    solref: tuple = (0.005, 1.0)
    solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    sole_thickness: float = 0.01
    corner_radius: float = 0.002
    planar_half_width: float = 0.05
    sole_scale: float = 1.0
    hold: float = 0.5
    pd_hz: float = 5.0
    pd_zeta: float = 1.0
    qp: QPGains = QPGains()
    friction_scale: float = 1.0
    mass_scale: float = 1.0

    def label(self):
        return (f"dt={self.timestep:g} {self.integrator} {self.cone} {self.geometry} "
                f"solref=({self.solref[0]:g},{self.solref[1]:g}) pd={self.pd_hz:g}Hz sole x{self.sole_scale:g}")


INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST, "rk4": mujoco.mjtIntegrator.mjINT_RK4}
CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}


def cone_matrix(c: ContactSpec, half_width):
    """The planned cone in the contact frame, `W_local F <= 0` (robots::contact::WrenchCone)."""
    return cone_local_matrix(c.cone, c.friction, c.half_length, half_width)


def urdf_path(desc):
    """The URDF `inspect` names; for a catalogue robot whose binary was built elsewhere (its
    path is the build's), the same file in this checkout."""
    path = desc["urdf"]
    if not os.path.isfile(path):
        local = os.path.join(REPO, "robots", "urdf", os.path.basename(path))
        if os.path.isfile(local):
            return local
    return path


class ReplayModel:
    """MuJoCo's model of a run's robot standing on its floor (see the module doc)."""

    def __init__(self, spec: RunSpec, ctbench: str, settings: Settings, q0, env=None):
        self.spec, self.settings = spec, settings
        locked_args = [f"--locked={name}={float(value)!r}" for name, value in spec.locked.items()]
        desc = ctbench_inspect(ctbench, spec.robot, spec.base, locked_args, env)
        self.base = spec.base or desc["base"]
        urdf = self.urdf = parse_urdf(urdf_path(desc))
        frames = {f["name"]: f for f in desc["frames"]}
        if not spec.joints:  # a plan made here (static_plan): the model's own joints
            spec.joints = [j["name"] for j in desc["joints"]]
            spec.actuated = [j["name"] for j in desc["joints"] if j["actuated"]]
        self.effort = np.array([next(j["effort"] for j in desc["joints"] if j["name"] == n) or np.inf
                                for n in spec.actuated], float)
        site_frames = [c.frame for c in spec.contacts]
        if spec.output and spec.output.kind == "frame_position":
            site_frames.append(spec.output.frame)

        def build(floor):
            mspec, _ = mujoco_spec(urdf, self.base, spec.locked)
            for name in dict.fromkeys(site_frames):
                f = frames[name]
                add_frame_site(mspec, name, f["link"], f["placement"]["translation"], f["placement"]["rotation"])
            mspec.option.timestep = settings.timestep
            mspec.option.integrator = INTEGRATORS[settings.integrator]
            mspec.option.cone = CONES[settings.cone]
            if floor is not None:
                self._add_contact_geometry(mspec, frames, floor)
            return mspec.compile()

        # First without the floor: the contact frames' poses at q_0 place it.
        m = build(None)
        d = mujoco.MjData(m)
        qadr, _ = joint_addresses(m, spec.joints)
        d.qpos[qadr] = q0
        mujoco.mj_kinematics(m, d)
        poses = []
        for c in spec.contacts:
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ctbench:" + c.frame)
            poses.append((d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()))
        p0, r0 = poses[0]
        normal = r0[:, 2]
        for c, (p, r) in zip(spec.contacts, poses):
            if abs(normal @ (p - p0)) > 1e-6 or np.linalg.norm(r[:, 2] - normal) > 1e-6:
                raise RuntimeError(f"contact {c.frame} is not on the plane of {spec.contacts[0].frame}: "
                                   "one floor cannot carry both")
        self.planned = poses
        self.floor = (p0, r0)
        m = build((p0, r0))
        if not np.array_equal(m.opt.gravity, GRAVITY):
            raise RuntimeError(f"MuJoCo gravity is {m.opt.gravity}")
        self.m_control = copy.deepcopy(m)  # the controller's model keeps the nominal masses
        if settings.mass_scale != 1.0:
            m.body_mass[1:] *= settings.mass_scale
            m.body_inertia[1:] *= settings.mass_scale
        self.m, self.d = m, mujoco.MjData(m)
        mujoco.mj_setConst(m, self.d)
        self.qadr, self.dadr = joint_addresses(m, spec.joints)
        self.act = np.array([spec.joints.index(n) for n in spec.actuated], int)
        self.sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ctbench:" + c.frame) for c in spec.contacts]
        self.out_site = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ctbench:" + spec.output.frame)
                         if spec.output and spec.output.kind == "frame_position" else None)
        self.axes = ["xyz".index(a) for a in spec.output.axes] if spec.output else []
        self.sole_geoms = [set(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names)
                           for names in self.geom_names]
        self.weight = float(m.body_mass.sum() * np.linalg.norm(GRAVITY))
        self.cones = [cone_matrix(c, self.half_width(c)) for c in spec.contacts]

    def inset_cones(self, inset):
        """The planned cones on soles `inset` smaller on every side (the QP tracker's)."""
        return [cone_matrix(dataclasses.replace(c, half_length=c.half_length - inset), self.half_width(c) - inset)
                for c in self.spec.contacts]

    def half_width(self, c: ContactSpec):
        return self.settings.planar_half_width if c.cone == "planar" or c.half_width is None else c.half_width

    def corners(self, c: ContactSpec):
        hl, hw = c.half_length * self.settings.sole_scale, self.half_width(c) * self.settings.sole_scale
        return np.array([[sx * hl, sy * hw, 0.0] for sx in (1, -1) for sy in (1, -1)])

    def _add_contact_geometry(self, mspec, frames, floor):
        s = self.settings
        solref, solimp = list(s.solref), list(s.solimp)
        p0, r0 = floor
        mspec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1],
                                 pos=list(p0), quat=list(mat_quat(r0)), contype=0, conaffinity=1,
                                 condim=3, friction=[0.0, 0.005, 0.0001], solref=solref, solimp=solimp)
        self.geom_names = []
        for i, c in enumerate(self.spec.contacts):
            mu = c.friction * s.friction_scale
            f = frames[c.frame]
            t = np.asarray(f["placement"]["translation"], float)
            rot = np.asarray(f["placement"]["rotation"], float)
            body = mspec.body(f["link"])
            names = []
            common = dict(contype=1, conaffinity=0, condim=3, friction=[mu, 0.005, 0.0001],
                          solref=solref, solimp=solimp)
            if s.geometry == "box":
                name = f"sole{i}"
                body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                              size=[c.half_length * s.sole_scale, self.half_width(c) * s.sole_scale,
                                    s.sole_thickness / 2],
                              pos=list(t + rot @ np.array([0, 0, s.sole_thickness / 2])),
                              quat=list(mat_quat(rot)), **common)
                names.append(name)
            elif s.geometry == "corners":
                for k, corner in enumerate(self.corners(c)):
                    name = f"sole{i}_{k}"
                    body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[s.corner_radius, 0, 0],
                                  pos=list(t + rot @ (corner + np.array([0, 0, s.corner_radius]))), **common)
                    names.append(name)
            else:
                raise ValueError(f"unknown sole geometry {s.geometry}")
            self.geom_names.append(names)
        # The floor's friction is the soles' (MuJoCo takes the larger of the two geoms').
        mspec.geom("floor").friction = [min(c.friction for c in self.spec.contacts) * s.friction_scale,
                                        0.005, 0.0001]

    # ---- measurements at the current state (after mj_forward)

    def output(self):
        d = self.d
        if self.spec.output is None:
            return np.zeros(0)
        p = d.site_xpos[self.out_site] if self.out_site is not None else d.subtree_com[0]
        return p[self.axes].copy()

    def contact_wrenches(self):
        """Per contact: MuJoCo's total contact wrench on the sole, in the planned wrench's
        coordinates (world axes, moment about the contact frame)."""
        m, d = self.m, self.d
        out = [np.zeros(6) for _ in self.spec.contacts]
        f6 = np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            for ci, geoms in enumerate(self.sole_geoms):
                if con.geom1 in geoms or con.geom2 in geoms:
                    mujoco.mj_contactForce(m, d, i, f6)
                    frame = con.frame.reshape(3, 3)
                    f = frame.T @ f6[:3]
                    # The force acts on geom2 along the normal (from geom1 to geom2): make it the
                    # force on the sole.
                    if con.geom1 in geoms:
                        f = -f
                    arm = con.pos - d.site_xpos[self.sites[ci]]
                    out[ci][:3] += f
                    out[ci][3:] += np.cross(arm, f)
        wrenches = []
        for c, w in zip(self.spec.contacts, out):
            wrenches.append(w[[0, 2, 4]] if c.cone == "planar" else w)
        return wrenches

    def sole_state(self, ci):
        """(slip, corner heights, tilt) of contact ci against its planned pose."""
        d = self.d
        p = d.site_xpos[self.sites[ci]]
        r = d.site_xmat[self.sites[ci]].reshape(3, 3)
        p_plan, r_plan = self.planned[ci]
        p0, r0 = self.floor
        n = r0[:, 2]
        dp = p - p_plan
        slip = float(np.linalg.norm(dp - n * (n @ dp)))
        heights = (p + self.corners(self.spec.contacts[ci]) @ r.T - p0) @ n
        cos = np.clip((np.trace(r @ r_plan.T) - 1) / 2, -1, 1)
        return slip, heights, float(math.acos(cos))


# --------------------------------------------------------------------------------------
# The replay
# --------------------------------------------------------------------------------------


FALL_OUTPUT = 0.5  # m: a replay whose output is this far off has fallen; it is stopped
FALL_FOOT = 0.1  # m: so has one whose sole slid or lifted this far


def joint_pd(rm: ReplayModel):
    """The `tracking` mode's command `(q, qd, ref) -> tau` (its gains from MuJoCo's mass matrix
    at the current state of rm.d, the plan's first knot)."""
    s = rm.settings
    mm = np.zeros((rm.m.nv, rm.m.nv))
    mujoco.mj_fullM(rm.m, rm.d, mm)
    inertia = np.diag(mm)[rm.dadr[rm.act]]
    omega = 2 * math.pi * s.pd_hz
    kp, kd = inertia * omega ** 2, 2 * s.pd_zeta * omega * inertia
    act = rm.act
    return lambda q, qd, ref: ref.u + kp * (ref.q[act] - q[act]) + kd * (ref.qd[act] - qd[act])


def controller(rm: ReplayModel, mode: str):
    """(command, QP tracker or None) of a mode; `command(q, qd, ref)` is the actuated torque."""
    pd = joint_pd(rm)
    if mode == "open_loop":
        return (lambda q, qd, ref: np.array(ref.u, float)), None
    if mode == "tracking":
        return pd, None
    if mode == "qp":
        tracker = QPTracker(rm, rm.settings.qp, pd)
        return tracker.command, tracker
    raise ValueError(f"unknown controller {mode}")


def last_valid(rows):
    """The last row of a plan's u or f, or the one before when the last is NaN (no final
    torque)."""
    return rows[-1] if not np.any(np.isnan(rows[-1])) else rows[-2]


def reference(plan: Plan, step, sub, timestep, hold):
    """(interval k, t, Reference) at a MuJoCo step: linear between the knots, `qdd` the
    interval's `(qd_{k+1} - qd_k) / dt`; in the hold (`hold` = (u, f)) the last knot at rest."""
    n_int = len(plan.t) - 1
    k = step // sub
    if k < n_int:
        a = (step % sub) / sub
        dt = plan.t[k + 1] - plan.t[k]
        ref = Reference(q=plan.q[k] + a * (plan.q[k + 1] - plan.q[k]),
                        qd=plan.qd[k] + a * (plan.qd[k + 1] - plan.qd[k]),
                        qdd=(plan.qd[k + 1] - plan.qd[k]) / dt, u=plan.u[k], f=plan.f[k])
        return k, plan.t[k] + a * dt, ref
    zero = np.zeros_like(plan.qd[-1])
    ref = Reference(q=plan.q[-1], qd=zero, qdd=zero, u=hold[0], f=hold[1])
    return k, plan.t[-1] + (step - n_int * sub) * timestep, ref


def replay(rm: ReplayModel, plan: Plan, mode: str, command=None, perturb=None):
    """Runs one plan in one mode; returns (metrics, series). `command(q, qd, ref)`, when
    given, is the controller instead of `mode`'s (it is called once per MuJoCo step, in
    order, after the state is reset to the plan's first knot; scripts/mpc_mujoco.py), and
    `perturb(step, t, d)` is called before each MuJoCo step (pushes)."""
    m, d, s = rm.m, rm.d, rm.settings
    dt = float(plan.t[1] - plan.t[0]) if len(plan.t) > 1 else 0.01
    sub = max(1, int(round(dt / s.timestep)))
    if abs(sub * s.timestep - dt) > 1e-9 * dt:
        raise ValueError(f"--timestep {s.timestep} does not divide the plan's dt {dt}")
    mujoco.mj_resetData(m, d)
    d.qpos[rm.qadr] = plan.q[0]
    d.qvel[rm.dadr] = plan.qd[0]
    mujoco.mj_forward(m, d)
    y0 = rm.output()
    command, tracker = controller(rm, mode) if command is None else (command, None)
    n_int = len(plan.t) - 1
    hold_steps = int(round(s.hold / s.timestep))
    hold = (last_valid(plan.u), last_valid(plan.f))
    total = n_int * sub + hold_steps
    knot_every = sub  # samples for the tracking errors: every knot, every dt of the hold
    ts = np.zeros(total)
    slip = np.zeros((total, len(rm.sites)))
    lift = np.zeros((total, len(rm.sites)))
    sink = np.zeros((total, len(rm.sites)))
    tilt = np.zeros((total, len(rm.sites)))
    fric = np.zeros((total, len(rm.sites)))
    cop = np.zeros((total, len(rm.sites)))
    cone = np.full((total, len(rm.sites)), -np.inf)
    wrench_sum = [np.zeros(c.dim) for c in rm.spec.contacts]
    wrench_err = 0.0
    y_rep, q_rep, qd_rep, t_rep, y_ref_s, q_ref_s = [], [], [], [], [], []
    fell = False
    steps = 0
    for step in range(total):
        k, t_now, ref = reference(plan, step, sub, s.timestep, hold)
        q_ref = ref.q
        q, qd = d.qpos[rm.qadr], d.qvel[rm.dadr]
        tau = np.clip(command(q, qd, ref), -rm.effort, rm.effort)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[rm.dadr[rm.act]] = tau
        mujoco.mj_forward(m, d)
        if step % knot_every == 0:
            y_rep.append(rm.output())
            q_rep.append(q.copy())
            qd_rep.append(qd.copy())
            t_rep.append(t_now)
            q_ref_s.append(q_ref.copy())
            y_ref_s.append(plan.y[min(k, n_int)] if plan.y is not None else None)
        ts[step] = t_now
        wrenches = rm.contact_wrenches()
        for ci, c in enumerate(rm.spec.contacts):
            sl, heights, tl = rm.sole_state(ci)
            slip[step, ci], tilt[step, ci] = sl, tl
            lift[step, ci] = max(0.0, float(heights.max()))
            sink[step, ci] = max(0.0, float(-heights.min()))
            w = wrenches[ci]
            r = rm.planned[ci][1]  # the cone of the planned contact pose (the floor)
            if c.cone == "planar":
                rot = np.array([[r[0, 0], r[2, 0]], [r[0, 2], r[2, 2]]])  # R^T on (x, z)
                local = np.concatenate([rot @ w[:2], w[2:]])
                fn, ft, tq = local[1], abs(local[0]), np.array([abs(local[2]) / c.half_length])
            else:
                local = np.concatenate([r.T @ w[:3], r.T @ w[3:]])
                fn, ft = local[2], float(np.hypot(local[0], local[1]))
                tq = np.array([abs(local[3]) / rm.half_width(c), abs(local[4]) / c.half_length])
            cone[step, ci] = float((rm.cones[ci] @ local).max())
            if fn > 1e-6 * rm.weight:
                fric[step, ci] = ft / (c.friction * fn)
                cop[step, ci] = float(tq.max()) / fn
            if k < n_int:
                wrench_sum[ci] += w
        if k < n_int and (step + 1) % sub == 0 and plan.f.shape[1]:
            planned = np.split(plan.f[k], np.cumsum([c.dim for c in rm.spec.contacts])[:-1])
            for ci in range(len(rm.spec.contacts)):
                wrench_err = max(wrench_err, float(np.abs(wrench_sum[ci] / sub - planned[ci]).max()))
                wrench_sum[ci][:] = 0.0
        if perturb is not None:
            perturb(step, t_now, d)
        mujoco.mj_step(m, d)
        steps = step + 1
        bad = any(d.warning[i].number > 0 for i in range(len(d.warning)))
        bad = bad or slip[step].max() > FALL_FOOT or lift[step].max() > FALL_FOOT
        if bad or not np.all(np.isfinite(d.qpos)) or (
                len(y_rep) and np.linalg.norm(rm.output() - (y_ref_s[-1] if y_ref_s[-1] is not None else y0))
                > FALL_OUTPUT):
            fell = True
            break
    n = steps
    y_rep, q_rep = np.array(y_rep), np.array(q_rep)
    if plan.y is not None and len(y_rep):
        out_err = np.linalg.norm(y_rep - np.array(y_ref_s), axis=1)
    else:
        out_err = np.zeros(len(y_rep))
    joint_err = np.abs(q_rep[:, rm.act] - np.array(q_ref_s)[:, rm.act]).max(axis=1)
    end = min(n_int, len(out_err) - 1)
    mujoco.mj_forward(m, d)  # the state at the end of the hold (or where the replay stopped)
    hold_err = float(np.linalg.norm(rm.output() - plan.y[-1])) if plan.y is not None else 0.0
    metrics = {
        "slip_m": float(slip[:n].max()), "lift_m": float(lift[:n].max()), "sink_m": float(sink[:n].max()),
        "tilt_rad": float(tilt[:n].max()), "output_error_m": float(out_err.max()),
        "final_output_error_m": float(out_err[end]), "hold_error_m": hold_err,
        "joint_error_rad": float(joint_err.max()),
        "cone_max_n": float(cone[:n].max()), "friction_use": float(fric[:n].max()),
        "cop_use": float(cop[:n].max()), "wrench_error": wrench_err / rm.weight, "fell": float(fell),
        "replayed_s": float(n * s.timestep),
    }
    if tracker is not None:
        metrics["qp_failures"] = float(tracker.failures)
    series = {"t": ts[:n], "slip": slip[:n].max(axis=1), "lift": lift[:n].max(axis=1),
              "friction_use": fric[:n].max(axis=1), "knot_t": np.array(t_rep), "y": y_rep, "q": q_rep,
              "qd": np.array(qd_rep), "output_error": out_err}
    return metrics, series


GOALS = {"slip_m": 1e-3, "lift_m": 1e-3, "output_error_m": 1e-2, "hold_error_m": 1e-2}
PERTURBATIONS = {"mu_m10": ("friction_scale", 0.9), "mu_p10": ("friction_scale", 1.1),
                 "mass_m10": ("mass_scale", 0.9), "mass_p10": ("mass_scale", 1.1)}
ROBUST_KEYS = ("slip_m", "lift_m", "output_error_m", "hold_error_m", "joint_error_rad", "friction_use", "fell",
               "qp_failures")
MODES = ("tracking", "qp", "open_loop")
GOAL_MODES = ("qp",)  # the controllers a plan must pass with by default (`--judge`; module doc)
# The variants each goal controller is judged on (None: all): the joint PD keeps the nominal
# feedforward and has no integral action, so a mass error is a steady joint sag that no plan
# can remove (measured on the CI segment: 78 mm at mass +10 %); it is judged nominal and under
# the friction errors, the QP tracker under every error.
JUDGED_VARIANTS = {"tracking": ("nominal", "mu_m10", "mu_p10"), "qp": None}


def verdicts(plans, table, judged_modes=GOAL_MODES):
    """Per plan `{"plan", "goals_met", "failed"}`: the goals of the module doc, over the goal
    controllers `judged_modes` and every variant replayed; a goal controller not replayed
    fails."""
    out = []
    for plan in plans:
        failed = [f"{mode}: not replayed" for mode in judged_modes
                  if not any(p == plan.name and mo == mode for p, mo, _, _ in table)]
        for p, mode, vname, mt in table:
            if p != plan.name or mode not in judged_modes:
                continue
            judged = JUDGED_VARIANTS[mode]
            if judged is not None and vname not in judged:
                continue
            if mt["fell"]:  # the other goals' values then say where it stopped
                failed.append(f"{mode}/{vname}: fell 1 > 0 (at {mt['replayed_s']:.3f} s)")
                continue
            failed += [f"{mode}/{vname}: {key[:-2]} {mt[key] * 1e3:.3g} mm > {limit * 1e3:g} mm"
                       for key, limit in GOALS.items() if not mt[key] <= limit]
        out.append({"plan": plan.name, "goals_met": not failed, "failed": failed})
    return out


def replay_run(spec: RunSpec, ctbench, settings: Settings, robustness=True, env=None, modes=MODES,
               judged_modes=GOAL_MODES):
    """Every plan in each of `modes` (and perturbed); returns (counters, series, per-plan table)."""
    counters, series, table = {}, {}, []
    variants = [("nominal", settings)]
    if robustness:
        variants += [(name, dataclasses.replace(settings, **{key: val}))
                     for name, (key, val) in PERTURBATIONS.items()]
    for vname, vs in variants:
        rm = None
        for plan in spec.plans:
            if rm is None:
                rm = ReplayModel(spec, ctbench, vs, plan.q[0], env)
                check_model(rm, spec.plans)
            for mode in modes:
                metrics, ser = replay(rm, plan, mode)
                table.append((plan.name, mode, vname, metrics))
                if vname == "nominal":
                    series[(plan.name, mode)] = ser
                    for key, val in metrics.items():
                        counters[f"{plan.name}_{mode}_{key}"] = val
                else:
                    for key in ROBUST_KEYS:
                        if key in metrics:
                            counters[f"{plan.name}_{mode}_{vname}_{key}"] = metrics[key]
    for verdict in verdicts(spec.plans, table, judged_modes):
        counters[f"{verdict['plan']}_goals_met"] = float(verdict["goals_met"])
    return counters, series, table


def check_model(rm: ReplayModel, plans):
    """MuJoCo's output at each plan's first knot must be the plan's (same model, same map)."""
    for plan in plans:
        if plan.y is None:
            continue
        rm.d.qpos[rm.qadr] = plan.q[0]
        mujoco.mj_kinematics(rm.m, rm.d)
        mujoco.mj_comPos(rm.m, rm.d)
        err = float(np.abs(rm.output() - plan.y[0]).max())
        if err > 1e-9:
            raise RuntimeError(f"MuJoCo's output at the first knot of plan {plan.name} is {err:.2e} m off the "
                               "plan's: the models differ")


# --------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------


STYLES = {"tracking": "C0-", "qp": "C2-", "open_loop": "C3--"}


def styles(series, plan):
    """(mode, line style) of the modes replayed for a plan."""
    return [(mode, style) for mode, style in STYLES.items() if (plan.name, mode) in series]


def figures(run_dir, spec: RunSpec, series, table):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plans = spec.plans
    axes_names = spec.output.axes if spec.output else []
    fig, axs = plt.subplots(1, len(plans), figsize=(5.5 * len(plans), 4.5), squeeze=False)
    for ax, plan in zip(axs[0], plans):
        if plan.y is None:
            continue
        if plan.y.shape[1] >= 2:
            i, j = (0, 1) if plan.y.shape[1] == 2 else (0, 2)
            ax.plot(plan.y[:, i], plan.y[:, j], "k-", lw=2, label="planned")
            for mode, style in styles(series, plan):
                y = series[(plan.name, mode)]["y"]
                ax.plot(y[:, i], y[:, j], style, label=f"replayed, {mode}")
            ax.plot(plan.y[0, i], plan.y[0, j], "ko")
            ax.set_xlabel(f"{axes_names[i]} (m)")
            ax.set_ylabel(f"{axes_names[j]} (m)")
            ax.axis("equal")
        else:
            ax.plot(plan.t, plan.y[:, 0], "k-", lw=2, label="planned")
            for mode, style in styles(series, plan):
                ser = series[(plan.name, mode)]
                ax.plot(ser["knot_t"], ser["y"][:, 0], style, label=f"replayed, {mode}")
            ax.set_xlabel("t (s)")
        ax.set_title(f"{plan.name}: output path")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "verify_paths.png"), dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(3, len(plans), figsize=(5.5 * len(plans), 8), squeeze=False, sharex="col")
    for col, plan in enumerate(plans):
        for mode, style in styles(series, plan):
            ser = series[(plan.name, mode)]
            axs[0][col].plot(ser["t"], ser["slip"] * 1e3, style, label=mode)
            axs[1][col].plot(ser["t"], ser["lift"] * 1e3, style, label=mode)
            axs[2][col].plot(ser["t"], ser["friction_use"], style, label=mode)
        for r in range(2):
            axs[r][col].axhline(1.0, color="gray", lw=0.8, ls=":")
        axs[2][col].axhline(1.0, color="gray", lw=0.8, ls=":")
        axs[0][col].axvline(plan.t[-1], color="gray", lw=0.8)
        axs[0][col].set_title(f"{plan.name}: contact (hold after the line)")
        axs[0][col].set_ylabel("foot slip (mm)")
        axs[1][col].set_ylabel("foot lift (mm)")
        axs[2][col].set_ylabel("|f_t| / (mu f_n)")
        axs[2][col].set_xlabel("t (s)")
        axs[0][col].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "verify_contact.png"), dpi=110)
    plt.close(fig)

    variants = list(dict.fromkeys(v for _, _, v, _ in table))
    if len(variants) > 1:
        keys = ("slip_m", "lift_m", "output_error_m", "hold_error_m")
        fig, axs = plt.subplots(len(plans), len(keys), figsize=(17, 3.2 * len(plans)), squeeze=False)
        for r, plan in enumerate(plans):
            modes = [mode for mode, _ in styles(series, plan)]
            width = 0.8 / len(modes)
            for c, key in enumerate(keys):
                ax = axs[r][c]
                for mi, mode in enumerate(modes):
                    vals = [next(mt[key] for p, mo, v, mt in table if p == plan.name and mo == mode and v == vn)
                            for vn in variants]
                    x = np.arange(len(variants)) + (mi - (len(modes) - 1) / 2) * width
                    ax.bar(x, np.maximum(np.array(vals) * 1e3, 1e-6), width=width, label=mode,
                           color=STYLES[mode][:2])
                ax.set_yscale("log")
                ax.axhline(GOALS[key] * 1e3, color="gray", lw=0.8, ls=":")
                ax.set_xticks(np.arange(len(variants)), variants, fontsize=8)
                ax.set_title(f"{plan.name}: {key[:-2]} (mm)", fontsize=9)
                if r == 0 and c == 0:
                    ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(run_dir, "verify_robustness.png"), dpi=110)
        plt.close(fig)


def write_replay_table(run_dir, spec: RunSpec, series):
    rows = []
    for (plan, mode), ser in series.items():
        frame = {"plan": plan, "mode": mode, "t": ser["knot_t"]}
        for j, name in enumerate(spec.joints):
            frame[f"q.{name}"] = ser["q"][:, j]
        for j, name in enumerate(spec.joints):
            frame[f"qd.{name}"] = ser["qd"][:, j]
        rows.append(pd.DataFrame(frame))
    if rows:
        pd.concat(rows, ignore_index=True).to_parquet(os.path.join(run_dir, "replay.parquet"), index=False)


FRAME_TRANSFORMS_SCHEMA = {"title": "foxglove.FrameTransforms", "type": "object", "properties": {
    "transforms": {"type": "array", "items": {"type": "object", "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}},
        "rotation": {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}}}}}}
JOINT_STATE_SCHEMA = {"title": "ctbench.JointState", "type": "object", "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "name": {"type": "array", "items": {"type": "string"}},
    "position": {"type": "array", "items": {"type": "number"}},
    "velocity": {"type": "array", "items": {"type": "number"}},
    "effort": {"type": "array", "items": {"type": "number"}}}}
ROBOT_DESCRIPTION_SCHEMA = {"title": "std_msgs/String", "type": "object", "properties": {"data": {"type": "string"}}}


def write_replay_mcap(run_dir, spec: RunSpec, series, rm: ReplayModel):
    """`replay.mcap`: the replayed robot for Foxglove, as the run's recording has the planned
    one (harness/src/recorder.rs): the URDF (attached, and on `/robot_description`) and per plan
    and mode `foxglove.FrameTransforms` on `/replay/<plan>/<mode>/transforms` at every knot, one
    per URDF joint and one from `world` to the root link, every frame but `world` prefixed with
    `<plan>/<mode>/` (a URDF layer with that frame prefix draws it beside the plan), and the
    joint states on `/replay/<plan>/<mode>/joint_states`."""
    from mcap.writer import Writer

    urdf = rm.urdf
    edges = ([] if urdf.root == "world" else [("world", urdf.root)]) + [(j.parent, j.child) for j in urdf.joints]
    m, d = rm.m, rm.d
    body = {name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for edge in edges for name in edge}
    body["world"] = 0
    with open(os.path.join(run_dir, "replay.mcap"), "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="ctbench replay_mujoco.py")
        ids = {title: w.register_schema(name=sch["title"], encoding="jsonschema", data=json.dumps(sch).encode())
               for title, sch in (("ft", FRAME_TRANSFORMS_SCHEMA), ("js", JOINT_STATE_SCHEMA),
                                  ("rd", ROBOT_DESCRIPTION_SCHEMA))}
        text = open(urdf.path).read()
        w.add_attachment(log_time=0, create_time=0, name="robot.urdf", media_type="application/xml",
                         data=text.encode())
        ch = w.register_channel(topic="/robot_description", message_encoding="json", schema_id=ids["rd"])
        w.add_message(channel_id=ch, log_time=0, publish_time=0, data=json.dumps({"data": text}).encode())
        for (plan, mode), ser in series.items():
            prefix = f"{plan}/{mode}/"
            name = lambda f: f if f == "world" else prefix + f  # noqa: E731
            ch_t = w.register_channel(topic=f"/replay/{plan}/{mode}/transforms", message_encoding="json",
                                      schema_id=ids["ft"])
            ch_j = w.register_channel(topic=f"/replay/{plan}/{mode}/joint_states", message_encoding="json",
                                      schema_id=ids["js"])
            for seq, (t, q, qd) in enumerate(zip(ser["knot_t"], ser["q"], ser["qd"])):
                d.qpos[rm.qadr] = q
                mujoco.mj_kinematics(m, d)
                sec = int(math.floor(t))
                stamp = {"sec": sec, "nsec": int(round((t - sec) * 1e9))}
                items = []
                for parent, child in edges:
                    rp_, pp = d.xmat[body[parent]].reshape(3, 3), d.xpos[body[parent]]
                    rc, pc = d.xmat[body[child]].reshape(3, 3), d.xpos[body[child]]
                    rel_r, rel_t = rp_.T @ rc, rp_.T @ (pc - pp)
                    qw = mat_quat(rel_r)  # (w, x, y, z)
                    items.append({"timestamp": stamp, "parent_frame_id": name(parent), "child_frame_id": name(child),
                                  "translation": dict(zip("xyz", map(float, rel_t))),
                                  "rotation": {"x": float(qw[1]), "y": float(qw[2]), "z": float(qw[3]),
                                               "w": float(qw[0])}})
                ns = int(round(max(t, 0.0) * 1e9))
                w.add_message(channel_id=ch_t, log_time=ns, publish_time=ns, sequence=seq,
                              data=json.dumps({"transforms": items}).encode())
                js = {"timestamp": stamp, "name": spec.joints, "position": [float(x) for x in q],
                      "velocity": [float(x) for x in qd], "effort": []}
                w.add_message(channel_id=ch_j, log_time=ns, publish_time=ns, sequence=seq,
                              data=json.dumps(js).encode())
        w.finish()


# --------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------


def print_table(table):
    keys = ("slip_m", "lift_m", "sink_m", "output_error_m", "hold_error_m", "joint_error_rad", "friction_use",
            "cop_use", "cone_max_n", "wrench_error", "fell", "qp_failures")
    print(f"  {'plan':<8} {'mode':<10} {'variant':<9}" + "".join(f"{k:>16}" for k in keys))
    for plan, mode, vname, mt in table:
        print(f"  {plan:<8} {mode:<10} {vname:<9}"
              + "".join(f"{mt[k]:>16.4g}" if k in mt else f"{'-':>16}" for k in keys))


def print_verdicts(verdict_list, judged_modes):
    print(f"goals ({', '.join(judged_modes)}; no fall, slip <= 1 mm, lift <= 1 mm, output error <= 1 cm at the "
          "knots and at the end of the hold):")
    for v in verdict_list:
        print(f"  {v['plan']}: " + ("met" if v["goals_met"] else "missed: " + "; ".join(v["failed"])))


def study(spec: RunSpec, ctbench, base: Settings, env=None, modes=MODES):
    """The nominal replay over a grid of MuJoCo settings."""
    grid = {"timestep": (0.002, 0.001, 0.0005), "solref": ((0.02, 1.0), (0.005, 1.0), (0.002, 1.0)),
            "integrator": ("euler", "implicitfast", "rk4"), "geometry": ("box", "corners"),
            "cone": ("elliptic", "pyramidal"), "pd_hz": (5.0, 10.0, 20.0), "sole_scale": (1.0, 1.1)}
    rows = []
    # one factor at a time around the defaults, plus the solref x timestep grid
    variants = {base}
    for key, values in grid.items():
        for v in values:
            variants.add(dataclasses.replace(base, **{key: v}))
    for ts_, sr in itertools.product(grid["timestep"], grid["solref"]):
        if sr[0] >= 2 * ts_:  # MuJoCo: timeconst at least 2 time steps
            variants.add(dataclasses.replace(base, timestep=ts_, solref=sr))
    variants = sorted(variants, key=lambda s: (s.geometry, s.cone, s.integrator, s.timestep, s.solref))
    print(f"\nstudy ({len(variants)} settings; {' / '.join(modes)}):")
    print(f"  {'settings':<80}{'plan':<9}{'slip mm':>16}{'lift mm':>16}{'sink mm':>16}{'out err mm':>16}"
          f"{'wrench err':>16}")
    for vs in variants:
        rm = None
        for plan in spec.plans:
            rm = rm or ReplayModel(spec, ctbench, vs, plan.q[0], env)
            res = {mode: replay(rm, plan, mode)[0] for mode in modes}
            rows.append({"settings": dataclasses.asdict(vs), "plan": plan.name, **res})
            cell = lambda k, f=1e3: " / ".join(f"{res[mode][k] * f:.3g}" for mode in modes)  # noqa: E731
            print(f"  {vs.label():<80}{plan.name:<9}{cell('slip_m'):>16}{cell('lift_m'):>16}{cell('sink_m'):>16}"
                  f"{cell('output_error_m'):>16}{cell('wrench_error', 1):>16}")
    return rows


def parse_floats(text):
    return tuple(float(x) for x in text.split(","))


def parse_modes(text):
    modes = tuple(dict.fromkeys(x.strip() for x in text.split(",") if x.strip()))
    unknown = [x for x in modes if x not in MODES]
    if unknown or not modes:
        raise argparse.ArgumentTypeError(f"unknown controller(s) {unknown}; choose from {', '.join(MODES)}")
    return modes


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir")
    ap.add_argument("--ctbench", required=True, help="the ctbench binary (for `inspect`)")
    ap.add_argument("--json", help="write the verify stage's counters and metrics here")
    d = Settings()
    ap.add_argument("--timestep", type=float, default=d.timestep)
    ap.add_argument("--integrator", choices=sorted(INTEGRATORS), default=d.integrator)
    ap.add_argument("--cone", choices=sorted(CONES), default=d.cone)
    ap.add_argument("--geometry", choices=("box", "corners"), default=d.geometry)
    ap.add_argument("--solref", type=parse_floats, default=d.solref)
    ap.add_argument("--solimp", type=parse_floats, default=d.solimp)
    ap.add_argument("--sole-thickness", type=float, default=d.sole_thickness)
    ap.add_argument("--corner-radius", type=float, default=d.corner_radius)
    ap.add_argument("--planar-half-width", type=float, default=d.planar_half_width)
    ap.add_argument("--sole-scale", type=float, default=d.sole_scale,
                    help="the soles' half-sizes over the planned cone's (1: the same sole)")
    ap.add_argument("--hold", type=float, default=d.hold)
    ap.add_argument("--pd-hz", type=float, default=d.pd_hz)
    ap.add_argument("--pd-zeta", type=float, default=d.pd_zeta)
    ap.add_argument("--judge", type=parse_modes, default=GOAL_MODES,
                    help="the controllers whose replays the goals judge (default: qp)")
    ap.add_argument("--controllers", type=parse_modes, default=MODES,
                    help=f"comma-separated modes to replay (default: {','.join(MODES)})")
    g = QPGains()
    ap.add_argument("--qp-hz", type=float, default=g.kp_hz, help="the QP's tracking frequency (Hz; K_p = omega^2)")
    ap.add_argument("--qp-zeta", type=float, default=g.zeta, help="the QP's tracking damping ratio")
    ap.add_argument("--qp-contact-hz", type=float, default=g.contact_hz,
                    help="the QP's contact-task (Baumgarte) frequency (Hz)")
    ap.add_argument("--qp-w-acc", type=float, default=g.w_acc, help="the QP's weight on |qdd - qdd_des|^2")
    ap.add_argument("--qp-w-force", type=float, default=g.w_force, help="the QP's weight on |F - F_ref|^2")
    ap.add_argument("--qp-cop-inset", type=float, default=g.cop_inset,
                    help="the QP's soles are this much smaller on every side (m)")
    ap.add_argument("--qp-w-tau", type=float, default=g.w_tau, help="the QP's regularisation |tau - u_ff|^2")
    ap.add_argument("--no-robustness", action="store_true", help="skip the +-10 %% friction and mass replays")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--study", action="store_true", help="also replay over a grid of MuJoCo settings")
    args = ap.parse_args(argv)
    t0, c0 = time.time(), time.process_time()
    settings = Settings(timestep=args.timestep, integrator=args.integrator, cone=args.cone, geometry=args.geometry,
                        solref=args.solref, solimp=args.solimp, sole_thickness=args.sole_thickness,
                        corner_radius=args.corner_radius, planar_half_width=args.planar_half_width,
                        sole_scale=args.sole_scale,
                        hold=args.hold, pd_hz=args.pd_hz, pd_zeta=args.pd_zeta,
                        qp=QPGains(kp_hz=args.qp_hz, zeta=args.qp_zeta, contact_hz=args.qp_contact_hz,
                                   w_acc=args.qp_w_acc, w_force=args.qp_w_force, w_tau=args.qp_w_tau,
                                   cop_inset=args.qp_cop_inset))
    for name in ("resolved.yaml", "trajectory.parquet"):
        if not os.path.isfile(os.path.join(args.run_dir, name)):
            print(f"error: {args.run_dir}: no {name}", file=sys.stderr)
            return 1
    spec = load_run(args.run_dir)
    if not spec.plans:
        print(f"error: {args.run_dir}/trajectory.parquet: no knots", file=sys.stderr)
        return 1
    counters, series, table = replay_run(spec, args.ctbench, settings, robustness=not args.no_robustness,
                                         modes=args.controllers, judged_modes=args.judge)
    print(f"replay of {args.run_dir} in MuJoCo {mujoco.__version__} ({settings.label()}, "
          f"PD {settings.pd_hz:g} Hz, QP {settings.qp}, hold {settings.hold:g} s):")
    print_table(table)
    verdict_list = verdicts(spec.plans, table, args.judge)
    print_verdicts(verdict_list, args.judge)
    if not args.no_figures:
        figures(args.run_dir, spec, series, table)
    write_replay_table(args.run_dir, spec, series)
    write_replay_mcap(args.run_dir, spec, series, ReplayModel(spec, args.ctbench, settings, spec.plans[0].q[0]))
    if args.study:
        rows = study(spec, args.ctbench, settings, modes=args.controllers)
        with open(os.path.join(args.run_dir, "verify_study.json"), "w") as fh:
            json.dump(rows, fh, indent=1)
    if args.json:
        doc = {"status": "ok", "message": None, "cpu_s": time.process_time() - c0,
               "counters": counters, "metrics": {"replay_seconds": time.time() - t0}, "verdicts": verdict_list,
               "settings": dataclasses.asdict(settings), "mujoco": mujoco.__version__}
        with open(args.json, "w") as fh:
            json.dump(doc, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
