"""MPI helpers used everywhere: communicators, root work, errors on every rank, agreement.

Every collective function in granslepc takes a ``comm``; these helpers make
the common patterns one call each, so that no rank is ever left waiting in a
collective call because another rank raised:

- :func:`mpi_comm` / :func:`petsc_comm`: accept None (``COMM_WORLD``), an
  mpi4py or a PETSc communicator and return the kind asked for;
- :func:`on_root`: rank 0 does the work (file parsing, dense algebra) and
  broadcasts its result, or its error, which every rank then raises;
- :func:`on_every_rank`: every rank does its share; if any rank raised, the
  first failing rank's error is raised on all;
- :func:`check_agree`: arguments that must be equal on every rank (nev,
  method, a window...) are compared by a fingerprint (two integer
  allreduces), and a mismatch raises :class:`~granslepc.errors.InputError`
  naming the arguments on every rank;
- :func:`split`: sub-communicators for work split across groups of ranks;
- :func:`collective`: the public collective functions (``solve_modes``,
  ``trace_modes``, ``effective_mass``, ...) end with an agreement on whether
  any rank raised, so that an error on one rank is raised on every rank. A
  rank cannot be made to raise while it waits inside a PETSc/SLEPc
  collective call (it is blocked in C): when the other ranks have not come
  to the agreement within :data:`ERROR_GRACE_SECONDS` of the error, the
  failing rank prints its error and ends the job with ``MPI_Abort`` instead
  of leaving them waiting for ever.

mpi4py only: no PETSc import here unless :func:`petsc_comm` is called.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import sys
import threading
import time
import traceback

import numpy as np
from mpi4py import MPI

from .errors import GranslepcError, InputError

__all__ = ["mpi_comm", "petsc_comm", "on_root", "on_every_rank", "check_agree", "split",
           "fingerprint", "RemoteError", "collective", "release", "ERROR_GRACE_SECONDS"]

#: Seconds a rank that raised waits for the others to reach the end of the collective call
#: before it ends the job (environment variable ``GRANSLEPC_ERROR_GRACE`` overrides it).
ERROR_GRACE_SECONDS = 10.0


class RemoteError(GranslepcError, RuntimeError):
    """An error raised on another rank whose exception object could not be sent."""


def mpi_comm(comm=None) -> MPI.Comm:
    """The mpi4py communicator of ``comm`` (None: ``MPI.COMM_WORLD``; PETSc.Comm accepted)."""
    if comm is None:
        return MPI.COMM_WORLD
    if isinstance(comm, MPI.Comm):
        return comm
    if hasattr(comm, "tompi4py"):
        return comm.tompi4py()
    raise InputError(f"comm must be an mpi4py or PETSc communicator, got {type(comm).__name__}")


def petsc_comm(comm=None):
    """The PETSc communicator of ``comm`` (None: ``PETSc.COMM_WORLD``; mpi4py accepted)."""
    from ._petsc import PETSc

    if comm is None:
        return PETSc.COMM_WORLD
    if isinstance(comm, PETSc.Comm):
        return comm
    if isinstance(comm, MPI.Comm):
        return PETSc.Comm(comm)
    raise InputError(f"comm must be an mpi4py or PETSc communicator, got {type(comm).__name__}")


def _sendable(exc: BaseException) -> BaseException:
    """``exc`` if it survives pickling, else a RemoteError with its type and message."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RemoteError(f"{type(exc).__name__}: {exc}")


def on_root(comm, work):
    """Run ``work()`` on rank 0 and broadcast its result, or its error, to every rank.

    Any exception of rank 0 (not only granslepc's) is broadcast and raised on
    every rank, so no rank is left waiting in the broadcast. Serial (one rank,
    or ``comm`` None with one process): just ``work()``. Collective on comm.
    """
    mpi = mpi_comm(comm)
    if mpi.size == 1:
        return work()
    result = error = None
    if mpi.rank == 0:
        try:
            result = work()
        except Exception as exc:  # every rank must learn of it, or the others hang
            error = _sendable(exc)
    result, error = mpi.bcast((result, error), root=0)
    if error is not None:
        raise error
    return result


def on_every_rank(comm, work):
    """``work()`` on every rank; if it raised anywhere, raise the first rank's error on all.

    For the per-rank part of a collective operation (each rank assembles or
    solves its own share): an error on one rank must not leave the others
    waiting in the next collective call. Collective on comm.
    """
    mpi = mpi_comm(comm)
    try:
        result, error = work(), None
    except Exception as exc:
        result, error = None, exc
    if mpi.size == 1:
        if error is not None:
            raise error
        return result
    flags = mpi.allgather(error is not None)
    if any(flags):
        first = flags.index(True)
        sent = mpi.bcast(_sendable(error) if mpi.rank == first else None, root=first)
        if error is not None and mpi.rank == first:
            raise error
        raise sent
    return result


def _canonical(value) -> bytes:
    """A byte string equal for equal values (numbers, strings, tuples, arrays, None)."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        return b"nd" + str(a.dtype).encode() + repr(a.shape).encode() + a.tobytes()
    if isinstance(value, (list, tuple)):
        return b"(" + b",".join(_canonical(v) for v in value) + b")"
    if isinstance(value, dict):
        return b"{" + b",".join(_canonical(k) + b":" + _canonical(v)
                                for k, v in sorted(value.items(), key=lambda kv: repr(kv[0])))\
            + b"}"
    if isinstance(value, (float, np.floating)):
        return b"f" + np.float64(value).tobytes()
    if isinstance(value, (complex, np.complexfloating)):
        return b"c" + np.complex128(value).tobytes()
    return type(value).__name__.encode() + b":" + repr(value).encode()


def fingerprint(value) -> int:
    """A 63-bit integer that is equal for equal values (see :func:`check_agree`)."""
    digest = hashlib.blake2b(_canonical(value), digest_size=8).digest()
    return int.from_bytes(digest, "little") >> 1


def check_agree(comm, what: str = "arguments", **values):
    """Raise InputError on every rank if any of ``values`` differs between ranks.

    ``check_agree(comm, "solve_modes", nev=nev, method=method)``: two integer
    allreduces (min and max of each fingerprint). The message names the
    arguments that differ and rank 0's and another rank's value of each.
    Collective on comm; free on one rank.
    """
    mpi = mpi_comm(comm)
    if mpi.size == 1 or not values:
        return
    names = sorted(values)
    fp = np.array([fingerprint(values[k]) for k in names], dtype=np.int64)
    lo, hi = np.empty_like(fp), np.empty_like(fp)
    mpi.Allreduce(fp, lo, op=MPI.MIN)
    mpi.Allreduce(fp, hi, op=MPI.MAX)
    differ = [k for k, a, b in zip(names, lo, hi, strict=True) if a != b]
    if differ:
        shown = mpi.allgather({k: repr(values[k])[:80] for k in differ})
        parts = []
        for k in differ:
            seen = [s[k] for s in shown]
            other = next((r for r, s in enumerate(seen) if s != seen[0]), 1)
            parts.append(f"{k} = {seen[0]} on rank 0 but {seen[other]} on rank {other}")
        raise InputError(f"{what}: arguments that must be equal on every rank differ: "
                         + "; ".join(parts))


def split(comm, groups: int):
    """Split ``comm`` into ``groups`` contiguous sub-communicators (mpi4py).

    Returns ``(sub, color)``: this rank's sub-communicator and its group index.
    ``groups`` must be between 1 and comm.size. Collective on comm.
    """
    mpi = mpi_comm(comm)
    if isinstance(groups, bool) or int(groups) != groups or not 1 <= groups <= mpi.size:
        raise InputError(f"groups must be an integer in [1, {mpi.size}] (the number of "
                         f"ranks), got {groups!r}")
    color = mpi.rank * int(groups) // mpi.size
    return mpi.Split(color, mpi.rank), color


def _grace() -> float:
    """The error grace in seconds: ``GRANSLEPC_ERROR_GRACE`` if set and positive, else default."""
    text = os.environ.get("GRANSLEPC_ERROR_GRACE", "")
    try:
        value = float(text)
    except ValueError:
        return ERROR_GRACE_SECONDS
    return value if value > 0 else ERROR_GRACE_SECONDS


_calls = threading.local()  # this thread's outermost collective call and the nesting depth

# PETSc objects whose collective destruction the ranks could not agree on after an error
# (see release): kept referenced, because freeing them at a garbage collection on one rank
# would block it in a collective call (MUMPS' finalization) the others never make.
_UNFREED: list = []


def release(*destroy, error=None):
    """Call each ``destroy()`` now, or after the ranks agreed on an error (see collective).

    For ``finally:`` blocks and ``__exit__`` methods that free PETSc/SLEPc objects:
    freeing them is collective (MUMPS finalizes its factorization on every rank
    of the communicator), so a rank that unwinds an error of its own must not
    free them while the other ranks are still in the body. Inside a
    multi-rank :func:`collective` call, with an exception propagating
    (``error``, default ``sys.exc_info()``), the calls are made at the end of
    the outermost collective call, once every rank has come there; otherwise
    now. Collective like the objects' destruction.
    """
    agreement = getattr(_calls, "outermost", None)
    if error is None:
        error = sys.exc_info()[1]
    if agreement is not None and agreement.errcomm is not None and error is not None:
        agreement.deferred.extend(destroy)
        return
    for call in destroy:
        call()


class _Agreement:
    """The end of one collective call: did any rank raise? (see :func:`collective`)."""

    def __init__(self, comm, what: str):
        self.mpi, self.what = comm, what
        self.errcomm = None
        self.deferred = []

    def __enter__(self):
        depth = getattr(_calls, "depth", 0)
        if depth == 0:
            if self.mpi.size > 1:
                # a communicator of its own, so that the agreement never matches another
                # collective call of a rank that is still working (collective: at entry)
                self.errcomm = self.mpi.Dup()
            _calls.outermost = self
        _calls.depth = depth + 1
        return self

    def __exit__(self, kind, exc, tb):
        _calls.depth -= 1
        if _calls.depth == 0:
            _calls.outermost = None
        errcomm = self.errcomm
        if errcomm is None:  # nested in another collective call, or one rank
            return False
        if exc is not None and not isinstance(exc, Exception):  # KeyboardInterrupt, exit
            self._free(True)
            errcomm.Free()
            return False
        rank, size = errcomm.rank, errcomm.size
        try:
            first, same = self._first_failing(errcomm, exc)
            self._free(same)
            if first == size:
                return False
            sent = errcomm.bcast(_sendable(exc) if rank == first else None, root=first)
        finally:
            errcomm.Free()
        if rank == first:
            return False  # its own error, with its traceback
        raise sent

    def _free(self, same: bool):
        """The deferred destruction: on every rank if all deferred the same number, else none."""
        if same:
            for call in self.deferred:
                call()
        elif self.deferred:
            _UNFREED.extend(self.deferred)
        self.deferred = []

    def _first_failing(self, errcomm, exc):
        """(lowest rank that raised or ``size``, whether every rank deferred as many frees)."""
        n = len(self.deferred)
        mine = np.array([errcomm.rank if exc is not None else errcomm.size, n, -n],
                        dtype=np.int64)
        agreed = np.empty_like(mine)
        request = errcomm.Iallreduce(mine, agreed, op=MPI.MIN)
        if exc is None:
            request.Wait()  # a rank that raised never leaves this waiting: it agrees or aborts
        else:
            deadline = time.monotonic() + _grace()
            while not request.Test():
                if time.monotonic() > deadline:
                    self._abort(errcomm, exc)
                time.sleep(0.002)
        return int(agreed[0]), bool(agreed[1] == -agreed[2])

    def _abort(self, errcomm, exc):
        """End the job: the other ranks wait inside a collective call and cannot raise."""
        text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        print(f"granslepc: {self.what} raised on rank {errcomm.rank} of {errcomm.size} while "
              f"the other ranks wait inside a collective call (they cannot be made to raise); "
              f"ending the job with MPI_Abort.\n{text}", file=sys.stderr, flush=True)
        errcomm.Abort(1)


def comm_of_first(first, *args, comm=None, **kwargs):
    """``comm`` if given, else the communicator of the first argument (a problem, a model)."""
    return comm if comm is not None else getattr(first, "comm", None)


def collective(what: str, comm_of=comm_of_first):
    """Decorate a public collective function so that an error on one rank reaches every rank.

    ``comm_of(*args, **kwargs)`` gives the communicator the call is collective
    on (None: not collective, nothing is added). At the end of the outermost
    such call every rank takes part in one non-blocking allreduce, on a
    duplicate of that communicator, of the lowest rank that raised:

    - no rank raised: the result is returned (cost: one small allreduce);
    - some ranks raised and every rank came to the end: the lowest failing
      rank's error is raised on every rank;
    - a rank raised and the others did not come within
      :data:`ERROR_GRACE_SECONDS` (they wait inside a collective call of the
      body, which in C cannot be interrupted): that rank prints its error and
      traceback and calls ``MPI_Abort``, so that the job ends with the error
      instead of hanging.

    Calls nested inside another collective call add nothing (the outermost
    one agrees). Collective on ``comm_of(...)``.
    """
    def decorate(function):
        @functools.wraps(function)
        def call(*args, **kwargs):
            try:
                comm = comm_of(*args, **kwargs)
                mpi = None if comm is None else mpi_comm(comm)
            except Exception:  # the function itself names what is wrong with its arguments
                mpi = None
            if mpi is None:
                return function(*args, **kwargs)
            with _Agreement(mpi, what):
                return function(*args, **kwargs)
        return call
    return decorate
