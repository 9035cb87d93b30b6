"""What every part of the benchmark suite shares: timing, memory, the machine's state,
the figures it records, and the workers it starts (serially or under mpiexec).

A part is a function ``run(ctx)``; it records rows into named figures
(``ctx.row(figure, **columns)``), says what it measured (``ctx.say``), and declares
how a figure is plotted (``ctx.figure(name, title=..., plot=...)``). The suite
writes every figure as CSV and all of them as one JSON file; :mod:`benchmarks.report`
turns that JSON into the Markdown report with its plots.
"""

from __future__ import annotations

import ctypes
import gc
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: Environment of every mpiexec the suite starts: OpenMPI refuses root without these
#: (CI runs as root), and two ranks on two cores need oversubscription allowed when
#: the machine is shared.
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1"}


def load() -> float:
    """One-minute load average."""
    return os.getloadavg()[0]


def status_bytes(key: str) -> int:
    """A field of /proc/self/status (VmRSS, VmHWM, ...) in bytes."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    return 0


def reset_peak():
    """Return freed memory to the system and reset VmHWM to the current RSS (Linux)."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except OSError:
        pass
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def best_of(fn, repeat=3):
    """``(seconds, result)``: the least wall time of ``repeat`` calls and the last result.

    The least, not the mean: on a shared machine the other jobs only ever add time.
    """
    best, out = np.inf, None
    for _ in range(max(1, int(repeat))):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def fit_exponent(x, y):
    """``(p, c)`` of the least-squares fit ``y = c x^p`` in log-log (needs 2 points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = (x > 0) & (y > 0) & np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2:
        return float("nan"), float("nan")
    p, logc = np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)
    return float(p), float(np.exp(logc))


def machine() -> dict:
    """The state the numbers were measured in: cores, memory, load, versions, commit."""
    import scipy

    import granslepc
    from granslepc._petsc import PETSc, SLEPc
    mem = {}
    with open("/proc/meminfo") as fh:
        for line in fh:
            k, v = line.split(":", 1)
            if k in ("MemTotal", "MemAvailable"):
                mem[k] = round(int(v.split()[0]) / 2**20, 1)
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, check=False).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain",
                                     "granslepc", "benchmarks"], capture_output=True, text=True,
                                    check=False).stdout.strip())
    except OSError:
        commit, dirty = "unknown", False
    return {"date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
            "cores": os.cpu_count(), "mem_total_gib": mem.get("MemTotal"),
            "mem_available_gib": mem.get("MemAvailable"),
            "load_1_5_15": [round(v, 2) for v in os.getloadavg()],
            "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
            "slepc": ".".join(map(str, SLEPc.Sys.getVersion())),
            "granslepc": granslepc.__version__, "commit": commit + ("+changes" if dirty else ""),
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default (all cores)")}


@dataclass
class Figure:
    """Rows of one measured figure (a table; optionally a plot)."""

    title: str = ""
    plot: dict | None = None
    note: str = ""
    rows: list = field(default_factory=list)


@dataclass
class Context:
    """What a part gets: the mode (quick or full), its figures and its printed lines."""

    quick: bool
    part: str = ""
    figures: dict = field(default_factory=dict)
    lines: list = field(default_factory=list)
    checks: list = field(default_factory=list)
    options: dict = field(default_factory=dict)

    def figure(self, name, *, title="", plot=None, note=""):
        """Declare a figure (title, plot spec: x, y, series, logx/logy, fit)."""
        fig = self.figures.setdefault(name, Figure())
        fig.title, fig.plot, fig.note = title or fig.title, plot or fig.plot, note or fig.note
        return fig

    def row(self, name, **columns):
        """Append a row to a figure (plain numbers and strings); prints it."""
        clean = {k: _plain(v) for k, v in columns.items()}
        self.figures.setdefault(name, Figure()).rows.append(clean)
        print(f"  [{self.part}/{name}] " + ", ".join(f"{k}={_short(v)}"
                                                    for k, v in clean.items()), flush=True)
        return clean

    def check(self, ok, what):
        """An accuracy check (not a timing): recorded, printed; a failed one fails the run."""
        ok = bool(ok)
        self.checks.append({"ok": ok, "what": str(what)})
        if not ok:
            print(f"  CHECK FAILED: {what}", flush=True)
        return ok

    def say(self, text):
        """A line of the part's findings (printed, and kept for the report)."""
        self.lines.append(str(text))
        print(f"  {text}", flush=True)


def _plain(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, complex):
        return [v.real, v.imag]
    if isinstance(v, float) and not np.isfinite(v):
        return None if np.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def _short(v):
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def python() -> str:
    """The interpreter running the suite (the venv's)."""
    return sys.executable


def worker(task: str, ranks: int = 1, timeout: float = 3600, **args) -> dict:
    """Run ``python -m benchmarks.worker task`` (under ``mpiexec -n ranks`` if > 1).

    The worker prints one JSON line (rank 0); it is returned, with ``"error"`` set
    when the worker failed or timed out (its last output lines then say why).
    """
    cmd = [python(), "-m", "benchmarks.worker", task, "--args", json.dumps(args)]
    env = dict(os.environ)
    if ranks > 1:
        mpiexec = shutil.which("mpiexec") or "mpiexec"
        cmd = [mpiexec, "-n", str(ranks), *cmd]
        env.update(MPI_ENV)
        env.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core per rank, not two threads each
    t = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env,
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {"task": task, "ranks": ranks, **args, "error": f"timed out after {timeout} s"}
    wall = time.perf_counter() - t
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith("{"):
            out = json.loads(line)
            out["process_seconds"] = wall
            return out
    tail = (proc.stdout + proc.stderr).strip().splitlines()[-6:]
    return {"task": task, "ranks": ranks, **args,
            "error": f"exit {proc.returncode}: " + " | ".join(tail)}


def write(results: dict, out: Path):
    """Every figure as CSV, everything as results.json, into ``out``."""
    import csv
    out.mkdir(parents=True, exist_ok=True)
    for part, body in results["parts"].items():
        for name, fig in body["figures"].items():
            cols = []
            for r in fig["rows"]:
                cols += [c for c in r if c not in cols]
            with open(out / f"{part}__{name}.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(cols)
                for r in fig["rows"]:
                    w.writerow([json.dumps(r.get(c)) if isinstance(r.get(c), list)
                                else r.get(c, "") for c in cols])
    tmp = out / "results.json.tmp"
    tmp.write_text(json.dumps(results, indent=1, sort_keys=False))
    tmp.replace(out / "results.json")
