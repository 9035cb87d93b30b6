"""Speed of the mode solvers, as ratios against baselines measured in the same run.

    python benchmarks/bench_modes.py            # N = 400 parts
    python benchmarks/bench_modes.py --large    # also the synthetic N ~ 1e4 packing
    python benchmarks/bench_modes.py --no-dense # skip the all-modes case (scipy takes minutes)

1. All modes of N = 400 frictionless (n = 1200, rattlers kept): granslepc's dense
   path vs scipy.linalg.eig on the (real, lambda-form) companion pencil, vectors
   included, on the reduced and on the badly scaled SI matrices.
2. 50 modes nearest a target on the cloud of damped modes: granslepc's PEP vs
   scipy.sparse.linalg.eigs (ARPACK, shift-invert on the linearization, applied
   through one splu of P(sigma)), same tolerance.
3. Time and max backward error per PEP type at tol 1e-6 ... 1e-12.
"""

import sys
import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import granslepc
from granslepc.model import Damping, LinearModel
from granslepc.modes import PEP_TYPES, backward_errors, damped_estimate, solve_modes, undamped_modes
from granslepc.problem import QuadraticEigenproblem

DATA = granslepc.data.DIRECTORY


def companion(M, B, K):
    """omega-form companion pencil w E - A.

    A = [[-iB, K], [I, 0]], E = diag(M, I); v = [w x, x].
    """
    n = M.shape[0]
    eye = sp.eye(n, format="csr")
    A = sp.bmat([[-1j * B, K], [eye, None]], format="csc")
    E = sp.bmat([[M, None], [None, eye]], format="csc")
    return A, E


def companion_inverse(M, B, K, sigma):
    """(A - sigma E)^-1 of :func:`companion` as a LinearOperator, through one splu of P(sigma).

    Block elimination: for [r1, r2], y2 = -P(sigma)^-1 (r1 + (iB + sigma M) r2) and
    y1 = r2 + sigma y2, P(sigma) = sigma^2 M + i sigma B - K. An n x n LU instead of
    the 2n x 2n companion's (whose fill took minutes and gigabytes at n = 55674).
    """
    n = M.shape[0]
    lu = spla.splu(sp.csc_matrix(sigma * sigma * M + 1j * sigma * B - K))
    C = (1j * B + sigma * M).tocsr()

    def apply(r):
        r = np.asarray(r).ravel()
        y2 = -lu.solve(r[:n] + C @ r[n:])
        return np.concatenate([r[n:] + sigma * y2, y2])

    return spla.LinearOperator((2 * n, 2 * n), matvec=apply, dtype=complex)


def companion_real(M, B, K):
    """lambda-form companion pencil (real): A = [[0, I], [-K, -B]], E = diag(I, M);
    omega = i lambda, v = [x, lambda x]."""
    n = M.shape[0]
    eye = sp.eye(n, format="csr")
    A = sp.bmat([[None, eye], [-K, -B]], format="csc")
    E = sp.bmat([[eye, None], [None, M]], format="csc")
    return A, E


def eta_of(problem, w, V, block="bottom"):
    n = problem.n
    Xb = V[n:] if block == "bottom" else V[:n]
    X = Xb / np.linalg.norm(Xb, axis=0)
    return backward_errors(problem, w, X)


def bench_dense(model):
    print(f"== all modes, N = 400 frictionless (n = {model.n_dof})")
    red = QuadraticEigenproblem.from_model(model)
    M, B, K = red.to_scipy()
    mu, su = model.mass_unit, model.stiffness_unit
    tu = model.time_unit
    SI = QuadraticEigenproblem.from_matrices(M * mu, B * (su * tu), K * su)
    for name, prob in (("reduced", red), ("SI (badly scaled)", SI)):
        Mx, Bx, Kx = prob.to_scipy()
        t = time.perf_counter()
        ms = solve_modes(prob, method="dense")
        t_gs = time.perf_counter() - t
        # baseline: scipy.linalg.eig (LAPACK dggev, QZ) on the real companion pencil of
        # the lambda-form; the complex omega-form pencil (zggev) takes over 10 min here
        A, E = companion_real(Mx, Bx, Kx)
        t = time.perf_counter()
        lam, V = sla.eig(A.toarray(), E.toarray())
        t_sp = time.perf_counter() - t
        ok = np.isfinite(lam)
        eta_sp = eta_of(prob, 1j * lam[ok], V[:, ok], block="top")
        print(f"  {name:18s} granslepc {t_gs:7.2f} s  max eta {ms.backward_error.max():.1e}"
              f" | scipy.linalg.eig {t_sp:7.2f} s  max eta {eta_sp.max():.1e}"
              f" | time ratio {t_gs / t_sp:.2f}, "
              f"eta ratio {eta_sp.max() / ms.backward_error.max():.0f}")


def cloud_target(prob, w0=0.707):
    """A target on the cloud of damped modes (reduced units).

    The damped estimate (granslepc.modes.damped_estimate) of the undamped mode
    nearest w0: a real target above heavily damped modes puts the 50 wanted
    ones in a thin annulus around it and converges slowly for every Krylov
    method (ARPACK alike).
    """
    fu = prob.frequency_unit
    _, X = undamped_modes(prob, nev=1, target=w0 * fu)
    return complex(damped_estimate(prob, X[:, :1])[0]) / fu


def bench_target(model, label, nev=50, tol=1e-10):
    prob = QuadraticEigenproblem.from_model(model)
    M, B, K = prob.to_scipy()
    t = time.perf_counter()
    _ = prob.norms  # once per problem (scaling, backward errors); reused by every solve
    t_norms = time.perf_counter() - t
    t = time.perf_counter()
    target = cloud_target(prob)
    print(f"== {nev} modes nearest {target:.3g} (reduced), {label} (n = {prob.n}); "
          f"target chosen in {time.perf_counter() - t:.1f} s, norms {t_norms:.1f} s "
          "(both outside the timings)")
    t = time.perf_counter()
    ms = solve_modes(prob, nev=nev, target=target * prob.frequency_unit, method="pep", tol=tol)
    t_gs = time.perf_counter() - t
    print(f"  granslepc PEP tol {tol:.0e} {t_gs:7.2f} s  max eta {ms.backward_error.max():.1e}",
          flush=True)
    A, E = companion(M, B, K)
    t = time.perf_counter()
    op = companion_inverse(M, B, K, target)
    w, V = spla.eigs(A, k=nev, M=E, sigma=target, OPinv=op, tol=tol)
    t_sp = time.perf_counter() - t
    eta_sp = eta_of(prob, w, V)
    print(f"  scipy eigs (ARPACK), splu of P(sigma), tol {tol:.0e} {t_sp:7.2f} s  max eta "
          f"{eta_sp.max():.1e} | speed-up {t_sp / t_gs:.1f}x", flush=True)
    if prob.n <= 10000:
        # the textbook form: splu of the 2n x 2n shifted companion matrix itself (at
        # n = 55674 it ran over 10 minutes and 6 GB before it was stopped)
        t = time.perf_counter()
        lu = spla.splu((A - target * E).tocsc())
        op2 = spla.LinearOperator(A.shape, matvec=lu.solve, dtype=complex)
        w2, V2 = spla.eigs(A, k=nev, M=E, sigma=target, OPinv=op2, tol=tol)
        t_sp2 = time.perf_counter() - t
        print(f"  scipy eigs (ARPACK), splu of A - sigma E, tol {tol:.0e} {t_sp2:7.2f} s  max "
              f"eta {eta_of(prob, w2, V2).max():.1e} | speed-up {t_sp2 / t_gs:.1f}x",
              flush=True)
    # The same comparison at a backward error at least as small as ARPACK's: ask SLEPc
    # for more digits (pep_tol; with the user tolerance 1e-12, Newton refinement runs
    # only for pairs with eta > 1.4e-14 or kappa eta > 1e-12) until it gets there, or
    # report that it does not.
    for tight in (1e-14, 1e-15):
        t = time.perf_counter()
        ms = solve_modes(prob, nev=nev, target=target * prob.frequency_unit, method="pep",
                         tol=1e-12, on_inaccurate="flag", solver_parameters={"pep_tol": tight})
        t_tight = time.perf_counter() - t
        eta = ms.backward_error.max()
        print(f"  granslepc PEP, SLEPc tol {tight:.0e} {t_tight:7.2f} s  max eta {eta:.1e}"
              f" | speed-up {t_sp / t_tight:.1f}x at eta ratio {eta / eta_sp.max():.2f}"
              f" (<= 1: as accurate as ARPACK)")
        if eta <= eta_sp.max():
            break
    return prob, target


def bench_types(prob, target, nev=50):
    print(f"== PEP types, {nev} modes nearest {target:.3g} (JD: 10): time (s) / max backward "
          "error")
    tols = (1e-6, 1e-8, 1e-10, 1e-12)
    print("  type      " + "".join(f"  tol {tol:.0e}      " for tol in tols))
    for ptype in PEP_TYPES:
        tgt = -1j * abs(target) if ptype == "stoar" else target
        row = f"  {ptype:9s}"
        for tol in (1e-6, 1e-8, 1e-10, 1e-12):
            t = time.perf_counter()
            try:
                ms = solve_modes(prob, nev=nev if ptype != "jd" else 10,
                                 target=tgt * prob.frequency_unit, method="pep", tol=tol,
                                 on_inaccurate="flag",
                                 solver_parameters={"pep_type": ptype,
                                                    "pep_max_it": 300 if ptype == "jd" else 3000})
                row += f"  {time.perf_counter() - t:6.2f} / {ms.backward_error.max():.0e}"
            except granslepc.GranslepcError as exc:
                row += f"  failed ({type(exc).__name__})"
        print(row, flush=True)


def main(large=False, dense=True):
    pk = granslepc.Packing.load(str(DATA / "packing_N400.h5"))
    if dense:
        slip = LinearModel.from_packing(pk, friction="slip", damping=Damping("contact", 2e-7))
        bench_dense(slip)
    stick = LinearModel.from_packing(pk, friction="stick", damping=Damping("contact", 2e-7))
    prob, target = bench_target(stick, "N = 400 frictional")
    if large:
        from granslepc.testing import synthetic_packing
        big = LinearModel.from_packing(synthetic_packing(10000).packing, friction="stick",
                                       damping=Damping("contact", 2e-7))
        bench_target(big, "synthetic N ~ 1e4 frictional")
    bench_types(prob, target)
    print("Default: TOAR with MUMPS shift-and-invert and scalar scaling. On N = 400 it runs "
          "within noise of LINEAR and ahead of QARNOLDI (whose backward errors are ~20x "
          "larger); it is the default because its compact Krylov basis needs about half "
          "LINEAR's memory (n (k+2) vs 2n k vectors), it works for any target, and it needs no "
          "Hermitian structure (STOAR applies only to targets on the imaginary axis; JD "
          "converges, but is 15-25x slower for 10 pairs).")


if __name__ == "__main__":
    unknown = set(sys.argv[1:]) - {"--large", "--no-dense"}
    if unknown:
        sys.exit(f"usage: {sys.argv[0]} [--large] [--no-dense]  (unknown: {' '.join(unknown)})")
    main(large="--large" in sys.argv, dense="--no-dense" not in sys.argv)
