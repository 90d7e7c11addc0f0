#!/usr/bin/env python3
"""Tests of the Crocoddyl peers' contacts and obstacles (crocoddyl_contacts.py, issue 26), in
`.venv-crocoddyl`, one implementation against another:

- a rectangular sole's cone (Crocoddyl's `WrenchCone`, outer approximation, full sole sizes)
  holds exactly ctbench's 16 rows (`cones.cone_local_matrix`, the NumPy copy of
  `WrenchCone::local_matrix`) and `f_z >= 0`, for Valkyrie's sole and a shrunk one;
- with the margins its bounds are the cone of `F - f_min e_z`: on random wrenches, the rows
  hold exactly when ctbench's shifted cone holds;
- the obstacle residual's value is obstacles.rs's row at the output frame's translation, and
  its derivative matches central finite differences at random Draco configurations;
- the planar sole's friction residual is `mu (f_toe + f_heel) -+ f_x` of the three forces;
- the staged plan's chain (crocoddyl_reach.py, `solve_staged`), with a stub segment solver
  whose second of three segments does not converge: the chain goes on, each segment starts
  from the previous one's last kept state (ctbench's guess with its first knot replaced, the
  start-output check on the first segment only), the totals sum the segments and the plan is
  not converged (2 of 3 segments converged).

Usage: .venv-crocoddyl/bin/python scripts/peers/test_crocoddyl_contacts.py (exit status 1 on
any failure)
"""

from __future__ import annotations

import sys
from pathlib import Path

import crocoddyl
import numpy as np
import pinocchio as pin

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
from cones import cone_local_matrix  # noqa: E402
from crocoddyl_contacts import FrictionResidual, RectangleSole, obstacle_residuals  # noqa: E402
from crocoddyl_reach import solve_staged  # noqa: E402
from obstacle_rows import row_value, super_ellipse  # noqa: E402

FAILURES: list[str] = []
DRACO = HERE.parent.parent / "robots" / "urdf" / "draco_one_leg.urdf"


def expect(ok: bool, what: str) -> None:
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        FAILURES.append(what)


def rows_match(a: np.ndarray, b: np.ndarray) -> bool:
    """Every row of `a` is a row of `b` and back (to 1e-12)."""
    def within(x, m):
        return all(np.min(np.abs(m - r).max(axis=1)) < 1e-12 for r in x)
    return a.shape == b.shape and within(a, b) and within(b, a)


def test_rectangle_cone() -> None:
    for mu, x, y in ((0.7, 0.135, 0.08), (0.56, 0.115, 0.06)):
        sole = RectangleSole(pin.Model(), {"frame": "s", "friction": mu, "half_length": x, "half_width": y}, 0.0)
        cone = crocoddyl.WrenchCone(np.eye(3), mu, sole.sizes, 4, False, 0.0, np.inf)
        a, lb, ub = np.asarray(cone.A), np.asarray(cone.lb), np.asarray(cone.ub)
        normal = [i for i in range(a.shape[0]) if np.allclose(a[i], [0, 0, 1, 0, 0, 0])]
        rest = np.delete(a, normal, axis=0)
        expect(len(normal) == 1 and lb[normal[0]] == 0.0 and np.isinf(ub[normal[0]]),
               f"mu {mu}, sole {x} x {y}: one extra row, f_z >= 0")
        expect(rows_match(rest, cone_local_matrix("rectangle", mu, x, y)) and np.all(np.delete(ub, normal) == 0.0),
               f"mu {mu}, sole {x} x {y}: the other 16 rows are ctbench's, <= 0")


def test_rectangle_margins() -> None:
    contact = {"frame": "foot_sole", "friction": 0.7, "half_length": 0.135, "half_width": 0.08}
    margins = {"cop": 0.02, "friction_scale": 0.8, "min_normal_force": 10.0}
    model = pin.buildModelFromUrdf(str(DRACO))
    sole = RectangleSole(model, contact, margins["cop"])
    state = crocoddyl.StateMultibody(model)
    _, lb, ub = sole.cone(state, model.nv, margins)
    a = np.asarray(crocoddyl.WrenchCone(np.eye(3), 0.56, sole.sizes, 4, False, 0.0, np.inf).A)
    w = cone_local_matrix("rectangle", 0.56, 0.115, 0.06)
    rng = np.random.default_rng(0)
    agree = inside = 0
    for _ in range(2000):
        f = rng.normal(0.0, 1.0, 6) * [30, 30, 60, 3, 3, 3] + [0, 0, 40, 0, 0, 0]
        ours = bool(np.all(w @ (f - [0, 0, 10.0, 0, 0, 0]) <= 0.0))
        theirs = bool(np.all(a @ f <= ub) and np.all(a @ f >= lb))
        agree += ours == theirs
        inside += ours
    expect(agree == 2000 and 0 < inside < 2000,
           f"margins: the shifted cone's verdict on 2000 random wrenches agrees ({agree}; {inside} inside)")


def test_obstacle() -> None:
    model = pin.buildModelFromUrdf(str(DRACO))
    state = crocoddyl.StateMultibody(model)
    frame = model.getFrameId("body")
    # The problem file's box and rule, through the same conversion as the CasADi peer, whose
    # cost agrees with ctbench's (check_outputs.py's cost gap): ties this row to obstacles.rs.
    box = {"shape": "box", "name": "table", "min": [0.14, 0.40], "max": [0.19, 0.46]}
    rule = {"enabled": True, "exponent": 8, "margin": 0.01}
    [(_, r)] = obstacle_residuals(state, model.nv, frame, [0, 2], [box], rule)
    centre, semi, p = super_ellipse(box, rule, 2, "test")
    data = r.createData(crocoddyl.DataCollectorMultibody(pin.Data(model)))
    rng = np.random.default_rng(1)
    worst_value, worst_grad = 0.0, 0.0
    for _ in range(20):
        x = np.concatenate([pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq)), np.zeros(model.nv)])
        pd = data.shared.pinocchio
        value = residual(r, data, model, x, pd)
        pdata = model.createData()
        pin.framesForwardKinematics(model, pdata, x[:model.nq])
        y = pdata.oMf[frame].translation[[0, 2]]
        expected = row_value(y, centre, semi, p)
        worst_value = max(worst_value, abs(value - expected))
        pin.computeJointJacobians(model, data.shared.pinocchio, x[:model.nq])
        r.calcDiff(data, x, np.zeros(model.nv))
        grad = np.asarray(data.Rx).ravel()
        fd = np.zeros(2 * model.nv)
        for i in range(model.nv):
            e = np.zeros(2 * model.nv)
            e[i] = 1e-6
            fd[i] = (residual(r, data, model, x + e, pd) - residual(r, data, model, x - e, pd)) / 2e-6
        worst_grad = max(worst_grad, float(np.abs(grad - fd).max() / max(1.0, np.abs(fd).max())))
    expect(worst_value < 1e-12, f"obstacle row equals the CasADi peer's (obstacle_rows.py) at 20 configurations ({worst_value:.1e})")
    expect(worst_grad < 1e-6, f"obstacle row's derivative matches finite differences ({worst_grad:.1e})")


def residual(r, data, model, x, pdata) -> float:
    """`r`'s value at `x`, with the kinematics its shared data needs."""
    pin.framesForwardKinematics(model, pdata, x[:model.nq])
    r.calc(data, x, np.zeros(model.nv))
    return float(np.asarray(data.r)[0])


class Fixed(crocoddyl.ResidualModelAbstract):
    """A one-dimensional residual of fixed value and Jacobian (a stand-in force)."""

    def __init__(self, state, value: float, jac: np.ndarray):
        crocoddyl.ResidualModelAbstract.__init__(self, state, 1, state.nv, True, True, True)
        self.value, self.jac = value, jac

    def calc(self, data, x, u=None):
        data.r = np.array([self.value])

    def calcDiff(self, data, x, u=None):
        data.Rx = self.jac.reshape(1, -1)
        data.Ru = np.zeros((1, self.nu))


def test_friction() -> None:
    model = pin.buildModelFromUrdf(str(DRACO))
    state = crocoddyl.StateMultibody(model)
    rng = np.random.default_rng(2)
    forces, jacs = [30.0, 50.0, -12.0], [rng.normal(size=2 * model.nv) for _ in range(3)]
    r = FrictionResidual(state, model.nv, [Fixed(state, f, j) for f, j in zip(forces, jacs)], 0.4)
    data = r.createData(crocoddyl.DataCollectorMultibody(pin.Data(model)))
    x, u = np.zeros(2 * model.nv), np.zeros(model.nv)
    r.calc(data, x, u)
    r.calcDiff(data, x, u)
    rows = np.array([[0.4, 0.4, -1.0], [0.4, 0.4, 1.0]])
    expect(np.allclose(np.asarray(data.r), [0.4 * 80 + 12, 0.4 * 80 - 12]) and np.allclose(np.asarray(data.Rx), rows @ np.vstack(jacs)),
           "friction residual: mu (f_toe + f_heel) -+ f_x and its Jacobian")


def test_staged_chain() -> None:
    nv, calls = 2, []

    def stub(prob, plan, repeats):
        """Moves every coordinate by +1 over two kept knots; the second segment does not converge."""
        calls.append(plan)
        x0 = np.asarray(plan["x0"])
        q = [x0[:nv].tolist(), (x0[:nv] + 1.0).tolist()]
        qd = [x0[nv:].tolist(), (x0[nv:] + 1.0).tolist()]
        i = len(calls)
        return {"status": f"segment {i}", "converged": i != 2, "iterations": 10 * i, "cost": float(i),
                "own_cost": 2.0 * i, "constraint_violation": 0.1 * i, "setup_seconds": 0.5,
                "solve_seconds": [1.0], "knots": {"q": q, "qd": qd, "u": [[0.0]], "f": [[0.0]]}}

    guess = [9.0] * 10
    plan = {"x0": [0.0] * 4, "y0": [0.3, 0.4], "settings": {"dt": 0.01},
            "segments": [{"guess": guess, "target": [0.0, 0.0]} for _ in range(3)]}
    r = solve_staged({"robot": {"joints": ["a", "b"]}}, plan, 1, stub)
    starts = [c["x0"] for c in calls]
    expect(len(r["segments"]) == 3 and starts == [[0.0] * 4, [1.0] * 4, [2.0] * 4],
           f"staged chain: goes on past the unconverged segment, each from the last kept state ({starts})")
    expect([c["guess"][:4] for c in calls] == starts and all(c["guess"][4:] == guess[4:] for c in calls),
           "staged chain: ctbench's guess with its first knot set to the peer's start")
    expect([c["y0"] for c in calls] == [[0.3, 0.4], None, None], "staged chain: the start-output check on the first segment only")
    expect(not r["converged"] and r["converged_segments"] == 2 and r["status"] == "2 of 3 segments converged"
           and r["iterations"] == 60 and r["cost"] == 6.0 and r["own_cost"] == 12.0
           and abs(r["constraint_violation"] - 0.3) < 1e-15 and r["solve_seconds"] == [3.0],
           f"staged chain: totals summed, not converged with 2 of 3 segments ({r['status']})")


def main() -> int:
    test_rectangle_cone()
    test_rectangle_margins()
    test_obstacle()
    test_friction()
    test_staged_chain()
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
