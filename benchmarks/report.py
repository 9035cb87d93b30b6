"""The Markdown report (with its plots) from a run's ``results.json``.

    python -m benchmarks.report benchmarks/results      # rewrite report.md from the JSON

Sections: the machine's state, the goals (met or missed, with the figures they rest
on), then every part: what it measured (its own lines), each figure as a table and, where
declared, a log-log plot (Pareto fronts: time against error per method; scaling: time
and memory against dof with the fitted exponents).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v).replace("|", "/")


def table(rows):
    """Markdown table of a figure's rows (columns in first-seen order)."""
    cols = []
    for r in rows:
        cols += [c for c in r if c not in cols]
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    return "\n".join(out)


def plot(fig, path):
    """A log-log plot of a figure by its spec; returns the file name or None."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    spec = fig.get("plot") or {}
    rows = [r for r in fig["rows"] if r.get(spec.get("x")) is not None
            and r.get(spec.get("y")) is not None]
    if not rows:
        return None
    y2 = spec.get("y2")
    fig_, axes = plt.subplots(1, 2 if y2 else 1, figsize=(11 if y2 else 6.5, 4.5))
    axes = np.atleast_1d(axes)
    series = []
    for r in rows:
        if r[spec["series"]] not in series:
            series.append(r[spec["series"]])
    for ax, ykey in zip(axes, [spec["y"], y2] if y2 else [spec["y"]], strict=True):
        for s in series:
            pts = sorted((r[spec["x"]], r[ykey]) for r in rows if r[spec["series"]] == s
                         and r.get(ykey) is not None and r[ykey] > 0)
            if not pts:
                continue
            x, y = np.array(pts).T
            label = str(s)
            if spec.get("kind") == "scaling" and len(x) >= 2:
                p = np.polyfit(np.log(x), np.log(y), 1)[0]
                label += f" (p = {p:.2f})"
            ax.plot(x, y, "o-" if spec.get("kind") == "scaling" else "o--", label=label,
                    ms=4)
        ax.set_xscale("log" if spec.get("logx") else "linear")
        ax.set_yscale("log" if spec.get("logy") else "linear")
        ax.set_xlabel(spec["x"])
        ax.set_ylabel(ykey)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig_.suptitle(fig.get("title", "")[:110], fontsize=8)
    fig_.tight_layout()
    fig_.savefig(path, dpi=90)
    plt.close(fig_)
    return path.name


def _rows(results, part, figure):
    return results["parts"].get(part, {}).get("figures", {}).get(figure, {}).get("rows", [])


def goals(results):
    """The issue's goals, each with the measured figures and met / missed / not measured."""
    out = []

    def verdict(ok=True, **parts):
        """met / not met (``ok`` and every part), and which part failed."""
        ok = ok and all(parts.values())
        text = "**met**" if ok else "**not met**"
        if parts and not ok:
            text += " (" + ", ".join(f"{k.replace('_', ' ')} {'met' if v else 'not met'}"
                                     for k, v in parts.items()) + ")"
        return text

    quick = results.get("quick")
    case = "N = 14 (quick run: the goals are set for N = 400)" if quick else "N = 400"
    nev = 10 if quick else 50
    sc = {r["shortcut"]: r for r in _rows(results, "shortcuts", "shortcuts")}
    key = next((k for k in sc if k.startswith(f"proportional: {nev} modes")), None)
    if key:
        r = sc[key]
        out.append(f"- Proportional shortcut, {nev} modes of {case} frictional: "
                   f"{r['seconds']:.3f} s "
                   f"vs the PEP {r['replaced_seconds']:.3f} s = {r['speedup']:.1f}x (goal >= "
                   f"20x), error against the exact roots {r['max_error']:.1e} (goal <= 1e-12): "
                   f"{verdict(speed=r['speedup'] >= 20, error=r['max_error'] <= 1e-12)}")
    nt = {r["method"]: r for r in _rows(results, "peers", "near_target")}
    if nt.get("granslepc PEP, tol 1e-10", {}).get("seconds"):
        g, arp = nt["granslepc PEP, tol 1e-10"], nt["ARPACK eigs, splu of P(sigma)"]
        tight = nt["granslepc PEP, SLEPc tol 1e-14"]
        best = g if g["max_eta"] <= arp["max_eta"] else tight
        text = "tol 1e-10" if best is g else "SLEPc tol 1e-14"
        speed = arp["seconds"] / best["seconds"]
        book = nt["ARPACK eigs, splu of A - sigma E"]["seconds"] / best["seconds"]
        parts = dict(speed=speed >= 3, equal_backward_error=best["max_eta"] <= arp["max_eta"])
        out.append(f"- {nev} modes near a target, {case} frictional, against ARPACK "
                   f"shift-invert (P(sigma) LU): granslepc ({text}) {best['seconds']:.2f} s at "
                   f"eta {best['max_eta']:.1e}, ARPACK {arp['seconds']:.2f} s at eta "
                   f"{arp['max_eta']:.1e}: {speed:.1f}x (goal >= 3x at equal backward "
                   f"error): {verdict(**parts)}; against the textbook 2n LU: {book:.1f}x")
        plain = nt["plain slepc4py PEP, SLEPc defaults"]
        ratio, gain = g["seconds"] / plain["seconds"], plain["max_eta"] / g["max_eta"]
        out.append(f"- Same request against a plain slepc4py PEP: granslepc {g['seconds']:.2f} s "
                   f"= {ratio:.2f}x its {plain['seconds']:.2f} s (goal <= 1.2x), eta "
                   f"{g['max_eta']:.1e} vs {plain['max_eta']:.1e} = {gain:.0f}x smaller (goal "
                   f">= 100x): {verdict(time=ratio <= 1.2, backward_error=gain >= 100)}")
    am = _rows(results, "peers", "all_modes")
    for units in ("reduced", "SI"):
        rs = {r["method"]: r for r in am if r["units"] == units}
        if "granslepc dense" in rs:
            g, p = rs["granslepc dense"], rs["paper: state-space numpy eig"]
            ratio = g["seconds"] / p["seconds"]
            eta_ok = (p["max_eta"] >= g["max_eta"]) if units == "reduced" \
                else (p["max_eta"] >= 100 * g["max_eta"])
            want = "no worse" if units == "reduced" else ">= 100x smaller"
            out.append(f"- Every mode, {case} ({'frictional' if quick else 'frictionless'}), "
                       f"{units} units: granslepc dense {g['seconds']:.2f} s vs "
                       f"the paper's state-space eig {p['seconds']:.2f} s = {ratio:.2f}x (goal "
                       f"<= 1.0x), eta {g['max_eta']:.1e} vs {p['max_eta']:.1e} (goal: {want}): "
                       f"{verdict(time=ratio <= 1.0, backward_error=eta_ok)}")
    # the largest pipeline run among the scale parts
    runs = []
    for name, body in results["parts"].items():
        fig = body.get("figures", {}).get("pipeline") if name.startswith("scale") else None
        if fig and fig.get("title", "")[:1].isdigit():
            runs.append((int(fig["title"].split()[0]), fig["rows"]))
    grains, pipe = max(runs, key=lambda r: r[0]) if runs else (None, [])
    if pipe and grains is not None and grains < 100000:
        out.append(f"- 1e5 grains under mpiexec -n 2: **not met**, the pipeline was not "
                   f"completed at 1e5 grains in this report; it ran at {grains} grains "
                   "instead (the scale section gives its figures and the extrapolation; the "
                   "notes say what was measured at 1e5)")
    elif pipe and "failed" not in pipe[0]:
        etas = [r["max_eta"] for r in pipe if r.get("max_eta") is not None]
        peak = max(r["peak_mib_rank0"] + r["peak_mib_rank1"] for r in pipe) / 1024
        worst = max(etas) if etas else float("nan")
        total = sum(r["seconds"] for r in pipe if r.get("seconds") is not None)
        stages = ", ".join(f"{r['stage']} {r['seconds']:.0f} s" for r in pipe)
        out.append(f"- 1e5 grains under mpiexec -n 2: completed, its stages taking "
                   f"{total / 60:.1f} min together ({stages}; the worker's start-up, the synthetic "
                   "packing and the problem's norms not counted); "
                   f"largest peak (both ranks) "
                   f"{peak:.1f} GiB (goal <= 24 GiB), largest backward error {worst:.1e} "
                   f"(goal <= 1e-10): {verdict(peak <= 24 and bool(etas) and worst <= 1e-10)}")
    elif pipe:
        out.append(f"- 1e5 grains under mpiexec -n 2: **not met** ({pipe[0]['failed']})")
    return out


def write(results, out: Path):
    """report.md (and its PNG plots) in ``out``."""
    m = results["machine"]
    lines = [f"# granslepc benchmarks{' (quick run)' if results.get('quick') else ''}", "",
             f"`{results['command']}`, {m['date_utc']} UTC, commit {m['commit']}; "
             f"{results['seconds'] / 60:.1f} min of runs in all"
             + (" (this command and the additions below, parts run again included)"
                if results.get("added") else "") + ".", "",
             f"Machine: {m['cores']} cores, {m['mem_total_gib']} GiB "
             f"({m['mem_available_gib']} GiB available at the start), load average "
             f"{m['load_1_5_15']} at the start; Python {m['python']}, numpy {m['numpy']}, "
             f"scipy {m['scipy']}, PETSc {m['petsc']}, SLEPc {m['slepc']} (complex), BLAS "
             f"threads {m['blas_threads']}. Load (1 min) at the start and end of each part is "
             "given with it: above 2 on these 2 cores, the other jobs on the machine slowed "
             "the absolute times (ratios within a part are measured back to back).", ""]
    g = goals(results)
    if g:
        lines += ["## Goals", ""] + g + [""]
    if not results.get("quick"):
        from .__main__ import PARTS
        left = [p for p in PARTS if p not in results["parts"]]
        if left:
            lines += [f"Not run in this report: {', '.join(left)} (`python -m benchmarks "
                      f"--parts {' '.join(left)}`).", ""]
    if results.get("notes"):
        lines += ["## Notes", ""] + [f"- {n}" for n in results["notes"]] + [""]
    for extra in results.get("added", []):
        lines += [f"Added to it: `{extra['command']}`, {extra['machine']['date_utc']} UTC, "
                  f"commit {extra['machine']['commit']}, load "
                  f"{extra['machine']['load_1_5_15']} at its start.", ""]
    for part, body in results["parts"].items():
        lines += [f"## {part}", "", body.get("doc", ""), "",
                  f"{body['seconds']:.0f} s, load {body['load'][0]:.2f} -> "
                  f"{body['load'][1]:.2f}.", ""]
        if body.get("error"):
            lines += [f"**This part failed:** `{body['error']}`", ""]
        lines += [f"- {t}" for t in body["lines"]] + ([""] if body["lines"] else [])
        checks = body.get("checks", [])
        if checks:
            bad = [c["what"] for c in checks if not c["ok"]]
            lines += [f"Accuracy checks: {len(checks) - len(bad)} of {len(checks)} passed"
                      + (": failed " + "; ".join(bad) if bad else "") + ".", ""]
        for name, fig in body["figures"].items():
            lines += [f"### {fig.get('title') or name}", ""]
            if fig.get("note"):
                lines += [fig["note"], ""]
            if fig.get("plot"):
                png = plot(fig, out / f"{part}__{name}.png")
                if png:
                    lines += [f"![{name}]({png})", ""]
            if fig["rows"]:
                lines += [table(fig["rows"]), ""]
        if body.get("text"):
            lines += ["```", body["text"].rstrip(), "```", ""]
    (out / "report.md").write_text("\n".join(lines))


if __name__ == "__main__":
    d = Path(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results")
    write(json.loads((d / "results.json").read_text()), d)
