"""The damping family ``P(omega, xi) = omega^2 M + i omega xi C - K`` and its linear algebra.

Two interchangeable implementations, both working on the rows a rank owns
(vectors are numpy arrays of local rows; every scalar they return is the
same on every rank):

- :class:`SparseFamily`: M, C, K as distributed PETSc AIJ matrices; ``P`` is
  refilled in place on the union sparsity pattern and factorized by
  MUMPS through a PETSc KSP (``preonly`` + ``cholesky``: P is complex
  symmetric, ``P^T = P``, and MUMPS's symmetric LDL^T factors exactly that,
  with half the work of an LU; options prefix ``gs_trace_``,
  ``setFromOptions``, so ``-gs_trace_pc_type lu``,
  ``-gs_trace_pc_factor_mat_solver_type`` and every ``-gs_trace_mat_mumps_*``
  option apply; another package than MUMPS gets an LU). The symbolic analysis
  is done once; each factorization after it is numeric only. On one process
  the products with M, C, K are one compiled pass over the union pattern.
- :class:`DenseFamily`: numpy arrays and LAPACK, on one process, for small
  problems, where a PETSc call costs more than the factorization itself.

Both also factor the real bordered Jacobian of the exceptional-point system
(see :mod:`granslepc.continuation.tracer`) and build the
:class:`~granslepc.problem.QuadraticEigenproblem` at a given xi for the
eigensolver fallback. Units are the problem's (reduced for a packing).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._numba import ensure_cache
from .._petsc import PETSc
from ..problem import QuadraticEigenproblem

ensure_cache(__file__)  # a writable numba cache for the cache=True kernel below

__all__ = ["SparseFamily", "DenseFamily", "SolveFailure", "OPTIONS_PREFIX"]

#: PETSc options prefix of every solver the continuation creates.
OPTIONS_PREFIX = "gs_trace_"
#: Largest n counted densely when the sparse LDL^T of an inertia count cannot be used.
DENSE_MAX = 8000
#: Largest n whose inertia the continuation counts (a serial SuperLU LDL^T on rank 0: about
#: 0.05 s at 2400 unknowns of the N = 400 frictional packing, 4.6 s at 3.2e4 of a 3D lattice).
INERTIA_MAX = 50_000
#: LU package: MUMPS pivots, and P(omega) near an eigenvalue is nearly singular
#: and indefinite by design (PETSc's own LU does not pivot).
LU_PACKAGE = "mumps"

# LAPACK LU of a complex matrix and solves with it, without scipy's checks around them
_getrf, _getrs = sla.get_lapack_funcs(("getrf", "getrs"), dtype=complex)
# LAPACK LDL^T (Bunch-Kaufman) of a real symmetric matrix, for inertia
_sytrf, = sla.get_lapack_funcs(("sytrf",), dtype=float)

_SUBSET = PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN
_DIFFERENT = PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN


class SolveFailure(Exception):
    """A factorization or solve failed (exactly singular matrix, or a PETSc error)."""


def dense_negatives(A) -> int:
    """Number of negative eigenvalues of a real symmetric matrix (Sylvester's law of inertia).

    From the block diagonal D of a Bunch-Kaufman ``A = L D L^T`` (LAPACK sytrf, backward
    stable): each 1 x 1 block counts by its sign, each 2 x 2 block by its determinant and
    trace. A zero eigenvalue is not counted.
    """
    ldu, ipiv, _ = _sytrf(np.array(A, float, order="F"), lower=1)
    d = np.diagonal(ldu)
    neg, i, n = 0, 0, len(d)
    while i < n:
        if ipiv[i] < 0 and i + 1 < n:  # a 2 x 2 block in rows i, i + 1
            a, b, c = d[i], ldu[i + 1, i], d[i + 1]
            det = a * c - b * b  # < 0 for Bunch-Kaufman's pivots; the general rule anyway
            neg += 1 if det < 0 else (2 if det > 0 and a + c < 0 else int(a + c < 0))
            i += 2
        else:
            neg += int(d[i] < 0)
            i += 1
    return neg


def sparse_negatives(A) -> int | None:
    """Number of negative eigenvalues of a real symmetric sparse matrix, or None.

    SuperLU with a symmetric fill-reducing ordering and diagonal pivots only
    (``SymmetricMode``, pivot threshold 0), so that ``P A P^T = L U`` with
    ``U = D L^T``: a congruence, and the signs of U's diagonal are the inertia
    (row scalings by positive factors do not change them). None when SuperLU had to
    take an off-diagonal pivot (the factorization is then not a congruence) or met an
    exactly zero or non-finite pivot; the caller counts densely instead.
    """
    A = sp.csc_matrix(A)
    try:
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:  # an exactly singular factor
        return None
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return None
    d = lu.U.diagonal()
    if not np.all(np.isfinite(d)) or np.any(d == 0):
        return None
    return int(np.count_nonzero(d < 0))


def _direct_ksp(comm, symmetric=False):
    """KSP preonly + LU by MUMPS with the ``gs_trace_`` prefix, command line applied.

    ``symmetric``: the matrix is complex symmetric (flagged so): an LDL^T
    (PC cholesky) unless the command line names a PC type or another package.
    """
    opts = PETSc.Options()
    given = any(opts.hasName(OPTIONS_PREFIX + k)
                for k in ("pc_type", "pc_factor_mat_solver_type"))
    ksp = PETSc.KSP().create(comm)
    ksp.setOptionsPrefix(OPTIONS_PREFIX)
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc = ksp.getPC()
    pc.setType(PETSc.PC.Type.CHOLESKY if symmetric and not given else PETSc.PC.Type.LU)
    pc.setFactorSolverType(LU_PACKAGE)
    ksp.setFromOptions()
    return ksp


@nb.njit(cache=True)
def _three_products(indptr, indices, m, c, k, x, mx, cx, kx):  # pragma: no cover (compiled)
    """``M x, C x, K x`` for three CSR matrices on one pattern, complex x: one pass."""
    for i in range(indptr.shape[0] - 1):
        sm = 0j
        sc = 0j
        sk = 0j
        for p in range(indptr[i], indptr[i + 1]):
            xj = x[indices[p]]
            sm += m[p] * xj
            sc += c[p] * xj
            sk += k[p] * xj
        mx[i] = sm
        cx[i] = sc
        kx[i] = sk


@nb.njit(cache=True)
def _dense_p(M, C, K, a, b):  # pragma: no cover (compiled)
    """``a M + b C - K`` (complex, Fortran order for LAPACK) from real symmetric M, C, K.

    Column j is written from row j of M, C, K (equal by symmetry): both contiguous.
    """
    n = M.shape[0]
    P = np.empty((n, n), np.complex128).T  # a Fortran-ordered view
    for j in range(n):
        for i in range(n):
            P[i, j] = a * M[j, i] + b * C[j, i] - K[j, i]
    return P


@nb.njit(cache=True)
def _lu_solve(lu, piv, b):  # pragma: no cover (compiled)
    """``P^-1 b`` from LAPACK getrf's (lu, piv) (0-based pivots), as getrs computes it."""
    n = b.shape[0]
    y = b.copy()
    for i in range(n):
        p = piv[i]
        if p != i:
            t = y[i]
            y[i] = y[p]
            y[p] = t
    for i in range(n):  # L y = P b, unit diagonal
        s = y[i]
        for j in range(i):
            s -= lu[i, j] * y[j]
        y[i] = s
    for i in range(n - 1, -1, -1):  # U x = y
        s = y[i]
        for j in range(i + 1, n):
            s -= lu[i, j] * y[j]
        y[i] = s / lu[i, i]
    return y


@nb.njit(cache=True)
def _stack_products(stack, u, W, row):  # pragma: no cover (compiled)
    """``M u, C u, K u`` into ``W[1:, row]`` (stack = [M; C; K], real)."""
    n = u.shape[0]
    for i in range(n):
        sm = 0j
        sc = 0j
        sk = 0j
        for j in range(n):
            uj = u[j]
            sm += stack[i, j] * uj
            sc += stack[n + i, j] * uj
            sk += stack[2 * n + i, j] * uj
        W[1, row, i] = sm
        W[2, row, i] = sc
        W[3, row, i] = sk


@nb.njit(cache=True)
def _deflated_krylov(lu, piv, stack, u, x, qx, px, c0, c1, W, P):  # pragma: no cover
    """Kernel of :meth:`DenseFamily.deflated_krylov` (W (4, k, n), P (3, k, k)).

    Returns (vectors, solves); the projections fill ``P[:, :q, :q]``.
    """
    k = W.shape[1]
    q = k
    used = 0
    for j in range(k):
        qu = np.sum(qx * u)
        # the products of u = V[j - 1] go to its row (kept for the projection);
        # before the first vector they are scratch in the last row
        row = j - 1 if j else k - 1
        _stack_products(stack, u, W, row)
        v = _lu_solve(lu, piv, c0 * W[1, row] + c1 * W[2, row] - qu * px)
        used += 1
        v0 = np.sqrt(np.vdot(v, v).real)
        v = v - np.sum(qx * v) * x
        if j:
            for _ in range(2):  # classical Gram-Schmidt, twice
                h = np.zeros(j, np.complex128)
                for i in range(j):
                    h[i] = np.vdot(W[0, i], v)
                for i in range(j):
                    v = v - h[i] * W[0, i]
        nv = np.sqrt(np.vdot(v, v).real)
        if not nv > 1e-10 * v0:  # nothing new: the space is invariant (or v vanished)
            q = j
            break
        u = v / nv
        W[0, j] = u
    if q == k:
        _stack_products(stack, W[0, k - 1], W, k - 1)
    for m in range(3):
        for i in range(q):
            for j in range(q):
                P[m, i, j] = np.sum(W[0, i] * W[m + 1, j])
    return q, used


class _Slot:
    """One factorization of P kept for later solves: its matrix, solver and shift."""

    def __init__(self):
        self.A = None
        self.ksp = None  # SparseFamily: a KSP; DenseFamily: (lu, piv)
        self.shift = None  # omega of the factorization


class _Family:
    """What both implementations share: norms, counters, dot products, factorization slots.

    A family keeps one factorization per *slot*; :meth:`select` makes a slot
    current, and :meth:`factor` / :meth:`solve` work on it. The branches traced
    side by side (a mode and, past its critical damping, the other
    overdamped branch) each keep their own, so that each can go on solving
    with the factorization made near its own eigenvalue.
    """

    def __init__(self, n, mpi, norms, frequency_unit):
        self.n = int(n)
        self.mpi = mpi
        self.norms = tuple(float(v) for v in norms)  # (||M||_2, ||C||_2, ||K||_2)
        self.frequency_unit = float(frequency_unit)
        self.factorizations = 0
        self.solves = 0
        self._slots = {}
        self._slot = self.select(None)

    def select(self, key):
        """Make the factorization slot ``key`` current (a new, empty one if unknown)."""
        if key not in self._slots:
            self._slots[key] = _Slot()
        self._slot = self._slots[key]
        return self._slot

    @property
    def shift(self):
        """The omega of the current slot's factorization (None before the first)."""
        return self._slot.shift

    def sums(self, *values) -> np.ndarray:
        """Sum over ranks of several local partial sums at once (one allreduce)."""
        local = np.array(values, dtype=complex)
        if self.mpi.size == 1:
            return local
        return self.mpi.allreduce(local)

    def weight(self, omega, xi) -> float:
        """``|w|^2 ||M|| + |w| xi ||C|| + ||K||``: the backward-error weight at (w, xi)."""
        nM, nC, nK = self.norms
        a = abs(omega)
        return a * a * nM + a * abs(xi) * nC + nK


class SparseFamily(_Family):
    """M, C, K as distributed PETSc matrices, with MUMPS factorizations of P(omega, xi).

    Parameters
    ----------
    M, C, K : PETSc.Mat
        Real symmetric AIJ matrices, same layout (problem units).
    comm : PETSc.Comm
    norms : (float, float, float)
        ``(||M||_2, ||C||_2, ||K||_2)``.
    frequency_unit : float
        rad/s per unit of omega.

    Collective on comm (every method).
    """

    kind = "mumps"

    def __init__(self, M, C, K, *, comm, norms, frequency_unit):
        super().__init__(M.getSize()[0], comm.tompi4py(), norms, frequency_unit)
        self.comm = comm
        self.M, self.C, self.K = M, C, K
        self.rows = M.getOwnershipRange()
        self.is_last = self.mpi.rank == self.mpi.size - 1
        # P(omega, xi) lives on the union of the three patterns; the values of each
        # matrix on that pattern are kept, so refilling P is one numpy expression
        A = K.copy()
        A.axpy(1.0, C, structure=_DIFFERENT)
        A.axpy(1.0, M, structure=_DIFFERENT)
        self._indptr, self._indices, _ = A.getValuesCSR()
        self._values = []
        for X in (M, C, K):
            Z = A.duplicate(copy=False)
            Z.axpy(1.0, X, structure=_SUBSET)
            ip, ind, val = Z.getValuesCSR()
            if not (np.array_equal(ip, self._indptr) and np.array_equal(ind, self._indices)):
                raise RuntimeError("the union sparsity pattern of M, C and K could not be "
                                   "kept (PETSc dropped explicit zeros)")
            self._values.append(val.real.copy())
            Z.destroy()
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)  # complex symmetric, not Hermitian
        self._A = A
        self._serial = self.mpi.size == 1
        self._ip64 = np.asarray(self._indptr, np.int64)
        self._ii64 = np.asarray(self._indices, np.int64)
        self._fold_ksp = None
        self._xv, self._yv = M.createVecs()
        self._outs = [M.createVecLeft() for _ in range(3)]
        self._qep_mats = None
        self._gathered = None  # M, C, K on rank 0 for the inertia of Q (negatives)

    # -------------------------------------------------------------- products
    def apply(self, x):
        """``[M x; C x; K x]`` as one (3, n_local) array, local rows."""
        if self._serial:
            x = np.ascontiguousarray(x, dtype=complex)
            out = np.empty((3, self.n), complex)
            _three_products(self._ip64, self._ii64, *self._values, x, out[0], out[1], out[2])
            return out
        self._xv.setArray(x)
        out = np.empty((3, len(x)), complex)
        for i, (A, y) in enumerate(zip((self.M, self.C, self.K), self._outs, strict=True)):
            A.mult(self._xv, y)
            out[i] = y.getArray()
        return out

    def apply_mc(self, x):
        """``[M x; C x]`` as one (2, n_local) array, local rows."""
        if self._serial:
            return self.apply(x)[:2]
        self._xv.setArray(x)
        out = np.empty((2, len(x)), complex)
        for i, (A, y) in enumerate(zip((self.M, self.C), self._outs, strict=False)):
            A.mult(self._xv, y)
            out[i] = y.getArray()
        return out

    def gather(self, x) -> np.ndarray:
        """All entries of a distributed vector, on every rank."""
        if self.mpi.size == 1:
            return np.array(x)
        return np.concatenate(self.mpi.allgather(np.asarray(x)))

    def local(self, x_full) -> np.ndarray:
        """The rows of a full vector that this rank owns."""
        r0, r1 = self.rows
        return np.array(x_full[r0:r1], dtype=complex)

    # ---------------------------------------------------------------- P(omega)
    def factor(self, omega, xi):
        """LU of ``P(omega, xi) = omega^2 M + i omega xi C - K`` (kept for :meth:`solve`)."""
        m, c, k = self._values
        vals = (omega * omega) * m + (1j * omega * xi) * c - k
        slot = self._slot
        if slot.A is None:
            slot.A = self._A.duplicate(copy=True)
            slot.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)  # complex symmetric
            slot.ksp = _direct_ksp(self.comm, symmetric=True)
        slot.shift = None
        slot.A.setValuesCSR(self._indptr, self._indices, vals)
        slot.A.assemble()
        slot.ksp.setOperators(slot.A)
        try:
            slot.ksp.setUp()
        except PETSc.Error as exc:
            raise SolveFailure(f"LU of P({omega:.6g}) failed: {exc}") from None
        self.factorizations += 1
        slot.shift = omega

    def solve(self, b) -> np.ndarray:
        """``P^-1 b`` with the last factorization (local rows)."""
        self._xv.setArray(b)
        ksp = self._slot.ksp
        try:
            ksp.solve(self._xv, self._yv)
        except PETSc.Error as exc:
            raise SolveFailure(f"solve with the LU of P failed: {exc}") from None
        self.solves += 1
        if ksp.getConvergedReason() < 0:
            raise SolveFailure("solve with the LU of P diverged (singular factor)")
        return self._yv.getArray().copy()

    # ------------------------------------------------- exceptional-point system
    def fold_solve(self, s, xi, cols, rows, corner, rhs, rhs_border):
        """Solve the real bordered system ``[[Q, cols], [rows, corner]] z = [rhs; rhs_border]``.

        ``Q = -s^2 M + s xi C - K`` (real at omega = -i s), ``cols`` two local column
        blocks (n_local, 2), ``rows`` two full rows (2, n) (the same on every rank),
        ``corner`` (2, 2). The two extra unknowns and equations live on the last
        rank. One MUMPS factorization of the (n + 2) matrix.

        Returns
        -------
        z_local : (n_local,) ndarray, z_border : (2,) ndarray, both real.
        """
        m, c, k = self._values
        r0, r1 = self.rows
        n = self.n
        Q = sp.csr_matrix(((-s * s) * m + (s * xi) * c - k, self._indices, self._indptr),
                          shape=(r1 - r0, n))
        block = sp.hstack([Q, sp.csr_matrix(np.asarray(cols, float))], format="csr")
        if self.is_last:
            border = sp.csr_matrix(np.hstack([np.asarray(rows, float),
                                              np.asarray(corner, float)]))
            block = sp.vstack([block, border], format="csr")
        block.sort_indices()
        nloc = block.shape[0]
        J = PETSc.Mat().createAIJ(size=((nloc, n + 2), (nloc, n + 2)), comm=self.comm,
                                  csr=(block.indptr.astype(PETSc.IntType),
                                       block.indices.astype(PETSc.IntType),
                                       block.data.astype(PETSc.ScalarType)))
        J.assemble()
        b, z = J.createVecs()
        local_rhs = np.asarray(rhs, float)
        if self.is_last:
            local_rhs = np.concatenate([local_rhs, np.asarray(rhs_border, float)])
        b.setArray(local_rhs)
        if self._fold_ksp is None:
            self._fold_ksp = _direct_ksp(self.comm)
        self._fold_ksp.setOperators(J)
        try:
            self._fold_ksp.setUp()
            self._fold_ksp.solve(b, z)
        except PETSc.Error as exc:
            raise SolveFailure(f"LU of the exceptional-point Jacobian failed: {exc}") from None
        finally:
            self.factorizations += 1
            self.solves += 1
        if self._fold_ksp.getConvergedReason() < 0:
            raise SolveFailure("the exceptional-point Jacobian is singular")
        out = z.getArray().real.copy()
        for obj in (J, b, z):
            obj.destroy()
        z_local = out[: r1 - r0]
        z_border = self.mpi.bcast(out[r1 - r0:] if self.is_last else None,
                                  root=self.mpi.size - 1)
        return z_local, np.asarray(z_border, float)

    # ----------------------------------------------------------- eigensolver
    def negatives(self, s, xi) -> int:
        """Negative eigenvalues of the real ``Q(s, xi) = -s^2 M + s xi C - K`` (P at omega = -i s).

        M, C, K are gathered once on rank 0, which counts by a sparse LDL^T
        (:func:`sparse_negatives`; densely, by :func:`dense_negatives`, if that one
        cannot); every rank gets the count.
        """
        if self._gathered is None:
            parts = self.mpi.gather((self._indptr, self._indices, *self._values), root=0)
            if self.mpi.rank == 0:
                ptr, off = [np.zeros(1, np.int64)], 0
                for p in parts:  # a rank may own no rows (indptr [0])
                    ptr.append(np.asarray(p[0][1:], np.int64) + off)
                    off += int(p[0][-1])
                self._gathered = (np.concatenate(ptr), *(np.concatenate([p[i] for p in parts])
                                                       for i in range(1, 5)))
            else:
                self._gathered = ()
        count, why = None, None
        if self.mpi.rank == 0:
            try:
                ptr, ind, m, c, k = self._gathered
                # Q is symmetric: its CSR arrays are also those of its CSC form
                Q = sp.csc_matrix(((-s * s) * m + (s * xi) * c - k, ind, ptr),
                                  shape=(self.n, self.n))
                count = sparse_negatives(Q)
                if count is None and self.n <= DENSE_MAX:
                    count = dense_negatives(Q.toarray())
                elif count is None:
                    why = (f"the sparse LDL^T needed a pivot off the diagonal and n = "
                           f"{self.n} > {DENSE_MAX}")
            except Exception as exc:  # noqa: BLE001 -- every rank must hear of it
                count, why = None, f"{type(exc).__name__}: {exc}"
        count, why = self.mpi.bcast((count, why), root=0)
        if count is None:
            raise SolveFailure(f"no inertia of Q(s = {s:.6g}): {why}")
        return count

    def qep(self, xi) -> QuadraticEigenproblem:
        """The eigenproblem at damping xi (problem units): ``B = xi C``, K and M shared."""
        B = self.C.copy()
        B.scale(xi)
        return QuadraticEigenproblem(self.M, B, self.K, comm=self.comm,
                                     frequency_unit=self.frequency_unit)

    def vec(self, x):
        """A PETSc Vec of the problem's layout holding x (an initial space)."""
        v = self.M.createVecRight()
        v.setArray(x)
        return v

    def destroy(self):
        """Free the PETSc objects made here (not M, C, K)."""
        slots = [obj for slot in self._slots.values() for obj in (slot.ksp, slot.A)]
        for obj in (*slots, self._fold_ksp, self._A, self._xv, self._yv, *self._outs):
            if obj is not None:
                obj.destroy()
        self._fold_ksp = None
        self._slots = {}
        self.select(None)


class DenseFamily(_Family):
    """M, C, K as dense numpy arrays on one process; LAPACK factorizations.

    Parameters
    ----------
    M, C, K : (n, n) real ndarray
    norms : (float, float, float)
    frequency_unit : float
    """

    kind = "dense"

    def __init__(self, M, C, K, *, norms, frequency_unit):
        from mpi4py import MPI

        M, C, K = (np.asarray(A, float) for A in (M, C, K))
        super().__init__(M.shape[0], MPI.COMM_SELF, norms, frequency_unit)
        self.Md, self.Cd, self.Kd = M, C, K
        # [M; C; K] stacked: the three products of a complex vector are one real
        # matrix product with its (real, imaginary) columns, without a complex copy
        self._stack = np.ascontiguousarray(np.vstack([M, C, K]))
        self.rows = (0, self.n)
        self.is_last = True
        self._petsc = None

    def _products(self, rows, X):
        """``stack[:rows] @ X`` for complex X (n,) or (n, q), as a complex array."""
        X = np.ascontiguousarray(X, dtype=complex)
        q = 1 if X.ndim == 1 else X.shape[1]
        Y = self._stack[:rows] @ X.view(float).reshape(self.n, 2 * q)
        return Y.view(complex).reshape((rows,) + X.shape[1:])

    def apply(self, x):
        """``[M x; C x; K x]`` as one (3, n) array."""
        return self._products(3 * self.n, x).reshape(3, self.n)

    def apply_mc(self, x):
        """``[M x; C x]`` as one (2, n) array."""
        return self._products(2 * self.n, x).reshape(2, self.n)

    def gather(self, x) -> np.ndarray:
        """The vector itself (one process holds all rows)."""
        return np.array(x)

    def local(self, x_full) -> np.ndarray:
        """The vector itself, complex."""
        return np.array(x_full, dtype=complex)

    def factor(self, omega, xi):
        """LU (LAPACK getrf) of ``P(omega, xi)``."""
        P = _dense_p(self.Md, self.Cd, self.Kd, complex(omega * omega),
                     complex(1j * omega * xi))
        lu, piv, info = _getrf(P, overwrite_a=True)
        # info > 0: an exactly zero pivot; info < 0 cannot happen (valid arguments)
        if info != 0 or not np.all(np.isfinite(lu)):
            raise SolveFailure(f"P({omega:.6g}) is exactly singular")
        self._slot.ksp = (lu, piv)
        self.factorizations += 1
        self._slot.shift = omega

    def solve(self, b) -> np.ndarray:
        """``P^-1 b`` with the last factorization."""
        self.solves += 1
        lu, piv = self._slot.ksp
        x, _ = _getrs(lu, piv, np.asarray(b, complex))
        return x

    def deflated_krylov(self, u, x, qx, px, coef, k):
        """The Krylov space of the tracer's neighbour estimate, compiled (one call).

        The same steps as the loop of ``ModeTracer._krylov``: ``k`` times
        ``v = P(sigma)^-1 (coef . [M u; C u] - (qx . u) px)`` with the last
        factorization, ``v <- v - (qx . v) x``, classical Gram-Schmidt twice
        against the vectors so far, ``u = v / |v|``; it stops early when less than
        1e-10 of v is new (the space is invariant, or v vanished).

        Returns
        -------
        V : (n, q) complex ndarray
            The q <= k orthonormal Krylov vectors.
        P : (3, q, q) complex ndarray
            ``V^T M V, V^T C V, V^T K V`` (no conjugate).
        """
        lu, piv = self._slot.ksp
        W = np.empty((4, k, self.n), complex)  # rows: contiguous vectors for the kernel
        P = np.empty((3, k, k), complex)
        q, used = _deflated_krylov(lu, piv, self._stack, np.asarray(u, complex),
                                   np.asarray(x, complex), np.asarray(qx, complex),
                                   np.asarray(px, complex), complex(coef[0]),
                                   complex(coef[1]), W, P)
        self.solves += used
        return W[0, :q].T, np.ascontiguousarray(P[:, :q, :q])

    def fold_solve(self, s, xi, cols, rows, corner, rhs, rhs_border):
        """Dense counterpart of :meth:`SparseFamily.fold_solve`."""
        n = self.n
        J = np.zeros((n + 2, n + 2))
        J[:n, :n] = (-s * s) * self.Md + (s * xi) * self.Cd - self.Kd
        J[:n, n:] = np.asarray(cols, float)
        J[n:, :n] = np.asarray(rows, float)
        J[n:, n:] = np.asarray(corner, float)
        self.factorizations += 1
        self.solves += 1
        try:
            z = sla.solve(J, np.concatenate([np.asarray(rhs, float),
                                             np.asarray(rhs_border, float)]),
                          check_finite=False)
        except (sla.LinAlgError, ValueError) as exc:
            raise SolveFailure(f"the exceptional-point Jacobian is singular: {exc}") from None
        if not np.all(np.isfinite(z)):
            raise SolveFailure("the exceptional-point Jacobian is singular")
        return z[:n], z[n:]

    def negatives(self, s, xi) -> int:
        """Dense counterpart of :meth:`SparseFamily.negatives`."""
        return dense_negatives((-s * s) * self.Md + (s * xi) * self.Cd - self.Kd)

    def _mats(self):
        if self._petsc is None:
            comm = PETSc.COMM_SELF
            mats = []
            for A in (self.Md, self.Cd, self.Kd):
                S = sp.csr_matrix(A)
                S.sort_indices()
                mat = PETSc.Mat().createAIJ(size=A.shape, comm=comm,
                                            csr=(S.indptr.astype(PETSc.IntType),
                                                 S.indices.astype(PETSc.IntType),
                                                 S.data.astype(PETSc.ScalarType)))
                mat.assemble()
                mats.append(mat)
            self._petsc = mats
        return self._petsc

    def qep(self, xi) -> QuadraticEigenproblem:
        """The eigenproblem at xi as PETSc matrices on COMM_SELF (eigensolver fallback)."""
        M, C, K = self._mats()
        B = C.copy()
        B.scale(xi)
        return QuadraticEigenproblem(M, B, K, comm=PETSc.COMM_SELF,
                                     frequency_unit=self.frequency_unit)

    def vec(self, x):
        """A sequential PETSc Vec holding x."""
        v = self._mats()[0].createVecRight()
        v.setArray(x)
        return v

    def destroy(self):
        """Free the PETSc copies made for the fallback."""
        for mat in self._petsc or ():
            mat.destroy()
        self._petsc = None

