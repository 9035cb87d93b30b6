"""Extended XYZ packing files (ASE, OVITO, libAtoms conventions), read and written exactly.

:func:`write_extxyz` writes every float with ``repr`` (the shortest string that
reads back to the same double), so :func:`read_extxyz` returns an equal
packing: nm overlaps of mm grains survive. Lengths in m.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import InputError, PackingFileError
from ..grains import Grains
from ..packing import Packing
from ._text import (
    _CHUNK,
    _DEFAULT_GRAVITY,
    _atomic_write,
    _check_packing,
    _column,
    _malformed,
    _number,
    _on_root,
    _periodic_arg,
    _read_lines,
    _table,
    _wrap,
)

__all__ = ["read_extxyz", "write_extxyz"]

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

