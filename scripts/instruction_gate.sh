#!/usr/bin/env bash
# The instruction-count regression gate: runs the gungraun benches of the hot kernels
# (robots/benches/instructions.rs, algorithms/benches/instructions.rs) under valgrind's
# callgrind and compares each kernel's instruction count with the committed baseline
# results/baselines/instructions.json (scripts/instruction_gate.py).
#
#   bash scripts/instruction_gate.sh                    # the gate: exit 1 on a regression
#   bash scripts/instruction_gate.sh --update-baseline  # accept the counts of this build
#   bash scripts/instruction_gate.sh --self-test        # the gate, then a 5 % slowdown injected
#                                                       # into one kernel must be caught
#   bash scripts/instruction_gate.sh --threshold 2      # percent (default 2)
#
# Fails (exit 1, one line per kernel) when a kernel's count grows by more than 2 % or a
# baseline kernel is missing; reports improvements beyond 2 % without failing. A baseline
# recorded with another rustc, valgrind, glibc or CPU feature set is not comparable: one line
# says so and nothing fails. Each run writes its counts to target/instructions/current.json.
# Installs valgrind (apt) and the gungraun-runner matching the gungraun library (cargo install,
# into target/gungraun) when they are missing. Commit a rewritten baseline with the change that
# explains it; see docs/src/regression.md, "The instruction-count gate".
set -euo pipefail
cd "$(dirname "$0")/.."

update=()
self_test=0
threshold=2
while [[ $# -gt 0 ]]; do
  case "$1" in
    --update-baseline) update=(--update-baseline) ;;
    --self-test) self_test=1 ;;
    --threshold) threshold="${2:?--threshold needs a value}"; shift ;;
    -h | --help) sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "instruction_gate.sh: unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done

if ! command -v valgrind >/dev/null 2>&1; then
  apt-get update -qq && apt-get install -y -qq valgrind
fi
version="$(grep -A1 'name = "gungraun"' Cargo.lock | sed -n 's/^version = "\(.*\)"/\1/p')"
runner="target/gungraun/bin/gungraun-runner"
if [[ ! -x "$runner" ]] || [[ "$("$runner" --version 2>/dev/null | awk '{print $2}')" != "$version" ]]; then
  # Unoptimised: it only drives valgrind and reads its output files, and it builds in half the
  # time (146 against 300 CPU seconds here).
  CARGO_PROFILE_RELEASE_OPT_LEVEL=0 CARGO_PROFILE_RELEASE_DEBUG=false \
    cargo install --quiet --locked --version "$version" --root target/gungraun gungraun-runner
fi
export GUNGRAUN_RUNNER="$PWD/$runner"

gate=scripts/instruction_gate.py
out=target/instructions
baseline=results/baselines/instructions.json
mkdir -p "$out"
# --output-format=json: one summary per benchmark and line on stdout. --workspace runs both
# crates' `instructions` benches with the features of the test command's build, whose artifacts
# it reuses (`-p robots` resolved other features of num-traits, libc, ... and rebuilt the graph).
bench() { # output file, gungraun arguments...
  local file="$1"
  shift
  cargo bench --quiet --workspace --bench instructions -- --output-format=json "$@" >"$file"
}
bench "$out/kernels.jsonl"
python3 "$gate" collect "$out/kernels.jsonl" --out "$out/current.json"
python3 "$gate" compare --baseline "$baseline" --current "$out/current.json" \
  --threshold "$threshold" "${update[@]}"

if [[ $self_test == 1 ]]; then
  # One kernel slowed by 5 % (extra black_box work in its measured call, sized from this
  # run's count) must be flagged, alone, against this run's own counts.
  kernel=rnea/valkyrie
  iterations="$(python3 "$gate" inject-iterations --current "$out/current.json" --kernel "$kernel" --percent 5)"
  echo "== injection test: $kernel slowed by 5 % ($iterations black_box iterations)"
  CTBENCH_GATE_INJECT="$iterations" bench "$out/injected.jsonl" '*::rnea::valkyrie'
  python3 "$gate" check-injection --current "$out/current.json" --injected "$out/injected.jsonl" \
    --kernel "$kernel" --threshold "$threshold"
fi
