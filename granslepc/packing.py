"""The packing data model: where the grains are, which are walls, and the box.

A :class:`Packing` is an immutable value (its arrays are read-only). Every
stage of the pipeline (DEM, contact network, linear model) takes one.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from .errors import InputError
from .grains import Grains

__all__ = ["Packing"]


def readonly_copy(a, dtype=None) -> np.ndarray:
    """A read-only copy of ``a`` (the arrays of frozen data objects)."""
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Packing:
    """Spheres in a box, some of them fixed (the walls of the cup).

    Parameters
    ----------
    positions : array_like, shape (n_grains, 3)
        Centres in m. Along a periodic axis a centre lies in [0, L]; along a
        non-periodic axis it lies in [0, L] too (the box bounds the cup).
    radii : array_like, shape (n_grains,)
        Radii in m (polydisperse allowed).
    fixed : array_like of bool, shape (n_grains,)
        True for wall grains, whose motion is prescribed (the cup).
    box : array_like, shape (3,)
        Box edge lengths (L_x, L_y, L_z) in m; the box is [0, L_x] x [0, L_y] x [0, L_z].
    periodic : array_like of bool, shape (3,)
        Which axes are periodic. The cup is laterally periodic: (True, True, False).
    gravity : array_like, shape (3,)
        Gravitational acceleration in m/s^2 (the paper's is (0, 0, -9.8)).
    grains : Grains
        Material of the grains.
    metadata : mapping
        Free-form provenance (str, int, float or bool values), e.g. seed and protocol.

    Raises
    ------
    InputError
        If any field is invalid; the message names the field and, for per-grain
        problems, the first bad grain index.
    """

    positions: np.ndarray
    radii: np.ndarray
    fixed: np.ndarray
    box: np.ndarray
    periodic: np.ndarray = field(default_factory=lambda: np.array([True, True, False]))
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.8]))
    grains: Grains = field(default_factory=Grains)
    metadata: MappingProxyType = field(default_factory=dict)

    def __post_init__(self):
        set_ = object.__setattr__
        pos = _as_float_array("positions", self.positions)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise InputError(f"Packing.positions must have shape (n_grains, 3), got {pos.shape}")
        n = pos.shape[0]
        if n == 0:
            raise InputError("Packing is empty: positions has no grains")
        radii = _as_float_array("radii", self.radii)
        if radii.shape != (n,):
            raise InputError(f"Packing.radii must have shape ({n},) to match positions, "
                             f"got {radii.shape}")
        fixed = np.asarray(self.fixed)
        if fixed.shape != (n,):
            raise InputError(f"Packing.fixed must have shape ({n},) to match positions, "
                             f"got {fixed.shape}")
        if fixed.dtype != bool:
            if fixed.dtype.kind in "iu" and np.isin(fixed, (0, 1)).all():
                fixed = fixed.astype(bool)
            else:
                raise InputError(f"Packing.fixed must be booleans, got dtype {fixed.dtype}")
        box = _as_float_array("box", self.box)
        if box.shape != (3,):
            raise InputError(f"Packing.box must have shape (3,), got {box.shape}")
        periodic = np.asarray(self.periodic)
        if periodic.shape != (3,) or periodic.dtype != bool:
            raise InputError(f"Packing.periodic must be 3 booleans, got {self.periodic!r}")
        gravity = _as_float_array("gravity", self.gravity)
        if gravity.shape != (3,):
            raise InputError(f"Packing.gravity must have shape (3,), got {gravity.shape}")
        if not isinstance(self.grains, Grains):
            raise InputError(f"Packing.grains must be a Grains, got {type(self.grains).__name__}")

        _first_bad("positions", ~np.isfinite(pos).all(axis=1), "is not finite")
        _first_bad("radii", ~np.isfinite(radii), "is not finite")
        _first_bad("radii", radii <= 0, "is not positive")
        if not np.isfinite(box).all() or (box <= 0).any():
            raise InputError(f"Packing.box lengths must be finite and positive, got {box}")
        if not np.isfinite(gravity).all():
            raise InputError(f"Packing.gravity must be finite, got {gravity}")
        outside = ((pos < 0) | (pos > box)).any(axis=1)
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise InputError(f"grain {i} at {pos[i]} lies outside the box [0, {box}] "
                             f"({int(outside.sum())} grains outside)")
        for axis in np.flatnonzero(periodic):
            if 2.0 * radii.max() >= box[axis]:
                raise InputError(f"periodic axis {'xyz'[axis]} of length {box[axis]:g} m is not "
                                 f"longer than the largest grain diameter {2 * radii.max():g} m")
        meta = dict(self.metadata)
        for k, v in meta.items():
            if not isinstance(k, str) or not isinstance(v, (str, int, float, bool, np.generic)):
                raise InputError(f"Packing.metadata[{k!r}] must be str/int/float/bool, "
                                 f"got {type(v).__name__}")

        set_(self, "positions", readonly_copy(pos))
        set_(self, "radii", readonly_copy(radii))
        set_(self, "fixed", readonly_copy(fixed))
        set_(self, "box", readonly_copy(box))
        set_(self, "periodic", readonly_copy(periodic))
        set_(self, "gravity", readonly_copy(gravity))
        set_(self, "metadata", MappingProxyType(meta))

    # -- derived quantities ------------------------------------------------
    @property
    def n_grains(self) -> int:
        """Number of grains, walls included."""
        return self.positions.shape[0]

    @property
    def n_fixed(self) -> int:
        """Number of wall (fixed) grains."""
        return int(self.fixed.sum())

    @property
    def n_mobile(self) -> int:
        """Number of mobile grains."""
        return self.n_grains - self.n_fixed

    @property
    def masses(self) -> np.ndarray:
        """Grain masses in kg, shape (n_grains,)."""
        return self.grains.mass(self.radii)

    @property
    def packing_fraction(self) -> float:
        """Solid volume fraction.

        Along periodic axes the extent is the box length; along a non-periodic
        axis it is the extent of the grains themselves (lowest bottom to highest
        top), since the top of a settled pack is free.
        """
        extent = np.where(self.periodic, self.box,
                          (self.positions + self.radii[:, None]).max(axis=0)
                          - (self.positions - self.radii[:, None]).min(axis=0))
        return float((4.0 / 3.0 * np.pi * self.radii**3).sum() / np.prod(extent))

    def summary(self) -> str:
        """A few lines describing the packing (grains, walls, box, packing fraction, metadata)."""
        b = self.box * 1e3
        per = "".join(a for a, p in zip("xyz", self.periodic, strict=True) if p) or "none"
        r = self.radii * 1e3
        rows = [
            ("grains", f"{self.n_grains} ({self.n_mobile} mobile, {self.n_fixed} wall)"),
            ("box", f"{b[0]:.4g} x {b[1]:.4g} x {b[2]:.4g} mm, periodic: {per}"),
            ("radii", f"{r.min():.4g} .. {r.max():.4g} mm"),
            ("packing fraction", f"{self.packing_fraction:.4f}"),
            ("gravity", f"{tuple(float(g) for g in self.gravity)} m/s^2"),
            *self.metadata.items(),
        ]
        width = max(len(k) for k, _ in rows) + 2
        return "\n".join(f"{k + ':':<{width}}{v}" for k, v in rows)

    def replace(self, **changes) -> Packing:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)

    def minimum_image(self, d):
        """Apply the minimum-image convention to separation vectors ``d`` (..., 3) in m."""
        d = np.array(d, dtype=float, copy=True)
        for axis in np.flatnonzero(self.periodic):
            L = self.box[axis]
            d[..., axis] -= L * np.round(d[..., axis] / L)
        return d

    # -- files -------------------------------------------------------------
    def save(self, path) -> None:
        """Write the packing to an HDF5 file, atomically (temp file + rename).

        The root carries ``schema_version``, the granslepc version and the grain
        properties. See :mod:`granslepc.io.packing_file` for the schema.
        """
        from .io.packing_file import save_packing
        save_packing(self, path)

    @classmethod
    def load(cls, path, comm=None) -> Packing:
        """Read a packing written by :meth:`save`.

        With ``comm`` (an mpi4py communicator) rank 0 reads and broadcasts the
        packing, or the error, so all ranks return the same packing or raise
        together. Collective on comm.
        """
        from ._mpi import on_root
        from .errors import PackingFileError
        from .io.packing_file import read_packing_fields

        def read():
            fields = read_packing_fields(path)
            try:
                return cls(**fields)
            except InputError as exc:
                raise PackingFileError(f"{path} holds an invalid packing: {exc}") from None

        return read() if comm is None else on_root(comm, read)

    def __eq__(self, other):
        if not isinstance(other, Packing):
            return NotImplemented
        return (all(np.array_equal(getattr(self, f), getattr(other, f))
                    for f in ("positions", "radii", "fixed", "box", "periodic", "gravity"))
                and self.grains == other.grains and dict(self.metadata) == dict(other.metadata))

    __hash__ = None

    def __reduce__(self):
        # MappingProxyType does not pickle; rebuild from plain fields (and validate again).
        fields = {f: getattr(self, f) for f in ("positions", "radii", "fixed", "box", "periodic",
                                                 "gravity", "grains")}
        fields["metadata"] = dict(self.metadata)
        return (_rebuild, (fields,))

    def __repr__(self):
        return (f"Packing(n_grains={self.n_grains}, n_fixed={self.n_fixed}, "
                f"box={self.box.tolist()}, periodic={self.periodic.tolist()})")


def _rebuild(fields):
    return Packing(**fields)


def _as_float_array(name, value):
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"Packing.{name} must be numeric: {exc}") from None
    return a


def _first_bad(name, mask, what):
    if mask.any():
        i = int(np.flatnonzero(mask)[0])
        raise InputError(f"Packing.{name} of grain {i} {what} ({int(mask.sum())} such grains)")

