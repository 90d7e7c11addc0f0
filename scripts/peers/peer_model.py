"""The robot of a peer problem file as a Pinocchio model (shared by the peers; no CasADi here,
so that the Crocoddyl peer runs in its own venv)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Callable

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
