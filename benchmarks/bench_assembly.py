"""Assembly time and peak memory of the linear model of frictional packings.

    python benchmarks/bench_assembly.py [--sizes 1000 10000 100000] [--friction stick]
    mpiexec -n 2 python benchmarks/bench_assembly.py --sizes 100000

For each size a synthetic jammed-like packing (granslepc.testing.synthetic_packing,
mean coordination ~8, a few percent rattlers) is made (not timed), then
``LinearModel.from_packing`` (contact network, rattler removal, assembly of
M, K, C and the wall vectors, contact damping) is timed, and the rise of the
resident memory above what it was before (Linux VmHWM, reset per size) is
compared with the storage of the CSR matrices themselves
(K and C: nnz * (16 + 4) bytes + row pointers; M: n_dof * 20 bytes).

Baselines measured in the same run, on the same machine state:

- ``copy``: one memcpy of an array as large as the CSR storage of K and C
  (the floor set by memory bandwidth and page faults);
- ``scipy``: scipy's COO -> CSR of the same number of real triplets, the
  textbook way of assembling (for K alone, no PETSc).

Goal (issue 4): 1e5 grains (6e5 dof) in under 10 s, memory within 2x of the CSR.
Things to try: ``--friction slip`` (3 dof per grain), ``--damping proportional``
(C shares K), more ranks.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
from harness import reset_peak, status_bytes  # this script's directory is on sys.path
from mpi4py import MPI

from granslepc._petsc import PETSc
from granslepc.model import Damping, LinearModel
from granslepc.testing import synthetic_packing


def _csr_bytes(A):
    info = A.getInfo(PETSc.Mat.InfoType.LOCAL)
    nnz = int(info["nz_used"])
    rows = A.getLocalSize()[0]
    return nnz * (np.dtype(PETSc.ScalarType).itemsize + np.dtype(PETSc.IntType).itemsize) \
        + (rows + 1) * np.dtype(PETSc.IntType).itemsize, nnz


def run(n_grains, friction, damping, comm):
    packing = synthetic_packing(n_grains, seed=1).packing
    comm.Barrier()
    reset_peak()
    rss0 = status_bytes("VmRSS")
    t0 = time.perf_counter()
    model = LinearModel.from_packing(packing, friction=friction,
                                     damping=Damping(damping, 1e-4), comm=PETSc.COMM_WORLD)
    comm.Barrier()
    elapsed = time.perf_counter() - t0
    peak = status_bytes("VmHWM") - rss0
    kb, nnz = _csr_bytes(model.K)
    cb = _csr_bytes(model.C)[0] if model.C is not model.K else 0
    storage = kb + cb + _csr_bytes(model.M)[0]

    # baselines, same sizes, same moment
    t0 = time.perf_counter()
    buf = np.ones(storage // 8)
    buf2 = buf.copy()
    t_copy = time.perf_counter() - t0
    del buf, buf2
    rng = np.random.default_rng(0)
    n = model.n_dof
    rows = rng.integers(0, n, nnz, dtype=np.int32)
    cols = rng.integers(0, n, nnz, dtype=np.int32)
    t0 = time.perf_counter()
    sp.coo_matrix((np.ones(nnz), (rows, cols)), shape=(model.layout.n_dof, n)).tocsr()
    t_scipy = time.perf_counter() - t0
    del rows, cols

    elapsed = comm.allreduce(elapsed, op=MPI.MAX)
    peak, storage = comm.allreduce(peak), comm.allreduce(storage)
    t_copy = comm.allreduce(t_copy, op=MPI.MAX)
    t_scipy = comm.allreduce(t_scipy, op=MPI.MAX)
    nnz = comm.allreduce(nnz)
    if comm.rank == 0:
        print(f"{n_grains:>8d} {model.n_grains:>8d} {model.n_dof:>8d} {nnz:>10d} "
              f"{elapsed:8.2f} {elapsed / t_copy:8.1f} {elapsed / t_scipy:8.2f} "
              f"{storage / 2**20:9.1f} {peak / 2**20:9.1f} {peak / storage:6.2f}", flush=True)
    model.K.destroy()
    if model.C is not model.K:
        model.C.destroy()
    model.M.destroy()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--friction", default="stick", choices=["slip", "stick"])
    ap.add_argument("--damping", default="contact", choices=["contact", "proportional"])
    args = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    # compile the assembly kernel once, outside the timings
    LinearModel.from_packing(synthetic_packing(200).packing, friction=args.friction,
                             comm=PETSc.COMM_WORLD)
    if comm.rank == 0:
        print(f"# ranks {comm.size}, friction {args.friction}, damping {args.damping}")
        print("#  grains   model      dof        nnz   time_s  /copy  /scipy   csr_MiB  "
              "peak_MiB  peak/csr")
    for n in args.sizes:
        run(n, args.friction, args.damping, comm)


if __name__ == "__main__":
    main()
