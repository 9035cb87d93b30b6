"""solve_modes: the complex normal modes of a quadratic eigenproblem, checked.

Three ways to ask (frequencies in SI rad/s):

- ``nev`` modes nearest a ``target``: SLEPc PEP, shift-and-invert at the target;
- every mode with ``a <= Re omega <= b`` (``window=(a, b)``, 0 < a < b):
  shifts marched across the window, duplicates merged, and an independent
  count (:mod:`granslepc.modes.counting`) that must agree;
- all modes: ``method="dense"`` (LAPACK on a scaled linearization), chosen by
  ``method="auto"`` when n <= DENSE_AUTO_MAX.

Every returned pair has backward error ``eta <= max(tol / 100, 64 eps)``
(:mod:`granslepc.modes.refine`). SLEPc itself is asked for that tolerance: a
Krylov method converges geometrically, so the extra digits cost a restart or
two, while refining a pair afterwards costs an LU per Newton step (on the
synthetic 1e4-grain problem, 50 pairs at SLEPc tol 1e-10 had eta up to 7e-12,
and each LU of P(w) there takes 4-6 s). Pairs that miss it after SLEPc, or whose
first-order relative error bound ``kappa eta`` (kappa: the eigenvalue's
condition number, ``ModeSet.condition``) exceeds ``tol``, are refined by Newton
steps. A pair that still misses the backward error raises
:class:`AccuracyError`, or is flagged when ``on_inaccurate="flag"``; a bound
``kappa eta`` above tol after refinement (ill-conditioned modes, e.g. near an
exceptional point xi = xi_c) is reported in ``ModeSet.error_bound``, not
raised, because no backward-stable method can do better.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import AccuracyError, InputError
from ..problem import QuadraticEigenproblem
from . import counting
from .dense import dense_modes
from .modeset import AXIS_TOL, ModeSet
from .options import OptionsManager
from .pep import PEPSolver
from .refine import refine_pairs

__all__ = ["solve_modes", "finalize", "DENSE_AUTO_MAX"]

log = logging.getLogger(__name__)

#: method="auto" solves problems with at most this many dofs densely.
DENSE_AUTO_MAX = 200
#: A window whose independent count cannot be resolved is solved densely by
#: method="auto" up to this many dofs (N = 400 frictional, n = 2400: about 25 s).
DENSE_FALLBACK_MAX = 3000
#: |omega| <= ZERO_TOL sqrt(||K||/||M||) counts as a zero mode. A double zero
#: (K x = B x = 0, a Jordan block) is computed to ~sqrt(eps) relative.
ZERO_TOL = 1e-6
_EPS = np.finfo(float).eps


def accepted_error(tol: float) -> float:
    """The backward error every returned pair must meet at tolerance ``tol``."""
    return max(tol / 100.0, 64 * _EPS)


def _as_problem(problem, comm):
    if not isinstance(problem, QuadraticEigenproblem):
        if hasattr(problem, "K") and hasattr(problem, "M") and hasattr(problem, "frequency_unit"):
            problem = QuadraticEigenproblem.from_model(problem)
        else:
            raise InputError("solve_modes needs a QuadraticEigenproblem (or a LinearModel), "
                             f"got {type(problem).__name__}")
    if comm is not None:
        from mpi4py import MPI
        mine = problem.comm.tompi4py()
        other = comm.tompi4py() if hasattr(comm, "tompi4py") else comm
        if MPI.Comm.Compare(mine, other) not in (MPI.IDENT, MPI.CONGRUENT):
            raise InputError("comm differs from the communicator of the problem's matrices")
    return problem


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


def finalize(problem, omega, X, *, method, tol, vectors, options, on_inaccurate="raise",
             count=None, half=True, select=None):
    """Refine, check and package eigenpairs (problem units) into a ModeSet. Collective."""
    if on_inaccurate not in ("raise", "flag"):
        raise InputError("on_inaccurate must be 'raise' or 'flag'")
    if half:
        omega, X = to_half(omega, X)
    omega, X = merge_duplicates(problem, omega, X, tol)
    if select is not None:
        idx = select(omega)
        omega, X = omega[idx], X[:, idx]
    target_eta = accepted_error(tol)
    omega, X, eta, kappa = refine_pairs(problem, omega, X, target=target_eta, rtol=tol)
    bad = eta > target_eta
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
    nM, _, nK = problem.norms
    scale = np.sqrt(nK / nM) if nK > 0 else 1.0
    zero = int(np.sum(np.abs(omega) <= ZERO_TOL * scale))
    if zero:
        log.info("%d zero mode(s) (|omega| <= %.1e rad/s): rattlers or floppy motions",
                 zero, ZERO_TOL * scale * problem.frequency_unit)
    return ModeSet(omega * problem.frequency_unit, X if vectors else None, eta,
                   frequency_unit=problem.frequency_unit, omega_n0=omega_n0, method=method,
                   options=options, flagged=bad, zero_modes=zero, count=count, condition=kappa,
                   ownership_range=problem.ownership_range, comm=problem.comm,
                   is_half=half, tol=tol)


def full_set(half):
    """Both mirror halves of a half set: ``-conj(w)`` added for every w off the imaginary axis.

    An eigenvalue on the axis is its own mirror image and stays single: listing it
    twice would give the contour count's deflated determinant a pole there.
    """
    half = np.asarray(half, complex)
    return np.concatenate([half, -np.conj(half[half.real > 0])])


def _window_count(problem, a, b, how, known=None):
    """Independent count of the modes with Re omega in [a, b] (problem units).

    known: computed eigenvalues (the full set, each once) that smooth the contour's
    phase (:func:`full_set` of a half set).
    """
    if how == "none":
        return None
    M, B, K = problem.to_scipy()
    mpi = problem.comm.tompi4py()
    if how == "auto":
        how = "inertia" if problem.xi is not None and problem.n <= counting.DENSE_MAX else "contour"
    depth = problem.depth_bound(a) if how == "contour" else None
    result, error = None, None
    if mpi.rank == 0:
        try:
            if how == "inertia":
                if problem.xi is None:
                    raise InputError("window_count 'inertia' needs proportional damping")
                result = counting.inertia_count(M, K, problem.xi, a, b)
            elif how == "contour":
                try:
                    result = counting.contour_count(M, B, K, a, b, depth, known=known)
                except counting.Unresolved as exc:
                    if known is None:
                        raise
                    log.info("%s", exc)
                    result = -1  # unresolved: the list is incomplete (or a mode on the edge)
            else:
                raise InputError(f"window_count must be auto, inertia, contour or none, "
                                 f"not {how!r}")
        except Exception as exc:
            error = exc
    error = mpi.bcast(error, root=0)
    if error is not None:
        raise error
    return {"method": how, "count": mpi.bcast(result, root=0)}


def _overdamped(problem):
    """The shift mu (problem units) proving every mode overdamped, or None. Collective."""
    mpi = problem.comm.tompi4py()
    M, B, K = problem.to_scipy()
    mu, error = None, None
    if mpi.rank == 0:
        try:
            mu = counting.overdamped_shift(M, B, K)
        except Exception as exc:  # broadcast, so that every rank raises
            error = exc
    error = mpi.bcast(error, root=0)
    if error is not None:
        raise error
    return mpi.bcast(mu, root=0)


def _solve_away(solver, sigma, nev, tol, width):
    """Solve at sigma, moved slightly if P(sigma) is singular.

    A shift on a mode (e.g. an undamped mode on the real axis) is moved off it:
    shifts are kept away from eigenvalues.
    """
    for k in range(4):
        try:
            return solver.solve(sigma, nev, tol=tol)
        except InputError as exc:
            if "singular" not in str(exc) or k == 3:
                raise
            sigma = sigma + 1e-3 * width * (0.5 - 0.5j) * (k + 1)
            log.info("window shift moved to %s, away from an eigenvalue", sigma)


def _pep_window(solver, problem, a, b, tol, nev_shift, rounds=3):
    """March shifts across [a, b]; yield every converged pair found so far. Problem units.

    A shift sigma with nev pairs trusts the disk |w - sigma| < r (r: distance of
    the nev-th nearest). Shifts sit in the middle of the band of Im omega seen
    so far, of height H (plus a margin); a disk covers the band over a width
    2 sqrt(r^2 - H^2/4), the step to the next shift. When r is too small for
    the band, the shift is redone with twice the pairs. Each round that the
    count rejects doubles the pairs per shift; the second covers Im omega from 0
    down to twice the deepest seen, the third the whole strip
    ``-D <= Im omega <= 0`` in which modes can lie (D: ``problem.depth_bound(a)``).
    """
    ws, Xs = [], []
    n2 = 2 * problem.n
    depth = problem.depth_bound(a)
    seen_lo = None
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
            w, X = _solve_away(solver, sigma, min(nev, n2), accepted_error(tol), b - a)
            w, X = to_half(w, X)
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
        yield np.concatenate(ws), np.hstack(Xs), shifts
        nev_shift *= 2


def solve_modes(problem, *, nev=None, target=None, window=None, method="auto", tol=1e-10,
                vectors=True, comm=None, options_prefix="gs_modes_", solver_parameters=None,
                on_inaccurate="raise") -> ModeSet:
    """Complex normal modes of ``(omega^2 M + i omega B - K) x = 0``.

    Parameters
    ----------
    problem : QuadraticEigenproblem or LinearModel
    nev : int, optional
        Number of modes nearest ``target`` (Re omega >= 0 half).
    target : float or complex, optional
        Target frequency, rad/s (required with nev). A target with Re < 0 is
        replaced by its mirror.
    window : (float, float), optional
        ``(a, b)``, 0 < a < b, rad/s: every mode with ``a <= Re omega <= b``.
    method : {"auto", "pep", "dense"}
        "dense": all modes by LAPACK, then the selection; "pep": SLEPc; "auto":
        dense for n <= DENSE_AUTO_MAX, else PEP; a window whose independent count
        cannot be resolved (e.g. many overdamped modes beside its left edge) is
        then solved densely if n <= DENSE_FALLBACK_MAX (with "pep" it raises).
        An empty window raises InputError; when every mode is overdamped and
        ``counting.overdamped_shift`` proves it (n <= counting.DENSE_MAX), the message says so.
    tol : float
        Relative tolerance; every pair returned has backward error
        ``<= max(tol/100, 64 eps)``.
    vectors : bool
        Keep the eigenvectors in the ModeSet (they are always computed, for the
        backward errors).
    comm : communicator, optional
        Must match the problem's.
    options_prefix : str
        PETSc options prefix (command line wins), e.g. ``-gs_modes_pep_type qarnoldi``.
    solver_parameters : dict, optional
        Options without the prefix. Besides PETSc/SLEPc options:
        ``window_nev`` (pairs per shift, default 40), ``window_count``
        (``auto`` | ``inertia`` | ``contour`` | ``none``).
    on_inaccurate : {"raise", "flag"}
        What to do with a pair whose backward error misses the tolerance.

    Returns
    -------
    ModeSet
        Re omega >= 0 half; ``ModeSet.full()`` adds the mirror images.

    Raises
    ------
    InputError
        Inconsistent arguments, nev larger than the problem, an empty window, a
        target at a zero mode.
    ConvergenceError
        SLEPc did not converge (the message names the options to raise).
    AccuracyError
        A pair misses its backward error, or a window's count disagrees.

    Collective on the problem's communicator.
    """
    problem = _as_problem(problem, comm)
    fu = problem.frequency_unit
    if method not in ("auto", "pep", "dense"):
        raise InputError(f"method must be 'auto', 'pep' or 'dense', not {method!r}")
    if not (np.isfinite(tol) and 0 < tol < 1):
        raise InputError(f"tol must be in (0, 1), got {tol!r}")
    if window is not None and (nev is not None or target is not None):
        raise InputError("give either window=(a, b) or nev and target, not both")
    if nev is not None:
        if target is None:
            raise InputError("nev needs a target frequency (rad/s)")
        if int(nev) != nev or nev < 1:
            raise InputError(f"nev must be a positive integer, got {nev!r}")
        nev = int(nev)
        if nev > problem.n:
            raise InputError(f"nev = {nev} exceeds the problem's n = {problem.n} modes with "
                             "Re omega >= 0; use method='dense' for all modes")
    elif target is not None:
        raise InputError("target needs nev (the number of modes nearest the target)")
    manager = OptionsManager(solver_parameters, options_prefix)
    if window is not None:
        a, b = (float(v) for v in window)
        if not (np.isfinite(a) and np.isfinite(b) and 0 < a < b):
            raise InputError(f"window must be (a, b) with 0 < a < b rad/s, got {window!r}; "
                             "modes on Re omega = 0 (overdamped, zero) are not counted "
                             "by a window")
        a, b = a / fu, b / fu
    asked = method
    if method == "auto":
        method = "dense" if problem.n <= DENSE_AUTO_MAX or (window is None and nev is None) \
            else "pep"
    if method == "pep" and window is None and nev is None:
        raise InputError("method='pep' needs nev and target, or a window")
    count = None
    how = str(manager.value("window_count", "auto"))

    certificate = []  # computed once per call

    def check_window(ms, known):
        if len(ms) == 0 and how != "none":
            if not certificate:
                certificate.append(_overdamped(problem))
            mu = certificate[0]
            if mu is not None:
                raise InputError(
                    f"the window [{a * fu:.6g}, {b * fu:.6g}] rad/s holds no mode: every mode "
                    "is overdamped (Re omega = 0), certified by a negative definite "
                    f"mu^2 M + mu B + K at mu = {mu * fu:.6g} 1/s; lower the damping or "
                    "ask for modes near a target on the imaginary axis")
        count = _window_count(problem, a, b, how, known)
        if len(ms) == 0 and (count is None or count["count"] == 0):
            raise InputError(f"the window [{a * fu:.6g}, {b * fu:.6g}] rad/s holds no mode"
                             f"{'' if count is None else ' (independent ' + count['method']}"
                             f"{'' if count is None else ' count)'}; widen it")
        if count is not None:
            count["found"] = len(ms)
        ms.count = count
        return count is None or count["count"] == len(ms)

    def in_window(w):
        return np.flatnonzero((w.real >= a) & (w.real <= b))

    def dense():
        omega, X = dense_modes(problem, vectors=True)
        select = None
        if window is not None:
            select = in_window
        elif nev is not None:
            t = complex(target) / fu
            t = -np.conj(t) if t.real < 0 else t
            def select(w):
                return np.argsort(np.abs(w - t), kind="stable")[:nev]
        ms = finalize(problem, omega, X, method="dense", tol=tol, vectors=vectors,
                      options={}, on_inaccurate=on_inaccurate, count=count, select=select)
        if window is not None and not check_window(ms, omega):
            c = ms.count["count"]
            raise AccuracyError(f"window: the dense path found {len(ms)} modes but the "
                                f"{ms.count['method']} count "
                                + ("could not be resolved; move the window ends slightly"
                                   if c < 0 else f"is {c}"))
        return ms

    if method == "dense":
        ms = dense()
    else:
        solver = PEPSolver(problem, options_prefix=manager.prefix,
                           solver_parameters=manager.parameters)
        try:
            if window is not None:
                nev_shift = int(manager.value("window_nev", 40))
                shifts = 0
                for round_, (omega, X, shifts) in enumerate(  # noqa: B007
                        _pep_window(solver, problem, a, b, tol, nev_shift)):
                    omega, X = merge_duplicates(problem, omega, X, tol)
                    ms = finalize(problem, omega, X, method=f"pep:{solver.pep_type}", tol=tol,
                                  vectors=vectors, options=solver.last_options,
                                  on_inaccurate=on_inaccurate, select=in_window)
                    if check_window(ms, full_set(omega)):
                        break
                    if ms.count["count"] < 0 and (asked == "auto" and
                                                  problem.n <= DENSE_FALLBACK_MAX
                                                  or round_ >= 1):
                        # the count's point budget ran out: an eigenvalue near the
                        # window's edge, or many overdamped modes beside its left edge.
                        # One more round with more pairs (modes missing from the list
                        # also cost points), unless the dense path can take over now
                        break
                    log.info("window: %d modes found, count %d; more pairs per shift",
                             len(ms), ms.count["count"])
                c = ms.count["count"] if ms.count is not None else None
                if c is not None and c < 0 and asked == "auto" and \
                        problem.n <= DENSE_FALLBACK_MAX:
                    log.warning("window [%.6g, %.6g] rad/s: the independent count of the PEP's "
                                "%d modes could not be resolved; solving densely (n = %d)",
                                a * fu, b * fu, len(ms), problem.n)
                    ms = dense()
                elif c is not None and c != len(ms):
                    said = "could not be resolved" if c < 0 else f"is {c}"
                    raise AccuracyError(
                        f"window [{a * fu:.6g}, {b * fu:.6g}] rad/s: found {len(ms)} modes "
                        f"but the {ms.count['method']} count {said}; "
                        + (("move the window ends slightly, or use method='dense'" if
                            problem.n <= DENSE_FALLBACK_MAX else "move the window ends "
                            f"slightly or raise window_nev (now {nev_shift}); window_count="
                            "'none' accepts the modes unverified") if c < 0 else
                           f"raise window_nev (now {nev_shift}) or move the window ends"))
                elif ms.count is not None:
                    ms.count["shifts"] = shifts
            else:
                t = complex(target) / fu
                t = -np.conj(t) if t.real < 0 else t
                ask = nev
                for _ in range(3):
                    omega, X = solver.solve(t, min(ask, problem.n * 2),
                                            tol=accepted_error(tol))
                    omega, X = merge_duplicates(problem, *to_half(omega, X), tol)
                    if len(omega) >= nev:
                        break
                    ask = ask + nev
                ms = finalize(problem, omega, X, method=f"pep:{solver.pep_type}", tol=tol,
                              vectors=vectors, options=solver.last_options,
                              on_inaccurate=on_inaccurate,
                              select=lambda w: np.argsort(np.abs(w - t), kind="stable")[:nev])
                if len(ms) < nev:
                    raise AccuracyError(f"only {len(ms)} distinct modes of the {nev} asked "
                                        f"near {target!r} rad/s")
        finally:
            solver.destroy()
    return ms
