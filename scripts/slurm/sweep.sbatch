#!/usr/bin/env bash
# A ctbench sweep as a Slurm job array: task I of N runs `ctbench run FILE --shard I/N` into one
# shared output directory (shards lock it shared, each its own shard exclusively: see
# harness/src/lock.rs), then one dependent job merges the shards with `ctbench report`.
#
#   sbatch --array=1-8 scripts/slurm/sweep.sbatch experiments/draco_table1.yaml results/cluster
#   # after the array: ctbench report results/cluster > results/cluster/report.md
#   # or let Slurm run it:
#   jid=$(sbatch --parsable --array=1-8 scripts/slurm/sweep.sbatch FILE OUT)
#   sbatch --dependency=afterany:$jid --wrap "target/release/ctbench report OUT > OUT/report.md"
#
# Build first on a login node (`cargo build --release -p harness --bin ctbench`); OUT must be
# on a file system every node sees. A task that ends with failed runs exits 3 (Slurm marks it
# FAILED; its records are written): add --allow-failures to CTBENCH_ARGS for sweeps that expect
# some. A task killed by the time limit (SIGTERM) writes its finished runs and exits 143; submit
# the array again with CTBENCH_ARGS=--resume to run the rest.
#
# N must not exceed the number of runs (an empty shard is a usage error, exit 2).
#
# Environment: SLURM_ARRAY_TASK_ID (1-based, from --array=1-N) and SLURM_ARRAY_TASK_COUNT (N),
# set by Slurm; CTBENCH (the binary, default target/release/ctbench); CTBENCH_ARGS (extra
# options of `ctbench run`, e.g. "--resume --allow-failures").
#SBATCH --job-name=ctbench-sweep
#SBATCH --cpus-per-task=1
#SBATCH --time=02:00:00
#SBATCH --output=ctbench-%A_%a.out
set -euo pipefail

file="${1:?usage: sbatch --array=1-N scripts/slurm/sweep.sbatch FILE OUT}"
out="${2:?usage: sbatch --array=1-N scripts/slurm/sweep.sbatch FILE OUT}"
task="${SLURM_ARRAY_TASK_ID:?not in a Slurm job array (sbatch --array=1-N)}"
count="${SLURM_ARRAY_TASK_COUNT:?not in a Slurm job array (sbatch --array=1-N)}"
ctbench="${CTBENCH:-target/release/ctbench}"

# Memory is measured only with one run at a time: one job per task, one run per job.
# shellcheck disable=SC2086 # CTBENCH_ARGS is a list of options
exec "$ctbench" run "$file" --out "$out" --shard "$task/$count" --no-progress ${CTBENCH_ARGS:-}
