"""Time and peak memory against the number of dofs, serially and under ``mpiexec -n 2``.

Each point is one worker process (:mod:`benchmarks.worker`) on a synthetic frictionless
packing (``synthetic_packing(grains, seed=1)``, 3 dof per grain, as the scale run;
contact damping xi = 2e-7 s), so its
peak resident memory per rank (VmHWM, imports included) is its own. Tasks: assembly of
the linear model; one MUMPS LU of P(sigma) (the operator of every shift-and-invert
solve; its factor's size); the 20 modes nearest a target (PEP); the ~20 modes of a
window under proportional damping (the shortcut; the window's independent count is
not scaled: at contact damping its contour count took over 10 minutes at 1000 grains
here); one mode traced over 20 values of xi (damping ratios up to 2 %, as the scale
run); the effective mass at 10 frequencies
(direct solves; the time per frequency is what scales). The exponent p of
``time = c dof^p`` is fitted in log-log per task and rank count, and that of the peak
memory above the import baseline.
"""

from __future__ import annotations

from .harness import fit_exponent, worker

FULL = {"assembly": [1000, 3000, 10000, 30000, 100000], "lu": [1000, 3000, 10000, 30000],
        "near": [1000, 3000, 10000, 30000], "window": [1000, 3000, 10000, 30000],
        "trace": [1000, 3000, 10000], "meff": [1000, 3000, 10000]}
QUICK = {"assembly": [300, 1000], "near": [300, 1000], "window": [300, 1000],
         "meff": [300, 1000]}
#: frictionless throughout (the scale run's model; a frictional LU at 1e4 grains already
#: holds 5.9e7 entries, 3.8x the frictionless one), per-task settings
EXTRA = {"window": {"modes": 20, "damping": "proportional"}, "near": {"modes": 20},
         "trace": {"xi_points": 20}, "meff": {"frequencies": 10}}
FRICTION = "slip"

def run(ctx):
    from granslepc.modes import accepted_error
    sizes = QUICK if ctx.quick else FULL
    top = ctx.options.get("scaling_max")
    if top:
        sizes = {k: [g for g in v if g <= top] for k, v in sizes.items()}
        ctx.say(f"sizes up to {top} grains only (--scaling-max)")
    for task, cap in (ctx.options.get("scaling_caps") or {}).items():
        sizes = {**sizes, task: [g for g in sizes.get(task, []) if g <= cap]}
        ctx.say(f"{task}: sizes up to {cap} grains only (--scaling-cap)")
    fig = "scaling"
    ctx.figure(fig, title="time and peak memory per rank against dof (synthetic frictionless "
               "packings, contact damping)",
               plot={"x": "dof", "y": "seconds", "series": "series", "logx": True,
                     "logy": True, "kind": "scaling", "y2": "peak_mib_per_rank"})
    for task, grains in sizes.items():
        for ranks in (1, 2):
            xs, ts, ms = [], [], []
            for g in grains:
                out = worker(task, ranks=ranks, timeout=600 if ctx.quick else 3600,
                             grains=g, friction=FRICTION, **EXTRA.get(task, {}))
                ctx.check("error" not in out and task in out.get("stages", {}),
                          f"{task} at {g} grains on {ranks} rank(s) ran: "
                          f"{str(out.get('error', out.get(task, '')))[:300]}")
                if "error" in out:
                    ctx.row(fig, series=f"{task}, {ranks} rank(s)", task=task, ranks=ranks,
                            grains=g, dof=None, seconds=None, peak_mib_per_rank=None,
                            failed=str(out["error"])[:200])
                    continue
                eta = (out.get(task) or {}).get("max_eta") if isinstance(out.get(task),
                                                                          dict) else None
                if eta is not None:
                    ctx.check(eta <= accepted_error(1e-10), f"{task} at {g} grains on {ranks} "
                              f"rank(s): backward error {eta:.1e} <= {accepted_error(1e-10):.0e}")
                stage = out["stages"].get(task)
                if stage is None:
                    ctx.row(fig, series=f"{task}, {ranks} rank(s)", task=task, ranks=ranks,
                            grains=g, dof=out.get("dof"), seconds=None,
                            peak_mib_per_rank=None, failed=str(out.get(task))[:200])
                    continue
                sec = stage["seconds"]
                if task == "meff":
                    sec = sec / EXTRA["meff"]["frequencies"]  # per frequency
                peak = max(stage["peak_mib"])
                ctx.row(fig, series=f"{task}, {ranks} rank(s)", task=task, ranks=ranks,
                        grains=g, dof=out["dof"], seconds=sec, peak_mib_per_rank=peak,
                        baseline_mib=max(out["baseline_peak_mib"]),
                        detail=_detail(out, task))
                xs.append(out["dof"])
                ts.append(sec)
                ms.append(peak - max(out["baseline_peak_mib"]))
            p_t, _ = fit_exponent(xs, ts)
            p_m, _ = fit_exponent(xs, ms)
            ctx.row("exponents", task=task, ranks=ranks, time_exponent=p_t,
                    memory_exponent=p_m, points=len(xs),
                    per="frequency" if task == "meff" else "run")
    ctx.figure("exponents", title="fitted exponents p of time ~ dof^p and (peak - baseline) "
               "memory ~ dof^p")


def _detail(out, task):
    d = out.get(task)
    return "" if not isinstance(d, dict) else ", ".join(f"{k}={v}" for k, v in d.items()
                                                         if k != "rad_s")
