"""All modes by LAPACK on a scaled real linearization (small and medium problems).

With ``omega = i lambda`` the problem is the real symmetric
``Q(lambda) = lambda^2 M + lambda B + K``. Congruence with ``M^-1/2``
(``L^-1 . L^-T``, ``M = L L^T``, for a non-diagonal M) turns it into
``lambda^2 I + lambda B~ + K~``; the frequency scale ``gamma = sqrt(||K~||)``
(Fan, Lin and Van Dooren 2004: ``lambda = gamma mu``) makes the coefficients of
``mu^2 I + mu B~/gamma + K~/gamma^2`` of order one, which is what keeps the
backward errors at roundoff level when the SI coefficients span ten orders of
magnitude. The companion matrix ``[[0, I], [-K^, -B^]]`` (2n x 2n, real) is
then solved by LAPACK ``dgeev``: real arithmetic, a standard (not generalized)
problem. Eigenvectors come from the block of the state vector ``[x, mu x]``
with the larger weight (Higham, Li and Tisseur 2007).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .._mpi import on_root
from .requests import All, NearTarget, Pairs, Window
from .strategy import ModeSolver

__all__ = ["dense_modes", "DenseSolver", "DENSE_AUTO_MAX"]

#: method="auto" solves problems with at most this many dofs densely.
DENSE_AUTO_MAX = 200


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
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Kt / gamma**2
    A[n:, n:] = -Bt / gamma
    del Kt, Bt
    if vectors:
        mu, V = sla.eig(A, check_finite=False, overwrite_a=True)
    else:
        mu = sla.eigvals(A, check_finite=False, overwrite_a=True)
        return 1j * gamma * mu, None
    top, bot = V[:n], V[n:]
    use_bot = np.abs(mu) > 1
    X = np.where(use_bot[None, :], bot / np.where(mu == 0, 1, mu)[None, :], top)
    if diagonal:
        X = X * s[:, None]
    else:
        X = sla.solve_triangular(L.T, X, lower=False)
    X /= np.linalg.norm(X, axis=0)[None, :]
    return 1j * gamma * mu, X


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

    def pairs(self, request, *, tol):
        """All 2n eigenpairs, whatever the request (finalize selects)."""
        omega, X = dense_modes(self.problem, vectors=True)
        return Pairs(omega, X, "dense", {}, complete=True)
