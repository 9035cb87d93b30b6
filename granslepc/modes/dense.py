"""All modes by LAPACK on a scaled real linearization (small and medium problems).

With ``omega = i lambda`` the problem is the real symmetric
``Q(lambda) = lambda^2 M + lambda B + K``. Congruence with ``M^-1/2``
(``L^-1 . L^-T``, ``M = L L^T``, for a non-diagonal M) turns it into
``lambda^2 I + lambda B~ + K~``; the frequency scale ``gamma = sqrt(||K~||)``
(Fan, Lin and Van Dooren 2004: ``lambda = gamma mu``) makes the coefficients of
``mu^2 I + mu B~/gamma + K~/gamma^2`` of order one, which is what keeps the
backward errors at roundoff level when the SI coefficients span ten orders of
magnitude. The companion matrix ``A = [[0, I], [-K^, -B^]]`` (2n x 2n, real) is
then solved in real arithmetic as a standard (not generalized) problem.

Eigenvectors come from one block of the state vector ``[x, mu x]``: the top one
for ``|mu| <= 1``, the bottom one (divided by mu) above (Higham, Li and Tisseur
2007). Every eigenvalue has ``|mu| <= 1 + ||B^||_2 / gamma`` (from the scalar
quadratic ``mu^2 + mu x^H B^ x / gamma + x^H K^ x / gamma^2 = 0`` of a unit
eigenvector), so when ``||B^||_inf <= gamma`` (light damping, ``|mu| <= 2``) only
the top block is needed, and only its n rows of the Schur vectors are formed:
balancing and Hessenberg reduction (``dgebal``, ``dgehrd``, ``dormhr`` for those
rows of its Q), the
multishift QR ``dlaqr0`` with its transformations applied to rows ``1..n`` of Z
only (its ``iloz``, ``ihiz``), the eigenvectors V of the quasi-triangular T
(``dtrevc``) and one product ``D Z[:n] V``. That is ``dgeev``'s algorithm, which
updates all 2n rows, for about 0.8 of its work (measured single-threaded on
N = 400 frictionless; LAPACK through scipy's ``cython_lapack``). Heavier damping
uses ``dgeev`` and the block choice. Without vectors (``vectors=False``):
``dgeev``'s eigenvalue-only path (``scipy.linalg.eigvals``), about half the work.
With vectors, each eigenvalue is then replaced by the root nearest it of the
complex-symmetric Rayleigh functional ``x^T P(z) x = 0`` of its vector, where that
lowers the residual (:func:`_rayleigh_roots`; three sparse products for all pairs).

Very heavy damping (``||B~|| > 1e3 sqrt(||K~||)``, up to n = 600 dofs): the slow
roots are solved again by QZ on a pencil scaled at their own magnitude
(:func:`_small_roots_again`, tropical scaling as in Hammarling, Munro and Tisseur's
quadeig), since one frequency scale leaves them backward errors of order eps tau^2.
"""

from __future__ import annotations

import ctypes
import functools

import numba as nb
import numpy as np
import scipy.linalg as sla
from scipy.linalg import cython_lapack, lapack

from .._mpi import on_root
from .._numba import ensure_cache
from .._roots import rayleigh_root
from .requests import All, NearTarget, Pairs, Window
from .strategy import ModeSolver

__all__ = ["dense_modes", "DenseSolver", "DENSE_AUTO_MAX"]

ensure_cache(__file__)  # a writable numba cache for the cache=True kernel below

#: method="auto" solves problems with at most this many dofs densely.
DENSE_AUTO_MAX = 200


def _capsule_function(name, nargs):
    """A ctypes callable for scipy's cython_lapack routine ``name`` (all pointer arguments)."""
    capsule = cython_lapack.__pyx_capi__[name]
    get_name = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(
        ("PyCapsule_GetName", ctypes.pythonapi))
    get_pointer = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
        ("PyCapsule_GetPointer", ctypes.pythonapi))
    address = get_pointer(capsule, get_name(capsule))
    return ctypes.CFUNCTYPE(None, *([ctypes.c_void_p] * nargs))(address)


@functools.cache
def _lapack():
    """``(dlaqr0, dtrevc, dormhr)`` of the LAPACK scipy links (looked up once per process)."""
    return (_capsule_function("dlaqr0", 16), _capsule_function("dtrevc", 14),
            _capsule_function("dormhr", 14))


def _ref(value, ctype=ctypes.c_int):
    return ctypes.byref(ctype(value))


def _ptr(a):
    return a.ctypes.data_as(ctypes.c_void_p)


def _upper_hessenberg(A):
    """A with the entries below its subdiagonal zeroed, in place.

    A is Fortran-ordered, as LAPACK returns it: column by column, the slices are
    contiguous and A is not copied.
    """
    for j in range(A.shape[1] - 2):
        A[j + 2:, j] = 0.0
    return A


def _eig_rows(A, rows: int):
    """Eigenvalues of the real ``A`` (N x N) and rows ``[0, rows)`` of its right eigenvectors.

    Diagonal balancing (``dgebal``) and Hessenberg reduction (``dgehrd``; those rows of
    its Q by ``dormhr``), then ``dlaqr0`` updating only those rows of the Schur
    vectors, ``dtrevc`` for the eigenvectors V of T, and ``D Z[:rows] V``. Returns
    ``(lam (N,) complex, X (rows, N) complex)``, or None if the QR iteration failed
    (then ``dgeev`` is used). One process.
    """
    laqr0, trevc, ormhr_ = _lapack()
    N = A.shape[0]
    # diagonal balancing, as dgeev does (no permutation, so rows [0, rows) stay first):
    # A = D A_b D^-1, eigenvectors D x_b
    A, _, _, scale, info = lapack.dgebal(A, scale=1, permute=0, overwrite_a=1)
    if info:
        return None
    ht, tau, info = lapack.dgehrd(A, lwork=int(lapack.dgehrd_lwork(N)[0]), overwrite_a=1)
    if info:
        return None
    # rows [0, rows) of the orthogonal Q of the reduction: E^T Q with dormhr (E the
    # first rows columns of I), 3/4 of the work of forming Q with dorghr
    Z = np.zeros((rows, N), order="F")
    Z[np.arange(rows), np.arange(rows)] = 1.0
    info = ctypes.c_int(0)

    def ormhr(reflectors, Z, work, lwork):
        ormhr_(ctypes.byref(ctypes.c_char(b"R")), ctypes.byref(ctypes.c_char(b"N")),
               _ref(rows), _ref(N), _ref(1), _ref(N), _ptr(reflectors), _ref(N), _ptr(tau),
               _ptr(Z), _ref(rows), _ptr(work), _ref(lwork), ctypes.byref(info))

    query = np.zeros(1)
    ormhr(ht, Z, query, -1)
    lwork = max(int(query[0]), rows)
    ormhr(ht, Z, np.zeros(lwork), lwork)
    if info.value != 0:
        return None
    H = _upper_hessenberg(ht)
    del ht
    wr, wi = np.zeros(N), np.zeros(N)
    info = ctypes.c_int(0)

    def qr(H, Z, work, lwork):
        laqr0(_ref(1), _ref(1), _ref(N), _ref(1), _ref(N), _ptr(H), _ref(N), _ptr(wr),
              _ptr(wi), _ref(1), _ref(rows), _ptr(Z), _ref(rows), _ptr(work), _ref(lwork),
              ctypes.byref(info))

    query = np.zeros(1)
    qr(H, Z, query, -1)
    lwork = max(int(query[0]), N)
    qr(H, Z, np.zeros(lwork), lwork)
    if info.value != 0:
        return None
    T = _upper_hessenberg(H)  # dlaqr0 uses the lower triangle as workspace
    del H
    V = np.zeros((N, N), order="F")
    m = ctypes.c_int(0)
    trevc(ctypes.byref(ctypes.c_char(b"R")), ctypes.byref(ctypes.c_char(b"A")),
          _ptr(np.zeros(1, np.intc)), _ref(N), _ptr(T), _ref(N), _ptr(np.zeros(1)), _ref(1),
          _ptr(V), _ref(N), _ref(N), ctypes.byref(m), _ptr(np.zeros(3 * N)),
          ctypes.byref(info))
    if info.value != 0:
        return None
    del T
    Xr = Z @ V
    Xr *= scale[:rows, None]
    del V, Z
    X = Xr.astype(complex)
    pair = np.flatnonzero(wi > 0)  # columns j, j + 1: real and imaginary parts
    X[:, pair] = Xr[:, pair] + 1j * Xr[:, pair + 1]
    X[:, pair + 1] = np.conj(X[:, pair])
    return wr + 1j * wi, X


def _dense_rank0(M, B, K, vectors: bool):
    n = M.shape[0]
    Md = M.toarray()
    diagonal = not np.any(Md - np.diag(np.diag(Md)))
    if diagonal:
        s = 1.0 / np.sqrt(np.diag(Md))
        Kt = (K.toarray() * s).T * s
        Bt = (B.toarray() * s).T * s
    else:
        L = np.linalg.cholesky(Md)
        Kt = sla.solve_triangular(L, sla.solve_triangular(L, K.toarray(), lower=True).T,
                                  lower=True)
        Bt = sla.solve_triangular(L, sla.solve_triangular(L, B.toarray(), lower=True).T,
                                  lower=True)
    gamma = np.sqrt(max(np.abs(Kt).sum(axis=1).max(), np.finfo(float).tiny))
    light = float(np.abs(Bt).sum(axis=1).max()) <= gamma  # every |mu| <= 2

    def companion():
        A = np.zeros((2 * n, 2 * n), order="F")
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Kt / gamma**2
        A[n:, n:] = -Bt / gamma
        return A

    if not vectors:
        mu = sla.eigvals(companion(), check_finite=False, overwrite_a=True)
        return _small_roots_again(1j * gamma * mu, None, Kt, Bt, gamma)
    found = _eig_rows(companion(), n) if light else None
    if found is not None:
        mu, X = found
    else:
        mu, V = sla.eig(companion(), check_finite=False, overwrite_a=True)
        top, bot = V[:n], V[n:]
        use_bot = np.abs(mu) > 1
        X = np.where(use_bot[None, :], bot / np.where(mu == 0, 1, mu)[None, :], top)
    omega, X = _small_roots_again(1j * gamma * mu, X, Kt, Bt, gamma)
    if diagonal:
        X = X * s[:, None]
    else:
        X = sla.solve_triangular(L.T, X, lower=False)
    X /= np.linalg.norm(X, axis=0)[None, :]
    return _rayleigh_roots(omega, X, M, B, K), X


def _rayleigh_roots(omega, X, M, B, K):
    """Each eigenvalue replaced by the root nearest it of ``x^T P(z) x = 0``, where better.

    The complex-symmetric Rayleigh functional of the computed vector (M, B, K
    symmetric: the left eigenvector is x itself) is stationary at an eigenpair, so
    its root carries the square of the vector's error; QZ's own eigenvalue carries
    the linearization's backward error, which grows with |omega| on a packing
    (up to 71 eps at the top of N = 400's frictionless spectrum). The root
    is kept where it lowers ``||P(z) x||`` and moves the eigenvalue by at most
    ``1e-10 |omega|``: a polish changes it at roundoff level (1e-14 relative here),
    while at a defective eigenvalue (a double zero, an exceptional point) the two
    computed values are about sqrt(eps) apart and their vectors do not pin them, so
    the root is no better there. Three sparse products for all pairs, on rank 0, so
    the result does not depend on the number of ranks. The root is
    :func:`granslepc._roots.rayleigh_root`, one call per pair; the sums and residual
    norms around it are compiled passes over all pairs.
    """
    X = np.ascontiguousarray(X, dtype=complex)
    n, k = X.shape
    Xr = X.view(float).reshape(n, 2 * k)  # real and imaginary parts: real products

    def product(A):
        A = A.tocsr()
        d = A.diagonal()
        if A.nnz == np.count_nonzero(d):  # diagonal (a lumped mass)
            return d[:, None] * X
        return np.ascontiguousarray(A @ Xr).view(complex).reshape(n, k)

    MX, BX, KX = product(M), product(B), product(K)
    omega = np.asarray(omega, complex)
    m, b, c = _rayleigh_sums(X, MX, BX, KX)
    # one call per pair from here, not from the compiled kernels: numba's cache of a
    # kernel does not notice a change of a compiled function in another file
    z = np.array([rayleigh_root(m[j], b[j], c[j], omega[j]) for j in range(k)], complex)
    scale = np.abs(m) * np.abs(omega) ** 2 + np.abs(b * omega) + np.abs(c)
    # x^T M x ~ 0: no root to take; a move above 1e-10 |w|: a defective eigenvalue
    keep = np.isfinite(z) & np.isfinite(omega) & (np.abs(z - omega) <= 1e-10 * np.abs(omega)) \
        & (np.abs(m) * np.abs(omega) ** 2 > 1e-8 * scale)
    old, new = _residual_norms(MX, BX, KX, omega, z, keep)
    return np.where(keep & (new < old), z, omega)


@nb.njit(cache=True)
def _rayleigh_sums(X, MX, BX, KX):  # pragma: no cover (compiled)
    """``x^T M x, x^T B x, x^T K x`` of every column of X (products row-major (n, k))."""
    n, k = X.shape
    m = np.zeros(k, np.complex128)
    b = np.zeros(k, np.complex128)
    c = np.zeros(k, np.complex128)
    for i in range(n):
        for j in range(k):
            x = X[i, j]
            m[j] += x * MX[i, j]
            b[j] += x * BX[i, j]
            c[j] += x * KX[i, j]
    return m, b, c


@nb.njit(cache=True)
def _residual_norms(MX, BX, KX, omega, z, keep):  # pragma: no cover (compiled)
    """``|P(omega_j) x_j|^2`` and ``|P(z_j) x_j|^2`` for the columns where ``keep``."""
    n, k = MX.shape
    old = np.zeros(k)
    new = np.zeros(k)
    for i in range(n):
        for j in range(k):
            if keep[j]:
                w, zj = omega[j], z[j]
                r = (w * w) * MX[i, j] + (1j * w) * BX[i, j] - KX[i, j]
                s = (zj * zj) * MX[i, j] + (1j * zj) * BX[i, j] - KX[i, j]
                old[j] += r.real * r.real + r.imag * r.imag
                new[j] += s.real * s.real + s.imag * s.imag
    return old, new


#: Damping ratio tau = ||B~|| / sqrt(||K~||) above which the small roots are solved again
#: with their own scaling (:func:`_small_roots_again`). Up to tau ~ 400 (the lowest mode of
#: N = 14 at 10 xi_c) one scaling keeps every backward error within tens of eps; at
#: tau ~ 1e4 the slow roots' errors reach 1e7 eps.
HEAVY_TAU = 1e3
#: Largest problem (dofs) given that second solve: QZ of the 2n x 2n pencil costs about 10
#: times the companion matrix's eig (minutes at n = 1200); above it the slow roots keep
#: their single-scaling backward errors, which finalize checks (raised or flagged).
HEAVY_MAX_N = 600


def _small_roots_again(omega, X, Kt, Bt, gamma):
    """Heavy damping: the roots below the frequency scale from a second, scaled pencil.

    With ``b = ||B~||`` far above ``gamma = sqrt(||K~||)`` (``||M~|| = 1``) the
    roots split into n fast ones, |lambda| ~ b, and n slow ones, |lambda| ~
    gamma^2 / b (the tropical roots of max(x^2, b x, gamma^2); Gaubert and
    Sharify 2009). One frequency scale cannot make both well scaled: the
    companion matrix at ``gamma`` gives the slow roots backward errors of
    order eps tau^2. Following Hammarling, Munro and Tisseur (2013, quadeig),
    the slow roots are taken from the first companion pencil of the problem
    scaled at the small tropical root ``g = gamma^2 / b`` (``lambda = g mu``,
    coefficients times ``delta = 2 / (gamma^2 + b g + g^2)``), solved by QZ;
    the roots at or above ``gamma`` stay those of the companion matrix. When the
    two solves do not split the 2n roots consistently (the counts on either side
    of ``gamma`` disagree) the single-scaling result is kept.

    ``omega``, ``X``: the single-scaling roots (problem units, ``1j * lambda``) and
    vectors of the congruence-transformed problem (or None). Rank 0.
    """
    n = Kt.shape[0]
    b = float(np.abs(Bt).sum(axis=1).max())
    if not b > HEAVY_TAU * gamma or n > HEAVY_MAX_N:
        return omega, X
    g = gamma**2 / b
    delta = 2.0 / (gamma**2 + b * g + g**2)
    eye, zero = np.eye(n), np.zeros((n, n))
    A = np.block([[-g * delta * Bt, -delta * Kt], [eye, zero]])
    E = np.block([[g * g * delta * eye, zero], [zero, eye]])
    if X is None:
        mu = sla.eigvals(A, E, check_finite=False, overwrite_a=True, overwrite_b=True)
    else:
        mu, V = sla.eig(A, E, check_finite=False, overwrite_a=True, overwrite_b=True)
    lam_small = g * mu  # lambda = -i omega
    slow = np.isfinite(lam_small) & (np.abs(lam_small) < gamma)
    fast = np.abs(omega) >= gamma
    if int(slow.sum()) + int(fast.sum()) != 2 * n:
        return omega, X
    omega_new = np.concatenate([1j * lam_small[slow], omega[fast]])
    if X is None:
        return omega_new, None
    top, bot = V[:n, slow], V[n:, slow]  # [mu x; x]
    Xs = np.where((np.abs(mu[slow]) > 1)[None, :], top, bot)
    Xs = Xs / np.linalg.norm(Xs, axis=0)[None, :]
    return omega_new, np.concatenate([Xs, X[:, fast]], axis=1)


def dense_modes(problem, *, vectors=True):
    """All 2n eigenpairs (both mirror halves), in problem units.

    The dense work runs on rank 0 and is broadcast, so every rank holds the
    same eigenvalues; each keeps its own rows of the vectors.

    Returns
    -------
    omega : (2n,) complex
    X_local : (n_local, 2n) complex or None

    Collective on problem.comm.
    """
    M, B, K = problem.to_scipy()
    omega, X = on_root(problem.comm, lambda: _dense_rank0(M, B, K, vectors))
    if X is None:
        return omega, None
    r0, r1 = problem.ownership_range
    return omega, np.ascontiguousarray(X[r0:r1])


class DenseSolver(ModeSolver):
    """Every mode by LAPACK (:func:`dense_modes`); windows and targets select from them.

    For small and medium problems (O(n^3), rank 0, broadcast). Collective.
    """

    name = "dense"
    requests = (All, NearTarget, Window)
    skips_vectors = True

    def pairs(self, request, *, tol, vectors=True):
        """All 2n eigenpairs, whatever the request (finalize selects).

        With ``vectors=False`` the eigenvalues alone (vectors None).
        """
        omega, X = dense_modes(self.problem, vectors=vectors)
        return Pairs(omega, X, "dense", {}, complete=True)
