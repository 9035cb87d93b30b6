"""One BLAS thread inside loops of many small solves.

The frequency sweep of the effective mass and the continuation in xi do
hundreds to thousands of sparse factorizations, triangular solves and small
dense operations (n x 4 least squares, 2k x 2k eigenproblems). Their dense
kernels are too small for a threaded BLAS to pay: on the shipped N = 400
packing a multithreaded OpenBLAS made an n x 4 product 10x slower (40 us
instead of 4 us) and MUMPS factorizations no faster, and under MPI the ranks
already occupy the cores. :func:`single_threaded` sets OpenBLAS (the BLAS of
numpy, scipy, PETSc and MUMPS on Debian: one shared library) to one thread
for the duration of a block and restores the previous count after it. With
another BLAS, or none found, it does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools

__all__ = ["single_threaded", "SMALL"]

#: Problems up to this many dofs run their loops of solves with one BLAS thread
#: (fronts of a few hundred at most: threads cost more than they give).
SMALL = 60000


@functools.lru_cache(maxsize=1)
def _openblas():
    """The loaded OpenBLAS library (ctypes), or None."""
    name = ctypes.util.find_library("openblas") or "libopenblas.so.0"
    try:
        lib = ctypes.CDLL(name)
        lib.openblas_get_num_threads.restype = ctypes.c_int
        lib.openblas_set_num_threads.argtypes = [ctypes.c_int]
    except (OSError, AttributeError):
        return None
    return lib


@contextlib.contextmanager
def single_threaded(active=True):
    """Run the block with one OpenBLAS thread (no-op if ``active`` is false or no OpenBLAS)."""
    lib = _openblas() if active else None
    if lib is None:
        yield
        return
    before = lib.openblas_get_num_threads()
    lib.openblas_set_num_threads(1)
    try:
        yield
    finally:
        lib.openblas_set_num_threads(before)
