#!/usr/bin/env python3
"""Check a run's recorded optimised trajectory with Pinocchio, independently of the Rust code
(issue 12, "How it is checked", last bullet).

Usage (the venv of scripts/setup_venv.sh):

    check_trajectory_pinocchio.py RUN_DIR... [--ctbench target/release/ctbench]
        [--tol-phi 1e-7] [--tol-cone 1e-6] [--tol-limit 1e-6] [--tol-dyn 1e-6]
        [--tol-defect 1e-6] [--json FILE]

A run directory holds `resolved.yaml` (robot name, base, locked joints, contacts with frame,
cone kind, friction, half_length, half_width) and `trajectory.parquet` (one row per knot:
plan, segment, knot, t, q.<joint>, qd.<joint>, u.<joint>, f.<i>, y.<i>). From the Rust side only
the model's *description* is taken (`ctbench inspect --json`: the joint order, the URDF path,
the contact frames' links and placements); every quantity below is recomputed with Pinocchio
(the model built by scripts/cross_check_dynamics.py's PinocchioSide: the project's base chain as
a JointModelComposite, locked joints fused by pin.buildReducedModel) and numpy.

At every knot of every plan (all its segments, in order), five figures:

1. **phi** (eq. 4): every contact frame's pose against its planned pose, the frame's pose at
   the plan's first knot: `max(|p - p_d|_inf, |log3(R R_d^T)|_inf)` (m, rad), max over knots
   and contacts; must be <= --tol-phi (1e-7: the NLP stops at a constraint violation of 1e-8
   on its scaled rows; measured 1.2e-8 on the CI Draco segment with margins, 2026-12-20).
2. **cone** (eq. 6, eq. 37): the largest cone row of every recorded wrench `f_k` (N, N m),
   written here from the contact parameters, in the contact frame of q_k (the recorded wrench
   is world-aligned, about the sole centre, linear first; rotated by `R^T`):
   - planar `F = [f_x, f_z, tau_y]`: `|f_x| - mu f_z`, `|tau_y| - d f_z` (eq. 37);
   - rectangle `F = [f; tau]`, half-sizes X, Y: Caron, Pham and Nakamura (ICRA 2015) in closed
     form, `|f_x| - mu f_z`, `|f_y| - mu f_z`, `|tau_x| - Y f_z`, `|tau_y| - X f_z`,
     `tau_min - tau_z`, `tau_z - tau_max` with `tau_min = -mu (X + Y) f_z + |Y f_x - mu tau_x|
     + |X f_y - mu tau_y|`, `tau_max = mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|`
     (the maximum over the sign choices of the 16 rows of robots' `local_matrix`).
   Must be <= --tol-cone (1e-6).
3. **limits** (`h_i`, `h_u`): the largest excess of q, |qd| and |u| over Pinocchio's
   lowerPositionLimit / upperPositionLimit / velocityLimit / effortLimit (read from the URDF),
   matched by joint name; the virtual joints of the project's base chain are unbounded
   (negative: inside, by that much). Must be <= --tol-limit.
4. **com**: the smallest signed distance (m, positive inside) of the ground projection of
   pin.centerOfMass to the boundary of the support polygon: the convex hull of the corners
   `p_d + R_d [+-X, +-Y, 0]` of the rectangle soles at their planned poses, or for planar
   contacts the interval of the soles' `p_d + R_d [+-d, 0, 0]` along x. Must be >= 0.
5. **dyn** (eq. 3, the implicit-Euler impulse form of the transcription): within each segment
   `r_k = M(q_k)(qd_{k+1} - qd_k) + dt (b(q_k, qd_k) - S^T u_k - J_c(q_k)^T F_k)`, with
   pin.crba, pin.rnea(q, qd, 0) and pin.computeFrameJacobian (LOCAL_WORLD_ALIGNED; planar
   contacts keep rows [0, 2, 4] of the 6-D Jacobian, rectangles all 6), max |r_k|_inf over knots
   divided by the largest generalized impulse of its terms (|M dqd|, dt |b|, dt |S^T u|,
   dt |J^T F|, inf norms, max over the plan's knots). Must be <= --tol-dyn (1e-6).
   Beside it the position defect `|q_{k+1} - q_k - dt qd_{k+1}|_inf` (rad or m), <= --tol-defect.

6. **yardstick** (issue 26): the plan's yardstick recomputed here from `trajectory.parquet` and
   `resolved.yaml` alone, against the `<plan>_yardstick_*` counters of the run's nlp stage
   (record.json), each within 1e-9 relative (--tol-yardstick): on the joined trajectory (every
   segment's knots but its last, then the last segment's last knot) toward the final goal
   (`target`, `f_y(q_0) + target_offset` for a segment plan, else the experiment's `goal`), with
   `x_0` the first knot and the weights of `stages.nlp.trajopt`: eqs. 34-35 (`sum_{k<N} e_y^T
   Q_y e_y + F_k^T Q_c F_k + e_x^T Q_x e_x`, plus the final `e_y^T Q_y e_y + F_f^T Q_c F_f`, `F_f`
   the last knot's wrench or, when it has none, the one before), the effort `sum |u_k|^2 dt`
   over the running torques, the duration `N dt`, the output path length, and over every knot
   the smallest CoP distance to a sole edge, the largest friction ratio
   `|f_t| / (mu f_n)` (contact frame, as the cone above) and the smallest joint-limit distance.

One line per run and plan, PASS or FAIL; exit status 1 if any plan fails (2 on bad input).
`--json FILE` writes every figure.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import sys

import numpy as np

try:
    import pandas as pd
    import pinocchio as pin
    import yaml
except ImportError as exc:  # pragma: no cover - environment problem
    sys.exit(f"error: {exc}; run this script with the venv of scripts/setup_venv.sh")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ctbench_models import BASE_CHAINS, REPO, CtbenchError, ctbench_inspect  # noqa: E402
from cross_check_dynamics import LWA, PinocchioSide  # noqa: E402
from plot_fig5a import read_resolved  # noqa: E402  (resolved.yaml with its YAML tags)

PLANAR_ROWS = [0, 2, 4]


class InputError(RuntimeError):
    pass


# --------------------------------------------------------------------------------------
# Cones and the support polygon (written here from the contact parameters)
# --------------------------------------------------------------------------------------


def cone_rows(kind, mu, x, y, f_local):
    """The cone rows (<= 0 inside) of a wrench in the contact frame."""
    if kind == "planar":
        fx, fz, ty = f_local
        return np.array([abs(fx) - mu * fz, abs(ty) - x * fz])
    fx, fy, fz, tx, ty, tz = f_local
    tau_min = -mu * (x + y) * fz + abs(y * fx - mu * tx) + abs(x * fy - mu * ty)
    tau_max = mu * (x + y) * fz - abs(y * fx + mu * tx) - abs(x * fy + mu * ty)
    return np.array([abs(fx) - mu * fz, abs(fy) - mu * fz, abs(tx) - y * fz, abs(ty) - x * fz,
                     tau_min - tz, tz - tau_max])


def to_contact_frame(kind, rot, f_world):
    """The world-aligned wrench (about the sole centre) in the contact frame of rotation rot."""
    if kind == "planar":
        fx, fz, ty = f_world
        f = rot.T @ np.array([fx, 0.0, fz])
        return np.array([f[0], f[2], ty])
    return np.concatenate([rot.T @ f_world[:3], rot.T @ f_world[3:]])


def convex_hull(points):
    """Andrew's monotone chain: the hull's vertices, counter-clockwise."""
    pts = sorted(set(map(tuple, np.round(points, 15))))
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def polygon_margin(hull, p):
    """Signed distance of p to the boundary of the convex polygon hull (CCW), positive inside."""
    dist, inside = math.inf, True
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        e = b - a
        if e[0] * (p[1] - a[1]) - e[1] * (p[0] - a[0]) < 0:
            inside = False
        s = np.clip(np.dot(p - a, e) / np.dot(e, e), 0.0, 1.0)
        dist = min(dist, float(np.linalg.norm(p - (a + s * e))))
    return dist if inside else -dist


# --------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------


def load_run(run_dir: pathlib.Path):
    for name in ("resolved.yaml", "trajectory.parquet"):
        if not (run_dir / name).is_file():
            raise InputError(f"{run_dir}: no {name}")
    resolved = read_resolved(run_dir)
    robot = resolved.get("robot") or {}
    if "name" not in robot:
        raise InputError(f"{run_dir / 'resolved.yaml'}: no robot.name")
    contacts = resolved.get("contacts") or []
    for i, c in enumerate(contacts):
        for key in ("frame", "cone", "friction", "half_length"):
            if key not in c:
                raise InputError(f"{run_dir / 'resolved.yaml'}: contacts[{i}] has no {key}")
        if c["cone"] not in ("planar", "rectangle"):
            raise InputError(f"{run_dir / 'resolved.yaml'}: contacts[{i}].cone: unknown cone {c['cone']!r}")
        if c["cone"] == "rectangle" and "half_width" not in c:
            raise InputError(f"{run_dir / 'resolved.yaml'}: contacts[{i}] has no half_width")
    dt = ((resolved.get("stages") or {}).get("nlp") or {}).get("trajopt", {}).get("dt")
    table = pd.read_parquet(run_dir / "trajectory.parquet")
    return resolved, contacts, dt, table


class RobotModel:
    """Pinocchio's model of the run's robot, with the contact frames added."""

    def __init__(self, binary, resolved, contacts):
        robot = resolved["robot"]
        locked = robot.get("locked") or {}
        extra = sum((["--locked", f"{k}={v!r}"] for k, v in locked.items()), [])
        desc = ctbench_inspect(binary, robot["name"], robot.get("base"), extra)
        self.joints = desc["joints"]
        self.names = [j["name"] for j in self.joints]
        self.actuated = [i for i, j in enumerate(self.joints) if j["actuated"]]
        self.base_joints = {n for n, _, _ in BASE_CHAINS[desc["base"]]}
        frames = {f["name"]: f for f in desc["frames"]}
        contact_frames = []
        for c in contacts:
            f = frames.get(c["frame"])
            if f is None:
                raise InputError(f"contact frame {c['frame']} is not a frame of {robot['name']}")
            contact_frames.append((c["frame"], f["link"], np.array(f["placement"]["translation"], float),
                                   np.array(f["placement"]["rotation"], float)))
        self.side = PinocchioSide(desc["urdf"], desc["base"], self.names, contact_frames, locked)
        self.model = self.side.model
        self.data = self.model.createData()

    def limits(self):
        """Per joint in q order: (lower, upper, velocity, effort), +-inf where unbounded."""
        m = self.model
        out = []
        for name, (iq, nq, iv) in zip(self.names, self.side.coords):
            if name in self.base_joints or nq != 1:  # base chain; continuous joints (cos, sin)
                lo, hi = -math.inf, math.inf
            else:
                lo, hi = m.lowerPositionLimit[iq], m.upperPositionLimit[iq]
            vel = math.inf if name in self.base_joints else m.velocityLimit[iv]
            eff = math.inf if name in self.base_joints else m.effortLimit[iv]
            out.append((lo, hi, vel, eff))
        return out


def weight(w, n):
    """A weight of resolved.yaml (a scalar or one value per entry) as a diagonal."""
    return np.full(n, float(w)) if np.isscalar(w) else np.asarray(w, dtype=float)


def goal_of(resolved, plan, y0):
    nlp = (resolved.get("stages") or {}).get("nlp") or {}
    if plan == "segment" and nlp.get("target") is not None:
        return np.asarray(nlp["target"], float)
    if plan == "segment" and nlp.get("target_offset") is not None:
        return y0 + np.asarray(nlp["target_offset"], float)
    if resolved.get("goal") is None:
        raise InputError("resolved.yaml has no goal for the yardstick")
    return np.asarray(resolved["goal"], float)


def contact_margins(contacts, rots, f, offsets):
    """(CoP distance to the nearest sole edge, friction ratio) of one stacked wrench."""
    cop, ratio = math.inf, 0.0
    for i, (c, r) in enumerate(zip(contacts, rots)):
        fl = to_contact_frame(c["cone"], r, f[offsets[i]:offsets[i + 1]])
        if c["cone"] == "planar":
            fz, tangential, moments = fl[1], abs(fl[0]), [(c["half_length"], fl[2])]
        else:
            fz, tangential = fl[2], max(abs(fl[0]), abs(fl[1]))
            moments = [(c["half_length"], fl[4]), (c["half_width"], fl[3])]
        for half, moment in moments:
            cop = min(cop, half - abs(moment) / fz if fz > 0 else -half)
        ratio = max(ratio, tangential / (c["friction"] * fz) if fz > 0 else math.inf)
    return cop, ratio


def yardstick(rm: RobotModel, contacts, resolved, rows: pd.DataFrame):
    """The plan's yardstick (see the module docs, figure 6)."""
    m, d, side = rm.model, rm.data, rm.side
    trajopt = resolved["stages"]["nlp"]["trajopt"]
    dt = trajopt["dt"]
    names = rm.names
    q = rows[[f"q.{n}" for n in names]].to_numpy(float)
    qd = rows[[f"qd.{n}" for n in names]].to_numpy(float)
    u = rows[[f"u.{names[i]}" for i in rm.actuated]].to_numpy(float)
    fcols = sorted((c for c in rows.columns if c.startswith("f.")), key=lambda c: int(c[2:]))
    ycols = sorted((c for c in rows.columns if c.startswith("y.")), key=lambda c: int(c[2:]))
    f, y = rows[fcols].to_numpy(float), rows[ycols].to_numpy(float)
    seg = rows["segment"].to_numpy()
    last_of_segment = np.append(seg[1:] != seg[:-1], True)
    keep = ~last_of_segment
    keep[-1] = True  # the joined trajectory: every segment's knots but its last, then the end
    x0 = np.concatenate([q[0], qd[0]])
    goal = goal_of(resolved, rows["plan"].iloc[0], y[0])
    qy, qc = weight(trajopt["q_y"], len(ycols)), weight(trajopt["q_c"], len(fcols))
    qx = weight(trajopt["q_x"], 2 * len(names))
    jq, jqd, jf, jy = q[keep], qd[keep], f[keep], y[keep]
    n = len(jq) - 1
    objective = 0.0
    for k in range(n + 1):
        objective += float(qy @ (goal - jy[k]) ** 2)
        fk = jf[k]
        if np.isnan(fk).any():  # a free end: F_f = F_{N-1}
            fk = next(x for x in jf[k::-1] if not np.isnan(x).any())
        objective += float(qc @ fk ** 2)
        if k < n:
            objective += float(qx @ (x0 - np.concatenate([jq[k], jqd[k]])) ** 2)
    running = ~last_of_segment
    effort = float((u[running] ** 2).sum() * dt)
    path = float(np.linalg.norm(np.diff(jy, axis=0), axis=1).sum())
    dims = [3 if c["cone"] == "planar" else 6 for c in contacts]
    offsets = np.cumsum([0] + dims)
    fids = [side.frame_ids[c["frame"]] for c in contacts]
    cop, ratio, joint = math.inf, 0.0, math.inf
    limits = rm.limits()
    for k in range(len(rows)):
        for j, (lo, hi, _, _) in enumerate(limits):
            for dist in (q[k, j] - lo, hi - q[k, j]):
                if math.isfinite(dist):
                    joint = min(joint, dist)
        if np.isnan(f[k]).any():
            continue
        qp, _ = side.config(q[k], np.zeros(len(names)))
        pin.framesForwardKinematics(m, d, qp)
        c_k, r_k = contact_margins(contacts, [d.oMf[i].rotation for i in fids], f[k], offsets)
        cop, ratio = min(cop, c_k), max(ratio, r_k)
    return {"objective": objective, "effort": effort, "duration": n * dt, "path_length": path,
            "cop_edge_min": cop, "friction_ratio_max": ratio, "joint_limit_distance_min": joint}


def check_yardstick(run_dir, plan, ours, tol):
    """ours against the run's `<plan>_yardstick_*` counters: (worst relative difference, ok)."""
    record = json.loads((run_dir / "record.json").read_text())
    nlp = next((s for s in record["stages"] if s["stage"] == "nlp"), None)
    if nlp is None:
        raise InputError(f"{run_dir / 'record.json'}: no nlp stage")
    worst = 0.0
    for name, value in ours.items():
        theirs = nlp["counters"].get(f"{plan}_yardstick_{name}")
        if theirs is None:
            raise InputError(f"{run_dir / 'record.json'}: nlp stage has no {plan}_yardstick_{name}")
        worst = max(worst, abs(value - theirs) / max(1.0, abs(theirs)))
    return worst, worst <= tol


def check_plan(rm: RobotModel, contacts, dt, rows: pd.DataFrame, tols):
    m, d, side = rm.model, rm.data, rm.side
    n = len(rm.names)
    cols = lambda prefix, names: [f"{prefix}.{x}" for x in names]  # noqa: E731
    missing = [c for c in cols("q", rm.names) + cols("qd", rm.names) if c not in rows.columns]
    if missing:
        raise InputError(f"trajectory.parquet lacks columns {missing[:4]}")
    q_all = rows[cols("q", rm.names)].to_numpy(float)
    qd_all = rows[cols("qd", rm.names)].to_numpy(float)
    u_all = rows[cols("u", [rm.names[i] for i in rm.actuated])].to_numpy(float)
    dims = [3 if c["cone"] == "planar" else 6 for c in contacts]
    f_all = rows[[f"f.{i}" for i in range(sum(dims))]].to_numpy(float)
    offsets = np.cumsum([0] + dims)
    fids = [side.frame_ids[c["frame"]] for c in contacts]
    limits = rm.limits()

    def poses(q):
        qp, _ = side.config(q, np.zeros(n))
        pin.framesForwardKinematics(m, d, qp)
        return [(d.oMf[f].translation.copy(), d.oMf[f].rotation.copy()) for f in fids]

    planned = poses(q_all[0])
    # The support polygon at the planned poses.
    if contacts and all(c["cone"] == "rectangle" for c in contacts):
        corners = [(p + r @ np.array([sx * c["half_length"], sy * c["half_width"], 0.0]))[:2]
                   for c, (p, r) in zip(contacts, planned) for sx in (1, -1) for sy in (1, -1)]
        hull = convex_hull(np.array(corners))
        support = lambda com: polygon_margin(hull, com[:2])  # noqa: E731
    elif contacts and all(c["cone"] == "planar" for c in contacts):
        xs = [(p + r @ np.array([s * c["half_length"], 0.0, 0.0]))[0]
              for c, (p, r) in zip(contacts, planned) for s in (1, -1)]
        x_lo, x_hi = min(xs), max(xs)
        support = lambda com: min(com[0] - x_lo, x_hi - com[0])  # noqa: E731
    else:
        support = lambda com: math.nan  # noqa: E731

    phi, com_margin = 0.0, math.inf
    cone = -math.inf
    limit = -math.inf
    worst = {}
    for k in range(len(rows)):
        q, qd, u, f = q_all[k], qd_all[k], u_all[k], f_all[k]
        for c, (pd_, rd), (p, r) in zip(contacts, planned, poses(q)):
            e = max(np.abs(p - pd_).max(), np.abs(pin.log3(r @ rd.T)).max())
            if e > phi:
                phi, worst["phi"] = e, (k, c["frame"])
        if not np.isnan(f).any():
            for i, (c, (_, r)) in enumerate(zip(contacts, poses(q))):
                fl = to_contact_frame(c["cone"], r, f[offsets[i]:offsets[i + 1]])
                v = cone_rows(c["cone"], c["friction"], c["half_length"], c.get("half_width", 0.0), fl).max()
                if v > cone:
                    cone, worst["cone"] = float(v), (k, c["frame"])
        for j, (lo, hi, vel, _) in enumerate(limits):
            for v, what in ((max(q[j] - hi, lo - q[j]), "q"), (abs(qd[j]) - vel, "qd")):
                if v > limit:
                    limit, worst["limit"] = float(v), (k, f"{what}.{rm.names[j]}")
        if not np.isnan(u).any():
            for a, j in enumerate(rm.actuated):
                v = abs(u[a]) - limits[j][3]
                if v > limit:
                    limit, worst["limit"] = float(v), (k, f"u.{rm.names[j]}")
        qp, _ = side.config(q, qd)
        margin = support(pin.centerOfMass(m, d, qp))
        if margin < com_margin:
            com_margin, worst["com"] = float(margin), (k, "")

    # The dynamics, within each segment.
    dyn_abs, scale, defect = 0.0, 0.0, 0.0
    seg = rows["segment"].to_numpy()
    for k in range(len(rows) - 1):
        if seg[k] != seg[k + 1]:
            continue
        if dt is None:
            raise InputError("resolved.yaml has no stages.nlp.trajopt.dt")
        q, qd, qd1, u, f = q_all[k], qd_all[k], qd_all[k + 1], u_all[k], f_all[k]
        qp, vp = side.config(q, qd)
        mm = pin.crba(m, d, qp)
        mm = np.triu(mm) + np.triu(mm, 1).T
        mm = mm[np.ix_(side.vidx, side.vidx)]
        b = pin.rnea(m, d, qp, vp, np.zeros(m.nv))[side.vidx]
        st_u = np.zeros(n)
        st_u[rm.actuated] = u
        jtf = np.zeros(n)
        for i, (c, fid) in enumerate(zip(contacts, fids)):
            jac = pin.computeFrameJacobian(m, d, qp, fid, LWA)[:, side.vidx]
            if c["cone"] == "planar":
                jac = jac[PLANAR_ROWS]
            jtf += jac.T @ f[offsets[i]:offsets[i + 1]]
        impulse = mm @ (qd1 - qd)
        r = impulse + dt * (b - st_u - jtf)
        dyn_abs = max(dyn_abs, float(np.abs(r).max()))
        scale = max(scale, *(float(np.abs(x).max()) for x in (impulse, dt * b, dt * st_u, dt * jtf)))
        defect = max(defect, float(np.abs(q_all[k + 1] - q - dt * qd1).max()))
    dyn = dyn_abs / scale if scale > 0 else dyn_abs

    checks = {
        "phi": bool(phi <= tols.tol_phi),
        "cone": bool(cone <= tols.tol_cone),
        "limits": bool(limit <= tols.tol_limit),
        "com": bool(com_margin >= 0.0),
        "dynamics": bool(dyn <= tols.tol_dyn),
        "defect": bool(defect <= tols.tol_defect),
    }
    return {
        "knots": len(rows), "segments": int(len(set(seg))),
        "phi": float(phi), "cone": cone, "limit_excess": limit, "com_margin": com_margin,
        "dynamics_rel": dyn, "dynamics_abs": dyn_abs, "dynamics_scale": scale, "position_defect": defect,
        "worst": {k: {"knot": v[0], "where": v[1]} for k, v in worst.items()},
        "checks": checks, "ok": all(checks.values()),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dirs", nargs="+", type=pathlib.Path, metavar="RUN_DIR")
    p.add_argument("--ctbench", default=os.path.join(REPO, "target", "release", "ctbench"),
                   help="the ctbench binary (for `inspect --json`)")
    p.add_argument("--tol-phi", type=float, default=1e-7, help="contact pose error (m, rad)")
    p.add_argument("--tol-cone", type=float, default=1e-6, help="largest cone row (N, N m)")
    p.add_argument("--tol-limit", type=float, default=1e-6, help="joint limit excess")
    p.add_argument("--tol-dyn", type=float, default=1e-6, help="relative impulse residual")
    p.add_argument("--tol-defect", type=float, default=1e-6, help="position defect (m, rad)")
    p.add_argument("--tol-yardstick", type=float, default=1e-9,
                   help="relative difference of the yardstick from ctbench's")
    p.add_argument("--json", type=pathlib.Path, help="write every figure to this file")
    args = p.parse_args(argv)
    if not os.access(args.ctbench, os.X_OK):
        print(f"error: no ctbench binary at {args.ctbench} (build it with `cargo build --release -p harness "
              "--bin ctbench`, or pass --ctbench)", file=sys.stderr)
        return 2

    results, ok = [], True
    models = {}
    for run_dir in args.run_dirs:
        try:
            resolved, contacts, dt, table = load_run(run_dir)
            key = json.dumps(resolved["robot"], sort_keys=True, default=str) + json.dumps(contacts, sort_keys=True)
            if key not in models:
                models[key] = RobotModel(args.ctbench, resolved, contacts)
            rm = models[key]
            for plan in dict.fromkeys(table["plan"]):
                rows = table[table["plan"] == plan].sort_values(["segment", "knot"], kind="stable")
                rows = rows.reset_index(drop=True)
                r = check_plan(rm, contacts, dt, rows, args)
                r["yardstick"] = yardstick(rm, contacts, resolved, rows)
                r["yardstick_difference"], r["checks"]["yardstick"] = check_yardstick(
                    run_dir, plan, r["yardstick"], args.tol_yardstick)
                r["ok"] = all(r["checks"].values())
                r.update(run_dir=str(run_dir), plan=plan, robot=resolved["robot"]["name"])
                results.append(r)
                ok &= r["ok"]
                failed = [k for k, v in r["checks"].items() if not v]
                print(f"{run_dir} {plan}: {r['segments']} segment(s), {r['knots']} knots: "
                      f"phi {r['phi']:.1e}, cone {r['cone']:.1e} N, limit excess {r['limit_excess']:.3g}, "
                      f"COM margin {r['com_margin']:+.4f} m, dynamics {r['dynamics_rel']:.1e} rel "
                      f"({r['dynamics_abs']:.1e} of {r['dynamics_scale']:.3g} N s), "
                      f"position defect {r['position_defect']:.1e}, "
                      f"yardstick {r['yardstick']['objective']:.6g} (off ctbench's by {r['yardstick_difference']:.1e} rel): "
                      + ("PASS" if r["ok"] else "FAIL (" + ", ".join(failed) + ")"))
        except (InputError, CtbenchError, OSError, yaml.YAMLError, KeyError) as exc:
            msg = str(exc)
            print(f"error: {msg}" if str(run_dir) in msg else f"error: {run_dir}: {msg}", file=sys.stderr)
            return 2
    if args.json:
        args.json.write_text(json.dumps({"ok": ok, "plans": results}, indent=2, default=float) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
