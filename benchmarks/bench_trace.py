"""Speed of mode tracing in xi (trace_modes), as ratios against a baseline in the same run.

    python benchmarks/bench_trace.py            # both parts
    python benchmarks/bench_trace.py --quick    # a 25-point grid for the N = 400 part
    python benchmarks/bench_trace.py --skip-baseline

1. The paper's Fig. 4 scenario: the three modes of the shipped N = 400 frictionless
   packing (contact damping) nearest omega_n0 = 6.5, 10.2 and 15 x 1e3 rad/s, from
   xi = 0 through their critical damping and beyond (a 100-point grid up to 0.5 ms),
   omega resolved to 1e-8 (tol = 1e-8: backward error <= 1e-10 at every point).
   Baseline: what a user of the mode solver would do, the paper's method with a PEP in
   place of Matlab's eig -- at every grid point and for every branch the continuation
   computed (the mode, and past xi_c its partner branch), a fresh ``solve_modes`` at
   that xi (no warm start), shift at the branch's previous value, the mode nearest it.
   The baseline is handed the continuation's previous values as targets, which only
   helps it. Goal: >= 10x faster than the baseline, and under 10 s.
2. All 84 trajectories of the shipped N = 14 frictionless packing (contact damping,
   the paper's Fig. 3), 100 grid points through every xi_c. Goal: under 5 s.

Printed: wall time, time per traced point, linear solves (factorizations and solves
with them) per point, and the machine's load average (the 2-core machine is shared,
so absolute times vary from run to run; the ratio is measured in one run).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import granslepc
import granslepc.data
from granslepc.model import Damping, LinearModel
from granslepc.modes import solve_modes


def load(n):
    pack = granslepc.data.packing(f"N{n}")
    return LinearModel.from_packing(pack, friction="slip", damping=Damping("contact", 0.0))


def report(label, tr, seconds):
    points = int(np.isfinite(tr.omega).sum() + np.isfinite(tr.partner).sum())
    work = {k: int(v.sum()) for k, v in tr.work.items()}
    print(f"  {label}: {seconds:.2f} s, {points} points, {1e3 * seconds / points:.1f} ms per "
          f"point; per point {work['factorizations'] / points:.2f} factorizations + "
          f"{work['solves'] / points:.2f} solves ({work['steps']} steps, "
          f"{work['fallbacks']} eigensolver fallbacks)")
    print(f"  max backward error {np.nanmax(tr.backward_error):.1e}, xi_c (ms) "
          f"{np.round(tr.xi_c * 1e3, 4)}, departure from 2/omega_n0 "
          f"{np.round(tr.xi_c_departure, 3)}")
    return points


def baseline(model, tr, tol):
    """One fresh solve_modes per computed point (xi > 0), shift at the branch's previous value."""
    t0 = time.perf_counter()
    agree, count = 0, 0
    for j in range(tr.n_modes):
        for values in (tr.omega[:, j], tr.partner[:, j]):
            prev = None
            for i, xi in enumerate(tr.xi):
                if not np.isfinite(values[i]):
                    prev = None
                    continue
                if xi == 0:  # the undamped frequency itself: nothing to solve
                    prev = values[i]
                    continue
                target = values[i - 1] if prev is not None else (
                    tr.omega[i - 1, j] if i else tr.omega_n0[j])
                ms = solve_modes(model.with_xi(xi), nev=1, target=complex(target),
                                 method="pep", tol=tol)
                w = ms.full().omega
                w = w[np.argmin(np.abs(w - target))]
                agree += abs(w - values[i]) <= 1e-7 * abs(values[i])
                count += 1
                prev = w
    return time.perf_counter() - t0, agree, count


def part1(quick, skip_baseline):
    n_xi = 25 if quick else 100
    model = load(400)
    xi = np.linspace(0.0, 5e-4, n_xi)
    starts = [6.5e3, 10.2e3, 15e3]
    tol = 1e-8
    print(f"== Fig. 4: N = 400 frictionless, contact damping, starts {starts} rad/s, "
          f"{n_xi} values of xi in [0, 0.5] ms, tol {tol:g}")
    t0 = time.perf_counter()
    tr = granslepc.trace_modes(model, xi, start=starts, tol=tol)
    t_trace = time.perf_counter() - t0
    print(f"  traced omega_n0 (rad/s): {np.round(tr.omega_n0, 1)}")
    points = report("continuation", tr, t_trace)
    if skip_baseline:
        return
    t_base, agree, count = baseline(model, tr, tol)
    print(f"  baseline (fresh PEP per point): {t_base:.2f} s, {count} solves, "
          f"{1e3 * t_base / count:.1f} ms per point; same eigenvalue as the continuation "
          f"(1e-7) at {agree} of {count} points")
    print(f"  ratio baseline / continuation: {t_base / t_trace:.1f}x (goal >= 10x), "
          f"continuation {t_trace:.1f} s (goal < 10 s); {points} points")


def part2():
    model = load(14)
    w0 = granslepc.QuadraticEigenproblem.from_model(model).undamped_frequencies()
    xi = np.linspace(0.0, 1.3 * 2 / (w0[0] * model.frequency_unit), 100)
    print(f"== Fig. 3: N = 14 frictionless, contact damping, start='all', 100 values of xi "
          f"in [0, {xi[-1] * 1e3:.3g}] ms")
    t0 = time.perf_counter()
    tr = granslepc.trace_modes(model, xi, start="all")
    t_trace = time.perf_counter() - t0
    print(f"  {tr.n_modes} trajectories, {int(np.isfinite(tr.xi_c).sum())} through xi_c")
    report("continuation", tr, t_trace)
    print(f"  goal: under 5 s; took {t_trace:.1f} s")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="25-point grid for N = 400")
    parser.add_argument("--skip-baseline", action="store_true")
    args = parser.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.1f} (2 cores)")
    part1(args.quick, args.skip_baseline)
    part2()
    print(f"load average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
