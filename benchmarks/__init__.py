"""granslepc's benchmark suite: run time against error, peers, scaling, shortcuts, scale.

    python -m benchmarks            # the full run (about an hour on 2 quiet cores)
    python -m benchmarks --quick    # the smoke run CI executes (under 3 minutes)
    python -m benchmarks --parts peers scaling --out /tmp/bench

Parts (one module each): :mod:`~benchmarks.pareto` (time against error per method and
size), :mod:`~benchmarks.peers` (the paper's state-space eig, scipy, ARPACK and a plain
slepc4py PEP on the same matrices), :mod:`~benchmarks.shortcuts` (the saving of each
shortcut), :mod:`~benchmarks.scaling` (time and peak memory against dof, serial and
``mpiexec -n 2``), :mod:`~benchmarks.scale` (the 1e5-grain pipeline under mpiexec),
:mod:`~benchmarks.legacy` (the standalone scripts ``bench_*.py``, run as they are).
Every figure goes to ``benchmarks/results/`` (quick runs: ``benchmarks/results/quick/``,
not committed) as CSV, all of them as ``results.json``, and ``report.md`` with the plots
(:mod:`benchmarks.report`).
"""
