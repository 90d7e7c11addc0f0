#!/usr/bin/env python3
"""Draws Fig. 6 (reachability computation time against the number of steps) from a sweep.

Usage: plot_fig6.py OUT_DIR [OUT_DIR ...] [--output fig6_seeds.png]

Reads every run's `reachability.json` (per-step seconds, states and bytes) with its
`record.json` (seed, and the mode from `param.stages.reachability.mode`, else the JSON's own),
e.g. `results/draco_fig6` after `ctbench run experiments/draco_fig6.yaml`. For each mode it
draws the median cumulative time over seeds with the min-max spread, on log axes, and marks
where full propagation stopped at its memory budget. It also prints, per mode, the median
time of the last step reached and the log-log slope of the cumulative time against the
number of steps (with a 95 % interval from the seeds' spread), and `stages.parquet`'s stage
wall time when it is present.
"""
import argparse
import json
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


def load(dirs):
    rows = []
    for d in dirs:
        for path in sorted(d.rglob("reachability.json")):
            record = path.parent / "record.json"
            meta = json.loads(record.read_text()) if record.exists() else {}
            seed = meta.get("seed", 0)
            params = meta.get("params", {})
            for seg in json.loads(path.read_text()):
                mode = params.get("stages.reachability.mode", seg["mode"])
                t = np.cumsum(seg["seconds"])
                for k, step in enumerate(seg["step"]):
                    rows.append(dict(run=str(path.parent), seed=seed, mode=mode, segment=seg["segment"],
                                     step=int(step), cumulative_s=float(t[k]), states=seg["states"][k],
                                     bytes=seg["bytes"][k], status=seg["status"],
                                     budget_step=seg.get("memory_budget_step")))
    return pd.DataFrame(rows)


def slope(frame):
    """Median over seeds of the log-log slope of cumulative time against steps, and its spread."""
    per_seed = []
    for _, g in frame.groupby("run"):
        g = g[g["cumulative_s"] > 0]
        if len(g) >= 3:
            per_seed.append(np.polyfit(np.log(g["step"]), np.log(g["cumulative_s"]), 1)[0])
    if not per_seed:
        return float("nan"), float("nan")
    s = np.array(per_seed)
    half = 1.96 * s.std(ddof=1) / np.sqrt(len(s)) if len(s) > 1 else float("nan")
    return float(np.median(s)), float(half)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out_dirs", type=pathlib.Path, nargs="+")
    p.add_argument("--output", type=pathlib.Path, default=pathlib.Path("fig6_seeds.png"))
    args = p.parse_args()
    frame = load(args.out_dirs)
    if frame.empty:
        raise SystemExit("no reachability.json below " + ", ".join(map(str, args.out_dirs)))
    frame = frame[frame["segment"] == 0]
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    colors = {"full": "tab:blue", "boundary": "tab:red", "randup": "tab:green"}
    for mode, g in frame.groupby("mode"):
        stats = g.groupby("step")["cumulative_s"].agg(["median", "min", "max"]).reset_index()
        c = colors.get(mode, None)
        style = "--" if mode == "full" else "-"
        ax.plot(stats["step"], stats["median"], style, color=c, marker="o", ms=3,
                label=f"{mode} ({g['run'].nunique()} runs)")
        ax.fill_between(stats["step"], stats["min"], stats["max"], color=c, alpha=0.2)
        stops = g.dropna(subset=["budget_step"]).groupby("run")["budget_step"].first()
        if len(stops):
            k = int(stops.median())
            y = stats.loc[stats["step"] == k, "median"]
            if len(y):
                ax.plot([k], [float(y.iloc[0])], "x", color="k", ms=10, mew=2)
                ax.annotate(f"{mode}: memory budget after step {k}", (k, float(y.iloc[0])),
                            textcoords="offset points", xytext=(8, -12), fontsize=8)
        m, half = slope(g)
        last = g.groupby("run")["step"].max().median()
        peak = g["bytes"].max() / 2**20
        print(f"{mode}: {g['run'].nunique()} runs, median last step {last:.0f}, "
              f"log-log slope {m:.3f} +- {half:.3f}, peak stored memory {peak:.1f} MiB")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("number of steps")
    ax.set_ylabel("computation time (s): median, min-max over seeds")
    ax.set_title("Fig. 6: reachable sets, time against steps")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"wrote {args.output}")
    for d in args.out_dirs:
        for t in sorted(d.rglob("stages*.parquet")):
            s = pd.read_parquet(t)
            s = s[s["stage"] == "reachability"]
            if len(s) and "param.stages.reachability.mode" in s:
                print(t, s.groupby("param.stages.reachability.mode")["wall_s"].median().to_dict())


if __name__ == "__main__":
    main()
