"""Undamped modes (K, M) by SLEPc, and the damped frequency each one predicts.

``undamped_modes`` solves ``K x = omega_0^2 M x`` (a Hermitian-definite
pencil: SLEPc EPS, GHEP, shift-and-invert at ``omega_0^2`` with MUMPS) for
the modes nearest a frequency: the sparse counterpart of
``QuadraticEigenproblem.undamped_frequencies``. ``damped_estimate`` turns an
undamped pair into a guess of the damped mode it continues into: the root of
the scalar quadratic ``m w^2 + i b w - k = 0`` (``m = x^T M x``, ``b = x^T B x``,
``k = x^T K x``) with Re w >= 0, exact when x is also an eigenvector of B (e.g.
proportional damping, PHYSICS.md 5) and first order in B otherwise. Good
targets and starting points for the damped solve (a shift on the cloud of
damped modes, not on the real axis above it, converges in a few restarts).
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.linalg as sla
from mpi4py import MPI

from .._mpi import check_agree, collective, release
from .._petsc import PETSc, SLEPc
from ..errors import ConvergenceError, InputError
from ..problem import as_problem
from ._checks import tolerance
from ._slepc import factor_defaults, setup_error, targeted_eps
from .options import OptionsManager
from .refine import local_dense

__all__ = ["undamped_modes", "damped_estimate"]


@collective("undamped_modes")
def undamped_modes(problem, *, nev, target, tol=1e-10, options_prefix="gs_modes_undamped_",
                   solver_parameters=None):
    """The ``nev`` undamped modes with omega_0 nearest ``target`` (rad/s).

    ``problem``: a QuadraticEigenproblem or a LinearModel (its damping is ignored).

    Returns
    -------
    omega0 : (nev,) float, rad/s, ascending: the nev nearest the target among the
        converged pairs
    X_local : (n_local, nev) complex, M-orthonormal columns (local rows)

    Collective on problem.comm.
    """
    check_agree(getattr(problem, "comm", None), "undamped_modes",
                nev=nev, target=target, tol=tol, options_prefix=options_prefix,
                solver_parameters=solver_parameters)
    problem = as_problem(problem)
    if isinstance(nev, bool) or not isinstance(nev, numbers.Integral) \
            or not 1 <= nev <= problem.n:
        raise InputError(f"nev must be in [1, n = {problem.n}], got {nev!r}")
    nev = int(nev)
    if isinstance(target, bool) or not isinstance(target, numbers.Real) \
            or not (np.isfinite(target) and target >= 0):
        raise InputError(f"target must be a frequency >= 0 rad/s, got {target!r}")
    tolerance(tol)
    t = float(target) / problem.frequency_unit
    manager = OptionsManager(solver_parameters, options_prefix)
    nM, _, nK = problem.norms
    # SLEPc ranks by |omega^2 - t^2|, which favours modes below t: ask for more pairs
    # until the nev nearest in omega lie inside the omega-interval that the converged
    # ones are known to cover completely
    ask = nev
    while True:
        omega0, X, trusted = _solve_gep(problem, manager, ask, t, tol, nM, nK)
        d = np.abs(omega0 - t)
        order = np.argsort(d, kind="stable")
        if len(order) >= nev and (d[order[nev - 1]] <= trusted or len(order) >= problem.n):
            break
        if ask >= problem.n:
            raise ConvergenceError(
                f"undamped EPS: could not establish the {nev} modes nearest {target!r} rad/s")
        ask = min(2 * ask, problem.n)
    keep = order[:nev]
    keep = keep[np.argsort(omega0[keep], kind="stable")]
    return omega0[keep] * problem.frequency_unit, X[:, keep]


def _solve_gep(problem, manager, nev, t, tol, nM, nK):
    """Converged (omega_0, M-orthonormal X_local, trusted omega-radius about t). Collective."""
    # a shift exactly on a zero mode (t = 0 with rattlers) would make K - s M
    # singular: keep it a hair away
    s = t * t if t > 0 else -1e-8 * (nK / nM if nK > 0 else 1.0)
    _, X = gep_pairs(problem, manager, nev, s, tol)
    # Rayleigh-Ritz in the converged space: M-orthonormal vectors (SLEPc returns
    # unit 2-norm ones), multiple eigenvalues included
    mpi = problem.comm.tompi4py()
    Xm = local_dense(problem, X)
    G, H = (_gram(A, Xm, X, mpi) for A in (problem.M, problem.K))
    Xm.destroy()
    w2, C = sla.eigh(H, G)
    # the nev asked are the nev nearest t^2 in omega^2: every omega^2 within r2 of t^2
    # was found, i.e. every omega_0 in [sqrt(t^2 - r2), sqrt(t^2 + r2)]; when r2 >= t^2
    # that interval starts at 0, below which there is no omega_0 (K >= 0): only its
    # upper end bounds what is known (a target below the spectrum needs no second solve)
    r2 = float(np.sort(np.abs(w2 - t * t))[min(nev, len(w2)) - 1])
    upper = np.sqrt(t * t + r2) - t
    trusted = upper if r2 >= t * t else min(t - np.sqrt(t * t - r2), upper)
    return np.sqrt(np.clip(w2, 0.0, None)), X @ C, trusted


def gep_pairs(problem, manager, nev, shift, tol, *, purify=True):
    """The converged pairs of ``K x = w2 M x`` nearest ``shift`` (problem units, omega_0^2).

    SLEPc EPS, GHEP, Krylov-Schur with shift-and-invert by MUMPS
    (:func:`~granslepc.modes._slepc.targeted_eps`), options under ``manager.prefix``.
    ``purify=False`` skips SLEPc's extra solve per eigenvector (M is definite here).

    Returns
    -------
    w2 : (nconv,) float
        SLEPc's eigenvalues, ordered as it returned them.
    X_local : (n_local, nconv) complex
        Local rows of the vectors (unit 2-norm).

    Raises InputError if ``K - shift M`` cannot be factored (the shift is an
    eigenvalue), ConvergenceError if fewer than nev pairs converged. Collective.
    """
    fu2 = problem.frequency_unit ** 2
    eps = SLEPc.EPS().create(problem.comm)
    try:
        eps.setOptionsPrefix(manager.prefix)
        eps.setOperators(problem.K, problem.M)
        eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
        targeted_eps(eps, nev=nev, ncv_max=problem.n, tol=tol, target=shift)
        eps.setPurify(purify)
        with manager.inserted_options(check=True, defaults=factor_defaults(problem.n)):
            eps.setFromOptions()
            try:
                eps.setUp()
            except PETSc.Error as exc:
                raise setup_error(
                    exc, f"the factorization of K - omega^2 M at omega^2 = "
                    f"{shift * fu2:.6g} (rad/s)^2 failed: the target is (numerically) an "
                    "undamped frequency; move it slightly", manager.prefix) from None
            eps.solve()
        nconv = eps.getConverged()
        if nconv < nev:
            raise ConvergenceError(
                f"undamped EPS converged {nconv} of {nev} pairs near omega^2 = "
                f"{shift * fu2:.6g} (rad/s)^2; raise -{manager.prefix}eps_max_it or "
                f"-{manager.prefix}eps_ncv")
        r0, r1 = problem.ownership_range
        X = np.empty((r1 - r0, nconv), complex)
        w2 = np.empty(nconv)
        xr = problem.M.createVecRight()
        for i in range(nconv):
            w2[i] = eps.getEigenpair(i, xr).real
            X[:, i] = xr.getArray()
        xr.destroy()
    finally:
        release(eps.destroy)
    return w2, X


def _gram(A, Xm, X_local, mpi):
    """X^H A X (k, k), Hermitian, from the distributed X. Collective."""
    Y = A.matMult(Xm)
    G = mpi.allreduce(X_local.conj().T @ np.array(Y.getDenseArray()))
    Y.destroy()
    return 0.5 * (G + G.conj().T)


def damped_estimate(problem, X_local) -> np.ndarray:
    """Root with Re w >= 0 of ``m w^2 + i b w - k = 0`` per column of X (rad/s).

    Overdamped columns (``b^2 > 4 m k``) give the root on the imaginary axis
    nearer the origin (the slow one, -i (b - sqrt(b^2 - 4mk)) / (2m)).
    Collective.
    """
    problem = as_problem(problem)
    X_local = np.asarray(X_local, complex)
    if X_local.ndim == 1:
        X_local = X_local[:, None]
    r0, r1 = problem.ownership_range
    wrong = X_local.ndim != 2 or X_local.shape[0] != r1 - r0
    if problem.comm.tompi4py().allreduce(wrong, op=MPI.LOR):  # raised on every rank
        raise InputError(f"X_local must have this rank's {r1 - r0} rows (n_local, k), got an "
                         f"array of shape {X_local.shape}")
    mpi = problem.comm.tompi4py()
    Xm = local_dense(problem, X_local)
    quad = []
    for A in (problem.M, problem.B, problem.K):
        Y = A.matMult(Xm)
        AX = np.array(Y.getDenseArray())
        Y.destroy()
        quad.append(mpi.allreduce(np.sum(np.conj(X_local) * AX, axis=0)).real)
    Xm.destroy()
    m, b, k = quad
    disc = 4 * m * k - b * b
    root = np.where(disc >= 0, np.sqrt(np.abs(disc)) - 1j * b,
                    -1j * (b - np.sqrt(np.abs(disc)))) / (2 * m)
    return root * problem.frequency_unit
