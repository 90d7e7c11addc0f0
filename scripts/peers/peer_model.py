"""The robot of a peer problem file as a Pinocchio model (shared by the peers; no CasADi here,
so that the Crocoddyl peer runs in its own venv)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Callable

import numpy as np
import pinocchio as pin


# A chained base's one-degree-of-freedom joints (robots/src/model.rs, `BaseKind`).
JOINTS = {"x": pin.JointModelPX, "y": pin.JointModelPY, "z": pin.JointModelPZ,
          "rx": pin.JointModelRX, "ry": pin.JointModelRY, "rz": pin.JointModelRZ}


def with_base(model: pin.Model, chain: list[str]) -> pin.Model:
    """`model` (a URDF built without a root joint) on the chain of one-degree-of-freedom joints
    `chain` (names `base_<axis>`, massless bodies), as ctbench builds its `planar` and `spatial`
    bases: world -> base_x -> ... -> the URDF's root link."""
    if not chain:
        return model
    base = pin.Model()
    parent = 0
    for name in chain:
        parent = base.addJoint(parent, JOINTS[name.removeprefix("base_")](), pin.SE3.Identity(), name)
        base.appendBodyToJoint(parent, pin.Inertia.Zero(), pin.SE3.Identity())
    frame = base.addFrame(pin.Frame("ctbench_base", parent, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return pin.appendModel(base, model, frame, pin.SE3.Identity())


def lock(model: pin.Model, locked: dict) -> pin.Model:
    """The reduced model with `locked` joints fused at their values (ctbench's `robot.locked`)."""
    if not locked:
        return model
    qref = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        if not model.existJointName(name):
            raise SystemExit(f"peer: locked joint {name} is not in the URDF")
        jid = model.getJointId(name)
        qref[model.joints[jid].idx_q] = value
        ids.append(jid)
    return pin.buildReducedModel(model, ids, qref)


def load_model(robot: dict, any_order: bool = False) -> pin.Model:
    """The Pinocchio model of the robot, in ctbench's joint order (checked; with `any_order`
    the same joints in Pinocchio's depth-first order, for a caller that maps them): the URDF on
    ctbench's base chain (`base`: none, planar or spatial; the chain's joint names come first in
    `joints`), its locked joints fused, and ctbench's own frames (`frames`: a link and a
    placement in it, as the Valkyrie soles) added where the URDF has none of that name."""
    base = robot.get("base", "none")
    chain = [j for j in robot["joints"] if j.startswith("base_")] if base != "none" else []
    expected = {"none": 0, "planar": 3, "spatial": 6}.get(base)
    if expected is None or len(chain) != expected:
        raise SystemExit(f"peer: base '{base}' with the base joints {chain} is not supported")
    model = lock(with_base(pin.buildModelFromUrdf(robot["urdf"]), chain), robot.get("locked", {}))
    for f in robot.get("frames", []):
        if model.existFrame(f["name"]):
            continue
        link = model.frames[model.getFrameId(f["link"], pin.FrameType.BODY)]
        placement = link.placement * pin.SE3(np.asarray(f["rotation"]), np.asarray(f["translation"]))
        frame_id = model.getFrameId(f["link"], pin.FrameType.BODY)
        model.addFrame(pin.Frame(f["name"], link.parentJoint, frame_id, placement, pin.FrameType.OP_FRAME))
    names = [model.names[i] for i in range(1, model.njoints)]
    if names != robot["joints"] and not (any_order and sorted(names) == sorted(robot["joints"])):
        raise SystemExit(f"peer: joint order {names} differs from ctbench's {robot['joints']}")
    return model


def weight(w, n: int) -> np.ndarray:
    """A weight of the problem file (a scalar or one value per entry) as `n` numbers."""
    return np.full(n, float(w)) if np.isscalar(w) else np.asarray(w, dtype=float)


def limits(values: list, sign: float) -> np.ndarray:
    """A limit list of the problem file as numbers: an unbounded entry (JSON `null`, ctbench's
    infinite limit, as on a floating base's virtual joints) is `sign * inf`."""
    return np.array([sign * np.inf if v is None else float(v) for v in values])


def joint_bounds(lower, upper, q0, margin):
    """`Margins::joint_bounds` (algorithms/src/trajopt/margins.rs): finite limits moved inward
    by `margin`, never past the start `q0`."""
    lo = np.where(np.isfinite(lower), np.maximum(np.minimum(lower + margin, q0), lower), lower)
    hi = np.where(np.isfinite(upper), np.minimum(np.maximum(upper - margin, q0), upper), upper)
    return lo, hi


def max_iterations(prob: dict, peer: str, default: int) -> int:
    """The iteration cap of `peer` (`crocoddyl`, `csqp`): the problem file's
    `max_iterations[peer]` (`stages.peers.max_iterations`), else the script's `default`."""
    return int((prob.get("max_iterations") or {}).get(peer, default))


def run_peer_cli(doc: str, solve: Callable[[dict, str, int], dict]) -> None:
    """The command line every peer script shares: `PROBLEM --plan P --out FILE --repeats N`
    (the peers stage's call), writing `solve(problem, plan, repeats)` as JSON."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("problem", type=Path)
    ap.add_argument("--plan", default="segment")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    prob = json.loads(a.problem.read_text())
    a.out.write_text(json.dumps(solve(prob, a.plan, max(1, a.repeats))))
