#!/usr/bin/env bash
# The project's test command (CI runs exactly this, through .ci/run):
#   1. the Rust tests of every crate;
#   2. the Python venv (scripts/setup_venv.sh), then the cross-check of the dynamics against
#      Pinocchio and MuJoCo, and the MuJoCo replay tests (scripts/test_replay.py);
#   3. the CI suite (experiments/ci/), its Parquet and MCAP outputs read back with pyarrow and
#      mcap, and its comparison with the committed baselines (ctbench bench); the benchmark
#      history and its HTML report, opened in headless Chromium (scripts/browser/);
#   4. IPOPT (scripts/install_ipopt.sh) and the tests of the `ipopt` feature.
set -euo pipefail
cd "$(dirname "$0")/.."

# `block NAME` starts a timed block: each block's wall time is printed when the next one starts,
# and all of them again at the end (or at the failure).
block_names=()
block_seconds=()
block_start=$SECONDS
block() {
  if ((${#block_names[@]})); then
    block_seconds+=($((SECONDS - block_start)))
    printf '   (%d s)\n' "${block_seconds[-1]}"
  fi
  block_names+=("$1")
  block_start=$SECONDS
  echo "== $1"
}
block_summary() { # exit status
  local status=$1
  block_seconds+=($((SECONDS - block_start)))
  echo "== time per block (s)"
  for i in "${!block_names[@]}"; do
    printf '%6d  %s\n' "${block_seconds[$i]}" "${block_names[$i]}"
  done
  printf '%6d  total (exit %d)\n' "$SECONDS" "$status"
}
trap 'block_summary $?' EXIT

block "build sharing: the test command reuses the main job's units"
python3 scripts/check_build_sharing.py

block "cargo test (release)"
cargo test --workspace --release
# The checks below drive the release binary; cargo test alone may not build it.
cargo build --release -p harness --bin ctbench
ctbench=target/release/ctbench

block "python venv"
python="$(bash scripts/setup_venv.sh | tail -n1)"
site="$("$python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
export EXAMPLE_ROBOT_DATA_DIR="$site/cmeel.prefix/share/example-robot-data"

block "cross-check of the dynamics against Pinocchio and MuJoCo"
"$python" scripts/cross_check_dynamics.py --ctbench "$ctbench"

block "MuJoCo replay with contact (ctbench verify)"
"$python" scripts/test_replay.py --ctbench "$ctbench"

block "CI suite: outputs read back with pyarrow and mcap"
out="$(mktemp -d)"
cluster="$(mktemp -d)"
trap 'status=$?; rm -rf "$out" "$cluster"; block_summary $status' EXIT
for f in experiments/ci/*.yaml; do
  # --allow-failures: draco_fig6 ends one configuration as memory_budget by design.
  "$ctbench" run "$f" --out "$out" --no-progress --allow-failures >/dev/null
done
"$ctbench" validate experiments/*.yaml experiments/ci/*.yaml
# The same suite as shards on a two-worker local Dask cluster: the merged records must hold
# the unsharded runs' statuses and counters.
"$python" scripts/sweep_cluster.py experiments/ci/*.yaml --workers 2 --out "$cluster" \
  --ctbench "$ctbench" --allow-failures --same-counters-as "$out" >/dev/null
# The recorded segments checked with Pinocchio, independently of the Rust code (issue 12), and
# their yardstick recomputed from trajectory.parquet against the nlp stage's (issue 26).
"$python" scripts/check_trajectory_pinocchio.py --ctbench "$ctbench" "$out"/valkyrie_segment_ci/runs/*/ "$out"/valkyrie_reach_ci/runs/*/ "$out"/draco_segment_ci/runs/*/ \
  "$out"/draco_staged_ci/runs/*/ "$out"/peers_ci/runs/*/
"$python" scripts/test_check_trajectory.py --ctbench "$ctbench" "$out"/valkyrie_segment_ci/runs/*/ "$out"/draco_segment_ci/runs/*/
# The replay gates (issue 21): the CI Draco segment, the CI staged Draco plan and the CI
# Valkyrie reach, in MuJoCo, nominal and at +-10 % mass and friction; `verify` exits 3 when a
# plan falls, slips or misses its output (replay_mujoco.py's goals). The QP tracker is judged
# on every variant; the joint PD too, on the segment and the reach, nominal and under the
# friction errors (on the 3.6 s staged plan it diverges: see replay_mujoco.py). The verify
# stages, figures and replay.mcap are checked below.
"$ctbench" verify "$out"/draco_segment_ci/runs/*/ "$out"/valkyrie_reach_ci/runs/*/ --python "$python" \
  -- --judge qp,tracking >/dev/null
"$ctbench" verify "$out"/draco_staged_ci/runs/*/ --python "$python" >/dev/null
"$python" scripts/check_outputs.py "$out"
"$python" scripts/test_check_outputs.py
# The Crocoddyl peers' contacts and obstacles against ctbench's cones and rows (its own venv,
# as scripts/setup_venv.sh makes it beside the main one).
croc_venv="${CTBENCH_CROCODDYL_VENV:-${python%/bin/python}-crocoddyl}"
"${CTBENCH_CROCODDYL_PYTHON:-$croc_venv/bin/python}" scripts/peers/test_crocoddyl_contacts.py
"$python" scripts/plot_stage_times.py "$out" --output "$out/stage_times.png"
"$python" scripts/plot_fig4.py "$out"/srs_draco_ci/runs/*/ --output "$out/fig4.png"
"$python" scripts/plot_fig5a.py "$out"/pomdp_draco_ci/runs/*/ --output "$out/fig5a.png"
"$python" scripts/plot_fig5a.py "$out"/valkyrie_reach_ci/runs/*/ --output "$out/fig5a_valkyrie.png"
"$python" scripts/plot_segment.py "$out"/draco_segment_ci/runs/*/ --output "$out/fig5cd.png"

block "Python package (ctbench) and MPC in MuJoCo"
bash scripts/test_python.sh "$python" "$ctbench"

block "instruction-count gate (results/baselines/instructions.json)"
# Instruction counts under callgrind do not depend on the load: a kernel whose count grows by
# more than 2 % fails. --self-test then slows one kernel by 5 % and checks that it alone is
# flagged. (A baseline from another toolchain or machine is reported, not failed.)
python3 scripts/test_instruction_gate.py
bash scripts/instruction_gate.sh --self-test

block "regression check against results/baselines"
# Counters must match exactly; timings are calibrated ratios, with a generous threshold on a
# shared machine. Every figure, with the gate's instruction counts, goes into a history.
"$ctbench" bench --time-threshold 3 --record "$out/history" \
  --instructions target/instructions/current.json

block "benchmark history and the HTML report in headless Chromium"
bash scripts/browser/test_report.sh "$ctbench" "$python" "$out" "$out/history"

block "the book (docs/): mdbook build and its internal links"
bash scripts/test_book.sh

block "IPOPT backend (feature ipopt)"
bash scripts/install_ipopt.sh
# --workspace: features resolved as in the test build above, so only `algorithms` recompiles
# (with `-p algorithms`, typenum, crossbeam, either, ... and all that depends on them did).
cargo test --workspace --release --features algorithms/ipopt \
  --test nlp_hock_schittkowski --test trajopt_ipopt
