#!/usr/bin/env python3
"""Checks that the test command reuses every unit the main job compiles.

The main job builds `cargo run --release --bin ctbench`; the test command builds
`cargo test --workspace --release`, then the instruction gate's `cargo bench --workspace --bench
instructions`. The test build must hold every unit of the main job's, and the gate's build every
unit of the test build's but its own bench binaries. (The IPOPT tests recompile `algorithms`
with its `ipopt` feature and nothing else, by resolving with `--workspace`.) A dependency whose features differ between them (a dev-
dependency's proc-macro turning on a host feature of syn, say) makes cargo compile that unit and
everything above it twice. This script asks cargo for the unit graph of each build (`--unit-graph`,
an unstable flag, enabled on the stable toolchain by RUSTC_BOOTSTRAP=1 for this read-only query:
nothing is compiled) and compares the units by their identity: package, target, mode,
features, optimisation level, debug info and, recursively, their dependencies.

  python3 scripts/check_build_sharing.py       # exit 1, naming the units, when one is rebuilt

When it fails, the root units it names are the features to add to workspace-hack/Cargo.toml.
"""

import json
import os
import subprocess
import sys

# The main job's build, as the README runs it and as `-p harness` selects it (a narrower feature
# resolution: it misses python/'s proc-macros).
MAIN_JOB = [
    ["build", "--release", "--bin", "ctbench"],
    ["build", "--release", "-p", "harness", "--bin", "ctbench"],
]
TEST = ["test", "--workspace", "--release", "--no-run"]
GATE = ["bench", "--workspace", "--bench", "instructions", "--no-run"]


def unit_graph(args):
    env = dict(os.environ, RUSTC_BOOTSTRAP="1")
    out = subprocess.run(
        ["cargo", *args, "--unit-graph", "-Z", "unstable-options"],
        check=True, capture_output=True, text=True, env=env,
    ).stdout
    return json.loads(out)["units"]


def identities(units):
    """Each unit's identity: its own settings and its dependencies' identities."""
    memo = {}

    def identity(i):
        if i not in memo:
            u = units[i]
            memo[i] = (
                u["pkg_id"], u["target"]["name"], tuple(u["target"]["kind"]), u["mode"],
                tuple(u["features"]), u["profile"]["opt_level"], str(u["profile"].get("debuginfo")),
                tuple(sorted(identity(d["index"]) for d in u["dependencies"])),
            )
        return memo[i]

    return [identity(i) for i in range(len(units))]


def label(unit):
    return f"{unit['pkg_id'].split('#')[-1]} {unit['target']['name']} ({unit['mode']})"


def missing_units(units, reused, expected_new=()):
    """The units of `units` that the build `reused` does not hold (but the targets named in
    `expected_new`), and the roots among them (those whose dependencies are all held)."""
    ids = identities(units)
    held = set(identities(reused))
    missing = {
        i for i, key in enumerate(ids)
        if key not in held and units[i]["target"]["name"] not in expected_new
    }
    roots = [
        units[i] for i in sorted(missing)
        if not any(d["index"] in missing for d in units[i]["dependencies"])
    ]
    return missing, roots


def report(name, units, reused_name, reused, expected_new=()):
    missing, roots = missing_units(units, reused, expected_new)
    if not missing:
        print(f"check_build_sharing: `{reused_name}` holds all {len(units)} units of `{name}`")
        return True
    print(f"check_build_sharing: {len(missing)} of the {len(units)} units of `{name}` are not in "
          f"`{reused_name}` and are compiled again; the roots:")
    for r in roots:
        print(f"  {label(r)}: features {r['features']}, opt-level {r['profile']['opt_level']}")
    return False


def main():
    test, gate = unit_graph(TEST), unit_graph(GATE)
    ok = True
    for args in MAIN_JOB:
        ok &= report("cargo " + " ".join(args), unit_graph(args), "cargo " + " ".join(TEST), test)
    ok &= report("cargo " + " ".join(GATE), gate, "cargo " + " ".join(TEST), test,
                 expected_new=("instructions",))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
