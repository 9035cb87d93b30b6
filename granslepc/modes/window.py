"""Every mode with ``a <= Re omega <= b``: the window driver and its independent count.

A strategy that returns all modes (the dense path) is asked once; one that
finds modes near a shift (the PEP, the state-space EPS) gets shifts marched
across the window (:func:`march`). Either way the modes found are checked
against an independent count (:func:`count_window`, from
:mod:`granslepc.modes.counting`), carried by the ModeSet as a frozen
:class:`~granslepc.modes.modeset.WindowCount`. A marching solve whose count
disagrees is repeated with twice the pairs per shift (three rounds at most);
a count that cannot be resolved (an eigenvalue on the window's edge, or many
overdamped modes beside its left edge) ends the rounds early when the dense
path may take over (``fallback``). An empty window raises InputError, with a
proof when every mode is overdamped.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from .._mpi import on_root
from ..errors import AccuracyError, InputError
from . import counting
from .finalize import finalize, full_set, merge_duplicates, to_half
from .modeset import WindowCount
from .requests import NearTarget, Pairs, Window

__all__ = ["solve_window", "count_window", "march", "WINDOW_COUNTS"]

log = logging.getLogger(__name__)

#: How a window's modes are counted: "auto" (inertia for proportional damping with
#: n <= counting.DENSE_MAX, else contour), "inertia", "contour", "none" (unverified).
WINDOW_COUNTS = ("auto", "inertia", "contour", "none")


def count_window(problem, window: Window, how: str, known=None) -> WindowCount | None:
    """Independent count of the modes with Re omega in the window (problem units).

    ``known``: computed eigenvalues (the full set, each once) that smooth the
    contour's phase (:func:`full_set` of a half set). An unresolved contour count
    gives ``WindowCount(count=None)``. None for ``how="none"``. Collective (rank 0
    counts; its result or error reaches every rank).
    """
    if how == "none":
        return None
    if how == "auto":
        how = "inertia" if problem.xi is not None and problem.n <= counting.DENSE_MAX else "contour"
    if how == "inertia" and problem.xi is None:
        raise InputError("window_count 'inertia' needs proportional damping (B = xi K)")
    M, B, K = problem.to_scipy()
    depth = problem.depth_bound(window.a) if how == "contour" else None

    def work():
        if how == "inertia":
            return counting.inertia_count(M, K, problem.xi, window.a, window.b)
        try:
            return counting.contour_count(M, B, K, window.a, window.b, depth, known=known)
        except counting.Unresolved as exc:
            if known is None:
                raise
            log.info("%s", exc)
            return None  # unresolved: the list is incomplete (or a mode on the edge)

    return WindowCount(method=how, count=on_root(problem.comm, work))


class _Check:
    """Counts of one window solve; the overdamped certificate is computed at most once."""

    def __init__(self, problem, window, how):
        self.problem, self.window, self.how = problem, window, how
        self._certificate = None

    def __call__(self, ms, known, shifts=None):
        """``ms`` with its WindowCount; raises InputError for an empty window."""
        fu, w = self.problem.frequency_unit, self.window
        where = f"the window [{w.a * fu:.6g}, {w.b * fu:.6g}] rad/s"
        if len(ms) == 0 and self.how != "none":
            if self._certificate is None:
                self._certificate = (counting.certify_overdamped(self.problem),)
            mu = self._certificate[0]
            if mu is not None:
                raise InputError(
                    f"{where} holds no mode: every mode is overdamped (Re omega = 0), "
                    "certified by a negative definite mu^2 M + mu B + K at mu = "
                    f"{mu * fu:.6g} 1/s; lower the damping or ask for modes near a target "
                    "on the imaginary axis")
        count = count_window(self.problem, w, self.how, known)
        if len(ms) == 0 and (count is None or count.count == 0):
            said = "" if count is None else f" (independent {count.method} count)"
            raise InputError(f"{where} holds no mode{said}; widen it")
        if count is not None:
            count = replace(count, found=len(ms), shifts=shifts)
        return ms._replace(count=count)


def _solve_away(solver, sigma, nev, tol, width):
    """Pairs at sigma, the shift moved slightly if P(sigma) is singular.

    A shift on a mode (e.g. an undamped mode on the real axis) is moved off it:
    shifts are kept away from eigenvalues.
    """
    for k in range(4):
        try:
            return solver.pairs(NearTarget(sigma, nev), tol=tol)
        except InputError as exc:
            if "singular" not in str(exc) or k == 3:
                raise
            sigma = sigma + 1e-3 * width * (0.5 - 0.5j) * (k + 1)
            log.info("window shift moved to %s, away from an eigenvalue", sigma)


def march(solver, problem, window: Window, tol, nev_shift, rounds=3):
    """March shifts across the window; yield ``(Pairs, shifts)`` found so far per round.

    A shift sigma with nev pairs trusts the disk |w - sigma| < r (r: distance of
    the nev-th nearest). Shifts sit in the middle of the band of Im omega seen
    so far, of height H (plus a margin); a disk covers the band over a width
    2 sqrt(r^2 - H^2/4), the step to the next shift. When r is too small for
    the band, the shift is redone with twice the pairs. Each round that the
    count rejects doubles the pairs per shift; the second covers Im omega from 0
    down to twice the deepest seen, the third the whole strip
    ``-D <= Im omega <= 0`` in which modes can lie (D: ``problem.depth_bound(a)``).
    Problem units. Collective.
    """
    a, b = window.a, window.b
    ws, Xs = [], []
    n2 = 2 * problem.n
    depth = problem.depth_bound(a)
    seen_lo = None
    method, options = "", {}
    for round_ in range(rounds):
        sigma = complex(a, 0.0)
        lo_im, hi_im = None, None
        if round_ == 1 and seen_lo is not None:
            # the count said modes are missing: cover from the real axis down to twice
            # the deepest Im omega seen
            lo_im, hi_im = max(2 * seen_lo, -depth), 0.0
            sigma = complex(a, 0.5 * lo_im)
        elif round_ > 0:
            # still missing: cover the whole strip that can hold modes,
            # -depth <= Im omega <= 0 (QuadraticEigenproblem.depth_bound)
            lo_im, hi_im = -depth, 0.0
            sigma = complex(a, 0.5 * lo_im)
        shifts = 0
        nev = nev_shift
        while True:
            found = _solve_away(solver, sigma, min(nev, n2), tol, b - a)
            method, options = found.method, found.options
            w, X = to_half(found.omega, found.vectors)
            ws.append(w)
            Xs.append(X)
            shifts += 1
            d = np.sort(np.abs(w - sigma))
            r = d[min(nev, len(d)) - 1]
            # the band is that of the modes off the imaginary axis: overdamped modes
            # (Re omega = 0) are outside every window, and in a heavily damped
            # problem they are the nearest to the shift and spread far down
            ims = w.imag[(np.abs(w - sigma) <= r) & (w.real > 0)]
            if len(ims) == 0:
                ims = np.array([sigma.imag])
            lo_im = ims.min() if lo_im is None else min(lo_im, ims.min())
            hi_im = ims.max() if hi_im is None else max(hi_im, ims.max())
            height = 1.5 * (hi_im - lo_im) + 1e-12 * abs(sigma)
            if r < 0.6 * height and nev < n2:
                nev = min(2 * nev, n2)  # the disk is too small for the band: redo
                continue
            half_width = np.sqrt(max(r * r - 0.25 * height * height, 0.0))
            if sigma.real + half_width >= b or nev >= n2:
                break
            sigma = complex(sigma.real + 1.8 * half_width, 0.5 * (lo_im + hi_im))
        seen_lo = lo_im if seen_lo is None else min(seen_lo, lo_im)
        yield Pairs(np.concatenate(ws), np.hstack(Xs), method, options), shifts
        nev_shift *= 2


def solve_window(solver, problem, window: Window, *, tol, vectors, on_inaccurate, window_nev,
                 window_count, fallback=None, provenance=None, errors=True):
    """Every mode in ``window`` (problem units) with ``solver``, checked by the count.

    ``fallback``: a callable giving the ModeSet by another route (the dense
    path) when the count of a marching solve cannot be resolved, or None (then
    that raises AccuracyError). ``errors=False`` (with ``vectors=False``):
    eigenvalues alone where the solver can skip the vectors; otherwise the
    backward errors are computed from the vectors, kept or not. Collective.
    """
    check = _Check(problem, window, window_count)
    fu = problem.frequency_unit
    where = f"window [{window.a * fu:.6g}, {window.b * fu:.6g}] rad/s"
    done = dict(tol=tol, vectors=vectors, on_inaccurate=on_inaccurate, provenance=provenance)
    if Window in type(solver).requests:
        values = {"vectors": False} \
            if not vectors and not errors and getattr(solver, "skips_vectors", False) else {}
        pairs = solver.pairs(window, tol=tol, **values)
        ms = check(finalize(problem, pairs, window, **done), pairs.omega)
        if ms.count is not None and not ms.count.agrees():
            said = ("could not be resolved; move the window ends slightly"
                    if not ms.count.resolved else f"is {ms.count.count}")
            raise AccuracyError(f"{where}: the {pairs.method} path found {len(ms)} modes but the "
                                f"{ms.count.method} count {said}")
        return ms
    for round_, (pairs, shifts) in enumerate(march(solver, problem, window, tol, window_nev)):
        omega, X = merge_duplicates(problem, pairs.omega, pairs.vectors, tol)
        ms = check(finalize(problem, replace(pairs, omega=omega, vectors=X), window, **done),
                   full_set(omega), shifts)
        if ms.count is None or ms.count.agrees():
            return ms
        if not ms.count.resolved and (fallback is not None or round_ >= 1):
            # the count's point budget ran out: an eigenvalue near the window's edge, or
            # many overdamped modes beside its left edge. One more round with more pairs
            # (modes missing from the list also cost points), unless the dense path can
            # take over now
            break
        log.info("window: %d modes found, count %s; more pairs per shift", len(ms),
                 ms.count.count)
    if not ms.count.resolved and fallback is not None:
        log.warning("%s: the independent count of the %s's %d modes could not be resolved; "
                    "solving densely (n = %d)", where, pairs.method, len(ms), problem.n)
        return fallback()
    said = "could not be resolved" if not ms.count.resolved else f"is {ms.count.count}"
    advice = (f"raise window_nev (now {window_nev}) or move the window ends" if
              ms.count.resolved else "move the window ends slightly, or use method='dense'" if
              problem.n <= DENSE_FALLBACK_MAX else "move the window ends slightly or raise "
              f"window_nev (now {window_nev}); window_count='none' accepts the modes unverified")
    raise AccuracyError(f"{where}: found {len(ms)} modes but the {ms.count.method} count "
                        f"{said}; {advice}")


#: A window whose independent count cannot be resolved is solved densely by
#: method="auto" up to this many dofs (N = 400 frictional, n = 2400: about 25 s).
DENSE_FALLBACK_MAX = 3000
