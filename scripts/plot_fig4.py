#!/usr/bin/env python3
"""Fig. 4 of the paper from one run of the `srs` and `ellipsoid` stages.

Panel (a): the SRS outputs (from the run's MCAP, topic /srs/outputs; those that can be held at
rest, /srs/holdable_outputs, in dark grey when the srs stage recorded them) with the ellipsoid
E_kappa and the goal output; panels (b): histograms of each state
coordinate before (drawn) and after projection (kept), from srs_histograms.json.

Usage: plot_fig4.py RUN_DIR [--output fig4.png]
"""
import argparse
import base64
import json
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402


def srs_outputs(run_dir, topic="/srs/outputs", required=True):
    with open(run_dir / "recording.mcap", "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
            data = json.loads(message.data)
            raw = np.frombuffer(base64.b64decode(data["data"]), dtype="<f8")
            return raw.reshape(-1, 3)
    if required:
        raise SystemExit(f"{run_dir}: no {topic} in the recording")
    return None


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=pathlib.Path)
    p.add_argument("--output", type=pathlib.Path, default=pathlib.Path("fig4.png"))
    args = p.parse_args()
    points = srs_outputs(args.run_dir)
    ell = json.loads((args.run_dir / "ellipsoid.json").read_text())
    hists = json.loads((args.run_dir / "srs_histograms.json").read_text())
    ncols = 4
    nrows = 1 + (len(hists) + ncols - 1) // ncols
    fig = plt.figure(figsize=(4 * ncols, 3.2 * nrows))
    ax = fig.add_subplot(nrows, 2, 1)
    ax.scatter(points[:, 0], points[:, 1], s=1, c="tab:red", alpha=0.3, label="SRS outputs")
    held = srs_outputs(args.run_dir, "/srs/holdable_outputs", required=False)
    if held is not None and len(held):
        ax.scatter(held[:, 0], held[:, 1], s=1, c="0.15", alpha=0.5,
                   label=f"holdable at rest ({len(held)})")
    mean, cov, kappa = np.array(ell["mean"]), np.array(ell["covariance"]), ell["kappa"]
    w, v = np.linalg.eigh(cov)
    t = np.linspace(0, 2 * np.pi, 200)
    circle = np.stack([np.cos(t), np.sin(t)])
    curve = mean[:, None] + v @ (np.sqrt(kappa * w)[:, None] * circle)
    ax.plot(curve[0], curve[1], "k-", label=f"E_kappa (p = {ell['probability']})")
    goal = ell["goal"]
    ax.plot(goal[0], goal[1], "g*", ms=12, label="goal")
    ax.set_xlabel("output 1 (m)")
    ax.set_ylabel("output 2 (m)")
    ax.set_title(f"SRS outputs: {len(points)} kept; {100 * ell['srs_fraction_inside']:.1f} % inside E_kappa")
    ax.legend(fontsize=7)
    for k, h in enumerate(hists):
        a = fig.add_subplot(nrows, ncols, ncols + 1 + k)
        edges = np.array(h["edges"])
        centres = 0.5 * (edges[1:] + edges[:-1])
        width = edges[1] - edges[0]
        before = np.array(h["before"], float)
        after = np.array(h["after"], float)
        a.bar(centres, before / max(before.sum(), 1), width, alpha=0.5, label="drawn")
        a.bar(centres, after / max(after.sum(), 1), width, alpha=0.5, label="kept")
        a.set_title(h["name"], fontsize=8)
        a.tick_params(labelsize=6)
        if k == 0:
            a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
