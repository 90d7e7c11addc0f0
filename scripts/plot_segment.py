#!/usr/bin/env python3
"""Fig. 5(c)-(d) of the paper from one run of the `nlp` stage: (c) the output path through the
segment targets, (d) the joint position trajectories over time; and, as in Fig. 4(f), the
actuated joints in the phase plane.

Reads trajectory.parquet (one row per knot: plan, segment, knot, t, q.<joint>, qd.<joint>,
u.<joint>, f.<i>, y.<i>) and resolved.yaml (obstacles) from the run directory.

Usage: plot_segment.py RUN_DIR [--output fig5cd.png]
"""
import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from plot_fig5a import draw_obstacles, read_resolved  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=pathlib.Path)
    p.add_argument("--output", type=pathlib.Path, default=pathlib.Path("fig5cd.png"))
    args = p.parse_args()
    table = pq.read_table(args.run_dir / "trajectory.parquet").to_pandas()
    resolved = read_resolved(args.run_dir)
    ys = sorted(c for c in table.columns if c.startswith("y."))
    qs = [c for c in table.columns if c.startswith("q.")]
    us = [c for c in table.columns if c.startswith("u.")]
    if not ys or not qs:
        raise SystemExit(f"{args.run_dir}: trajectory.parquet has no y.* or q.* columns")
    a, b = ys[0], ys[-1]
    # A segment's last knot is the next one's first: keep it once, on the time axis.
    t = table["t"]
    fig, (ax_c, ax_d, ax_f) = plt.subplots(1, 3, figsize=(17, 5.5))
    draw_obstacles(ax_c, resolved, 0, len(ys) - 1)
    for seg, rows in table.groupby("segment"):
        ax_c.plot(rows[a], rows[b], "-", lw=2, label=f"segment {seg}")
        ax_c.plot(rows[a].iloc[-1], rows[b].iloc[-1], "ko", ms=4)
    ax_c.plot(table[a].iloc[0], table[b].iloc[0], "kx", ms=10, mew=3, label="start")
    if resolved.get("goal"):
        g = resolved["goal"]
        ax_c.plot(g[0], g[-1], "g*", ms=14, label="goal")
    ax_c.set_aspect("equal", adjustable="datalim")
    ax_c.set_xlabel(f"{a} (m)")
    ax_c.set_ylabel(f"{b} (m)")
    ax_c.set_title(f"(c) output path ({table['plan'].iloc[0]} plan)")
    ax_c.legend(fontsize=7, ncol=2)
    for q in qs:
        ax_d.plot(t, table[q], label=q[2:])
    ax_d.set_xlabel("t (s)")
    ax_d.set_ylabel("q (m or rad)")
    ax_d.set_title("(d) joint positions")
    ax_d.legend(fontsize=7)
    for u in us:
        joint = u[2:]
        ax_f.plot(table[f"q.{joint}"], table[f"qd.{joint}"], label=joint)
        ax_f.plot(table[f"q.{joint}"].iloc[-1], table[f"qd.{joint}"].iloc[-1], "ko", ms=4)
    ax_f.set_xlabel("q (rad)")
    ax_f.set_ylabel("qd (rad/s)")
    ax_f.set_title("actuated joints in the phase plane (end points marked)")
    ax_f.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(args.output)


if __name__ == "__main__":
    main()
