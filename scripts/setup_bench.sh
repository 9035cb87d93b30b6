#!/usr/bin/env bash
# Benchmark-only tools, never runtime dependencies of granslepc (run by `make bench`):
# LAMMPS from PyPI (GRANULAR package, for benchmarks/bench_effmass.py's DEM throughput
# comparison) in a venv of its own. Its wheel links MPICH, which must not meet Debian's
# Open MPI (mpi4py) in one process, so the venv does not see the system site packages
# and the benchmark runs LAMMPS as a separate program. Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=.venv-lammps
if [ ! -x "$VENV/bin/lmp" ]; then
    echo "setup_bench: installing LAMMPS into $VENV"
    /usr/bin/python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q --disable-pip-version-check "lammps[mpi]==2025.7.22.4.0"
fi
