"""The whole pipeline on 1e5 grains under ``mpiexec -n 2`` on this machine, and what
1e6 grains would need.

One worker process per rank (:mod:`benchmarks.worker`, task ``pipeline``) on
``synthetic_packing(100000, seed=1)`` (a jittered fcc lattice, polydisperse, about
half the neighbour pairs touching, a few rattlers; not in force balance: generated,
not settled by the DEM), frictionless (3 dof per grain: a frictional LU of P(sigma)
would hold about 1.5e9 entries, 25 GB, extrapolated from 1e4 grains), contact damping
xi = 2e-7 s:

1. assembly of the linear model;
2. the 50 modes nearest a target on the cloud of damped modes near the reduced
   frequency 0.7 (PEP, shift-and-invert by MUMPS);
3. one of them traced over 20 values of xi up to 0.6 of its critical damping
   (continuation, one MUMPS LU per step);
4. the effective mass at 200 frequencies across the band of those 50 modes, by their
   modal expansion with the static correction (one LU of K) and direct solves at 3
   check frequencies that estimate the truncation error: the direct method would need
   200 LUs of H(omega), each as costly as stage 2's (its time per frequency is in the
   scaling part).

Time (slowest rank) and peak resident memory per rank for each stage; every returned
pair's backward error. The estimate for 1e6 grains multiplies each stage by
``10^p`` with p the exponent fitted in the scaling part of the same run (2 ranks).
"""

from __future__ import annotations

from .harness import worker

GRAINS = 100000


def run(ctx, grains=GRAINS):
    args = dict(grains=grains, friction="slip", near_modes=50, xi_points=20, frequencies=200,
                meff_method="modal")
    fig = "pipeline"
    ctx.figure(fig, title=f"{grains} grains through the pipeline under mpiexec -n 2")
    out = worker("pipeline", ranks=2, timeout=4 * 3600, **args)
    if "error" in out:
        ctx.row(fig, stage="all", failed=str(out["error"])[:300])
        ctx.say(f"the pipeline failed: {out['error']}")
        return out
    ctx.say(f"{out['grains_model']} grains in the model, {out['dof']} dof, 2 ranks; peak "
            f"resident memory per rank {', '.join(f'{p:.0f}' for p in out['peak_mib'])} MiB "
            f"(sum {sum(out['peak_mib']) / 1024:.1f} GiB); the problem's norms "
            f"{out.get('norms_seconds', 0):.1f} s")
    for stage, v in out["stages"].items():
        d = out.get(stage, {}) if isinstance(out.get(stage), dict) else {}
        ctx.row(fig, stage=stage, seconds=v["seconds"], peak_mib_rank0=v["peak_mib"][0],
                peak_mib_rank1=v["peak_mib"][-1], max_eta=d.get("max_eta"),
                detail=", ".join(f"{k}={x}" for k, x in d.items() if k not in ("max_eta",)))
    ctx.results_of_scale = out
    return out
