"""The contacts and obstacles of a ctbench problem as Crocoddyl poses them (shared by the
Box-FDDP peer, crocoddyl_reach.py, and the CSQP peer, crocoddyl_csqp.py).

A sole is one of two kinds, after ctbench's `WrenchCone` (robots/src/contact.rs):

- **planar** (Draco's one-leg sole, `F = [f_x, f_z, tau_y]`): three 1-D contacts in world axes
  (`ContactModel1D`, `LOCAL_WORLD_ALIGNED`): the vertical force at the toe and at the heel
  (`x = +-(d_x - inset)`, `inset` the CoP margin of the CSQP peer) and the horizontal force at
  the sole centre. Crocoddyl's 3-D and 6-D contacts would add rows that are identically zero
  on a planar model (a rank-deficient `J M^-1 J^T`). Together the three span exactly `F`; with
  toe and heel at `+-d_x` the CoP rows `|tau_y| <= d_x f_z` of eq. 37 are exactly
  `f_toe, f_heel >= 0`, and the friction rows `|f_x| <= mu f_z` couple the three forces (no
  shipped residual does: `FrictionResidual` below combines the three shipped ones);
- **rectangle** (Valkyrie's two feet, `F = [f; tau]`): one 6-D contact per sole
  (`ContactModel6D`, `LOCAL`: the wrench in the sole's axes about its centre, the frame ctbench
  writes its cone in) at ctbench's planned pose, and the cone as
  `ResidualModelContactWrenchCone` over `crocoddyl.WrenchCone(I, mu, [2X, 2Y], 4, False)`: with
  the outer approximation (`inner_appr = False`) and the full sole sizes its first 16 rows are
  ctbench's 16 (friction pyramid, CoP, yaw torque; checked row for row against
  `cones.cone_local_matrix` by test_crocoddyl_contacts.py), plus `f_z >= 0`. The margins shift the cone as
  ctbench's margins.rs does: sizes less the CoP margin, `friction_scale mu`, and every row
  bounded by `A f_min e_z` (the cone of `F - f_min e_z`).

Both hold the contact at the acceleration level with Baumgarte gains `[KP, KD]` (chosen;
Crocoddyl's examples use `[0, 50]`), so the pose drifts a little: the independent check
measures it.

Obstacles (`ObstacleResidual`): the smooth row of algorithms/src/trajopt/obstacles.rs,
`g(y) = (sum_i z_i^p + delta)^(1/p) - (1 + delta)^(1/p) >= 0`, `z_i = (y_i - c_i) / a_i` at the
output frame's translation `y`, through the shipped `ResidualModelFrameTranslation` and the
chain rule.
"""

from __future__ import annotations

import crocoddyl
import numpy as np
import pinocchio as pin

KP, KD = 0.0, 50.0  # Baumgarte gains (chosen; Crocoddyl's examples use [0, 50])
from obstacle_rows import DELTA, super_ellipse  # noqa: E402  (NumPy only, shared with the CasADi peer)


class PlanarSole:
    """Draco's planar sole as three 1-D contacts (toe and heel vertical, centre horizontal)."""

    dim = 3

    def __init__(self, model: pin.Model, contact: dict, inset: float):
        self.contact = contact
        self.sole = sole = model.getFrameId(contact["frame"])
        self.half = d = contact["half_length"] - inset
        self.ends = []
        for name, sign in (("peer_toe", 1.0), ("peer_heel", -1.0)):
            f = model.frames[sole]
            placement = f.placement * pin.SE3(np.eye(3), np.array([sign * d, 0.0, 0.0]))
            self.ends.append(model.addFrame(pin.Frame(name, f.parentJoint, f.parentFrame, placement, pin.FrameType.OP_FRAME)))
        self.names = ("toe_z", "heel_z", "sole_x")

    def add_contacts(self, cm, state, nu, data):
        """The three 1-D contacts, at their places in `data` (the start)."""
        ry = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # its z axis is world x
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        gains = np.array([KP, KD])
        for fid, name in zip(self.ends, self.names[:2]):
            cm.addContact(name, crocoddyl.ContactModel1D(state, fid, data.oMf[fid].translation[2], lwa, np.eye(3), nu, gains))
        cm.addContact("sole_x", crocoddyl.ContactModel1D(state, self.sole, data.oMf[self.sole].translation[0], lwa, ry, nu, gains))

    def force(self, state, nu, name: str):
        """The 1-D force of contact `name` as a residual."""
        fid = {"toe_z": self.ends[0], "heel_z": self.ends[1], "sole_x": self.sole}[name]
        return crocoddyl.ResidualModelContactForce(state, fid, pin.Force.Zero(), 1, nu)

    def add_wrench_cost(self, costs, state, nu, qc: np.ndarray, scale: float):
        """`F^T Q_c F` (the three forces, weighted by `Q_c`'s normal-force entry)."""
        for name in self.names:
            w = crocoddyl.ActivationModelWeightedQuad(np.full(1, 2.0 * qc[1] * scale))
            costs.addCost(name + "_force", crocoddyl.CostModelResidual(state, w, self.force(state, nu, name)), 1.0)

    def add_cone_barrier(self, costs, state, nu, weight: float):
        """Box-FDDP's CoP rows `f_toe, f_heel >= 0` as quadratic barriers (friction not posed)."""
        for name in self.names[:2]:
            barrier = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(np.zeros(1), np.full(1, np.inf)))
            costs.addCost(name + "_cop", crocoddyl.CostModelResidual(state, barrier, self.force(state, nu, name)), weight)

    def add_cone_rows(self, cm, state, nu, margins: dict):
        """CSQP's hard cone: `f_toe, f_heel >= f_min / 2` at the shrunk ends (exactly ctbench's
        shrunk CoP row `|tau_y| <= (d_x - m)(f_z - f_min)`) and the friction rows
        `|f_x| <= s mu (f_toe + f_heel - f_min)`."""
        f_min = margins.get("min_normal_force", 0.0)
        mu = margins.get("friction_scale", 1.0) * self.contact["friction"]
        for name in self.names[:2]:
            cm.addConstraint(name + "_cop", crocoddyl.ConstraintModelResidual(state, self.force(state, nu, name), np.full(1, f_min / 2), np.full(1, np.inf)))
        friction = FrictionResidual(state, nu, [self.force(state, nu, n) for n in self.names], mu)
        cm.addConstraint("friction", crocoddyl.ConstraintModelResidual(state, friction, np.full(2, mu * f_min), np.full(2, np.inf)))

    def jacobian(self, model, data) -> np.ndarray:
        """The rows of ctbench's `J_c` (world-aligned `[v_x, v_z, w_y]` of the sole centre)."""
        return pin.getFrameJacobian(model, data, self.sole, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[[0, 2, 4], :]


class RectangleSole:
    """A rectangular sole (Valkyrie) as one 6-D contact with Crocoddyl's wrench cone."""

    dim = 6

    def __init__(self, model: pin.Model, contact: dict, inset: float):
        self.contact = contact
        self.sole = model.getFrameId(contact["frame"])
        self.name = contact["frame"]
        self.sizes = 2.0 * np.array([contact["half_length"] - inset, contact["half_width"] - inset])

    def add_contacts(self, cm, state, nu, data):
        """The 6-D contact at ctbench's planned pose (the start's, if the file has none)."""
        c = self.contact
        if "target_translation" in c:
            pref = pin.SE3(np.asarray(c["target_rotation"]), np.asarray(c["target_translation"]))
        else:
            pref = data.oMf[self.sole].copy()
        gains = np.array([KP, KD])
        cm.addContact(self.name, crocoddyl.ContactModel6D(state, self.sole, pref, pin.ReferenceFrame.LOCAL, nu, gains))

    def force(self, state, nu):
        return crocoddyl.ResidualModelContactForce(state, self.sole, pin.Force.Zero(), 6, nu)

    def add_wrench_cost(self, costs, state, nu, qc: np.ndarray, scale: float):
        w = crocoddyl.ActivationModelWeightedQuad(2.0 * qc * scale)
        costs.addCost(self.name + "_force", crocoddyl.CostModelResidual(state, w, self.force(state, nu)), 1.0)

    def cone(self, state, nu, margins: dict):
        """The cone residual and its bounds (the cone of `F - f_min e_z`, as margins.rs)."""
        mu = margins.get("friction_scale", 1.0) * self.contact["friction"]
        cone = crocoddyl.WrenchCone(np.eye(3), mu, self.sizes, 4, False, 0.0, np.inf)
        shift = cone.A @ np.array([0.0, 0.0, margins.get("min_normal_force", 0.0), 0.0, 0.0, 0.0])
        lb, ub = np.asarray(cone.lb, dtype=float), np.asarray(cone.ub, dtype=float)
        lb = np.where(np.isfinite(lb), lb + shift, lb)
        ub = np.where(np.isfinite(ub), ub + shift, ub)
        return crocoddyl.ResidualModelContactWrenchCone(state, self.sole, cone, nu, True), lb, ub

    def add_cone_barrier(self, costs, state, nu, weight: float):
        """Box-FDDP's cone (all 17 rows, friction included) as a quadratic barrier."""
        r, lb, ub = self.cone(state, nu, {})
        barrier = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lb, ub))
        costs.addCost(self.name + "_cone", crocoddyl.CostModelResidual(state, barrier, r), weight)

    def add_cone_rows(self, cm, state, nu, margins: dict):
        """CSQP's hard cone, with the margins."""
        r, lb, ub = self.cone(state, nu, margins)
        cm.addConstraint(self.name + "_cone", crocoddyl.ConstraintModelResidual(state, r, lb, ub))

    def jacobian(self, model, data) -> np.ndarray:
        """ctbench's `J_c` rows of the sole: the world-aligned Jacobian of its centre."""
        return pin.getFrameJacobian(model, data, self.sole, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)


def soles(model: pin.Model, contacts: list, inset: float) -> list:
    """The soles of the problem file's contacts (frames added to `model` where needed)."""
    kinds = {"planar": PlanarSole, "rectangle": RectangleSole}
    out = []
    for c in contacts:
        if c["cone"] not in kinds:
            raise SystemExit(f"crocoddyl peer: cone '{c['cone']}' is not posed (planar or rectangle)")
        out.append(kinds[c["cone"]](model, c, inset))
    if sum(c["cone"] == "planar" for c in contacts) > 1:
        # A planar sole's contacts and rows carry fixed names (toe_z, friction, ...); Crocoddyl
        # would skip a second sole's with a warning only.
        raise SystemExit("crocoddyl peer: more than one planar sole is not posed")
    return out


def call(method, data, x, u):
    """`method(data, x, u)`, or `method(data, x)` on a terminal node (no control)."""
    return method(data, x) if u is None else method(data, x, u)


class CombinedResidual(crocoddyl.ResidualModelAbstract):
    """`rows @ [r_1; ...; r_m]` of one-dimensional residuals `parts` (and their derivatives)."""

    def __init__(self, state, nu, parts: list, rows: np.ndarray):
        crocoddyl.ResidualModelAbstract.__init__(self, state, rows.shape[0], nu, True, True, True)
        self.parts, self.rows = parts, rows

    def calc(self, data, x, u=None):
        for m, d in zip(self.parts, data.parts):
            call(m.calc, d, x, u)
        data.r = self.rows @ np.array([float(d.r[0]) for d in data.parts])

    def calcDiff(self, data, x, u=None):
        for m, d in zip(self.parts, data.parts):
            call(m.calcDiff, d, x, u)
        # (The bindings hand a one-row Jacobian over as a vector.)
        data.Rx = self.rows @ np.vstack([np.reshape(d.Rx, (1, -1)) for d in data.parts])
        data.Ru = self.rows @ np.vstack([np.reshape(d.Ru, (1, -1)) for d in data.parts])

    def createData(self, collector):
        return PartsData(self, collector)


def FrictionResidual(state, nu, forces: list, mu: float) -> CombinedResidual:
    """`[mu (f_toe + f_heel) - f_x, mu (f_toe + f_heel) + f_x]` over the forces
    `[f_toe, f_heel, f_x]` (both rows `>= mu f_min` with the minimum normal force)."""
    return CombinedResidual(state, nu, forces, np.array([[mu, mu, -1.0], [mu, mu, 1.0]]))


class PartsData(crocoddyl.ResidualDataAbstract):
    def __init__(self, model, collector):
        crocoddyl.ResidualDataAbstract.__init__(self, model, collector)
        self.parts = [m.createData(collector) for m in model.parts]


class ObstacleResidual(crocoddyl.ResidualModelAbstract):
    """One smooth obstacle row `g(y)` of obstacles.rs at the output `y = p[axes]` of the output
    frame (`g >= 0` outside)."""

    def __init__(self, state, nu, frame: int, axes: list, centre, semi_axes, p: int):
        crocoddyl.ResidualModelAbstract.__init__(self, state, 1, nu, True, False, False)
        self.translation = crocoddyl.ResidualModelFrameTranslation(state, frame, np.zeros(3), nu)
        self.axes, self.centre, self.semi, self.p = list(axes), np.asarray(centre), np.asarray(semi_axes), p

    def value_and_gradient(self, y):
        z = (y - self.centre) / self.semi
        s = float(np.sum(z ** self.p)) + DELTA
        g = s ** (1.0 / self.p) - (1.0 + DELTA) ** (1.0 / self.p)
        grad = s ** (1.0 / self.p - 1.0) * z ** (self.p - 1) / self.semi
        return g, grad

    def calc(self, data, x, u=None):
        call(self.translation.calc, data.part, x, u)
        data.r = np.array([self.value_and_gradient(np.asarray(data.part.r)[self.axes])[0]])

    def calcDiff(self, data, x, u=None):
        call(self.translation.calcDiff, data.part, x, u)
        _, grad = self.value_and_gradient(np.asarray(data.part.r)[self.axes])
        data.Rx = np.reshape(grad @ np.asarray(data.part.Rx)[self.axes, :], (1, -1))

    def createData(self, collector):
        return ObstacleData(self, collector)


class ObstacleData(crocoddyl.ResidualDataAbstract):
    def __init__(self, model, collector):
        crocoddyl.ResidualDataAbstract.__init__(self, model, collector)
        self.part = model.translation.createData(collector)


def obstacle_residuals(state, nu, frame: int, axes: list, obstacles: list, rule: dict) -> list:
    """The obstacle rows of the problem (none when `rule` disables them): a box of half-sizes
    `h` as the super-ellipse of semi-axes `(h + margin) n^(1/p)`, a ball as `p = 2`."""
    if not obstacles or not rule["enabled"]:
        return []
    rows = []
    for o in obstacles:
        centre, semi, p = super_ellipse(o, rule, len(axes), "crocoddyl peer")
        rows.append((o["name"], ObstacleResidual(state, nu, frame, axes, centre, semi, p)))
    return rows
