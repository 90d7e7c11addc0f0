#!/usr/bin/env python3
"""Reads a ctbench output directory with the standard Python tools and checks it.

- Every `stages*.parquet` opens with pyarrow and pandas; the columns of the documented schema
  (harness/src/records.rs) are present with their types, and the rows match the run records.
- Every `trajectory.parquet` (nlp stage) has its columns and, when the stage succeeded, even
  time steps and position defects `q_{k+1} - q_k - dt qd_{k+1}` below 1e-6, recomputed here.
- Every run with a `peers` stage (issue 15) has, per plan, the ctbench and CasADi rows
  converged and verified, their costs within 1e-6 (relative), a row for every other peer of its
  configuration (CSQP, Box-FDDP: converged, or not with its failure stated), every row that
  returned a trajectory with its yardstick columns and verify's obstacle depth (issue 26),
  the Crocoddyl family within its `max_iterations` cap (per segment on the staged plan), a
  staged row with its segment counts and, with a segment that did not converge, not counted
  as converged, and a `peers_trajectory.parquet` with the columns of its `trajectory.parquet`
  and the position defects of every peer's trajectory below 1e-6; a peer's staged plan has
  ctbench's number of segments, each starting at its previous one's last state (timings are not
  checked).
- Every `recording.mcap` opens with the `mcap` package: every JSON message decodes and
  validates against its channel's JSON Schema (types, properties, items), the Foxglove point
  clouds have consistent sizes, the resolved configuration is attached and the git revision is
  in the metadata. A recording with a trajectory also has the URDF attached (`robot.urdf`) and
  on `/robot_description`, and `foxglove.FrameTransforms` on `/nlp/transforms` with a transform
  for every URDF link (but the `world` root) at every knot of `/nlp/joint_states`, in a tree
  rooted at `world`; `replay.mcap` (after `ctbench verify`) the same for each replayed plan and
  mode (`/replay/<plan>/<mode>/*`, frames prefixed `<plan>/<mode>/`).

Usage: check_outputs.py OUT_DIR    (exit status 1 on any failure)
"""
import base64
import json
import math
import pathlib
import sys
import xml.etree.ElementTree as ET

import pandas as pd
import pyarrow.parquet as pq
from mcap.reader import make_reader

REQUIRED = {
    "experiment": "string", "config_id": "string", "run_id": "string", "seed": "uint64",
    "stage": "string", "stage_index": "uint32", "status": "string", "wall_s": "double",
    "cpu_s": "double", "peak_heap_bytes": "uint64", "rss_hwm_bytes": "uint64", "git_rev": "string",
}

# Polars writes strings as Arrow's string_view (Utf8View, pyarrow >= 16); older writers use
# string or large_string. All are strings to pandas.
ACCEPTED = {"string": {"string", "large_string", "string_view"}}


def check_parquet(path, failures):
    table = pq.read_table(path)
    types = {f.name: str(f.type) for f in table.schema}
    for name, kind in REQUIRED.items():
        if name not in types:
            failures.append(f"{path}: column {name} missing")
        elif types[name] not in ACCEPTED.get(kind, {kind}):
            failures.append(f"{path}: column {name} is {types[name]}, expected {kind}")
    frame = pd.read_parquet(path)
    runs = {}
    for record in path.parent.glob("runs/*/record.json"):
        r = json.loads(record.read_text())
        runs[r["run_id"]] = r
    for _, row in frame.iterrows():
        r = runs.get(row["run_id"])
        if r is None:
            failures.append(f"{path}: row of run {row['run_id']} has no record.json")
            continue
        stage = r["stages"][int(row["stage_index"])]
        if stage["stage"] != row["stage"] or stage["status"] != row["status"]:
            failures.append(f"{path}: {row['run_id']} {row['stage']} disagrees with its record")
        for name, value in stage["counters"].items():
            if frame.columns.__contains__(f"counter.{name}") and row[f"counter.{name}"] != value:
                failures.append(f"{path}: {row['run_id']} counter {name}: {row[f'counter.{name}']} != {value}")
    return len(frame)


def check_trajectory(path, failures):
    """trajectory.parquet of the nlp stage: the schema, and the position defects
    q_{k+1} = q_k + dt qd_{k+1} of the semi-implicit Euler step, recomputed here."""
    record = json.loads((path.parent / "record.json").read_text())
    if any(s["stage"] == "nlp" and s["status"] != "ok" for s in record["stages"]):
        # A solver failure's iterate is written too (nothing is lost), but it need not be
        # feasible: check the schema only.
        return len(pd.read_parquet(path))
    frame = pd.read_parquet(path)
    for name in ("plan", "segment", "knot", "t"):
        if name not in frame.columns:
            failures.append(f"{path}: column {name} missing")
            return 0
    qs = [c for c in frame.columns if c.startswith("q.")]
    if not qs or any(f"qd.{c[2:]}" not in frame.columns for c in qs):
        failures.append(f"{path}: q.* / qd.* columns missing or unpaired")
        return 0
    for seg, rows in frame.groupby("segment"):
        rows = rows.sort_values("knot")
        dt = rows["t"].diff().dropna()
        if len(dt) and (dt.max() - dt.min()) > 1e-12:
            failures.append(f"{path}: segment {seg}: uneven time steps")
        for q in qs:
            qv, qdv = rows[q].to_numpy(), rows[f"qd.{q[2:]}"].to_numpy()
            if len(qv) > 1:
                defect = abs(qv[1:] - qv[:-1] - dt.to_numpy() * qdv[1:]).max()
                if defect > 1e-6:
                    failures.append(f"{path}: segment {seg}: {q} position defect {defect:.2e}")
    return len(frame)


JSON_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool,
              "integer": int, "number": (int, float)}


def schema_errors(value, schema, where="$"):
    """The subset of JSON Schema the recorder writes: type, properties, items."""
    kind = schema.get("type")
    if kind is not None:
        ok = isinstance(value, JSON_TYPES[kind]) and not (kind in ("integer", "number") and isinstance(value, bool))
        if not ok:
            return [f"{where}: expected {kind}, got {type(value).__name__}"]
    errors = []
    if isinstance(value, dict):
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                errors += schema_errors(value[key], sub, f"{where}.{key}")
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            errors += schema_errors(item, schema["items"], f"{where}[{i}]")
    return errors


def check_robot_view(path, urdf, transforms, knots, failures, prefix=""):
    """Every URDF link but the `world` root has a transform at every knot, in a tree rooted at
    `world` (frames named `prefix + link`)."""
    root = ET.fromstring(urdf)
    links = {prefix + link.get("name") for link in root.findall("link")} - {prefix + "world"}
    if len(transforms) != knots:
        failures.append(f"{path}: {len(transforms)} FrameTransforms messages for {knots} knots")
    for i, msg in enumerate(transforms):
        children = [t["child_frame_id"] for t in msg["transforms"]]
        parents = {t["child_frame_id"]: t["parent_frame_id"] for t in msg["transforms"]}
        if sorted(children) != sorted(links):
            failures.append(f"{path}: transforms message {i}: links without a transform "
                            f"{sorted(links - set(children))}, unexpected {sorted(set(children) - links)}")
            return
        for child in children:
            seen, frame = set(), child
            while frame != "world":
                if frame in seen or frame not in parents:
                    failures.append(f"{path}: transforms message {i}: {child} does not reach world")
                    return
                seen.add(frame)
                frame = parents[frame]


YARDSTICK = ("objective", "effort", "duration", "path_length", "cop_edge_min",
             "friction_ratio_max", "joint_limit_distance_min")
# The peers that solve ctbench's own NLP must converge and verify; the Crocoddyl family solves
# its own transcription and must either converge or state its failure.
SAME_NLP = ("ctbench", "casadi")


def cost_gap_limit(plan):
    """The largest relative gap between CasADi's and ctbench's own cost of one plan. A
    segment or single NLP is one problem solved twice to the same tolerance (1e-8): 1e-6. A
    staged plan chains 12 segments, each peer from its own previous end, so the segments'
    tolerance is carried through 11 hand-overs: 1e-5 (measured 4.2e-7, and 1.5e-6 on the CI
    chain since the Hessian's rounding moved ctbench's iterates, with its eq. 34 yardstick
    toward the goal 2.7e-8 apart and the goal errors equal to 1e-12)."""
    return 1e-5 if plan == "staged" else 1e-6


def check_peer_row(run_dir, c, solver, plan, failures, cap=None):
    """One row of the peers stage: present, converged (or its failure stated), with verify's
    maxima (obstacle depth included) and every yardstick column when it returned a trajectory,
    and within its iteration cap `cap` (`stages.peers.max_iterations`, the Crocoddyl family)."""
    key = lambda k: f"{solver}_{plan}_{k}"  # noqa: E731
    if key("converged") not in c:
        failures.append(f"{run_dir}: peers: no {solver} row for plan {plan}")
        return
    failed = c.get(key("failed")) == 1.0
    if solver in SAME_NLP and c[key("converged")] != 1.0:
        failures.append(f"{run_dir}: peers: {solver}/{plan} did not converge and verify")
    if failed:
        if c[key("converged")] != 0.0:
            failures.append(f"{run_dir}: peers: {solver}/{plan} failed but counts as converged")
        return
    for k in ("solver_converged", "verified", "iterations", "check_max", "obstacle_max"):
        if key(k) not in c:
            failures.append(f"{run_dir}: peers: {solver}/{plan} lacks {k}")
    segments = check_staged_row(run_dir, c, solver, plan, failures) if plan == "staged" else 1
    if cap is not None and c.get(key("iterations"), 0.0) > cap * segments:
        per = f" per segment ({segments} segments)" if plan == "staged" else ""
        failures.append(f"{run_dir}: peers: {solver}/{plan} took {c[key('iterations')]:.0f} iterations, "
                        f"above its cap {cap}{per}")
    for k in YARDSTICK:
        v = c.get(key(f"yardstick_{k}"))
        if v is None or not math.isfinite(v):
            failures.append(f"{run_dir}: peers: {solver}/{plan} yardstick {k} is {v}")
    if c[key("converged")] != min(c.get(key("solver_converged"), 0.0), c.get(key("verified"), 0.0)):
        failures.append(f"{run_dir}: peers: {solver}/{plan} converged is not solver_converged and verified")


def check_staged_row(run_dir, c, solver, plan, failures):
    """A staged row's segment counts (issue 26): present, and a chain with a segment that did
    not converge (a Crocoddyl peer goes on from its own end state) never counts as converged.
    Returns its number of segments (the iteration cap is per segment)."""
    key = lambda k: f"{solver}_{plan}_{k}"  # noqa: E731
    if key("segments") not in c or key("converged_segments") not in c:
        failures.append(f"{run_dir}: peers: {solver}/{plan} lacks its segment counts")
        return 1
    segments, done = c[key("segments")], c[key("converged_segments")]
    if done < segments and c.get(key("solver_converged")) != 0.0:
        failures.append(f"{run_dir}: peers: {solver}/{plan} counts as converged with {done:.0f} of "
                        f"{segments:.0f} segments converged")
    return int(segments)


def check_peers(run_dir, failures):
    """The peers stage of one run: presence, convergence or stated failure, and the yardstick
    of every row; not timing."""
    import yaml

    record = json.loads((run_dir / "record.json").read_text())
    stage = next((s for s in record["stages"] if s["stage"] == "peers"), None)
    if stage is None:
        return 0
    # The resolved file's tagged values (`window: !around_start_goal`) are not read here.
    loader = type("TagsIgnored", (yaml.SafeLoader,), {})
    loader.add_multi_constructor("!", lambda *_: None)
    resolved = yaml.load((run_dir / "resolved.yaml").read_text(), Loader=loader)  # noqa: S506
    solvers = resolved["stages"]["peers"].get("solvers", ["casadi", "crocoddyl"])
    caps = resolved["stages"]["peers"].get("max_iterations") or {}
    c = stage["counters"]
    plans = sorted(k[len("ctbench_"):-len("_converged")] for k in c
                   if k.startswith("ctbench_") and k.endswith("_converged") and "solver" not in k)
    if not plans:
        failures.append(f"{run_dir}: peers stage without rows ({stage['status']}: {stage.get('message')})")
        return 0
    for plan in plans:
        for solver in ["ctbench"] + solvers:
            check_peer_row(run_dir, c, solver, plan, failures, caps.get(solver))
        gap = c.get(f"casadi_{plan}_cost_gap")
        limit = cost_gap_limit(plan)
        if "casadi" in solvers and not (gap is not None and gap <= limit):
            failures.append(f"{run_dir}: peers: casadi/{plan} cost gap {gap} above {limit:g}")
    table = run_dir / "peers_trajectory.parquet"
    if not table.exists():
        failures.append(f"{run_dir}: peers_trajectory.parquet missing")
        return 0
    frame = pd.read_parquet(table)
    ours = pd.read_parquet(run_dir / "trajectory.parquet")
    if list(frame.columns) != list(ours.columns):
        failures.append(f"{table}: columns differ from trajectory.parquet")
    qs = [col for col in frame.columns if col.startswith("q.")]
    for (plan, seg), rows in frame.groupby(["plan", "segment"]):
        rows = rows.sort_values("knot")
        dt = rows["t"].diff().dropna().to_numpy()
        for q in qs:
            qv, qdv = rows[q].to_numpy(), rows[f"qd.{q[2:]}"].to_numpy()
            defect = abs(qv[1:] - qv[:-1] - dt * qdv[1:]).max()
            if defect > 1e-6:
                failures.append(f"{table}: {plan} segment {seg}: {q} position defect {defect:.2e}")
    if "staged" in plans:
        check_staged_handover(table, frame, ours, failures)
    return len(plans)


def check_staged_handover(table, frame, ours, failures):
    """A peer's staged plan (issue 26) has ctbench's segments, and each of its segments starts
    where its own previous one ended (position and velocity: the hand-over)."""
    expected = ours[ours["plan"] == "staged"]["segment"].nunique()
    states = [col for col in frame.columns if col.startswith(("q.", "qd."))]
    for plan, rows in frame[frame["plan"].str.endswith("/staged")].groupby("plan"):
        segments = [seg.sort_values("knot") for _, seg in rows.groupby("segment")]
        if len(segments) != expected:
            failures.append(f"{table}: {plan} has {len(segments)} segments, ctbench's staged plan {expected}")
        for i, (a, b) in enumerate(zip(segments, segments[1:])):
            jump = abs(a[states].iloc[-1].to_numpy() - b[states].iloc[0].to_numpy()).max()
            if jump > 1e-12:
                failures.append(f"{table}: {plan} segment {i + 1} does not start where segment {i} ends ({jump:.2e})")


def check_mcap(path, failures):
    messages = 0
    transforms, knots, described = {}, {}, False
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            data = json.loads(message.data)
            messages += 1
            bad = schema_errors(data, json.loads(schema.data)) if schema.encoding == "jsonschema" else [
                f"schema encoding {schema.encoding}"]
            if bad:
                failures.append(f"{path}: {channel.topic} ({schema.name}): {'; '.join(bad[:3])}")
            if channel.topic.endswith("/transforms"):
                transforms.setdefault(channel.topic[:-len("/transforms")], []).append(data)
            elif channel.topic.endswith("/joint_states"):
                base = channel.topic[:-len("/joint_states")]
                knots[base] = knots.get(base, 0) + 1
            elif channel.topic == "/robot_description":
                described = True
            if schema.name == "foxglove.PointCloud":
                raw = base64.b64decode(data["data"])
                if len(raw) % data["point_stride"] != 0:
                    failures.append(f"{path}: {channel.topic}: point data not a multiple of the stride")
            elif schema.name == "ctbench.JointState":
                if not (len(data["name"]) == len(data["position"]) == len(data["velocity"])):
                    failures.append(f"{path}: {channel.topic}: joint state arrays differ in length")
            elif schema.name == "ctbench.Wrenches":
                if len(data["name"]) != len(data["value"]):
                    failures.append(f"{path}: {channel.topic}: wrench names and values differ in length")
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        if "resolved.yaml" not in attachments and path.name == "recording.mcap":
            failures.append(f"{path}: resolved.yaml is not attached")
        if knots:
            if "robot.urdf" not in attachments or not described:
                failures.append(f"{path}: a trajectory without the URDF (attachment and /robot_description)")
            else:
                # /nlp/*: the plan's frames; /replay/<plan>/<mode>/*: frames named <plan>/<mode>/<link>
                for base, count in knots.items():
                    prefix = base[len("/replay/"):] + "/" if base.startswith("/replay/") else ""
                    check_robot_view(path, attachments["robot.urdf"], transforms.get(base, []), count, failures,
                                     prefix)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        if "git_rev" not in metadata.get("ctbench", {}) and path.name == "recording.mcap":
            failures.append(f"{path}: no git_rev in the ctbench metadata")
    if messages == 0:
        failures.append(f"{path}: no messages")
    return messages


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    out = pathlib.Path(sys.argv[1])
    failures = []
    tables = sorted(out.rglob("stages*.parquet"))
    trajectories = sorted(out.rglob("trajectory.parquet"))
    knots = sum(check_trajectory(p, failures) for p in trajectories)
    recordings = sorted(out.rglob("recording.mcap")) + sorted(out.rglob("replay.mcap"))
    peer_rows = sum(check_peers(p.parent, failures) for p in sorted(out.rglob("record.json")))
    if not tables or not recordings:
        failures.append(f"{out}: expected Parquet tables and MCAP recordings")
    rows = sum(check_parquet(p, failures) for p in tables)
    messages = sum(check_mcap(p, failures) for p in recordings)
    print(f"check_outputs: {len(tables)} Parquet tables ({rows} rows), {len(trajectories)} trajectories "
          f"({knots} knots), {len(recordings)} MCAP files ({messages} messages), {peer_rows} peer problems")
    for f in failures:
        print("FAIL", f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
