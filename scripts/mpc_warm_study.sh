#!/usr/bin/env bash
# The warm-start study of the MPC (issue 22): per horizon (knots of 25 ms) and start (cold: the
# NLP's own guess and barrier 0.1; shift: the previous solution advanced by the tick, with the
# restart barrier mu0 and bound push), the iterations and solve time per tick of
# scripts/mpc_mujoco.py on the CI Draco segment, nominal and under the 40 N push, 3 s simulated
# at 20 Hz. A benchmark, not a test: it prints a table (and the CPU) and asserts nothing.
#   bash scripts/mpc_warm_study.sh VENV_PYTHON CTBENCH_BINARY [OUT.json]
set -euo pipefail
cd "$(dirname "$0")/.."
python="$1"
ctbench="$2"
out="${3:-$(mktemp)}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
i=0
for horizon in 10 16 24; do
  for start in "cold" "shift 0.1 0.01" "shift 1e-2 1e-4" "shift 1e-4 1e-6" "shift 1e-6 1e-8"; do
    read -r warm barrier push <<<"$start"
    "$python" scripts/mpc_mujoco.py experiments/ci/draco_segment.yaml --ctbench "$ctbench" \
      --scenarios nominal,push --controllers mpc --duration 3.0 --horizon "$horizon" \
      --warm "$warm" --barrier "${barrier:-0.1}" --bound-push "${push:-0.01}" \
      --json "$tmp/$i.json" >/dev/null
    i=$((i + 1))
  done
done
"$python" - "$tmp" "$out" <<'PY'
import glob, json, os, sys
rows = []
for path in sorted(glob.glob(os.path.join(sys.argv[1], "*.json")), key=lambda p: int(os.path.basename(p)[:-5])):
    d = json.load(open(path))
    for r in d["rows"]:
        rows.append(dict(horizon=d["horizon"], warm=d["warm"], barrier=d["barrier"] if d["warm"] == "shift" else 0.1,
                         scenario=r["scenario"], fell=r["fell"], failures=r["mpc_failures"], ticks=r["ticks"],
                         iterations=r["iterations"], solve_s=r["solve_s"], misses=r["deadline_misses"], cpu=d["cpu"]))
json.dump(rows, open(sys.argv[2], "w"), indent=1)
print(f"{'H':>3} {'start':12} {'scenario':8} {'iters med/p99':>14} {'solve ms med/p99/max':>22} {'unconv':>7} {'misses':>7} fell")
for r in rows:
    start = "cold" if r["warm"] == "cold" else f"mu0 {r['barrier']:g}"
    it, s = r["iterations"], r["solve_s"]
    print(f"{r['horizon']:3d} {start:12} {r['scenario']:8} {it['median']:6.1f}/{it['p99']:6.1f} "
          f"{s['median'] * 1e3:7.1f}/{s['p99'] * 1e3:6.1f}/{s['max'] * 1e3:6.1f} {r['failures']:7d} "
          f"{r['misses']:4d}/{r['ticks']:<3d} {r['fell']}")
print(f"(tick 50 ms, dt 0.025; {rows[0]['cpu']})")
PY
