"""The whole pipeline on 1e5 grains under ``mpiexec -n 2`` on this machine, and what
1e6 grains would need.

``--scale-grains`` sets another size (the quick run: 300 grains, a smoke test of the
same code). One worker process per rank (:mod:`benchmarks.worker`, task ``pipeline``) on
``synthetic_packing(100000, seed=1)`` (a jittered fcc lattice, polydisperse, about
half the neighbour pairs touching, a few rattlers; not in force balance: generated,
not settled by the DEM), frictionless (3 dof per grain: a frictional LU of P(sigma)
would hold about 1.5e9 entries, 25 GB, extrapolated from 1e4 grains), contact damping
xi = 2e-7 s:

1. assembly of the linear model;
2. the 50 modes nearest a target on the cloud of damped modes near the reduced
   frequency 0.7 (PEP, shift-and-invert by MUMPS);
3. one mode near the target traced over 20 values of xi from 0 to 0.02 of 2 / omega_0
   (damping ratios up to 2 %; continuation, about one MUMPS LU per step; the range
   and why: ``benchmarks.worker.TRACE_RANGE``);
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

import json

from .harness import worker

GRAINS = 100000
QUICK_GRAINS = 300
#: the scaling task whose fitted exponent extrapolates each pipeline stage (the modal
#: effective mass is dominated by its LUs: one of K, three of H at the check frequencies)
EXPONENT_OF = {"assembly": "assembly", "near": "near", "trace": "trace", "meff": "lu"}


def run(ctx, grains=None):
    from granslepc.modes import accepted_error
    grains = grains or ctx.options.get("scale_grains") or (QUICK_GRAINS if ctx.quick
                                                           else GRAINS)
    args = dict(grains=grains, friction="slip", near_modes=50, xi_points=20, frequencies=200,
                meff_method="modal")
    fig = "pipeline"
    ctx.figure(fig, title=f"{grains} grains through the pipeline under mpiexec -n 2")
    if ctx.options.get("scale_result"):  # measured before, by a worker of its own
        path = ctx.options["scale_result"]
        out = next(json.loads(line) for line in reversed(path.read_text().splitlines())
                   if line.startswith("{"))
        grains = out["grains"]
        ctx.figure(fig, title=f"{grains} grains through the pipeline under mpiexec -n 2")
        ctx.say(f"measured by a separate worker process, not by this command: "
                f"{ctx.options.get('scale_note') or path}")
    else:
        out = worker("pipeline", ranks=2, timeout=4 * 3600, **args)
    ctx.check("error" not in out, f"the pipeline at {grains} grains ran: "
              f"{str(out.get('error', ''))[:300]}")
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
        if d.get("max_eta") is not None:
            ctx.check(d["max_eta"] <= accepted_error(1e-10), f"pipeline {stage}: backward "
                      f"error {d['max_eta']:.1e} <= {accepted_error(1e-10):.0e}")
    ctx.check(out["near"]["modes"] == args["near_modes"], "pipeline near: 50 modes returned")
    ctx.check(out["meff"]["finite"], "pipeline meff: every effective mass finite")
    ctx.results_of_scale = out
    _extrapolate(ctx, out, grains)
    return out


def _extrapolate(ctx, out, grains):
    """Each stage at 1e5 (when a smaller run stood in) and 1e6 grains: ``t (G / g)^p``
    and ``baseline + (peak - baseline) (G / g)^p_m`` with the exponents of the scaling
    part of this run (2 ranks)."""
    part = (getattr(ctx, "results", None) or {}).get("parts", {}).get("scaling", {})
    rows = part.get("figures", {}).get("exponents", {}).get("rows", [])
    exps = {r["task"]: r for r in rows if r.get("ranks") == 2}
    if not exps:
        ctx.say("no extrapolation: the scaling part did not run before this one")
        return
    base = max(out["baseline_peak_mib"])
    fig = "extrapolation"
    ctx.figure(fig, title="each stage extrapolated from the measured run with the fitted "
               "exponents (2 ranks' work; time ~ dof^p, memory above the import baseline "
               "~ dof^p_m)")
    totals, missing = {}, set()
    for G in sorted({GRAINS, 10 * GRAINS} - {grains}):
        ratio = G / grains
        for stage, v in out["stages"].items():
            e = exps.get(EXPONENT_OF.get(stage, stage))
            if not e or e.get("time_exponent") is None:
                missing.add(stage)
                continue
            p, pm = e["time_exponent"], e["memory_exponent"]
            sec = v["seconds"] * ratio ** p
            mib = base + (max(v["peak_mib"]) - base) * ratio ** (pm if pm is not None else 1)
            totals.setdefault(G, [0.0, 0.0])
            totals[G][0] += sec
            totals[G][1] = max(totals[G][1], mib)
            ctx.row(fig, grains=G, stage=stage, from_grains=grains, time_exponent=p,
                    memory_exponent=pm, exponent_of=EXPONENT_OF.get(stage, stage),
                    seconds=sec, peak_mib_per_rank=mib)
    left = (f" (without {', '.join(sorted(missing))}: no exponent measured)" if missing
            else "")
    for G, (sec, mib) in totals.items():
        ctx.say(f"extrapolated to {G:.0e} grains (2 ranks' work, exponents of this run's "
                f"scaling part){left}: {sec / 3600:.2f} h in all, peak {mib / 1024:.1f} GiB per "
                f"rank ({2 * mib / 1024:.1f} GiB for both); on a cluster the memory spreads "
                "over the ranks only as far as MUMPS's factor does (see the 1 vs 2 rank "
                f"figures), so budget at least {2 * mib / 1024:.0f} GiB in all")
