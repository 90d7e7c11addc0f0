#!/usr/bin/env bash
# The ctbench Python package (python/, issue 22) in the project venv:
#   bash scripts/test_python.sh VENV_PYTHON CTBENCH_BINARY
# 1. `import ctbench` and its version; the pytest tests of python/tests/ (the bindings against
#    the CLI, errors, warm start, the GIL).
set -euo pipefail
cd "$(dirname "$0")/.."
python="$1"
ctbench="$2"
"$python" -c "import ctbench; print('ctbench', ctbench.__version__)"
CTBENCH_BIN="$ctbench" "$python" -m pytest python/tests -q -p no:cacheprovider
