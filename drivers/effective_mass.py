"""Effective mass M~(omega) of a packing on the shaken cup at several xi, into a catalog, under MPI.

    mpiexec -n 4 python drivers/effective_mass.py N400 --out meff.h5 \
        --xi-ms 0.08 0.8 --omega-rad-s 200 3e4 --points 300 [-gs_meff_ksp_type preonly]

One spectrum per xi, computed in blocks of frequencies (--block), each block a
unit of work committed to the catalog (docs/catalog.md) as soon as it is done;
a killed run continues with --resume. PETSc options with the prefix -gs_meff_
reach the frequency-domain solver.

Things to try: --method modal (the modal sum over all modes, with residues);
--friction slip; more --points around a resonance; -gs_meff_pc_factor_mat_solver_type
superlu_dist.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _driver import run_driver

from granslepc import InputError, jobs
from granslepc._petsc import PETSc
from granslepc.io.catalog import Catalog


def main(packing: str, out: str, xi_ms: list[float], omega_rad_s: tuple[float, float],
         points: int = 300, method: str = "direct", block: int = 50, friction: str = "stick",
         damping: str = "contact", resume: bool = False, comm=None) -> Catalog:
    """M~ at ``points`` frequencies from omega_rad_s[0] to [1] (geometric), one spectrum per xi."""
    jobs.require("effective_mass")
    lo, hi = omega_rad_s
    if not (0 < lo < hi and points >= 2):
        raise InputError(f"--omega-rad-s LO HI needs 0 < LO < HI and --points >= 2, got "
                         f"{omega_rad_s}, {points}")
    packing = jobs.resolve_packing(packing)
    system = jobs.system_spec(packing, friction, damping)
    job = jobs.effective_mass_job(jobs.system_name(packing), system,
                                  [x * 1e-3 for x in xi_ms], np.geomspace(lo, hi, points),
                                  method, block)
    cat = jobs.run(Path(out), job, resume=resume, comm=comm)
    PETSc.Sys.Print(cat.summary())
    return cat


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="effective_mass.py", description=__doc__.splitlines()[0])
    p.add_argument("packing")
    p.add_argument("--out", required=True)
    p.add_argument("--xi-ms", type=float, nargs="+", required=True)
    p.add_argument("--omega-rad-s", type=float, nargs=2, required=True)
    p.add_argument("--points", type=int, default=300)
    p.add_argument("--method", choices=("direct", "modal"), default="direct")
    p.add_argument("--block", type=int, default=50)
    p.add_argument("--friction", choices=("slip", "stick"), default="stick")
    p.add_argument("--damping", choices=("contact", "proportional"), default="contact")
    p.add_argument("--resume", action="store_true")
    return p


if __name__ == "__main__":
    run_driver(main, build_parser())
