#!/usr/bin/env bash
# Set up granslepc on a Debian 12 machine: system packages (complex-scalar
# PETSc/SLEPc with MUMPS, OpenMPI, mpi4py, h5py, numpy, scipy, matplotlib, tqdm),
# a venv in .venv that sees them, and granslepc installed into it (editable).
# Idempotent: a second run checks and returns in about a second.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(python3-petsc4py-complex python3-slepc4py-complex python3-petsc4py
              python3-slepc4py python3-mpi4py python3-h5py python3-numpy python3-scipy
              python3-matplotlib python3-tqdm python3-venv python3-pip openmpi-bin)
PY=/usr/bin/python3
VENV=.venv

missing=()
for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing Debian packages: ${missing[*]}"
    if [ "$(id -u)" -eq 0 ]; then SUDO=(); else SUDO=(sudo); fi
    "${SUDO[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${SUDO[@]}" apt-get install -y -qq \
        "${missing[@]}" >/dev/null
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating $VENV (with Debian's site packages)"
    "$PY" -m venv --system-site-packages "$VENV"
fi

# pip must never replace Debian's numpy (petsc4py 3.18 is built against it).
constraints="$VENV/constraints.txt"
echo "numpy==$("$PY" -c 'import numpy; print(numpy.__version__)')" > "$constraints"

stamp="$VENV/.granslepc-installed"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] || [ scripts/setup.sh -nt "$stamp" ]; then
    echo "setup: installing granslepc and its Python tools into $VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check -c "$constraints" \
        "numba==0.68.*" "pytest>=7" "ruff" -e . 
    touch "$stamp"
fi
"$VENV/bin/python" -c "import granslepc._petsc" || {
    echo "setup: granslepc cannot load the complex PETSc build" >&2; exit 1; }
