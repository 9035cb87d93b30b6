"""The paper's packing protocol (Hu, Makse, Valenza, Johnson, "DEM SIMULATIONS").

1. ``insert``: random sequential insertion of non-overlapping spheres in a fully
   periodic box at a low packing fraction (``initial_packing_fraction``).
2. ``compress``: smooth uniform (affine) shrinking of the cell with Hertz
   central forces only (frictionless); after every strain step the grains are
   relaxed with FIRE to force balance. The strain steps follow a Newton-like
   rule on the mean overlap (overlap ~ P^{2/3} for Hertz) until the virial
   pressure is within ``pressure_tolerance`` of ``target_pressure``.
3. walls: the grains that cut the face z = 0 of the periodic cell (the same
   plane as z = L_z) become the fixed bottom wall; their periodic images at
   z = L_z, the top wall, are removed with the periodicity along z. If more than
   ``n_grains`` grains remain mobile the highest ones are removed, so exactly
   ``n_grains`` are mobile (the number inserted is chosen with a margin for
   this; with too few, the protocol restarts with more grains). When the
   smallest grains could pass between three touching large ones (radius ratio
   above 1:6.46) a floor of fixed small grains goes beneath this rough wall.
4. ``release``: gravity (0, 0, -9.8) m/s^2 on, frictionless FIRE relaxation
   (the stored elastic energy of the confined state is released by the
   minimiser, not ballistically).
5. ``settle``: damped Hertz-Mindlin DEM with friction ``mu`` from rest until the
   kinetic energy and the unbalanced forces are small.
6. ``polish``: final frictionless FIRE relaxation to max_i |F_i| / (m_i g) <
   ``equilibrium_tolerance``. The saved state is therefore in equilibrium with
   zero tangential spring forces, i.e. also for a fresh :class:`Simulation`
   (any mu) built from the positions alone, which is what the linear model
   assumes.

Everything is deterministic for a given seed (numpy's PCG64 generator seeded by
(seed, attempt), serial compiled kernels).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .._version import __version__
from ..errors import ConvergenceError, InputError
from ..grains import Grains
from ..packing import Packing
from .simulation import DemDamping, Simulation, _check_number

__all__ = ["generate_packing", "ProtocolSettings"]

log = logging.getLogger(__name__)

_PHI_J = 0.64  # random close packing, used to size the box
_MAX_POLYDISPERSITY = 0.9  # radius ratio (1 + p) / (1 - p) < 19
# A sphere smaller than this fraction of its neighbours passes between three of them
# touching (the inscribed radius of the throat, 2 / sqrt(3) - 1): below this radius ratio a
# rough wall of grains leaks.
_THROAT = 2.0 / math.sqrt(3.0) - 1.0
_PAPER_GRAINS = Grains()  # frozen: a safe default argument


@dataclass(frozen=True)
class ProtocolSettings:
    """Numerical settings of :func:`generate_packing` (defaults are what data/ was made with).

    Parameters
    ----------
    initial_packing_fraction : float
        Solid fraction of the random insertion (dimensionless, < 0.45).
    aspect : float
        Height / lateral length of the periodic cell before the walls are made.
    pressure_tolerance : float
        Relative tolerance on the jamming pressure.
    compression_force_tolerance : float
        FIRE tolerance of the compression, max |F_i| / (P (2 R)^2).
    release_tolerance : float
        FIRE tolerance of the release under gravity, max |F_i| / (m_i g).
    equilibrium_tolerance : float
        Final FIRE tolerance, max |F_i| / (m_i g).
    settle_steps : int
        Maximum number of damped Hertz-Mindlin time steps of the settling stage.
    settle_damping_ratio : float
        Damping ratio of the constant settling dashpots at the contact stiffness
        that carries ten grain weights.
    max_fire_steps : int
        Maximum FIRE steps per relaxation.
    max_compression_steps : int
        Maximum number of strain steps of the compression.
    """

    initial_packing_fraction: float = 0.3
    aspect: float = 1.0
    pressure_tolerance: float = 0.05
    compression_force_tolerance: float = 1e-3
    release_tolerance: float = 1e-3
    equilibrium_tolerance: float = 1e-7
    settle_steps: int = 20000
    settle_damping_ratio: float = 0.5
    max_fire_steps: int = 3000000
    max_compression_steps: int = 200

    def __post_init__(self):
        for name in ("initial_packing_fraction", "aspect", "pressure_tolerance",
                     "compression_force_tolerance", "release_tolerance",
                     "equilibrium_tolerance", "settle_damping_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"ProtocolSettings.{name} must be a finite positive number, "
                                 f"got {v!r}")
        for name in ("settle_steps", "max_fire_steps", "max_compression_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise InputError(f"ProtocolSettings.{name} must be an integer >= 0, got {v!r}")
        if self.initial_packing_fraction >= 0.45:
            raise InputError("ProtocolSettings.initial_packing_fraction must be below 0.45 "
                             f"(random insertion), got {self.initial_packing_fraction}")


def generate_packing(n_grains: int, seed: int, grains: Grains = _PAPER_GRAINS, *,
                     polydispersity: float = 0.0, target_pressure: float = 5.0e3,
                     mu: float = 0.5, progress=None,
                     settings: ProtocolSettings = ProtocolSettings()) -> Packing:
    """A settled packing of ``n_grains`` mobile grains on a fixed rough bottom wall.

    Parameters
    ----------
    n_grains : int
        Number of mobile grains after the protocol (exactly), > 0.
    seed : int
        Seed of the random insertion (>= 0). Same seed, same packing, bitwise.
    grains : Grains
        Material; ``grains.radius`` is the mean radius R in m.
    polydispersity : float
        Radii uniform in [R (1 - p), R (1 + p)], 0 <= p < 0.9: the radius ratio of the
        distribution is (1 + p) / (1 - p), e.g. p = 9/11 for 1:10. Above 1:6.46
        (p > 0.732) the smallest grains pass through the gaps of the rough wall;
        the wall then also gets a floor (see Notes).
    target_pressure : float
        Confining pressure of the frictionless jammed state, Pa; must lie in
        [1e-9, 1e-3] E* (smaller ones cannot be resolved by the compression,
        larger ones are outside the Hertz regime). The default, 5 kPa, is
        a few times the weight per area at the bottom of an N = 400 pack, so
        that releasing the confinement under gravity does not eject grains.
    mu : float
        Friction coefficient of the settling stage (inf: perfect stick).
    progress : callable or None
        ``progress(stage, fraction, message)`` with stage in insert, compress,
        release, settle, polish, done and fraction in [0, 1].
    settings : ProtocolSettings
        Numerical settings.

    Returns
    -------
    Packing
        Laterally periodic (x, y), z bounded, gravity (0, 0, -9.8) m/s^2, the
        bottom wall grains ``fixed``. ``metadata`` records seed, mu,
        target_pressure, polydispersity, the reached pressure, the numbers of
        inserted, wall (``n_wall``, of which ``n_floor`` floor), removed grains and
        rattlers, the mean coordination number
        and packing fraction of the mobile grains, the final max unbalanced force
        over weight (``max_unbalanced``, the DEM's final state;
        ``max_unbalanced_fresh``, a fresh perfect-stick Simulation of the saved
        positions) and the granslepc version.

    Notes
    -----
    The bottom wall is made of the grains cutting the plane z = 0 of the jammed
    periodic cell (a rough wall). Between three touching spheres of radius R
    passes any sphere of radius below (2/sqrt(3) - 1) R = 0.155 R, so when the
    smallest radius is below 0.155 times the largest, small grains would fall
    through the rough wall under gravity. The wall then also gets a floor
    beneath it: a square lattice of touching fixed grains of radius
    r_f <= r_min, commensurate with the periodic box, whose holes pass only
    spheres of radius below (sqrt(2) - 1) r_f < r_min. Its grains are
    ``fixed`` like the rest of the wall (``metadata["n_floor"]``, included in
    ``n_wall``).

    Raises
    ------
    InputError
        On invalid parameters, a box too small for the grains, or an unreachable
        target pressure.
    ConvergenceError
        If the compression or a relaxation does not converge.
    """
    if isinstance(n_grains, bool) or not isinstance(n_grains, (int, np.integer)) or n_grains <= 0:
        raise InputError(f"n_grains must be a positive integer, got {n_grains!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    if not isinstance(grains, Grains):
        raise InputError(f"grains must be a Grains, got {type(grains).__name__}")
    if not isinstance(settings, ProtocolSettings):
        raise InputError(f"settings must be a ProtocolSettings, got {type(settings).__name__}")
    p = _check_number("polydispersity", polydispersity)
    if p >= _MAX_POLYDISPERSITY:
        raise InputError(f"polydispersity must be below {_MAX_POLYDISPERSITY} (a radius ratio "
                         f"(1 + p) / (1 - p) below 19), got {p}")
    pt = _check_number("target_pressure", target_pressure, positive=True)
    estar = grains.effective_young
    if not 1e-9 * estar <= pt <= 1e-3 * estar:
        raise InputError(f"target_pressure {pt:.4g} Pa is unreachable: it must lie in "
                         f"[1e-9, 1e-3] E* = [{1e-9 * estar:.4g}, {1e-3 * estar:.4g}] Pa")
    mu = _check_number("mu", mu, allow_inf=True)
    if progress is not None and not callable(progress):
        raise InputError("progress must be callable(stage, fraction, message) or None")
    report = progress if progress is not None else (lambda *a: None)
    n_grains = int(n_grains)
    seed = int(seed)

    n_insert = _initial_count(n_grains, grains.radius, settings.aspect)
    for attempt in range(6):
        rng = np.random.default_rng([seed, attempt])
        radii = grains.radius * (1.0 + p * rng.uniform(-1.0, 1.0, n_insert))
        jammed, pressure = _jam(radii, rng, grains, pt, settings, report)
        split = _make_walls(jammed, n_grains)
        if split is not None:
            break
        deficit = n_grains - int((~_wall_mask(jammed)).sum())
        log.info("attempt %d: %d grains too few mobile grains, inserting more", attempt, deficit)
        n_insert += int(math.ceil(1.3 * deficit)) + 2
    else:
        raise ConvergenceError(f"could not obtain {n_grains} mobile grains in 6 attempts")
    packing, n_wall, n_removed, n_floor = split

    report("release", 0.0, "gravity on, frictionless relaxation")
    sim = Simulation(packing, mu=0.0)
    weight_inv = 1.0 / (sim.masses * np.linalg.norm(sim.gravity))
    k_floor = _hertz_stiffness(grains, sim.radii, float(sim.masses.mean()) * 9.8)
    _relax(sim, settings.release_tolerance, weight_inv, settings, k_floor, "release", report)
    report("release", 1.0, f"max |F|/mg = {sim.max_unbalanced_ratio():.3g}")

    packing = sim.to_packing()
    sim = _settle(packing, mu, settings, report)

    report("polish", 0.0, "final frictionless relaxation")
    packing = sim.to_packing()
    sim = Simulation(packing, mu=0.0)
    _relax(sim, settings.equilibrium_tolerance, weight_inv, settings, k_floor, "polish",
           report)
    final = sim.max_unbalanced_ratio()
    report("polish", 1.0, f"max |F|/mg = {final:.3g}")

    packing = sim.to_packing()
    fresh = Simulation(packing, mu=math.inf)
    z = fresh.coordination()
    mobile = ~packing.fixed
    meta = {
        "generator": "granslepc.dem.generate_packing",
        "granslepc_version": __version__,
        "seed": seed,
        "n_grains_requested": n_grains,
        "mu": mu,
        "target_pressure": pt,
        "reached_pressure": pressure,
        "polydispersity": p,
        "initial_packing_fraction": settings.initial_packing_fraction,
        "aspect": settings.aspect,
        "n_inserted": int(radii.shape[0]),
        "n_wall": n_wall,
        "n_floor": n_floor,
        "n_removed_top": n_removed,
        "n_rattlers": _count_rattlers(fresh),
        "mean_coordination": float(z[mobile].mean()),
        "packing_fraction": float(packing.packing_fraction),
        "max_unbalanced": final,
        "max_unbalanced_fresh": fresh.max_unbalanced_ratio(),
        "equilibrium_tolerance": settings.equilibrium_tolerance,
        "attempts": attempt + 1,
    }
    packing = packing.replace(metadata=meta)
    report("done", 1.0, f"{n_grains} mobile grains, {n_wall} wall grains, "
                        f"max |F|/mg = {meta['max_unbalanced_fresh']:.3g}")
    return packing


# -- stages --------------------------------------------------------------------
def _initial_count(n_mobile, radius, aspect):
    """Grains to insert so that at least ``n_mobile`` are mobile after the walls are made."""
    v = 4.0 / 3.0 * math.pi * radius**3
    n = n_mobile
    for _ in range(50):
        lateral = (n * v / (_PHI_J * aspect)) ** (1.0 / 3.0)
        n_wall = _PHI_J * lateral**2 * 2.0 * radius / v
        n = int(math.ceil(n_mobile + 1.15 * n_wall + 2 + 0.05 * n_mobile))
    return n


def _insert(radii, rng, box):
    """Random sequential insertion of spheres without overlap in a periodic box."""
    n = radii.shape[0]
    pos = np.empty((n, 3))
    order = np.argsort(-radii, kind="stable")
    placed = 0
    for i in order:
        for _ in range(400):
            cand = rng.uniform(0.0, 1.0, (64, 3)) * box
            d = cand[:, None, :] - pos[None, :placed, :]
            d -= box * np.round(d / box)
            ok = ((d**2).sum(axis=2) >= (radii[i] + radii[order[:placed]]) ** 2).all(axis=1)
            if ok.any():
                pos[placed] = cand[int(np.argmax(ok))]
                placed += 1
                break
        else:
            raise InputError(f"could not insert grain {placed + 1} of {n} without overlap: "
                             "the box is too small for the grains (lower "
                             "initial_packing_fraction)")
    out = np.empty((n, 3))
    out[order] = pos
    return out


def _hertz_stiffness(grains, radii, force):
    """Tangent stiffness 2 E* a (N/m) of a contact of two mean grains carrying ``force`` (N)."""
    rstar = 0.5 * float(radii.mean())
    estar = grains.effective_young
    delta = (force / (4.0 / 3.0 * estar * math.sqrt(rstar))) ** (2.0 / 3.0)
    return 2.0 * estar * math.sqrt(rstar * delta)


def _relax(sim, tol, fscale_inv, settings, k_floor, stage, report=None):
    first = []

    def on_chunk(steps, worst):
        # progress on a log scale from the first figure down to the tolerance
        first.append(worst)
        best = min(first)
        span = math.log(max(first[0], tol * 1.0001) / tol)
        done = math.log(max(first[0], best) / max(best, tol)) / span
        report(stage, min(1.0, max(0.0, done)), f"{steps} FIRE steps, max |F| = {worst:.3g} "
                                                f"(tolerance {tol:g})")

    # FIRE in stiffness-scaled masses: the time unit is arbitrary, 1 s
    converged, steps = sim._fire(tol, fscale_inv, settings.max_fire_steps, 1.0, k_floor,
                                 on_chunk if report is not None else None)
    if not converged:
        m = ~sim.fixed
        worst = float((np.linalg.norm(sim._F[m], axis=1) * fscale_inv[m]).max())
        raise ConvergenceError(f"{stage}: FIRE did not reach force tolerance {tol:g} in "
                               f"{steps} steps (max relative force {worst:.3g})")
    log.info("%s: FIRE converged in %d steps (%d restarts)", stage, steps, sim.fire_resets)
    return steps


def _jam(radii, rng, grains, pt, settings, report):
    """Insert and compress to the target pressure; a fully periodic Packing and its pressure."""
    aspect = settings.aspect
    v_solid = float((4.0 / 3.0 * math.pi * radii**3).sum())
    lateral = (v_solid / (settings.initial_packing_fraction * aspect)) ** (1.0 / 3.0)
    box = np.array([lateral, lateral, aspect * lateral])
    lateral_jammed = lateral * (settings.initial_packing_fraction / _PHI_J) ** (1.0 / 3.0)
    need = 2.0 * (2.0 * radii.max() + 0.2 * radii.mean())
    if min(lateral_jammed, aspect * lateral_jammed) <= need:
        raise InputError(f"the box is too small: {radii.shape[0]} grains fill a periodic cell of "
                         f"{lateral_jammed:.3g} m, which must exceed {need:.3g} m "
                         "(ask for more grains or a larger aspect)")
    report("insert", 0.0, f"{radii.shape[0]} grains")
    pos = _insert(radii, rng, box)
    report("insert", 1.0, f"{radii.shape[0]} grains at packing fraction "
                          f"{settings.initial_packing_fraction}")
    packing = Packing(positions=pos, radii=radii, fixed=np.zeros(radii.shape[0], bool), box=box,
                      periodic=np.array([True, True, True]), gravity=np.zeros(3), grains=grains)
    sim = Simulation(packing, mu=0.0, gravity=np.zeros(3))
    rmean = float(radii.mean())
    fscale = pt * (2.0 * rmean) ** 2
    fscale_inv = np.full(radii.shape[0], 1.0 / fscale)
    k_floor = _hertz_stiffness(grains, radii, 0.1 * fscale)
    strain_max = 0.01
    phi0 = settings.initial_packing_fraction
    for _ in range(settings.max_compression_steps):
        _relax(sim, settings.compression_force_tolerance, fscale_inv, settings, k_floor,
               "compress")
        pressure = sim.pressure()
        c = sim.contacts()
        phi = v_solid / float(np.prod(sim.box))
        report("compress", min(1.0, max(0.0, (phi - phi0) / (_PHI_J - phi0))),
               f"packing fraction {phi:.4f}, pressure {pressure:.4g} Pa")
        if abs(pressure / pt - 1.0) < settings.pressure_tolerance:
            return sim.to_packing(), pressure
        if pressure < 1e-3 * pt or len(c) == 0:
            strain = strain_max
        else:
            mean_overlap = float(c.overlap.mean())
            target_overlap = mean_overlap * (pt / pressure) ** (2.0 / 3.0)
            strain = (target_overlap - mean_overlap) / (2.0 * rmean)
            strain = max(-strain_max, min(strain_max, strain))
        if pressure > 1e-3 * pt and pressure > pt:
            strain_max = min(strain_max, abs(strain))
        sim._scale(1.0 - strain)
    raise ConvergenceError(f"compression did not reach the target pressure {pt:.4g} Pa in "
                           f"{settings.max_compression_steps} strain steps "
                           f"(last {pressure:.4g} Pa)")


def _wall_mask(packing):
    z = packing.positions[:, 2]
    return (z < packing.radii) | (z > packing.box[2] - packing.radii)


def _make_walls(jammed, n_mobile):
    """Bottom wall from the grains cutting z = 0; None if fewer than n_mobile remain mobile."""
    wall = _wall_mask(jammed)
    if int((~wall).sum()) < n_mobile:
        return None
    pos = np.array(jammed.positions)
    radii = np.array(jammed.radii)
    lz = jammed.box[2]
    top = pos[:, 2] > lz - radii
    pos[top & wall, 2] -= lz
    mobile = np.flatnonzero(~wall)
    extra = mobile.shape[0] - n_mobile
    keep = np.ones(pos.shape[0], bool)
    if extra > 0:
        order = mobile[np.argsort(-pos[mobile, 2], kind="stable")]
        keep[order[:extra]] = False
    pos, radii, wall = pos[keep], radii[keep], wall[keep]
    n_floor = 0
    if radii.min() < _THROAT * radii.max():
        floor, rf = _floor(jammed.box[:2], float(radii.min()), float((pos[:, 2] - radii).min()))
        n_floor = floor.shape[0]
        pos = np.vstack([pos, floor])
        radii = np.concatenate([radii, np.full(n_floor, rf)])
        wall = np.concatenate([wall, np.ones(n_floor, bool)])
    pos[:, 2] -= float((pos[:, 2] - radii).min())
    height = float((pos[:, 2] + radii).max()) + 2.0 * float(radii.max())
    box = np.array([jammed.box[0], jammed.box[1], height])
    packing = Packing(positions=pos, radii=radii, fixed=wall, box=box,
                      periodic=np.array([True, True, False]),
                      gravity=np.array([0.0, 0.0, -9.8]), grains=jammed.grains)
    return packing, int(wall.sum()), max(extra, 0), n_floor


def _floor(lateral, r_min, bottom):
    """Centres (n, 3) and radius (m) of a floor beneath a rough wall.

    A square lattice commensurate with the periodic box of lateral sizes ``lateral``
    (spacings s_x, s_y <= 2 r_min), grains of radius r_f = min(s_x, s_y) / 2 (touching
    their neighbours along the shorter spacing) whose tops touch z = ``bottom``, the
    lowest point of the rough wall. A hole of the lattice passes spheres of radius below
    sqrt(s_x^2 + s_y^2) / 2 - r_f, i.e. (sqrt(2) - 1) r_f < r_min for the square box the
    protocol makes.
    """
    lateral = np.asarray(lateral, float)
    counts = np.ceil(lateral / (2.0 * r_min)).astype(int)
    step = lateral / counts
    rf = float(step.min()) / 2.0
    ix, iy = np.meshgrid(np.arange(counts[0]), np.arange(counts[1]), indexing="ij")
    xy = np.column_stack([(ix.ravel() + 0.5) * step[0], (iy.ravel() + 0.5) * step[1]])
    return np.column_stack([xy, np.full(xy.shape[0], bottom - rf)]), rf


def _settle(packing, mu, settings, report):
    """Damped Hertz-Mindlin settling under gravity with friction mu."""
    grains = packing.grains
    m = float(grains.mass(packing.radii.mean()))
    force = 10.0 * m * 9.8
    rstar = 0.5 * float(packing.radii.mean())
    estar = grains.effective_young
    delta = (force / (4.0 / 3.0 * estar * math.sqrt(rstar))) ** (2.0 / 3.0)
    k = 2.0 * estar * math.sqrt(rstar * delta)
    c = 2.0 * settings.settle_damping_ratio * math.sqrt(0.5 * m * k)
    sim = Simulation(packing, mu=mu, damping=DemDamping.constant(c))
    weight = float((sim.masses[~sim.fixed]).sum()) * 9.8
    r = float(packing.radii.mean())
    chunk = 500
    done = 0
    ratio = sim.max_unbalanced_ratio()
    while done < settings.settle_steps:
        sim.run(steps=chunk)
        done += chunk
        ratio = sim.max_unbalanced_ratio()
        ke = sim.kinetic_energy() / (weight * r)
        report("settle", done / max(1, settings.settle_steps),
               f"t = {sim.time:.3g} s, max |F|/mg = {ratio:.3g}, KE/(W R) = {ke:.3g}")
        if ratio < 1e-4 and ke < 1e-10:
            break
    else:
        # the frictionless polish that follows relaxes what is left; say so
        log.warning("settling used its %d steps without coming to rest (max |F|/mg = %.3g, "
                    "KE/(W R) = %.3g); the final polish relaxes the rest. Raise "
                    "settle_steps to settle with friction fully", settings.settle_steps,
                    ratio, sim.kinetic_energy() / (weight * r))
    report("settle", 1.0, f"{done} steps, max |F|/mg = {ratio:.3g}")
    return sim


def _count_rattlers(sim):
    """Mobile grains whose contacts cannot hold them (fewer than 3), removed iteratively.

    Under gravity a frictionless grain in equilibrium needs three contacts whose
    normals span space; the count removes such grains and repeats, since their
    neighbours lose a contact.
    """
    c = sim.contacts()
    n = sim.n_grains
    active = np.ones(n, bool)
    mobile = ~sim.fixed
    while True:
        use = active[c.i] & active[c.j]
        z = np.bincount(c.i[use], minlength=n) + np.bincount(c.j[use], minlength=n)
        bad = active & mobile & (z < 3)
        if not bad.any():
            break
        active &= ~bad
    return int((mobile & ~active).sum())
