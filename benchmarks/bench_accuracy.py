"""Accuracy of each mode method, measured against exact answers (the figures of docs/accuracy.md).

    python benchmarks/bench_accuracy.py           # N = 14 and N = 400, about a minute
    python benchmarks/bench_accuracy.py --quick   # N = 14 only

1. Proportional damping B = xi K (exact roots from omega_n0 of scipy's eigh of (K, M)),
   shipped packings, frictionless, xi = 0.1 xi_c of the lowest mode: per method the
   largest backward error, the largest error against the exact root, the largest
   reported bound kappa eta, and their ratio.
2. Contact damping (the paper's): backward errors, and the agreement of the methods with
   the dense path.
3. Near the exceptional point xi = xi_c (1 + delta): condition number, error and bound of
   the coalescing pair.
4. Heavy damping xi >> xi_c: what the dense path achieves.
5. Zero modes: a column of frictionless grains (floppy lateral motions), rattlers kept.
6. A badly scaled problem (||M|| = 1e-3, ||K|| = 1e9): backward errors per method.

Things to try: friction "stick" in part 1 (--stick); other targets.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.linalg as sla

import granslepc
from granslepc import Packing
from granslepc.model import Damping, LinearModel
from granslepc.modes import (
    PEP_TYPES,
    determinant_zeros,
    solve_modes,
    solve_state_space,
    undamped_modes,
)
from granslepc.problem import QuadraticEigenproblem

EPS = np.finfo(float).eps


def exact_roots(w0, xi):
    """The 2n roots of omega^2 + i xi w0^2 omega - w0^2 (both halves), without cancellation."""
    out = []
    for w in w0:
        a = xi * w / 2
        if a < 1:
            r = w * (np.sqrt((1 - a) * (1 + a)) - 1j * a)
            out += [r, -np.conj(r)]
        else:
            s = np.sqrt((a - 1) * (a + 1))
            out += [-1j * w * (a + s), -1j * w / (a + s)]
    return np.array(out)


def errors(ms, exact):
    """Relative distance of each computed mode to the nearest exact root."""
    return np.array([np.min(np.abs(exact - w)) / abs(w) for w in ms.omega])


def row(name, ms, exact=None, seconds=None):
    err = ratio = at = ""
    if exact is not None:
        e = errors(ms, exact)
        r = e / ms.error_bound
        j = int(np.argmax(r))
        # the mode where the bound is least honest: its error, in units of eps
        err, ratio, at = f"{e.max():9.1e}", f"{r[j]:6.2f}", f"{e[j] / EPS:7.0f}"
    t = "" if seconds is None else f"{seconds:7.2f}"
    print(f"  {name:<22} {len(ms):5d} {ms.backward_error.max():9.1e} "
          f"{np.median(ms.backward_error):9.1e} {err:>9} {ms.error_bound.max():9.1e} "
          f"{ratio:>6} {at:>7} {t:>7}")


def header():
    print(f"  {'method':<22} {'modes':>5} {'max eta':>9} {'med eta':>9} {'max err':>9} "
          f"{'max bound':>9} {'err/bd':>6} {'err/eps':>7} {'s':>7}")
    print("  (err/bd: the largest ratio of error to bound; err/eps: that mode's error)")


def timed(f):
    t = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t


def undamped(model):
    M, _, K = model.to_scipy()
    return np.sqrt(sla.eigh(K.toarray(), M.toarray(), eigvals_only=True)) * model.frequency_unit


def methods_on(model, exact, nev, mid, run_dense=True):
    """Every method on one model; ``mid``: a target between two modes (rad/s)."""
    header()
    if run_dense:
        ms, t = timed(lambda: solve_modes(model, method="dense"))
        row("dense (all modes)", ms, exact, t)
    for ptype in PEP_TYPES:
        try:
            ms, t = timed(lambda p=ptype: solve_modes(model, nev=nev, target=mid, method="pep",
                                                      solver_parameters={"pep_type": p}))
            row(f"pep {ptype}", ms, exact, t)
        except granslepc.GranslepcError as exc:
            print(f"  pep {ptype:<18} {type(exc).__name__}: {str(exc)[:90]}")
    ms, t = timed(lambda: solve_state_space(model_problem(model), nev=2 * nev, target=mid))
    row("state space (EPS)", ms, exact, t)
    if model.n_dof <= 2000:
        near = exact[np.argsort(np.abs(exact - mid))][:4]
        ms, t = timed(lambda: determinant_zeros(model_problem(model), near * (1 + 1e-4)))
        row("determinant (4 zeros)", ms, exact, t)


def model_problem(model):
    return QuadraticEigenproblem.from_model(model)


def part1(n, friction):
    pk = granslepc.data.packing(f"N{n}")
    base = LinearModel.from_packing(pk, friction=friction, damping=Damping("proportional", 0.0))
    w0 = undamped(base)
    xi = 0.1 * 2 / w0.min()
    model = base.with_xi(xi)
    exact = exact_roots(w0, xi)
    half = np.sort_complex(exact[exact.real > 0])
    mid = 0.5 * (half[len(half) // 2] + half[len(half) // 2 + 1])
    print(f"\n1. N = {n} {friction}, proportional xi = 0.1 xi_c = {xi:.3g} s, n = {model.n_dof},"
          f" omega_n0 in [{w0.min():.4g}, {w0.max():.4g}] rad/s")
    methods_on(model, exact, 20, mid)
    # undamped modes against eigh
    w, _ = undamped_modes(model, nev=20, target=abs(mid))
    ref = w0[np.argsort(np.abs(w0 - abs(mid)))[:20]]
    print(f"  {'undamped (EPS GHEP)':<22} {20:5d} {'':>9} {'':>9} "
          f"{np.max(np.abs(np.sort(w) - np.sort(ref)) / np.sort(ref)):9.1e}")


def part2(n):
    pk = granslepc.data.packing(f"N{n}")
    model = LinearModel.from_packing(pk, friction="slip", damping=Damping("contact", 2e-7))
    every = solve_modes(model, method="dense").full().omega
    half = np.sort_complex(every[every.real > 0])
    mid = 0.5 * (half[len(half) // 2] + half[len(half) // 2 + 1])
    print(f"\n2. N = {n} slip, contact damping xi = 2e-7 s (no exact answer: the dense path "
          "as reference)")
    methods_on(model, every, 20, mid, run_dense=True)


def part3():
    pk = granslepc.data.packing("N14")
    base = LinearModel.from_packing(pk, friction="slip", damping=Damping("proportional", 0.0))
    w0 = undamped(base)
    print("\n3. Near the exceptional point, N = 14 slip, xi = xi_c (1 + delta) of the lowest mode")
    print(f"  {'delta':>8} {'kappa pair':>10} {'kappa rest':>10} {'err pair':>9} "
          f"{'bound pair':>10} {'max eta':>9} {'modes (full)':>12}")
    for delta in (1e-2, 1e-4, 1e-6, 1e-8, 1e-10, 0.0, -1e-8, -1e-4):
        xi = (1 + delta) * 2 / w0.min()
        ms = solve_modes(base.with_xi(xi), method="dense")
        full = ms.full()
        exact = exact_roots(w0, xi)
        pair = np.zeros(len(full), bool)
        pair[np.argsort(np.abs(full.omega + 1j * w0.min()))[:2]] = True  # the coalescing two
        err = errors(full, exact)
        print(f"  {delta:8.0e} {full.condition[pair].max():10.1e} "
              f"{full.condition[~pair].max():10.1e} {err[pair].max():9.1e} "
              f"{full.error_bound[pair].max():10.1e} {full.backward_error.max():9.1e} "
              f"{len(full):5d} of {len(exact)}")


def part4():
    pk = granslepc.data.packing("N14")
    base = LinearModel.from_packing(pk, friction="slip", damping=Damping("proportional", 0.0))
    w0 = undamped(base)
    print("\n4. Heavy damping, N = 14 slip, dense path (on_inaccurate='flag')")
    print(f"  {'xi/xi_c':>8} {'max eta':>9} {'flagged':>7} {'max err':>9} {'modes (full)':>12}")
    for f in (10, 30, 100, 300, 1000):
        xi = f * 2 / w0.min()
        ms = solve_modes(base.with_xi(xi), method="dense", on_inaccurate="flag")
        exact = exact_roots(w0, xi)
        print(f"  {f:8g} {ms.backward_error.max():9.1e} {int(ms.flagged.sum()):7d} "
              f"{errors(ms, exact).max():9.1e} {len(ms.full()):5d} of {len(exact)}")


def part5():
    R = 1e-3
    n = 6
    z = R + np.arange(n + 1) * (2 * R - 1e-6 * R)
    pos = np.column_stack([np.full(n + 1, 2.5e-3), np.full(n + 1, 2.5e-3), z])
    fixed = np.zeros(n + 1, bool)
    fixed[0] = True
    pk = Packing(positions=pos, radii=np.full(n + 1, R), fixed=fixed,
                 box=[5e-3, 5e-3, z[-1] + 2 * R], gravity=[0, 0, 0])
    print("\n5. Zero modes: a column of 6 frictionless grains, rattlers kept, "
          "2 floppy motions per grain (12)")
    for reg in (0.0, 1e-8):
        model = LinearModel.from_packing(pk, friction="slip", rattlers="keep",
                                         regularization=reg, damping=Damping("proportional",
                                                                             1e-7))
        ms = solve_modes(model, method="dense")
        small = np.sort(np.abs(ms.omega))[:14]
        print(f"  regularization {reg:g}: zero_modes = {ms.zero_modes}, modes = {len(ms)}, "
              f"smallest |omega| (rad/s): {', '.join(f'{v:.1e}' for v in small[:3])} ... "
              f"{small[11]:.1e}, next {small[12]:.3g}")


def part6():
    rng = np.random.default_rng(7)
    n = 40
    M = np.diag(rng.uniform(0.5e-3, 1e-3, n))
    K = 0.25e9 * (np.diag(np.full(n, 2.0)) - np.diag(np.ones(n - 1), 1)
                  - np.diag(np.ones(n - 1), -1))
    Q = rng.standard_normal((n, n))
    Bm = Q @ Q.T / np.linalg.norm(Q @ Q.T, 2)
    print("\n6. Badly scaled: ||M|| = 1e-3, ||K|| = 1e9, ||B|| = 1e-1 / 1e3 / 1e5; tol 1e-14")
    for nb in (1e-1, 1e3, 1e5):
        prob = QuadraticEigenproblem.from_matrices(M, nb * Bm, K)
        every = solve_modes(prob, method="dense", tol=1e-14)
        mid = 0.5 * (every.omega[10] + every.omega[11])
        out = [f"dense {every.backward_error.max():.1e}"]
        for ptype in PEP_TYPES:
            try:
                ms = solve_modes(prob, nev=6, target=mid, method="pep", tol=1e-14,
                                 solver_parameters={"pep_type": ptype})
                out.append(f"{ptype} {ms.backward_error.max():.1e}")
            except granslepc.GranslepcError as exc:
                out.append(f"{ptype} {type(exc).__name__}")
        ms = solve_state_space(prob, nev=6, target=mid, tol=1e-14)
        out.append(f"state space {ms.backward_error.max():.1e}")
        print(f"  ||B|| = {nb:g}: " + ", ".join(out))


def main(quick: bool = False, stick: bool = False) -> None:
    print("granslepc accuracy benchmark (eps = 2.2e-16; eta: backward error, err: relative "
          "error against the exact root, bound: kappa eta)")
    friction = "stick" if stick else "slip"
    part1(14, friction)
    if not quick:
        part1(400, friction)
    part2(14 if quick else 400)
    part3()
    part4()
    part5()
    part6()


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 14 only")
    parser.add_argument("--stick", action="store_true", help="perfect stick in part 1")
    a = parser.parse_args()
    main(quick=a.quick, stick=a.stick)
