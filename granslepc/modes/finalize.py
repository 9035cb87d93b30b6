"""From a strategy's raw eigenpairs to a checked ModeSet: fold, merge, select, refine, package.

Every mode solver returns :class:`~granslepc.modes.requests.Pairs` (problem
units, either mirror half, duplicates possible); :func:`finalize` turns them
into a :class:`~granslepc.modes.modeset.ModeSet`:

1. fold to the Re omega >= 0 half (:func:`to_half`), each mirror pair once;
2. merge duplicates (:func:`merge_duplicates`: the same eigenvalue found twice,
   e.g. by two shifts), keeping as many vectors as a multiple eigenvalue's
   eigenspace has;
3. keep what the request asked for (``request.select``);
3b. list each zero mode once, with omega = 0 and a null vector of K
   (:mod:`granslepc.modes.zeros`);
4. refine every pair whose backward error misses :func:`accepted_error` (or
   whose bound ``kappa eta`` misses tol) by Newton steps, then raise
   :class:`AccuracyError` or flag what still misses it.

A strategy that returned eigenvalues alone (``errors=False``; a complete set)
skips step 4: the ModeSet's ``backward_error`` and ``condition`` are NaN and its
provenance says ``"backward_error": NOT_COMPUTED``.

A leaf of :mod:`granslepc.modes`: it imports no strategy.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import AccuracyError
from ..problem import as_problem
from .modeset import AXIS_TOL, ModeSet
from .refine import refine_pairs
from .zeros import ZERO_TOL, zero_scale, zeros_once

__all__ = ["accepted_error", "NOT_COMPUTED", "as_problem", "to_half", "full_set",
           "merge_duplicates", "fold", "finalize", "ZERO_TOL"]

log = logging.getLogger(__name__)

_EPS = np.finfo(float).eps


#: The provenance's "backward_error" entry of a ModeSet computed without vectors.
NOT_COMPUTED = ("not computed: eigenvalues alone (errors=False, a dense or proportional "
                "strategy); backward_error and condition are NaN")


def accepted_error(tol: float) -> float:
    """The backward error every returned pair must meet at tolerance ``tol``.

    ``max(tol / 100, 64 eps)``: two digits below tol, so that ``kappa eta <= tol``
    for condition numbers up to 100; never below what roundoff allows.
    """
    return max(tol / 100.0, 64 * _EPS)


def to_half(omega, X):
    """Map every mode with Re omega < 0 to its mirror ``-conj(omega)``, vector conj(x)."""
    omega = np.array(omega, dtype=complex)
    neg = omega.real < -AXIS_TOL * np.abs(omega)
    omega[neg] = -np.conj(omega[neg])
    axis = np.abs(omega.real) <= AXIS_TOL * np.abs(omega)
    omega[axis] = 1j * omega[axis].imag
    if X is not None:
        X = np.array(X)
        X[:, neg] = np.conj(X[:, neg])
    return omega, X


def full_set(half):
    """Both mirror halves of a half set: ``-conj(w)`` added for every w off the imaginary axis.

    An eigenvalue on the axis is its own mirror image and stays single: listing it
    twice would give the contour count's deflated determinant a pole there.
    """
    half = np.asarray(half, complex)
    return np.concatenate([half, -np.conj(half[half.real > 0])])


def merge_duplicates(problem, omega, X, tol):
    """Drop pairs that repeat another.

    A pair repeats when its eigenvalue is within ``sqrt(tol)|w|`` of kept ones and
    its vector lies in their span (residual of the Gram projection < 1e-3).

    Multiple eigenvalues keep as many vectors as their eigenspace has. Collective.
    """
    if len(omega) == 0:
        return omega, X
    mpi = problem.comm.tompi4py()
    order = np.argsort(omega.real, kind="stable")
    omega, X = omega[order], X[:, order]
    rad = max(np.sqrt(tol), 1e-6) * np.maximum(np.abs(omega), 1e-300)
    keep = np.ones(len(omega), bool)
    i = 0
    while i < len(omega):
        j = i + 1
        while j < len(omega) and omega[j].real - omega[j - 1].real <= max(rad[j], rad[j - 1]):
            j += 1
        if j - i > 1:
            idx = np.arange(i, j)
            close = np.abs(omega[idx][:, None] - omega[idx][None, :]) <= np.maximum(
                rad[idx][:, None], rad[idx][None, :])
            G = mpi.allreduce(X[:, idx].conj().T @ X[:, idx])
            kept = []
            for a in range(len(idx)):
                near = [b for b in kept if close[a, b]]
                if near:
                    g = G[np.ix_(near, [a])]
                    Gn = G[np.ix_(near, near)]
                    res = G[a, a].real - (g.conj().T @ np.linalg.solve(Gn, g)).real.item()
                    if res < 1e-3 * G[a, a].real:
                        keep[idx[a]] = False
                        continue
                kept.append(a)
        i = j
    return omega[keep], X[:, keep]


def fold(problem, pairs, tol, half=True):
    """``(omega, X)``: each eigenvalue once, with its multiplicity, zero modes once each.

    A complete set (``pairs.complete``: every eigenvalue listed once, both halves,
    as LAPACK gives them) keeps the modes with Re omega > 0 and those on the
    imaginary axis, with no merging, so a multiple eigenvalue keeps every copy.
    Other sets are folded (:func:`to_half`) and merged (:func:`merge_duplicates`).
    Then the zero modes are listed once each (:func:`granslepc.modes.zeros.zeros_once`).
    Collective.
    """
    omega, X = pairs.omega, pairs.vectors
    if pairs.complete and half:
        w = np.asarray(omega, complex)
        axis = np.abs(w.real) <= AXIS_TOL * np.abs(w)
        keep = axis | (w.real > 0)
        omega = np.where(axis, 1j * w.imag, w)[keep]
        X = None if X is None else X[:, keep]
    elif X is None:
        raise ValueError(f"{pairs.method}: eigenvalues without vectors must be a complete set "
                         "(Pairs.complete), since merging duplicates needs the vectors")
    else:
        if half:
            omega, X = to_half(omega, X)
        omega, X = merge_duplicates(problem, omega, X, tol)
    return zeros_once(problem, omega, X)


def finalize(problem, pairs, request, *, tol, vectors=True, on_inaccurate="raise", half=True,
             count=None, provenance=None) -> ModeSet:
    """Fold, merge, select, refine and check ``pairs`` (problem units) into a ModeSet.

    Parameters
    ----------
    problem : QuadraticEigenproblem
    pairs : Pairs
        What a strategy found.
    request : NearTarget, Window, All or Starts
        Its ``select`` picks the modes to keep after folding and merging.
    tol : float
        Relative tolerance (:func:`accepted_error` is the backward error required).
    vectors : bool
        Keep the eigenvectors in the ModeSet.
    on_inaccurate : {"raise", "flag"}
    half : bool
        Fold to the Re omega >= 0 half (False: keep both halves as found).
    count : WindowCount, optional
    provenance : dict, optional

    Collective on problem.comm.
    """
    omega, X = fold(problem, pairs, tol, half)
    idx = request.select(omega)
    omega = omega[idx]
    target_eta = accepted_error(tol)
    if X is None:  # eigenvalues alone (vectors=False): no residual, nothing to refine
        eta = kappa = np.full(len(omega), np.nan)
        provenance = {**(provenance or {}), "backward_error": NOT_COMPUTED}
    else:
        omega, X, eta, kappa = refine_pairs(problem, omega, X[:, idx], target=target_eta,
                                            rtol=tol, keep_side=half and pairs.complete)
    # a NaN backward error (a pair whose residual could not be formed) is a miss, not a pass;
    # eigenvalues alone (X None) have none to check
    bad = np.zeros(len(omega), bool) if X is None else ~(eta <= target_eta)
    if np.any(bad) and on_inaccurate == "raise":
        worst = int(np.argmax(eta))
        raise AccuracyError(
            f"{int(bad.sum())} eigenpair(s) miss the backward error {target_eta:.1e} after "
            f"Newton refinement (worst {eta[worst]:.2e} at omega = "
            f"{omega[worst] * problem.frequency_unit:.6g} rad/s); pass on_inaccurate='flag' "
            "to get them flagged, or loosen tol")
    omega_n0 = None
    if problem.xi is not None:
        w0sq = omega**2 / (1 - 1j * problem.xi * omega)
        omega_n0 = np.sqrt(np.clip(w0sq.real, 0, None)) * problem.frequency_unit
    zero = int(np.sum(omega == 0))
    if zero:
        log.info("%d zero mode(s) (|omega| <= %.1e rad/s): rattlers or floppy motions",
                 zero, ZERO_TOL * zero_scale(problem) * problem.frequency_unit)
    return ModeSet(omega * problem.frequency_unit, X if vectors else None, eta,
                   frequency_unit=problem.frequency_unit, omega_n0=omega_n0,
                   method=pairs.method, options=pairs.options, flagged=bad, zero_modes=zero,
                   count=count, condition=kappa, ownership_range=problem.ownership_range,
                   comm=problem.comm, is_half=half, tol=tol, provenance=provenance)
