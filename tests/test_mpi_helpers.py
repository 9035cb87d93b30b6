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


# -- collective: an error on one rank raised on every rank -----------------------------
def _destroyed(vec) -> bool:
    return vec.handle == 0


def test_collective_raises_the_failing_rank_error_on_every_rank(comm):
    @_mpi.collective("work", lambda comm: comm)
    def work(comm):
        if comm.rank == comm.size - 1:
            raise ValueError(f"rank {comm.rank} cannot")
        return comm.rank  # the other ranks end the call normally

    with pytest.raises(ValueError, match=f"rank {comm.size - 1} cannot"):
        work(comm)
    assert comm.allreduce(1) == comm.size  # nobody waits in a half-done collective call

    @_mpi.collective("fine", lambda comm: comm)
    def fine(comm):
        return comm.rank

    assert fine(comm) == comm.rank


def test_collective_frees_released_objects_after_the_agreement(comm):
    from granslepc._petsc import PETSc

    vecs = []

    @_mpi.collective("work", lambda comm: comm)
    def work(comm):
        v = PETSc.Vec().createMPI(4 * comm.size, comm=PETSc.Comm(comm))
        vecs.append(v)
        try:
            raise RuntimeError(f"rank {comm.rank} failed")  # on every rank, same point
        finally:
            _mpi.release(v.destroy)
            # one rank: freed now; several: deferred to the end of the collective call
            assert _destroyed(v) == (comm.size == 1)

    with pytest.raises(RuntimeError, match="rank 0 failed"):  # the lowest failing rank's
        work(comm)
    assert _destroyed(vecs[0])


def test_nested_collective_calls_agree_once(comm):
    inner_calls = []

    @_mpi.collective("inner", lambda comm: comm)
    def inner(comm):
        inner_calls.append(_mpi._calls.depth)
        if comm.rank == 0:
            raise KeyError("inner on rank 0")

    @_mpi.collective("outer", lambda comm: comm)
    def outer(comm):
        inner(comm)

    with pytest.raises(KeyError, match="inner on rank 0"):
        outer(comm)
    assert inner_calls == [2]  # nested: it ran inside the outer call, which agreed
    assert _mpi._calls.depth == 0
