# The two commands of the README:
#   make main   -- set up (if needed) and run the main job on the shipped default packing
#   make test   -- set up (if needed) and run the test suite, serially and under mpiexec -n 2,
#                  and the benchmarks' smoke run
.PHONY: setup main test test-fast test-serial test-mpi lint bench

VENV := .venv
PYTEST := $(VENV)/bin/python -m pytest -p no:cacheprovider --color=no
# OpenMPI refuses to start as root unless told; only the test runner says so
# (CI runs as root). Users running as themselves need none of this.
MPIEXEC := OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 mpiexec -n 2

setup:
	@bash scripts/setup.sh

main: setup
	$(VENV)/bin/granslepc paper

test: setup
	$(VENV)/bin/ruff check granslepc tests drivers benchmarks
	$(PYTEST) -q tests
	$(MPIEXEC) $(PYTEST) -q -m mpi tests
	$(VENV)/bin/python -m benchmarks --quick

# The fast lane while working: the serial suite without the tests marked slow
# (DEM runs, N = 400 dense solves and windows, the README example). CI runs `make test`.
test-fast: setup
	$(PYTEST) -q -m "not slow" tests

lint: setup
	$(VENV)/bin/ruff check granslepc tests drivers benchmarks

# The benchmark suite (about an hour on 2 quiet cores): benchmarks/results/report.md.
# `make test` runs its smoke run, `python -m benchmarks --quick`, into the git-ignored
# benchmarks/results/quick/.
bench: setup
	@bash scripts/setup_bench.sh
	$(VENV)/bin/python -m benchmarks
