"""Packings with known answers, shared by the tests and the benchmarks.

Each factory returns a :class:`Case`: the packing plus what is known exactly
about it (PHYSICS.md section 7). All are pure numpy, no DEM needed.

- :func:`grain_on_wall`: one grain resting on a wall grain under gravity, with
  the Hertz overlap that balances its weight; k = Hertz tangent stiffness at
  F_n = m g.
- :func:`column_lattice`: simple-cubic columns on a wall layer with one
  uniform prescribed overlap; frictionless, the z motion of every column is the
  chain of N masses and springs with omega_n = 2 sqrt(k/m) sin((2n-1) pi / (2(2N+1))).
- :func:`synthetic_packing`: a jammed-like packing of any size (a jittered fcc
  lattice with polydisperse radii, about half the neighbour pairs touching),
  for benchmarks and generic property tests.
- :func:`pair_through_two_images`: two grains in a box barely wider than two
  diameters, touching on both sides (two contacts between one pair).
- :func:`rattler_packing`: a rigid fcc block with grains added that must be
  removed as rattlers (zero contacts, a two-contact bridge, a grain balanced on
  it, a floating tetrahedron), per friction model.

The shipped packings (:mod:`granslepc.data`) and their problems, for the mode tests:
:class:`Shipped` builds them (each once per instance; the test suite keeps one
instance per session, ``tests/conftest.py``), and the exact references:
:func:`exact_proportional` (PHYSICS.md 5), :func:`reference_error` (of dense
eigh frequencies) and :func:`match` (one-to-one nearest roots).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from .data import DIRECTORY
from .grains import Grains
from .packing import Packing

#: The paper's grains (the default material of every factory).
DEFAULT_GRAINS = Grains()

__all__ = ["Case", "DEFAULT_GRAINS", "hertz_overlap", "tangent_stiffness", "chain_frequencies",
           "chain_effective_mass",
           "grain_on_wall", "column_lattice", "synthetic_packing", "rattler_packing",
           "pair_through_two_images", "Shipped", "DATA", "EPS", "match", "exact_proportional",
           "reference_error"]

#: The shipped packings (granslepc/data/packing_N14.h5, packing_N400.h5).
DATA = DIRECTORY
EPS = np.finfo(float).eps


@dataclass(frozen=True, eq=False)
class Case:
    """A packing and its exact answers (SI; keys depend on the factory)."""

    packing: Packing
    expected: MappingProxyType = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "expected", MappingProxyType(dict(self.expected)))


def hertz_overlap(force, radius, grains=DEFAULT_GRAINS):
    """Overlap delta (m) at which two equal grains of ``radius`` press with ``force`` (N).

    Inverts F = (4/3) E* sqrt(R*) delta^{3/2}, R* = radius / 2.
    """
    rstar = radius / 2.0
    return (3.0 * force / (4.0 * grains.effective_young * np.sqrt(rstar))) ** (2.0 / 3.0)


def tangent_stiffness(delta, radius, grains=DEFAULT_GRAINS):
    """(k_n, k_t) = (2 E* a, 8 G* a), a = sqrt(R* delta), of two equal grains, in N/m."""
    a = np.sqrt(radius / 2.0 * delta)
    return 2.0 * grains.effective_young * a, 8.0 * grains.effective_shear * a


def chain_frequencies(n, k, m):
    """Chain frequencies (rad/s): n masses m, springs k, wall below, top free.

    omega_j = 2 sqrt(k/m) sin((2j - 1) pi / (2 (2n + 1))), j = 1..n (PHYSICS.md 7.2).
    """
    j = np.arange(1, n + 1)
    return 2.0 * np.sqrt(k / m) * np.sin((2 * j - 1) * np.pi / (2 * (2 * n + 1)))


def chain_effective_mass(n, k, m, omega, xi=0.0, c=None):
    """Effective mass (kg) of the chain of :func:`chain_frequencies` on a shaken wall.

    n masses m joined by springs k with dashpots c (default xi k: B = xi K,
    proportional), the lowest spring on the wall moving W e^{-i omega t}, top
    free. ``k`` and ``c`` may be arrays (n,), spring by spring from the wall up.
    With k_c = k - i omega c and D the dynamic stiffness F = D W of the stack
    above a spring's lower end, D_top = 0 and, going down one mass,
    D <- k_c (D - m omega^2) / (k_c + D - m omega^2); M~ = -D / omega^2
    (= n m at omega = 0). n = 1 is the grain on the wall (PHYSICS.md 7.1):
    M~ = m k_c / (k_c - m omega^2).
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    k = np.broadcast_to(np.asarray(k, dtype=float), (int(n),))
    c = xi * k if c is None else np.broadcast_to(np.asarray(c, dtype=float), (int(n),))
    inertia = m * w * w
    D = np.zeros(w.shape, complex)
    for i in range(int(n) - 1, -1, -1):
        kc = k[i] - 1j * w * c[i]
        D = kc * (D - inertia) / (kc + D - inertia)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(w == 0, n * m, -D / np.where(w == 0, 1.0, w * w))
    return out if np.ndim(omega) else complex(out[0])


def grain_on_wall(grains=DEFAULT_GRAINS, gravity=9.8) -> Case:
    """One mobile grain resting on one wall grain, overlap set by its weight.

    Expected: ``k`` (N/m, Hertz tangent stiffness at F_n = m g), ``k_t``,
    ``omega`` = sqrt(k/m) (rad/s), ``mass``, ``overlap``.
    """
    R = grains.radius
    m = float(grains.mass())
    delta = hertz_overlap(m * gravity, R, grains)
    L = 6.0 * R  # wide enough for the DEM's neighbour list (> 2 (2R + skin))
    pos = [[L / 2, L / 2, R], [L / 2, L / 2, 3 * R - delta]]
    packing = Packing(positions=pos, radii=[R, R], fixed=[True, False], box=[L, L, 6 * R],
                      gravity=[0.0, 0.0, -gravity], grains=grains,
                      metadata={"case": "grain_on_wall"})
    k, kt = tangent_stiffness(delta, R, grains)
    return Case(packing, {"k": k, "k_t": kt, "omega": float(np.sqrt(k / m)), "mass": m,
                          "overlap": delta})


def column_lattice(n_layers, columns=(2, 2), overlap=1e-6, lateral_contacts=False,
                   grains=DEFAULT_GRAINS) -> Case:
    """Simple-cubic columns standing on a wall layer, one uniform overlap everywhere.

    Parameters
    ----------
    n_layers : int
        Mobile grains per column (the chain length N).
    columns : (int, int)
        Columns along x and y (laterally periodic box).
    overlap : float
        Overlap of every vertical contact, as a fraction of R.
    lateral_contacts : bool
        If True, neighbouring columns touch with the same overlap (a simple
        cubic lattice, needs at least 3 columns per axis); else they are 3 R
        apart (independent columns).
    grains : Grains

    Expected: ``k`` (N/m), ``mass``, ``omega`` (the N chain frequencies, rad/s),
    ``overlap`` (m). Gravity is zero: the overlaps are prescribed, not balanced.
    """
    R = grains.radius
    delta = overlap * R
    d = 2 * R - delta
    nx, ny = columns
    if lateral_contacts and min(nx, ny) < 3:
        raise ValueError("lateral contacts need at least 3 columns per axis")
    a = d if lateral_contacts else 3.0 * R
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(n_layers + 1), indexing="ij")
    pos = np.stack([(ix.ravel() + 0.5) * a, (iy.ravel() + 0.5) * a, R + iz.ravel() * d], axis=1)
    fixed = iz.ravel() == 0
    box = [nx * a, ny * a, 2 * R + n_layers * d + 2 * R]
    packing = Packing(positions=pos, radii=np.full(len(pos), R), fixed=fixed, box=box,
                      gravity=[0.0, 0.0, 0.0], grains=grains,
                      metadata={"case": "column_lattice", "n_layers": int(n_layers)})
    k, kt = tangent_stiffness(delta, R, grains)
    m = float(grains.mass())
    return Case(packing, {"k": k, "k_t": kt, "mass": m, "overlap": delta,
                          "omega": chain_frequencies(n_layers, k, m)})


def _fcc_sites(m, layers):
    """Integer fcc sites (x, y, z), x + y + z even, 0 <= x, y < 2m, 0 <= z < layers."""
    x, y, z = np.meshgrid(np.arange(2 * m), np.arange(2 * m), np.arange(layers), indexing="ij")
    sites = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return sites[sites.sum(axis=1) % 2 == 0]


def synthetic_packing(n_grains, seed=0, polydispersity=0.01, jitter=0.002, compression=0.002,
                      grains=DEFAULT_GRAINS, wall_layers=1) -> Case:
    """A jammed-like packing of about ``n_grains`` grains, fast to make at any size.

    A laterally periodic fcc lattice (nearest-neighbour distance
    2R (1 - compression)) whose radii are drawn uniformly in R (1 +- polydispersity)
    and whose sites are jittered by ``jitter * R``: most neighbour pairs overlap (by
    up to ~2 (polydispersity + compression) R), a mean coordination of about 8,
    with a few rattlers, like a jammed packing. The lowest ``wall_layers``
    layers are walls. Not in force balance (a stand-in for assembly
    benchmarks and property tests).

    Expected: ``n_mobile``.
    """
    rng = np.random.default_rng(seed)
    R = grains.radius
    # m x m fcc cells laterally, about as many layers as lateral sites
    m = max(2, int(round((n_grains / 2.0) ** (1.0 / 3.0) / 2)) or 2)
    layers = max(wall_layers + 1, int(round(n_grains / (2 * m * m))))
    sites = _fcc_sites(m, layers)
    s = np.sqrt(2.0) * R * (1 - compression)  # half the cubic constant: nn distance 2R(1 - c)
    pos = (sites + 0.5) * s
    pos[:, 2] = R * (1 + 2 * polydispersity) + sites[:, 2] * s
    pos += rng.uniform(-jitter, jitter, pos.shape) * R
    radii = R * (1.0 + rng.uniform(-polydispersity, polydispersity, len(pos)))
    fixed = sites[:, 2] < wall_layers
    box = [2 * m * s, 2 * m * s, pos[:, 2].max() + 2 * R]
    pos[:, :2] %= box[0]
    packing = Packing(positions=pos, radii=radii, fixed=fixed, box=box, grains=grains,
                      metadata={"case": "synthetic", "seed": int(seed)})
    return Case(packing, {"n_mobile": int((~fixed).sum())})


def rattler_packing(grains=DEFAULT_GRAINS, overlap=1e-4) -> Case:
    """An fcc block with known rattlers added on and above it.

    The block (2 x 2 cubic cells laterally, 4 layers of which the lowest is the
    wall, every nearest-neighbour pair touching with ``overlap`` R) is rigid
    with or without friction. Added grains:

    - ``zero``: floats high above, no contact;
    - ``bridge``: sits on two touching top-layer grains (2 contacts + 1 from ``top``);
    - ``top``: balanced on ``bridge`` only (1 contact);
    - ``tetra``: a floating tetrahedron of 4 mutually touching grains (3 contacts
      each, no path to a wall).

    Expected: ``rattlers_slip`` and ``rattlers_stick`` (sorted packing indices
    that must be removed; ``bridge`` goes only after ``top``, a cascade), and the
    indices ``bridge``, ``top``, ``zero`` and ``tetra`` of the added grains.
    """
    R = grains.radius
    d = 2 * R * (1 - overlap / 2)  # centre distance: overlap * R
    s = d / np.sqrt(2.0)
    layers = 4
    sites = _fcc_sites(2, layers)
    pos = [(sites + 0.5) * s]
    pos[0][:, 2] = R + sites[:, 2] * s
    top_z = R + (layers - 1) * s
    top = sites[:, 2] == layers - 1
    i0 = int(np.flatnonzero(top & (sites[:, 0] == 0) & (sites[:, 1] == 1))[0])
    p0 = pos[0][i0]
    # the in-plane neighbour at (+1, +1) in site units: distance s sqrt(2) = d
    h = np.sqrt(3.0) / 2.0 * d
    bridge = p0 + [s / 2, s / 2, h]
    top_grain = bridge + [0.0, 0.0, d]
    zero = np.array([2 * s, 2 * s, top_z + 6 * R])
    tet_c = np.array([2 * s, 2 * s, top_z + 12 * R])
    e = d / np.sqrt(8.0)  # tetrahedron with edge d: vertices (+-e, +-e, +-e), even parity
    tetra = tet_c + e * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    extra = np.vstack([bridge, top_grain, zero, tetra])
    allpos = np.vstack([pos[0], extra])
    n0 = len(pos[0])
    ib, it, iz = n0, n0 + 1, n0 + 2
    itet = list(range(n0 + 3, n0 + 7))
    box = [4 * s, 4 * s, tet_c[2] + 4 * R]
    fixed = np.zeros(len(allpos), dtype=bool)
    fixed[:n0] = sites[:, 2] == 0
    packing = Packing(positions=allpos, radii=np.full(len(allpos), R), fixed=fixed, box=box,
                      grains=grains, metadata={"case": "rattlers"})
    expected = sorted([ib, it, iz, *itet])
    return Case(packing, {"rattlers_slip": np.array(expected), "rattlers_stick": np.array(expected),
                          "bridge": ib, "top": it, "zero": iz, "tetra": np.array(itet)})


def pair_through_two_images(grains=DEFAULT_GRAINS, gap=2e-6) -> Case:
    """Two mobile grains along x in a periodic box of 4 R - ``gap``: they touch twice.

    The centres are L/2 apart, so the pair touches directly and through the
    periodic image, each contact with overlap ``gap / 2`` (m) along the x axis.
    No walls and no gravity. Expected: ``n_contacts`` (2), ``overlap`` (m).
    """
    R = grains.radius
    L = 4 * R - gap
    packing = Packing(positions=[[R, 0.5 * L, R], [R + L / 2, 0.5 * L, R]], radii=[R, R],
                      fixed=[False, False], box=[L, L, 4 * R], gravity=[0.0, 0.0, 0.0],
                      grains=grains, metadata={"case": "pair_through_two_images"})
    return Case(packing, {"n_contacts": 2, "overlap": gap / 2})


class Shipped:
    """The shipped packings, their linear models and problems, each built once per instance.

    ``packing(n)``, ``model(n, friction)`` (contact damping, xi = 0; no grain of the
    shipped packings is a rattler, checked), ``problem(n, friction, damping, xi)``
    (xi in s) and ``undamped(n, friction)`` (every omega_n0 in problem units,
    ascending, from a dense eigh of (K, M)). Collective on COMM_WORLD.
    """

    def __init__(self, data=DATA):
        self._data = Path(data)
        self._store = {}

    def _once(self, key, build):
        if key not in self._store:
            self._store[key] = build()
        return self._store[key]

    def packing(self, n):
        """The shipped packing of n grains."""
        path = self._data / f"packing_N{n}.h5"
        if not path.exists():
            raise FileNotFoundError(f"{path} is not shipped")
        return self._once(("packing", n), lambda: Packing.load(str(path)))

    def model(self, n, friction):
        """Its linear model (contact damping, xi = 0)."""
        from .model import Damping, LinearModel

        def build():
            m = LinearModel.from_packing(self.packing(n), friction=friction,
                                         damping=Damping("contact", 0.0))
            assert m.n_grains == n, f"rattlers removed from the shipped N = {n} packing"
            return m

        return self._once(("model", n, friction), build)

    def problem(self, n, friction, damping="contact", xi=0.0):
        """QuadraticEigenproblem of a shipped packing with damping (xi in s)."""
        from .model import Damping
        from .problem import QuadraticEigenproblem
        m = self.model(n, friction).with_damping(Damping(damping, xi))
        return QuadraticEigenproblem.from_model(m)

    def undamped(self, n, friction):
        """omega_n0 (problem units), ascending, from a dense eigh of (K, M)."""
        return self._once(("undamped", n, friction),
                          lambda: self.problem(n, friction).undamped_frequencies())


def match(found, exact):
    """Index of the nearest found eigenvalue for each exact one; asserts one-to-one."""
    found, exact = np.asarray(found), np.asarray(exact)
    assert len(found) == len(exact), (len(found), len(exact))
    d = np.abs(exact[:, None] - found[None, :])
    idx = np.argmin(d, axis=1)
    assert len(np.unique(idx)) == len(idx), "two exact roots matched the same computed one"
    return idx


def exact_proportional(w0, xi):
    """PHYSICS.md 5: both roots of omega^2 + i xi w0^2 omega - w0^2 = 0 per w0 (problem units)."""
    w0 = np.asarray(w0, float)
    disc = 1 - (xi * w0 / 2) ** 2
    under = disc >= 0
    plus = np.where(under, -1j * xi * w0**2 / 2 + w0 * np.sqrt(np.abs(disc)),
                    -1j * (xi * w0**2 / 2 - w0 * np.sqrt(np.abs(disc))))
    minus = np.where(under, -1j * xi * w0**2 / 2 - w0 * np.sqrt(np.abs(disc)),
                     -1j * (xi * w0**2 / 2 + w0 * np.sqrt(np.abs(disc))))
    return plus, minus


def reference_error(w0):
    """Relative error of omega_n0 from eigh.

    The absolute error of w0^2 ~ n eps ||K|| / m gives
    |d w0| / w0 <= n eps (w0_max / w0)^2 / 2 (with a factor 4 of margin).
    """
    w0 = np.asarray(w0, float)
    return 2 * len(w0) * EPS * (w0.max() / w0) ** 2
