"""One measured task in a process of its own (serial or under mpiexec), for the scaling
figures and the 1e5-grain pipeline: its peak memory per rank is its own.

    python -m benchmarks.worker TASK --args '{"grains": 10000, ...}'
    mpiexec -n 2 python -m benchmarks.worker pipeline --args '{"grains": 100000}'

Tasks (synthetic packings, ``granslepc.testing.synthetic_packing(grains, seed=1)``,
made before the clock starts; frictional unless ``"friction": "slip"``; contact
damping xi = 2e-7 s unless ``"damping"``/``"xi"`` say otherwise):

- ``assembly``: ``LinearModel.from_packing`` (network, rattlers, M, K, C, wall vectors);
- ``lu``: one MUMPS LU of P(sigma) near ``target`` (reduced frequency, 0.7): time and
  the factor's entries and memory (MUMPS INFOG(29), INFOG(21/22));
- ``window``: every mode in a window holding about ``modes`` (20) modes near ``target``,
  with ``"damping": "proportional"`` (the shortcut: exact omega_0^2 intervals; ends
  between modes; ``window_count`` "none" by default, the independent count is not
  scaled);
- ``near``: the ``modes`` (50) modes nearest a target on the cloud (contact: PEP);
- ``trace``: one mode near ``target`` followed over ``xi_points`` (20) values of xi
  from ``xi_min`` to ``xi_max`` times 2 / omega_0 (:data:`TRACE_RANGE`);
- ``meff``: the effective mass at ``frequencies`` (200) frequencies, direct solves;
- ``pipeline``: assembly, near, trace and meff in a row on one packing (the scale run),
  each stage timed.

Prints one JSON line on rank 0: seconds per stage (the slowest rank's), peak resident
memory per rank (VmHWM, MiB; the process's whole footprint, imports included) and per
stage, sizes, largest backward errors.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from mpi4py import MPI

from .harness import reset_peak, status_bytes

MIB = 2.0**20
#: the traced mode's xi range, as fractions of 2 / omega_0: damping ratios up to 2 %.
#: The synthetic packings' spectra are dense (relative spacing 3e-5 at 3000 grains, less
#: at more), and the continuation's step is bounded by the distance to the nearest
#: other eigenvalue, so the steps grow with the path: at 3000 grains, 19 steps (13 LUs)
#: up to 0.02, 27 up to 0.05 and 161 (207 LUs) from 0.02 to 0.6; at 1e4 grains on 2
#: ranks 49 steps (32 LUs, 44 s) up to 0.05 and 593 s from 0.02 to 0.6.
TRACE_RANGE = (0.0, 0.02)


class Stages:
    """Per-stage wall time (slowest rank) and peak memory per rank."""

    def __init__(self, comm):
        self.comm = comm
        self.out = {}

    def run(self, name, fn):
        self.comm.Barrier()
        reset_peak()
        t = time.perf_counter()
        result = fn()
        self.comm.Barrier()
        sec = self.comm.allreduce(time.perf_counter() - t, op=MPI.MAX)
        peak = self.comm.allgather(status_bytes("VmHWM") / MIB)
        self.out[name] = {"seconds": sec, "peak_mib": peak}
        if self.comm.rank == 0:
            print(f"# {name}: {sec:.2f} s, peak {', '.join(f'{p:.0f}' for p in peak)} MiB",
                  file=sys.stderr, flush=True)
        return result


def _model(packing, a, comm):
    from granslepc._petsc import PETSc
    from granslepc.model import Damping, LinearModel
    return LinearModel.from_packing(packing, friction=a.get("friction", "stick"),
                                    damping=Damping(a.get("damping", "contact"),
                                                    a.get("xi", 2e-7)),
                                    comm=PETSc.COMM_WORLD if comm.size > 1 else None)


def _window_of(problem, target, k):
    """A window of Re omega (rad/s) around ``target`` (reduced) holding about k modes of a
    proportional problem (Re omega from omega_0 in closed form), ends between modes."""
    from granslepc.modes import undamped_modes
    fu = problem.frequency_unit
    w0, _ = undamped_modes(problem, nev=k + 2, target=target * fu)
    a = 0.5 * problem.xi * np.sort(w0) / fu
    re = np.sort(np.sort(w0) * np.sqrt(np.clip(1 - a * a, 0, None)))
    return 0.5 * (re[0] + re[1]), 0.5 * (re[-2] + re[-1])


def _factor(problem, sigma):
    """Time and size of one MUMPS LU of P(sigma) (the shift-and-invert operator)."""
    from granslepc._petsc import PETSc
    P = problem.evaluate(sigma)
    ksp = PETSc.KSP().create(problem.comm)
    ksp.setOperators(P)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    pc.setFactorSolverType("mumps")
    ksp.setUp()
    F = pc.getFactorMatrix()
    out = {"factor_entries": float(F.getMumpsInfog(29)),
           "factor_mib_total": float(F.getMumpsInfog(22)) if problem.comm.size > 1
           else float(F.getMumpsInfog(21))}
    ksp.destroy()
    P.destroy()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("task", choices=["assembly", "lu", "window", "near", "trace", "meff",
                                     "pipeline"])
    ap.add_argument("--args", default="{}")
    ns = ap.parse_args(argv)
    a = json.loads(ns.args)
    comm = MPI.COMM_WORLD
    import granslepc  # noqa: F401  (the complex PETSc first)
    from granslepc.modes import damped_estimate, solve_modes, undamped_modes
    from granslepc.problem import QuadraticEigenproblem
    from granslepc.testing import synthetic_packing
    baseline = comm.allgather(status_bytes("VmHWM") / MIB)
    packing = synthetic_packing(int(a["grains"]), seed=1).packing
    st = Stages(comm)
    info = {"task": ns.task, "ranks": comm.size, **a, "baseline_peak_mib": baseline}
    tasks = ["assembly", "near", "trace", "meff"] if ns.task == "pipeline" else [ns.task]
    if "assembly" in tasks:
        model = st.run("assembly", lambda: _model(packing, a, comm))
    else:
        model = _model(packing, a, comm)
    problem = QuadraticEigenproblem.from_model(model)
    info.update(dof=model.n_dof, grains_model=model.n_grains,
                nnz_K=int(model.K.getInfo()["nz_used"]) if comm.size == 1 else None)
    target = float(a.get("target", 0.7))
    fu = problem.frequency_unit
    if set(tasks) & {"window", "near", "trace", "lu"}:
        t0 = time.perf_counter()
        _ = problem.norms
        info["norms_seconds"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
    if "lu" in tasks:
        info["lu"] = st.run("lu", lambda: _factor(problem, complex(target, -0.01)))
    if "window" in tasks:
        k = int(a.get("modes", 20))
        w = _window_of(problem, target, k)
        how = a.get("window_count", "none")
        ms = st.run("window", lambda: solve_modes(problem, window=w, window_count=how,
                                                  method=a.get("method", "auto")))
        info["window"] = {"rad_s": list(w), "modes": len(ms), "method": ms.method,
                          "max_eta": float(np.max(ms.backward_error)) if len(ms) else None,
                          "count": None if ms.count is None else ms.count["count"]}
    near = None
    if "near" in tasks:
        nev = int(a.get("near_modes", 50 if ns.task == "pipeline" else a.get("modes", 50)))
        _, X = undamped_modes(problem, nev=2, target=target * fu)
        t = complex(np.mean(damped_estimate(problem, X)))
        near = st.run("near", lambda: solve_modes(problem, nev=nev, target=t,
                                                  method=a.get("method", "auto")))
        info["near"] = {"modes": len(near), "method": near.method,
                        "max_eta": float(np.max(near.backward_error))}
    if "trace" in tasks:
        try:
            from granslepc.continuation import trace_modes
        except ImportError:
            info["trace"] = {"error": "granslepc.continuation is not on this commit"}
        else:
            w0, _ = undamped_modes(problem, nev=1, target=target * fu)
            xi_c = 2.0 / float(w0[0])
            lo = float(a.get("xi_min", TRACE_RANGE[0]))
            hi = float(a.get("xi_max", TRACE_RANGE[1]))
            grid = np.linspace(lo, hi, int(a.get("xi_points", 20))) * xi_c
            tr = st.run("trace", lambda: trace_modes(model, grid, start=[float(w0[0])]))
            info["trace"] = {"xi_points": len(grid), "xi_over_xi_c": [lo, hi],
                             "method": tr.method,
                             **{k: int(v.sum()) for k, v in tr.work.items()},
                             "max_eta": float(np.nanmax(tr.backward_error))}
    if "meff" in tasks:
        from granslepc import effective_mass
        k = int(a.get("frequencies", 200))
        if a.get("meff_method", "direct") == "modal" and near is not None:
            # the expansion over the modes just computed, across their band, with the static
            # correction (one LU of K) and direct checks (3 LUs) estimating the truncation
            lo, hi = np.min(near.omega.real), np.max(near.omega.real)
            omega = np.linspace(lo, hi, k)
            em = st.run("meff", lambda: effective_mass(model, omega, method="modal",
                                                       modes=near))
        else:
            w0, _ = undamped_modes(problem, nev=1, target=target * fu)
            omega = np.linspace(0.2, 2.0, k) * float(w0[0])
            em = st.run("meff", lambda: effective_mass(model, omega))
        info["meff"] = {"frequencies": len(omega), "method": em.method,
                        "finite": bool(np.all(np.isfinite(em.mass))),
                        "truncation": getattr(em, "truncation", None)}
    info["stages"] = st.out
    # VmHWM is reset before each stage: the process's peak is the largest stage peak
    peaks = [stage["peak_mib"] for stage in st.out.values()] + [baseline]
    info["peak_mib"] = [max(p[r] for p in peaks) for r in range(comm.size)]
    if comm.rank == 0:
        print(json.dumps(info, default=float), flush=True)


if __name__ == "__main__":
    main()
