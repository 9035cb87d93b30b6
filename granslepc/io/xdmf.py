"""Packings and mode shapes for ParaView: XDMF (XML) with its data in an HDF5 file.

:func:`write_mode_shapes` writes ``NAME.xdmf`` and ``NAME.h5`` side by side.
Open the ``.xdmf`` in ParaView (XDMF reader): one point per grain, with

- point data ``radius`` (m), ``fixed`` (1 for wall grains, 0 otherwise), ``id``;
- for each exported mode k, the point vectors ``mode_k_re`` and ``mode_k_im``:
  the real and imaginary parts of the grains' translations in that mode
  (``LinearModel.to_grains``), scaled so that the largest translation has the
  length of the mean grain radius (a mode's amplitude is arbitrary); zero on
  wall grains and removed rattlers. ``Glyph`` by ``radius`` draws the grains,
  ``Warp By Vector`` with ``mode_k_re`` shows the mode; the motion at phase
  phi is ``Re[(re + i im) e^{-i phi}] = re cos(phi) + im sin(phi)``.

Each mode's frequency (rad/s) and damping time (s) are recorded as XDMF
``Information`` elements and as attributes of the HDF5 datasets. Both files
are written atomically (the HDF5 file first).
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..errors import InputError
from .integrity import atomic_path

__all__ = ["write_mode_shapes"]


def _item(h5name, dataset, shape, kind, precision):
    dims = " ".join(str(d) for d in shape)
    return (f'<DataItem Dimensions="{dims}" NumberType="{kind}" Precision="{precision}" '
            f'Format="HDF">{h5name}:/{dataset}</DataItem>')


def write_mode_shapes(path, packing, modes=(), *, xi=None) -> tuple:
    """Write a packing and mode shapes as ``path`` (.xdmf) and its ``.h5`` data file.

    Parameters
    ----------
    path : str or Path
        The ``.xdmf`` file; the data go to the same name with suffix ``.h5``.
    packing : Packing
    modes : sequence of (omega, u)
        Each mode's complex frequency (rad/s) and the translations of every
        packing grain, (n_grains, 3) complex (zero where a grain does not move).
    xi : float, optional
        Damping time of the modes, s (recorded).

    Returns
    -------
    (Path, Path)
        The ``.xdmf`` and ``.h5`` files written.

    Raises
    ------
    InputError
        Wrong suffix, a missing directory, or a mode of the wrong shape.
    """
    import h5py

    path = Path(path)
    if path.suffix != ".xdmf":
        raise InputError(f"the export file must end in .xdmf, got {path}")
    data = path.with_suffix(".h5")
    n = packing.n_grains
    shapes = []
    for k, (omega, u) in enumerate(modes):
        u = np.asarray(u, dtype=complex)
        if u.shape != (n, 3):
            raise InputError(f"mode {k}: translations must have shape ({n}, 3), got {u.shape}")
        peak = np.max(np.linalg.norm(u, axis=1)) if n else 0.0
        if not np.isfinite(peak) or peak == 0:
            raise InputError(f"mode {k} has no finite non-zero translation to show")
        shapes.append((complex(omega), u * (float(np.mean(packing.radii)) / peak)))
    with atomic_path(data) as tmp:
        with h5py.File(tmp, "w") as f:
            f["positions"] = packing.positions
            f["radius"] = packing.radii
            f["fixed"] = packing.fixed.astype(np.int32)
            f["id"] = np.arange(n, dtype=np.int64)
            f["connectivity"] = np.arange(n, dtype=np.int64)
            for k, (omega, u) in enumerate(shapes):
                for part, values in (("re", u.real), ("im", u.imag)):
                    ds = f.create_dataset(f"mode_{k}_{part}", data=np.ascontiguousarray(values))
                    ds.attrs["omega_rad_per_s"] = omega
                    if xi is not None:
                        ds.attrs["xi_s"] = float(xi)
    h5 = data.name
    lines = ['<?xml version="1.0" ?>', '<Xdmf Version="3.0">', "  <Domain>",
             '    <Grid Name="packing" GridType="Uniform">']
    for k, (omega, _) in enumerate(shapes):
        text = f"omega = {omega.real:.12g} {omega.imag:+.12g}i rad/s" + (
            "" if xi is None else f", xi = {float(xi):.12g} s")
        lines.append(f"      <Information Name={quoteattr(f'mode_{k}')} Value={quoteattr(text)}/>")
    lines += [f'      <Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
              'NodesPerElement="1">',
              "        " + _item(h5, "connectivity", (n,), "Int", 8), "      </Topology>",
              '      <Geometry GeometryType="XYZ">',
              "        " + _item(h5, "positions", (n, 3), "Float", 8), "      </Geometry>"]
    attributes = [("radius", "Scalar", (n,), "Float", 8), ("fixed", "Scalar", (n,), "Int", 4),
                  ("id", "Scalar", (n,), "Int", 8)]
    attributes += [(f"mode_{k}_{part}", "Vector", (n, 3), "Float", 8)
                   for k in range(len(shapes)) for part in ("re", "im")]
    for name, kind, shape, number, precision in attributes:
        lines += [f'      <Attribute Name="{name}" AttributeType="{kind}" Center="Node">',
                  "        " + _item(h5, name, shape, number, precision), "      </Attribute>"]
    lines += ["    </Grid>", "  </Domain>", "</Xdmf>", ""]
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write("\n".join(lines))
    return path, data
