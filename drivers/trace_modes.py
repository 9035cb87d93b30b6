"""Trace modes of a packing in xi up to critical damping, into a catalog, under MPI.

    mpiexec -n 4 python drivers/trace_modes.py N400 --out traj.h5 \
        --xi-ms 1e-5 2 --steps 60 --start-rad-s 6.5e3 10.2e3 15e3 [-gs_trace_ksp_type preonly]

Each traced mode is one unit of work committed to the catalog (docs/catalog.md)
as soon as it is done; a killed run continues with --resume. PETSc/SLEPc
options with the prefix -gs_trace_ reach the continuation's solvers.

Things to try: --all on N14 (every mode); --friction slip;
--damping proportional (the trajectories are then circles, xi_c = 2/omega_n0);
-gs_trace_mat_mumps_icntl_14 50.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _driver import run_driver

from granslepc import InputError, jobs
from granslepc._petsc import PETSc
from granslepc.io.catalog import Catalog


def main(packing: str, out: str, xi_ms: tuple[float, float] = (1e-5, 2.0), steps: int = 60,
         start_rad_s: list[float] | None = None, all_modes: bool = False,
         friction: str = "stick", damping: str = "contact", block: int = 1,
         resume: bool = False, comm=None) -> Catalog:
    """Trace the modes nearest ``start_rad_s`` (or all) over a geometric xi grid (ms)."""
    jobs.require("trajectories")
    packing = jobs.resolve_packing(packing)
    system = jobs.system_spec(packing, friction, damping)
    xi = jobs.xi_grid(xi_ms[0] * 1e-3, xi_ms[1] * 1e-3, steps)
    start = "all" if all_modes else start_rad_s
    if start is None or (all_modes and start_rad_s):
        raise InputError("give either --start-rad-s or --all")
    job = jobs.trace_job(jobs.system_name(packing), system, xi, start, block, comm=comm)
    cat = jobs.run(Path(out), job, resume=resume, comm=comm)
    PETSc.Sys.Print(cat.summary())
    return cat


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="trace_modes.py", description=__doc__.splitlines()[0])
    p.add_argument("packing")
    p.add_argument("--out", required=True)
    p.add_argument("--xi-ms", type=float, nargs=2, default=(1e-5, 2.0))
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--start-rad-s", type=float, nargs="+")
    p.add_argument("--all", dest="all_modes", action="store_true")
    p.add_argument("--friction", choices=("slip", "stick"), default="stick")
    p.add_argument("--damping", choices=("contact", "proportional"), default="contact")
    p.add_argument("--block", type=int, default=1)
    p.add_argument("--resume", action="store_true")
    return p


if __name__ == "__main__":
    run_driver(main, build_parser())
