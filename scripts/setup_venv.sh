#!/usr/bin/env bash
# Create (idempotently) the Python virtual environment used by the cross-check scripts.
#
#   scripts/setup_venv.sh            # venv at $CTBENCH_VENV, default <repo>/.venv
#   CTBENCH_VENV=/some/dir scripts/setup_venv.sh
#
# The pinned requirements are written to a stamp file inside the venv once they are all
# installed; a later run with the same requirement list only compares the stamp and exits.
# Prints the venv's python on the last line of stdout, so callers can do
#   PY=$(scripts/setup_venv.sh | tail -n1)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/.." && pwd)"
venv="${CTBENCH_VENV:-$repo/.venv}"

# Pinned versions. pyarrow, pandas and mcap read the harness's Parquet tables and MCAP
# recordings (scripts/check_outputs.py); matplotlib draws the figures; PyYAML reads the runs' resolved.yaml; dask and distributed run sweeps as shards on a cluster (scripts/sweep_cluster.py). cmeel-eigen and cmeel-urdfdom-headers ship the Eigen and urdf_model
# headers that the C++ Pinocchio benchmark (scripts/pinocchio_bench) compiles against (pin's
# own dependencies ship only the libraries and the boost/urdf_parser headers); the headers
# version 3 is the one pin 4.1.0 was built with (PINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3).
# casadi (with its IPOPT and MUMPS) is the CasADi peer of the harness's `peers` stage
# (scripts/peers/, issue 15). proxsuite (dense ProxQP) solves the whole-body QP of the
# replay's `qp` tracker (scripts/tracker_qp.py). The Crocoddyl peer gets a venv of its own (below): the
# crocoddyl 3.2.1 wheels are built against pin 4.0.0, and with pin 4.1.0 its contact dynamics
# crash (measured: a segfault in DifferentialActionModelContactFwdDynamics.calc, an ABI
# mismatch of the inlined Pinocchio data structures); it also pins example-robot-data 5.0.0.
requirements="mujoco==4.0.1
pin==4.1.0
example-robot-data==6.0.0
cmeel-eigen==3.4.1
cmeel-urdfdom-headers==3.0.0
numpy
pyarrow==26.0.1
pandas==3.1.2
mcap==1.6.0
matplotlib==3.11.2
PyYAML==6.0.3
casadi==3.8.2
dask==2026.11.0
distributed==2026.11.0
proxsuite==0.8.0
maturin==1.16.0
pytest==9.2.0"

# maturin builds the ctbench Python package (python/, PyO3, issue 22) and pytest runs its tests
# (python/tests/); the package itself is built and installed below, after the requirements.

# The ctbench Python package: built by maturin in release into the workspace's target dir, so
# that it reuses the release artifacts of robots, algorithms and harness that `cargo build
# --release` made (scripts/test.sh builds ctbench first), and installed into the venv. Cargo
# makes it a no-op when nothing changed; CTBENCH_SKIP_PACKAGE=1 skips it.
install_package() {
    [[ "${CTBENCH_SKIP_PACKAGE:-0}" == 1 ]] && return 0
    local start=$SECONDS
    (cd "$repo" && unset CARGO_TARGET_DIR && VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" \
        "$venv/bin/maturin" develop --release --quiet -m python/Cargo.toml >&2)
    "$venv/bin/python" -c "import ctbench" >&2
    echo "ctbench Python package built and installed in $((SECONDS - start)) s" >&2
}

# The Crocoddyl peer's venv (see above), beside the main one: $CTBENCH_CROCODDYL_VENV, default
# <venv>-crocoddyl.
croc_venv="${CTBENCH_CROCODDYL_VENV:-$venv-crocoddyl}"
# mim-solvers (SolverCSQP: Crocoddyl's shooting problem with hard constraints, issue 26) is
# built against the same crocoddyl 3.2.1 and pin 4.0.0; its module needs pinocchio or
# crocoddyl imported first.
croc_requirements="pin==4.0.0
crocoddyl==3.2.1
mim-solvers==0.3.0
numpy"
croc_stamp="$croc_venv/.ctbench-requirements"
if ! [[ -x "$croc_venv/bin/python" && -f "$croc_stamp" && "$(cat "$croc_stamp")" == "$croc_requirements" ]]; then
    echo "creating the crocoddyl venv at $croc_venv" >&2
    rm -rf "$croc_venv"
    "${PYTHON:-python3}" -m venv "$croc_venv"
    # shellcheck disable=SC2086
    "$croc_venv/bin/python" -m pip install --disable-pip-version-check --quiet $croc_requirements >&2
    "$croc_venv/bin/python" -c "import pinocchio, crocoddyl, mim_solvers" >&2
    printf '%s' "$croc_requirements" >"$croc_stamp"
fi

stamp="$venv/.ctbench-requirements"
wanted="$requirements"
if [[ -x "$venv/bin/python" && -f "$stamp" ]] && [[ "$(cat "$stamp")" == "$wanted" ]]; then
    echo "venv up to date: $venv" >&2
    install_package
    echo "$venv/bin/python"
    exit 0
fi

python="${PYTHON:-python3}"
if [[ ! -x "$venv/bin/python" ]]; then
    echo "creating venv at $venv" >&2
    if ! "$python" -m venv "$venv"; then
        echo "error: '$python -m venv' failed; on Debian/Ubuntu install python3-venv" \
             "(apt-get install python3-venv), or set PYTHON to another python3" >&2
        rm -rf "$venv"
        exit 1
    fi
fi
rm -f "$stamp"
reqfile="$(mktemp)"
trap 'rm -f "$reqfile"' EXIT
printf '%s\n' "$requirements" >"$reqfile"
"$venv/bin/python" -m pip install --disable-pip-version-check --quiet --upgrade pip >&2
"$venv/bin/python" -m pip install --disable-pip-version-check --quiet -r "$reqfile" >&2
# Smoke test before writing the stamp.
# (example-robot-data 6 is data only: it has no Python module, so look for its files.)
"$venv/bin/python" - >&2 <<'EOF'
import os, sysconfig
import mujoco, numpy, pinocchio, pyarrow, pandas, mcap, matplotlib, yaml, casadi, dask.distributed, proxsuite
erd = os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix", "share", "example-robot-data")
assert os.path.isdir(os.path.join(erd, "robots")), f"example-robot-data not found at {erd}"
EOF
printf '%s' "$wanted" >"$stamp"
install_package
echo "venv ready: $venv" >&2
echo "$venv/bin/python"
