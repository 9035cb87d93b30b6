"""Zero modes (floppy motions): each listed once, with omega = 0 and a null vector of K.

A mechanism (PHYSICS.md section 4) is a null vector x of K. When also B x = 0
(always for contact and proportional damping, whose C has K's projections),
omega = 0 is a double, defective eigenvalue of P (a Jordan block of the
linearization): eigensolvers return it as two values about sqrt(eps) apart,
with vectors of about that accuracy, and a dense solver's half set lists a
variable number of them. granslepc reports each zero mode once, counted in
``ModeSet.zero_modes``, as the limit of an underdamped mirror pair whose
frequency goes to 0: omega exactly 0, its vector from the null space of K.

The eigenvalues with ``|omega| <= ZERO_TOL sqrt(||K||_2 / ||M||_2)`` are
replaced by the null vectors of K that the undamped solver
(:func:`~granslepc.modes.undamped.undamped_modes`, shift-and-invert just below
0) finds among as many modes as there were such eigenvalues: every null vector
of K gives at least one eigenvalue at 0, so none is missed, and a Jordan pair
counts once. The vectors are M-orthonormal combinations, then scaled to unit
2-norm; their backward error at omega = 0 is ``||K x|| / (||K|| ||x||)``.
"""

from __future__ import annotations

import numpy as np

from .undamped import undamped_modes

__all__ = ["ZERO_TOL", "zero_scale", "zeros_once"]

#: |omega| <= ZERO_TOL sqrt(||K||/||M||) is a zero mode. The Jordan pair of a
#: floppy motion is computed ~sqrt(eps) = 1.5e-8 apart, far inside; the softest
#: genuine modes of the shipped packings are above 1e-3.
ZERO_TOL = 1e-6


def zero_scale(problem) -> float:
    """``sqrt(||K||_2 / ||M||_2)``: the frequency scale zero modes are measured against."""
    nM, _, nK = problem.norms
    return float(np.sqrt(nK / nM)) if nK > 0 else 1.0


def zeros_once(problem, omega, X):
    """``(omega, X)`` with the zero cluster replaced by one exact zero per null vector of K.

    Problem units; X local rows, or None (eigenvalues alone: the null vectors are
    still found, to count the zero modes, and then dropped). Collective on problem.comm.
    """
    omega = np.asarray(omega, complex)
    limit = ZERO_TOL * zero_scale(problem)
    zero = np.abs(omega) <= limit
    if not zero.any() or np.all(omega[zero] == 0):
        return omega, X  # none, or already listed once each (exact zeros)
    nev = min(int(zero.sum()), problem.n)
    w0, Z = undamped_modes(problem, nev=nev, target=0.0)
    null = w0 / problem.frequency_unit <= limit
    Z = np.asarray(Z)[:, null]
    norms = np.sqrt(problem.comm.tompi4py().allreduce(np.sum(np.abs(Z) ** 2, axis=0)))
    Z = Z / norms[None, :]
    omega = np.concatenate([np.zeros(Z.shape[1], complex), omega[~zero]])
    return omega, None if X is None else np.hstack([Z, X[:, ~zero]])
