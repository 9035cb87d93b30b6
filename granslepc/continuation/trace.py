"""trace_modes: follow complex modes from their undamped frequency through critical damping."""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping

import numpy as np
import scipy.linalg as sla

from .. import _mpi
from .._blas import SMALL, single_threaded
from ..errors import AccuracyError, InputError
from ..modes import accepted_error
from ..problem import QuadraticEigenproblem
from .operators import DenseFamily, SparseFamily
from .tracer import BranchResult, ModeTracer, TraceSettings
from .trajectories import Trajectories

__all__ = ["trace_modes", "DENSE_AUTO_MAX", "DENSE_MAX"]

log = logging.getLogger(__name__)

#: method="auto" traces problems with at most this many dofs with dense LAPACK solves.
DENSE_AUTO_MAX = 200
#: method="dense" accepts at most this many dofs (dense matrices on one process).
DENSE_MAX = 4000
#: The work counted per traced mode (Trajectories.work).
WORK = ("factorizations", "solves", "steps", "fallbacks", "checks", "retraces")
#: An undamped mode with omega_0 <= ZERO_TOL sqrt(||K|| / ||M||) is a zero mode.
ZERO_TOL = 1e-6


# ---------------------------------------------------------------------- inputs
def _family(family, comm):
    """(problem with B = C, damping model name) of a LinearModel or QuadraticEigenproblem."""
    from ..model import LinearModel

    if isinstance(family, LinearModel):
        # B = 1 * C: the damping pattern per unit reduced xi
        problem = QuadraticEigenproblem.from_model(family.with_xi(family.time_unit),
                                                   validate=False)
        model = family.damping.model
    elif isinstance(family, QuadraticEigenproblem):
        problem = family
        model = "proportional" if family.xi not in (None, 0.0) else "matrix"
    else:
        raise InputError("trace_modes needs a LinearModel (B = xi C) or a QuadraticEigenproblem "
                         f"(B(xi) = xi B), got {type(family).__name__}")
    if comm is not None:
        from mpi4py import MPI
        if MPI.Comm.Compare(_mpi.mpi_comm(comm), problem.comm.tompi4py()) not in (
                MPI.IDENT, MPI.CONGRUENT):
            raise InputError("comm differs from the communicator of the family's matrices")
    if problem.norms[1] == 0:
        what = "C" if isinstance(family, LinearModel) else "B"
        raise InputError(f"the family has no damping pattern: {what} = 0, so xi changes "
                         "nothing and there is no trajectory to trace")
    return problem, model


def _numbers(value, what):
    """``value`` as a float array, if it holds numbers (not strings, bools or None)."""
    try:
        items = np.asarray(value, dtype=object).ravel()
        out = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):  # ragged, or not numbers
        raise InputError(f"{what}, got {value!r}") from None
    if any(v is None or isinstance(v, (str, bytes, bool, np.bool_)) for v in items):
        raise InputError(f"{what}, got {value!r}")
    return out


def _grid(xi):
    g = _numbers(xi, "xi must be an array of damping times in s (numbers)")
    if g.ndim != 1 or g.size == 0:
        raise InputError(f"xi must be a non-empty 1-d array of damping times (s), got shape "
                         f"{g.shape}")
    if not np.all(np.isfinite(g)):
        raise InputError("xi must be finite (no nan or inf)")
    if np.any(g < 0):
        raise InputError(f"xi must be >= 0 s; the grid has {g.min():.6g}")
    if np.any(np.diff(g) <= 0):
        k = int(np.flatnonzero(np.diff(g) <= 0)[0])
        raise InputError(f"xi must be strictly increasing: xi[{k}] = {g[k]:.6g} >= "
                         f"xi[{k + 1}] = {g[k + 1]:.6g}")
    return g


def _starts(start):
    if isinstance(start, str):
        if start != "all":
            raise InputError(f"start must be 'all' or undamped frequencies in rad/s, got "
                             f"{start!r}")
        return "all"
    s = _numbers(start, "start must be 'all' or undamped frequencies in rad/s (numbers)").ravel()
    if s.size == 0:
        raise InputError("start is empty: give at least one undamped frequency (rad/s)")
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InputError(f"start frequencies must be finite and > 0 rad/s (the Re omega > 0 "
                         f"half), got {s.tolist()}")
    return s


def _check_scalars(tol, method, groups, start_rtol, size):
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)) or \
            not (np.isfinite(tol) and 0 < tol < 1):
        raise InputError(f"tol must be a number in (0, 1), got {tol!r}")
    if method not in ("auto", "mumps", "dense"):
        raise InputError(f"method must be 'auto', 'mumps' or 'dense', not {method!r}")
    if isinstance(groups, bool) or not isinstance(groups, (int, np.integer)) or \
            not 1 <= groups <= size:
        raise InputError(f"groups must be an integer in [1, {size}] (the number of ranks), "
                         f"got {groups!r}")
    if isinstance(start_rtol, bool) or not isinstance(start_rtol, (int, float, np.floating)) \
            or not (np.isfinite(start_rtol) and start_rtol > 0):
        raise InputError(f"start_rtol must be a positive number, got {start_rtol!r}")


# ---------------------------------------------------------------------- starts
def _dense_undamped(problem):
    """All (omega_0 ascending, M-orthonormal X (n, n)) in problem units, on every rank."""
    M, _, K = problem.to_scipy()

    def work():
        w2, X = sla.eigh(K.toarray(), M.toarray())
        return np.sqrt(np.clip(w2, 0.0, None)), X

    return _mpi.on_root(problem.comm, work)


def _nearest_undamped(problem, w):
    """The undamped pair nearest w (rad/s), as undamped_modes returns it.

    A start on an undamped frequency (the usual input) makes the shift singular;
    it is then moved off by 1e-9 relative.
    """
    from ..modes import undamped_modes

    try:
        return undamped_modes(problem, nev=1, target=w, tol=1e-12)
    except InputError as exc:
        if "undamped frequency" not in str(exc):
            raise
        return undamped_modes(problem, nev=1, target=w * (1 + 1e-9), tol=1e-12)


def _pick_starts(problem, start, dense, start_rtol):
    """Undamped (omega_0, full eigenvector) for every start, problem units; checks."""
    fu = problem.frequency_unit
    nM, _, nK = problem.norms
    zero = ZERO_TOL * np.sqrt(nK / nM)
    if isinstance(start, str):
        w0, X = _dense_undamped(problem)
        nzero = int(np.sum(w0 <= zero))
        if nzero:
            raise InputError(f"start='all': the problem has {nzero} zero mode(s) (omega_0 <= "
                             f"{zero * fu:.3g} rad/s: rattlers or floppy motions), which have "
                             "no trajectory; pass the nonzero undamped frequencies as start")
        return w0, [X[:, j] for j in range(len(w0))]
    if dense:
        all_w0, all_X = _dense_undamped(problem)
    chosen, vectors = [], []
    for w in start:
        target = w / fu
        if dense:
            j = int(np.argmin(np.abs(all_w0 - target)))
            w0, x = float(all_w0[j]), all_X[:, j]
        else:
            w0s, X = _nearest_undamped(problem, float(w))
            w0 = float(w0s[0]) / fu
            x = np.concatenate(problem.comm.tompi4py().allgather(X[:, 0]))
        if w0 <= zero:
            raise InputError(f"start {w:.6g} rad/s picks a zero mode (omega_0 = {w0 * fu:.3g} "
                             "rad/s: a rattler or floppy motion), which has no trajectory")
        if abs(w0 - target) > start_rtol * target:
            raise InputError(f"start {w:.6g} rad/s is far from every undamped mode: the nearest "
                             f"is {w0 * fu:.6g} rad/s ({abs(w0 - target) / target:.1%} away, "
                             f"more than start_rtol = {start_rtol:g})")
        for prev, wp in zip(chosen, start, strict=False):
            if abs(prev - w0) <= 1e-12 * w0:
                raise InputError(f"starts {wp:.6g} and {w:.6g} rad/s pick the same undamped "
                                 f"mode ({w0 * fu:.6g} rad/s)")
        chosen.append(w0)
        vectors.append(np.real(x))
    return np.array(chosen), vectors


# ----------------------------------------------------- proportional: closed form
def _closed_form(problem, c, modes, grid, eta_target):
    """Trajectories of ``B(xi) = xi c K`` without continuation: (BranchResult, work) per mode.

    Each undamped pair (omega_0, x) stays an eigenvector for every xi, and omega solves
    ``omega^2 + i xi c omega_0^2 omega - omega_0^2 = 0`` (PHYSICS.md 5): below
    ``xi_c = 2 / (c omega_0)`` the root with Re omega > 0, past it the slow overdamped
    root (the fast one is the partner), the branch rule of :class:`Trajectories`. The
    backward error of every point is computed from ``M x`` and ``K x`` (one product of
    each per mode, no factorization). Problem units (grid: reduced xi). Collective.
    """
    mpi = problem.comm.tompi4py()
    nM, _, nK = problem.norms
    r0, r1 = problem.ownership_range
    xv = problem.M.createVecRight()
    mx, kx = problem.M.createVecLeft(), problem.M.createVecLeft()
    out = []
    try:
        for w0, x_full in modes:
            x = np.ascontiguousarray(x_full[r0:r1], dtype=complex)
            xv.setArray(x)
            problem.M.mult(xv, mx)
            problem.K.mult(xv, kx)
            Mx, Kx = mx.getArray().copy(), kx.getArray().copy()
            xx = np.sqrt(mpi.allreduce(float(np.sum(np.abs(x) ** 2))))
            xi_e = c * np.asarray(grid, float)  # B(xi) = xi_e K
            q = xi_e * w0 / 2
            root = w0 * np.sqrt(np.abs((1 - q) * (1 + q)))
            under = q < 1
            slow = np.where(under, root - 1j * xi_e * w0 * w0 / 2, -1j * w0 / (q + root / w0))
            fast = -1j * w0 * (q + root / w0)

            def eta(w, xi_e=xi_e, Mx=Mx, Kx=Kx, xx=xx):
                R = Mx[:, None] * (w * w)[None, :] + Kx[:, None] * (1j * w * xi_e - 1)[None, :]
                rn = np.sqrt(mpi.allreduce(np.sum(np.abs(R) ** 2, axis=0)))
                aw = np.abs(w)
                return rn / ((aw * aw * nM + aw * xi_e * nK + nK) * xx)

            partner = np.where(under, complex(np.nan, np.nan), fast)
            e, pe = eta(slow), np.where(under, np.nan, eta(fast))
            xi_c = 2.0 / (c * w0)
            reached = grid[-1] >= xi_c
            res = BranchResult(omega=slow, eta=e, partner=partner, partner_eta=pe,
                          xi_c=xi_c if reached else np.nan,
                          omega_c=-1j * w0 if reached else complex(np.nan, np.nan))
            worst = max(float(np.max(e)), float(np.nanmax(pe)) if np.any(~under) else 0.0)
            if worst > eta_target:
                raise AccuracyError(
                    f"proportional trajectory from omega_0 = {w0 * problem.frequency_unit:.6g} "
                    f"rad/s: backward error {worst:.2e} above {eta_target:.1e} (the undamped "
                    "pair is not accurate enough); use method='mumps' to continue instead")
            out.append((res, dict.fromkeys(WORK, 0)))
    finally:
        _mpi.release(xv.destroy, mx.destroy, kx.destroy)
    return out


# --------------------------------------------------------------------- tracing
def _trace_all(family, settings, modes, grid):
    """Trace modes [(omega_0, x_full)] on one family; list of (BranchResult, work dict)."""
    tracer = ModeTracer(family, settings)
    out = []
    try:
        # many small factorizations and solves: BLAS threads do not pay (granslepc._blas)
        with single_threaded(family.n <= SMALL):
            for w0, x in modes:
                f0, s0 = family.factorizations, family.solves
                res = tracer.trace(w0, family.local(x), grid)
                work = {"factorizations": family.factorizations - f0,
                        "solves": family.solves - s0, "steps": res.steps,
                        "fallbacks": res.fallbacks, "checks": res.checks,
                        "retraces": res.retraces}
                out.append((res, work))
    finally:
        _mpi.release(tracer.destroy, family.destroy)
    return out


def _run(problem, kind, norms, settings, modes, grid, comm):
    """Trace on ``comm`` (a PETSc communicator holding the problem's matrices)."""
    fu = problem.frequency_unit
    if kind == "dense":
        M, C, K = (A.toarray() for A in problem.to_scipy())
        return _mpi.on_root(comm, lambda: _trace_all(
            DenseFamily(M, C, K, norms=norms, frequency_unit=fu), settings, modes, grid))
    fam = SparseFamily(problem.M, problem.B, problem.K, comm=comm, norms=norms,
                       frequency_unit=fu)
    return _trace_all(fam, settings, modes, grid)


def _run_split(problem, kind, norms, settings, modes, grid, groups):
    """Modes split across ``groups`` sub-communicators, results gathered in order."""
    world = problem.comm.tompi4py()
    sub, color = _mpi.split(world, groups)
    parts = np.array_split(np.arange(len(modes)), groups)
    mine = [modes[j] for j in parts[color]]
    fu = problem.frequency_unit
    M, C, K = problem.to_scipy()  # collective on the world communicator

    def work():
        if not mine:
            return []
        if kind == "dense":
            return _mpi.on_root(sub, lambda: _trace_all(
                DenseFamily(M.toarray(), C.toarray(), K.toarray(), norms=norms,
                            frequency_unit=fu), settings, mine, grid))
        local = QuadraticEigenproblem.from_matrices(M, C, K, comm=sub, frequency_unit=fu)
        return _trace_all(SparseFamily(local.M, local.B, local.K, comm=local.comm,
                                       norms=norms, frequency_unit=fu),
                          settings, mine, grid)

    try:
        results = _mpi.on_every_rank(world, work)
        shared = world.allgather((color, results if sub.rank == 0 else None))
    finally:
        _mpi.release(sub.Free)
    ordered = [None] * len(modes)
    for col, res in shared:
        if res is None:
            continue
        for j, r in zip(parts[col], res, strict=True):
            ordered[j] = r
    return ordered


def _settings(tol, overrides) -> TraceSettings:
    """TraceSettings at ``tol`` with the user's overrides, each checked (InputError)."""
    base = {"eta_target": accepted_error(float(tol))}
    if overrides is None:
        return TraceSettings(**base)
    if not isinstance(overrides, Mapping):
        raise InputError(f"settings must be a dict of continuation settings, not "
                         f"{type(overrides).__name__}")
    kinds = {f.name: f.type for f in dataclasses.fields(TraceSettings)
             if f.name != "eta_target"}
    unknown = sorted(set(overrides) - set(kinds))
    if unknown:
        raise InputError(f"unknown continuation setting(s) {unknown} (eta_target is set by "
                         f"tol); known: {sorted(kinds)}")
    for name, value in overrides.items():
        if kinds[name] == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise InputError(f"settings[{name!r}] must be True or False, got {value!r}")
        elif kinds[name] == "int":
            ok = isinstance(value, (int, np.integer)) and not isinstance(value, bool) \
                and value >= 1
            if not ok:
                raise InputError(f"settings[{name!r}] must be an integer >= 1, got {value!r}")
        else:
            ok = isinstance(value, (int, float, np.integer, np.floating)) and \
                not isinstance(value, bool) and 0 < value < 1
            if not ok:  # every real setting is a fraction
                raise InputError(f"settings[{name!r}] must be a number in (0, 1), got "
                                 f"{value!r}")
    try:
        return TraceSettings(**base, **overrides)
    except ValueError as exc:
        raise InputError(f"settings: {exc}") from None


# -------------------------------------------------------------------- the API
@_mpi.collective("trace_modes")
def trace_modes(family, xi, *, start, comm=None, tol=1e-10, method="auto", groups=1,
                start_rtol=0.1, settings=None) -> Trajectories:
    """Trajectories omega_n(xi) of damped modes, by continuation from their undamped frequency.

    The family is ``P(omega, xi) = omega^2 M + i omega xi C - K`` (PHYSICS.md
    section 9). Each mode is followed from ``omega_n0`` at xi = 0 by a
    predictor (the tangent ``d omega / d xi = -i omega x^T C x / x^T P'(omega) x``,
    left eigenvector x unconjugated) and a Newton corrector on the bordered
    system (one sparse LU per iteration), with steps of its own between the
    grid points; branches are told apart by the complex-symmetric MAC. Where
    the mode meets its mirror image on the imaginary axis (critical damping
    xi_c, an exceptional point) the conditions ``P(omega) x = 0``,
    ``x^T P'(omega) x = 0`` are solved for ``(omega = -i s, x, xi)`` by Newton on a
    bordered system; past xi_c both overdamped branches are continued on the
    axis. Details and the step-acceptance rule: :mod:`granslepc.continuation.tracer`.

    Parameters
    ----------
    family : LinearModel or QuadraticEigenproblem
        A LinearModel gives ``B(xi) = xi C`` with C its damping pattern (contact
        or proportional damping; its own xi is ignored). A QuadraticEigenproblem
        gives ``B(xi) = xi B`` (xi times frequency_unit, so SI matrices give B(xi)
        = xi B with xi in s): any (M, C, K) can be traced.
    xi : (n_xi,) array_like
        Strictly increasing damping times, s, >= 0: the output grid. The
        continuation always starts at xi = 0.
    start : array_like of float or "all"
        Undamped frequencies in rad/s; the nearest undamped mode of each is
        traced (one column each, in this order). ``"all"``: every mode and its
        mirror image, 2n columns (the n modes by ascending omega_n0, then their
        mirrors in the same order); the undamped modes come from a dense
        eigensolve, so this is for small problems.
    comm : communicator, optional
        Must be the family's (default: the family's).
    tol : float
        Relative tolerance: every point has backward error <= max(tol / 100, 64 eps).
    method : {"auto", "mumps", "dense"}
        Linear solver of the corrector: MUMPS through PETSc (distributed), or
        LAPACK on one process (n <= DENSE_MAX); "auto": dense for n <=
        DENSE_AUTO_MAX, and no continuation at all for a proportional family
        (``B(xi) = xi c K``: a proportional LinearModel, or a problem with
        ``xi`` known): every point from the undamped pair in closed form
        (PHYSICS.md 5), with its backward error, method
        ``"continuation:proportional"``. "mumps" and "dense" always continue.
        PETSc options prefix ``gs_trace_`` (KSP, PC and the eigensolver
        fallback), e.g. ``-gs_trace_mat_mumps_icntl_14 50``.
    groups : int
        1: every rank works on one distributed problem. k > 1: the ranks are
        split into k sub-communicators (``granslepc._mpi.split``), each traces a
        contiguous share of the modes on its own copy of the matrices, and the
        results are gathered in order.
    start_rtol : float
        A start farther than ``start_rtol`` (relative) from every undamped mode
        is an error.
    settings : dict, optional
        Overrides of the continuation's numerical settings, the fields of
        :class:`granslepc.continuation.tracer.TraceSettings` other than
        ``eta_target`` (set by ``tol``). Smaller steps everywhere:
        ``{"predictor_tol": 1e-5, "gap_fraction": 0.1, "neighbour_every": 1,
        "neighbour_fresh": True, "krylov": 6}`` (several times the work; the
        identity check of the overdamped branches uses them where it has to trace
        an interval again).
        ``{"axis_index": False}`` turns that check off.

    Returns
    -------
    Trajectories
        Identical on every rank.

    Notes
    -----
    Cost: about one step per grid point and branch away from exceptional
    points and crowded parts of the spectrum (the step is limited by the
    distance to the nearest other eigenvalue), a few more near each
    exceptional point. On a sparse problem a step takes a few solves with a
    factorization of P (n x n, complex) made at an earlier step, and a new
    factorization every few steps (the paper's Fig. 4 scenario on N = 400:
    0.23 factorizations and 2.9 solves per traced point). A grid point on an
    exceptional point to roundoff gets the double eigenvalue for both branches,
    which is determined to sqrt(eps) relative only; grid points near it are as
    accurate as their condition number ``~ (xi_c / |xi - xi_c|)^(1/2)`` allows.

    The overdamped branches on the imaginary axis are checked for jumps onto
    other branches at grid points (at the first on the axis, then at strides of
    1, 2, 4, up to 8 grid points, and at the last) by the inertia of the real
    symmetric ``Q(s, xi) = P(-i s, xi)`` just below the branch (one real sparse
    LDL^T on rank 0, SuperLU, for each check; about a quarter of the
    factorizations of the paper's Fig. 4 scenario); the intervals since the
    last passed check are traced again with smaller steps when it fails
    (``work["checks"]``, ``work["retraces"]``), and a branch that cannot be
    kept ends with NaN and a ContinuationWarning. Problems of more than
    ``operators.INERTIA_MAX`` = 5e4 unknowns are not checked (the serial count's
    time grows about as n^2); a ContinuationWarning says so.

    Raises
    ------
    InputError
        Bad family, grid, start (a zero mode, or far from every undamped mode,
        or two starts on the same mode), tol, method, groups, settings; a family
        without damping pattern (C = 0); arguments that differ between ranks.
    ConvergenceError
        A step or the exceptional point could not be computed (the message says
        where).

    Collective on the family's communicator.
    """
    problem, damping_model = _family(family, comm)
    world = problem.comm
    grid = _grid(xi)
    start = _starts(start)
    _check_scalars(tol, method, groups, start_rtol, world.size)
    _mpi.check_agree(world, "trace_modes", xi=grid, start=start, tol=float(tol), method=method,
                     groups=int(groups), start_rtol=float(start_rtol),
                     settings=dict(settings) if isinstance(settings, Mapping) else settings)
    config = _settings(tol, settings)
    n = problem.n
    kind = method if method != "auto" else ("dense" if n <= DENSE_AUTO_MAX else "mumps")
    if kind == "dense" and n > DENSE_MAX:
        raise InputError(f"method='dense' holds n x n matrices on one process; n = {n} exceeds "
                         f"{DENSE_MAX}: use method='mumps'")
    fu = problem.frequency_unit
    norms = problem.norms
    # xi ||C||: the fast overdamped roots have |omega| ~ xi ||C|| / ||M||, and the residual's
    # squared norm (|omega|^2 ||M||)^2 must stay finite (Python floats: no overflow warning)
    top = float(grid[-1]) * float(fu) * float(norms[1])
    big = top * top / float(norms[0])
    if not math.isfinite(big * big):
        raise InputError(f"xi up to {grid[-1]:.6g} s is beyond the floating-point range of this "
                         "family: the squared residual norm at its fast overdamped roots "
                         "(|omega| ~ xi ||C|| / ||M||) would overflow")
    w0, vectors = _pick_starts(problem, start, kind == "dense", float(start_rtol))
    modes = list(zip(w0, vectors, strict=True))
    grid_r = grid * fu
    if method == "auto" and problem.xi not in (None, 0.0):
        # B(xi) = xi c K: every point in closed form (PHYSICS.md 5), nothing to continue
        results = _closed_form(problem, problem.xi, modes, grid_r, config.eta_target)
        return _assemble(results, grid, w0, fu, isinstance(start, str), "proportional",
                         float(tol), damping_model)
    log.info("tracing %d mode(s) over %d values of xi (%s, %d group(s))", len(modes),
             len(grid), kind, groups)
    if groups == 1:
        results = _run(problem, kind, norms, config, modes, grid_r, world)
    else:
        results = _run_split(problem, kind, norms, config, modes, grid_r, int(groups))
    return _assemble(results, grid, w0, fu, isinstance(start, str), kind, float(tol),
                     damping_model)


def _assemble(results, grid, w0, fu, mirrors, kind, tol, damping_model):
    cols = {k: [] for k in ("omega", "eta", "partner", "partner_eta", "xi_c", "omega_c")}
    work = {k: [] for k in WORK}
    for res, wk in results:
        cols["omega"].append(res.omega * fu)
        cols["eta"].append(res.eta)
        cols["partner"].append(res.partner * fu)
        cols["partner_eta"].append(res.partner_eta)
        cols["xi_c"].append(res.xi_c / fu)
        cols["omega_c"].append(res.omega_c * fu)
        for k in work:
            work[k].append(wk[k])
    omega0 = np.asarray(w0, float) * fu
    if mirrors:
        # the mirror image -conj(omega) of each mode below xi_c; past it the other branch
        for k in list(cols):
            cols[k] = list(cols[k])
        for j in range(len(results)):
            w, p = cols["omega"][j], cols["partner"][j]
            e, pe = cols["eta"][j], cols["partner_eta"][j]
            before = np.isnan(p)
            cols["omega"].append(np.where(before, -np.conj(w), p))
            cols["eta"].append(np.where(before, e, pe))
            cols["partner"].append(np.where(before, complex(np.nan, np.nan), w))
            cols["partner_eta"].append(np.where(before, np.nan, e))
            cols["xi_c"].append(cols["xi_c"][j])
            cols["omega_c"].append(cols["omega_c"][j])
        for k in work:
            work[k] = work[k] + [0] * len(results)
        omega0 = np.concatenate([omega0, -omega0])
    return Trajectories(xi=grid, omega=np.column_stack(cols["omega"]), omega_n0=omega0,
                        xi_c=np.array(cols["xi_c"]), omega_c=np.array(cols["omega_c"]),
                        partner=np.column_stack(cols["partner"]),
                        backward_error=np.column_stack(cols["eta"]),
                        partner_backward_error=np.column_stack(cols["partner_eta"]),
                        method=f"continuation:{kind}", tol=tol, damping_model=damping_model,
                        work=work)
