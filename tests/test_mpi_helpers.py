"""granslepc._mpi: root work, errors on every rank, argument agreement (serial and 2 ranks)."""

import numpy as np
import pytest
from mpi4py import MPI

from granslepc import _mpi
from granslepc.errors import InputError

pytestmark = pytest.mark.mpi


def test_on_root_result_and_error_everywhere(comm):
    assert _mpi.on_root(comm, lambda: comm.rank * 10 + 7) == 7  # rank 0's value everywhere

    def fail():
        raise KeyError("only rank 0 ran this")

    with pytest.raises(KeyError, match="only rank 0"):
        _mpi.on_root(comm, fail)


def test_on_every_rank_raises_first_failing_rank_error_on_all(comm):
    assert _mpi.on_every_rank(comm, lambda: comm.rank) == comm.rank

    def fail_on_last():
        if comm.rank == comm.size - 1:
            raise ValueError(f"rank {comm.rank} failed")
        return 1

    with pytest.raises(ValueError, match=f"rank {comm.size - 1} failed"):
        _mpi.on_every_rank(comm, fail_on_last)


def test_unpicklable_error_arrives_as_remote_error(comm):
    class Local(Exception):  # defined in a function: cannot be pickled
        pass

    def fail():
        raise Local("not picklable")

    expected = Local if comm.size == 1 else (Local, _mpi.RemoteError)
    with pytest.raises(expected, match="not picklable"):
        _mpi.on_root(comm, fail)


def test_check_agree_names_the_differing_argument(comm):
    _mpi.check_agree(comm, "t", nev=5, window=(1.0, 2.0), arr=np.arange(3.0))
    if comm.size == 1:
        return
    with pytest.raises(InputError, match=r"nev = 5 on rank 0 but 6 on rank 1"):
        _mpi.check_agree(comm, "t", nev=5 + comm.rank, method="dense")


def test_fingerprint_distinguishes_types_and_values():
    assert _mpi.fingerprint(1.0) == _mpi.fingerprint(np.float64(1.0))
    assert _mpi.fingerprint(1.0) != _mpi.fingerprint(1.0 + 2e-16)
    assert _mpi.fingerprint("1") != _mpi.fingerprint(1)
    assert _mpi.fingerprint(np.zeros(3)) != _mpi.fingerprint(np.zeros(4))


def test_comm_conversion_and_split(comm):
    from granslepc._petsc import PETSc

    assert _mpi.mpi_comm(None) is MPI.COMM_WORLD
    pc = _mpi.petsc_comm(comm)
    assert isinstance(pc, PETSc.Comm) and pc.size == comm.size
    assert _mpi.mpi_comm(pc).size == comm.size
    with pytest.raises(InputError, match="comm must be"):
        _mpi.mpi_comm("world")
    sub, color = _mpi.split(comm, comm.size)
    assert sub.size == 1 and color == comm.rank
    sub.Free()
    with pytest.raises(InputError, match="groups"):
        _mpi.split(comm, comm.size + 1)
