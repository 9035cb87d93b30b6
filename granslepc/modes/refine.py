"""Backward errors of eigenpairs and their Newton refinement.

The backward error of an approximate pair (w, x) of ``P(w) = w^2 M + i w B - K``
(Tisseur 2000, Thm. 1, with 2-norm weights) is

    eta(w, x) = ||P(w) x||_2 / ((|w|^2 ||M||_2 + |w| ||B||_2 + ||K||_2) ||x||_2),

the smallest relative perturbation of the coefficients, each measured in its
2-norm, that makes (w, x) exact. Everything here works on the rows a rank
owns; results are identical on every rank.
"""

from __future__ import annotations

import logging

import numpy as np
from mpi4py import MPI

from .._mpi import release
from .._petsc import PETSc
from .._roots import rayleigh_root
from ._slepc import DEFAULT_LU
from .modeset import AXIS_TOL

__all__ = ["backward_errors", "pair_errors", "refine_pairs", "local_dense"]

log = logging.getLogger(__name__)


def local_dense(problem, X_local: np.ndarray) -> PETSc.Mat:
    """A distributed dense Mat whose local rows are X_local (n_local, k)."""
    n = problem.n
    r0, r1 = problem.ownership_range
    k = X_local.shape[1]
    X = np.asfortranarray(X_local, dtype=PETSc.ScalarType)
    mat = PETSc.Mat().createDense(size=((r1 - r0, n), (PETSc.DECIDE, k)), array=X,
                                  comm=problem.comm)
    mat.assemble()
    return mat


def _apply(A: PETSc.Mat, X: PETSc.Mat) -> np.ndarray:
    Y = A.matMult(X)
    out = np.array(Y.getDenseArray())
    Y.destroy()
    return out


def pair_errors(problem, omega: np.ndarray, X_local: np.ndarray):
    """Backward error eta and condition number kappa of each pair, (k,) each. Collective.

    ``kappa = (|w|^2 ||M|| + |w| ||B|| + ||K||) ||x||^2 / (|w| |x^T P'(w) x|)``
    (Tisseur 2000, Thm. 5; the left eigenvector is conj(x) because M, B, K are
    symmetric), so that ``|dw| / |w| <= kappa eta`` to first order.

    Parameters
    ----------
    problem : QuadraticEigenproblem
    omega : (k,) complex
        Eigenvalues in problem units.
    X_local : (n_local, k) complex
        Local rows of the eigenvectors.
    """
    omega = np.asarray(omega, dtype=complex)
    if len(omega) == 0:
        return np.zeros(0), np.zeros(0)
    mpi = problem.comm.tompi4py()
    X = local_dense(problem, X_local)
    MX, BX, KX = (_apply(A, X) for A in (problem.M, problem.B, problem.K))
    X.destroy()
    R = MX * omega**2 + BX * (1j * omega) - KX
    rn = np.sqrt(mpi.allreduce(np.sum(np.abs(R) ** 2, axis=0)))
    xx = mpi.allreduce(np.sum(np.abs(X_local) ** 2, axis=0))
    xpx = mpi.allreduce(np.sum(X_local * (MX * (2 * omega) + 1j * BX), axis=0))
    nM, nB, nK = problem.norms
    aw = np.abs(omega)
    weight = aw**2 * nM + aw * nB + nK
    eta = rn / (weight * np.sqrt(xx))
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = weight * xx / (aw * np.abs(xpx))
    kappa[~np.isfinite(kappa)] = np.inf
    return eta, kappa


def backward_errors(problem, omega: np.ndarray, X_local: np.ndarray) -> np.ndarray:
    """Backward error eta (module docstring) of each pair, (k,). Collective."""
    return pair_errors(problem, omega, X_local)[0]


def _rayleigh(problem, w, x_local, mpi):
    """Root nearest w of ``x^T P(z) x = 0`` (complex-symmetric Rayleigh functional)."""
    X = local_dense(problem, x_local[:, None])
    m, b, k = (complex(mpi.allreduce(np.sum(x_local * _apply(A, X)[:, 0]))) for A in
               (problem.M, problem.B, problem.K))
    X.destroy()
    # x^T M x ~ 0: w is kept (inverse iteration only)
    return complex(rayleigh_root(m, b, k, complex(w)))


def refine_pairs(problem, omega, X_local, *, target, max_it=6, which=None, rtol=None,
                 options_prefix="gs_modes_refine_", keep_side=False):
    """Newton-type refinement of inaccurate pairs.

    Refined are the pairs whose backward error exceeds ``target`` or whose
    first-order relative error bound ``kappa eta`` exceeds ``rtol``.

    Each step: w <- root nearest w of the complex-symmetric Rayleigh functional
    ``x^T P(w) x = 0`` (M, B, K symmetric, so the left eigenvector is conj(x)),
    then one step of nonlinear inverse iteration ``x <- P(w)^-1 P'(w) x`` with an
    LU of P(w) (MUMPS, which pivots). Locally cubic for simple eigenvalues. The
    KSP takes the options prefix ``options_prefix`` (``-gs_modes_refine_pc_type``...).

    ``keep_side``: no pair is moved across the imaginary-axis test ``|Re w| <=
    AXIS_TOL |w|``. For a complete set (every eigenvalue once, both halves, as
    LAPACK gives them, axis eigenvalues exactly on it) the fold has decided which
    pairs stand for two eigenvalues (off the axis, with their mirror image) and
    which for one; at an exceptional point, where the computed pair lies sqrt(eps)
    apart off the axis, a Rayleigh iterate can land on it and the set would lose
    an eigenvalue. Without it (a Krylov solver's pairs, where an axis eigenvalue
    can come slightly off the axis) a refinement may put a pair on the axis.

    Returns
    -------
    omega, X_local, eta, kappa : refined copies (the other pairs untouched).

    Collective on problem.comm.
    """
    omega = np.array(omega, dtype=complex)
    X_local = np.array(X_local, dtype=complex)
    eta, kappa = pair_errors(problem, omega, X_local)

    def good(e, k):
        return e <= target and (rtol is None or k * e <= rtol)

    if which is None:
        todo = np.flatnonzero([not good(e, k) for e, k in zip(eta, kappa, strict=True)])
    else:
        todo = np.asarray(which)
    if len(todo) == 0:
        return omega, X_local, eta, kappa
    mpi = problem.comm.tompi4py()
    log.info("refining %d pair(s) with backward error above %.1e", len(todo), target)
    ksp = PETSc.KSP().create(problem.comm)
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc = ksp.getPC()
    pc.setType(PETSc.PC.Type.LU)
    # MUMPS also serially: P(w) is nearly singular by design and PETSc's own LU
    # does not pivot
    pc.setFactorSolverType(DEFAULT_LU)
    ksp.setOptionsPrefix(options_prefix)
    ksp.setFromOptions()
    try:
        for j in todo:
            _refine_one(problem, ksp, j, omega, X_local, eta, kappa, max_it, good, mpi,
                        keep_side)
    finally:
        release(ksp.destroy)
    return omega, X_local, eta, kappa


def _on_axis(w) -> bool:
    return abs(w.real) <= AXIS_TOL * abs(w)


def _refine_one(problem, ksp, j, omega, X_local, eta, kappa, max_it, good, mpi, keep_side):
    """Refine pair j in place (the best iterate is kept). Collective.

    With ``keep_side`` only iterates on the pair's side of the axis test count.
    """
    w, x = omega[j], X_local[:, j].copy()
    axis = _on_axis(w)
    best = (eta[j], w, x.copy(), kappa[j])
    for _ in range(max_it):
        w = _rayleigh(problem, w, x, mpi)
        e, k = (v[0] for v in pair_errors(problem, np.array([w]), x[:, None]))
        if e < best[0] and (not keep_side or _on_axis(w) == axis):
            best = (e, w, x.copy(), k)
        if good(e, k):
            break
        y = _inverse_step(problem, ksp, w, x)
        # every rank must take the same branch, or one would wait in the next allreduce
        if not mpi.allreduce(y is not None, op=MPI.LAND):
            break  # P(w) (numerically) singular: w is as good as it gets
        ny = np.sqrt(mpi.allreduce(np.sum(np.abs(y) ** 2)))
        if not np.isfinite(ny) or ny == 0:
            break
        x = y / ny
    eta[j], omega[j], X_local[:, j], kappa[j] = best


def _inverse_step(problem, ksp, w, x):
    """Local rows of ``P(w)^-1 P'(w) x``, or None when the solve fails. Collective."""
    P = problem.evaluate(w)
    D = problem.derivative(w)
    rhs, sol = D.createVecs()
    xv = D.createVecRight()
    try:
        ksp.setOperators(P)
        xv.setArray(x)
        D.mult(xv, rhs)
        try:
            ksp.solve(rhs, sol)
        except PETSc.Error:
            return None
        if ksp.getConvergedReason() < 0:
            return None
        return sol.getArray().copy()
    finally:
        release(*(obj.destroy for obj in (P, D, rhs, sol, xv)))
