#!/usr/bin/env bash
# The ctbench Python package (python/, issue 22) in the project venv, and the CI-sized MPC
# scenario in MuJoCo:
#   bash scripts/test_python.sh VENV_PYTHON CTBENCH_BINARY
# 1. `import ctbench` and its version; the pytest tests of python/tests/ (the bindings against
#    the CLI, errors, warm start, the GIL);
# 2. scripts/mpc_mujoco.py --check on the CI Draco segment under a push of 40 N for 0.1 s on the
#    body (1.5 s simulated): the QP tracker alone falls (at 1.25 s), the MPC (re-solving a
#    16-knot segment every 50 ms from the measured state, through the QP tracker) does not.
set -euo pipefail
cd "$(dirname "$0")/.."
python="$1"
ctbench="$2"
"$python" -c "import ctbench; print('ctbench', ctbench.__version__)"
CTBENCH_BIN="$ctbench" "$python" -m pytest python/tests -q -p no:cacheprovider
"$python" scripts/mpc_mujoco.py experiments/ci/draco_segment.yaml --ctbench "$ctbench" \
  --scenarios push --controllers qp,mpc --push-force 40 --duration 1.5 --check
