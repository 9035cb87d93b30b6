"""The saving of each shortcut granslepc takes when a scene allows it, measured.

Each row times the same request twice on the same matrices: by the shortcut and by the
route it replaces, with what ``method="auto"`` chose (from ``ModeSet.provenance``).
Full run on the shipped N = 400 packing (quick: N = 14):

1. proportional damping B = xi K (xi = 2e-7 s): every mode (frictionless) by the
   undamped eigh against the quadratic problem solved densely; the 50 modes nearest a
   target (frictional) by the undamped EPS against the PEP, error against the exact roots
   (omega_0 from scipy's eigh); a window against the marched PEP;
2. eigenvalues alone (``vectors=False, errors=False``) against eigenpairs: the dense path
   (contact
   damping) and the proportional one;
3. a window or nev modes instead of every mode (contact damping, frictionless);
4. frictionless (3 dof per grain) instead of frictional (6): the same 50-mode request;
5. a trajectory under proportional damping (one mode over 20 values of xi): the closed
   form against the continuation (when ``granslepc.continuation`` is on this commit).

Beside the proportional 50-mode row, its bound: both routes are one MUMPS LU of an
n x n shift (K - sigma M, P(sigma): the same sparsity) and a shift-and-invert Krylov
solve, so the shortcut cannot beat the PEP by more than the bare PEP solve over the bare
undamped EPS solve; each is timed alone (SLEPc with granslepc's settings, no
post-processing), and the factorizations alone.
"""

from __future__ import annotations

import json

import numpy as np

from . import cases
from .harness import best_of


def _chosen(ms):
    try:
        c = json.loads(ms.provenance)["chosen"]
        return c["strategy"]
    except (AttributeError, KeyError, ValueError):
        return ""


def _err(ms, exact):
    return float(cases.rel_errors(ms.omega_reduced, exact).max())


def run(ctx):
    from granslepc.modes import solve_modes
    N = "N14" if ctx.quick else "N400"
    nev = 10 if ctx.quick else 50
    repeat = 3
    fig = "shortcuts"
    ctx.figure(fig, title=f"the saving of each shortcut ({N}): shortcut against the route it "
               "replaces, same request, same matrices")

    def pair(label, fast, slow, exact=None, note=""):
        t_fast, a = best_of(fast, repeat)
        t_slow, b = best_of(slow, repeat)
        for ms in (a, b):
            _check(ctx, f"{label}, {ms.method}", ms, exact)
        row = dict(shortcut=label, seconds=t_fast, replaced_seconds=t_slow,
                   speedup=t_slow / t_fast, auto_chose=_chosen(a), method=a.method,
                   replaced_method=b.method, max_eta=_max(a.backward_error),
                   replaced_max_eta=_max(b.backward_error), note=note)
        if exact is not None:
            row.update(max_error=_err(a, exact[0]), replaced_max_error=_err(b, exact[0]))
        ctx.row(fig, **row)
        return row

    # 1. proportional damping
    _, p_slip = cases.case(N, "slip", "proportional")
    _ = p_slip.norms
    exact = cases.exact_all(p_slip, with_error=True)
    pair("proportional: every mode (eigh of K, M vs dense QEP)",
         lambda: solve_modes(p_slip), lambda: solve_modes(p_slip, method="dense"), exact,
         "frictionless")
    _, p_stick = cases.case(N, "stick", "proportional")
    _ = p_stick.norms
    t = cases.cloud_target(p_stick)
    fu = p_stick.frequency_unit
    exact = cases.exact_near(p_stick, t, nev, with_error=True)
    r = pair(f"proportional: {nev} modes near a target (undamped EPS vs PEP)",
             lambda: solve_modes(p_stick, nev=nev, target=t * fu),
             lambda: solve_modes(p_stick, nev=nev, target=t * fu, method="pep"), exact,
             "frictional")
    ctx.say(f"proportional shortcut, {nev} modes of {N} frictional: {r['seconds']:.3f} s vs PEP "
            f"{r['replaced_seconds']:.3f} s ({r['speedup']:.1f}x), error against the exact "
            f"roots {r['max_error']:.1e} (PEP {r['replaced_max_error']:.1e})")
    _bound(ctx, p_stick, t, nev, repeat)
    near = np.sort(exact[0].real[np.argsort(np.abs(exact[0] - t))[:nev]])
    a, b = 0.5 * (near[1] + near[2]) * fu, 0.5 * (near[-3] + near[-2]) * fu
    pair("proportional: a window (undamped EPS vs marched PEP)",
         lambda: solve_modes(p_stick, window=(a, b)),
         lambda: solve_modes(p_stick, window=(a, b), method="pep"), None, "frictional")

    # 2. eigenvalues alone
    _, c_slip = cases.case(N, "slip", "contact")
    _ = c_slip.norms
    pair("eigenvalues alone: dense, contact damping",
         lambda: solve_modes(c_slip, vectors=False, errors=False), lambda: solve_modes(c_slip),
         None, "backward errors not computed (NaN) for the values-only run")
    pair("eigenvalues alone: proportional, every mode",
         lambda: solve_modes(p_slip, vectors=False, errors=False), lambda: solve_modes(p_slip),
         None, "backward errors not computed (NaN) for the values-only run")

    # 3. a window or nev instead of every mode
    tc = cases.cloud_target(c_slip)
    fuc = c_slip.frequency_unit
    pair(f"{nev} modes near a target instead of every mode (contact)",
         lambda: solve_modes(c_slip, nev=nev, target=tc * fuc),
         lambda: solve_modes(c_slip, method="dense"), None, "frictionless")
    every = solve_modes(c_slip, method="dense", vectors=False, errors=False).omega_reduced
    inwin = np.sort(every.real[np.argsort(np.abs(every - tc))[:nev // 2]])
    wa, wb = 0.5 * (inwin[0] + inwin[1]) * fuc, 0.5 * (inwin[-2] + inwin[-1]) * fuc
    pair("a window instead of every mode (contact, marched PEP + contour count)",
         lambda: solve_modes(c_slip, window=(wa, wb), method="pep"),
         lambda: solve_modes(c_slip, method="dense"), None, "frictionless")

    # 4. frictionless instead of frictional
    _, c_stick = cases.case(N, "stick", "contact")
    _ = c_stick.norms
    ts = cases.cloud_target(c_stick)
    pair(f"frictionless (3 dof) instead of frictional (6 dof): {nev} modes near a target",
         lambda: solve_modes(c_slip, nev=nev, target=tc * fuc),
         lambda: solve_modes(c_stick, nev=nev, target=ts * c_stick.frequency_unit), None,
         "different packings' modes: the saving of the smaller problem")

    # 5. trajectories
    _trajectory(ctx, N, repeat)


def _check(ctx, what, ms, exact, tol=1e-10):
    """Backward errors within accepted_error(tol) (where computed); against the exact
    roots ``(values, their error bounds)``: every unflagged mode within tol plus the
    reference's error (solve_modes' promise)."""
    from granslepc.modes import accepted_error
    eta = _max(ms.backward_error)
    if eta is not None:
        ctx.check(eta <= accepted_error(tol), f"{what}: backward error {eta:.1e} <= "
                  f"{accepted_error(tol):.0e}")
    if exact is not None:
        ok, worst, bound = cases.within(ms.omega_reduced[~np.asarray(ms.flagged)], *exact, tol)
        ctx.check(ok, f"{what}: relative error against the exact roots {worst:.1e} <= "
                  f"{bound:.1e}")


def _max(a):
    a = np.asarray(a, float)
    return None if a.size == 0 or np.all(np.isnan(a)) else float(np.nanmax(a))


def _trajectory(ctx, N, repeat):
    try:
        from granslepc.continuation import trace_modes
    except ImportError:
        ctx.say("trajectories: granslepc.continuation is not on this commit (not measured)")
        return
    from granslepc.modes import accepted_error
    model, prob = cases.case(N, "stick", "proportional")
    w0 = cases._undamped_dense(prob)  # scipy's eigh: the exact roots' omega_0
    k = len(w0) // 3
    fu = prob.frequency_unit
    start = [float(w0[k] * fu)]
    xi_c = 2.0 / (w0[k] * fu)
    grid = np.linspace(0.05, 1.5, 20) * xi_c
    fig = "trajectory"
    t_fast, a = best_of(lambda: trace_modes(model, grid, start=start), repeat)
    t_slow, b = best_of(lambda: trace_modes(model, grid, start=start, method="mumps"), repeat)
    # the traced branch: the Re >= 0 root below xi_c, the slow overdamped one past it,
    # which is roots()'s first half at each xi (B(xi) = xi C, C = K / xi_model here)
    c = prob.xi / (model.xi * fu)
    exact = np.array([cases.roots(w0[[k]], c * x * fu)[0] for x in grid])
    err_bound = np.array([cases.roots_error(w0[[k]], c * x * fu, prob.n, w0.max())[0]
                          for x in grid])
    ctx.row(fig, what="one mode over 20 xi, proportional", seconds=t_fast, method=a.method,
            replaced_seconds=t_slow, replaced_method=b.method, speedup=t_slow / t_fast,
            max_difference=float(np.nanmax(np.abs(a.omega - b.omega) / np.abs(b.omega))))
    for tr in (a, b):
        got = np.asarray(tr.omega)[:, 0] / fu
        err = np.abs(got - exact) / np.abs(exact)
        ctx.check(np.all(err <= 1e-10 + err_bound), f"trajectory {tr.method}: relative error "
                  f"against the exact roots {np.nanmax(err):.1e} <= 1e-10 + the reference's")
        eta = float(np.nanmax(tr.backward_error))
        ctx.check(eta <= accepted_error(1e-10), f"trajectory {tr.method}: backward error "
                  f"{eta:.1e} <= {accepted_error(1e-10):.0e}")


def _bare_eps(prob, nev, shift, tol):
    """SLEPc's EPS alone, as the shortcut configures it: ``nev`` pairs of K x = w2 M x
    nearest ``shift`` (GHEP, Krylov-Schur, shift-and-invert by MUMPS). Returns nconv."""
    from granslepc._petsc import PETSc, SLEPc
    from granslepc.modes._slepc import factor_defaults, targeted_eps
    eps = SLEPc.EPS().create(prob.comm)
    eps.setOptionsPrefix("bench_bare_")
    eps.setOperators(prob.K, prob.M)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    targeted_eps(eps, nev=nev, ncv_max=prob.n, tol=tol, target=shift)
    eps.setPurify(False)
    opts = PETSc.Options()
    own = {f"bench_bare_{k}": v for k, v in factor_defaults(prob.n).items()}
    for k, v in own.items():
        opts.setValue(k, str(v))
    try:
        eps.setFromOptions()
        eps.solve()
        return eps.getConverged()
    finally:
        for k in own:
            opts.delValue(k)
        eps.destroy()


def _bare_lu(prob, A):
    """One MUMPS LU of A alone (the shortcut's and the PEP's factorization)."""
    from granslepc._petsc import PETSc
    from granslepc.modes._slepc import DEFAULT_LU, factor_defaults
    ksp = PETSc.KSP().create(prob.comm)
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc = ksp.getPC()
    pc.setType(PETSc.PC.Type.LU)
    pc.setFactorSolverType(DEFAULT_LU)
    ksp.setOptionsPrefix("bench_bare_")
    opts = PETSc.Options()
    own = {f"bench_bare_{k[len('st_'):]}": v for k, v in factor_defaults(prob.n).items()}
    for k, v in own.items():
        opts.setValue(k, str(v))
    try:
        ksp.setOperators(A)
        ksp.setFromOptions()
        ksp.setUp()
    finally:
        for k in own:
            opts.delValue(k)
        ksp.destroy()


def _bound(ctx, prob, t, nev, repeat):
    """The shortcut's bound (module doc): bare factorizations and bare Krylov solves."""
    from granslepc.modes import PEPSolver, accepted_error
    tol = accepted_error(1e-10)  # what both routes ask SLEPc for at solve_modes' tol
    c2 = float(abs(t * t / (1 - 1j * prob.xi * t)))  # omega_0^2 of a mode at t
    shifted = prob.K.copy()
    shifted.axpy(-c2, prob.M)
    P = prob.evaluate(t)
    t_lu_k, _ = best_of(lambda: _bare_lu(prob, shifted), repeat)
    t_lu_p, _ = best_of(lambda: _bare_lu(prob, P), repeat)
    shifted.destroy()
    P.destroy()
    t_eps, _ = best_of(lambda: _bare_eps(prob, nev, c2, tol), repeat)

    def pep():
        solver = PEPSolver(prob)
        try:
            return solver.solve(t, nev, tol=tol)
        finally:
            solver.destroy()

    t_pep, _ = best_of(pep, repeat)
    fig = "proportional_bound"
    ctx.figure(fig, title=f"the proportional shortcut's bound: {nev} pairs, bare SLEPc solves "
               f"and bare MUMPS factorizations (n = {prob.n})")
    for what, sec in (("MUMPS LU of K - sigma M alone", t_lu_k),
                      ("MUMPS LU of P(sigma) alone", t_lu_p),
                      (f"SLEPc EPS alone, {nev} undamped pairs", t_eps),
                      (f"SLEPc PEP alone (PEPSolver.solve), {nev} pairs", t_pep)):
        ctx.row(fig, what=what, seconds=sec)
    ctx.say(f"proportional shortcut's bound: bare PEP {t_pep:.3f} s / bare EPS {t_eps:.3f} s = "
            f"{t_pep / t_eps:.1f}x (the factorizations alone: {t_lu_k:.3f} s and "
            f"{t_lu_p:.3f} s)")
