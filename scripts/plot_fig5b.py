#!/usr/bin/env python3
"""Fig. 5(b) with a yardstick (issue 27): the sampled reachable outputs of a reachability run
over its steps, against the extremes that an independent trajectory NLP reaches in 16 output
directions (the inner bound, algorithms::reachability::inner_bound).

Reads the run's reachability.parquet (one segment: the outputs of every step, the boundary
ones all kept) and the CSV of `cargo run --release -p algorithms --example inner_bound`.
Left: each inner-bound step's sampled outputs, the convex outline of the step's sampled set
and the NLP extremes replayed through the propagation's own step (joined in direction order).
Right: the coverage per step, the sampled support value over the replayed point's,
`(max_S d.y - d.y0) / (d.r - d.y0)`, for every direction with a replay (dots) and the worst
one (line); a replayed point is reachable by the propagation's own model, so a coverage below 1
is ground the sampler did not reach.

Usage: plot_fig5b.py RUN_DIR INNER_BOUND_CSV [--segment 0] [--output fig5b_yardstick.png]
       [--table]   (also print the coverage table as Markdown)
"""
import argparse
import csv
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402


def read_inner_bound(path):
    """{step: [(direction, bound, status)]} and the start output y0: the bound is the NLP
    point's replay through the propagation's own step (None without one)."""
    by_step, y0 = {}, None
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            k = int(row["step"])
            d = np.array([float(row["d.0"]), float(row["d.1"])])
            p = (np.array([float(row["r.0"]), float(row["r.1"])]) if row["r.0"] else None)
            y0 = np.array([float(row["y0.0"]), float(row["y0.1"])])
            by_step.setdefault(k, []).append((d, p, row["status"]))
    if not by_step:
        raise SystemExit(f"{path}: no inner-bound rows")
    return by_step, y0


def read_outputs(run_dir, segment):
    """{step: array (n, 2)} of the run's recorded outputs of one segment."""
    path = run_dir / "reachability.parquet"
    t = pq.read_table(path).to_pydict()
    steps = np.array(t["step"])
    seg = np.array(t["segment"])
    y = np.column_stack([t["y.0"], t["y.1"]])
    keep = seg == segment
    if not keep.any():
        raise SystemExit(f"{path}: no outputs of segment {segment}")
    return {int(k): y[keep & (steps == k)] for k in np.unique(steps[keep])}


def convex_outline(points):
    """The convex hull of 2-D points, closed, counter-clockwise (monotone chain)."""
    pts = sorted(set(map(tuple, points)))
    if len(pts) < 3:
        return np.array(pts + pts[:1])

    def turn(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    hull = lower[:-1] + upper[:-1]
    return np.array(hull + hull[:1])


def coverage(sampled, y0, extremes):
    """Per direction: (angle in degrees, coverage), converged and replayed points only."""
    out = []
    for d, p, status in extremes:
        if status != "Converged" or p is None:
            continue
        nlp = d @ p - d @ y0
        got = (sampled @ d).max() - d @ y0 if len(sampled) else float("-inf")
        out.append((np.degrees(np.arctan2(d[1], d[0])), got / nlp))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=pathlib.Path)
    p.add_argument("inner_bound", type=pathlib.Path)
    p.add_argument("--segment", type=int, default=0)
    p.add_argument("--output", type=pathlib.Path, default=pathlib.Path("fig5b_yardstick.png"))
    p.add_argument("--table", action="store_true")
    args = p.parse_args()
    bound, y0 = read_inner_bound(args.inner_bound)
    outputs = read_outputs(args.run_dir, args.segment)
    steps = [k for k in sorted(bound) if k in outputs]
    if not steps:
        raise SystemExit(f"the run has none of the inner bound's steps {sorted(bound)}")

    fig, (ax, cx) = plt.subplots(1, 2, figsize=(12, 5.2), width_ratios=[1.25, 1])
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, len(steps)))
    worst = []
    for k, c in zip(steps, colours):
        s = outputs[k]
        ax.scatter(1e3 * (s[:, 0] - y0[0]), 1e3 * (s[:, 1] - y0[1]), s=1, color=c, alpha=0.15,
                   rasterized=True)
        hull = convex_outline(s)
        ax.plot(1e3 * (hull[:, 0] - y0[0]), 1e3 * (hull[:, 1] - y0[1]), color=c, lw=1.2,
                label=f"step {k}: sampled")
        pts = [(np.arctan2(d[1], d[0]), q) for d, q, st in bound[k]
               if st == "Converged" and q is not None]
        pts.sort(key=lambda a: a[0])
        if pts:
            ring = np.array([q for _, q in pts] + [pts[0][1]])
            ax.plot(1e3 * (ring[:, 0] - y0[0]), 1e3 * (ring[:, 1] - y0[1]), color=c, lw=0.8,
                    ls="--", marker="x", ms=5)
        cov = coverage(s, y0, bound[k])
        if cov:
            a, v = zip(*cov)
            cx.scatter([k] * len(v), v, s=10, color=c, alpha=0.7)
            worst.append((k, min(v), float(np.median(v)), a[int(np.argmin(v))], len(v),
                          len(bound[k])))
    ax.plot([], [], color="k", ls="--", marker="x", label="NLP extremes, replayed (inner bound)")
    ax.set_xlabel("body x - start (mm)")
    ax.set_ylabel("body z - start (mm)")
    ax.set_title("Reachable outputs over the steps")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    if worst:
        ks, w, med = zip(*[row[:3] for row in worst])
        cx.plot(ks, w, color="tab:red", marker="o", label="worst direction")
        cx.plot(ks, med, color="tab:blue", marker="s", label="median direction")
    cx.axhline(0.9, color="grey", ls=":", label="issue 27's 0.9")
    cx.axhline(1.0, color="k", lw=0.5)
    cx.set_xlabel("step")
    cx.set_ylabel("coverage: sampled support / replayed NLP support")
    cx.set_title("Coverage against the NLP inner bound")
    cx.legend(fontsize=8)
    fig.suptitle(f"{args.run_dir.name}: segment {args.segment}")
    fig.tight_layout()
    fig.savefig(args.output, dpi=130)
    print(f"wrote {args.output}")
    if args.table:
        print("| step | worst coverage | its direction (deg) | median coverage | directions "
              "with a replayed bound |")
        print("|---|---|---|---|---|")
        for k, w, med, a, n, total in worst:
            print(f"| {k} | {w:.3f} | {a:.1f} | {med:.3f} | {n} of {total} |")


if __name__ == "__main__":
    main()
