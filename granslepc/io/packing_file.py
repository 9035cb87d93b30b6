"""HDF5 packing files.

Schema (``schema_version`` 1)::

    /                      attrs: format = "granslepc-packing", schema_version = 1,
                                  granslepc_version, complete = True (written last),
                                  created (ISO time), n_grains, n_fixed
    /grains                attrs: radius, density, shear_modulus, poisson_ratio (SI)
    /box                   (3,) float64, m
    /periodic              (3,) bool
    /gravity               (3,) float64, m/s^2
    /positions             (n, 3) float64, m
    /radii                 (n,) float64, m
    /fixed                 (n,) bool
    /metadata              attrs: free-form provenance

Integrity: files are *sealed* (:mod:`granslepc.io.integrity`): the first 512
bytes (the HDF5 user block) hold the SHA-256 of the rest, checked before HDF5
parses anything, so a damaged or truncated file raises
:class:`~granslepc.errors.PackingFileError` saying so. Files written before
sealing existed (plain HDF5 from byte 0) are still read; their content
cannot be checked. :func:`seal_packing_file` seals such a file unchanged.

Files are written to a temporary name in the target's directory, flushed,
fsynced and renamed over the target, so a crash never leaves a readable
half-written file under the target name.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np

from .._mpi import on_root
from .._version import __version__
from ..errors import InputError, PackingFileError
from ..grains import Grains
from .integrity import atomic_path, open_verified, sealed_writer

__all__ = ["SCHEMA_VERSION", "FORMAT", "save_packing", "read_packing_fields",
           "seal_packing_file", "write_group", "read_group_fields", "atomic_path", "on_root"]

SCHEMA_VERSION = 1
FORMAT = "granslepc-packing"
_ARRAYS = ("box", "periodic", "gravity", "positions", "radii", "fixed")


def write_group(group, packing) -> None:
    """Write the arrays, grains and metadata of ``packing`` into the h5py ``group``.

    The layout of the schema above below ``group`` (no root attributes): the
    catalog stores its packings the same way.
    """
    g = group.create_group("grains")
    for k, v in packing.grains.to_dict().items():
        g.attrs[k] = v
    for name in _ARRAYS:
        group.create_dataset(name, data=getattr(packing, name))
    m = group.create_group("metadata")
    for k, v in packing.metadata.items():
        m.attrs[k] = v


def read_group_fields(group, where, error=PackingFileError) -> dict:
    """The keyword arguments of :class:`~granslepc.Packing` stored by :func:`write_group`.

    ``where`` names the file (and group) in messages; ``error`` is the class raised
    when something the schema requires is missing or unreadable. This module
    knows the schema, not the class.
    """
    try:
        arrays = {name: group[name][()] for name in _ARRAYS}
        grains = Grains(**{k: float(group["grains"].attrs[k]) for k in Grains().to_dict()})
        meta = {k: _plain(v) for k, v in group["metadata"].attrs.items()}
    except KeyError as exc:
        raise error(f"{where} lacks {exc} required by the packing schema") from None
    except (InputError, TypeError, ValueError) as exc:
        raise error(f"{where} holds invalid grain properties: {exc}") from None
    except Exception as exc:  # h5py: OSError, RuntimeError... on a damaged unsealed file
        raise error(f"{where} is damaged ({type(exc).__name__}: {exc})") from None
    return {"grains": grains, "metadata": meta, **arrays}


def save_packing(packing, path) -> None:
    """Write ``packing`` to the HDF5 file ``path``, sealed and atomically (module docstring)."""
    with sealed_writer(path) as f:
        f.attrs["format"] = FORMAT
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["granslepc_version"] = __version__
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        f.attrs["n_grains"] = packing.n_grains
        f.attrs["n_fixed"] = packing.n_fixed
        write_group(f, packing)
        f.flush()
        f.attrs["complete"] = True


def read_packing_fields(path) -> dict:
    """The keyword arguments of :class:`~granslepc.Packing` stored in the file ``path``.

    The seal is checked before HDF5 reads the file (module docstring).
    :meth:`Packing.load` builds the packing (and broadcasts it under MPI).
    Raises PackingFileError for a missing, foreign, incomplete, damaged or
    truncated file.
    """
    path = Path(path)
    f, _ = open_verified(path, PackingFileError, "packing file")
    with f:
        try:
            fmt = _plain(f.attrs.get("format"))
            version = _plain(f.attrs.get("schema_version"))
            complete = _plain(f.attrs.get("complete", False))
        except Exception as exc:  # unsealed damaged file: h5py fails iterating attributes
            raise PackingFileError(f"{path} is damaged ({type(exc).__name__}: {exc})") \
                from None
        if fmt != FORMAT:
            raise PackingFileError(f"{path} is not a granslepc packing file "
                                   f"(root attribute format={fmt!r})")
        if version != SCHEMA_VERSION:
            raise PackingFileError(f"{path} has packing schema_version {version!r}; this granslepc "
                                   f"({__version__}) reads schema_version {SCHEMA_VERSION}")
        if complete is not True:
            raise PackingFileError(f"{path} is incomplete (its write did not finish)")
        return read_group_fields(f, path)


def seal_packing_file(source, target) -> None:
    """Copy the unsealed packing file ``source`` to a sealed ``target``, content unchanged.

    Every group, dataset and attribute is copied as stored (``created`` and
    ``granslepc_version`` included), then compared with the original: values,
    dtypes and shapes must be identical, else nothing is written.

    Raises
    ------
    PackingFileError
        ``source`` is not a readable packing file, or the copy differs.
    """
    import h5py

    read_packing_fields(source)  # a valid packing file, sealed or not
    with h5py.File(source, "r") as src:
        with sealed_writer(target) as dst:
            for k, v in src.attrs.items():
                dst.attrs[k] = v
            for name in src:
                src.copy(src[name], dst, name=name)
            different = _differences(src, dst)
            if different:
                raise PackingFileError(f"sealing {source}: the copy differs in {different}")


def _differences(a, b, prefix="/") -> list:
    """Names of the objects and attributes that differ between h5py groups ``a`` and ``b``."""
    import h5py

    out = []
    if set(a.attrs) != set(b.attrs) or set(a) != set(b):
        return [prefix]
    for k in a.attrs:
        x, y = a.attrs[k], b.attrs[k]
        if type(x) is not type(y) or np.asarray(x).tobytes() != np.asarray(y).tobytes():
            out.append(f"{prefix}@{k}")
    for name in a:
        if isinstance(a[name], h5py.Group):
            out += _differences(a[name], b[name], f"{prefix}{name}/")
        else:
            x, y = a[name][()], b[name][()]
            if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
                out.append(prefix + name)
    return out


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v
