"""The robot of a peer problem file as a Pinocchio model (shared by the peers; no CasADi here,
so that the Crocoddyl peer runs in its own venv)."""

from __future__ import annotations

import pinocchio as pin


def load_model(robot: dict) -> pin.Model:
    """The Pinocchio model of the robot, in ctbench's joint order (checked)."""
    if robot.get("base", "none") != "none":
        raise SystemExit(
            f"peer: base '{robot['base']}' is not supported (only URDFs that hold their own "
            "virtual joints, base: none, as the one-leg Draco)"
        )
    model = pin.buildModelFromUrdf(robot["urdf"])
    locked = robot.get("locked", {})
    if locked:
        qref = pin.neutral(model)
        ids = []
        for name, value in locked.items():
            jid = model.getJointId(name)
            qref[model.joints[jid].idx_q] = value
            ids.append(jid)
        model = pin.buildReducedModel(model, ids, qref)
    names = [model.names[i] for i in range(1, model.njoints)]
    if names != robot["joints"]:
        raise SystemExit(f"peer: joint order {names} differs from ctbench's {robot['joints']}")
    return model
