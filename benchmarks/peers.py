"""Peers on the same matrices in the same run: what a user would write without granslepc.

1. Every mode (contact damping, xi = 2e-7 s; full run: N = 400 frictionless, n = 1200;
   quick: N = 14 frictional), in reduced units and on the SI matrices (ten orders of
   magnitude between mass and stiffness entries):

   - the paper's own method, the primary peer: the state matrix
     ``A = [[0, I], [-M^-1 K, -M^-1 B]]`` and ``numpy.linalg.eig``, with vectors and
     eigenvalues only (its time includes forming A from the sparse matrices);
   - ``scipy.linalg.eig`` (QZ) on the real companion pencil ``([[0, I], [-K, -B]],
     diag(I, M))`` (full run only: minutes);
   - granslepc: ``solve_modes(problem, method="dense")`` (its time includes the
     problem's norms, every backward error and refinement), and eigenvalues alone
     (``vectors=False, errors=False``).

2. The nev = 50 modes nearest a target on the cloud of damped modes (N = 400
   frictional, n = 2400; quick: N = 14, nev = 10), contact damping:

   - granslepc's PEP (``solve_modes(..., method="pep")``, tol 1e-10, and SLEPc tol
     1e-14);
   - ARPACK (``scipy.sparse.linalg.eigs``) shift-and-invert on the companion pencil,
     applied through one ``splu`` of P(sigma) (block elimination: the careful user) and
     through ``splu`` of the 2n x 2n shifted pencil (the textbook);
   - a plain slepc4py PEP with SLEPc's defaults: ``setOperators([-K, iB, M])``,
     nev, target, TARGET_MAGNITUDE and ST sinvert, nothing else (tolerance 1e-8, PETSc's
     own LU), as a user would write it.

Every backward error is computed the same way for all (``granslepc.modes.backward_errors``,
Tisseur's 2-norm definition in the problem's own units); times are the least of the
repeats; ratios are peer time / granslepc time.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import cases
from .bench_modes import companion, companion_inverse
from .harness import best_of


def run(ctx):
    """Both comparisons (quick: on N = 14)."""
    all_modes(ctx)
    near_target(ctx)


def _eta(prob, omega, X):
    from granslepc.modes import backward_errors
    ok = np.isfinite(omega)
    return float(np.max(backward_errors(prob, omega[ok], X[:, ok])))


def _fresh(model, si):
    """A new problem each repeat, so granslepc's time includes its norms."""
    from granslepc.problem import QuadraticEigenproblem
    return cases.si_problem(model) if si else QuadraticEigenproblem.from_model(model)


def all_modes(ctx):
    from granslepc.modes import solve_modes
    name, friction = ("N14", "stick") if ctx.quick else ("N400", "slip")
    model, _ = cases.case(name, friction, "contact")
    fig = "all_modes"
    kind = "frictional" if friction == "stick" else "frictionless"
    ctx.figure(fig, title=f"every mode, {name} {kind} (n = {model.n_dof}), contact damping "
               "xi = 2e-7 s: time and largest backward error, reduced and SI units")
    repeat = 3 if ctx.quick else 2
    reference = None  # the paper's eig in reduced units (rad/s): the independent reference
    for units in ("reduced", "SI"):
        si = units == "SI"
        prob = _fresh(model, si)
        rows = {}

        def gs(vectors, si=si):
            p = _fresh(model, si)
            return solve_modes(p, method="dense", vectors=vectors, errors=vectors)

        sec, ms = best_of(lambda: gs(True), repeat)
        rows["granslepc dense"] = (sec, float(ms.backward_error.max()), len(ms))
        sec, ms0 = best_of(lambda: gs(False), repeat)
        rows["granslepc dense, values only"] = (sec, None, len(ms0))
        sec, (w, X) = best_of(lambda prob=prob: cases.paper_state_space(prob, True), repeat)
        wh, Xh = cases.half(w, X)
        rows["paper: state-space numpy eig"] = (sec, _eta(prob, wh, Xh), len(wh))
        if reference is None:  # the reduced units' run: the reference and its own error
            ref = wh * prob.frequency_unit
            near = np.abs(ref[:, None] - ms.omega[None, :]).argmin(axis=1)
            reference = (ref, 4 * ms.condition[near] * rows["paper: state-space numpy eig"][1])
        _check_against(ctx, f"{name} {units}, granslepc dense", ms, *reference)
        sec, (w, _) = best_of(lambda prob=prob: cases.paper_state_space(prob, False), repeat)
        rows["paper: state-space numpy eig, values only"] = (sec, None, len(cases.half(w)[0]))
        M, B, K = prob.to_scipy()
        n = prob.n
        A = sp.bmat([[None, sp.eye(n)], [-K, -B]]).toarray()
        E = sp.bmat([[sp.eye(n), None], [None, M]]).toarray()
        sec, (lam, V) = best_of(lambda A=A, E=E: sla.eig(A, E), 1)
        w, X = cases.half(1j * lam, V[:n] / np.linalg.norm(V[:n], axis=0))
        rows["scipy.linalg.eig (QZ), companion pencil"] = (sec, _eta(prob, w, X), len(w))
        base = rows["granslepc dense"][0]
        base_eta = rows["granslepc dense"][1]
        for method, (sec, eta, k) in rows.items():
            ctx.row(fig, units=units, method=method, seconds=sec, max_eta=eta, modes=k,
                    time_vs_granslepc=sec / base,
                    eta_vs_granslepc=None if eta is None else eta / base_eta)
        paper = rows["paper: state-space numpy eig"]
        ctx.say(f"{units}: granslepc dense {base:.2f} s, eta {base_eta:.1e}; paper's eig "
                f"{paper[0]:.2f} s (granslepc/paper = {base / paper[0]:.2f}), eta "
                f"{paper[1]:.1e} ({paper[1] / base_eta:.1f}x granslepc's); values only: "
                f"granslepc {rows['granslepc dense, values only'][0]:.2f} s, paper "
                f"{rows['paper: state-space numpy eig, values only'][0]:.2f} s")


def _check_against(ctx, what, ms, reference, reference_error, tol=1e-10):
    """Accuracy checks of a ModeSet against an independent dense reference (rad/s).

    Every backward error within ``accepted_error(tol)``; every nonzero reference value
    found; each nonzero mode within ``tol`` (what solve_modes promises, kappa eta <= tol)
    plus ``reference_error`` of the reference value nearest it (its own first-order
    error, 4 kappa eta_ref in reduced units).
    """
    from granslepc.modes import accepted_error
    ctx.check(float(np.max(ms.backward_error)) <= accepted_error(tol),
              f"{what}: backward error {float(np.max(ms.backward_error)):.1e} <= "
              f"{accepted_error(tol):.0e}")
    omega = np.asarray(ms.omega)
    keep = np.abs(reference) > 1e-8 * np.abs(reference).max()
    rz, rerr = reference[keep], reference_error[keep]
    ctx.check(cases.missing(omega, rz) == 0,
              f"{what}: every mode of the reference found ({cases.missing(omega, rz)} missing)")
    ok, worst, bound = cases.within(omega, rz, rerr, tol)
    ctx.check(ok, f"{what}: relative error against the reference {worst:.1e} <= {bound:.1e} "
              "(tol + the reference's own error)")


def plain_pep(prob, nev, target):
    """What a user writes with slepc4py alone: SLEPc's defaults but the shift-and-invert."""
    from granslepc._petsc import SLEPc
    K, B, M = prob.K, prob.B, prob.M
    A0 = K.copy()
    A0.scale(-1.0)
    A1 = B.copy()
    A1.scale(1j)
    pep = SLEPc.PEP().create(prob.comm)
    pep.setOperators([A0, A1, M])
    pep.setDimensions(nev=nev)
    pep.setTarget(target)
    pep.setWhichEigenpairs(SLEPc.PEP.Which.TARGET_MAGNITUDE)
    pep.getST().setType(SLEPc.ST.Type.SINVERT)
    pep.setOptionsPrefix("bench_plain_")
    pep.setFromOptions()
    pep.solve()
    k = pep.getConverged()
    x = M.createVecRight()
    omega = np.empty(k, complex)
    X = np.empty((prob.n, k), complex)
    for i in range(k):
        omega[i] = pep.getEigenpair(i, x)
        X[:, i] = x.getArray() / x.norm()
    pep.destroy()
    for A in (A0, A1, x):
        A.destroy()
    near = np.argsort(np.abs(omega - target))[:nev]
    return omega[near], X[:, near]


def near_target(ctx):
    from granslepc.modes import solve_modes
    name, nev = ("N14", 10) if ctx.quick else ("N400", 50)
    model, prob = cases.case(name, "stick", "contact")
    _ = prob.norms
    target = cases.cloud_target(prob)
    fu = prob.frequency_unit
    M, B, K = prob.to_scipy()
    fig = "near_target"
    ctx.figure(fig, title=f"{nev} modes nearest {target:.3g} (reduced), {name} frictional "
               f"(n = {prob.n}), contact damping xi = 2e-7 s")
    repeat = 3
    rows = {}
    sec, ms = best_of(lambda: solve_modes(prob, nev=nev, target=target * fu, method="pep"),
                      repeat)
    rows["granslepc PEP, tol 1e-10"] = (sec, float(ms.backward_error.max()))
    ms_10 = ms
    sec, ms = best_of(lambda: solve_modes(prob, nev=nev, target=target * fu, method="pep",
                                          tol=1e-12, on_inaccurate="flag",
                                          solver_parameters={"pep_tol": 1e-14}), repeat)
    rows["granslepc PEP, SLEPc tol 1e-14"] = (sec, float(ms.backward_error.max()))
    A, E = companion(M, B, K)
    n = prob.n

    def arpack(op):
        w, V = spla.eigs(A, k=nev, M=E, sigma=target, OPinv=op(), tol=1e-10)
        return w, V[n:] / np.linalg.norm(V[n:], axis=0)

    sec, (w, X) = best_of(lambda: arpack(lambda: companion_inverse(M, B, K, target)), repeat)
    rows["ARPACK eigs, splu of P(sigma)"] = (sec, _eta(prob, w, X))
    w_arpack = w

    def textbook():
        lu = spla.splu((A - target * E).tocsc())
        return spla.LinearOperator(A.shape, matvec=lu.solve, dtype=complex)

    sec, (w, X) = best_of(lambda: arpack(textbook), 1 if n > 1000 else repeat)
    rows["ARPACK eigs, splu of A - sigma E"] = (sec, _eta(prob, w, X))
    sec, (w, X) = best_of(lambda: plain_pep(prob, nev, target), repeat)
    rows["plain slepc4py PEP, SLEPc defaults"] = (sec, _eta(prob, w, X))
    # the inner nev - 5 of ARPACK's set (a tie at its edge is no disagreement), and
    # granslepc's backward errors within what it accepts at each tol
    from granslepc.modes import accepted_error
    arp_near = w_arpack[np.argsort(np.abs(w_arpack - target))]
    for label, ms_, tol_ in (("tol 1e-10", ms_10, 1e-10), ("tol 1e-12", ms, 1e-12)):
        found = ms_.omega_reduced
        ctx.check(cases.missing(found, arp_near[:max(nev - 5, 1)]) == 0,
                  f"{name} near target, granslepc PEP {label}: ARPACK's nearest modes found")
        kept = ~np.asarray(ms_.flagged)  # tol 1e-12 runs with on_inaccurate="flag"
        worst = float(np.max(ms_.backward_error[kept], initial=0.0))
        ctx.check(worst <= accepted_error(tol_),
                  f"{name} near target, granslepc PEP {label}: backward error of the "
                  f"unflagged pairs {worst:.1e} <= {accepted_error(tol_):.0e}")
    base, base_eta = rows["granslepc PEP, tol 1e-10"]
    for method, (sec, eta) in rows.items():
        ctx.row(fig, method=method, seconds=sec, max_eta=eta, time_vs_granslepc=sec / base,
                eta_vs_granslepc=eta / base_eta)
    arp = rows["ARPACK eigs, splu of P(sigma)"]
    plain = rows["plain slepc4py PEP, SLEPc defaults"]
    tight = rows["granslepc PEP, SLEPc tol 1e-14"]
    ctx.say(f"granslepc PEP {base:.2f} s (eta {base_eta:.1e}); ARPACK via P(sigma) "
            f"{arp[0]:.2f} s (eta {arp[1]:.1e}): {arp[0] / base:.1f}x; at SLEPc tol 1e-14 "
            f"granslepc {tight[0]:.2f} s, eta {tight[1]:.1e}: {arp[0] / tight[0]:.1f}x "
            f"ARPACK's time at {tight[1] / arp[1]:.2f}x its eta")
    ctx.say(f"plain slepc4py PEP {plain[0]:.2f} s, eta {plain[1]:.1e}: granslepc takes "
            f"{base / plain[0]:.2f}x its time for a {plain[1] / base_eta:.0f}x smaller eta")
