"""HDF5 catalogs of modes, trajectories and effective-mass spectra, written crash-safely.

A catalog is one sealed HDF5 file (:mod:`granslepc.io.integrity`) holding
one or more *systems* (a packing and the parameters of its linear model) and
the results computed for them, in *units of work*: a mode set at one xi, a
block of traced modes, a block of frequencies of a spectrum. The schema is in
``docs/catalog.md``; it can be read with plain h5py from that document alone.

Writing (:class:`CatalogWriter`): the catalog is created with its whole
*plan*, the list of every unit and its parameters; each unit, once computed,
is committed by :meth:`CatalogWriter.commit`, which writes a copy of the file
with the unit added, seals it and renames it onto the catalog. So at any
moment, a SIGKILL included, the catalog is a complete, sealed file holding
exactly the committed units; the others are listed as pending, and
:meth:`CatalogWriter.resume` continues. A unit group exists only once its
data is complete. Temporary files (``.<name>.<random>.part``) left by a
killed writer are removed by the next writer, which holds an exclusive lock
(``.<name>.lock``) while it works.

MPI: one API for serial and parallel runs. The result dictionaries
(``to_arrays()`` of ModeSet, Trajectories, EffectiveMass) are gathered and
identical on every rank, so rank 0 writes them and broadcasts any error; the
h5py of Debian 12 has no MPI driver, and the results are small next to the
matrices they come from. Every writer method is collective.

Reading (:class:`Catalog`): :meth:`Catalog.open` checks the seal (a damaged
or truncated file is a :class:`~granslepc.errors.CatalogError` before HDF5
parses it), refuses an unknown ``schema_version``, reads everything into
numpy arrays and rebuilds the result objects on request.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from .._mpi import check_agree, mpi_comm, on_root
from .._version import __version__
from ..errors import CatalogError, InputError
from . import integrity
from .packing_file import read_group_fields, write_group

__all__ = ["FORMAT", "SCHEMA_VERSION", "KINDS", "Catalog", "CatalogWriter", "unit_name",
           "split_unit", "provenance", "write_arrays", "read_arrays", "merge"]

FORMAT = "granslepc-catalog"
SCHEMA_VERSION = 1
#: Kinds of units, each the ``to_arrays()`` dict of one result class.
KINDS = ("modes", "trajectories", "effective_mass")
#: Attribute of a unit group holding its bookkeeping (JSON); no result key may use it.
UNIT_ATTR = "granslepc_unit"

# How the units of one result are joined (see :func:`merge`): the axis along which
# each array is concatenated; keys not listed must be equal in every unit.
_JOIN = {
    "trajectories": {"omega": 1, "partner": 1, "backward_error": 1,
                     "partner_backward_error": 1, "omega_n0": 0, "xi_c": 0, "omega_c": 0},
    "effective_mass": {"omega": 0, "mass": 0, "linearity": 0, "opened_contacts": 0,
                       "slipped_contacts": 0},
}


# =============================================================================
# unit names
# =============================================================================

def unit_name(system: str, kind: str, index: int, spectrum: str | None = None) -> str:
    """The name (and HDF5 path) of a unit.

    ``systems/<system>/modes/<index>``, ``systems/<system>/trajectories/<index>`` or
    ``systems/<system>/effective_mass/<spectrum>/<index>``, the index as 4 digits.
    """
    for what, name in (("system", system), ("spectrum", spectrum)):
        if name is not None and (not isinstance(name, str) or not name or "/" in name
                                 or name.startswith(".")):
            raise InputError(f"{what} name must be a non-empty string without '/', "
                             f"got {name!r}")
    if kind not in KINDS:
        raise InputError(f"unit kind must be one of {KINDS}, got {kind!r}")
    if (kind == "effective_mass") != (spectrum is not None):
        raise InputError("a spectrum name is needed for effective_mass units, and only there")
    if isinstance(index, bool) or int(index) != index or not 0 <= index < 10**6:
        raise InputError(f"unit index must be an integer in [0, 1e6), got {index!r}")
    parts = ["systems", system, kind] + ([spectrum] if spectrum else []) + [f"{int(index):04d}"]
    return "/".join(parts)


def split_unit(name: str) -> dict:
    """``{"system", "kind", "spectrum", "index"}`` of a unit name (see :func:`unit_name`)."""
    parts = name.split("/") if isinstance(name, str) else []
    try:
        if parts[0] != "systems" or parts[2] not in KINDS:
            raise ValueError
        spectrum = parts[3] if parts[2] == "effective_mass" else None
        rest = parts[4:] if spectrum else parts[3:]
        if len(rest) != 1:
            raise ValueError
        out = {"system": parts[1], "kind": parts[2], "spectrum": spectrum, "index": int(rest[0])}
    except (IndexError, ValueError):
        raise InputError(f"not a catalog unit name: {name!r} (expected e.g. "
                         "systems/N14/modes/0000)") from None
    if unit_name(out["system"], out["kind"], out["index"], spectrum) != name:
        raise InputError(f"not a canonical catalog unit name: {name!r}")
    return out


# =============================================================================
# result dictionaries <-> HDF5
# =============================================================================

def _storable(key, value):
    if not isinstance(key, str) or not key or "/" in key or key == UNIT_ATTR:
        raise InputError(f"result key {key!r} cannot be stored (a non-empty string without '/', "
                         f"not {UNIT_ATTR!r})")
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biufcU":
            raise InputError(f"result {key!r}: arrays of dtype {value.dtype} cannot be stored")
        return
    if not isinstance(value, (bool, int, float, complex, str, np.bool_, np.number)):
        raise InputError(f"result {key!r}: a {type(value).__name__} cannot be stored; "
                         "to_arrays() gives numpy arrays, Python scalars and str only")


def write_arrays(group, arrays: dict) -> None:
    """Store a ``to_arrays()`` dict in an h5py group.

    Arrays become datasets (same name, dtype and shape; complex as HDF5's
    compound ``{r, i}``, bool as HDF5 enum, str as UTF-8 strings); scalars and
    strings become attributes.
    """
    import h5py

    for key, value in arrays.items():
        _storable(key, value)
    for key, value in arrays.items():
        if isinstance(value, np.ndarray):
            if value.dtype.kind == "U":
                group.create_dataset(key, data=value.astype(object),
                                     dtype=h5py.string_dtype("utf-8"))
            else:
                group.create_dataset(key, data=value)
        else:
            group.attrs[key] = value


def _plain(v):
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_arrays(group) -> dict:
    """The dict :func:`write_arrays` stored in ``group`` (arrays as numpy, scalars as Python)."""
    import h5py

    out = {}
    for key, obj in group.items():
        if not isinstance(obj, h5py.Dataset):
            raise CatalogError(f"{group.name}/{key} is a group where a result array belongs")
        if h5py.check_string_dtype(obj.dtype) is not None:
            out[key] = np.array(obj.asstr()[()], dtype=str)
        else:
            out[key] = np.asarray(obj[()])
    for key, v in group.attrs.items():
        if key != UNIT_ATTR:
            out[key] = _plain(v)
    return out


def _equal(a, b, rtol=0.0) -> bool:
    """True if two stored values are equal (arrays: same shape and dtype kind, NaN == NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or (a.dtype.kind == "U") != (b.dtype.kind == "U"):
            return False
        if a.dtype.kind in "Ubiu" or rtol == 0:
            return bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
        scale = np.nanmax(np.abs(a)) if a.size and np.isfinite(np.abs(a)).any() else 0.0
        close = np.abs(a - b) <= rtol * scale
        both_nan = np.isnan(a) & np.isnan(b) if a.dtype.kind in "fc" else False
        return bool(np.all(close | both_nan))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if rtol and isinstance(a, (float, complex)) and isinstance(b, (float, complex)):
        return abs(a - b) <= rtol * max(abs(a), abs(b))
    return type(a) is type(b) and a == b


def merge(kind: str, parts: list[dict]) -> dict:
    """Join the dicts of the units of one result into the dict of the whole result.

    ``trajectories``: blocks of traced modes side by side (``omega`` (n_xi, n_modes)
    along axis 1, ``omega_n0`` along axis 0, ...); ``effective_mass``: blocks of
    frequencies one after the other. Every other key must be equal in every part.
    ``modes`` units are separate results and are not merged.
    """
    if kind not in _JOIN:
        raise InputError(f"units of kind {kind!r} are not merged")
    if not parts:
        raise CatalogError(f"no completed {kind} units to merge")
    join = _JOIN[kind]
    first = parts[0]
    for i, part in enumerate(parts[1:], 1):
        if set(part) != set(first):
            raise CatalogError(f"{kind} units 0 and {i} hold different keys: "
                               f"{sorted(set(part) ^ set(first))}")
    out = {}
    for key in first:
        if key in join and isinstance(first[key], np.ndarray):
            out[key] = np.concatenate([p[key] for p in parts], axis=join[key])
        else:
            for i, part in enumerate(parts[1:], 1):
                if not _equal(part[key], first[key]):
                    raise CatalogError(f"{kind} units 0 and {i} differ in {key!r}, which "
                                       "must be the same in every unit")
            out[key] = first[key]
    return out


# =============================================================================
# provenance
# =============================================================================

def provenance(comm=None, command_line=None) -> dict:
    """Where a catalog came from: versions, ranks, command line, time, solver options.

    ``solver_options`` are the PETSc options database entries with a granslepc
    prefix (``gs_...``) at the time of the call. Collective on comm (no
    communication; every rank computes the same).
    """
    import h5py

    from .._petsc import PETSc, petsc_info

    info = petsc_info()
    opts = PETSc.Options().getAll()
    return {
        "granslepc_version": __version__,
        "petsc_version": info["petsc_version"],
        "slepc_version": info["slepc_version"],
        "petsc4py_version": info["petsc4py"],
        "slepc4py_version": info["slepc4py"],
        "h5py_version": h5py.version.version,
        "hdf5_version": h5py.version.hdf5_version,
        "numpy_version": np.__version__,
        "python_version": sys.version.split()[0],
        "ranks": mpi_comm(comm).size,
        "command_line": json.dumps(list(sys.argv if command_line is None else command_line)),
        "solver_options": json.dumps({k: str(v) for k, v in sorted(opts.items())
                                      if k.startswith("gs_")}),
        "created": _now(),
    }


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def _json(value, what):
    try:
        return json.dumps(value, sort_keys=True, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be JSON-serializable (numbers, strings, lists, dicts): "
                         f"{exc}") from None


# =============================================================================
# writer
# =============================================================================

class _Lock:
    """Exclusive advisory lock ``.<name>.lock`` next to a catalog (rank 0 only)."""

    def __init__(self, path: Path):
        import fcntl

        self.path = path.parent / f".{path.name}.lock"
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise CatalogError(f"{path} is being written by another process (it holds "
                                   f"{self.path})") from None
            try:  # the file we locked must still be the one under the name (see release)
                if os.stat(self.path).st_ino == os.fstat(fd).st_ino:
                    self.fd = fd
                    return
            except FileNotFoundError:
                pass
            os.close(fd)

    def release(self):
        if self.fd is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            os.close(self.fd)
            self.fd = None


class CatalogWriter:
    """Writes a catalog unit by unit; every committed unit survives any crash.

    Make one with :meth:`create` (a new catalog and its plan) or :meth:`resume`
    (an existing one); commit each computed unit with :meth:`commit`; close
    with :meth:`close` (or use it as a context manager). All methods are
    collective on ``comm``: rank 0 writes, every rank gets the same state and
    the same errors.

    Attributes
    ----------
    path : Path
    plan : dict
        ``{unit name: parameters}`` of every unit, in plan order.
    completed : tuple of str
        Units committed so far.
    pending : tuple of str
        Units of the plan not committed yet, in plan order.
    job : dict
        The job description given at creation (what to compute, for resuming).
    """

    def __init__(self, path, comm, plan, completed, job, lock):
        self.path = Path(path)
        self.comm = comm
        self.plan = plan
        self._completed = list(completed)
        self.job = job
        self._lock = lock

    # ------------------------------------------------------------------ creation
    @classmethod
    def create(cls, path, *, job: dict, systems: dict, units, comm=None, command_line=None,
               overwrite=False) -> CatalogWriter:
        """Create a catalog with its plan and no results yet.

        Parameters
        ----------
        path : str or Path
            The catalog file (its directory must exist).
        job : dict
            JSON-serializable description of the whole run, stored to resume it.
        systems : dict
            ``{name: (packing, model)}``: each system's Packing and a dict of its
            model parameters (``to_arrays``-style values: str, numbers, arrays).
        units : sequence of (str, dict)
            The plan: each unit's name (:func:`unit_name`) and its JSON
            parameters (everything needed to compute it), in the order to compute.
        comm : communicator, optional
            Default ``MPI.COMM_WORLD``.
        command_line : list of str, optional
            Recorded in the provenance; default ``sys.argv``.
        overwrite : bool
            Replace an existing file at ``path`` (else an existing file is an error).

        Raises
        ------
        InputError
            Bad names, parameters or paths.
        CatalogError
            ``path`` exists and ``overwrite`` is False, or another process writes it.

        Collective on comm.
        """
        comm = mpi_comm(comm)
        path = Path(path)
        plan = {}
        for entry in units:
            name, params = entry
            where = split_unit(name)
            if where["system"] not in systems:
                raise InputError(f"unit {name} belongs to system {where['system']!r}, which is "
                                 f"not among the systems {sorted(systems)}")
            if name in plan:
                raise InputError(f"unit {name} is planned twice")
            plan[name] = json.loads(_json(params, f"the parameters of unit {name}"))
        if not plan:
            raise InputError("a catalog needs at least one unit of work in its plan")
        job = json.loads(_json(job, "the job description"))
        check_agree(comm, "CatalogWriter.create", path=str(path), units=list(plan),
                    job=_json(job, "job"))
        prov = provenance(comm, command_line)

        def work():
            if not path.parent.is_dir():
                raise InputError(f"cannot write {path}: directory {path.parent} does not exist")
            lock = _Lock(path)
            try:
                if path.exists() and not overwrite:
                    raise CatalogError(f"{path} exists; resume it or choose to overwrite it")
                _remove_stale(path)
                with integrity.sealed_writer(path) as f:
                    f.attrs["format"] = FORMAT
                    f.attrs["schema_version"] = SCHEMA_VERSION
                    for k, v in prov.items():
                        f.attrs[k] = v
                    f.attrs["updated"] = prov["created"]
                    f.attrs["job"] = _json(job, "job")
                    _write_plan(f, plan)
                    for name, (packing, model) in systems.items():
                        unit_name(name, "modes", 0)  # validates the system name
                        g = f.create_group(f"systems/{name}")
                        write_group(g.create_group("packing"), packing)
                        write_arrays(g.create_group("model"), dict(model))
            except BaseException:
                lock.release()
                raise
            return lock

        lock = on_root(comm, work)
        return cls(path, comm, plan, (), job, lock if comm.rank == 0 else None)

    @classmethod
    def resume(cls, path, comm=None) -> CatalogWriter:
        """Continue writing an existing catalog (killed, or stopped early).

        Verifies the seal and the schema, takes the lock, removes temporary
        files a killed writer left. Collective on comm.
        """
        comm = mpi_comm(comm)
        path = Path(path)

        def work():
            lock = _Lock(path) if path.parent.is_dir() else None
            try:
                cat = _read_catalog(path)
                _remove_stale(path)
            except BaseException:
                if lock is not None:
                    lock.release()
                raise
            return lock, cat

        lock, cat = on_root(comm, work)
        if comm.rank != 0:
            lock = None
        return cls(path, comm, cat.plan, cat.completed, cat.job, lock)

    # ------------------------------------------------------------------ state
    @property
    def completed(self) -> tuple:
        """Committed units, in plan order."""
        done = set(self._completed)
        return tuple(u for u in self.plan if u in done)

    @property
    def pending(self) -> tuple:
        """Units of the plan not committed yet, in plan order."""
        done = set(self._completed)
        return tuple(u for u in self.plan if u not in done)

    def packing(self, system):
        """The Packing of ``system`` as stored in the catalog. Collective."""
        def work():
            f, _ = integrity.open_verified(self.path, CatalogError, "catalog", require_seal=True)
            with f:
                return _read_packing(f[f"systems/{system}/packing"], f"{self.path}:{system}")
        return on_root(self.comm, work)

    def model_parameters(self, system) -> dict:
        """The model parameters of ``system`` as stored. Collective."""
        def work():
            f, _ = integrity.open_verified(self.path, CatalogError, "catalog", require_seal=True)
            with f:
                return read_arrays(f[f"systems/{system}/model"])
        return on_root(self.comm, work)

    # ------------------------------------------------------------------ commit
    def commit(self, unit: str, arrays) -> None:
        """Add the result of ``unit`` to the catalog, atomically.

        Parameters
        ----------
        unit : str
            A pending unit of the plan.
        arrays : dict or object with ``to_arrays()``
            The result (ModeSet, Trajectories, EffectiveMass, or their dicts).

        Raises
        ------
        InputError
            Not a pending unit, or values that cannot be stored.
        CatalogError
            The catalog changed on disk (damaged), or the writer was closed.

        Collective on comm: every rank must commit the same unit (checked).
        """
        if hasattr(arrays, "to_arrays"):
            arrays = arrays.to_arrays()
        if not isinstance(arrays, dict):
            raise InputError(f"commit needs a result dict or an object with to_arrays(), got "
                             f"{type(arrays).__name__}")
        check_agree(self.comm, "CatalogWriter.commit", unit=unit)
        if self.plan is None:
            raise CatalogError(f"the writer of {self.path} is closed")
        if unit not in self.plan:
            raise InputError(f"{unit} is not a unit of the plan of {self.path}")
        if unit in self._completed:
            raise InputError(f"{unit} is already committed in {self.path}")
        for key, value in arrays.items():
            _storable(key, value)
        bookkeeping = _json({"parameters": self.plan[unit], "committed": _now(),
                             "ranks": self.comm.size}, "unit bookkeeping")

        def work():
            with integrity.sealed_update(self.path, CatalogError, "catalog") as f:
                g = f.create_group(unit)
                write_arrays(g, arrays)
                g.attrs[UNIT_ATTR] = bookkeeping
                f.attrs["updated"] = _now()

        on_root(self.comm, work)
        self._completed.append(unit)

    def close(self) -> None:
        """Release the lock. Collective."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return (f"CatalogWriter({str(self.path)!r}, {len(self.completed)} of {len(self.plan)} "
                "units committed)")


def _remove_stale(path: Path) -> None:
    for tmp in integrity.stale_temporaries(path):
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _write_plan(f, plan: dict) -> None:
    import h5py

    g = f.create_group("plan")
    strings = h5py.string_dtype("utf-8")
    g.create_dataset("units", data=np.array(list(plan), dtype=object), dtype=strings)
    g.create_dataset("parameters", data=np.array([json.dumps(plan[u], sort_keys=True)
                                                  for u in plan], dtype=object), dtype=strings)


# =============================================================================
# reader
# =============================================================================

class Catalog:
    """A catalog read into memory: packings, parameters, results, provenance.

    Open with :meth:`open`. Read-only.

    Attributes
    ----------
    path : Path
    schema_version : int
    provenance : dict
        Versions, ranks, command line (``command_line``, a list), creation and
        last update times, solver options (a dict).
    job : dict
        The job description the catalog was created with.
    plan : dict
        ``{unit: parameters}`` of every planned unit.
    completed, pending : tuple of str
        Committed units and the rest, in plan order.
    systems : tuple of str
    """

    def __init__(self, path, schema_version, prov, job, plan, systems, units):
        self.path = Path(path)
        self.schema_version = schema_version
        self.provenance = prov
        self.job = job
        self.plan = plan
        self._systems = systems
        self._units = units

    @classmethod
    def open(cls, path, comm=None) -> Catalog:
        """Read the catalog ``path``: with ``comm``, rank 0 reads and every rank gets it.

        Without ``comm`` the calling process reads it alone.

        Raises
        ------
        CatalogError
            Missing, not a catalog, damaged or truncated (checked by its
            SHA-256 before HDF5 parses it), or of an unknown schema_version.

        Collective on comm.
        """
        if comm is None:
            return _read_catalog(Path(path))
        return on_root(comm, lambda: _read_catalog(Path(path)))

    # ------------------------------------------------------------------ contents
    @property
    def systems(self) -> tuple:
        """Names of the systems."""
        return tuple(self._systems)

    @property
    def completed(self) -> tuple:
        """Committed units, in plan order."""
        return tuple(u for u in self.plan if u in self._units)

    @property
    def pending(self) -> tuple:
        """Planned units not committed, in plan order."""
        return tuple(u for u in self.plan if u not in self._units)

    @property
    def is_complete(self) -> bool:
        """True when every planned unit is committed."""
        return not self.pending

    def packing(self, system: str):
        """The :class:`~granslepc.Packing` of ``system``."""
        return self._system(system)["packing"]

    def model_parameters(self, system: str) -> dict:
        """The model parameters of ``system`` (friction, damping model, units...)."""
        return dict(self._system(system)["model"])

    def arrays(self, unit: str) -> dict:
        """The stored dict of a committed ``unit`` (arrays are read-only)."""
        if unit not in self._units:
            state = "pending" if unit in self.plan else "not in the plan"
            raise CatalogError(f"{self.path}: unit {unit} is {state}")
        return dict(self._units[unit])

    def units(self, system: str, kind: str, spectrum: str | None = None) -> tuple:
        """Committed units of ``system`` of one kind (and spectrum), in plan order."""
        self._system(system)
        out = []
        for u in self.completed:
            w = split_unit(u)
            if w["system"] == system and w["kind"] == kind and \
                    (spectrum is None or w["spectrum"] == spectrum):
                out.append(u)
        return tuple(out)

    # ------------------------------------------------------------------ modes
    def mode_arrays(self, system: str) -> list:
        """``[(xi, dict), ...]``: the committed mode sets of ``system`` (xi in s), plan order."""
        return [(float(self.plan[u]["xi"]), self.arrays(u)) for u in
                self.units(system, "modes")]

    def modes(self, system: str, xi: float | None = None):
        """The ModeSet of ``system`` at ``xi`` (s; the nearest stored; None: the only one)."""
        sets = self.mode_arrays(system)
        if not sets:
            raise CatalogError(f"{self.path}: system {system} has no completed mode sets")
        if xi is None:
            if len(sets) > 1:
                raise InputError(f"system {system} has mode sets at {len(sets)} xi values; "
                                 "pass xi")
            d = sets[0][1]
        else:
            d = min(sets, key=lambda s: abs(s[0] - xi))[1]
        from ..modes import ModeSet
        return _rebuild(ModeSet, d, "mode_arrays")

    # ------------------------------------------------------------------ trajectories
    def trajectory_arrays(self, system: str) -> dict:
        """The committed blocks of traced modes of ``system`` joined (see :func:`merge`)."""
        return merge("trajectories", [self.arrays(u) for u in
                                      self.units(system, "trajectories")])

    def trajectories(self, system: str):
        """The :class:`~granslepc.Trajectories` of ``system`` (committed blocks)."""
        return _rebuild(_import("granslepc.continuation", "Trajectories"),
                        self.trajectory_arrays(system), "trajectory_arrays")

    # ------------------------------------------------------------------ spectra
    def spectra(self, system: str) -> tuple:
        """Names of the effective-mass spectra of ``system`` with committed units."""
        return tuple(dict.fromkeys(split_unit(u)["spectrum"] for u in
                                   self.units(system, "effective_mass")))

    def spectrum_arrays(self, system: str, spectrum: str) -> dict:
        """The committed frequency blocks of one spectrum joined (see :func:`merge`)."""
        return merge("effective_mass", [self.arrays(u) for u in
                                        self.units(system, "effective_mass", spectrum)])

    def effective_mass(self, system: str, spectrum: str):
        """The :class:`~granslepc.EffectiveMass` of one spectrum (committed blocks)."""
        return _rebuild(_import("granslepc.effective_mass", "EffectiveMass"),
                        self.spectrum_arrays(system, spectrum), "spectrum_arrays")

    # ------------------------------------------------------------------ comparison
    def differences(self, other: Catalog, rtol: float = 0.0) -> list:
        """What differs from ``other``, ignoring provenance (times, ranks, command line).

        Compares the plan, the job, each system's packing and model parameters and
        every committed unit, arrays to relative tolerance ``rtol`` of their
        largest entry (0: exactly; NaN equals NaN). Returns descriptions, empty
        when equal.
        """
        out = []
        if self.plan != other.plan:
            out.append("plan")
        if self.job != other.job:
            out.append("job")
        if set(self._systems) != set(other._systems):
            return out + ["systems"]
        for s in self._systems:
            if self.packing(s) != other.packing(s):
                out.append(f"systems/{s}/packing")
            out += [f"systems/{s}/model/{k}" for k in
                    _dict_differences(self.model_parameters(s), other.model_parameters(s), 0.0)]
        if set(self._units) != set(other._units):
            out.append(f"committed units: {sorted(set(self._units) ^ set(other._units))}")
        for u in sorted(set(self._units) & set(other._units)):
            out += [f"{u}/{k}" for k in _dict_differences(self._units[u], other._units[u], rtol)]
        return out

    def summary(self) -> str:
        """A few lines: what the catalog holds and what is pending."""
        p = self.provenance
        lines = [f"catalog: {self.path} (schema {self.schema_version}, granslepc "
                 f"{p.get('granslepc_version')}, PETSc {p.get('petsc_version')}, SLEPc "
                 f"{p.get('slepc_version')}, {p.get('ranks')} rank(s), created "
                 f"{p.get('created')}, updated {p.get('updated')})",
                 f"units: {len(self.completed)} of {len(self.plan)} complete"
                 + ("" if self.is_complete else f"; pending: {_short(self.pending)} "
                    "(resume to finish)")]
        for s in self._systems:
            pk = self.packing(s)
            model = self.model_parameters(s)
            shown = ", ".join(f"{k} {model[k]}" for k in ("friction", "damping_model",
                                                           "n_dof", "packing_source")
                              if k in model)
            lines.append(f"system {s}: {pk.n_mobile} mobile + {pk.n_fixed} wall grains; {shown}")
            sets = self.mode_arrays(s)
            if sets:
                xi = ", ".join(f"{x * 1e3:.4g}" for x, _ in sets)
                count = sum(len(d["omega"]) for _, d in sets)
                lines.append(f"  modes: {len(sets)} set(s), {count} modes, at xi = {xi} ms")
            if self.units(s, "trajectories"):
                t = self.trajectory_arrays(s)
                reached = int(np.isfinite(t["xi_c"]).sum())
                lines.append(f"  trajectories: {t['omega'].shape[1]} modes over "
                             f"{t['omega'].shape[0]} xi values in "
                             f"[{t['xi'].min() * 1e3:.4g}, {t['xi'].max() * 1e3:.4g}] ms; "
                             f"{reached} reach critical damping")
            for name in self.spectra(s):
                d = self.spectrum_arrays(s, name)
                lines.append(f"  effective mass {name!r}: {d['method']}, xi = "
                             f"{d['xi'] * 1e3:.4g} ms, {len(d['omega'])} frequencies in "
                             f"[{d['omega'].min():.4g}, {d['omega'].max():.4g}] rad/s")
        return "\n".join(lines)

    def __repr__(self):
        return (f"Catalog({str(self.path)!r}, systems={list(self._systems)}, "
                f"{len(self.completed)} of {len(self.plan)} units complete)")

    def _system(self, system):
        if system not in self._systems:
            raise InputError(f"{self.path} has no system {system!r}; it has "
                             f"{sorted(self._systems)}")
        return self._systems[system]


def _import(module, name):
    from importlib import import_module
    try:
        return getattr(import_module(module), name)
    except (ImportError, AttributeError):
        raise CatalogError(f"this granslepc ({__version__}) has no {module}.{name}: read the "
                           "stored arrays instead") from None


def _rebuild(cls, arrays, reader):
    if not hasattr(cls, "from_arrays"):
        raise CatalogError(f"this granslepc ({__version__}) cannot rebuild {cls.__name__} "
                           f"objects (no {cls.__name__}.from_arrays); Catalog.{reader}() "
                           "returns the stored arrays")
    return cls.from_arrays(arrays)


def _short(names, n=3):
    names = list(names)
    return ", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "")


def _dict_differences(a: dict, b: dict, rtol) -> list:
    keys = sorted(set(a) | set(b))
    return [k for k in keys if k not in a or k not in b or not _equal(a[k], b[k], rtol)]


def _read_packing(group, where):
    from ..packing import Packing

    fields = read_group_fields(group, where, CatalogError)
    try:
        return Packing(**fields)
    except InputError as exc:
        raise CatalogError(f"{where} holds an invalid packing: {exc}") from None


def _read_catalog(path: Path) -> Catalog:
    """Verify and read a catalog file into a :class:`Catalog`."""
    f, _ = integrity.open_verified(path, CatalogError, "catalog", require_seal=True)
    try:
        with f:
            return _parse(path, f)
    except CatalogError:
        raise
    except Exception as exc:  # a sealed file that is not what the schema says
        raise CatalogError(f"{path} does not follow the catalog schema "
                           f"({type(exc).__name__}: {exc})") from None


def _parse(path, f) -> Catalog:
    attrs = {k: _plain(v) for k, v in f.attrs.items()}
    if attrs.get("format") != FORMAT:
        raise CatalogError(f"{path} is not a granslepc catalog (root attribute "
                           f"format={attrs.get('format')!r})")
    version = attrs.get("schema_version")
    if version != SCHEMA_VERSION:
        raise CatalogError(f"{path} has catalog schema_version {version!r}; this granslepc "
                           f"({__version__}) reads schema_version {SCHEMA_VERSION} only")
    prov = {k: v for k, v in attrs.items() if k not in ("format", "schema_version", "job")}
    for k in ("command_line", "solver_options"):
        if k in prov:
            prov[k] = json.loads(prov[k])
    job = json.loads(attrs["job"])
    names = list(f["plan/units"].asstr()[()])
    params = [json.loads(p) for p in f["plan/parameters"].asstr()[()]]
    if len(names) != len(params):
        raise CatalogError(f"{path}: plan/units and plan/parameters differ in length")
    plan = dict(zip(names, params, strict=True))
    systems = {}
    for name in f.get("systems", {}):
        g = f[f"systems/{name}"]
        systems[name] = {"packing": _read_packing(g["packing"],
                                                  f"{path}:systems/{name}/packing"),
                         "model": read_arrays(g["model"])}
    units = {}
    for unit in plan:
        if unit in f:
            units[unit] = read_arrays(f[unit])
            for v in units[unit].values():
                if isinstance(v, np.ndarray):
                    v.setflags(write=False)
    return Catalog(path, version, prov, job, plan, systems, units)
