#!/usr/bin/env python3
"""The margin study (issue 21, item 7; DESIGN.md 7): which NLP margins make plans a robot can
run, and what they cost.

    PY=$(scripts/setup_venv.sh | tail -n1)
    $PY scripts/margin_study.py --experiment experiments/ci/draco_segment.yaml --out /tmp/study/segment \\
        [--grid default|GRID.yaml|GRID.json] [--ctbench target/release/ctbench] [--python $PY]
        [--resume] [--fail-fast] [--verify-args="--hold 0.5"]

**The grid** is a list of settings, each a mapping deep-merged into the experiment's
`stages.nlp.trajopt` (`margins: {cop, friction_scale, min_normal_force, joint_position,
torque_use}`, `q_wrench_rate`, `handover`, `goal_shape`, or any other trajopt field), either
bare or as `{label: NAME, trajopt: {...}}`; a file may also hold `{settings: [...]}`. `default`
is the built-in grid `DEFAULT_GRID`: none, CoP only (1, 2 cm), friction scale 0.8, the moderate
set {CoP 2 cm, friction 0.8, minimum normal force 10 N, joints 0.02 rad, torque use 0.9} with
wrench-rate weights 0, 1e-4, 1e-3, and a stronger set. The setting without overrides is the
reference of the cost increase (else the first one).

**Per setting** (index `i`): the experiment (read once, copied to `<out>/experiment.yaml`) is
written to `<out>/experiments/sNN.yaml`, its YAML tags kept, with `stages.nlp.trajopt`
overridden: first by `RESET` (the NLP's defaults: no margin, no wrench rate, `handover: rest`,
`goal_shape: ball`, so that a setting means the same whatever margins the file sets;
`--keep-file-settings` applies the settings on the file's own instead), then by the setting;
the setting's label goes into `description`; `ctbench run` writes its runs to `<out>/runs/sNN/<experiment>/runs/<run_id>/`
(`--allow-failures`: a plan the NLP does not solve is a row with its status) and
`ctbench verify` replays every run dir that has a `trajectory.parquet` (its exit 3, goals
missed, is a result, not an error). One file per setting rather than one `vary:` block: a grid
is a list of combined settings, not a cartesian product, and a per-setting output directory
ties every run dir to its setting. Failures are recorded (`run_rc`, `verify_status`) and the
study goes on unless `--fail-fast`. `--resume` skips the settings whose run dirs already have a
`verify` stage.

**The rows** (`<out>/margin_study.csv`), one per (setting, run, plan): the settings; the NLP
stage's status and message, the plan's `converged`/`verified`, cost, iterations, solve seconds
and the achieved margins (`cop_edge_min`, `friction_ratio_max`, `normal_force_min`,
`joint_limit_distance_min`, `torque_use_max`), `wrench_jump_max`, `stops`, `goal_error`
(the nlp stage's `<plan>_<name>` counters); per replay controller (`tracking`, `qp`) and variant
(`nominal`, `mu_m10`, `mu_p10`, `mass_m10`, `mass_p10`) `fell`, `slip_m`, `lift_m`,
`output_error_m`, `hold_error_m` (`<controller>_<variant>_<name>`, from verify.json), the
worst of each over the variants a controller is judged on (`<controller>_worst_<name>`, the
PD's mass variants left out as in replay_mujoco.py's goals) and the falls among them;
`tracking_goals_met`, `qp_goals_met` and `goals_met` (both: the study's criterion, computed
here from the counters with replay_mujoco.py's `GOALS` and `JUDGED_VARIANTS`, whichever
controllers its `--judge` default names) with the missed goals (`failed`), and the replay's own
verdict (`verify_goals_met`).

**The outputs**: `margin_study.csv`, `margin_study.md` (a header with the command, date, CPU and
binary; one line per setting and plan with the cost increase over the reference row and the
worst replay numbers per controller; the settings' legend; the missed goals), `margin_study.png`
(cost and solve time against the setting index; worst output/hold error, slip and lift per
controller with the goal lines; falls), `grid.yaml` (the grid run) and the logs of every command
under `<out>/logs/`.
"""

from __future__ import annotations

import argparse
import copy
import csv
import datetime
import glob
import hashlib
import json
import math
import os
import shlex
import subprocess
import sys
import textwrap
import time

import replay_mujoco as rp
import yaml
from ctbench_models import REPO

PLANS = ("segment", "staged", "single")
NLP_KEYS = ("converged", "verified", "cost", "iterations", "cop_edge_min", "friction_ratio_max",
            "normal_force_min", "joint_limit_distance_min", "torque_use_max", "wrench_jump_max", "stops",
            "goal_error", "segments")
# The controllers judged here: BOTH the joint PD (`tracking`) and the QP tracker, whatever
# replay_mujoco.py judges by default (its `--judge`); its own verdict is kept as `verify_goals_met`.
CONTROLLERS = ("tracking", "qp")
VARIANTS = ("nominal", *rp.PERTURBATIONS)  # nominal, mu_m10, mu_p10, mass_m10, mass_p10
REPLAY_KEYS = ("fell", *rp.GOALS)  # fell, slip_m, lift_m, output_error_m, hold_error_m
SETTING_KEYS = ("margins.cop", "margins.friction_scale", "margins.min_normal_force", "margins.joint_position",
                "margins.torque_use", "q_wrench_rate", "handover", "goal_shape")
SHORT = {"margins.cop": "cop", "margins.friction_scale": "mu_s", "margins.min_normal_force": "f_min",
         "margins.joint_position": "q_m", "margins.torque_use": "u_r", "q_wrench_rate": "rate"}

# What every setting starts from (unless --keep-file-settings): the NLP's defaults, the paper's
# problem, whatever the experiment file sets, so that a setting means the same on any file.
RESET = {"margins": {"cop": 0.0, "friction_scale": 1.0, "min_normal_force": 0.0, "joint_position": 0.0,
                     "torque_use": 1.0},
         "q_wrench_rate": 0.0, "handover": "rest", "goal_shape": "ball"}
MODERATE = {"cop": 0.02, "friction_scale": 0.8, "min_normal_force": 10.0, "joint_position": 0.02,
            "torque_use": 0.9}
DEFAULT_GRID = [
    {"label": "none", "trajopt": {}},
    {"label": "cop 1 cm", "trajopt": {"margins": {"cop": 0.01}}},
    {"label": "cop 2 cm", "trajopt": {"margins": {"cop": 0.02}}},
    {"label": "friction 0.8", "trajopt": {"margins": {"friction_scale": 0.8}}},
    {"label": "moderate, rate 0", "trajopt": {"margins": MODERATE, "q_wrench_rate": 0.0}},
    {"label": "moderate, rate 1e-4", "trajopt": {"margins": MODERATE, "q_wrench_rate": 1e-4}},
    {"label": "moderate, rate 1e-3", "trajopt": {"margins": MODERATE, "q_wrench_rate": 1e-3}},
    {"label": "strong, rate 1e-4", "trajopt": {"margins": {"cop": 0.03, "friction_scale": 0.7,
                                                            "min_normal_force": 20.0, "joint_position": 0.02,
                                                            "torque_use": 0.85}, "q_wrench_rate": 1e-4}},
]


# --------------------------------------------------------------------------------------
# Experiment files (YAML tags such as `!around_start_goal` kept)
# --------------------------------------------------------------------------------------


class Tagged:
    """A YAML node with an application tag (`!around_start_goal {margin: 0.02}`), kept as is."""

    def __init__(self, tag, value):
        self.tag, self.value = tag, value


class _Loader(yaml.SafeLoader):
    pass


def _construct_tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        value = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = loader.construct_sequence(node, deep=True)
    else:
        value = loader.construct_scalar(node)
    return Tagged("!" + suffix, value)


_Loader.add_multi_constructor("!", _construct_tagged)


class _Dumper(yaml.SafeDumper):
    def ignore_aliases(self, data):
        return True


def _represent_tagged(dumper, data):
    if isinstance(data.value, dict):
        return dumper.represent_mapping(data.tag, data.value)
    if isinstance(data.value, list):
        return dumper.represent_sequence(data.tag, data.value)
    return dumper.represent_scalar(data.tag, str(data.value))


_Dumper.add_representer(Tagged, _represent_tagged)


def load_experiment(text):
    return yaml.load(text, Loader=_Loader)


def merged(base, override):
    """`base` with the mapping `override` merged in recursively (a copy)."""
    out = copy.deepcopy(base) if isinstance(base, dict) else {}
    for key, val in override.items():
        out[key] = merged(out.get(key), val) if isinstance(val, dict) and val else copy.deepcopy(val)
    return out


def setting_experiment(doc, setting, reset=True):
    """The experiment `doc` with `stages.nlp.trajopt` overridden by the setting (on top of
    `RESET` if `reset`)."""
    doc = copy.deepcopy(doc)
    nlp = doc.setdefault("stages", {}).setdefault("nlp", {})
    base = merged(nlp.get("trajopt") or {}, RESET) if reset else nlp.get("trajopt") or {}
    nlp["trajopt"] = merged(base, setting["trajopt"])
    doc["description"] = f"{str(doc.get('description', '')).strip()} [margin study: {setting['label']}]"
    return doc


# --------------------------------------------------------------------------------------
# The grid
# --------------------------------------------------------------------------------------


def flat(d, prefix=""):
    """A nested mapping as {dotted.path: value}."""
    out = {}
    for key, val in d.items():
        if isinstance(val, dict):
            out.update(flat(val, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = val
    return out


def auto_label(trajopt):
    items = flat(trajopt)
    return ", ".join(f"{SHORT.get(k, k)} {v:g}" if isinstance(v, (int, float)) else f"{SHORT.get(k, k)} {v}"
                     for k, v in items.items()) or "none"


def load_grid(spec):
    """The settings [{label, trajopt}] of `--grid` (`default` or a YAML/JSON file)."""
    if spec == "default":
        entries = DEFAULT_GRID
    else:
        with open(spec) as fh:
            entries = yaml.safe_load(fh)  # JSON is YAML
        if isinstance(entries, dict):
            entries = entries["settings"]
    grid = []
    for entry in entries:
        if not isinstance(entry, dict):
            raise SystemExit(f"error: {spec}: a setting must be a mapping, got {entry!r}")
        trajopt = entry["trajopt"] if "trajopt" in entry else {k: v for k, v in entry.items() if k != "label"}
        grid.append({"label": str(entry.get("label") or auto_label(trajopt)), "trajopt": trajopt or {}})
    return grid


# --------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------


def run_logged(cmd, log):
    """Runs `cmd` with stdout and stderr in `log`; (exit code, wall seconds)."""
    t0 = time.time()
    with open(log, "w") as fh:
        fh.write(f"$ {shlex.join(cmd)}\n")
        fh.flush()
        rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT).returncode
    return rc, time.time() - t0


def record_stage(run_dir, name):
    with open(os.path.join(run_dir, "record.json")) as fh:
        return next((s for s in json.load(fh)["stages"] if s["stage"] == name), None)


def run_setting(i, setting, doc, args):
    """Writes, runs and verifies one setting; {run_dirs, run_rc, run_wall_s, verify: {dir: (status, rc, s)}}."""
    name = f"s{i:02d}"
    exp_path = os.path.join(args.out, "experiments", f"{name}.yaml")
    runs_out = os.path.join(args.out, "runs", name)
    logs = os.path.join(args.out, "logs")
    with open(exp_path, "w") as fh:
        fh.write(f"# Margin study setting {name}: {setting['label']}\n# stages.nlp.trajopt overrides: "
                 f"{json.dumps(setting['trajopt'])}\n# from {os.path.abspath(args.experiment)}\n")
        yaml.dump(setting_experiment(doc, setting, not args.keep_file_settings), fh, Dumper=_Dumper,
                  sort_keys=False)
    dirs = lambda: sorted(os.path.dirname(p) for p in glob.glob(os.path.join(runs_out, "*", "runs", "*", "record.json")))  # noqa: E731
    out = {"run_rc": None, "run_wall_s": math.nan, "verify": {}}
    if args.resume and dirs() and all(record_stage(d, "verify") for d in dirs()):
        print(f"[{name}] {setting['label']}: resumed", flush=True)
        out["run_dirs"] = dirs()
        return out
    rc, wall = run_logged([args.ctbench, "run", exp_path, "--out", runs_out, "--no-progress", "--allow-failures"],
                          os.path.join(logs, f"{name}_run.log"))
    out.update(run_rc=rc, run_wall_s=wall, run_dirs=dirs())
    print(f"[{name}] {setting['label']}: run exit {rc} in {wall:.1f} s, {len(out['run_dirs'])} run dir(s)", flush=True)
    if rc != 0 and args.fail_fast:
        raise SystemExit(f"error: ctbench run exited {rc} (see {logs}/{name}_run.log)")
    for d in out["run_dirs"]:
        if not os.path.exists(os.path.join(d, "trajectory.parquet")):
            out["verify"][d] = ("no_trajectory", None, math.nan)
            continue
        cmd = [args.ctbench, "verify", d, "--python", args.python]
        if args.verify_args:
            cmd += ["--", *shlex.split(args.verify_args)]
        vrc, vwall = run_logged(cmd, os.path.join(logs, f"{name}_{os.path.basename(d)}_verify.log"))
        stage = record_stage(d, "verify")
        status = stage["status"] if stage else "error"
        out["verify"][d] = (status, vrc, vwall)
        print(f"[{name}]   verify {os.path.basename(d)}: {status} (exit {vrc}) in {vwall:.1f} s", flush=True)
        if vrc not in (0, 3) and args.fail_fast:
            raise SystemExit(f"error: ctbench verify exited {vrc}")
    return out


# --------------------------------------------------------------------------------------
# Rows
# --------------------------------------------------------------------------------------


def number(x):
    return math.nan if x is None else float(x)


def rows_of_run(i, setting, run_dir, result):
    """One row per plan of the run."""
    with open(os.path.join(run_dir, "record.json")) as fh:
        record = json.load(fh)
    stages = {s["stage"]: s for s in record["stages"]}
    nlp = stages.get("nlp")
    verify_json = os.path.join(run_dir, "verify.json")
    replay, verdicts = {}, {}
    if os.path.exists(verify_json):
        with open(verify_json) as fh:
            vj = json.load(fh)
        replay = vj.get("counters", {})
        verdicts = {v["plan"]: v for v in vj.get("verdicts", [])}
    vstatus, vrc, vwall = result["verify"].get(run_dir, (stages.get("verify", {}).get("status"), None, math.nan))
    counters = nlp["counters"] if nlp else {}
    metrics = nlp["metrics"] if nlp else {}
    plans = [p for p in PLANS if f"{p}_cost" in counters] or [None]
    settings = flat(setting["effective"])
    rows = []
    for plan in plans:
        row = {"setting": i, "label": setting["label"], **{k: settings.get(k, "") for k in SETTING_KEYS},
               "other_settings": json.dumps({k: v for k, v in flat(setting["trajopt"]).items()
                                             if k not in SETTING_KEYS}) if
               any(k not in SETTING_KEYS for k in flat(setting["trajopt"])) else "",
               "run_id": record["run_id"], "run_dir": run_dir, "plan": plan or "",
               "nlp_status": nlp["status"] if nlp else "missing",
               "nlp_message": (nlp or {}).get("message", "") or "",
               "nlp_wall_s": number((nlp or {}).get("wall_s"))}
        for key in NLP_KEYS:
            row[key] = number(counters.get(f"{plan}_{key}"))
        row["seconds"] = number(metrics.get(f"{plan}_seconds"))
        for mode in CONTROLLERS:
            for var in VARIANTS:
                for key in REPLAY_KEYS:
                    name = f"{plan}_{mode}_{key}" if var == "nominal" else f"{plan}_{mode}_{var}_{key}"
                    row[f"{mode}_{var}_{key}"] = number(replay.get(name))
            judged = rp.JUDGED_VARIANTS[mode] or VARIANTS
            for key in REPLAY_KEYS:
                vals = [row[f"{mode}_{v}_{key}"] for v in judged]
                vals = [v for v in vals if not math.isnan(v)]
                row[f"{mode}_worst_{key}"] = (sum(vals) if key == "fell" else max(vals)) if vals else math.nan
        failed_all, met = [], {}
        for mode in CONTROLLERS:
            met[mode], failed = goals(row, mode)
            row[f"{mode}_goals_met"] = met[mode]
            failed_all += failed
        row["goals_met"] = math.nan if any(math.isnan(v) for v in met.values()) else float(all(met.values()))
        row["failed"] = "; ".join(failed_all)
        verdict = verdicts.get(plan)
        row["verify_goals_met"] = number(replay.get(f"{plan}_goals_met")) if verdict is None else float(
            verdict["goals_met"])
        row.update(verify_status=vstatus or "", verify_rc=vrc if vrc is not None else "", verify_wall_s=vwall,
                   run_rc=result["run_rc"] if result["run_rc"] is not None else "", run_wall_s=result["run_wall_s"])
        rows.append(row)
    return rows


def goals(row, mode):
    """(met, failed goals) of replay_mujoco.py's goals for one controller over the variants it
    is judged on (the PD: nominal and friction +-10 %; the QP: all five); met is NaN when the
    plan was not replayed."""
    failed = []
    for var in rp.JUDGED_VARIANTS[mode] or VARIANTS:
        vals = {k: row[f"{mode}_{var}_{k}"] for k in REPLAY_KEYS}
        if any(math.isnan(v) for v in vals.values()):
            return math.nan, []
        if vals["fell"]:
            failed.append(f"{mode}/{var}: fell")
            continue
        failed += [f"{mode}/{var}: {k[:-2]} {vals[k] * 1e3:.3g} mm > {lim * 1e3:g} mm"
                   for k, lim in rp.GOALS.items() if not vals[k] <= lim]
    return float(not failed), failed


def failed_setting_row(i, setting, result):
    """The row of a setting whose `ctbench run` left no run dir."""
    settings = flat(setting["effective"])
    return {"setting": i, "label": setting["label"], **{k: settings.get(k, "") for k in SETTING_KEYS},
            "plan": "", "nlp_status": f"no run (ctbench run exit {result['run_rc']})", "run_rc": result["run_rc"],
            "run_wall_s": result["run_wall_s"]}


def write_csv(path, rows):
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()})


# --------------------------------------------------------------------------------------
# The table and the figure
# --------------------------------------------------------------------------------------


def reference_index(grid):
    return next((i for i, s in enumerate(grid) if not s["trajopt"]), 0)


def fmt(x, spec=".3g", scale=1.0):
    if x is None or x == "" or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x * scale, spec)


def mm(x):
    """A length in mm (given in m), 3 significant digits, `0` below 5 um."""
    if x is None or x == "" or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return "0" if abs(x) < 5e-6 else format(x * 1e3, ".3g")


def worst_cell(r, mode):
    """`fell n | slip/lift/out/hold mm` of a controller's worst values."""
    if math.isnan(r.get(f"{mode}_worst_slip_m", math.nan)):
        return "-", "-"
    n = len(rp.JUDGED_VARIANTS[mode] or VARIANTS)
    vals = "/".join(mm(r[f"{mode}_worst_{k}"]) for k in rp.GOALS)
    return f"{r[f'{mode}_worst_fell']:g}/{n}", vals


def plan_status(r):
    if r.get("plan") == "":
        return r["nlp_status"]
    if r["converged"] == 1 and r["verified"] == 1:
        return "ok"
    return "not converged" if r["converged"] != 1 else "not verified"


def write_md(path, rows, grid, header, keep=False):
    ref = reference_index(grid)
    ref_cost = {r["plan"]: r["cost"] for r in rows if r["setting"] == ref and r.get("plan")}
    lines = [*header, "",
             "Worst replay values over the variants each controller is judged on (replay_mujoco.py's goals: the PD "
             "`tracking` nominal and friction +-10 %, 3 replays; the `qp` tracker nominal, friction and mass "
             "+-10 %, 5 replays): falls, and slip / lift / output error at the knots / hold error in mm "
             "(goals: 1 / 1 / 10 / 10 mm); PD ok / QP ok: the goals met with that controller, both: the plan "
             "meets them with both (the study's criterion). Margins achieved by the plan (true cone and limits): CoP distance to "
             "the sole edge, friction ratio |f_t|/(mu f_n), smallest normal force, smallest joint-limit distance, "
             "torque use; wrench jump = largest |F_{k+1} - F_k|. Cost increase against setting "
             f"s{ref:02d} ({grid[ref]['label']}). Every setting is applied on top of "
             + ("the file's `stages.nlp.trajopt`." if keep else f"the NLP defaults `{json.dumps(RESET)}` (the file's "
                "own margins, wrench rate and hand-over are replaced)."), "",
             "| # | setting | plan | NLP | cost | +cost | iter | solve s | CoP edge mm | fric ratio | f_n min N "
             "| q lim rad | u use | F jump N | stops | PD fell | PD slip/lift/out/hold mm | QP fell "
             "| QP slip/lift/out/hold mm | PD ok | QP ok | both |",
             "|" + "---|" * 22]
    for r in rows:
        if r.get("plan") == "":
            lines.append(f"| s{r['setting']:02d} | {r['label']} | - | {r['nlp_status']} |" + " - |" * 18)
            continue
        base = ref_cost.get(r["plan"], math.nan)
        inc = (r["cost"] - base) / abs(base) * 100 if base and not math.isnan(base) else math.nan
        pd_fell, pd_vals = worst_cell(r, "tracking")
        qp_fell, qp_vals = worst_cell(r, "qp")
        yes = lambda v: "-" if math.isnan(v) else ("**yes**" if v == 1 else "no")  # noqa: E731
        lines.append(
            f"| s{r['setting']:02d} | {r['label']} | {r['plan']} | {plan_status(r)} | {fmt(r['cost'], '.4g')} "
            f"| {fmt(inc, '+.1f')}{'' if math.isnan(inc) else ' %'} | {fmt(r['iterations'], '.0f')} "
            f"| {fmt(r['seconds'], '.2f')} | {mm(r['cop_edge_min'])} | {fmt(r['friction_ratio_max'], '.3f')} "
            f"| {fmt(r['normal_force_min'], '.3g')} | {fmt(r['joint_limit_distance_min'], '.3g')} "
            f"| {fmt(r['torque_use_max'], '.3f')} | {fmt(r['wrench_jump_max'], '.3g')} | {fmt(r['stops'], '.0f')} "
            f"| {pd_fell} | {pd_vals} | {qp_fell} | {qp_vals} | {yes(r['tracking_goals_met'])} "
            f"| {yes(r['qp_goals_met'])} | {yes(r['goals_met'])} |")
    lines += ["", "Settings (`stages.nlp.trajopt` overrides):", ""]
    lines += [f"- s{i:02d} {s['label']}: `{json.dumps(s['trajopt'])}`" for i, s in enumerate(grid)]
    misses = [r for r in rows if r.get("failed")]
    notes = [r for r in rows if r.get("plan") and r["nlp_status"] != "ok" and r.get("nlp_message")]
    if notes:
        lines += ["", "NLP stage messages:", ""]
        seen = set()
        for r in notes:
            if (r["setting"], r["nlp_message"]) not in seen:
                seen.add((r["setting"], r["nlp_message"]))
                lines.append(f"- s{r['setting']:02d}: {r['nlp_status']}: {r['nlp_message']}")
    if misses:
        lines += ["", "Missed replay goals (first 4 per plan):", ""]
        for r in misses:
            failed = r["failed"].split("; ")
            more = f" (+{len(failed) - 4} more)" if len(failed) > 4 else ""
            lines.append(f"- s{r['setting']:02d} {r['plan']}: {'; '.join(failed[:4])}{more}")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def figure(path, rows, grid, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = [r for r in rows if r.get("plan")]
    plans = list(dict.fromkeys(r["plan"] for r in rows))
    fig, axes = plt.subplots(2, 3, figsize=(16, 8.5))
    idx = np.arange(len(grid))
    marks = {"segment": "o", "staged": "s", "single": "^"}
    colours = {"tracking": "C0", "qp": "C2"}

    def series(plan, key):
        by = {r["setting"]: r.get(key, math.nan) for r in rows if r["plan"] == plan}
        return np.array([number(by.get(i)) if by.get(i) != "" else math.nan for i in idx])

    for plan in plans:
        ok = np.array([next((plan_status(r) == "ok" for r in rows if r["plan"] == plan and r["setting"] == i), False)
                       for i in idx])
        for ax, key in ((axes[0, 0], "cost"), (axes[0, 1], "seconds")):
            y = series(plan, key)
            ax.plot(idx, y, "-", marker=marks.get(plan, "o"), color="k", mfc="none", label=plan)
            ax.plot(idx[~ok], y[~ok], "x", color="r", ms=10)
        for mode in CONTROLLERS:
            for ax, keys in ((axes[0, 2], ("output_error_m", "hold_error_m")), (axes[1, 0], ("slip_m",)),
                             (axes[1, 1], ("lift_m",))):
                for key in keys:
                    ls = "-" if key != "hold_error_m" else ":"
                    floor = 1e-3  # mm: the log axes show smaller values (a sole flat on the floor) here
                    ax.plot(idx, np.maximum(series(plan, f"{mode}_worst_{key}") * 1e3, floor), ls, marker=marks.get(plan, "o"),
                            color=colours[mode], label=f"{plan} {'PD' if mode == 'tracking' else 'QP'}"
                            + (" hold" if key == "hold_error_m" else ""))
    width = 0.8 / max(1, 2 * len(plans))
    for j, (plan, mode) in enumerate((p, m) for p in plans for m in CONTROLLERS):
        axes[1, 2].bar(idx + (j - (2 * len(plans) - 1) / 2) * width, series(plan, f"{mode}_worst_fell"), width,
                       color=colours[mode], alpha=0.4 + 0.6 * (plans.index(plan) + 1) / len(plans),
                       label=f"{plan} {'PD' if mode == 'tracking' else 'QP'}")
    for ax, goal in ((axes[0, 2], 10.0), (axes[1, 0], 1.0), (axes[1, 1], 1.0)):
        ax.axhline(goal, color="r", lw=0.8, ls="--")
        ax.set_yscale("log")
    axes[0, 0].set_yscale("log")
    axes[1, 2].set_ylim(0, 5.5)
    labels = ["cost (x: NLP not ok)", "solve s", "worst output error mm (dotted: hold); goal 10",
              "worst slip mm; goal 1", "worst lift mm (floor 1e-3); goal 1", "falls (PD of 3, QP of 5 replays)"]
    for ax, lab in zip(axes.flat, labels):
        ax.set_title(lab, fontsize=9)
        ax.set_xticks(idx)
        ax.set_xticklabels([f"s{i:02d}" for i in idx], fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 2].legend(fontsize=7, ncol=2)
    axes[1, 2].legend(fontsize=7)
    legend = "   ".join(f"s{i:02d}: {s['label']}" for i, s in enumerate(grid))
    fig.suptitle("\n".join(textwrap.wrap(title, 200) + textwrap.wrap(legend, 200)), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def scripts_sha():
    """sha256 of the replay's scripts (`ctbench verify` runs the checkout's)."""
    h = hashlib.sha256()
    for name in ("replay_mujoco.py", "tracker_qp.py"):
        with open(os.path.join(REPO, "scripts", name), "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()


def cpu_name():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        line = next(l for l in out.splitlines() if l.startswith("Model name"))
        return line.split(":", 1)[1].strip() + f" ({os.cpu_count()} CPUs)"
    except (OSError, StopIteration):
        return "unknown CPU"


# --------------------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--experiment", required=True, help="the experiment file whose NLP settings are varied")
    ap.add_argument("--grid", default="default", help="`default` (DEFAULT_GRID) or a YAML/JSON file of settings")
    ap.add_argument("--ctbench", default=os.path.join(REPO, "target", "release", "ctbench"))
    ap.add_argument("--python", default=sys.executable, help="the interpreter `ctbench verify` replays with")
    ap.add_argument("--out", required=True)
    ap.add_argument("--verify-args", default="", help="further arguments for replay_mujoco.py (one string)")
    ap.add_argument("--resume", action="store_true", help="skip settings whose runs already have a verify stage")
    ap.add_argument("--fail-fast", action="store_true", help="stop at the first failed command (default: go on)")
    ap.add_argument("--keep-file-settings", action="store_true",
                    help="apply the settings on top of the file's trajopt (default: on top of RESET, the NLP defaults)")
    ap.add_argument("--only", help="run only these setting indices (comma separated); the tables use all")
    args = ap.parse_args(argv)
    t_start = time.time()
    grid = load_grid(args.grid)
    with open(args.experiment) as fh:
        exp_text = fh.read()  # read once: the file may change while the study runs
    exp_sha = hashlib.sha256(exp_text.encode()).hexdigest()
    doc = load_experiment(exp_text)
    replay_sha = scripts_sha()
    for setting in grid:  # the values each setting runs with (the csv's setting columns)
        setting["effective"] = setting_experiment(doc, setting, not args.keep_file_settings)["stages"]["nlp"]["trajopt"]
    for sub in ("experiments", "runs", "logs"):
        os.makedirs(os.path.join(args.out, sub), exist_ok=True)
    with open(os.path.join(args.out, "grid.yaml"), "w") as fh:
        yaml.dump([{"label": g["label"], "trajopt": g["trajopt"]} for g in grid], fh, Dumper=_Dumper, sort_keys=False)
    with open(os.path.join(args.out, "experiment.yaml"), "w") as fh:
        fh.write(exp_text)
    command = "margin_study.py " + shlex.join(argv if argv is not None else sys.argv[1:])
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cpu = cpu_name()
    only = None if not args.only else {int(x) for x in args.only.split(",")}
    results = {}
    for i, setting in enumerate(grid):
        if only is not None and i not in only:
            results[i] = {"run_rc": None, "run_wall_s": math.nan, "verify": {}, "run_dirs": sorted(
                os.path.dirname(p) for p in glob.glob(os.path.join(args.out, "runs", f"s{i:02d}", "*", "runs", "*",
                                                                   "record.json")))}
            continue
        try:
            results[i] = run_setting(i, setting, doc, args)
        except (OSError, subprocess.SubprocessError) as exc:
            if args.fail_fast:
                raise
            print(f"[s{i:02d}] error: {exc}", flush=True)
            results[i] = {"run_rc": f"error: {exc}", "run_wall_s": math.nan, "verify": {}, "run_dirs": []}
    rows = []
    for i, setting in enumerate(grid):
        res = results[i]
        if not res["run_dirs"]:
            rows.append(failed_setting_row(i, setting, res))
        for d in res["run_dirs"]:
            try:
                rows += rows_of_run(i, setting, d, res)
            except (OSError, KeyError, ValueError) as exc:
                print(f"[s{i:02d}] {d}: unreadable record ({exc})", flush=True)
                rows.append({**failed_setting_row(i, setting, res), "nlp_status": f"unreadable: {exc}"})
    wall = time.time() - t_start
    replay_note = f"replay scripts (replay_mujoco.py, tracker_qp.py) sha256 {replay_sha[:12]}" + (
        "" if scripts_sha() == replay_sha else f" at the start, {scripts_sha()[:12]} at the end: CHANGED during the study")
    binary = f"{args.ctbench} ({datetime.datetime.fromtimestamp(os.path.getmtime(args.ctbench), datetime.timezone.utc):%Y-%m-%d %H:%M:%S} UTC)"
    header = [f"# Margin study: {os.path.basename(args.experiment)}", "",
              f"- command: `{command}`", f"- date: {date}; CPU: {cpu}; study wall time {wall / 60:.1f} min"
              + ("" if only is None else " (a partial rerun)"),
              f"- binary: {binary}; experiment {os.path.abspath(args.experiment)} (sha256 {exp_sha[:12]}, "
              f"read at the start; its experiments/sNN.yaml copies are under {os.path.abspath(args.out)})",
              f"- {replay_note}"]
    write_csv(os.path.join(args.out, "margin_study.csv"), rows)
    write_md(os.path.join(args.out, "margin_study.md"), rows, grid, header, args.keep_file_settings)
    figure(os.path.join(args.out, "margin_study.png"), rows, grid,
           f"{command}   |   {date}   |   {cpu}")
    print(f"wrote {args.out}/margin_study.csv, .md, .png ({len(rows)} rows, {wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
