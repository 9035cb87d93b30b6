"""Speed and memory of the built-in DEM.

    python benchmarks/bench_dem.py [--sizes 400 4000] [--steps 2000] [--no-generate]

For each size (number of mobile grains) a laterally periodic settling test is
made in a separate process (so that its peak RSS is its own): the shipped
N = 400 packing (data/packing_N400.h5) is tiled k x k laterally (k = 1 for
400, k = 3 for 4000: 3600 mobile grains on 603 wall grains), the mobile grains
are dilated vertically by 5% (every gap opens) and given random velocities of
0.05 m/s, and the damped Hertz-Mindlin DEM (mu = 0.5, constant dashpots, gravity)
integrates the re-settling for ``--steps`` steps. Printed:

- particle-steps per second of ``Simulation.run`` (neighbour-list rebuilds
  included) for the re-settling ("settling", mostly falling grains) and for the
  settled packing itself ("dense", every contact loaded, small velocities);
- the baseline measured in the same process: one force evaluation of a plain
  vectorised numpy implementation of the same Hertz + tangential-spring forces
  over the same pair list (the "numpy alone" way), and the ratio;
- peak RSS of the process (VmHWM) and its ratio to the N = 400 process, and
  its rise above the level after imports and compilation (per grain: the DEM's
  own memory, which must stay constant per grain, i.e. linear in N);
- the wall time of ``generate_packing(400, seed=2026)`` (skipped with --no-generate).

Goal (issue 3): >= 1e6 particle-steps/s at N = 4000 on this 2-core machine, and
the N = 400 packing in under 2 minutes. Things to try: ``--steps 10000``;
``NUMBA_NUM_THREADS`` has no effect (the kernels are serial, for bitwise
determinism).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _vmhwm_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def tiled(packing, k):
    """The packing repeated k x k times laterally (a periodic packing tiles exactly)."""
    from granslepc import Packing
    if k == 1:
        return packing
    L = packing.box[:2]
    shifts = [(a * L[0], b * L[1]) for a in range(k) for b in range(k)]
    pos = np.concatenate([packing.positions + [sx, sy, 0.0] for sx, sy in shifts])
    box = np.array([k * L[0], k * L[1], packing.box[2]])
    return Packing(positions=pos, radii=np.tile(packing.radii, k * k),
                   fixed=np.tile(packing.fixed, k * k), box=box, periodic=packing.periodic,
                   gravity=packing.gravity, grains=packing.grains)


def numpy_step(sim, ft):
    """One force evaluation with plain numpy over the simulation's pair list (baseline)."""
    pi, pj, ps = sim._pairs
    x, radii = sim.positions, sim.radii
    d = x[pj] + ps * sim.box - x[pi]
    r = np.linalg.norm(d, axis=1)
    delta = radii[pi] + radii[pj] - r
    on = delta > 0
    n = d / r[:, None]
    rstar = radii[pi] * radii[pj] / (radii[pi] + radii[pj])
    a = np.sqrt(rstar * np.where(on, delta, 0.0))
    fn = 4.0 / 3.0 * sim._estar * a * np.where(on, delta, 0.0)
    kt = 8.0 * sim._gstar * a
    li = radii[pi] - 0.5 * delta
    lj = radii[pj] - 0.5 * delta
    vrel = sim.velocities[pj] - sim.velocities[pi] + np.cross(
        n, li[:, None] * sim.angular_velocities[pi] + lj[:, None] * sim.angular_velocities[pj])
    vn = (vrel * n).sum(axis=1)
    vt = vrel - vn[:, None] * n
    ft = ft - (ft * n).sum(axis=1)[:, None] * n - kt[:, None] * vt * sim.dt
    cap = 0.5 * fn
    norm = np.linalg.norm(ft, axis=1)
    ft = np.where((norm > cap)[:, None], ft * (cap / np.maximum(norm, 1e-300))[:, None], ft)
    ft[~on] = 0.0
    f = fn[:, None] * n + ft
    F = np.zeros_like(x)
    np.add.at(F, pj, f)
    np.add.at(F, pi, -f)
    T = np.zeros_like(x)
    m = np.cross(n, ft)
    np.add.at(T, pi, -li[:, None] * m)
    np.add.at(T, pj, -lj[:, None] * m)
    return F, T, ft


def child(size: int, steps: int) -> dict:
    import granslepc.data
    from granslepc import Packing
    from granslepc.dem import DemDamping, Simulation

    base = Packing.load(granslepc.data.packing_path("N400"))
    k = max(1, round(math.sqrt(size / base.n_mobile)))
    packing = tiled(base, k)
    Simulation(tiled(base, 1), mu=0.5).run(steps=2)  # imports and compilation, not counted
    rss0 = _vmhwm_mb()
    # dense: the settled packing itself, every contact active, with small velocities
    dense = Simulation(packing, mu=0.5, damping=DemDamping.constant(1e-2))
    dense.velocities[~packing.fixed] = 1e-4
    dense.run(steps=10)
    t0 = time.perf_counter()
    dense.run(steps=steps)
    t_dense = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    pos = np.array(packing.positions)
    mobile = ~packing.fixed
    r = float(packing.radii.mean())
    pos[mobile, 2] *= 1.05  # vertical dilation: every gap opens, no new overlap
    box = packing.box.copy()
    box[2] *= 1.05
    packing = packing.replace(positions=pos, box=box)
    m = float(packing.grains.mass(r))
    sim = Simulation(packing, mu=0.5, damping=DemDamping.constant(0.05 * math.sqrt(m * 1e5)))
    sim.velocities[mobile] = rng.normal(0.0, 0.05 / math.sqrt(3), (int(mobile.sum()), 3))
    sim.run(steps=10)  # compile / warm caches
    t0 = time.perf_counter()
    sim.run(steps=steps)
    t_run = time.perf_counter() - t0
    n = sim.n_grains
    ft = np.zeros((sim._pairs[0].shape[0], 3))
    reps = max(3, min(50, steps // 20))
    t0 = time.perf_counter()
    for _ in range(reps):
        numpy_step(sim, ft)
    t_np = (time.perf_counter() - t0) / reps
    return {"size": size, "n_grains": n, "n_mobile": int(mobile.sum()), "steps": steps,
            "pairs": int(sim._pairs[0].shape[0]), "contacts": len(sim.contacts()),
            "run_s": t_run, "rate": n * steps / t_run, "numpy_rate": n / t_np,
            "dense_rate": n * steps / t_dense, "dense_contacts": len(dense.contacts()),
            "peak_rss_mb": _vmhwm_mb(), "rss_rise_mb": _vmhwm_mb() - rss0}


def main(sizes=(400, 4000), steps=2000, generate=True) -> list[dict]:
    results = []
    for size in sizes:
        out = subprocess.run([sys.executable, __file__, "--child", str(size), "--steps",
                              str(steps)], capture_output=True, text=True, check=True)
        results.append(json.loads(out.stdout.strip().splitlines()[-1]))
    base_rss = results[0]["peak_rss_mb"]
    print(f"{'grains':>7} {'mobile':>7} {'contacts':>8} {'steps':>6} {'settling':>10} "
          f"{'dense':>10} {'numpy':>10} {'dense/numpy':>11} {'peak RSS MB':>12} "
          f"{'RSS ratio':>9} {'rise MB':>8} {'kB/grain':>8}   (rates in particle-steps/s)")
    for r in results:
        print(f"{r['n_grains']:7d} {r['n_mobile']:7d} {r['dense_contacts']:8d} {r['steps']:6d} "
              f"{r['rate']:10.3g} {r['dense_rate']:10.3g} {r['numpy_rate']:10.3g} "
              f"{r['dense_rate'] / r['numpy_rate']:11.1f} {r['peak_rss_mb']:12.1f} "
              f"{r['peak_rss_mb'] / base_rss:9.2f} {r['rss_rise_mb']:8.2f} "
              f"{1024 * r['rss_rise_mb'] / r['n_grains']:8.2f}")
    if len(results) > 1:
        a, b = results[0], results[-1]
        print(f"grains ratio {b['n_grains'] / a['n_grains']:.2f}, time per step ratio "
              f"{(b['run_s'] / b['steps']) / (a['run_s'] / a['steps']):.2f}")
    if generate:
        from granslepc.dem import generate_packing
        t0 = time.perf_counter()
        generate_packing(400, 2026)
        t_gen = time.perf_counter() - t0
        print(f"generate_packing(400): {t_gen:.1f} s  (goal < 120 s: ratio {t_gen / 120:.2f})")
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[400, 4000])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--no-generate", action="store_true")
    parser.add_argument("--child", type=int, default=None)
    a = parser.parse_args()
    if a.child is not None:
        print(json.dumps(child(a.child, a.steps)))
    else:
        main(a.sizes, a.steps, not a.no_generate)
