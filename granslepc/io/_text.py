"""Plain-text packing files: reading lines, precise error messages, atomic writing.

Shared by the LAMMPS and extended XYZ readers and by the text writers
(extended XYZ, VTK). A malformed file raises
:class:`~granslepc.errors.PackingFileError` naming the file, the 1-based line
and what was expected there.
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np

from .._mpi import on_root
from ..errors import InputError, PackingFileError
from ..packing import Packing
from .packing_file import atomic_path


def _on_root(comm, work):
    """``work()`` here when ``comm`` is None, else rank 0's result or error on every rank.

    See :func:`granslepc._mpi.on_root`. Collective on comm (when given).
    """
    return work() if comm is None else on_root(comm, work)


_DEFAULT_PERIODIC = (True, True, False)
_DEFAULT_GRAVITY = (0.0, 0.0, -9.8)

# Grains written per chunk by the text writers.
_CHUNK = 8192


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


def _periodic_arg(periodic, default):
    value = default if periodic is None else periodic
    arr = np.asarray(value)
    if arr.shape != (3,) or not (arr.dtype == bool or np.isin(arr, (0, 1)).all()):
        raise InputError(f"periodic must be 3 booleans, got {value!r}")
    return arr.astype(bool)



def _wrap(pos, box, periodic):
    """Map coordinates outside [0, L] along periodic axes back into the box."""
    pos = np.array(pos, dtype=float, copy=True)
    for axis in np.flatnonzero(periodic):
        x = pos[:, axis]
        out = (x < 0) | (x > box[axis])
        x[out] = np.mod(x[out], box[axis])
    return pos



def _check_packing(packing):
    if not isinstance(packing, Packing):
        raise InputError(f"expected a Packing, got {type(packing).__name__}")

