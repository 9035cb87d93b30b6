"""Test configuration shared by the whole suite.

- Under CI (``CI=true``) or with ``GRANSLEPC_NO_SKIP=1`` a skipped test is a
  failure: nothing may be skipped for a missing dependency.
- The suite runs serially and under ``mpiexec -n 2``; in a parallel run only
  tests marked ``mpi`` are collected, and every test ends with a barrier so a
  rank that fails cannot leave the other waiting in the next test.
- Factories of cases with known answers live in :mod:`granslepc.testing`
  (shared with the benchmarks); ``shipped`` is its :class:`Shipped`, one per
  session.
"""

import os

import pytest
from mpi4py import MPI

NO_SKIP = os.environ.get("CI", "").lower() in ("1", "true", "yes") or \
    os.environ.get("GRANSLEPC_NO_SKIP", "") not in ("", "0")


def pytest_collection_modifyitems(config, items):
    if MPI.COMM_WORLD.size > 1:
        deselected = [it for it in items if it.get_closest_marker("mpi") is None]
        items[:] = [it for it in items if it.get_closest_marker("mpi") is not None]
        config.hook.pytest_deselected(items=deselected)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if NO_SKIP and rep.skipped and not hasattr(rep, "wasxfail"):
        rep.outcome = "failed"
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else rep.longrepr
        rep.longrepr = f"skipped under CI, which allows no skips: {reason}"


@pytest.fixture(autouse=True)
def _mpi_barrier():
    yield
    MPI.COMM_WORLD.Barrier()


@pytest.fixture(scope="session")
def shipped():
    """The shipped packings, models, problems and undamped references, built once a session."""
    from granslepc.testing import Shipped
    return Shipped()


@pytest.fixture
def comm():
    """The world communicator (one rank in a serial run)."""
    return MPI.COMM_WORLD
