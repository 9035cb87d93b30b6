"""Proportional damping ``B = xi K``: every mode from the undamped problem, no QEP solved.

With ``B = xi K`` an undamped pair ``K phi = omega_0^2 M phi`` is also an eigenvector
of the quadratic problem: ``P(omega) phi = (omega^2 + i xi omega_0^2 omega - omega_0^2) M phi``,
so each omega_0 gives the two roots of that scalar quadratic (PHYSICS.md 5). With
``a = xi omega_0 / 2``:

- ``a < 1`` (underdamped): ``omega = omega_0 (sqrt((1 - a)(1 + a)) - i a)`` in the
  Re omega >= 0 half (its mirror ``-conj(omega)`` in the other);
- ``a >= 1`` (overdamped): ``omega = -i omega_0 (a + sqrt(a^2 - 1))`` and
  ``-i omega_0 / (a + sqrt(a^2 - 1))``, both on the imaginary axis (equal at a = 1,
  the exceptional point, where they are listed twice, as LAPACK lists a double root);
- ``omega_0 = 0`` (a floppy motion): a zero mode, listed once with omega exactly 0.

The undamped problem is real symmetric and definite, half the size of any
linearization of the quadratic one. Two routes:

- dense (every mode, n <= ``PROPORTIONAL_DENSE_MAX``, or when the sparse route
  would need more than max(64, n/8) pairs, ``SPARSE_FRACTION``, and
  n <= counting.DENSE_MAX): LAPACK
  ``eigh`` (syevr) of ``M^-1/2 K M^-1/2`` (diagonal M) or of the pencil (K, M), on
  rank 0, broadcast, the vectors only of the omega_0^2 range the request needs;
  eigenvalues alone when no vectors are wanted;
- sparse (targets and windows of larger problems): SLEPc EPS, GHEP, shift-and-invert
  by MUMPS (:func:`~granslepc.modes.undamped.gep_pairs`), asked for more pairs
  until the answer is certain:

  - a window ``a <= Re omega <= b`` is exactly one or two omega_0^2 intervals
    (:func:`~granslepc.modes.counting.window_intervals`); each is covered when the
    nearest pairs to its centre reach past both its ends;
  - the ``nev`` modes nearest a target t: the undamped pairs nearest
    ``omega_0(t)^2 = |t^2 / (1 - i xi t)|`` cover an omega_0 interval completely,
    and every mode of an omega_0 outside it is at least a computed distance from t
    (:func:`outside_distance`, exact); the answer is certain once the nev-th nearest
    mode found is no farther than that.

The map is closed-form and exact; the frequencies are as accurate as the omega_0
(eigh: backward stable), and ``solve_modes`` still computes the backward error of
every quadratic pair (:mod:`granslepc.modes.refine`). Collective on problem.comm.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .._mpi import on_root
from ..errors import InputError
from . import counting
from .counting import window_intervals
from .finalize import accepted_error
from .options import OptionsManager
from .requests import All, NearTarget, Pairs, Window
from .strategy import ModeSolver
from .undamped import gep_pairs
from .zeros import ZERO_TOL, zero_scale

__all__ = ["ProportionalSolver", "proportional_roots", "outside_distance",
           "PROPORTIONAL_DENSE_MAX", "SPARSE_FRACTION"]

#: Targets and windows of problems up to this many dofs are served by a dense eigh
#: (a fraction of a second); larger ones by the sparse EPS.
PROPORTIONAL_DENSE_MAX = 600

#: The sparse route hands over to the dense one (n <= counting.DENSE_MAX) when it
#: needs more than max(64, SPARSE_FRACTION n) pairs: Krylov then costs more than eigh.
SPARSE_FRACTION = 0.125


def proportional_roots(w0, xi, zero=0.0):
    """The Re omega >= 0 roots of ``omega^2 + i xi w0^2 omega - w0^2 = 0`` per w0.

    Parameters
    ----------
    w0 : (k,) float
        Undamped frequencies >= 0 (problem units).
    xi : float
        ``B = xi K`` (problem time units), >= 0.
    zero : float
        w0 at or below it are zero modes (one root, exactly 0).

    Returns
    -------
    omega : (m,) complex
        One root per underdamped or zero w0, two per overdamped one, without
        cancellation (PHYSICS.md 5).
    source : (m,) int
        Index into w0 of each root.
    """
    w0 = np.asarray(w0, float)
    a = 0.5 * xi * w0
    isz = w0 <= zero
    under = (a < 1) & ~isz
    over = (a >= 1) & ~isz
    s = np.sqrt(np.abs((a - 1) * (a + 1)))
    parts = [(np.zeros(int(isz.sum()), complex), np.flatnonzero(isz)),
             (w0[under] * (s[under] - 1j * a[under]), np.flatnonzero(under)),
             (-1j * w0[over] * (a[over] + s[over]), np.flatnonzero(over)),
             (-1j * w0[over] / (a[over] + s[over]), np.flatnonzero(over))]
    return (np.concatenate([p[0] for p in parts]).astype(complex),
            np.concatenate([p[1] for p in parts]).astype(int))


def _gap(x, lo, hi):
    """Distance of x to the interval [lo, hi]."""
    return max(lo - x, 0.0, x - hi)


def _arc_distance(t, xi, p, q):
    """Least ``|omega(w0) - t|`` over underdamped ``w0`` in [p, q] (0 <= p <= q <= 2/xi).

    Underdamped modes lie on the circle ``|omega - c| = R``, ``c = -i/xi``, ``R = 1/xi``,
    their angle about c falling from pi/2 (w0 = 0) to -pi/2 (w0 = 2/xi); the distance
    from t to ``c + R e^(i phi)`` grows with ``|phi - phi_t|``, so it is least at the
    point of the arc nearest t's angle ``phi_t``. Exact.
    """
    R = 1.0 / xi
    c = -1j * R

    def angle(w):
        a = 0.5 * xi * w
        return np.arctan2(R - w * a, w * np.sqrt(max((1 - a) * (1 + a), 0.0)))

    def root(w):
        a = 0.5 * xi * w
        return w * (np.sqrt(max((1 - a) * (1 + a), 0.0)) - 1j * a)

    phi_t = np.angle(t - c)
    if angle(q) <= phi_t <= angle(p):
        return abs(abs(t - c) - R)
    return min(abs(root(p) - t), abs(root(q) - t))


def outside_distance(t, xi, lo, hi):
    """Least ``|omega - t|`` over every mode of every ``omega_0`` outside (lo, hi).

    ``t`` in the Re >= 0 half; problem units. Underdamped modes (omega_0 < 2/xi) lie
    on a circle (:func:`_arc_distance`); overdamped ones on the imaginary axis at
    ``-i y``, the fast root ``y = omega_0 (a + sqrt(a^2 - 1))`` rising from 2/xi, the
    slow one ``omega_0 / (a + sqrt(a^2 - 1))`` falling from 2/xi towards 1/xi, so each
    omega_0 range gives a segment of the axis. ``xi = 0``: every mode real,
    omega = omega_0. Exact (inf when every omega_0 is inside).
    """
    best = np.inf
    if xi == 0:
        for p, q in ((0.0, lo), (max(hi, 0.0), np.inf)):
            if p <= q:
                best = min(best, np.hypot(t.imag, _gap(t.real, p, q)))
        return best
    wc = 2.0 / xi

    def fast(w):
        a = 0.5 * xi * w
        # (a - 1)(a + 1) may round below 0 at w = 2/xi exactly
        return np.inf if w == np.inf else w * (a + np.sqrt(max((a - 1) * (a + 1), 0.0)))

    def slow(w):
        a = 0.5 * xi * w
        return 1.0 / xi if w == np.inf else w / (a + np.sqrt(max((a - 1) * (a + 1), 0.0)))

    for p, q in ((0.0, min(lo, wc)), (max(hi, 0.0), wc)):  # underdamped ranges
        if p <= q:
            best = min(best, _arc_distance(t, xi, p, q))
    for p, q in ((wc, lo), (max(hi, wc), np.inf)):  # overdamped ranges
        if p <= q:
            for y0, y1 in ((fast(p), fast(q)), (slow(q), slow(p))):
                best = min(best, np.hypot(t.real, _gap(-t.imag, y0, y1)))
    return best


def _dense_undamped(M, K, vectors, ranges=None):
    """omega_0^2 (ascending) and M-orthonormal vectors (or None), dense, one process.

    ``ranges``: a list of ``(lo, hi)`` omega_0^2 intervals whose pairs are wanted
    (LAPACK syevr's value range: only those vectors are formed); None: all.
    """
    d = M.diagonal()
    general = bool(np.any((M - sp.diags(d)).data))
    if general:
        A, Bm = K.toarray(), M.toarray()
    else:  # M^-1/2 K M^-1/2: a standard symmetric problem
        s = 1.0 / np.sqrt(d)
        A, Bm = (K.toarray() * s).T * s, None
    kw = dict(check_finite=False, driver=None if general else "evr")
    if not vectors:
        return sla.eigh(A, Bm, eigvals_only=True, **kw), None
    if ranges is None:
        parts = [sla.eigh(A, Bm, **kw)]
    else:
        parts = [sla.eigh(A, Bm, subset_by_value=(lo, hi), **kw) for lo, hi in ranges]
        if not parts:
            return np.zeros(0), np.zeros((A.shape[0], 0))
    w2 = np.concatenate([p[0] for p in parts])
    V = np.hstack([p[1] for p in parts])
    return w2, V if general else V * s[:, None]


class _TooMany(Exception):
    """The sparse route needs more pairs than the dense one costs."""


class ProportionalSolver(ModeSolver):
    """Modes of ``B = xi K`` from the undamped problem and the closed-form map (module doc).

    Serves every request but Starts, directly (a window is mapped to omega_0
    intervals, not marched). Needs ``problem.xi`` (detected by
    ``QuadraticEigenproblem.from_matrices`` or set by a proportional model). The
    sparse route's EPS takes the options prefix ``<prefix>undamped_``.
    Collective on problem.comm.
    """

    name = "proportional"
    requests = (All, NearTarget, Window)
    skips_vectors = True

    def __init__(self, problem, *, options_prefix="gs_modes_", solver_parameters=None):
        super().__init__(problem, options_prefix=options_prefix,
                         solver_parameters=solver_parameters)
        if problem.xi is None:
            raise InputError("method 'proportional' needs proportional damping B = xi K "
                             "(QuadraticEigenproblem.xi is None: B is not a multiple of K)")
        if problem.xi < 0:
            raise InputError(f"method 'proportional' needs xi >= 0, got B = {problem.xi!r} K")
        self.route = None

    def pairs(self, request, *, tol, vectors=True):
        """The quadratic pairs of the undamped ones the request needs (problem units)."""
        prob = self.problem
        zero = ZERO_TOL * zero_scale(prob)
        route = "dense" if isinstance(request, All) or prob.n <= PROPORTIONAL_DENSE_MAX \
            else "eps"
        if route == "eps":
            # more pairs than a fraction of n cost more by Krylov than by one dense eigh
            cap = max(64, int(SPARSE_FRACTION * prob.n)) if prob.n <= counting.DENSE_MAX \
                else prob.n
            try:
                w0, X = (self._window(request, tol, cap) if isinstance(request, Window)
                         else self._near(request, tol, zero, cap))
            except _TooMany:
                route = "dense"
            else:
                # eigenvalues alone: Krylov made the vectors anyway, but nothing of the
                # damped problem (residuals, the gathered vectors) is computed from them
                X = X if vectors else None
        if route == "dense":
            w0, X = self._dense(request, vectors, zero)
        omega, src = proportional_roots(w0, prob.xi, zero)
        if X is not None:
            X = X[:, src]
            norms = np.sqrt(prob.comm.tompi4py().allreduce(np.sum(np.abs(X) ** 2, axis=0)))
            X = X / norms[None, :]
        return Pairs(omega, X, f"proportional:{route}", {}, complete=True)

    def _dense(self, request, vectors, zero):
        """The omega_0 the request needs and (local rows of) their vectors (eigh, rank 0).

        All of them for All, the omega_0^2 range the request needs otherwise. Collective.
        """
        prob = self.problem
        M, _, K = prob.to_scipy()
        ranges = None
        if isinstance(request, Window):
            ranges = window_intervals(prob.xi, request.a, request.b)
        elif isinstance(request, NearTarget) and vectors:
            w2 = on_root(prob.comm, lambda: _dense_undamped(M, K, False)[0])
            w0 = np.sqrt(np.clip(w2, 0.0, None))
            omega, src = proportional_roots(w0, prob.xi, zero)
            near = src[request.select(omega)]
            lo, hi = w2[near].min(), w2[near].max()
            ranges = [(lo - 1e-12 * max(abs(lo), abs(hi)) - 1e-300, hi)]
        w2, V = on_root(prob.comm, lambda: _dense_undamped(M, K, vectors, ranges))
        w0 = np.sqrt(np.clip(w2, 0.0, None))
        if V is None:
            return w0, None
        r0, r1 = prob.ownership_range
        return w0, np.ascontiguousarray(V[r0:r1], dtype=complex)

    def _gep(self, nev, shift, tol):
        """``(w2, X, r2)``: the converged pairs near ``shift`` (omega_0^2, problem units).

        r2 is the radius within which every eigenvalue was found (the nev-th
        nearest). A shift on an eigenvalue is moved slightly. Collective.
        """
        prob = self.problem
        nM, _, nK = prob.norms
        scale = nK / nM if nK > 0 else 1.0
        sub = "undamped_"  # the EPS's options: <prefix>undamped_eps_..., as undamped_modes
        manager = OptionsManager({k[len(sub):]: v for k, v in self.options.parameters.items()
                                  if k.startswith(sub)}, self.options.prefix + sub)
        # a shift exactly at 0 would factor a singular K when zero modes exist
        shift = shift if shift > 0 else -1e-8 * scale
        for attempt in range(3):
            try:
                w2, X = gep_pairs(prob, manager, nev, shift, accepted_error(tol), purify=False)
                break
            except InputError:
                if attempt == 2:
                    raise
                shift += 1e-6 * (attempt + 1) * max(abs(shift), 1e-8 * scale)
        d = np.sort(np.abs(w2 - shift))
        return w2, X, float(d[nev - 1])

    def _window(self, request, tol, cap):
        """Every omega_0 in the window's omega_0^2 intervals (sparse EPS). Collective."""
        n = self.problem.n
        r0, r1 = self.problem.ownership_range
        found_w, found_x = [np.zeros(0)], [np.zeros((r1 - r0, 0), complex)]
        for lo2, hi2 in window_intervals(self.problem.xi, request.a, request.b):
            c2, h2 = 0.5 * (lo2 + hi2), 0.5 * (hi2 - lo2)
            ask = min(16, n)
            while True:
                w2, X, r2 = self._gep(ask, c2, tol)
                if r2 > h2 or ask >= n:
                    break  # every omega_0^2 within r2 > h2 of the centre was found
                ask = min(max(2 * ask, int(1.2 * ask * h2 / max(r2, 1e-300)) + 1), n)
                if ask > cap:
                    raise _TooMany
            keep = (w2 >= lo2) & (w2 <= hi2)
            found_w.append(np.sqrt(w2[keep]))
            found_x.append(X[:, keep])
        return np.concatenate(found_w), np.hstack(found_x)

    def _near(self, request, tol, zero, cap):
        """The omega_0 whose modes include the nev nearest the target (sparse EPS). Collective."""
        prob = self.problem
        xi, t, nev = prob.xi, complex(request.target), int(request.nev)
        t = -np.conj(t) if t.real < 0 else t
        c2 = float(abs(t * t / (1 - 1j * xi * t)))  # omega_0^2 of a mode at t
        # the nearest in omega_0^2 are not quite the nearest in omega: a margin spares
        # the second solve in most cases (N = 400, 50 modes on the cloud: 60 suffice)
        ask = min(int(1.2 * nev) + 4, prob.n)
        while True:
            w2, X, r2 = self._gep(ask, c2, tol)
            w0 = np.sqrt(np.clip(w2, 0.0, None))
            omega, _ = proportional_roots(w0, xi, zero)
            d = np.sort(np.abs(omega - t))
            # every omega_0^2 in (c2 - r2, c2 + r2) was found; none outside is nearer t
            # than outside_distance
            lo = np.sqrt(c2 - r2) if c2 > r2 else -1.0
            if ask >= prob.n or (len(d) >= nev and d[nev - 1] <= outside_distance(
                    t, xi, lo, np.sqrt(c2 + r2))):
                return w0, X
            ask = min(2 * ask, prob.n)
            if ask > cap:
                raise _TooMany
