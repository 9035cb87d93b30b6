"""Run time against error, per method, per size: the Pareto fronts.

For each case (packing, friction, damping) the nev modes nearest a target on the
cloud of damped modes are computed by every method at several tolerances; each point
is (least wall time of the repeats, largest relative error of a returned mode against
the reference). The reference never comes from the solver measured:

- proportional damping (B = xi K, xi = 2e-7 s): the exact roots of PHYSICS.md 5 from
  undamped frequencies by scipy (eigh up to 3000 dofs, ARPACK beyond), see
  :mod:`benchmarks.cases`;
- contact damping (the paper's, N <= 400 only): the paper's own dense state-space
  ``eig``, itself accurate to about kappa x 1e-13.

Methods: granslepc's dense path (all modes, one point), the PEP types (toar, linear,
qarnoldi, jd; stoar takes real targets only), the state-space EPS, the continuation
in xi from the undamped modes (when ``granslepc.continuation`` exists), and the
proportional shortcut. The problem's 2-norms are computed before the timings (they
are shared by every solve of a problem). Cases: the shipped N = 14 and N = 400
packings (DEM-settled), synthetic packings of 4000 (frictional) and 10000 grains
(frictionless).
"""

from __future__ import annotations

import numpy as np

from . import cases
from .harness import best_of

# S10000 frictionless (n = 27000 after rattlers): its frictional LU would hold 3.8x the
# entries, minutes per solve on this machine
FULL = [("N14", "stick"), ("N400", "slip"), ("N400", "stick"), ("S4000", "stick"),
        ("S10000", "slip")]
QUICK = [("N14", "stick")]


def _methods(name, prob, damping, quick, large):
    """(label, tolerances or None for tol-independent, solve(tol, nev, target) -> omega)."""
    from granslepc.modes import solve_modes
    tols = (1e-6, 1e-10) if quick or large else (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
    fu = prob.frequency_unit
    out = []

    def modes(**kw):
        def solve(tol, nev, target):
            return solve_modes(prob, nev=nev, target=target * fu, tol=tol,
                               on_inaccurate="flag", **kw)
        return solve

    if prob.n <= 2400:
        out.append(("dense", None, lambda tol, nev, target: solve_modes(prob, method="dense")))
    # (stoar is left out: it takes real targets only, and these are complex)
    types = ("toar", "linear", "qarnoldi") if large else ("toar", "linear", "qarnoldi", "jd")
    for t in types:
        out.append((f"pep:{t}", tols, modes(method="pep",
                                            solver_parameters={"pep_type": t})))
    if not large:
        out.append(("statespace", tols, modes(method="statespace")))
    if damping == "proportional":
        out.append(("proportional", tols, modes(method="proportional")))
    return out


def _continuation(model, prob, nev, target, quick, large):
    """(label, tols, solve) for the trace from xi = 0, or None without the module."""
    try:
        from granslepc.continuation import trace_modes
    except ImportError:
        return None
    from granslepc.modes import undamped_modes
    fu = prob.frequency_unit
    w0, _ = undamped_modes(prob, nev=nev, target=abs(target) * fu)

    # the continuation itself, also under proportional damping (where "auto" takes the
    # closed form: the proportional shortcut's row)
    how = "dense" if prob.n <= 200 else "mumps"

    def solve(tol, nev_, target_):
        return trace_modes(model, [model.xi], start=w0, tol=tol, method=how)

    return ("continuation", (1e-6, 1e-10) if quick or large else (1e-6, 1e-8, 1e-10, 1e-12),
            solve)


def run(ctx):
    """Pareto fronts at every size (quick: N = 14 only, two tolerances)."""
    for name, friction in QUICK if ctx.quick else FULL:
        for damping in (("proportional", "contact") if name in ("N14", "N400")
                        else ("proportional",)):
            _case(ctx, name, friction, damping)


def _case(ctx, name, friction, damping):
    import granslepc
    model, prob = cases.case(name, friction, damping)
    _ = prob.norms
    large = prob.n > 20000
    nev = 10 if prob.n < 200 else 20
    target = cases.cloud_target(prob)
    if damping == "proportional":
        reference, ref_err = cases.exact_near(prob, target, nev, with_error=True)
        how = "exact roots (omega_0 from scipy)"
    else:
        reference, X = cases.half(*cases.paper_state_space(prob, vectors=True))
        keep = np.argsort(np.abs(reference - target))[:3 * nev]
        reference = reference[keep]
        ref_err = cases.reference_errors(prob, reference, X[:, keep])
        how = "the paper's dense state-space eig"
    near = reference[np.argsort(np.abs(reference - target))[:nev]]
    fig = f"pareto_{name}_{friction}_{damping}"
    ctx.figure(fig, title=f"{name} ({friction}, n = {prob.n}), {damping} damping xi = 2e-7 s: "
               f"{nev} modes nearest {target:.3g} (reduced), error against {how}",
               plot={"x": "seconds", "y": "max_error", "series": "method", "logx": True,
                     "logy": True, "kind": "pareto"})
    methods = _methods(name, prob, damping, ctx.quick, large)
    cont = _continuation(model, prob, nev, target, ctx.quick, large)
    if cont is not None:
        methods.append(cont)
    elif name == "N14":
        ctx.say("continuation: granslepc.continuation is not on this commit (not measured)")
    repeat = 1 if ctx.quick or prob.n > 5000 else 2
    for label, tols, solve in methods:
        if label == "pep:jd" and prob.n > 3000:
            continue
        for tol in tols or (1e-10,):
            nev_m = min(nev, 10) if label == "pep:jd" else nev
            try:
                sec, ms = best_of(lambda tol=tol, k=nev_m, f=solve: f(tol, k, target),
                                  1 if label == "pep:jd" else repeat)
            except granslepc.GranslepcError as exc:
                ctx.row(fig, method=label, tol=tol, seconds=None, max_error=None,
                        max_eta=None, missing=None, n=prob.n,
                        failed=f"{type(exc).__name__}: {str(exc)[:80]}")
                continue
            omega, eta = _omega_eta(ms, prob)
            if label == "dense":  # all modes: the nev nearest the target are compared
                keep = np.argsort(np.abs(omega - target))[:nev]
                omega, eta = omega[keep], eta[keep]
            err = cases.rel_errors(omega, reference)
            lost = cases.missing(omega, near[:nev_m])
            ctx.row(fig, method=label, tol=tol if tols else None, seconds=sec,
                    max_error=float(err.max()), max_eta=float(np.max(eta)), n=prob.n,
                    missing=lost)
            # what solve_modes and trace_modes promise: kappa eta <= tol for every pair
            # returned unflagged; the nearest modes all there
            promised = tol if tols else 1e-10
            flagged = np.asarray(getattr(ms, "flagged", np.zeros(len(omega), bool)))
            if label == "dense":
                flagged = flagged[keep]
            ok, worst, bound = cases.within(omega[~flagged], reference, ref_err, promised)
            ctx.check(ok, f"{fig} {label} tol {promised:g}: relative error {worst:.1e} <= "
                      f"{bound:.1e} (tol + the reference's own error)")
            if label != "pep:jd":  # jd's nev is capped, its set is a subset
                ctx.check(lost == 0, f"{fig} {label} tol {promised:g}: {lost} of the "
                          f"{nev_m} nearest modes missing")


def _omega_eta(ms, prob):
    """omega (problem units) and backward errors of a ModeSet or of a trace's last xi."""
    if hasattr(ms, "omega_reduced"):
        return ms.omega_reduced, np.asarray(ms.backward_error)
    return (np.asarray(ms.omega)[-1] / prob.frequency_unit,
            np.asarray(ms.backward_error)[-1])
