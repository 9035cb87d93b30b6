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

from pathlib import Path

from ..errors import InputError
from ..packing import Packing
from ._text import _check_packing, _on_root
from .extxyz import read_extxyz, write_extxyz
from .lammps import read_lammps_data, read_lammps_dump
from .vtk import write_vtp

__all__ = ["read_lammps_data", "read_lammps_dump", "read_extxyz", "write_extxyz", "write_vtp",
           "read_packing", "write_packing", "READ_FORMATS", "WRITE_FORMATS", "format_of"]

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

