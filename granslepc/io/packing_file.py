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

Files are written to a temporary name in the target's directory, flushed,
fsynced and renamed over the target, so a crash never leaves a readable
half-written file under the target name.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import secrets
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .._mpi import on_root
from .._version import __version__
from ..errors import InputError, PackingFileError
from ..grains import Grains

__all__ = ["SCHEMA_VERSION", "FORMAT", "save_packing", "read_packing_fields", "atomic_path",
           "on_root"]

SCHEMA_VERSION = 1
FORMAT = "granslepc-packing"
_ARRAYS = ("box", "periodic", "gravity", "positions", "radii", "fixed")


@contextmanager
def atomic_path(path):
    """Yield a new temporary path next to ``path``; rename it onto ``path`` on success.

    The temporary file ``.<name>.<random>.part`` is created with ``O_EXCL`` and
    the usual umask-derived permissions. After the body, the file is fsynced,
    renamed onto ``path`` and the directory fsynced. On any exception the
    temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    directory = path.parent
    if not directory.is_dir():
        raise InputError(f"cannot write {path}: directory {directory} does not exist")
    while True:
        tmp = directory / f".{path.name}.{secrets.token_hex(6)}.part"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def save_packing(packing, path) -> None:
    """Write ``packing`` to the HDF5 file ``path`` atomically (see module docstring)."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["granslepc_version"] = __version__
            f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            f.attrs["n_grains"] = packing.n_grains
            f.attrs["n_fixed"] = packing.n_fixed
            g = f.create_group("grains")
            for k, v in packing.grains.to_dict().items():
                g.attrs[k] = v
            for name in _ARRAYS:
                f.create_dataset(name, data=getattr(packing, name))
            m = f.create_group("metadata")
            for k, v in packing.metadata.items():
                m.attrs[k] = v
            f.flush()
            f.attrs["complete"] = True


def read_packing_fields(path) -> dict:
    """The keyword arguments of :class:`~granslepc.Packing` stored in the file ``path``.

    This module knows the schema, not the class: :meth:`Packing.load` builds
    the packing (and broadcasts it under MPI). Raises PackingFileError for a
    missing, foreign, incomplete or damaged file.
    """
    import h5py

    path = Path(path)
    if not path.exists():
        raise PackingFileError(f"packing file {path} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise PackingFileError(f"{path} is not a readable HDF5 file ({exc})") from None
    with f:
        if f.attrs.get("format") != FORMAT:
            raise PackingFileError(f"{path} is not a granslepc packing file "
                                   f"(root attribute format={f.attrs.get('format')!r})")
        version = f.attrs.get("schema_version")
        if version != SCHEMA_VERSION:
            raise PackingFileError(f"{path} has packing schema_version {version!r}; this granslepc "
                                   f"({__version__}) reads schema_version {SCHEMA_VERSION}")
        if not f.attrs.get("complete", False):
            raise PackingFileError(f"{path} is incomplete (its write did not finish)")
        try:
            arrays = {name: f[name][()] for name in _ARRAYS}
            grains = Grains(**{k: float(f["grains"].attrs[k]) for k in Grains().to_dict()})
            meta = {k: _plain(v) for k, v in f["metadata"].attrs.items()}
        except KeyError as exc:
            raise PackingFileError(f"{path} lacks {exc} required by the packing schema") from None
        except OSError as exc:
            raise PackingFileError(f"{path} is damaged ({exc})") from None
    return {"grains": grains, "metadata": meta, **arrays}


def _plain(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v
