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
- :func:`split`: sub-communicators for work split across groups of ranks.

mpi4py only: no PETSc import here unless :func:`petsc_comm` is called.
"""

from __future__ import annotations

import hashlib
import pickle

import numpy as np
from mpi4py import MPI

from .errors import GranslepcError, InputError

__all__ = ["mpi_comm", "petsc_comm", "on_root", "on_every_rank", "check_agree", "split",
           "fingerprint", "RemoteError"]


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
