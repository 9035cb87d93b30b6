"""The standalone benchmark scripts, run as they are (full run only).

``bench_modes.py --no-dense`` (PEP against ARPACK at N = 400, the PEP types; the
all-modes comparison is the peers part's), ``bench_assembly.py`` (1e3 .. 1e5 grains),
``bench_dem.py`` (DEM throughput and memory), ``bench_effmass.py`` (modal, direct and
DEM effective mass; the LAMMPS comparison when ``.venv-lammps`` exists,
``scripts/setup_bench.sh``) and ``bench_accuracy.py`` (the tables of
docs/accuracy.md). Each runs in its own process; its printed figures are kept verbatim.
"""

from __future__ import annotations

import subprocess
import time

from .harness import ROOT, python

SCRIPTS = [("bench_modes.py", ["--no-dense"]), ("bench_assembly.py", []),
           ("bench_dem.py", []), ("bench_effmass.py", None), ("bench_accuracy.py", [])]


def run(ctx):
    texts = []
    for script, args in SCRIPTS:
        if args is None:  # bench_effmass: LAMMPS only where its venv was set up
            parts = ["modal", "dem", "fig2"] + (["lammps"] if (ROOT / ".venv-lammps" / "bin"
                                                             / "lmp").exists() else [])
            args = ["--parts", *parts]
        t = time.perf_counter()
        proc = subprocess.run([python(), str(ROOT / "benchmarks" / script), *args],
                              capture_output=True, text=True, cwd=ROOT, check=False,
                              timeout=7200)
        sec = time.perf_counter() - t
        ctx.row("scripts", script=" ".join([script, *args]), seconds=sec,
                exit_code=proc.returncode)
        texts.append(f"$ python benchmarks/{script} {' '.join(args)}   "
                     f"# {sec:.0f} s, exit {proc.returncode}\n{proc.stdout}"
                     + (proc.stderr[-2000:] if proc.returncode else ""))
    ctx.figure("scripts", title="the standalone scripts (their output below)")
    ctx.text = "\n".join(texts)
