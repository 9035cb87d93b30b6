"""The packings shipped with granslepc, found from any working directory.

The files are package data (``granslepc/data/packing_N*.h5``, described in
``granslepc/data/README.md``), installed with the package by ``pip install``
whether editable or not::

    import granslepc.data
    pack = granslepc.data.packing("N400")          # a Packing
    path = granslepc.data.packing_path("N400")     # its file, for other tools
    granslepc.data.names()                         # ("N14", "N400")
"""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import InputError

__all__ = ["DIRECTORY", "names", "packing_path", "packing"]

#: The directory holding the shipped packing files.
DIRECTORY = Path(__file__).resolve().parent

_FILE = re.compile(r"packing_(N\d+)\.h5")


def names() -> tuple[str, ...]:
    """Names of the shipped packings (``"N<mobile grains>"``), smallest first."""
    found = [m.group(1) for p in DIRECTORY.iterdir() if (m := _FILE.fullmatch(p.name))]
    return tuple(sorted(found, key=lambda s: int(s[1:])))


def packing_path(name: str) -> Path:
    """Absolute path of the shipped packing ``name`` (e.g. ``"N400"``).

    Raises
    ------
    InputError
        If no packing of that name is shipped; the message lists those that are.
    """
    if not isinstance(name, str) or not _FILE.fullmatch(f"packing_{name}.h5"):
        raise InputError(f"a shipped packing is named like 'N400', got {name!r}; "
                         f"shipped: {', '.join(names())}")
    path = DIRECTORY / f"packing_{name}.h5"
    if not path.is_file():
        raise InputError(f"no shipped packing {name!r}; shipped: {', '.join(names())}")
    return path


def packing(name: str, comm=None):
    """The shipped packing ``name`` (e.g. ``"N400"``) as a :class:`~granslepc.Packing`.

    With ``comm`` (an mpi4py communicator) rank 0 reads and broadcasts it.
    Collective on comm.
    """
    from ..packing import Packing
    return Packing.load(packing_path(name), comm=comm)
