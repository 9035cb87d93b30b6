"""Resumable runs: a job description, its plan of units, and the loop that fills a catalog.

A *job* is a JSON dict naming the systems (a packing file and the model's
parameters) and the *tasks* to compute for them::

    {"systems": {"N14": {"packing": "/path/to/packing_N14.h5", "friction": "stick",
                         "damping_model": "contact", "rattlers": "remove"}},
     "tasks": [
        {"kind": "modes", "system": "N14", "xi": [1e-5, 8e-5],
         "solve": {"method": "auto", "tol": 1e-10, "vectors": false}},
        {"kind": "trajectories", "system": "N14", "xi": [...], "start": [...], "block": 1},
        {"kind": "effective_mass", "system": "N14", "spectrum": "direct-0.08ms",
         "xi": 8e-5, "omega": [...], "method": "direct", "block": 50},
        {"kind": "shake", "system": "N14", "spectrum": "dem-0.08ms", "xi": 8e-5,
         "omega": [...], "block": 1}]}

Units of xi in s, frequencies in rad/s. :func:`plan` turns the tasks into
units of work (one mode set per xi; a block of traced modes; a block of
frequencies), each with the parameters that compute it alone. :func:`run`
creates the catalog with that plan (or resumes one) and computes the pending
units in plan order, committing each (:class:`~granslepc.io.catalog.CatalogWriter`).
Every unit is computed from the packing *as stored in the catalog*, by the
same calls whether or not the run was interrupted, so a resumed catalog
equals an uninterrupted one.

``trajectories`` units call :func:`granslepc.trace_modes`,
``effective_mass`` units :func:`granslepc.effective_mass`, ``shake`` units
:func:`granslepc.shake`; a granslepc without them refuses such jobs up front
(:func:`require`).
"""

from __future__ import annotations

import json
import math
import re
from importlib import import_module
from pathlib import Path

import numpy as np

from ._mpi import mpi_comm, on_root
from .errors import CatalogError, InputError
from .io.catalog import Catalog, CatalogWriter, unit_name

__all__ = ["TASK_KINDS", "plan", "run", "require", "compute_unit", "modeset_arrays",
           "FUNCTIONS", "paper_job", "missing", "xi_grid", "build_model", "system_spec",
           "modes_job", "trace_job", "effective_mass_job", "shake_job", "system_name",
           "resolve_packing",
           "undamped_frequencies", "nearest_undamped"]

TASK_KINDS = ("modes", "trajectories", "effective_mass", "shake")
#: The function each task kind needs: (module, name).
FUNCTIONS = {"modes": ("granslepc.modes", "solve_modes"),
             "trajectories": ("granslepc", "trace_modes"),
             "effective_mass": ("granslepc", "effective_mass"),
             "shake": ("granslepc", "shake")}
_SYSTEM_KEYS = {"packing", "friction", "damping_model", "rattlers"}
_SOLVE_KEYS = {"method", "nev", "target", "window", "tol", "vectors", "errors",
               "solver_parameters"}


def missing(job: dict) -> list:
    """The functions ``job`` needs that this granslepc lacks, as "module.name" strings."""
    out = []
    for kind in dict.fromkeys(t.get("kind") for t in job.get("tasks", [])):
        try:
            require(kind)
        except InputError:
            out.append(".".join(FUNCTIONS[kind]))
    return out


def require(kind: str):
    """The function that computes tasks of ``kind``, or InputError saying it is unavailable."""
    if kind not in FUNCTIONS:
        raise InputError(f"unknown task kind {kind!r}: use one of {TASK_KINDS}")
    module, name = FUNCTIONS[kind]
    try:
        return getattr(import_module(module), name)
    except (ImportError, AttributeError):
        from ._version import __version__
        raise InputError(f"{kind} tasks need {module}.{name}, which this granslepc "
                         f"({__version__}) does not have yet") from None


# =============================================================================
# job validation and plan
# =============================================================================

def _floats(values, what, positive=False):
    try:
        a = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a list of numbers, got {values!r}") from None
    if a.size == 0:
        raise InputError(f"{what} must not be empty")
    bad = ~np.isfinite(a) | ((a <= 0) if positive else (a < 0))
    if bad.any():
        raise InputError(f"{what} must be finite and {'> 0' if positive else '>= 0'}, got "
                         f"{a[bad][0]!r}")
    return [float(v) for v in a]


def _block(task, what):
    b = task.get("block", 1)
    if isinstance(b, bool) or not isinstance(b, int) or b < 1:
        raise InputError(f"{what}: block must be a positive integer, got {b!r}")
    return b


def _check_job(job) -> None:
    if not isinstance(job, dict) or set(job) - {"systems", "tasks"}:
        raise InputError("a job is a dict with keys 'systems' and 'tasks'")
    systems, tasks = job.get("systems"), job.get("tasks")
    if not isinstance(systems, dict) or not systems:
        raise InputError("job['systems'] must name at least one system")
    for name, s in systems.items():
        unit_name(name, "modes", 0)  # validates the name
        if not isinstance(s, dict) or "packing" not in s or set(s) - _SYSTEM_KEYS:
            raise InputError(f"system {name!r} must be a dict with 'packing' and optionally "
                             f"{sorted(_SYSTEM_KEYS - {'packing'})}, got {s!r}")
    if not isinstance(tasks, list) or not tasks:
        raise InputError("job['tasks'] must list at least one task")
    spectra = set()
    for i, t in enumerate(tasks):
        what = f"task {i}"
        if not isinstance(t, dict) or t.get("kind") not in TASK_KINDS:
            raise InputError(f"{what}: 'kind' must be one of {TASK_KINDS}, got {t!r}")
        if t.get("system") not in systems:
            raise InputError(f"{what}: system {t.get('system')!r} is not among "
                             f"{sorted(systems)}")
        if t["kind"] in ("effective_mass", "shake"):
            key = (t["system"], t.get("spectrum"))
            unit_name(t["system"], "effective_mass", 0, t.get("spectrum"))
            if key in spectra:
                raise InputError(f"{what}: spectrum {t.get('spectrum')!r} of system "
                                 f"{t['system']!r} is defined twice")
            spectra.add(key)
        if t["kind"] == "modes" and set(t.get("solve", {})) - _SOLVE_KEYS:
            raise InputError(f"{what}: unknown solve options "
                             f"{sorted(set(t['solve']) - _SOLVE_KEYS)}")


def plan(job: dict) -> list:
    """The units of work of ``job``: ``[(unit name, parameters), ...]`` in the order to compute.

    Parameters of each unit: ``system``, ``task`` (its index), ``kind`` and what
    the computation needs (``xi``; ``solve`` options; ``start`` and ``xi`` grid of
    a block of traced modes; ``omega`` of a block of frequencies...).
    """
    _check_job(job)
    units = []
    counters = {}

    def add(system, kind, params, spectrum=None):
        key = (system, kind, spectrum)
        k = counters.get(key, 0)
        counters[key] = k + 1
        units.append((unit_name(system, kind, k, spectrum), params))

    for i, t in enumerate(job["tasks"]):
        base = {"task": i, "kind": t["kind"], "system": t["system"],
                "options": dict(t.get("options", {}))}
        what = f"task {i} ({t['kind']})"
        if t["kind"] == "modes":
            solve = {"method": "auto", "tol": 1e-10, "vectors": False, **t.get("solve", {})}
            for xi in _floats(t.get("xi"), f"{what}: xi (s)"):
                add(t["system"], "modes", {**base, "xi": xi, "solve": solve})
        elif t["kind"] == "trajectories":
            xi = _floats(t.get("xi"), f"{what}: xi grid (s)")
            start = _floats(t.get("start"), f"{what}: start (undamped frequencies, rad/s)",
                            positive=True)
            b = _block(t, what)
            for j in range(0, len(start), b):
                add(t["system"], "trajectories", {**base, "xi": xi, "start": start[j:j + b]})
        else:
            omega = _floats(t.get("omega"), f"{what}: omega (rad/s)", positive=True)
            xi = _floats([t.get("xi")], f"{what}: xi (s)")[0]
            b = _block(t, what)
            extra = {"method": t.get("method", "direct")} if t["kind"] == "effective_mass" else {}
            for j in range(0, len(omega), b):
                add(t["system"], "effective_mass", {**base, **extra, "xi": xi,
                                                    "spectrum": t["spectrum"],
                                                    "omega": omega[j:j + b]},
                    t["spectrum"])
    return units


# =============================================================================
# computing one unit
# =============================================================================

def modeset_arrays(ms, vectors: bool) -> dict:
    """``ms.to_arrays(vectors=vectors)``: the record stored for a mode set. Collective."""
    return ms.to_arrays(vectors=vectors)


class _Models:
    """The LinearModel of each system, built once from the packing stored in the catalog."""

    def __init__(self, writer, comm):
        self.writer, self.comm, self._cache = writer, comm, {}

    def prime(self, system, packing, model):
        """Use ``model`` (built from ``packing``) if ``packing`` is the stored one, bit for bit."""
        if self.packing(system) == packing:
            self._cache[system][1] = model

    def packing(self, system):
        if system not in self._cache:
            self._cache[system] = [self.writer.packing(system), None]
        return self._cache[system][0]

    def model(self, system):
        packing = self.packing(system)
        entry = self._cache[system]
        if entry[1] is None:
            entry[1] = build_model(packing, self.writer.job["systems"][system], self.comm)
        return entry[1]


def build_model(packing, system: dict, comm=None):
    """The LinearModel (xi = 0) of a job's system description. Collective."""
    from .model import Damping, LinearModel

    return LinearModel.from_packing(packing, friction=system.get("friction", "slip"),
                                    damping=Damping(system.get("damping_model", "contact"), 0.0),
                                    rattlers=system.get("rattlers", "remove"), comm=comm)


def compute_unit(params: dict, models, comm=None, progress=None):
    """Compute one unit from its parameters; returns its result dict. Collective."""
    from .model import Damping

    kind, system = params["kind"], params["system"]
    fn = require(kind)
    options = dict(params.get("options", {}))
    if progress is not None:
        options["progress"] = progress
    if kind == "modes":
        model = models.model(system).with_xi(params["xi"])
        solve = dict(params["solve"])
        keep = bool(solve.pop("vectors", False))
        if solve.get("window") is not None:
            solve["window"] = tuple(solve["window"])
        ms = fn(model, vectors=keep, **solve)
        return modeset_arrays(ms, keep)
    if kind == "trajectories":
        model = models.model(system)
        return fn(model, np.array(params["xi"]), start=np.array(params["start"]),
                  **options).to_arrays()
    if kind == "effective_mass":
        model = models.model(system).with_xi(params["xi"])
        if params["method"] == "modal" and "modes" not in options:
            # the modal sum over every mode of the model at this xi
            options["modes"] = require("modes")(model, method="dense", vectors=True)
        return fn(model, np.array(params["omega"]), method=params["method"],
                  **options).to_arrays()
    if kind == "shake":
        spec = models.writer.job["systems"][system]
        damping = Damping(spec.get("damping_model", "contact"), params["xi"])
        options.setdefault("friction", spec.get("friction", "slip"))
        return fn(models.packing(system), damping=damping, omega=np.array(params["omega"]),
                  **options).to_arrays()
    raise InputError(f"unknown unit kind {kind!r}")


# =============================================================================
# the run loop
# =============================================================================

def _model_record(model, system: dict, xi_values) -> dict:
    d = {"friction": str(system.get("friction", "slip")),
         "damping_model": str(system.get("damping_model", "contact")),
         "rattlers": str(system.get("rattlers", "remove")),
         "packing_source": str(system["packing"]),
         "n_grains": int(model.n_grains), "n_dof": int(model.n_dof),
         "dofs_per_grain": int(model.dofs_per_grain),
         "grain_ids": np.asarray(model.grain_ids, dtype=np.int64),
         "removed_rattlers": np.asarray(model.removed_rattlers, dtype=np.int64),
         "total_mass": float(model.total_mass),
         "length_unit": float(model.length_unit), "mass_unit": float(model.mass_unit),
         "time_unit": float(model.time_unit), "frequency_unit": float(model.frequency_unit),
         "stiffness_unit": float(model.stiffness_unit),
         "xi": np.array(sorted(set(xi_values)), dtype=float)}
    return d


def run(path, job: dict | None = None, *, resume: bool = False, overwrite: bool = False,
        comm=None, progress=None, command_line=None, unit_progress=None) -> Catalog:
    """Fill the catalog ``path`` with the results of ``job``, unit by unit.

    Parameters
    ----------
    path : str or Path
        The catalog file.
    job : dict, optional
        The job (module docstring). Needed to start a catalog; with ``resume``
        and an existing catalog it may be omitted, else it must equal the
        catalog's job.
    resume : bool
        Continue the catalog at ``path`` if it exists (computing only its
        pending units), else start it.
    overwrite : bool
        Start afresh even if ``path`` exists.
    comm : communicator, optional
        Default ``MPI.COMM_WORLD``.
    progress : callable, optional
        ``progress(done, total)`` after each unit (units committed, planned).
    command_line : list of str, optional
        Recorded in the provenance (default ``sys.argv``).
    unit_progress : callable, optional
        Passed as ``progress=`` to the trace, effective-mass and shake calls.

    Returns
    -------
    Catalog
        The finished catalog, as read back.

    Raises
    ------
    InputError
        A bad job, or one needing functions this granslepc does not have.
    CatalogError
        The catalog exists (without ``resume``/``overwrite``), is damaged, or
        belongs to another job.

    Collective on comm.
    """
    comm = mpi_comm(comm)
    path = Path(path)
    exists = on_root(comm, path.exists)
    built = {}
    if resume and exists and not overwrite:
        writer = CatalogWriter.resume(path, comm)
        if job is not None and _canonical(job) != writer.job:
            writer.close()
            raise CatalogError(f"{path} holds another job than the one asked for; resume it "
                               "with the same parameters, or write a new catalog")
        for params in writer.plan.values():
            require(params["kind"])
    else:
        if job is None:
            raise InputError("a job description is needed to start a catalog")
        job = _canonical(job)
        units = plan(job)
        for kind in dict.fromkeys(p["kind"] for _, p in units):
            require(kind)
        if exists and not overwrite:
            raise CatalogError(f"{path} exists: resume it, or overwrite it")
        from .io.formats import read_packing

        systems = {}
        for name, s in job["systems"].items():
            packing = read_packing(s["packing"], comm=comm)
            xi = []
            for _, p in units:
                if p["system"] == name:
                    xi += p["xi"] if isinstance(p["xi"], list) else [p["xi"]]
            built[name] = (packing, build_model(packing, s, comm))
            systems[name] = (packing, _model_record(built[name][1], s, xi))
        writer = CatalogWriter.create(path, job=job, systems=systems, units=units, comm=comm,
                                      command_line=command_line, overwrite=overwrite)
    with writer:
        try:
            models = _Models(writer, comm)
            for name, (packing, model) in built.items():
                models.prime(name, packing, model)
            total = len(writer.plan)
            if progress is not None:
                progress(len(writer.completed), total)
            for unit in writer.pending:
                result = compute_unit(writer.plan[unit], models, comm, unit_progress)
                writer.commit(unit, result)
                if progress is not None:
                    progress(len(writer.completed), total)
        except Exception:
            if built and not writer.completed:
                # this run created the catalog and it holds no result: a bad parameter
                # found by the first computation leaves nothing behind
                on_root(comm, lambda: path.unlink(missing_ok=True))
            raise
    return Catalog.open(path, comm)


def _canonical(job):
    """The job as it reads back from JSON (tuples become lists, ints stay ints)."""
    try:
        return json.loads(json.dumps(job, sort_keys=True, allow_nan=True))
    except (TypeError, ValueError) as exc:
        raise InputError(f"the job must be JSON-serializable: {exc}") from None


def xi_grid(lo: float, hi: float, n: int) -> list:
    """``n`` damping times from ``lo`` to ``hi`` (s), geometrically spaced (lo > 0)."""
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi) or n < 2:
        raise InputError(f"an xi grid needs 0 < lo < hi (s) and n >= 2, got {lo}, {hi}, {n}")
    return [float(v) for v in np.geomspace(lo, hi, n)]


def resolve_packing(text) -> Path:
    """A packing file named on a command line: an existing path, else a shipped packing's name.

    ``"N400"`` (no such file here) is the shipped ``granslepc/data/packing_N400.h5``
    (:func:`granslepc.data.packing_path`); anything else is returned as a path.
    """
    path = Path(text)
    if not path.exists() and re.fullmatch(r"N\d+", str(text)):
        from . import data
        return data.packing_path(str(text))
    return path


def system_name(packing_path) -> str:
    """A system's default name: the packing file's stem without ``packing_`` (``N14``)."""
    stem = Path(packing_path).stem
    return stem[len("packing_"):] if stem.startswith("packing_") and len(stem) > 8 else stem


def system_spec(packing, friction="stick", damping_model="contact", rattlers="remove") -> dict:
    """A job's system: the packing file and the model's parameters (see LinearModel)."""
    return {"packing": str(packing), "friction": friction, "damping_model": damping_model,
            "rattlers": rattlers}


def _job(name, system, tasks):
    return {"systems": {name: system}, "tasks": tasks}


def modes_job(name: str, system: dict, xi, solve=None) -> dict:
    """Mode sets at each xi (s); ``solve``: solve_modes options (method, nev, target, ...)."""
    return _job(name, system, [{"kind": "modes", "system": name,
                                "xi": [float(x) for x in xi], "solve": dict(solve or {})}])


def trace_job(name: str, system: dict, xi, start, block: int = 1, options=None,
              comm=None) -> dict:
    """Trajectories over the xi grid (s) of the modes nearest each ``start`` (rad/s).

    ``start="all"``: every mode, its undamped frequencies computed here (dense;
    collective on comm).
    """
    if isinstance(start, str):
        if start != "all":
            raise InputError(f"start must be frequencies in rad/s or 'all', got {start!r}")
        from .io.formats import read_packing
        start = undamped_frequencies(build_model(read_packing(system["packing"], comm=comm),
                                                 system, comm))
    task = {"kind": "trajectories", "system": name, "xi": [float(x) for x in xi],
            "start": [float(w) for w in start], "block": block}
    if options:
        task["options"] = dict(options)
    return _job(name, system, [task])


def effective_mass_job(name: str, system: dict, xi, omega, method="direct",
                       block: int = 50) -> dict:
    """One effective-mass spectrum per xi (s) at the frequencies ``omega`` (rad/s)."""
    omega = [float(w) for w in omega]
    return _job(name, system, [
        {"kind": "effective_mass", "system": name, "xi": float(x), "omega": omega,
         "method": method, "spectrum": f"{method}-{x * 1e3:g}ms",
         "block": len(omega) if method == "modal" else block} for x in xi])


def shake_job(name: str, system: dict, xi, omega, amplitude=None) -> dict:
    """One DEM shaking spectrum per xi (s), one unit per frequency (rad/s)."""
    options = {} if amplitude is None else {"amplitude": float(amplitude)}
    return _job(name, system, [
        {"kind": "shake", "system": name, "xi": float(x), "omega": [float(w) for w in omega],
         "spectrum": f"dem-{x * 1e3:g}ms", "block": 1, "options": options} for x in xi])


#: The paper's damping times (s): Fig. 2 (0.08, 0.8 ms), Fig. 4 (four values),
#: Fig. 5 (0.06 ms), Fig. 6 (M2 for increasing xi).
PAPER_XI = {"fig2": [0.08e-3, 0.8e-3], "fig4": [0.02e-3, 0.06e-3, 0.2e-3, 0.6e-3],
            "fig5": 0.06e-3, "fig6": [0.01e-3, 0.03e-3, 0.08e-3, 0.3e-3, 0.8e-3]}
#: Undamped frequencies (rad/s) of the three modes traced in the paper's Fig. 4.
PAPER_TRACED = [6.5e3, 10.2e3, 15e3]


def paper_job(data_dir, quick: bool = False) -> dict:
    """The job that reproduces the paper's figures on the shipped N = 14 and N = 400 packings.

    Both packings with perfect stick: the paper's model, 6 dof per grain
    (displacements and rotations), so N = 14 has the 84 modes of its Fig. 3 and
    N = 400 the 2400 of its Fig. 4. N = 14: all modes at four xi (dense) and all
    84 modes traced in xi (Fig. 3). N = 400: all modes at the four xi of Fig. 4;
    traced, the three modes nearest the paper's traced frequencies (Fig. 4) and
    the two nearest 6e4 and 2e5 rad/s (with N = 14's 84, the points of Fig. 7;
    the higher modes of N = 400 lie in a crowd and take a minute each);
    frequency-domain spectra (Figs. 2, 6), the modal spectrum at 0.06 ms (Fig. 5)
    and DEM shaking at 0.08 and 0.8 ms (Fig. 2) at three frequencies from 1e4
    rad/s up (below that a run must wait for transients decaying at ~ xi omega^2
    / 2: a quarter of a second of DEM at 1e3 rad/s and 0.08 ms, minutes of run
    time), without the repeat at half the amplitude. The spectra run from 2e2 to
    2e5 rad/s: the paper's band and on up to this packing's lowest modes.
    ``quick`` shrinks every grid and traces every 28th N = 14 mode (a smoke run;
    not the paper). Paths are those of ``data_dir``; the undamped frequencies of
    all N = 14 modes are computed here.
    """
    data_dir = Path(data_dir)
    n14, n400 = str(data_dir / "packing_N14.h5"), str(data_dir / "packing_N400.h5")
    system = {"friction": "stick", "damping_model": "contact", "rattlers": "remove"}
    n_xi, n_omega, n_dem = (8, 20, 2) if quick else (60, 300, 3)
    trace_xi = xi_grid(1e-8, 2e-3, n_xi)
    from .io.formats import read_packing

    model14 = build_model(read_packing(n14), {"packing": n14, **system})
    start14 = undamped_frequencies(model14)
    if quick:
        start14 = start14[::28]
    # the traced N = 400 modes: the undamped modes nearest the paper's three and a spread
    targets = PAPER_TRACED + ([] if quick else [6e4, 2e5])
    start400 = nearest_undamped(build_model(read_packing(n400), {"packing": n400, **system}),
                                targets)
    # the paper's band (to 3e4 rad/s) and on to 2e5, where this packing's lowest modes are
    omega = [float(w) for w in np.geomspace(2e2, 3e4 if quick else 2e5, n_omega)]
    # DEM runs wait ~10 / min(xi omega^2 / 2, 1 / xi) for transients: from 1e4 rad/s up
    dem_omega = [float(w) for w in np.geomspace(1e4, 2e4 if quick else 9e4, n_dem)]
    tasks = [
        {"kind": "modes", "system": "N14", "xi": PAPER_XI["fig4"], "solve": {"method": "dense"}},
        {"kind": "trajectories", "system": "N14", "xi": trace_xi, "start": start14,
         "block": 1},
        # Fig. 4 plots eigenvalues: computed alone (errors=False), a quarter of the work
        # of the 4800 x 4800 dgeev with vectors; the solvers' accuracy is what the tests check
        {"kind": "modes", "system": "N400", "xi": PAPER_XI["fig4"],
         "solve": {"method": "dense", "errors": False}},
        {"kind": "trajectories", "system": "N400", "xi": trace_xi, "start": start400,
         "block": 1},
        {"kind": "effective_mass", "system": "N400", "spectrum": "modal-0.06ms",
         "xi": PAPER_XI["fig5"], "omega": omega, "method": "modal", "block": n_omega},
    ]
    for xi in sorted(set(PAPER_XI["fig6"]) | set(PAPER_XI["fig2"])):
        tasks.append({"kind": "effective_mass", "system": "N400",
                      "spectrum": f"direct-{xi * 1e3:g}ms", "xi": xi, "omega": omega,
                      "method": "direct", "block": 50})
    for xi in PAPER_XI["fig2"]:
        # one run per frequency (the repeat at half the amplitude is left to the tests)
        tasks.append({"kind": "shake", "system": "N400", "spectrum": f"dem-{xi * 1e3:g}ms",
                      "xi": xi, "omega": dem_omega, "block": 1,
                      "options": {"check_linearity": False}})
    return {"systems": {"N14": {"packing": n14, **system}, "N400": {"packing": n400, **system}},
            "tasks": tasks}


def nearest_undamped(model, targets) -> list:
    """For each target (rad/s) the nearest undamped frequency of ``model`` not taken before.

    Sparse shift-and-invert solves (:func:`granslepc.modes.undamped_modes`);
    the result lists distinct modes, so each can be traced on its own.
    Collective on the model's communicator.
    """
    from .modes import undamped_modes

    taken = []
    for t in targets:
        nev = min(len(taken) + 1, model.n_dof)
        w, _ = undamped_modes(model, nev=nev, target=float(t))
        w = sorted((float(v) for v in w if v > 0), key=lambda v: abs(v - t))
        pick = next((v for v in w if not any(abs(v - u) <= 1e-9 * v for u in taken)), None)
        if pick is not None:
            taken.append(pick)
    return taken


def undamped_frequencies(model) -> list:
    """Every undamped frequency omega_n0 of ``model``, rad/s, ascending (all n_dof modes).

    Zero modes (below 1e-6 of the largest frequency: floppy motions) are left
    out: they have no trajectory. Collective on the model's communicator.
    """
    from .modes import undamped_modes

    w, _ = undamped_modes(model, nev=model.n_dof, target=0.0)
    w = np.sort(np.asarray(w, dtype=float))
    return [float(v) for v in w[w > 1e-6 * w.max()]]
