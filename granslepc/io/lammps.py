"""LAMMPS packing files: data files (``atom_style sphere``) and text dump files.

- :func:`read_lammps_data`: LAMMPS data files written for ``atom_style sphere``
  (``read_data`` / ``write_data``).
- :func:`read_lammps_dump`: LAMMPS text dump files (``dump custom ... id type
  radius x y z``), one snapshot picked by its timestep.

Both return a :class:`granslepc.Packing` in atom-ID order, lengths in m. LAMMPS
files are taken to be ``units si`` (m, kg/m^3); other length units are
converted with ``length_scale`` (metres per file length unit, e.g. ``1e-3``
for mm). Densities are always read as kg/m^3.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np

from ..errors import InputError, PackingFileError
from ..grains import Grains
from ..packing import Packing
from ._text import (
    _DEFAULT_GRAVITY,
    _DEFAULT_PERIODIC,
    _column,
    _line,
    _malformed,
    _number,
    _on_root,
    _periodic_arg,
    _read_lines,
    _table,
    _wrap,
)

__all__ = ["read_lammps_data", "read_lammps_dump"]

_log = logging.getLogger(__name__)

# Relative spread of per-atom densities still taken as one material. LAMMPS
# stores the mass and write_data prints mass / (pi/6 d^3): a few roundings of
# at most one ulp each, so a spread of 64 eps is generous yet far below any
# physical difference between materials.
_DENSITY_RTOL = 64 * np.finfo(float).eps


def _length_scale_arg(length_scale):
    if not (isinstance(length_scale, (int, float, np.integer, np.floating))
            and math.isfinite(length_scale) and length_scale > 0):
        raise InputError(f"length_scale must be a finite positive number (m per file length "
                         f"unit), got {length_scale!r}")
    return float(length_scale)


def _fixed_types_arg(fixed_types, labels=False):
    """Validate ``fixed_types``: atom types (int), or type labels (str) where ``labels``."""
    if isinstance(fixed_types, (str, int, np.integer)):
        fixed_types = (fixed_types,)
    try:
        values = tuple(t if labels and isinstance(t, str) else int(t) for t in fixed_types)
    except (TypeError, ValueError):
        what = "integers or type labels" if labels else "integers"
        raise InputError(f"fixed_types must be a sequence of atom types ({what}), "
                         f"got {fixed_types!r}") from None
    return values


def _types(path, tokens, linenos, labels):
    """Numeric atom types of the str column ``tokens``, type labels mapped by ``labels``."""
    unique, inverse = np.unique(tokens, return_inverse=True)
    numeric = np.empty(len(unique), dtype=np.int64)
    for k, token in enumerate(unique):  # one step per distinct type, not per atom
        if token in labels:
            numeric[k] = labels[token]
        else:
            i = int(np.flatnonzero(inverse == k)[0])
            numeric[k] = _number(path, linenos[i], token, int,
                                 "an integer atom-type or a label of the Atom Type Labels "
                                 "section")
    return numeric[inverse]


def _one_density(path, rho, ids, linenos):
    """The one material density in kg/m^3 shared by all atoms (within _DENSITY_RTOL)."""
    bad = ~(np.isfinite(rho) & (rho > 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{path}, line {linenos[i]}: atom {ids[i]} has density {rho[i]!r}; "
                         f"a density must be a finite positive number (kg/m^3)")
    i_lo, i_hi = int(np.argmin(rho)), int(np.argmax(rho))
    if rho[i_hi] - rho[i_lo] > _DENSITY_RTOL * rho[i_hi]:
        raise InputError(f"{path}: atoms have different densities, {rho[i_lo]!r} kg/m^3 (atom "
                         f"{ids[i_lo]}, line {linenos[i_lo]}) and {rho[i_hi]!r} kg/m^3 (atom "
                         f"{ids[i_hi]}, line {linenos[i_hi]}); a packing has one material")
    return float(np.median(rho))


def _lammps_packing(path, *, ids, types, radii, positions, lo, hi, linenos, periodic, grains,
                    density, fixed_types, gravity, length_scale, metadata):
    """Packing from LAMMPS atoms: sorted by ID, origin shifted to 0, lengths scaled to m."""
    order = np.argsort(ids, kind="stable")
    ids, types, radii, positions, linenos = (ids[order], types[order], radii[order],
                                            positions[order], linenos[order])
    dup = np.flatnonzero(ids[1:] == ids[:-1])
    if dup.size:
        k = int(dup[0])
        raise InputError(f"{path}: atom ID {ids[k]} appears twice, on lines {linenos[k]} "
                         f"and {linenos[k + 1]}")
    if (hi <= lo).any():
        axis = int(np.flatnonzero(hi <= lo)[0])
        raise InputError(f"{path}: box bounds {lo[axis]!r} {hi[axis]!r} along "
                         f"{'xyz'[axis]} are empty (need lo < hi)")
    box = (hi - lo) * length_scale
    pos = (positions - lo) * length_scale
    radii = radii * length_scale
    pos = _wrap(pos, box, periodic)
    outside = ((pos < 0) | (pos > box)).any(axis=1)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise InputError(f"{path}, line {linenos[i]}: atom {ids[i]} at {positions[i].tolist()} "
                         f"lies outside the box {lo.tolist()} .. {hi.tolist()} along a "
                         f"non-periodic axis ({int(outside.sum())} atoms outside)")
    present = np.unique(types)
    missing = [t for t in fixed_types if t not in present]
    if missing:
        raise InputError(f"{path}: fixed_types names atom type(s) {missing} but the atoms have "
                         f"types {present.tolist()}")
    fixed = np.isin(types, np.asarray(fixed_types, dtype=np.int64))
    grains = Grains() if grains is None else grains
    if not isinstance(grains, Grains):
        raise InputError(f"grains must be a Grains, got {type(grains).__name__}")
    metadata = {"source": str(path), **metadata}
    if density is not None:
        if density != grains.density:
            _log.info("%s: material density %r kg/m^3 taken from the file (grains had %r)",
                      path, density, grains.density)
        grains = dataclasses.replace(grains, density=density)
        metadata["density_source"] = f"{Path(path).name}: all atoms have density {density!r} kg/m^3"
    try:
        return Packing(positions=pos, radii=radii, fixed=fixed, box=box, periodic=periodic,
                       gravity=gravity, grains=grains, metadata=metadata)
    except InputError as exc:
        raise InputError(f"{path}: {exc} (grains in atom-ID order)") from None



# =============================================================================
# LAMMPS data files
# =============================================================================

_SPHERE_COLUMNS = "atom-ID atom-type diameter density x y z [nx ny nz]"
_BOUNDS = {"xlo xhi": 0, "ylo yhi": 1, "zlo zhi": 2}
_SECTIONS = {"Atoms", "Velocities", "Masses", "Ellipsoids", "Lines", "Triangles", "Bodies",
             "Bonds", "Angles", "Dihedrals", "Impropers", "Atom Type Labels", "Bond Type Labels",
             "Angle Type Labels", "Dihedral Type Labels", "Improper Type Labels"}


def _is_section(keyword):
    """Whether ``keyword`` (a data-file line without its comment) names a section."""
    return keyword in _SECTIONS or (keyword.endswith(" Coeffs") and " " not in keyword[:-7])


def read_lammps_data(path, *, grains=None, fixed_types=(), gravity=_DEFAULT_GRAVITY,
                     periodic=None, length_scale=1.0, comm=None) -> Packing:
    """Read a LAMMPS data file written for ``atom_style sphere``.

    The header gives ``N atoms`` and the box, ``xlo xhi``, ``ylo yhi``,
    ``zlo zhi`` (a box with a non-zero origin is shifted to [0, L]; a
    triclinic ``xy xz yz`` line is refused). The ``Atoms`` section has one
    line per atom, ``atom-ID atom-type diameter density x y z`` with optional
    image flags ``nx ny nz`` (ignored: positions along periodic axes are
    wrapped into the box). An ``Atoms # <style>`` comment other than
    ``sphere`` is refused. Other sections (Velocities, Masses, ...) are
    skipped. Grains are returned in atom-ID order.

    Parameters
    ----------
    path : str or path-like
        The data file (``.gz`` compressed allowed). LAMMPS ``units si``.
    grains : Grains, optional
        Material (default ``Grains()``). Its density is replaced by the one
        density all atoms share (the metadata key ``density_source`` says so).
    fixed_types : sequence of int or str
        Atom types of the wall grains (``Packing.fixed``), as numbers or as
        labels of an ``Atom Type Labels`` section (which also lets the Atoms
        section name types by label).
    gravity : array_like, shape (3,)
        Gravitational acceleration in m/s^2 (data files do not store it).
    periodic : sequence of 3 bool, optional
        Periodic axes (data files do not store them); default (True, True, False).
    length_scale : float
        Metres per length unit of the file (1 for ``units si``, 1e-3 for mm).
    comm : mpi4py communicator, optional
        Rank 0 reads and broadcasts. Collective on comm.

    Returns
    -------
    Packing
        positions (n, 3) and radii (n,) in m; ``metadata`` has ``source``,
        ``source_format`` and ``density_source``.

    Raises
    ------
    PackingFileError
        Malformed file: names the file, the line and what was expected.
    InputError
        Another atom style, atoms with different densities, duplicate IDs,
        atoms outside the box, a ``fixed_types`` entry no atom has.
    """
    return _on_root(comm, lambda: _read_lammps_data(
        Path(path), grains=grains, fixed_types=_fixed_types_arg(fixed_types, labels=True),
        gravity=gravity, periodic=_periodic_arg(periodic, _DEFAULT_PERIODIC),
        length_scale=_length_scale_arg(length_scale)))


def _read_lammps_data(path, *, grains, fixed_types, gravity, periodic, length_scale):
    lines = _read_lines(path)
    if not lines:
        raise PackingFileError(f"{path} is empty; expected a LAMMPS data file")
    counts, lo, hi = {}, np.full(3, np.nan), np.full(3, np.nan)
    # Line 1 is the title. The header runs up to the first section keyword,
    # which starts with a letter; header and data lines start with a number.
    i = 1
    while i < len(lines):
        text = lines[i].split("#", 1)[0].strip()
        if text and text[0].isalpha():
            if _is_section(text):
                break
            raise _malformed(path, i + 1, "a header line such as 'N atoms' or 'lo hi xlo xhi', "
                             "or a section keyword (Atoms, Velocities, ...)", lines[i])
        i += 1
        if not text:
            continue
        tokens = text.split()
        if " ".join(tokens[-2:]) in _BOUNDS:
            keyword = " ".join(tokens[-2:])
            expected = f"'lo hi {keyword}' with two numbers lo hi"
            if len(tokens) != 4:
                raise _malformed(path, i, expected, lines[i - 1])
            axis = _BOUNDS[keyword]
            lo[axis], hi[axis] = (_number(path, i, t, float, expected) for t in tokens[:2])
        elif tokens[-3:] == ["xy", "xz", "yz"]:
            tilt = [_number(path, i, t, float, "'xy xz yz' with three tilt factors")
                    for t in tokens[:-3]]
            if len(tilt) != 3 or any(tilt):
                raise InputError(f"{path}, line {i}: triclinic boxes (xy xz yz = "
                                 f"{' '.join(tokens[:-3])}) are not supported")
        else:
            expected = "a header line such as 'N atoms' or 'lo hi xlo xhi'"
            if len(tokens) < 2:
                raise _malformed(path, i, expected, lines[i - 1])
            counts[" ".join(tokens[1:])] = _number(path, i, tokens[0], int, expected)
    if "atoms" not in counts:
        raise PackingFileError(f"{path}: the header (lines 2-{i}) has no 'N atoms' line")
    for keyword, axis in _BOUNDS.items():
        if math.isnan(lo[axis]):
            raise PackingFileError(f"{path}: the header (lines 2-{i}) has no '{keyword}' line")
    n = counts["atoms"]
    if n <= 0:
        raise InputError(f"{path}: the header declares {n} atoms; a packing needs at least one")

    # Sections: keyword line, then data lines up to the next keyword.
    atoms, labels = None, {}
    while i < len(lines):
        raw = lines[i]
        text, _, comment = raw.partition("#")
        keyword = text.strip()
        if not _is_section(keyword):
            raise _malformed(path, i + 1, "a section keyword (Atoms, Velocities, Masses, "
                             "... Coeffs)", raw)
        start = i + 1
        i = start
        while i < len(lines) and not (lines[i].split("#", 1)[0].strip()[:1].isalpha()):
            i += 1
        if keyword == "Atom Type Labels":
            for k in range(start, i):
                tokens = lines[k].split("#", 1)[0].split()
                if tokens:
                    if len(tokens) != 2:
                        raise _malformed(path, k + 1, "'type label'", lines[k])
                    labels[tokens[1]] = _number(path, k + 1, tokens[0], int, "'type label'")
        if keyword != "Atoms":
            continue
        if atoms is not None:
            raise _malformed(path, start, "one Atoms section only", raw)
        style = comment.split()[0] if comment.split() else None
        if style is None:
            _log.info("%s, line %d: Atoms section without a style comment; reading it as "
                      "atom_style sphere", path, start)
        elif style != "sphere":
            raise InputError(f"{path}, line {start}: Atoms section has atom_style {style!r}; "
                             f"only atom_style sphere ({_SPHERE_COLUMNS}) can be read")
        body = [(k, lines[k].split("#", 1)[0]) for k in range(start, i)]
        body = [(k, t) for k, t in body if t.strip()]
        if len(body) < n:
            raise _malformed(path, i + 1, f"{n} atom lines in the Atoms section (header: "
                             f"{n} atoms), found only {len(body)}",
                             lines[i] if i < len(lines) else None)
        if len(body) > n:
            raise _malformed(path, body[n][0] + 1, f"the end of the Atoms section after {n} "
                             f"atom lines (header: {n} atoms)", lines[body[n][0]])
        atoms = body
    if atoms is None:
        raise PackingFileError(f"{path}: no Atoms section")

    linenos = np.array([k + 1 for k, _ in atoms])
    table = _table(path, [t for _, t in atoms], linenos, (7, 10),
                   f"an atom line '{_SPHERE_COLUMNS}'")
    ids = _column(path, table, 0, int, linenos, "an integer atom-ID")
    types = _types(path, table[:, 1], linenos, labels)
    diameters = _column(path, table, 2, float, linenos, "a diameter")
    rho = _column(path, table, 3, float, linenos, "a density")
    positions = np.stack([_column(path, table, j, float, linenos, "a coordinate")
                          for j in (4, 5, 6)], axis=1)
    density = _one_density(path, rho, ids, linenos)
    unknown = [t for t in fixed_types if isinstance(t, str) and t not in labels]
    if unknown:
        raise InputError(f"{path}: fixed_types names type label(s) {unknown} that the Atom Type "
                         f"Labels section does not define (labels: {sorted(labels) or 'none'})")
    fixed_types = tuple(labels[t] if isinstance(t, str) else t for t in fixed_types)
    return _lammps_packing(
        path, ids=ids, types=types, radii=0.5 * diameters, positions=positions, lo=lo, hi=hi,
        linenos=linenos, periodic=periodic, grains=grains, density=density,
        fixed_types=fixed_types, gravity=gravity, length_scale=length_scale,
        metadata={"source_format": "lammps-data"})



# =============================================================================
# LAMMPS dump files
# =============================================================================

def read_lammps_dump(path, *, timestep=None, grains=None, fixed_types=(),
                     gravity=_DEFAULT_GRAVITY, periodic=None, length_scale=1.0,
                     comm=None) -> Packing:
    """Read one snapshot of a LAMMPS text dump file.

    Each snapshot is ``ITEM: TIMESTEP``, ``ITEM: NUMBER OF ATOMS``,
    ``ITEM: BOX BOUNDS xx yy zz`` (boundary flags; ``pp`` means periodic) with
    three ``lo hi`` lines, and ``ITEM: ATOMS <columns>`` with one line per
    atom. Columns come in any order and must include ``id``, ``type``,
    ``radius`` (or ``diameter``) and per axis one of ``x`` (wrapped),
    ``xs`` (scaled), ``xu`` (unwrapped) or ``xsu``, in that preference.
    Optional ``density`` or ``mass`` columns give the material density as in
    :func:`read_lammps_data`. ``ITEM: UNITS`` and ``ITEM: TIME`` are honoured.

    Parameters
    ----------
    path : str or path-like
        The dump file (``.gz`` compressed allowed).
    timestep : int, optional
        Timestep of the snapshot; by default the last one in the file.
    grains : Grains, optional
        Material (default ``Grains()``); its density is replaced when the
        dump has a ``density`` or ``mass`` column.
    fixed_types : sequence of int
        Atom types of the wall grains.
    gravity : array_like, shape (3,)
        Gravitational acceleration in m/s^2.
    periodic : sequence of 3 bool, optional
        Overrides the periodicity given by the boundary flags.
    length_scale : float
        Metres per length unit of the file (1 for ``units si``).
    comm : mpi4py communicator, optional
        Rank 0 reads and broadcasts. Collective on comm.

    Returns
    -------
    Packing
        Grains in atom-ID order; ``metadata`` has ``source``, ``source_format``
        and ``timestep`` (and ``time``, ``lammps_units`` when the dump has them).

    Raises
    ------
    PackingFileError
        Malformed or truncated snapshot: names the file, the line and what was
        expected.
    InputError
        No snapshot with that timestep, missing columns, triclinic box, several
        densities, duplicate IDs, atoms outside the box.
    """
    if timestep is not None and (isinstance(timestep, bool)
                                 or not isinstance(timestep, (int, np.integer))):
        raise InputError(f"timestep must be an integer LAMMPS timestep, got {timestep!r}")
    return _on_root(comm, lambda: _read_lammps_dump(
        Path(path), timestep=timestep, grains=grains,
        fixed_types=_fixed_types_arg(fixed_types), gravity=gravity,
        periodic=None if periodic is None else _periodic_arg(periodic, None),
        length_scale=_length_scale_arg(length_scale)))


def _read_lammps_dump(path, *, timestep, grains, fixed_types, gravity, periodic, length_scale):
    lines = _read_lines(path)
    snap = _find_snapshot(path, lines, timestep)
    columns = snap["columns"]
    first = snap["atoms_line"]
    n = snap["n"]
    expected = f"an atom line with {len(columns)} values ({' '.join(columns)})"
    table = _table(path, lines[first - 1:first - 1 + n], first, len(columns), expected)
    where = {name: j for j, name in enumerate(columns)}

    def col(name, kind):
        return _column(path, table, where[name], kind, first, f"a number in column {name!r}")

    for required in ("id", "type"):
        if required not in where:
            raise InputError(f"{path}, line {first - 1}: ITEM: ATOMS has no {required!r} column "
                             f"(columns: {' '.join(columns)})")
    if "radius" in where:
        radii = col("radius", float)
    elif "diameter" in where:
        radii = 0.5 * col("diameter", float)
    else:
        raise InputError(f"{path}, line {first - 1}: ITEM: ATOMS has neither a 'radius' nor a "
                         f"'diameter' column (columns: {' '.join(columns)})")
    lo, hi = snap["lo"], snap["hi"]
    positions = np.empty((n, 3))
    for axis, a in enumerate("xyz"):
        name = next((c for c in (a, f"{a}s", f"{a}u", f"{a}su") if c in where), None)
        if name is None:
            raise InputError(f"{path}, line {first - 1}: ITEM: ATOMS has no {a} coordinate "
                             f"column ({a}, {a}s, {a}u or {a}su; columns: {' '.join(columns)})")
        x = col(name, float)
        positions[:, axis] = lo[axis] + x * (hi[axis] - lo[axis]) if "s" in name[1:] else x
    ids = col("id", int)
    linenos = np.arange(first, first + n)
    density = None
    if "density" in where:
        density = _one_density(path, col("density", float), ids, linenos)
    elif "mass" in where:
        volume = np.pi / 6.0 * (2.0 * radii * length_scale) ** 3
        density = _one_density(path, col("mass", float) / volume, ids, linenos)
    if periodic is None:
        periodic = snap["periodic"]
    elif snap["flags"] is not None and not np.array_equal(periodic, snap["periodic"]):
        _log.warning("%s: periodic=%s overrides the boundary flags %s of the dump", path,
                     periodic.tolist(), " ".join(snap["flags"]))
    metadata = {"source_format": "lammps-dump", "timestep": snap["timestep"]}
    for key in ("time", "lammps_units"):
        if snap.get(key) is not None:
            metadata[key] = snap[key]
    units = snap.get("lammps_units")
    if units is not None and units != "si" and length_scale == 1.0:
        _log.warning("%s: dump has units %r but length_scale is 1 (lengths read as m)", path,
                     units)
    return _lammps_packing(
        path, ids=ids, types=col("type", int), radii=radii, positions=positions, lo=lo, hi=hi,
        linenos=linenos, periodic=periodic, grains=grains, density=density,
        fixed_types=fixed_types, gravity=gravity, length_scale=length_scale, metadata=metadata)


def _find_snapshot(path, lines, timestep):
    """Header of the snapshot with ``timestep`` (None: the last), scanning item by item.

    Atom lines are skipped by count, so the scan costs one step per item.
    Returns a dict with timestep, n, lo, hi, flags, periodic, columns,
    atoms_line (1-based line of the first atom) and optional time, lammps_units.
    """
    found, timesteps, snap, pending = None, [], None, {}
    i = 0
    while i < len(lines):
        text = lines[i].strip()
        if not text:
            i += 1
            continue
        if not text.startswith("ITEM:"):
            raise _malformed(path, i + 1, "an 'ITEM:' line", lines[i])
        item = text[5:].strip()
        if item == "UNITS":
            pending["lammps_units"] = _line(path, lines, i + 1, "a units name")
            i += 2
        elif item == "TIME":
            pending["time"] = _number(path, i + 2, _line(path, lines, i + 1, "a time"), float,
                                      "a time")
            i += 2
        elif item == "TIMESTEP":
            t = _number(path, i + 2, _line(path, lines, i + 1, "an integer timestep"), int,
                        "an integer timestep")
            snap, pending = {"timestep": t, "item_line": i + 1, **pending}, {}
            i += 2
        elif item == "NUMBER OF ATOMS":
            _need(path, snap, i, item)
            snap["n"] = _number(path, i + 2, _line(path, lines, i + 1, "a number of atoms"), int,
                                "a number of atoms")
            if snap["n"] <= 0:
                raise InputError(f"{path}, line {i + 2}: snapshot of timestep "
                                 f"{snap['timestep']} has {snap['n']} atoms")
            i += 2
        elif item.startswith("BOX BOUNDS"):
            _need(path, snap, i, item)
            flags = item.split()[2:]
            if any(f in ("xy", "xz", "yz") for f in flags):
                raise InputError(f"{path}, line {i + 1}: triclinic boxes ({item}) are not "
                                 f"supported")
            if flags and (len(flags) != 3 or any(len(f) != 2 or set(f) - set("pfsm")
                                                 for f in flags)):
                raise _malformed(path, i + 1, "'ITEM: BOX BOUNDS' with three boundary flags "
                                 "such as 'pp pp ff'", lines[i])
            bounds = []
            for k in range(3):
                tokens = _line(path, lines, i + 1 + k, f"'lo hi' of axis {'xyz'[k]}").split()
                if len(tokens) != 2:
                    raise _malformed(path, i + 2 + k, f"'lo hi' of axis {'xyz'[k]}",
                                     lines[i + 1 + k])
                bounds.append([_number(path, i + 2 + k, t, float, f"'lo hi' of axis {'xyz'[k]}")
                               for t in tokens])
            bounds = np.array(bounds)
            snap["lo"], snap["hi"] = bounds[:, 0], bounds[:, 1]
            snap["flags"] = flags or None
            if flags:
                snap["periodic"] = np.array([f == "pp" for f in flags])
            else:
                snap["periodic"] = np.array(_DEFAULT_PERIODIC)
                _log.info("%s, line %d: BOX BOUNDS without boundary flags; taking periodic "
                          "axes %s", path, i + 1, _DEFAULT_PERIODIC)
            i += 4
        elif item.split()[:1] == ["ATOMS"]:
            _need(path, snap, i, item)
            for key, what in (("n", "ITEM: NUMBER OF ATOMS"), ("lo", "ITEM: BOX BOUNDS")):
                if key not in snap:
                    raise _malformed(path, i + 1, f"{what} before ITEM: ATOMS", lines[i])
            columns = item.split()[1:]
            if len(set(columns)) != len(columns):
                raise _malformed(path, i + 1, "distinct column names", lines[i])
            snap["columns"], snap["atoms_line"] = columns, i + 2
            n = snap["n"]
            if i + 1 + n > len(lines):
                raise _malformed(path, len(lines) + 1, f"{n} atom lines for timestep "
                                 f"{snap['timestep']} (the snapshot is truncated after "
                                 f"{len(lines) - i - 1})", None)
            timesteps.append(snap["timestep"])
            if timestep is None or snap["timestep"] == timestep:
                found = snap
            snap = None
            if found is not None and timestep is not None:
                break
            i += 1 + n
        else:
            raise _malformed(path, i + 1, "one of ITEM: TIMESTEP, NUMBER OF ATOMS, BOX BOUNDS, "
                             "ATOMS, UNITS, TIME", lines[i])
    if snap is not None:
        raise _malformed(path, len(lines) + 1, f"ITEM: ATOMS for the timestep {snap['timestep']} "
                         f"begun on line {snap['item_line']}", None)
    if found is None:
        if not timesteps:
            raise PackingFileError(f"{path}: no snapshot (ITEM: TIMESTEP ... ITEM: ATOMS) found")
        shown = timesteps if len(timesteps) <= 8 else [*timesteps[:4], "...", *timesteps[-3:]]
        raise InputError(f"{path}: no snapshot with timestep {timestep}; the file has "
                         f"{len(timesteps)} snapshots, timesteps {', '.join(map(str, shown))}")
    return found


def _need(path, snap, i, item):
    if snap is None:
        raise PackingFileError(f"{path}, line {i + 1}: ITEM: {item} outside a snapshot "
                               f"(expected ITEM: TIMESTEP first)")

