"""Import and export of packings in the formats granular-physics users exchange.

Readers (each returns a :class:`granslepc.Packing`, lengths in m):

- :func:`read_lammps_data`: LAMMPS data files written for ``atom_style sphere``
  (``read_data`` / ``write_data``).
- :func:`read_lammps_dump`: LAMMPS text dump files (``dump custom ... id type
  radius x y z``), one snapshot picked by its timestep.
- :func:`read_extxyz`: extended XYZ (ASE, OVITO, libAtoms), one frame.

Writers (atomic: the text goes to a temporary file in the target's directory,
is flushed and fsynced, then renamed onto the target, so a failed write leaves
nothing under the target name and an existing file untouched):

- :func:`write_extxyz`: extended XYZ that :func:`read_extxyz` reads back
  exactly (floats as ``repr``, i.e. the shortest string that round-trips).
- :func:`write_vtp`: VTK XML PolyData, for looking at a packing in ParaView
  (points with point data ``radius``, ``fixed``, ``id``; glyph by ``radius``).

:func:`read_packing` and :func:`write_packing` dispatch on the file name
(see :data:`READ_FORMATS`, :data:`WRITE_FORMATS`), HDF5 included.

Malformed files raise :class:`~granslepc.errors.PackingFileError` with the
file name, the line number and what was expected there; well-formed files
whose content granslepc cannot represent (another atom style, several
densities, a triclinic box, grains outside the box) raise
:class:`~granslepc.errors.InputError` naming the file and the offending atom.

Units: LAMMPS files are taken to be ``units si`` (m, kg/m^3); other length
units are converted with ``length_scale`` (metres per file length unit, e.g.
``1e-3`` for mm). Densities are always read as kg/m^3. Extended XYZ files are
read and written in m.
"""

from __future__ import annotations

import base64
import dataclasses
import gzip
import logging
import math
import re
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import InputError, PackingFileError
from ..grains import Grains
from ..packing import Packing
from .packing_file import atomic_path
from .packing_file import on_root as _on_root

__all__ = ["read_lammps_data", "read_lammps_dump", "read_extxyz", "write_extxyz", "write_vtp",
           "read_packing", "write_packing", "READ_FORMATS", "WRITE_FORMATS", "format_of"]

_log = logging.getLogger(__name__)

#: Reader formats and the file-name extensions that select them.
READ_FORMATS = {
    "lammps-data": (".data", ".lmp"),
    "lammps-dump": (".dump", ".lammpstrj"),
    "extxyz": (".xyz", ".extxyz"),
    "hdf5": (".h5", ".hdf5"),
}
#: Writer formats and the file-name extensions that select them.
WRITE_FORMATS = {
    "extxyz": (".xyz", ".extxyz"),
    "vtp": (".vtp",),
    "hdf5": (".h5", ".hdf5"),
}
# LAMMPS names its files by prefix (data.melt, dump.melt) as often as by suffix.
_PREFIXES = {"data.": "lammps-data", "dump.": "lammps-dump"}

_DEFAULT_PERIODIC = (True, True, False)
_DEFAULT_GRAVITY = (0.0, 0.0, -9.8)

# Relative spread of per-atom densities still taken as one material. LAMMPS
# stores the mass and write_data prints mass / (pi/6 d^3): a few roundings of
# at most one ulp each, so a spread of 64 eps is generous yet far below any
# physical difference between materials.
_DENSITY_RTOL = 64 * np.finfo(float).eps

# Grains written per chunk by the text writers.
_CHUNK = 8192


# =============================================================================
# dispatch
# =============================================================================

def format_of(path, formats=READ_FORMATS) -> str:
    """The format name that the file name ``path`` selects among ``formats``.

    A trailing ``.gz`` is ignored; ``data.*`` and ``dump.*`` (LAMMPS naming)
    select the LAMMPS formats.

    Raises
    ------
    InputError
        If no format matches, naming the known extensions.
    """
    path = Path(path)
    name = path.name[:-3] if path.name.endswith(".gz") else path.name
    suffix = Path(name).suffix.lower()
    for fmt, extensions in formats.items():
        if suffix in extensions:
            return fmt
    for prefix, fmt in _PREFIXES.items():
        if name.startswith(prefix) and fmt in formats:
            return fmt
    known = ", ".join(f"{e} ({f})" for f, exts in formats.items() for e in exts)
    raise InputError(f"cannot tell the format of {path} from its name; pass format= "
                     f"(one of {', '.join(formats)}) or use one of the extensions {known}")


def read_packing(path, format=None, *, comm=None, **options) -> Packing:
    """Read a packing from any supported file.

    Parameters
    ----------
    path : str or path-like
        The file.
    format : str, optional
        One of :data:`READ_FORMATS` (``"lammps-data"``, ``"lammps-dump"``,
        ``"extxyz"``, ``"hdf5"``); by default chosen from the file name
        (:func:`format_of`).
    comm : mpi4py communicator, optional
        If given, rank 0 reads and broadcasts the packing or the error, so all
        ranks return equal packings or raise together. Collective on comm.
    **options
        Passed to the reader (e.g. ``fixed_types=(2,)``, ``timestep=1000``).

    Returns
    -------
    Packing
    """
    fmt = format_of(path) if format is None else _check_format(format, READ_FORMATS)
    if fmt == "hdf5":
        if options:
            raise InputError(f"HDF5 packing files take no reader options, got {sorted(options)}")
        return Packing.load(path, comm=comm)
    reader = {"lammps-data": read_lammps_data, "lammps-dump": read_lammps_dump,
              "extxyz": read_extxyz}[fmt]
    return reader(path, comm=comm, **options)


def write_packing(packing, path, format=None, *, comm=None, **options) -> None:
    """Write a packing to a file, atomically.

    Parameters
    ----------
    packing : Packing
    path : str or path-like
    format : str, optional
        One of :data:`WRITE_FORMATS` (``"extxyz"``, ``"vtp"``, ``"hdf5"``); by
        default chosen from the file name.
    comm : mpi4py communicator, optional
        If given, only rank 0 writes; its error, if any, is raised on all
        ranks. Collective on comm.
    **options
        Passed to the writer (``binary=`` for ``vtp``).
    """
    fmt = format_of(path, WRITE_FORMATS) if format is None else _check_format(format,
                                                                                WRITE_FORMATS)
    if fmt == "hdf5":
        if options:
            raise InputError(f"HDF5 packing files take no writer options, got {sorted(options)}")
        _check_packing(packing)
        _on_root(comm, lambda: packing.save(path))
        return
    writer = {"extxyz": write_extxyz, "vtp": write_vtp}[fmt]
    writer(packing, path, comm=comm, **options)


def _check_format(fmt, formats):
    if fmt not in formats:
        raise InputError(f"unknown packing file format {fmt!r}; known: {', '.join(formats)}")
    return fmt


# =============================================================================
# text files: reading, errors, atomic writing
# =============================================================================

def _read_lines(path):
    """Lines of a text file (gzip-compressed if it ends in .gz), trailing blank lines dropped."""
    path = Path(path)
    opener = gzip.open if path.name.endswith(".gz") else open
    try:
        with opener(path, "rt", encoding="utf-8") as f:
            text = f.read()
    except UnicodeDecodeError as exc:
        raise PackingFileError(f"{path} is not a text file ({exc})") from None
    except (EOFError, gzip.BadGzipFile) as exc:
        raise PackingFileError(f"{path} is not a complete gzip file ({exc})") from None
    lines = text.split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    return [ln.rstrip("\r") for ln in lines]


def _malformed(path, lineno, expected, got):
    """A PackingFileError naming ``path``, the 1-based ``lineno`` and what was expected."""
    got = "end of file" if got is None else repr(got.strip())
    return PackingFileError(f"{path}, line {lineno}: expected {expected}, got {got}")


def _line(path, lines, index, expected):
    """The stripped line ``index`` (0-based), or a PackingFileError at end of file."""
    if index >= len(lines):
        raise _malformed(path, len(lines) + 1, expected, None)
    return lines[index].strip()


def _number(path, lineno, token, kind, expected):
    try:
        return kind(token)
    except (TypeError, ValueError):
        raise _malformed(path, lineno, expected, token) from None


def _table(path, lines, linenos, ncols, expected):
    """Split whitespace-separated rows into a 2-D array of str, shape (n_rows, ncols).

    ``linenos`` gives the 1-based file line of each row (an int: the first
    row's, rows contiguous). ``ncols`` is an int or a tuple of allowed counts
    (all rows must then have the count of the first row).
    """
    rows = [ln.split() for ln in lines]
    lengths = np.fromiter(map(len, rows), dtype=int, count=len(rows))
    allowed = (ncols,) if isinstance(ncols, int) else tuple(ncols)
    if len(rows) and lengths[0] in allowed:
        allowed = (lengths[0],)
    bad = ~np.isin(lengths, allowed)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _malformed(path, _lineno(linenos, i), expected, lines[i])
    return np.array(rows, dtype=str).reshape(len(rows), allowed[0])


def _lineno(linenos, i):
    return linenos + i if isinstance(linenos, (int, np.integer)) else int(linenos[i])


def _column(path, table, j, kind, linenos, expected):
    """Column ``j`` of a str table as ``kind`` (float or int), with the bad line on failure."""
    col = table[:, j]
    try:
        return col.astype(np.int64 if kind is int else float)
    except (TypeError, ValueError, OverflowError):
        for i, token in enumerate(col):
            try:
                kind(token)
            except (TypeError, ValueError, OverflowError):
                raise _malformed(path, _lineno(linenos, i), expected, token) from None
        raise


def _atomic_write(path, chunks) -> None:
    """Write the strings ``chunks`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as f:
        for chunk in chunks:
            f.write(chunk)


# =============================================================================
# building the packing
# =============================================================================

def _periodic_arg(periodic, default):
    value = default if periodic is None else periodic
    arr = np.asarray(value)
    if arr.shape != (3,) or not (arr.dtype == bool or np.isin(arr, (0, 1)).all()):
        raise InputError(f"periodic must be 3 booleans, got {value!r}")
    return arr.astype(bool)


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


def _wrap(pos, box, periodic):
    """Map coordinates outside [0, L] along periodic axes back into the box."""
    pos = np.array(pos, dtype=float, copy=True)
    for axis in np.flatnonzero(periodic):
        x = pos[:, axis]
        out = (x < 0) | (x > box[axis])
        x[out] = np.mod(x[out], box[axis])
    return pos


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


# =============================================================================
# extended XYZ
# =============================================================================

_GRAIN_KEYS = {f"grains_{f.name}": f.name for f in dataclasses.fields(Grains)}
_META_PREFIX = "meta_"
_BARE_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*\Z")
_INT = re.compile(r"[+-]?\d+\Z")
_TRUE, _FALSE = ("T", "True", "true", "t"), ("F", "False", "false", "f")


def write_extxyz(packing, path, *, comm=None) -> None:
    """Write ``packing`` as extended XYZ, atomically.

    The comment line is ::

        Lattice="Lx 0 0 0 Ly 0 0 0 Lz" Properties=species:S:1:pos:R:3:radius:R:1:fixed:L:1
        pbc="T T F" gravity="gx gy gz" grains_radius=... grains_density=...
        grains_shear_modulus=... grains_poisson_ratio=... meta_<key>=<value> ...

    Species are ``W`` for wall (fixed) grains and ``G`` for mobile grains
    (OVITO reads them as particle types; ASE, which wants chemical symbols,
    does not read these files).
    Every float is written with ``repr`` (the shortest string that reads back
    to the same double), so :func:`read_extxyz` returns a packing equal to
    ``packing`` (arrays, material and metadata). String metadata are quoted;
    ints, floats and bools are not.

    Parameters
    ----------
    packing : Packing
    path : str or path-like
        Target file; written as ``.<name>.<random>.part`` in its directory,
        fsynced, then renamed onto it.
    comm : mpi4py communicator, optional
        Only rank 0 writes. Collective on comm.
    """
    _check_packing(packing)
    _on_root(comm, lambda: _atomic_write(path, _extxyz_chunks(packing)))


def _check_packing(packing):
    if not isinstance(packing, Packing):
        raise InputError(f"expected a Packing, got {type(packing).__name__}")


def _extxyz_chunks(packing):
    """The extended XYZ text of ``packing`` as a sequence of strings."""
    L = packing.box.tolist()
    lattice = f"{L[0]!r} 0.0 0.0 0.0 {L[1]!r} 0.0 0.0 0.0 {L[2]!r}"
    pairs = [("Lattice", _quote(lattice)),
             ("Properties", "species:S:1:pos:R:3:radius:R:1:fixed:L:1"),
             ("pbc", _quote(" ".join("T" if p else "F" for p in packing.periodic))),
             ("gravity", _quote(" ".join(map(repr, packing.gravity.tolist()))))]
    pairs += [(key, repr(float(getattr(packing.grains, name))))
              for key, name in _GRAIN_KEYS.items()]
    pairs += [(_key(_META_PREFIX + k), _value(v)) for k, v in packing.metadata.items()]
    pairs.append(("granslepc_version", _quote(__version__)))
    yield f"{packing.n_grains}\n" + " ".join(f"{k}={v}" for k, v in pairs) + "\n"
    for start in range(0, packing.n_grains, _CHUNK):
        yield _extxyz_rows(packing, slice(start, start + _CHUNK))


def _extxyz_rows(packing, rows):
    fixed = packing.fixed[rows]
    x, y, z = (map(repr, packing.positions[rows, k].tolist()) for k in range(3))
    r = map(repr, packing.radii[rows].tolist())
    flags = ("T" if f else "F" for f in fixed.tolist())
    species = ("W" if f else "G" for f in fixed.tolist())
    return "".join(f"{s} {a} {b} {c} {d} {f}\n" for s, a, b, c, d, f in
                   zip(species, x, y, z, r, flags, strict=True))


def _quote(text):
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


def _key(key):
    return key if _BARE_KEY.match(key) else _quote(key)


def _value(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bool):
        return "T" if v else "F"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    return _quote(str(v))


def read_extxyz(path, *, frame=-1, grains=None, gravity=None, periodic=None,
                fixed_species=(), comm=None) -> Packing:
    """Read one frame of an extended XYZ file.

    The comment line must have ``Lattice`` (an orthogonal box, diagonal
    lattice vectors; an ``Origin="x y z"`` is subtracted) and ``Properties``
    with ``pos:R:3`` and ``radius:R:1``; ``fixed:L:1`` marks wall grains.
    ``pbc`` gives the periodic axes (extxyz default: all periodic). Keys
    written by :func:`write_extxyz` (``gravity``, ``grains_*``, ``meta_*``)
    give gravity, the material and the metadata; other keys are ignored.

    Parameters
    ----------
    path : str or path-like
        The file, in m (``.gz`` compressed allowed).
    frame : int
        Index of the frame (Python-style; default the last).
    grains : Grains, optional
        Material; overrides the file's ``grains_*`` keys (default: the file's,
        else ``Grains()``).
    gravity : array_like, shape (3,), optional
        Overrides the file's ``gravity`` (default: the file's, else (0, 0, -9.8)).
    periodic : sequence of 3 bool, optional
        Overrides the file's ``pbc``.
    fixed_species : sequence of str
        Species whose grains are also fixed (for files without a ``fixed`` column).
    comm : mpi4py communicator, optional
        Rank 0 reads and broadcasts. Collective on comm.

    Returns
    -------
    Packing
        In file order; equal to the written one for files of :func:`write_extxyz`.

    Raises
    ------
    PackingFileError
        Malformed file: names the file, the line and what was expected.
    InputError
        Non-orthogonal lattice, missing columns, no such frame, grains outside
        the box.
    """
    return _on_root(comm, lambda: _read_extxyz(
        Path(path), frame=frame, grains=grains, gravity=gravity,
        periodic=None if periodic is None else _periodic_arg(periodic, None),
        fixed_species=tuple(fixed_species)))


def _read_extxyz(path, *, frame, grains, gravity, periodic, fixed_species):
    lines = _read_lines(path)
    starts, i = [], 0
    while i < len(lines):
        n = _number(path, i + 1, lines[i].strip(), int, "the number of atoms of a frame")
        if n <= 0:
            raise InputError(f"{path}, line {i + 1}: frame {len(starts)} has {n} atoms")
        if i + 2 + n > len(lines):
            raise _malformed(path, len(lines) + 1, f"{n} atom lines for the frame that begins on "
                             f"line {i + 1} (the frame is truncated)", None)
        starts.append(i)
        i += n + 2
    if not starts:
        raise PackingFileError(f"{path} is empty; expected an extended XYZ file")
    try:
        i = starts[frame]
    except (IndexError, TypeError):
        raise InputError(f"{path}: no frame {frame!r}; the file has {len(starts)} "
                         f"frame(s)") from None
    n = int(lines[i].strip())
    comment_no = i + 2
    info = _parse_comment(path, comment_no, lines[i + 1])
    lower = {k.lower(): k for k in info}

    def get(key):
        return info[lower[key]][0] if key in lower else None

    # box
    if get("lattice") is None:
        raise InputError(f"{path}, line {comment_no}: no Lattice key; the box is needed")
    lattice = [_number(path, comment_no, t, float, "9 numbers in Lattice")
               for t in get("lattice").split()]
    if len(lattice) != 9:
        raise _malformed(path, comment_no, "9 numbers in Lattice", get("lattice"))
    cell = np.array(lattice).reshape(3, 3)
    if np.any(cell[~np.eye(3, dtype=bool)] != 0):
        raise InputError(f"{path}, line {comment_no}: Lattice {cell.tolist()} is not "
                         f"orthogonal; only boxes with diagonal lattice vectors are supported")
    box = np.diag(cell).copy()
    origin = np.zeros(3)
    if get("origin") is not None:
        origin = _floats(path, comment_no, get("origin"), 3, "Origin")

    # columns
    props = get("properties") or "species:S:1:pos:R:3"
    fields = props.split(":")
    if len(fields) % 3:
        raise _malformed(path, comment_no, "Properties as name:type:count triples", props)
    spans, ncols = {}, 0
    for k in range(0, len(fields), 3):
        name, kind, count = fields[k], fields[k + 1], fields[k + 2]
        count = _number(path, comment_no, count, int, f"a column count for property {name!r}")
        if kind not in "SRIL" or len(kind) != 1 or count <= 0:
            raise _malformed(path, comment_no, f"a type S, R, I or L and a positive count for "
                             f"property {name!r}", f"{kind}:{count}")
        spans[name.lower()] = (ncols, count, kind)
        ncols += count
    for name, count in (("pos", 3), ("radius", 1)):
        if name not in spans or spans[name][1] != count or spans[name][2] != "R":
            raise InputError(f"{path}, line {comment_no}: Properties={props} lacks "
                             f"{name}:R:{count}, needed for a packing")
    first = i + 3
    table = _table(path, lines[i + 2:i + 2 + n], first, ncols,
                   f"an atom line with {ncols} values ({props})")

    def cols(name, kind):
        j, count, _ = spans[name]
        return np.stack([_column(path, table, j + c, kind, first, f"a number for {name}")
                         for c in range(count)], axis=1)

    positions = cols("pos", float) - origin
    radii = cols("radius", float)[:, 0]
    fixed = np.zeros(n, dtype=bool)
    if "fixed" in spans:
        j, count, kind = spans["fixed"]
        if count != 1 or kind not in "LI":
            raise InputError(f"{path}, line {comment_no}: property fixed must be fixed:L:1")
        fixed = _logical(path, table[:, j], first)
    if fixed_species:
        if "species" not in spans:
            raise InputError(f"{path}, line {comment_no}: fixed_species given but the file has "
                             f"no species column")
        fixed |= np.isin(table[:, spans["species"][0]], fixed_species)

    # periodicity, gravity, material, metadata
    if periodic is None:
        pbc = get("pbc")
        if pbc is None:
            periodic = np.ones(3, dtype=bool)
        else:
            flags = pbc.split()
            if len(flags) != 3 or not set(flags) <= set(_TRUE + _FALSE):
                raise _malformed(path, comment_no, 'pbc="T T F" (three of T/F)', pbc)
            periodic = np.array([f in _TRUE for f in flags])
    if gravity is None:
        g = get("gravity")
        gravity = _DEFAULT_GRAVITY if g is None else _floats(path, comment_no, g, 3, "gravity")
    if grains is None:
        given = {name: _number(path, comment_no, info[key][0], float, f"a number for {key}")
                 for key, name in _GRAIN_KEYS.items() if key in info}
        grains = Grains(**given)
    metadata = {}
    for key, (value, quoted) in info.items():
        if key.startswith(_META_PREFIX):
            metadata[key[len(_META_PREFIX):]] = value if quoted else _scalar(path, comment_no,
                                                                             key, value)
    positions = _wrap(positions, box, periodic)
    try:
        return Packing(positions=positions, radii=radii, fixed=fixed, box=box, periodic=periodic,
                       gravity=gravity, grains=grains, metadata=metadata)
    except InputError as exc:
        raise InputError(f"{path}: {exc} (grain i is on line {first} + i)") from None


def _floats(path, lineno, text, count, key):
    values = [_number(path, lineno, t, float, f"{count} numbers in {key}") for t in text.split()]
    if len(values) != count:
        raise _malformed(path, lineno, f"{count} numbers in {key}", text)
    return np.array(values)


def _logical(path, tokens, first):
    is_true = np.isin(tokens, _TRUE + ("1",))
    bad = ~(is_true | np.isin(tokens, _FALSE + ("0",)))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise _malformed(path, first + k, "T or F in the fixed column", tokens[k])
    return is_true


def _scalar(path, lineno, key, text):
    """An unquoted value: bool (T/F), int, or float."""
    if text in ("T", "F"):
        return text == "T"
    if _INT.match(text):
        return int(text)
    return _number(path, lineno, text, float, f"T, F, an integer, a number or a quoted string "
                   f"for {key}")


def _parse_comment(path, lineno, line):
    """Parse the ``key=value`` pairs of an extxyz comment line.

    Values (and keys) may be double-quoted, with backslash escapes; a bare key
    means ``key=T``. Returns {key: (value, quoted)}.
    """
    info, pos, n = {}, 0, len(line)

    def token(pos, stop):
        if pos < n and line[pos] == '"':
            out, pos = [], pos + 1
            while pos < n and line[pos] != '"':
                if line[pos] == "\\" and pos + 1 < n:
                    pos += 1
                    out.append("\n" if line[pos] == "n" else line[pos])
                else:
                    out.append(line[pos])
                pos += 1
            if pos >= n:
                raise _malformed(path, lineno, "a closing double quote", line)
            return "".join(out), pos + 1, True
        start = pos
        while pos < n and not line[pos].isspace() and line[pos] not in stop:
            pos += 1
        return line[start:pos], pos, False

    while True:
        while pos < n and line[pos].isspace():
            pos += 1
        if pos >= n:
            return info
        key, pos, _ = token(pos, "=")
        if not key:
            raise _malformed(path, lineno, f"a key=value pair at column {pos + 1}", line)
        if pos < n and line[pos] == "=":
            value, pos, quoted = token(pos + 1, "")
        else:
            value, quoted = "T", False
        info[key] = (value, quoted)


# =============================================================================
# VTK PolyData
# =============================================================================

_VTK_TYPES = {np.dtype("<f8"): "Float64", np.dtype("<i4"): "Int32", np.dtype("<i8"): "Int64",
              np.dtype("<u1"): "UInt8"}


def write_vtp(packing, path, *, binary=True, comm=None) -> None:
    """Write ``packing`` as a VTK XML PolyData file (``.vtp``) for ParaView, atomically.

    One vertex per grain at its centre, with point data ``radius`` (Float64,
    m), ``fixed`` (Int32, 1 for wall grains) and ``id`` (Int64, the grain
    index), and field data ``box`` (3 Float64, m), ``periodic`` (3 UInt8) and
    ``gravity`` (3 Float64, m/s^2). In ParaView, show the spheres with a
    Glyph filter (Sphere, scale by ``radius``, scale factor 2) or the Point
    Gaussian representation (scale by ``radius``).

    Parameters
    ----------
    packing : Packing
    path : str or path-like
        Target file.
    binary : bool
        True: base64-encoded little-endian arrays with a UInt64 byte-count
        header (``format="binary"``); False: ASCII with ``repr`` floats. Both
        are exact.
    comm : mpi4py communicator, optional
        Only rank 0 writes. Collective on comm.
    """
    _check_packing(packing)
    _on_root(comm, lambda: _atomic_write(path, _vtp_chunks(packing, binary)))


def _vtp_chunks(packing, binary):
    """The VTK XML PolyData text of ``packing`` as a sequence of strings."""
    n = packing.n_grains
    ids = np.arange(n, dtype="<i8")

    def array(name, values, components=1, tuples=None):
        values = np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("<"))
        attrs = f'type="{_VTK_TYPES[values.dtype]}"'
        if name:
            attrs += f' Name="{name}"'
        if components > 1:
            attrs += f' NumberOfComponents="{components}"'
        if tuples is not None:
            attrs += f' NumberOfTuples="{tuples}"'
        flat = values.ravel()
        if binary:
            raw = np.array([flat.nbytes], dtype="<u8").tobytes() + flat.tobytes()
            body = base64.b64encode(raw).decode("ascii")
            fmt = "binary"
        else:
            body = " ".join(map(repr if flat.dtype.kind == "f" else str, flat.tolist()))
            fmt = "ascii"
        return f'        <DataArray {attrs} format="{fmt}">\n{body}\n        </DataArray>\n'

    yield ('<?xml version="1.0"?>\n'
           f"<!-- granslepc {__version__} packing: {n} grains, {packing.n_fixed} fixed -->\n"
           '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
           'header_type="UInt64">\n  <PolyData>\n    <FieldData>\n')
    yield array("box", packing.box.astype("<f8"), 3, 1)
    yield array("periodic", packing.periodic.astype("<u1"), 3, 1)
    yield array("gravity", packing.gravity.astype("<f8"), 3, 1)
    yield (f'    </FieldData>\n    <Piece NumberOfPoints="{n}" NumberOfVerts="{n}" '
           'NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="0">\n'
           '      <PointData Scalars="radius">\n')
    yield array("radius", packing.radii.astype("<f8"))
    yield array("fixed", packing.fixed.astype("<i4"))
    yield array("id", ids)
    yield "      </PointData>\n      <Points>\n"
    yield array("", packing.positions.astype("<f8"), 3)
    yield "      </Points>\n      <Verts>\n"
    yield array("connectivity", ids)
    yield array("offsets", ids + 1)
    yield "      </Verts>\n    </Piece>\n  </PolyData>\n</VTKFile>\n"
