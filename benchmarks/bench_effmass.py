"""Speed and agreement of the effective mass M~(omega), every ratio measured in one run.

    python benchmarks/bench_effmass.py [--parts modal dem fig2 lammps] [--frictions slip stick]
                                       [--steps 2000] [--repeat 3]

Parts (each prints its numbers and the ratio to its same-run baseline):

- ``modal``: the shipped N = 400 packing, contact damping xi = 0.08 ms, a
  2000-frequency sweep over [0, 6e4] rad/s: the modal expansion from all
  2n modes (``solve_modes(method="dense")``, timed apart) against the direct
  sweep (one MUMPS LU per frequency, symbolic analysis kept) and against a fresh
  ``scipy.sparse.linalg.spsolve`` per frequency on the same matrices (on 40 of
  the frequencies). Goals: modal < 2 s; direct <= 5 ms per frequency and >= 2x
  spsolve. The modal-direct agreement over the 2000 frequencies is printed (it
  must be <= 1e-8: for the frictional packing this is the full-spectrum check
  that is too slow for the test suite).
- ``dem``: the shipped N = 14 packing, frictionless, xi = 0.08 ms: one broadband
  (chirp) run over [2.5e4, 4e5] rad/s against a 50-frequency sinusoidal sweep
  over the same band, at the same 50 frequencies, both with ``shake``'s
  defaults (every run repeated at half the amplitude for the linearity check;
  the broadband's run of the packing left alone serves both of its runs), then
  both without the check. Goal: >= 20x cheaper; their agreement and each
  one's against the frequency domain are printed.
- ``fig2``: the paper's Fig. 2 comparison on the shipped N = 400 packing
  (frictionless), xi = 0.08 and 0.8 ms: broadband DEM over [1.5e3, 3e4] rad/s
  (with the halved-amplitude linearity check) and 4 sinusoidal runs, against
  the direct frequency-domain solves. Printed: agreement (goal within 2 %, of
  |M~|), wall time, the DEM step against the undamped stable step (explicit,
  automatic) and against the explicit damped step it replaces.
- ``lammps``: DEM throughput (particle-steps per second) on the N = 400
  packing tiled 3 x 3 (4230 grains), same time step, dense contacts (the
  settled packing, velocities 1e-4 m/s), Hertz + Mindlin with mu = 0.5 and small
  dashpots, wall-wall pairs excluded in both: granslepc's explicit kernel
  against LAMMPS GRANULAR (``pair granular hertz/material ... tangential
  mindlin``) run as a separate program from ``.venv-lammps``
  (scripts/setup_bench.sh; never a granslepc dependency), best of ``--repeat``
  interleaved runs each. Goal >= 1x LAMMPS. Also printed: the shaking runs'
  implicit-dashpot steps (frictionless and perfect stick) on the same packing.

The machine is shared: timings are noisy, compare the ratios. Things to try:
``--frictions stick`` alone (the paper's frictional model, minutes for its dense
modes), ``--steps 5000``, ``-gs_meff_pc_factor_mat_solver_type superlu_dist``.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _load(n):
    import granslepc.data
    return granslepc.data.packing(f"N{n}")


def _rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def part_modal(frictions, n_freq=2000, xi=8e-5):
    import scipy.sparse.linalg as spla

    import granslepc
    from granslepc.model import Damping, LinearModel
    from granslepc.modes import solve_modes
    packing = _load(400)
    w = np.linspace(0.0, 6e4, n_freq)
    out = {}
    for friction in frictions:
        model = LinearModel.from_packing(packing, friction=friction,
                                         damping=Damping("contact", xi))
        t0 = time.perf_counter()
        modes = solve_modes(model, method="dense")
        t_modes = time.perf_counter() - t0
        t0 = time.perf_counter()
        modal = granslepc.effective_mass(model, w, method="modal", modes=modes)
        t_modal = time.perf_counter() - t0
        t0 = time.perf_counter()
        direct = granslepc.effective_mass(model, w)
        t_direct = time.perf_counter() - t0
        M, B, K = model.to_scipy()
        kw = model.vector_to_numpy(model.wall_stiffness).real
        bw = model.vector_to_numpy(model.wall_damping).real * model.xi_reduced
        mw = model.vector_to_numpy(model.mass_weights).real
        sub = w[:: max(1, n_freq // 40)] * model.time_unit
        t0 = time.perf_counter()
        fresh = np.array([mw @ spla.spsolve((K - s * s * M - 1j * s * B).tocsc(),
                                            -(kw - 1j * s * bw)) for s in sub])
        t_sp = (time.perf_counter() - t0) / sub.size
        agree_sp = _rel(fresh * model.mass_unit, direct.mass[:: max(1, n_freq // 40)])
        per = t_direct / n_freq
        out[friction] = dict(n_dof=model.n_dof, modes_s=t_modes, modal_s=t_modal,
                             direct_ms=1e3 * per, spsolve_ms=1e3 * t_sp,
                             modal_vs_direct=_rel(modal.mass, direct.mass))
        print(f"[modal] N=400 {friction:5s} n={model.n_dof}: dense modes {t_modes:.1f} s "
              f"(not in the sweep); {n_freq}-frequency sweep: modal {t_modal:.2f} s "
              f"(goal < 2 s: {t_modal / 2:.2f} of it), direct {1e3 * per:.2f} ms/frequency "
              f"(goal <= 5 ms: ratio {1e3 * per / 5:.2f}), fresh spsolve {1e3 * t_sp:.2f} "
              f"ms/frequency -> direct is {t_sp / per:.2f}x faster (goal >= 2x); "
              f"max |modal - direct| / max|M~| = {out[friction]['modal_vs_direct']:.2e} "
              f"(<= 1e-8), spsolve vs direct {agree_sp:.1e}", flush=True)
    return out


def part_dem(xi=8e-5, band=(2.5e4, 4e5), n_freq=50):
    import granslepc
    from granslepc.model import Damping, LinearModel
    packing = _load(14)
    d = Damping("contact", xi)
    granslepc.shake(packing, damping=d, omega=[5e4], check_linearity=False)  # compile
    fd = None
    out = {}
    # as a user runs them, shake's defaults on both sides (each run repeated at W/2 for
    # the linearity check), then both without the check
    for label, lin in (("defaults", True), ("no linearity check", False)):
        t0 = time.perf_counter()
        broad = granslepc.shake(packing, damping=d, band=band, points=n_freq,
                                check_linearity=lin)
        t_broad = time.perf_counter() - t0
        t0 = time.perf_counter()
        sweep = granslepc.shake(packing, damping=d, omega=broad.omega, check_linearity=lin)
        t_sweep = time.perf_counter() - t0
        if fd is None:
            fd = granslepc.effective_mass(LinearModel.from_packing(packing, damping=d),
                                          broad.omega)
        scale = np.abs(fd.mass)
        a = float((np.abs(broad.mass - sweep.mass) / np.abs(sweep.mass)).max())
        eb = float((np.abs(broad.mass - fd.mass) / scale).max())
        es = float((np.abs(sweep.mass - fd.mass) / scale).max())
        runs = 2 if lin else 1
        steps_sweep = runs * sum(r["steps"] for r in sweep.info["runs"])
        steps_broad = (runs + 1) * broad.info["steps"]  # and the packing left alone
        print(f"[dem] N=14 slip xi={xi * 1e3:g} ms, band {band[0]:g}-{band[1]:g} rad/s, "
              f"{broad.omega.size} frequencies, {label}: broadband {t_broad:.3f} s "
              f"({runs + 1} runs of {broad.info['steps']} steps, record "
              f"{1e3 * broad.info['steps'] * broad.info['dt']:.2f} ms), sinusoidal sweep "
              f"{t_sweep:.2f} s ({steps_sweep} steps) -> broadband {t_sweep / t_broad:.1f}x "
              f"cheaper (goal >= 20x; {steps_sweep / steps_broad:.1f}x in steps); broadband "
              f"vs sinusoidal max {100 * a:.3f} % (goal 2 %), vs frequency domain: broadband "
              f"{100 * eb:.3f} %, sinusoidal {100 * es:.3f} %", flush=True)
        out[label] = dict(broad_s=t_broad, sweep_s=t_sweep, agreement=a, broad_vs_fd=eb,
                          sweep_vs_fd=es)
    return out


def part_fig2(xis=(8e-5, 8e-4), band=(1.5e3, 3e4), points=60):
    import granslepc
    from granslepc.dem import DemDamping, Simulation
    from granslepc.model import Damping, LinearModel
    packing = _load(400)
    out = {}
    for xi in xis:
        d = Damping("contact", xi)
        model = LinearModel.from_packing(packing, damping=d)
        t0 = time.perf_counter()
        broad = granslepc.shake(packing, damping=d, band=band, points=points)
        t_broad = time.perf_counter() - t0
        picks = np.geomspace(band[0] * 1.5, band[1] / 1.5, 4)
        t0 = time.perf_counter()
        sine = granslepc.shake(packing, damping=d, omega=picks, check_linearity=False)
        t_sine = time.perf_counter() - t0
        fb = granslepc.effective_mass(model, broad.omega)
        fs = granslepc.effective_mass(model, picks)
        eb = np.abs(broad.mass - fb.mass) / np.abs(fb.mass)
        es = np.abs(sine.mass - fs.mass) / np.abs(fs.mass)
        dt = broad.info["dt"]
        explicit = Simulation(packing, mu=0.0, damping=DemDamping.contact(xi)).dt
        undamped = broad.info["dt_undamped_explicit"]
        out[xi] = dict(broad_err=float(eb.max()), sine_err=float(es.max()), broad_s=t_broad,
                       sine_s=t_sine, dt=dt, dt_over_undamped=dt / undamped,
                       dt_over_explicit=dt / explicit,
                       linearity=float(np.nanmax(broad.linearity)))
        print(f"[fig2] N=400 slip xi={xi * 1e3:g} ms: broadband {broad.omega.size} frequencies "
              f"in {band[0]:g}-{band[1]:g} rad/s, {t_broad:.1f} s (with the W/2 repeat), "
              f"max |DEM - direct| / |M~| = {100 * eb.max():.3f} % (median "
              f"{100 * np.median(eb):.3f} %, goal 2 %), linearity {np.nanmax(broad.linearity):.1e}"
              f"; 4 sinusoidal runs {t_sine:.1f} s, max {100 * es.max():.3f} %; DEM step "
              f"{dt:.3g} s = {dt / undamped:.2f} x the undamped stable step ({undamped:.3g} s), "
              f"{dt / explicit:.0f} x the explicit damped step ({explicit:.3g} s); contact "
              f"events {int(broad.opened_contacts.max())} opened, "
              f"{int(broad.slipped_contacts.max())} slipped", flush=True)
    return out


def _lammps_inputs(packing, dt, steps, directory, mu=0.5, dashpot=1e-2):
    g = packing.grains
    zlo = float((packing.positions[:, 2] - packing.radii).min()) - float(packing.radii.max())
    data = Path(directory) / "packing.data"
    with open(data, "w") as f:
        f.write(f"granslepc packing\n\n{packing.n_grains} atoms\n2 atom types\n\n")
        f.write(f"0 {packing.box[0]:.17g} xlo xhi\n0 {packing.box[1]:.17g} ylo yhi\n"
                f"{zlo:.17g} {packing.box[2]:.17g} zlo zhi\n\nAtoms # sphere\n\n")
        for i, (x, r, fixed) in enumerate(zip(packing.positions, packing.radii, packing.fixed,
                                              strict=True)):
            f.write(f"{i + 1} {2 if fixed else 1} {2 * r:.17g} {g.density:.17g} "
                    f"{x[0]:.17g} {x[1]:.17g} {x[2]:.17g}\n")
    m = float(g.mass(packing.radii.mean()))
    young = 2.0 * g.shear_modulus * (1.0 + g.poisson_ratio)  # E* = G / (1 - nu), same Hertz
    script = Path(directory) / "in.granular"
    script.write_text(f"""units si
atom_style sphere
boundary p p f
comm_modify vel yes
read_data {data}
group wall type 2
group mobile type 1
pair_style granular
pair_coeff * * hertz/material {young:.17g} {dashpot / (0.5 * m):.17g} {g.poisson_ratio} &
  tangential mindlin NULL 1.0 {mu} damping mass_velocity
neighbor {0.2 * float(packing.radii.mean()):.17g} bin
neigh_modify delay 0 every 1 check yes exclude type 2 2
fix 1 mobile nve/sphere
fix 2 mobile gravity 9.8 vector 0 0 -1
set group mobile vx 1e-4 vy 1e-4 vz 1e-4
timestep {dt:.17g}
thermo {steps}
run 10
run {steps}
""")
    return script


def _run_lammps(script):
    venv = ROOT / ".venv-lammps"
    env = dict(os.environ, LD_LIBRARY_PATH=str(venv / "lib"), OMP_NUM_THREADS="1")
    res = subprocess.run([str(venv / "bin" / "lmp"), "-in", str(script), "-log", "none"],
                         capture_output=True, text=True, env=env, cwd=script.parent)
    if res.returncode:
        raise RuntimeError(f"LAMMPS failed:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on 1 procs for (\d+) steps with (\d+) atoms",
                       res.stdout)
    t, steps, atoms = loops[-1]
    return int(atoms) * int(steps) / float(t)


def part_lammps(steps=2000, repeat=3):
    from bench_dem import tiled

    from granslepc.dem import DemDamping, Simulation
    venv = ROOT / ".venv-lammps"
    if not (venv / "bin" / "lmp").exists():
        raise SystemExit("LAMMPS is not installed: run `bash scripts/setup_bench.sh` "
                         "(make bench does)")
    packing = tiled(_load(400), 3)
    sim0 = Simulation(packing, mu=0.5, damping=DemDamping.constant(1e-2))
    dt = sim0.dt
    ours, theirs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        script = _lammps_inputs(packing, dt, steps, tmp)
        for _ in range(repeat):
            sim = Simulation(packing, mu=0.5, damping=DemDamping.constant(1e-2), dt=dt)
            sim.velocities[~packing.fixed] = 1e-4
            sim.run(steps=10)
            t0 = time.perf_counter()
            sim.run(steps=steps)
            ours.append(packing.n_grains * steps / (time.perf_counter() - t0))
            theirs.append(_run_lammps(script))
    shaking = {}
    for friction, mu in (("slip", 0.0), ("stick", math.inf)):
        sim = Simulation(packing, mu=mu, damping=DemDamping.contact(8e-4), dt=dt,
                         dashpots="implicit")
        sim.move_fixed(lambda t: np.array([0.0, 0.0, 1e-15 * math.sin(1e4 * t)]))
        sim.run(steps=10)
        t0 = time.perf_counter()
        sim.run(steps=max(200, steps // 4))
        shaking[friction] = packing.n_grains * max(200, steps // 4) / (time.perf_counter() - t0)
    best, ref = max(ours), max(theirs)
    print(f"[lammps] {packing.n_grains} grains ({int((~packing.fixed).sum())} mobile), dt "
          f"{dt:.3g} s, {len(sim0.contacts())} contacts, {steps} steps, best of {repeat}: "
          f"granslepc explicit Hertz-Mindlin {best:.3g} particle-steps/s, LAMMPS GRANULAR "
          f"{ref:.3g} -> ratio {best / ref:.2f} (goal >= 1); all runs: granslepc "
          f"{', '.join(f'{r:.3g}' for r in ours)}, LAMMPS {', '.join(f'{r:.3g}' for r in theirs)}"
          f"; shaking runs (implicit dashpots, xi = 0.8 ms, same dt): frictionless "
          f"{shaking['slip']:.3g}, perfect stick {shaking['stick']:.3g} particle-steps/s",
          flush=True)
    return dict(granslepc=best, lammps=ref, ratio=best / ref, shaking=shaking)


def main(parts=("modal", "dem", "fig2", "lammps"), frictions=("slip", "stick"), steps=2000,
         repeat=3):
    results = {}
    if "modal" in parts:
        results["modal"] = part_modal(frictions)
    if "dem" in parts:
        results["dem"] = part_dem()
    if "fig2" in parts:
        results["fig2"] = part_fig2()
    if "lammps" in parts:
        results["lammps"] = part_lammps(steps, repeat)
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=["modal", "dem", "fig2", "lammps"],
                        choices=["modal", "dem", "fig2", "lammps"])
    parser.add_argument("--frictions", nargs="+", default=["slip", "stick"],
                        choices=["slip", "stick"])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    args, _petsc_options = parser.parse_known_args()
    main(args.parts, args.frictions, args.steps, args.repeat)
