"""solve_modes: the complex normal modes of a quadratic eigenproblem, checked.

Four ways to ask (frequencies in SI rad/s), each a request of
:mod:`granslepc.modes.requests`:

- ``nev`` modes nearest a ``target`` (:class:`NearTarget`): SLEPc PEP,
  shift-and-invert at the target;
- every mode with ``a <= Re omega <= b`` (``window=(a, b)``, 0 < a < b,
  :class:`Window`): shifts marched across the window, duplicates merged, and
  an independent count (:mod:`granslepc.modes.counting`) that must agree;
- all modes (:class:`All`): ``method="dense"`` (LAPACK on a scaled
  linearization), chosen by ``method="auto"`` when n <= DENSE_AUTO_MAX;
- one mode per starting point (``starts``, :class:`Starts`): Newton on det H.

The method is a strategy (:mod:`granslepc.modes.strategy`): "pep"
(:class:`PEPSolver`), "dense" (:class:`DenseSolver`), "statespace"
(:class:`StateSpaceSolver`), "determinant" (:class:`DeterminantSolver`),
"proportional" (:class:`ProportionalSolver`: ``B = xi K``, the undamped problem
and the closed-form map, no quadratic problem solved), or any
:class:`ModeSolver` subclass passed as ``method``.

The "auto" rule, in order (what it chose and why is in ``ModeSet.provenance``,
``"chosen"``): starting points -> "determinant"; proportional damping
(``problem.xi`` is not None: declared, detected, or a proportional model) ->
"proportional" for every other request; n <= DENSE_AUTO_MAX or every mode asked
-> "dense"; otherwise "pep". With ``errors=False`` (and ``vectors=False``) the
dense and proportional strategies compute eigenvalues alone, and the backward
errors are then not computed (NaN, said in the provenance).

Every returned pair has backward error ``eta <= max(tol / 100, 64 eps)``
(:func:`accepted_error`, :mod:`granslepc.modes.refine`). Pairs that miss it, or
whose first-order relative error bound ``kappa eta`` (kappa: the eigenvalue's
condition number, ``ModeSet.condition``) exceeds ``tol``, are refined by Newton
steps. A pair that still misses the backward error raises
:class:`AccuracyError`, or is flagged when ``on_inaccurate="flag"``; a bound
``kappa eta`` above tol after refinement (ill-conditioned modes, e.g. near an
exceptional point xi = xi_c) is reported in ``ModeSet.error_bound``, not
raised, because no backward-stable method can do better.
"""

from __future__ import annotations

import numbers
from types import MappingProxyType

import numpy as np

from .._mpi import check_agree, collective
from ..errors import AccuracyError, InputError
from ..problem import as_problem
from ._checks import choice, flag, frequencies, number, positive_int, tolerance
from .dense import DENSE_AUTO_MAX, DenseSolver
from .determinant import DeterminantSolver
from .finalize import finalize, fold
from .modeset import ModeSet
from .pep import PEPSolver
from .proportional import ProportionalSolver
from .requests import All, NearTarget, Pairs, Starts, Window
from .statespace import StateSpaceSolver
from .strategy import ModeSolver, supports
from .window import DENSE_FALLBACK_MAX, WINDOW_COUNTS, solve_window

__all__ = ["solve_modes", "METHODS", "DENSE_AUTO_MAX", "DENSE_FALLBACK_MAX"]

#: The built-in strategies by name (``method=``).
METHODS = MappingProxyType({"pep": PEPSolver, "dense": DenseSolver,
                            "statespace": StateSpaceSolver, "determinant": DeterminantSolver,
                            "proportional": ProportionalSolver})


@collective("solve_modes")
def solve_modes(problem, *, nev=None, target=None, window=None, starts=None, method="auto",
                tol=1e-10, vectors=True, errors=True, comm=None, options_prefix="gs_modes_",
                solver_parameters=None, on_inaccurate="raise", window_nev=40,
                window_count="auto") -> ModeSet:
    """Complex normal modes of ``(omega^2 M + i omega B - K) x = 0``.

    Parameters
    ----------
    problem : QuadraticEigenproblem or LinearModel
    nev : int, optional
        Number of modes nearest ``target`` (Re omega >= 0 half), at most n.
    target : float or complex, optional
        Target frequency, rad/s (required with nev). A target with Re < 0 is
        replaced by its mirror.
    window : (float, float), optional
        ``(a, b)``, 0 < a < b, rad/s: every mode with ``a <= Re omega <= b``.
    starts : array_like of complex, optional
        Starting frequencies, rad/s: one mode each (``method="determinant"``).
    method : {"auto", "pep", "dense", "statespace", "determinant", "proportional"} or ModeSolver
        "auto": proportional when ``B = xi K`` (``problem.xi`` known), else dense for
        n <= DENSE_AUTO_MAX or when every mode is asked, else PEP (module
        docstring); a window whose independent count cannot be resolved (e.g. many
        overdamped modes beside its left edge) is then solved densely if
        n <= DENSE_FALLBACK_MAX (with "pep" it raises). An empty window raises
        InputError; when every mode is overdamped and
        ``counting.overdamped_shift`` proves it (n <= counting.DENSE_MAX), the
        message says so.
    tol : float
        Relative tolerance in (0, 1); every pair returned has backward error
        ``<= max(tol/100, 64 eps)``.
    vectors : bool
        Keep the eigenvectors in the ModeSet (they are computed for the backward
        errors in any case, unless ``errors=False``).
    errors : bool
        Compute every pair's backward error and condition number (the default;
        the contract above). False, with ``vectors=False``: the dense and
        proportional strategies compute eigenvalues alone (a fraction of the
        dense work), ``backward_error`` / ``condition`` are NaN and the
        provenance says ``"backward_error": "not computed ..."``; other
        strategies compute the vectors anyway and keep the errors.
    comm : communicator, optional
        Must match the problem's.
    options_prefix : str
        PETSc options prefix (command line wins), e.g. ``-gs_modes_pep_type qarnoldi``.
    solver_parameters : dict, optional
        PETSc/SLEPc options without the prefix.
    on_inaccurate : {"raise", "flag"}
        What to do with a pair whose backward error misses the tolerance.
    window_nev : int
        Pairs per shift when a window is marched (doubled each round the count rejects).
    window_count : {"auto", "inertia", "contour", "none"}
        The window's independent count ("none": the modes are accepted unverified).

    Returns
    -------
    ModeSet
        Re omega >= 0 half; ``ModeSet.full()`` adds the mirror images.

    Raises
    ------
    InputError
        A bad or inconsistent argument (the message names it), arguments that
        differ between ranks, nev larger than the problem, an empty window, a
        target at a zero mode.
    ConvergenceError
        SLEPc did not converge (the message names the options to raise).
    AccuracyError
        A pair misses its backward error, or a window's count disagrees.

    Collective on the problem's communicator.
    """
    asked = dict(nev=nev, target=target, window=window, starts=starts, method=method, tol=tol,
                 vectors=vectors, errors=errors, options_prefix=options_prefix,
                 on_inaccurate=on_inaccurate, solver_parameters=solver_parameters,
                 window_nev=window_nev, window_count=window_count)
    check_agree(getattr(problem, "comm", None) if comm is None else comm, "solve_modes",
                **asked)
    problem = as_problem(problem, comm)
    request = _request(problem, nev, target, window, starts)
    _check_settings(tol, vectors, errors, on_inaccurate, solver_parameters, window_nev,
                    window_count)
    strategy, reason = _choose(method, problem, request)
    provenance = {"asked": _plain_args(asked, problem),
                  "chosen": {"strategy": strategy.name, "rule": reason}}
    done = dict(tol=tol, vectors=vectors, on_inaccurate=on_inaccurate)
    window_done = dict(done, errors=errors)
    # eigenvalues alone where the strategy can skip the vectors (dense, proportional)
    values = {"vectors": False} \
        if not vectors and not errors and getattr(strategy, "skips_vectors", False) else {}
    with strategy(problem, options_prefix=options_prefix,
                  solver_parameters=solver_parameters) as solver:
        if isinstance(request, Window):
            fallback = None
            if method == "auto" and problem.n <= DENSE_FALLBACK_MAX \
                    and Window not in strategy.requests:  # a marching strategy
                chosen = {"strategy": "dense", "fallback_from": strategy.name,
                          "reason": "the window count of the marched pairs was unresolved"}
                fallback = lambda: solve_window(  # noqa: E731
                    DenseSolver(problem), problem, request, window_nev=window_nev,
                    window_count=window_count, provenance={**provenance, "chosen": chosen},
                    **window_done)
            return solve_window(solver, problem, request, window_nev=window_nev,
                                window_count=window_count, fallback=fallback,
                                provenance=provenance, **window_done)
        pairs = _near(solver, problem, request, tol, values) \
            if isinstance(request, NearTarget) else solver.pairs(request, tol=tol, **values)
        ms = finalize(problem, pairs, request, provenance=provenance, **done)
    if isinstance(request, NearTarget) and len(ms) < request.nev:
        raise AccuracyError(f"only {len(ms)} distinct modes of the {request.nev} asked near "
                            f"{target!r} rad/s")
    return ms


def _near(solver, problem, request, tol, values) -> Pairs:
    """Pairs near the target until ``nev`` distinct ones (after folding) are found."""
    ask = request.nev
    for _ in range(3):
        found = solver.pairs(NearTarget(request.target, min(ask, 2 * problem.n)), tol=tol,
                             **values)
        omega, X = fold(problem, found, tol)
        if len(omega) >= request.nev:
            break
        ask += request.nev
    return Pairs(omega, X, found.method, found.options, complete=found.complete)


def _request(problem, nev, target, window, starts):
    """The request the arguments describe, in problem units; InputError naming what is wrong."""
    fu = problem.frequency_unit
    if window is not None and (nev is not None or target is not None):
        raise InputError("give either window=(a, b) or nev and target, not both")
    if starts is not None and (nev is not None or target is not None or window is not None):
        raise InputError("give starts alone: one mode is computed per starting point")
    if window is not None:
        if isinstance(window, (str, bytes)) or np.ndim(window) != 1 or len(window) != 2:
            raise InputError(f"window must be a pair (a, b) of frequencies in rad/s, got "
                             f"{window!r}")
        for i, v in enumerate(window):
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not np.isfinite(v):
                raise InputError(f"window must be (a, b) of finite frequencies with 0 < a < b "
                                 f"rad/s; window[{i}] = {v!r}")
        a, b = float(window[0]), float(window[1])
        if not 0 < a < b:
            raise InputError(f"window must be (a, b) with 0 < a < b rad/s, got {window!r}; "
                             "modes on Re omega = 0 (overdamped, zero) are not counted "
                             "by a window")
        return Window(a / fu, b / fu)
    if starts is not None:
        return Starts(tuple(frequencies("starts", starts) / fu))
    if nev is not None:
        if target is None:
            raise InputError("nev needs a target frequency (rad/s)")
        nev = positive_int("nev", nev, problem.n, ", the problem's n modes with Re omega >= 0; "
                           "use method='dense' for all modes")
        t = number("target", target) / fu
        return NearTarget(-np.conj(t) if t.real < 0 else t, nev)
    if target is not None:
        raise InputError("target needs nev (the number of modes nearest the target)")
    return All()


def _check_settings(tol, vectors, errors, on_inaccurate, solver_parameters, window_nev,
                    window_count):
    """InputError naming the first bad setting."""
    tolerance(tol)
    flag("vectors", vectors)
    flag("errors", errors)
    if vectors and not errors:
        raise InputError("errors=False needs vectors=False: eigenvectors give the "
                         "backward errors at no extra cost")
    choice("on_inaccurate", on_inaccurate, ("raise", "flag"))
    if solver_parameters is not None and not isinstance(solver_parameters, dict):
        raise InputError(f"solver_parameters must be a dict of PETSc options, got "
                         f"{type(solver_parameters).__name__}")
    for key in solver_parameters or {}:
        if not isinstance(key, str):
            raise InputError(f"solver_parameters keys must be option names (str), got {key!r}")
        for setting in ("window_nev", "window_count"):
            if key.lstrip("-").endswith(setting):
                raise InputError(f"solver_parameters[{key!r}]: {setting} is not a PETSc "
                                 f"option; pass {setting}= to solve_modes")
    positive_int("window_nev", window_nev)
    choice("window_count", window_count, WINDOW_COUNTS)


def _choose(method, problem, request):
    """The strategy class for ``method`` and the request, and why (the "auto" rule)."""
    if isinstance(method, type) and issubclass(method, ModeSolver):
        strategy, reason = method, "given"
    elif method == "auto":
        if isinstance(request, Starts):
            strategy, reason = DeterminantSolver, "starting points: Newton on det H"
        elif problem.xi is not None:
            strategy, reason = ProportionalSolver, (
                f"B = xi K (xi = {problem.xi:.6g} problem units): the undamped problem "
                "and the closed-form roots, no quadratic problem")
        elif isinstance(request, All):
            strategy, reason = DenseSolver, "every mode asked: LAPACK"
        elif problem.n <= DENSE_AUTO_MAX:
            strategy, reason = DenseSolver, f"n = {problem.n} <= {DENSE_AUTO_MAX}: LAPACK"
        else:
            strategy, reason = PEPSolver, (f"n = {problem.n} > {DENSE_AUTO_MAX}: SLEPc PEP, "
                                           "shift-and-invert")
    elif isinstance(method, str) and method in METHODS:
        strategy, reason = METHODS[method], "given"
    else:
        raise InputError(f"method must be 'auto', {', '.join(map(repr, METHODS))} or a "
                         f"ModeSolver subclass, not {method!r}")
    if not supports(strategy, type(request)):
        needs = ", ".join(r.__name__ for r in strategy.requests)
        raise InputError(f"method {strategy.name!r} cannot compute {type(request).__name__} "
                         f"requests (it takes {needs}): "
                         + ("method='pep' needs nev and target, or a window"
                            if strategy is PEPSolver else "change the method or the request"))
    return strategy, reason


def _plain_args(asked, problem):
    """The arguments as JSON-able values (SI), for the provenance."""
    out = {}
    for key, value in asked.items():
        if isinstance(value, type):
            value = value.__name__
        elif isinstance(value, complex):
            value = [value.real, value.imag]
        elif isinstance(value, (tuple, list, np.ndarray)):
            value = [[v.real, v.imag] if isinstance(v, complex) else v
                     for v in np.asarray(value).tolist()]
        out[key] = value
    out["n"] = problem.n
    return out
