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

from .._mpi import check_agree, collective
from ..errors import ConvergenceError, InputError
from ..problem import as_problem
from ._checks import choice, flag, frequencies, positive_int, tolerance
from .finalize import finalize
from .requests import All, Pairs, Starts
from .strategy import ModeSolver

__all__ = ["determinant_zeros", "DeterminantSolver", "DETERMINANT_MAX"]

#: The determinant method is dense (an LU of H per Newton step): n <= DETERMINANT_MAX.
DETERMINANT_MAX = 2000


class DeterminantSolver(ModeSolver):
    """One zero of det H per starting point, by Newton on log det H (dense, small n).

    ``max_it`` Newton steps per zero; ``deflate`` divides out the zeros found
    so far. No PETSc objects. Collective (computed redundantly on every rank).
    """

    name = "determinant"
    requests = (Starts,)

    def __init__(self, problem, *, max_it=500, deflate=True, **options):
        super().__init__(problem, **options)
        if problem.n > DETERMINANT_MAX:
            raise InputError(f"determinant_zeros is dense; n = {problem.n} > {DETERMINANT_MAX}")
        self.max_it, self.deflate = int(max_it), bool(deflate)

    def pairs(self, request, *, tol):
        """Newton from each of ``request.points`` (problem units)."""
        problem = self.problem
        M, B, K = (A.toarray() for A in problem.to_scipy())
        fu = problem.frequency_unit
        found = []
        eps = np.finfo(float).eps
        for s in np.atleast_1d(np.asarray(request.points, dtype=complex)):
            found.append(_newton(M, B, K, complex(s), found if self.deflate else [],
                                 self.max_it, eps, fu))
        omega = np.array(found, dtype=complex)
        r0, r1 = problem.ownership_range
        X = np.empty((r1 - r0, len(omega)), complex)
        for j, w in enumerate(omega):
            _, _, vh = np.linalg.svd(K - 1j * w * B - w * w * M)
            X[:, j] = vh[-1].conj()[r0:r1]
        return Pairs(omega, X, "determinant", {})


def _newton(M, B, K, w, found, max_it, eps, fu):
    """A zero of det H from w (problem units), deflating ``found``."""
    s = w
    prev = np.inf
    for _ in range(max_it):
        H = K - 1j * w * B - w * w * M
        Hp = -1j * B - 2 * w * M
        try:
            lu = sla.lu_factor(H, check_finite=False)
        except (ValueError, sla.LinAlgError):
            return w  # exactly singular: w is a zero
        g = np.trace(sla.lu_solve(lu, Hp, check_finite=False))
        if found:
            g -= np.sum(1.0 / (w - np.asarray(found)))
        if not np.isfinite(g) or g == 0:
            return w
        step = 1.0 / g
        w -= step
        if abs(step) <= 4 * eps * abs(w):
            return w
        if abs(step) <= 1e-10 * abs(w) and abs(step) >= 0.5 * prev:
            return w  # stagnation at roundoff level (no more quadratic decrease)
        prev = abs(step)
    raise ConvergenceError(f"Newton on det H from {s * fu:.6g} rad/s did not converge "
                           f"in {max_it} steps; start closer to a zero")


@collective("determinant_zeros")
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
    check_agree(getattr(problem, "comm", None), "determinant_zeros",
                starts=starts, tol=tol, max_it=max_it, deflate=deflate, vectors=vectors,
                on_inaccurate=on_inaccurate)
    problem = as_problem(problem)
    points = tuple(frequencies("starts", starts) / problem.frequency_unit)
    max_it = positive_int("max_it", max_it)
    tolerance(tol)
    flag("vectors", vectors)
    flag("deflate", deflate)
    choice("on_inaccurate", on_inaccurate, ("raise", "flag"))
    with DeterminantSolver(problem, max_it=max_it, deflate=deflate) as solver:
        found = solver.pairs(Starts(points), tol=tol)
    return finalize(problem, found, All(), tol=tol, vectors=vectors,
                    on_inaccurate=on_inaccurate, half=False)
