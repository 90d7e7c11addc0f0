#!/usr/bin/env python3
"""Draws the solver study of issue 11 (item 6): the single-over-staged time ratio against the
single NLP's horizon N, one line per (derivative strategy, backend).

Usage: plot_solver_study.py CSV [CSV ...] [--output solver_study.png]

Each CSV is a table written by `cargo run --release -p algorithms --example solver_study`
(several runs, e.g. with different --segment-knots, are concatenated).
Left: seconds of the single NLP over seconds of the staged plan against the number of
waypoints n_w (the single NLP has n_w times the knots of a segment); the paper's ratios
(Table 1: 7867.151 s over the 11 optimal-control segments, 11 x 51.152 s, about 14.0; over the
whole staged pipeline, 839.024 s, about 9.4) are the dashed lines at n_w = 11. Right: seconds
per iteration of the single NLP against its knots, on log-log axes, with slopes 1 and 2 for
reference. A hollow marker means that at least one of the two plans did not
converge (its time is then that of the iterations it ran).
"""
import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

PAPER_RATIO_NLP = 7867.151 / (11 * 51.152)
PAPER_RATIO_PIPELINE = 7867.151 / 839.024


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("csv", type=pathlib.Path, nargs="+")
    p.add_argument("--output", type=pathlib.Path, default=pathlib.Path("solver_study.png"))
    args = p.parse_args()
    frame = pd.concat([pd.read_csv(c) for c in args.csv], ignore_index=True)
    frame = frame.dropna(subset=["seconds"])
    frame["segment_knots"] = frame["knots"] // frame["waypoints"]
    keys = ["strategy", "backend", "segment_knots", "knots", "waypoints"]
    staged = frame[frame["plan"] == "staged"].set_index(keys)
    single = frame[frame["plan"] == "single"].set_index(keys)
    both = single.merge(staged, left_index=True, right_index=True, suffixes=("_single", "_staged")).reset_index()
    both["ratio"] = both["seconds_single"] / both["seconds_staged"]
    both["ok"] = both["converged_single"].astype(str).str.lower().eq("true") & both[
        "converged_staged"
    ].astype(str).str.lower().eq("true")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8))
    markers = {"interior_point": "o", "ipopt": "s"}
    groups = both.groupby(["strategy", "backend", "segment_knots"], sort=False)
    for k, ((strategy, backend, seg), rows) in enumerate(groups):
        rows = rows.sort_values("knots")
        colour = plt.cm.tab20(k % 20)
        ls = "-" if backend == "interior_point" else "--"
        label = f"{strategy} ({backend}, {seg} knots/segment)"
        for axis, x, column in [(ax, "waypoints", "ratio"), (bx, "knots", "seconds_per_iteration_single")]:
            axis.plot(rows[x], rows[column], ls, color=colour, label=label)
            ok = rows[rows["ok"]]
            bad = rows[~rows["ok"]]
            m = markers.get(backend, "^")
            axis.plot(ok[x], ok[column], m, color=colour)
            axis.plot(bad[x], bad[column], m, color=colour, fillstyle="none")
    for ratio, what in [(PAPER_RATIO_NLP, "NLPs"), (PAPER_RATIO_PIPELINE, "pipeline")]:
        ax.plot([11], [ratio], "k*", ms=10)
        ax.annotate(f"paper ({what}): {ratio:.1f}", (11, ratio), textcoords="offset points", xytext=(-60, 6), fontsize=7)
    ax.axhline(1.0, color="grey", ls=":", lw=1)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("waypoints n_w (single NLP: n_w x segment knots)")
    ax.set_ylabel("single seconds / staged seconds")
    ax.set_title("single over staged (hollow: a plan did not converge)")
    ns = sorted(both["knots"].unique())
    ax.legend(fontsize=6)
    if ns:
        ref = both["seconds_per_iteration_single"].min()
        n0 = ns[0]
        bx.plot(ns, [ref * (n / n0) for n in ns], "k:", lw=1, label="slope 1")
        bx.plot(ns, [ref * (n / n0) ** 2 for n in ns], "k--", lw=1, label="slope 2")
    bx.set_xscale("log", base=2)
    bx.set_yscale("log")
    bx.set_xlabel("single NLP horizon N (knots)")
    bx.set_ylabel("seconds per iteration (single NLP)")
    bx.set_title("cost of one iteration")
    bx.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
