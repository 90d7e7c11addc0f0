#!/usr/bin/env python3
"""Fig. 5(a) of the paper from one run of the `pomdp` stage: the POMDP nodes (grid cells that
hold SRS outputs), the obstacles and the waypoint sequence from the start to the goal.

Reads pomdp.json (nodes, waypoints, eps_y, start, goal) and resolved.yaml (obstacles) from
the run directory. A 3-D output is drawn in its first and last coordinates.

Usage: plot_fig5a.py RUN_DIR [--output fig5a.png]
"""
import argparse
import json
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches as patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402


class _TaggedLoader(yaml.SafeLoader):
    """resolved.yaml writes enum variants as YAML tags (`window: !around_start_goal {...}`):
    read a tagged node as its plain value."""


def _untag(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_TaggedLoader.add_multi_constructor("!", _untag)


def read_resolved(run_dir):
    """The run's resolved configuration as plain dicts and lists."""
    return yaml.load((run_dir / "resolved.yaml").read_text(), Loader=_TaggedLoader)


def draw_obstacles(ax, resolved, a, b):
    for o in resolved.get("obstacles", []) or []:
        if o["shape"] == "box":
            lo, hi = o["min"], o["max"]
            ax.add_patch(patches.Rectangle((lo[a], lo[b]), hi[a] - lo[a], hi[b] - lo[b],
                                           color="tab:red", alpha=0.45, label=o["name"]))
        else:
            c = o["center"]
            ax.add_patch(patches.Circle((c[a], c[b]), o["radius"], color="tab:red", alpha=0.45,
                                        label=o["name"]))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=pathlib.Path)
    p.add_argument("--output", type=pathlib.Path, default=pathlib.Path("fig5a.png"))
    args = p.parse_args()
    pomdp = json.loads((args.run_dir / "pomdp.json").read_text())
    resolved = read_resolved(args.run_dir)
    dim = len(pomdp["start"])
    a, b = 0, max(dim - 1, 1)
    e = pomdp["eps_y"]
    fig, ax = plt.subplots(figsize=(7, 6.5))
    for c in pomdp["nodes"]:
        ax.add_patch(patches.Rectangle((c[a] - e, c[b] - e), 2 * e, 2 * e, fill=False,
                                       edgecolor="tab:blue", alpha=0.5, lw=0.8))
    for c in pomdp["waypoints"]:
        ax.add_patch(patches.Rectangle((c[a] - e, c[b] - e), 2 * e, 2 * e, color="tab:green",
                                       alpha=0.35))
    draw_obstacles(ax, resolved, a, b)
    ax.plot([c[a] for c in pomdp["waypoints"]], [c[b] for c in pomdp["waypoints"]], "g-o",
            lw=2, ms=4, label=f"waypoints ({len(pomdp['waypoints'])})")
    ax.plot(pomdp["start"][a], pomdp["start"][b], "kx", ms=10, mew=3, label="start")
    ax.plot(pomdp["goal"][a], pomdp["goal"][b], "g*", ms=14, label="goal")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel(f"output {a} (m)")
    ax.set_ylabel(f"output {b} (m)")
    ax.set_title(f"POMDP: {len(pomdp['nodes'])} nodes, status {pomdp['status']}, "
                 f"value {pomdp['value']:.3g}" + (" (x-z projection)" if dim == 3 else ""))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(args.output)


if __name__ == "__main__":
    main()
