"""The paper's reproduction as a batch job: one catalog and the seven figures, under MPI.

    mpiexec -n 2 python drivers/paper.py --out-dir paper [--quick] [--resume]

The job of ``granslepc paper`` (granslepc.jobs.paper_job) on the shipped N = 14
and N = 400 packings: mode sets, trajectories, effective-mass spectra and DEM
shaking, each unit of work committed to paper/paper.h5 (docs/catalog.md) as it
is done, then paper/figures/fig<k>_*.png and .pdf drawn on rank 0. A killed run
continues with --resume. PETSc options pass through with their prefixes
(-gs_modes_, -gs_trace_, -gs_meff_).

Things to try: --quick (coarse grids, a smoke run); granslepc info
paper/paper.h5 while it runs; granslepc figures paper/paper.h5 --only 4 --out .
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _driver import run_driver

from granslepc import InputError, data, jobs
from granslepc._mpi import mpi_comm, on_root
from granslepc._petsc import PETSc
from granslepc.io.catalog import Catalog

DATA = data.DIRECTORY


def main(out_dir: str = "paper", data_dir: str = str(DATA), quick: bool = False,
         resume: bool = False, comm=None) -> Catalog:
    """Write ``out_dir/paper.h5`` and ``out_dir/figures/``; returns the catalog."""
    comm = mpi_comm(comm)
    gone = jobs.missing({"tasks": [{"kind": k} for k in jobs.TASK_KINDS]})
    if gone:
        raise InputError(f"the paper's job needs {', '.join(gone)}, which this granslepc "
                         "does not have yet")
    out = Path(out_dir)
    on_root(comm, lambda: out.mkdir(exist_ok=True))
    cat = jobs.run(out / "paper.h5", jobs.paper_job(data_dir, quick=quick), resume=resume,
                   comm=comm)

    def draw():
        from granslepc.figures import draw_all
        return draw_all(cat, out / "figures")

    written = on_root(comm, draw)
    PETSc.Sys.Print(cat.summary())
    PETSc.Sys.Print("figures: " + ", ".join(str(p) for p in written))
    return cat


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="paper.py", description=__doc__.splitlines()[0])
    p.add_argument("--out-dir", default="paper")
    p.add_argument("--data-dir", default=str(DATA))
    p.add_argument("--quick", action="store_true")
    p.add_argument("--resume", action="store_true")
    return p


if __name__ == "__main__":
    run_driver(main, build_parser())
