#!/usr/bin/env python3
"""Draws the solver study of issue 11 (item 6): the single-over-staged time ratio against the
single NLP's horizon N, one line per (derivative strategy, backend).

Usage: plot_solver_study.py CSV [--output solver_study.png]

CSV is the table written by `cargo run --release -p algorithms --example solver_study`.
Left: seconds of the single NLP over seconds of the staged plan (the same goal, N / 50
segments of 50 knots); the paper's ratio (Table 1: 7867.151 s / 839.3 s, about 9.4) is the
dashed line. Right: seconds per iteration of the single NLP, on log-log axes, with slopes 1
and 2 for reference. A hollow marker means that at least one of the two plans did not
converge (its time is then that of the iterations it ran).
"""
import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

PAPER_RATIO = 7867.151 / 839.3


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("csv", type=pathlib.Path)
    p.add_argument("--output", type=pathlib.Path, default=pathlib.Path("solver_study.png"))
    args = p.parse_args()
    frame = pd.read_csv(args.csv)
    keys = ["strategy", "backend", "knots"]
    staged = frame[frame["plan"] == "staged"].set_index(keys)
    single = frame[frame["plan"] == "single"].set_index(keys)
    both = single.join(staged, lsuffix="_single", rsuffix="_staged", how="inner").reset_index()
    both["ratio"] = both["seconds_single"] / both["seconds_staged"]
    both["ok"] = both["converged_single"].astype(str).str.lower().eq("true") & both[
        "converged_staged"
    ].astype(str).str.lower().eq("true")
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8))
    markers = {"interior_point": "o", "ipopt": "s"}
    for k, ((strategy, backend), rows) in enumerate(both.groupby(["strategy", "backend"], sort=False)):
        rows = rows.sort_values("knots")
        colour = f"C{k % 10}"
        label = f"{strategy} ({backend})"
        for axis, column in [(ax, "ratio"), (bx, "seconds_per_iteration_single")]:
            axis.plot(rows["knots"], rows[column], "-", color=colour, label=label)
            ok = rows[rows["ok"]]
            bad = rows[~rows["ok"]]
            m = markers.get(backend, "^")
            axis.plot(ok["knots"], ok[column], m, color=colour)
            axis.plot(bad["knots"], bad[column], m, color=colour, fillstyle="none")
    ax.axhline(PAPER_RATIO, color="k", ls="--", lw=1, label=f"paper, Table 1 ({PAPER_RATIO:.1f})")
    ax.axhline(1.0, color="grey", ls=":", lw=1)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("single NLP horizon N (knots); staged: N/50 segments of 50")
    ax.set_ylabel("single seconds / staged seconds")
    ax.set_title("single over staged")
    ax.legend(fontsize=7)
    ns = sorted(both["knots"].unique())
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
    bx.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
