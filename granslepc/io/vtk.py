"""VTK XML PolyData (``.vtp``): a packing for ParaView, binary or ASCII, exact."""

from __future__ import annotations

import base64

import numpy as np

from .._version import __version__
from ._text import _atomic_write, _check_packing, _on_root

__all__ = ["write_vtp"]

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
