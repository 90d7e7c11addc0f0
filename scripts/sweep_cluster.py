#!/usr/bin/env python3
"""Run ctbench sweeps as shards on a Dask distributed cluster, then merge them.

    python scripts/sweep_cluster.py FILE... --workers N [--out DIR] [--shards K]
        [--scheduler ADDRESS] [--ctbench PATH] [--allow-failures] [--same-counters-as DIR]

Each experiment file is cut into K shards (`ctbench run FILE --shard I/K`, default K = N), one
Dask task each, all writing into one output directory (the shards of one sweep lock it shared;
see harness/src/lock.rs). Without --scheduler a local cluster of N single-threaded worker
processes is started (what CI does); with --scheduler tcp://host:8786 the tasks go to an
existing cluster (`dask scheduler` plus `dask worker` on each node, sharing the output
directory's file system). The failed runs are collected from the shards' exit codes (3: some
run ended with a failed stage) and their `[k/n] run_id ...: status at stage ...` lines, then
`ctbench report DIR` prints the merged table.

Why Dask distributed rather than Ray: it is pure Python with small wheels, a local cluster
starts in a couple of seconds inside the CI's venv without a daemon, and the same script
reaches a real cluster through one scheduler address; Ray would add a large binary wheel and
its own object store for tasks that only start a process.

Exit code: 0 when every run of every shard is ok (or --allow-failures), 3 when some run failed,
1 when a shard could not complete (or --same-counters-as finds a difference), 2 for bad input.
--same-counters-as DIR compares every run's stages, statuses and counters with an earlier
(unsharded) sweep in DIR: the CI check that the cluster changes nothing.
"""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path


def run_shard(ctbench, file, out, index, count):
    """One Dask task: one shard of one file. Returns (file, shard, exit code, failed lines)."""
    proc = subprocess.run(
        [ctbench, "run", file, "--out", out, "--shard", f"{index}/{count}", "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    failed = [
        line
        for line in proc.stderr.splitlines()
        if line.startswith("[") and " at stage " in line
    ]
    last = proc.stderr.strip().splitlines()[-1:] or [""]
    return file, f"{index}/{count}", proc.returncode, failed, last[0]


def outcomes(out):
    """run_id -> [(stage, status, counters)] of every run record below `out`."""
    result = {}
    for record in Path(out).glob("*/runs/*/record.json"):
        r = json.loads(record.read_text())
        result[r["run_id"]] = [(s["stage"], s["status"], s["counters"]) for s in r["stages"]]
    return result


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("files", nargs="+")
    p.add_argument("--workers", type=int, required=True)
    p.add_argument("--shards", type=int, help="shards per file (default: --workers)")
    p.add_argument("--out", default="results/cluster")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler")
    p.add_argument("--ctbench", default="target/release/ctbench")
    p.add_argument("--allow-failures", action="store_true")
    p.add_argument("--same-counters-as", metavar="DIR")
    args = p.parse_args()
    if args.workers < 1:
        p.error("--workers: expected at least 1")
    shards = args.shards or args.workers
    ctbench = str(Path(args.ctbench).resolve())
    out = str(Path(args.out).resolve())
    for f in args.files:
        if not Path(f).is_file():
            print(f"error: {f}: no such file", file=sys.stderr)
            return 2
    # Every file is checked before any task starts (exit 2, nothing written).
    check = subprocess.run([ctbench, "validate", *args.files], stdout=subprocess.DEVNULL)
    if check.returncode != 0:
        return 2

    from dask.distributed import Client, LocalCluster

    if args.scheduler:
        client = Client(args.scheduler)
        cluster = None
    else:
        cluster = LocalCluster(
            n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    try:
        tasks = [
            client.submit(run_shard, ctbench, str(Path(f).resolve()), out, i, shards, pure=False)
            for f in args.files
            for i in range(1, shards + 1)
        ]
        results = client.gather(tasks)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

    errors, failed = [], []
    for file, shard, code, failed_lines, last in results:
        if code == 3:
            failed += [f"{Path(file).name} {shard}: {line}" for line in failed_lines]
        elif code == 2 and "leaves no run" in last:
            pass  # more shards than runs: an empty shard
        elif code != 0:
            errors.append(f"{Path(file).name} shard {shard}: exit {code}: {last}")
    report = subprocess.run([ctbench, "report", out], capture_output=True, text=True)
    sys.stdout.write(report.stdout)
    for line in errors:
        print(f"error: {line}", file=sys.stderr)
    for line in failed:
        print(f"failed: {line}", file=sys.stderr)
    print(
        f"{len(results)} shards on {args.workers} workers: {len(errors)} could not complete, "
        f"{len(failed)} failed runs; merged report of {out}",
        file=sys.stderr,
    )
    if report.returncode != 0:
        print(f"error: ctbench report: {report.stderr.strip()}", file=sys.stderr)
        return 1
    if args.same_counters_as:
        expected, got = outcomes(args.same_counters_as), outcomes(out)
        if expected != got:
            missing = sorted(set(expected) ^ set(got))
            differ = sorted(k for k in set(expected) & set(got) if expected[k] != got[k])
            print(
                f"error: the sharded sweep differs from {args.same_counters_as}: "
                f"runs only on one side {missing}, runs that differ {differ}",
                file=sys.stderr,
            )
            return 1
        print(f"same runs, statuses and counters as {args.same_counters_as} ({len(got)} runs)",
              file=sys.stderr)
    if errors:
        return 1
    if failed and not args.allow_failures:
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
