"""Zeros of det H(omega) by Newton's method, for small systems (the paper's Fig. 3 check).

``H(omega) = K - i omega B - omega^2 M`` (dense, n <= 2000). Newton on
``log det H``: ``d/domega log det H = tr(H^-1 H')``, ``H' = -i B - 2 omega M``, so

    omega <- omega - 1 / (tr(H^-1 H') - sum_j 1/(omega - omega_j)),

the sum deflating the zeros already found (``det H / prod (omega - omega_j)``),
so that different starting points cannot return the same zero twice.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..errors import ConvergenceError, InputError

__all__ = ["determinant_zeros"]


def determinant_zeros(problem, starts, *, tol=1e-10, max_it=500, deflate=True,
                      vectors=True, on_inaccurate="raise"):
    """One zero of det H per starting point (rad/s), refined by Newton on log det H.

    Parameters
    ----------
    problem : QuadraticEigenproblem
        Small (n <= 2000; dense LU per step).
    starts : array_like of complex
        Starting frequencies, rad/s (e.g. the undamped omega_n0 and their mirrors).
    tol : float
        As in :func:`solve_modes` (the backward error accepted for the pairs).
    max_it : int
        Newton steps per zero; stops when ``|step| <= 4 eps |omega|``, or when
        a step below ``1e-10 |omega|`` no longer halves (roundoff level).
    deflate : bool
        Divide out the zeros found so far.

    Returns
    -------
    ModeSet
        Method "determinant", full set (no mirror folding), vectors the
        null vectors of H (smallest right singular vector).

    Raises
    ------
    ConvergenceError
        A start does not converge within max_it (names the start).

    Collective on problem.comm (computed redundantly on every rank).
    """
    from .solve import finalize

    if problem.n > 2000:
        raise InputError(f"determinant_zeros is dense; n = {problem.n} > 2000")
    M, B, K = (A.toarray() for A in problem.to_scipy())
    fu = problem.frequency_unit
    found = []
    eps = np.finfo(float).eps
    for s in np.atleast_1d(np.asarray(starts, dtype=complex)) / fu:
        w = complex(s)
        prev = np.inf
        for _ in range(max_it):
            H = K - 1j * w * B - w * w * M
            Hp = -1j * B - 2 * w * M
            try:
                lu = sla.lu_factor(H, check_finite=False)
            except (ValueError, sla.LinAlgError):
                break  # exactly singular: w is a zero
            g = np.trace(sla.lu_solve(lu, Hp, check_finite=False))
            if deflate and found:
                g -= np.sum(1.0 / (w - np.asarray(found)))
            if not np.isfinite(g) or g == 0:
                break
            step = 1.0 / g
            w -= step
            if abs(step) <= 4 * eps * abs(w):
                break
            if abs(step) <= 1e-10 * abs(w) and abs(step) >= 0.5 * prev:
                break  # stagnation at roundoff level (no more quadratic decrease)
            prev = abs(step)
        else:
            raise ConvergenceError(f"Newton on det H from {s * fu:.6g} rad/s did not converge "
                                   f"in {max_it} steps; start closer to a zero")
        found.append(w)
    omega = np.array(found, dtype=complex)
    r0, r1 = problem.ownership_range
    X = np.empty((r1 - r0, len(omega)), complex)
    for j, w in enumerate(omega):
        _, _, vh = np.linalg.svd(K - 1j * w * B - w * w * M)
        X[:, j] = vh[-1].conj()[r0:r1]
    return finalize(problem, omega, X, method="determinant", tol=tol, vectors=vectors,
                    options={}, on_inaccurate=on_inaccurate, half=False)
