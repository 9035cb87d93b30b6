"""The DEM state and its time stepping: :class:`Simulation` and :class:`DemDamping`.

Spheres interact by Hertz normal forces and incremental Mindlin tangential
springs with a Coulomb cap (PHYSICS.md section 2; the formulas are in
:mod:`granslepc.dem.kernels`). Translations and rotations are integrated with
velocity Verlet; fixed grains (the walls of the cup) follow a prescribed
displacement. The force routine is also exposed as a quasi-static increment,
:meth:`Simulation.displace`, so that the linear model can be checked against
finite differences of exactly the forces the DEM integrates.

Time step (PHYSICS.md section 8)
--------------------------------
Velocity Verlet with explicit dashpots is stable for
dt < (2/omega_max)(sqrt(1+zeta^2) - zeta). omega_max^2 is bounded
(Gershgorin) by 7 max_i sum_c (k_n,c + k_t,c) / m_i over the contacts of
mobile grain i (translations and rotations, I = 2/5 m R^2), and without
friction (translations only) by 2 max_i sum_c k_n,c / m_i, with the tangent
stiffnesses k_n = 2 E* a, k_t = 8 G* a; the damping rate likewise by
gamma = 7 max_i sum_c (c_n,c + c_t,c) / m_i, zeta = gamma / (2 omega_max).
Pairs of two fixed grains are not computed at all (they never move relative
to each other, their forces cancel in the total force on the walls), so they
neither cost time nor set the step. The automatic step is ``dt_safety``
(default 0.5) times this bound, evaluated for the current contacts and, so
that new contacts stay resolved, for a reference of six contacts at the Hertz
overlap carrying ten grain weights. The bound is checked again at every
neighbour-list rebuild (a warning if the contacts outgrew dt).

Explicit dashpots (``dashpots="explicit"``, the default) make the step shrink
like 1/(xi omega_max^2) at large xi (at the paper's xi = 0.8 ms, ~0.2 ns for
its grains). ``dashpots="implicit"`` is for small vibrations about a static
state (the shaking experiment): the dashpot law is frozen into a matrix B at
the starting contacts and treated implicitly, (M + dt/2 B) factored once --
central differences with averaged-velocity damping (Newmark beta = 0,
gamma = 1/2), second order, stable for omega_max dt < 2 at any xi -- so the
step is the undamped one (current contacts only: the network is frozen) at
every xi. Contacts of the frozen network that open or slip are counted
(:meth:`Simulation.contact_events`); the walls must move rigidly. Without
friction (mu = 0) the implicit path carries no tangential history and no
rotations.

Energies
--------
kinetic (mobile grains, with rotations) + elastic (Hertz and tangential springs)
+ gravitational, plus the dissipated energy (dashpot work and Coulomb slip) and
the work of moving walls, are bookkept so that their balance can be tested:
second order in dt with dashpots while contacts persist, apart from an end-point
term dt (P(t2) - P(t1)) / 2 of the dashpot power P that does not accumulate (the
dashpot work is summed with the power at the end of each step); the incremental
tangential law itself is conservative only to higher order in the vibration
amplitude (see :mod:`granslepc.dem.kernels`).

Frictionless is mu = 0: no tangential force of any kind (springs or dashpots),
the linear model's "slip"; mu = inf is perfect stick, its "stick".
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..packing import Packing
from . import kernels
from .neighbours import build_pairs, transfer_history

__all__ = ["Simulation", "DemDamping", "Contacts"]

log = logging.getLogger(__name__)

_MODELS = ("constant", "proportional", "contact")


@dataclass(frozen=True)
class DemDamping:
    """Contact dashpots of the DEM, on the relative velocity of the contact points.

    Parameters
    ----------
    model : {"constant", "proportional", "contact"}
        ``constant``: coefficients ``normal`` and ``tangential`` in N s/m.
        ``proportional``: c_n = xi k_n, c_t = xi k_t with the tangent stiffnesses
        of each contact at its current overlap, k_n = dF_n/d delta = 2 E* a,
        k_t = 8 G* a (the DEM counterpart of B = xi K).
        ``contact`` (the paper's, eq. for F_diss): c_n = xi mean(k_n),
        c_t = xi mean(k_t), the means over the contacts of the packing the
        :class:`Simulation` starts from (taken once; contacts between two fixed
        grains excluded, as in the linear model), or ``kn_mean``/``kt_mean``
        in N/m if given (e.g. from the linear model, for an exact comparison
        when it removed rattlers).
    xi : float
        Damping time in s (proportional and contact models).
    normal, tangential : float
        Dashpot coefficients in N s/m (constant model).
    kn_mean, kt_mean : float or None
        Mean tangent stiffnesses in N/m for the contact model.
    """

    model: str = "constant"
    xi: float = 0.0
    normal: float = 0.0
    tangential: float = 0.0
    kn_mean: float | None = None
    kt_mean: float | None = None

    def __post_init__(self):
        if self.model not in _MODELS:
            raise InputError(f"DemDamping.model must be one of {_MODELS}, got {self.model!r}")
        for name in ("xi", "normal", "tangential", "kn_mean", "kt_mean"):
            value = getattr(self, name)
            if value is not None:
                _check_number(f"DemDamping.{name}", value)

    @classmethod
    def constant(cls, normal: float, tangential: float | None = None) -> DemDamping:
        """Constant dashpots ``normal`` (and ``tangential``, default = normal) in N s/m."""
        return cls("constant", normal=normal, tangential=normal if tangential is None
                   else tangential)

    @classmethod
    def proportional(cls, xi: float) -> DemDamping:
        """Per-contact dashpots xi times the contact's tangent stiffnesses (xi in s)."""
        return cls("proportional", xi=xi)

    @classmethod
    def contact(cls, xi: float, kn_mean: float | None = None,
                kt_mean: float | None = None) -> DemDamping:
        """The paper's dashpots xi times the mean tangent stiffnesses (xi in s)."""
        return cls("contact", xi=xi, kn_mean=kn_mean, kt_mean=kt_mean)


@dataclass(frozen=True)
class Contacts:
    """The touching pairs of a state (overlap > 0).

    Attributes
    ----------
    i, j : ndarray of int, shape (n_contacts,)
        Grain indices, i < j.
    image : ndarray of int, shape (n_contacts, 3)
        Periodic image of j: branch = x_j + image * box - x_i.
    branch : ndarray, shape (n_contacts, 3)
        Vector from the centre of i to the centre of (the image of) j, m.
    overlap : ndarray, shape (n_contacts,)
        delta = R_i + R_j - |branch|, m.
    normal_force : ndarray, shape (n_contacts,)
        Hertz force magnitude, N (repulsive, without dashpots).
    tangential_force : ndarray, shape (n_contacts, 3)
        Spring force on j, N (without dashpots).
    """

    i: np.ndarray
    j: np.ndarray
    image: np.ndarray
    branch: np.ndarray
    overlap: np.ndarray
    normal_force: np.ndarray
    tangential_force: np.ndarray

    def __len__(self):
        return int(self.i.shape[0])


def _check_number(name, value, *, allow_inf=False, positive=False):
    """Return ``float(value)``, or raise InputError naming ``name``.

    Accepted: a number >= 0 (> 0 if ``positive``), finite unless ``allow_inf``;
    booleans are not numbers here.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or math.isnan(value) or (not allow_inf and math.isinf(value)) or value < 0 \
            or (positive and value == 0):
        kind = "positive" if positive else ">= 0"
        raise InputError(f"{name} must be a {'' if allow_inf else 'finite '}number {kind}, "
                         f"got {value!r}")
    return float(value)


class Simulation:
    """A running DEM of the grains of a packing.

    Parameters
    ----------
    packing : Packing
        Initial positions, radii, walls (``fixed``), box, periodicity, gravity and material.
        Velocities start at zero, tangential springs unloaded.
    mu : float
        Coulomb friction coefficient; ``inf`` is perfect stick, 0 frictionless.
    damping : DemDamping or None
        Contact dashpots (None: undamped).
    dt : float or None
        Time step in s; None chooses it from the stability bound (module docstring).
    gravity : array_like (3,) or None
        Overrides ``packing.gravity`` (m/s^2).
    skin : float or None
        Verlet skin of the neighbour list in m (default 0.2 x the mean radius).
    dt_safety : float
        Fraction of the stability bound used by the automatic step.

    Notes
    -----
    ``positions`` are unwrapped along periodic axes (a grain that crosses the
    box keeps a continuous trajectory); :meth:`to_packing` wraps them.
    Periodic box lengths must exceed 2 (2 R_max + skin).
    """

    def __init__(self, packing: Packing, *, mu: float = math.inf,
                 damping: DemDamping | None = None, dt: float | None = None, gravity=None,
                 skin: float | None = None, dt_safety: float = 0.5,
                 dashpots: str = "explicit"):
        if not isinstance(packing, Packing):
            raise InputError(f"Simulation needs a Packing, got {type(packing).__name__}")
        self.packing = packing
        self.mu = _check_number("mu", mu, allow_inf=True)
        if damping is not None and not isinstance(damping, DemDamping):
            raise InputError(f"damping must be a DemDamping or None, got {damping!r}")
        self.damping = damping
        if dashpots not in ("explicit", "implicit"):
            raise InputError(f"dashpots must be 'explicit' or 'implicit', got {dashpots!r}")
        self.dashpots = dashpots
        self._implicit = None
        self.dt_safety = _check_number("dt_safety", dt_safety, positive=True)
        grains = packing.grains
        self._estar = grains.effective_young
        self._gstar = grains.effective_shear
        self.radii = np.array(packing.radii, dtype=float)
        self.masses = grains.mass(self.radii)
        self.inertia = grains.inertia(self.radii)
        self.fixed = np.array(packing.fixed, dtype=bool)
        self._mobile = ~self.fixed
        self._inv_m = 1.0 / self.masses
        self._inv_I = 1.0 / self.inertia
        self.box = np.array(packing.box, dtype=float)
        self.periodic = np.array(packing.periodic, dtype=bool)
        g = packing.gravity if gravity is None else gravity
        self.gravity = np.array(g, dtype=float).reshape(3)
        if not np.isfinite(self.gravity).all():
            raise InputError(f"gravity must be finite, got {self.gravity}")
        self.skin = 0.2 * float(self.radii.mean()) if skin is None else \
            _check_number("skin", skin, positive=True)
        self._check_box()
        n = self.radii.shape[0]
        self._x = np.array(packing.positions, dtype=float, order="C")
        self._v = np.zeros((n, 3))
        self._w = np.zeros((n, 3))
        self._F = np.zeros((n, 3))
        self._T = np.zeros((n, 3))
        self._du = np.zeros((n, 3))
        self._dth = np.zeros((n, 3))
        self._wall_du = np.zeros((n, 3))
        self._wall_v = np.zeros((n, 3))
        self._vp = np.zeros((n, 3))
        self._wp = np.zeros((n, 3))
        self._wall_ref = np.zeros((n, 3))
        self._no_targets = np.zeros((0, 3))
        self._stats = np.zeros(4)
        self._energy = np.zeros(2)
        self._Fd = np.zeros((n, 3))
        self._Td = np.zeros((n, 3))
        self._pairs = (np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 3), np.int64))
        self._ft = np.zeros((0, 3))
        self._damp_mode, self._cn, self._ct = 0, 0.0, 0.0
        self._rebuild()
        self._evaluate(np.zeros((n, 3)), np.zeros((n, 3)))
        self._damp_mode, self._cn, self._ct = self._resolve_damping()
        self._evaluate(np.zeros((n, 3)), np.zeros((n, 3)))
        self.n_steps = 0
        self._t0 = 0.0
        self._k = 0
        self._dt = 1.0
        self._warned_dt = False
        self._wall_motion = None
        if dt is None:
            self.dt = self.stable_dt()
        else:
            self.dt = _check_number("dt", dt, positive=True)
            bound = self.stable_dt() / self.dt_safety
            if self.dt > bound:
                log.warning("dt = %.3g s exceeds the velocity-Verlet stability bound %.3g s "
                            "for the current contacts and damping", self.dt, bound)
        if dashpots == "implicit":
            self._implicit = _ImplicitDashpots(self)

    # -- set-up ---------------------------------------------------------------
    def _check_box(self):
        cut = 2.0 * float(self.radii.max()) + self.skin
        for axis in np.flatnonzero(self.periodic):
            if self.box[axis] <= 2.0 * cut:
                raise InputError(
                    f"periodic box length {self.box[axis]:.4g} m along {'xyz'[axis]} must exceed "
                    f"2 (2 R_max + skin) = {2 * cut:.4g} m (one periodic image per pair)")

    def _resolve_damping(self):
        d = self.damping
        if d is None:
            return 0, 0.0, 0.0
        if d.model == "constant":
            return 0, float(d.normal), float(d.tangential)
        if d.model == "proportional":
            return 1, float(d.xi), float(d.xi)
        kn_mean, kt_mean = d.kn_mean, d.kt_mean
        if kn_mean is None or kt_mean is None:
            c = self.contacts()
            # contacts between two wall grains carry no dynamics (the linear model's mean
            # leaves them out too); their overlaps are unrelated to the mobile grains'
            keep = ~(self.fixed[c.i] & self.fixed[c.j])
            if not keep.any():
                raise InputError("the 'contact' damping model needs contacts of mobile grains "
                                 "to average the stiffness over (or give kn_mean and kt_mean)")
            ci, cj = c.i[keep], c.j[keep]
            rstar = self.radii[ci] * self.radii[cj] / (self.radii[ci] + self.radii[cj])
            a = np.sqrt(rstar * c.overlap[keep])
            kn_mean = float(np.mean(2.0 * self._estar * a)) if kn_mean is None else kn_mean
            kt_mean = float(np.mean(8.0 * self._gstar * a)) if kt_mean is None else kt_mean
        self.contact_stiffness_means = (float(kn_mean), float(kt_mean))
        return 0, float(d.xi) * kn_mean, float(d.xi) * kt_mean

    def _rebuild(self):
        new = build_pairs(self._x, self.radii, self.box, self.periodic, self.skin, self.fixed)
        n = self.radii.shape[0]
        self._ft = transfer_history(n, (*self._pairs, self._ft), new)
        self._pairs = new
        self._fn = np.zeros(new[0].shape[0])
        self._delta = np.zeros(new[0].shape[0])
        self._x_build = self._x.copy()

    def _far(self):
        return bool((((self._x - self._x_build) ** 2).sum(axis=1) > (0.5 * self.skin) ** 2).any())

    def _evaluate(self, du, dth):
        pi, pj, ps = self._pairs
        kernels.contact_forces(self._x, du, dth, self._v, self._w, self.radii, pi, pj, ps,
                               self.box, self._ft, self._fn, self._delta, self._estar,
                               self._gstar, self.mu, self._damp_mode, self._cn, self._ct,
                               self._F, self._T, self._Fd, self._Td, self._stats)
        self._F[self._mobile] += self.masses[self._mobile, None] * self.gravity

    # -- state ----------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """Centres, shape (n, 3), m (unwrapped along periodic axes; writable view)."""
        return self._x

    @property
    def velocities(self) -> np.ndarray:
        """Translational velocities, shape (n, 3), m/s (writable view)."""
        return self._v

    @property
    def angular_velocities(self) -> np.ndarray:
        """Angular velocities, shape (n, 3), rad/s (writable view)."""
        return self._w

    @property
    def time(self) -> float:
        """Simulated time in s."""
        return self._t0 + self._k * self._dt

    @property
    def dt(self) -> float:
        """Time step in s (settable; the time already simulated is kept)."""
        return self._dt

    @dt.setter
    def dt(self, value: float) -> None:
        value = _check_number("dt", value, positive=True)
        self._t0 = self.time
        self._k = 0
        self._dt = value
        if self._implicit is not None:
            self._implicit.factor(value)

    @property
    def n_grains(self) -> int:
        """Number of grains (walls included)."""
        return self.radii.shape[0]

    def copy(self) -> Simulation:
        """An independent copy of the whole state (positions, velocities, springs, time)."""
        new = object.__new__(Simulation)
        for key, value in self.__dict__.items():
            if isinstance(value, np.ndarray):
                value = value.copy()
            elif isinstance(value, tuple):
                value = tuple(v.copy() if isinstance(v, np.ndarray) else v for v in value)
            new.__dict__[key] = value
        if self._implicit is not None:
            new._implicit = self._implicit.clone(new)
        return new

    # -- dynamics -------------------------------------------------------------
    def stable_dt(self) -> float:
        """``dt_safety`` times the velocity-Verlet stability bound (module docstring), in s.

        Contacts between two fixed grains are not counted (they are not computed).
        With implicit dashpots the damping does not limit the step, and the
        network is frozen (no reference contacts for new ones).
        """
        c = self.contacts()
        n = self.n_grains
        g = float(np.linalg.norm(self.gravity))
        frictionless = self.mu == 0.0
        # Gershgorin: frictionless, omega^2 <= 2 max_i sum_c k_n / m_i (translations);
        # with tangential springs and rotations 7 max_i sum_c (k_n + k_t) / m_i
        kfac = 2.0 * self._estar if frictionless else 2.0 * self._estar + 8.0 * self._gstar
        factor = 2.0 if frictionless else 7.0
        if self.dashpots == "implicit":
            ksum = np.zeros(n)
        else:
            rstar_ref = 0.5 * self.radii
            f_ref = 10.0 * self.masses * max(g, 9.8)
            delta_ref = (f_ref / (4.0 / 3.0 * self._estar * np.sqrt(rstar_ref))) ** (2.0 / 3.0)
            a_ref = np.sqrt(rstar_ref * delta_ref)
            ksum = 6.0 * kfac * a_ref
        csum = np.zeros(n)
        if len(c):
            rstar = self.radii[c.i] * self.radii[c.j] / (self.radii[c.i] + self.radii[c.j])
            a = np.sqrt(rstar * c.overlap)
            kc = kfac * a
            kcont = np.bincount(c.i, kc, n) + np.bincount(c.j, kc, n)
            ksum = np.maximum(ksum, kcont)
            if self._damp_mode == 1:
                cc = self._cn * 2.0 * self._estar * a + self._ct * 8.0 * self._gstar * a
            else:
                cc = np.full(len(c), self._cn + self._ct)
            csum = np.bincount(c.i, cc, n) + np.bincount(c.j, cc, n)
        if self._damp_mode == 1:
            csum = np.maximum(csum, self._cn * ksum)
        else:
            csum = np.maximum(csum, 6.0 * (self._cn + self._ct))
        mobile = self._mobile if self._mobile.any() else np.ones(n, bool)
        omega = math.sqrt(factor * float(np.max(ksum[mobile] / self.masses[mobile])))
        if omega == 0.0:
            raise InputError("no contact holds any mobile grain: no time step can be derived "
                             "from the contacts; give dt")
        gamma = 7.0 * float(np.max(csum / self.masses))
        if self.dashpots == "implicit":
            gamma = 0.0
        zeta = gamma / (2.0 * omega)
        # sqrt(1 + zeta^2) - zeta, without the cancellation at large zeta
        return self.dt_safety * 2.0 / omega / (math.sqrt(1.0 + zeta * zeta) + zeta)

    def move_fixed(self, displacement, *, vectorized: bool = False) -> None:
        """Prescribe the motion of the fixed grains.

        Parameters
        ----------
        displacement : callable or None
            ``displacement(t)`` returns the displacement in m of the fixed grains
            from where they are now, at time ``t`` (s): shape (3,) (all walls
            together) or (n_fixed, 3). The walls do not rotate; their velocity
            (for the dashpots) is the central difference of the displacement
            over two steps. A rigid motion (shape (3,)) is integrated in blocks
            of steps in the compiled loop; per-grain motions step by step.
            None stops them.
        vectorized : bool
            Rigid motions only: ``displacement(t)`` takes an array of times (k,)
            and returns (k, 3), one call per block of steps.
        """
        if displacement is None:
            self._wall_motion = None
            return
        if not callable(displacement):
            raise InputError("move_fixed needs a callable displacement(t) or None")
        if vectorized:
            block = np.asarray(displacement(np.array([self.time])), dtype=float)
            if block.shape != (1, 3):
                raise InputError(f"a vectorized displacement(t) must return (len(t), 3), got "
                                 f"{block.shape} for one time")
            func = displacement

            def displacement(t, _func=func):
                return np.asarray(_func(np.array([t])), dtype=float)[0]

            displacement.block = func
        first = np.asarray(displacement(self.time), dtype=float)
        nf = int(self.fixed.sum())
        if first.shape not in ((3,), (nf, 3)):
            raise InputError(f"displacement(t) must have shape (3,) or ({nf}, 3), "
                             f"got {first.shape}")
        rigid = first.shape == (3,)
        if not rigid and self._implicit is not None:
            raise InputError("implicit dashpots need a rigid wall motion: displacement(t) of "
                             "shape (3,)")
        ref = self._x[self.fixed] - np.broadcast_to(first, (nf, 3))
        self._wall_ref = np.zeros((self.n_grains, 3))
        self._wall_ref[self.fixed] = ref
        self._wall_motion = (displacement, ref, rigid)

    def dashpot_matrix(self):
        """Implicit dashpots only: the frozen dashpot matrix B (scipy CSR, SI).

        Generalized velocities per grain (v in m/s, and w in rad/s with
        friction), grain by grain, walls included: the dashpot forces and
        torques are -B [v; w]. See :class:`_ImplicitDashpots`.
        """
        if self._implicit is None:
            raise InputError("the dashpot matrix is frozen with dashpots='implicit' only")
        return self._implicit.B.copy()

    def contact_events(self) -> tuple[int, int]:
        """Implicit dashpots only: (opened, slipped) contacts of the frozen network so far.

        A contact of the starting state counts as opened when its overlap
        vanished at some step, as slipped when its tangential force reached the
        Coulomb cap mu F_n (finite mu). Both invalidate the frozen dashpot
        matrix and a linear reading of the run. :meth:`reset_contact_events`
        starts the counts again.
        """
        if self._implicit is None:
            raise InputError("contact events are counted with dashpots='implicit' only")
        return self._implicit.counts()

    def reset_contact_events(self) -> None:
        """Set the counts of :meth:`contact_events` to zero."""
        if self._implicit is None:
            raise InputError("contact events are counted with dashpots='implicit' only")
        self._implicit.reset_counts()

    def record_wall_force(self, steps: int) -> np.ndarray:
        """Advance ``steps`` steps, recording the total force on the fixed grains after each.

        Implicit dashpots only (the force is recorded in the compiled loop).

        Returns
        -------
        ndarray, shape (steps, 3)
            Force the grains exert on the fixed grains, N, at times
            t + dt, ..., t + steps dt (dashpots included).
        """
        if self._implicit is None:
            raise InputError("record_wall_force needs dashpots='implicit'")
        if int(steps) != steps or steps < 0:
            raise InputError(f"steps must be a non-negative integer, got {steps!r}")
        out = np.zeros((int(steps), 3))
        done = 0
        while done < steps:
            done += self._implicit.advance(min(512, int(steps) - done), out[done:])
            if self._far():
                self._rebuild()
                self._implicit.rebuilt()
        return out

    def step(self) -> None:
        """Advance by one time step."""
        self.run(steps=1)

    def run(self, steps: int | None = None, until: float | None = None, callback=None,
            callback_every: int = 1) -> None:
        """Advance by ``steps`` time steps, or up to time ``until`` (s).

        ``callback(sim)``, if given, is called every ``callback_every`` steps.
        """
        if (steps is None) == (until is None):
            raise InputError("run needs exactly one of steps= or until=")
        if steps is None:
            if not math.isfinite(until):
                raise InputError(f"until must be finite, got {until!r}")
            steps = max(0, int(math.ceil((until - self.time) / self.dt - 1e-9)))
        if int(steps) != steps or steps < 0:
            raise InputError(f"steps must be a non-negative integer, got {steps!r}")
        steps = int(steps)
        every = int(callback_every)
        if every < 1:
            raise InputError(f"callback_every must be >= 1, got {callback_every!r}")
        remaining = steps
        next_callback = every
        while remaining > 0:
            chunk = remaining
            if callback is not None:
                chunk = min(chunk, next_callback)
            if self._implicit is not None:
                if callback is not None:
                    chunk = min(chunk, next_callback)
                done = self._implicit.advance(min(chunk, 512))
                remaining -= done
                next_callback -= done
                if self._far():
                    self._rebuild()
                    self._implicit.rebuilt()
                if callback is not None and next_callback == 0:
                    callback(self)
                    next_callback = every
                continue
            targets, rigid = self._no_targets, False
            if self._wall_motion is not None:
                func, ref, rigid = self._wall_motion
                t0, dt = self.time, self.dt
                if rigid:
                    # all walls together: the displacements of a block of steps at once
                    chunk = min(chunk, 512)
                    targets = _targets(func, t0, dt, chunk + 2)
                else:
                    chunk = 1
                    d = [np.asarray(func(t0 + k * dt), dtype=float) for k in range(3)]
                    self._wall_du[self.fixed] = ref + d[1] - self._x[self.fixed]
                    self._wall_v[self.fixed] = (d[2] - d[0]) / (2.0 * dt)
            done = self._advance(chunk, targets, rigid)
            if self._wall_motion is not None:
                self._wall_du[:] = 0.0
                self._wall_v[:] = 0.0
            remaining -= done
            next_callback -= done
            if self._far():
                self._rebuild()
                self._check_dt()
            if callback is not None and next_callback == 0:
                callback(self)
                next_callback = every

    def _check_dt(self):
        """Warn (once) when the contacts have stiffened beyond the stability bound of dt."""
        if self._warned_dt:
            return
        bound = self.stable_dt() / self.dt_safety
        if self.dt > bound:
            self._warned_dt = True
            log.warning("dt = %.3g s now exceeds the velocity-Verlet stability bound %.3g s "
                        "of the current contacts (t = %.3g s); consider a smaller dt",
                        self.dt, bound, self.time)

    def _advance(self, nsteps, targets, rigid):
        pi, pj, ps = self._pairs
        done = kernels.advance(
            nsteps, self.dt, self._x, self._v, self._w, self._F, self._T, self._x_build,
            0.5 * self.skin, self._inv_m, self._inv_I, self._mobile, self.masses, self.gravity,
            self._wall_du, self._wall_v, self._wall_ref, targets, rigid, self.radii, pi, pj, ps,
            self.box, self._ft, self._fn, self._delta, self._estar, self._gstar, self.mu,
            self._damp_mode, self._cn, self._ct, self._du, self._dth, self._vp, self._wp,
            self._Fd, self._Td, self._stats, self._energy)
        self.n_steps += done
        self._k += done
        return done

    def displace(self, du, dtheta) -> None:
        """Quasi-static increment: move every grain by ``du`` and rotate it by ``dtheta``.

        Mobile and fixed grains alike move by ``du`` (n, 3) in m and rotate by
        ``dtheta`` (n, 3) in rad (shape (3,): the same for every grain); the
        tangential springs are updated exactly as in a time step (rotated with
        the contact, then -k_t times the
        tangential relative displacement of the contact points). Velocities are
        not changed (dashpots act on the current velocities, zero when at rest).
        Afterwards :meth:`forces` and :meth:`torques` give the new forces.
        """
        n = self.n_grains
        du, dth = np.asarray(du, dtype=float), np.asarray(dtheta, dtype=float)
        for name, value in (("du", du), ("dtheta", dth)):
            if value.shape not in ((3,), (n, 3)):
                raise InputError(f"displace: {name} must have shape (3,) or ({n}, 3), "
                                 f"got {value.shape}")
        du = np.ascontiguousarray(np.broadcast_to(du, (n, 3)))
        dth = np.ascontiguousarray(np.broadcast_to(dth, (n, 3)))
        if not (np.isfinite(du).all() and np.isfinite(dth).all()):
            raise InputError("displace needs finite du and dtheta")
        self._x += du
        if self._far():
            self._rebuild()
        self._evaluate(du, dth)
        self._energy[0] += self._stats[kernels.SLIP]

    # -- forces and energies --------------------------------------------------
    def forces(self) -> np.ndarray:
        """Total force on every grain, shape (n, 3), N.

        Contacts (springs and dashpots) plus gravity for mobile grains; for
        fixed grains the force the other grains exert on them (no gravity).
        """
        return self._F.copy()

    def torques(self) -> np.ndarray:
        """Total contact torque on every grain about its centre, shape (n, 3), N m."""
        return self._T.copy()

    def wall_force(self) -> np.ndarray:
        """Total force the grains exert on the fixed grains, shape (3,), N."""
        return self._F[self.fixed].sum(axis=0)

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy of the mobile grains, J."""
        m = self._mobile
        return float(0.5 * (self.masses[m] * (self._v[m] ** 2).sum(axis=1)).sum()
                     + 0.5 * (self.inertia[m] * (self._w[m] ** 2).sum(axis=1)).sum())

    def elastic_energy(self) -> float:
        """Hertz energy (8/15) E* sqrt(R*) delta^{5/2} plus |F_t|^2/(2 k_t), summed, J."""
        return float(self._stats[kernels.ELASTIC])

    def gravitational_energy(self) -> float:
        """-sum_i m_i g . x_i over the mobile grains, J."""
        m = self._mobile
        return float(-(self.masses[m] * (self._x[m] @ self.gravity)).sum())

    @property
    def dissipated_energy(self) -> float:
        """Energy dissipated by dashpots and Coulomb slip since the start, J."""
        return float(self._energy[0])

    @property
    def wall_work(self) -> float:
        """Work done on the grains by the moving fixed grains since the start, J."""
        return float(self._energy[1])

    def total_energy(self) -> float:
        """Kinetic + elastic + gravitational energy, J (dissipation not included)."""
        return self.kinetic_energy() + self.elastic_energy() + self.gravitational_energy()

    def contacts(self) -> Contacts:
        """The pairs that touch now (see :class:`Contacts`)."""
        pi, pj, ps = self._pairs
        on = self._delta > 0
        i, j, s = pi[on], pj[on], ps[on]
        branch = self._x[j] + s * self.box - self._x[i]
        return Contacts(i=i, j=j, image=s, branch=branch, overlap=self._delta[on].copy(),
                        normal_force=self._fn[on].copy(), tangential_force=self._ft[on].copy())

    def coordination(self) -> np.ndarray:
        """Number of contacts of every grain, shape (n,)."""
        c = self.contacts()
        n = self.n_grains
        return np.bincount(c.i, minlength=n) + np.bincount(c.j, minlength=n)

    def max_unbalanced_ratio(self) -> float:
        """Max over mobile grains of |F_i| / (m_i |g|): the static-equilibrium figure."""
        g = float(np.linalg.norm(self.gravity))
        if g == 0:
            raise InputError("max_unbalanced_ratio needs gravity (it is relative to the weight)")
        m = self._mobile
        if not m.any():
            return 0.0
        return float((np.linalg.norm(self._F[m], axis=1) / (self.masses[m] * g)).max())

    def stress(self) -> np.ndarray:
        """Contact stress sigma_ab = (1/V) sum_c f_a d_b of a fully periodic box, (3, 3), Pa.

        f is the force on j (springs, no dashpots), d the branch vector from i
        to j; compression positive, so the pressure is trace / 3.

        Raises
        ------
        InputError
            If the box is not periodic along every axis (the box volume is then
            not the volume the contacts fill).
        """
        if not self.periodic.all():
            raise InputError(f"stress needs a box periodic along x, y and z, got periodic="
                             f"{self.periodic.tolist()}")
        c = self.contacts()
        f = c.normal_force[:, None] * c.branch / np.linalg.norm(c.branch, axis=1)[:, None] \
            + c.tangential_force
        return f.T @ c.branch / float(np.prod(self.box))

    def pressure(self) -> float:
        """Mean contact pressure trace(stress)/3 of a fully periodic box, Pa."""
        return float(np.trace(self.stress()) / 3.0)

    def to_packing(self, metadata=None) -> Packing:
        """The current positions as a :class:`Packing` (wrapped into the periodic box)."""
        x = self._x.copy()
        for axis in np.flatnonzero(self.periodic):
            L = self.box[axis]
            x[:, axis] -= np.floor(x[:, axis] / L) * L
            x[:, axis] = np.where(x[:, axis] >= L, x[:, axis] - L, x[:, axis])
        p = self.packing
        return Packing(positions=x, radii=self.radii, fixed=self.fixed, box=self.box,
                       periodic=self.periodic, gravity=self.gravity, grains=p.grains,
                       metadata=dict(p.metadata) if metadata is None else metadata)

    # -- used by the packing protocol -----------------------------------------
    def _scale(self, factor: float) -> None:
        """Affine rescaling of positions and box by ``factor`` (springs unchanged)."""
        self._x *= factor
        self.box = self.box * factor
        self._check_box()
        self._rebuild()
        n = self.n_grains
        self._evaluate(np.zeros((n, 3)), np.zeros((n, 3)))

    def _fire(self, tol, fscale_inv, max_steps, dt_max, k_floor, on_chunk=None,
              mass_factor=0.55):
        """FIRE minimisation, frictionless, translations only (see kernels.fire).

        The FIRE masses are scaled to the local stiffness, m_i = mass_factor
        dt_max^2 max(sum_c k_n,c, k_floor), recomputed every step
        (dynamic-relaxation mass scaling; Gershgorin then bounds omega_max dt_max
        by sqrt(2 / mass_factor) = 1.9 < 2, the Verlet limit), so that every
        grain has the same local frequency and a grain held by a few soft
        contacts moves as fast as a grain in a stiff cluster; the minimum, and
        the equilibrium reached, do not depend on these masses.
        ``on_chunk(steps, max_relative_force)`` is called every 20000 steps.
        Returns (converged, steps).
        """
        n = self.n_grains
        state = np.array([0.1 * dt_max, 0.1, 0.0, dt_max, 0.0])
        zero = np.zeros((n, 3))
        self._v[:] = 0.0
        self._w[:] = 0.0
        self._ft[:] = 0.0
        mu, self.mu = self.mu, 0.0
        try:
            self._evaluate(zero, zero)
        finally:
            self.mu = mu
        total = 0
        inv_m = np.empty(n)
        max_move = 0.02 * float(self.radii.min())
        while total < max_steps:
            pi, pj, ps = self._pairs
            zero_ft = np.zeros((pi.shape[0], 3))
            chunk = min(max_steps - total, 20000)
            r = kernels.fire(chunk, self._x, self._v, self._F, self._x_build,
                             0.5 * self.skin, inv_m, k_floor, mass_factor, max_move, self._mobile,
                             self.masses, self.gravity, fscale_inv, tol, self.radii, pi, pj, ps,
                             self.box, zero_ft, self._fn, self._delta, self._estar, state,
                             self._du, zero, np.zeros((n, 3)), self._stats)
            total += abs(r)
            if r < 0:
                self._rebuild()
                continue
            if self._converged(tol, fscale_inv):
                break
            if on_chunk is not None:
                m = self._mobile
                on_chunk(total, float((np.linalg.norm(self._F[m], axis=1) * fscale_inv[m]).max()))
        self._v[:] = 0.0
        self._ft[:] = 0.0
        self.fire_resets = int(state[4])
        return self._converged(tol, fscale_inv), total

    def _converged(self, tol, fscale_inv):
        m = self._mobile
        return bool((np.linalg.norm(self._F[m], axis=1) * fscale_inv[m]).max() < tol) \
            if m.any() else True

    def __repr__(self):
        return (f"Simulation(n_grains={self.n_grains}, n_fixed={int(self.fixed.sum())}, "
                f"mu={self.mu}, damping={self.damping}, dt={self.dt:.3g}, time={self.time:.3g})")


_NO_TRACE = np.zeros((0, 3))


def _targets(func, t0, dt, count):
    """Rigid wall displacements at t0, t0 + dt, ... (count of them), shape (count, 3)."""
    block = getattr(func, "block", None)
    if block is not None:
        return np.asarray(block(t0 + dt * np.arange(count)), dtype=float).reshape(count, 3)
    return np.array([func(t0 + k * dt) for k in range(count)], dtype=float).reshape(count, 3)


class _ImplicitDashpots:
    """The dashpots of a Simulation as a frozen matrix B, and the factor of M + dt/2 B_mm.

    For small vibrations about a static state (the shaking experiment) the
    contact network does not change, so the DEM's dashpot law -- on the
    relative velocity of the contact points, v_rel = v_j - v_i + n x (l_i w_i
    + l_j w_j), force -(c_n n n^T + c_t P) v_rel on j, torques -l n x F_t --
    is the linear map F = -B v with B = sum_c J_c^T C_c J_c,
    J_c = [-I, l_i N, I, l_j N], C_c = c_n n n^T + c_t P, frozen at the
    contacts, normals, lever arms and (proportional model) stiffnesses of the
    state the Simulation starts from. Generalized velocities per grain are
    (v, w) with friction, v alone without (no rotations, no tangential history).
    :func:`granslepc.dem.kernels.advance_implicit` integrates with it; the
    contact events (openings, Coulomb slips) of the frozen contacts are counted.
    """

    def __init__(self, sim):
        import scipy.sparse as sp
        self.sim = sim
        self.rot = sim.mu != 0.0
        bs = 6 if self.rot else 3
        self.bs = bs
        n = sim.n_grains
        c = sim.contacts()
        rstar = sim.radii[c.i] * sim.radii[c.j] / (sim.radii[c.i] + sim.radii[c.j])
        a = np.sqrt(rstar * c.overlap)
        if sim._damp_mode == 1:
            cn, ct = sim._cn * 2.0 * sim._estar * a, sim._ct * 8.0 * sim._gstar * a
        else:
            cn, ct = np.full(len(c), sim._cn), np.full(len(c), sim._ct)
        if not self.rot:
            ct = np.zeros(len(c))
        normal = c.branch / np.linalg.norm(c.branch, axis=1)[:, None]
        eye = np.eye(3)
        nn = normal[:, :, None] * normal[:, None, :]
        C = cn[:, None, None] * nn + ct[:, None, None] * (eye - nn)
        J = np.zeros((len(c), 3, 2 * bs))
        J[:, :, 0:3] = -eye
        J[:, :, bs:bs + 3] = eye
        if self.rot:
            N = np.zeros((len(c), 3, 3))
            N[:, 0, 1], N[:, 0, 2] = -normal[:, 2], normal[:, 1]
            N[:, 1, 0], N[:, 1, 2] = normal[:, 2], -normal[:, 0]
            N[:, 2, 0], N[:, 2, 1] = -normal[:, 1], normal[:, 0]
            li = sim.radii[c.i] - 0.5 * c.overlap
            lj = sim.radii[c.j] - 0.5 * c.overlap
            J[:, :, 3:6] = li[:, None, None] * N
            J[:, :, bs + 3:bs + 6] = lj[:, None, None] * N
        blocks = np.einsum("cki,ckl,clj->cij", J, C, J)
        dofs = np.concatenate([c.i[:, None] * bs + np.arange(bs), c.j[:, None] * bs
                               + np.arange(bs)], axis=1)
        rows = np.repeat(dofs[:, :, None], 2 * bs, axis=2).ravel()
        cols = np.repeat(dofs[:, None, :], 2 * bs, axis=1).ravel()
        nd = n * bs
        B = sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(nd, nd))
        mobile = np.flatnonzero(sim._mobile)
        self.mdofs = (mobile[:, None] * bs + np.arange(bs)).ravel().astype(np.int64)
        Bm = B[:, self.mdofs].tocsr()
        Bm.sort_indices()
        self.B = B
        self.Bp, self.Bi, self.Bx = Bm.indptr.astype(np.int64), Bm.indices.astype(np.int64), \
            Bm.data
        walls = np.flatnonzero(sim.fixed)
        self.bw = np.ascontiguousarray(np.stack(
            [np.asarray(B[:, walls * bs + ax].sum(axis=1)).ravel() for ax in range(3)]))
        inertia = sim.inertia[mobile]
        per = np.concatenate([np.repeat(sim.masses[mobile][:, None], 3, 1),
                              np.repeat(inertia[:, None], 3, 1)], axis=1)[:, :bs]
        self.mass = per.ravel()
        self.Bmm = B[self.mdofs][:, self.mdofs].tocsc()
        nm = self.mdofs.size
        self.rhs, self.ybuf, self.sol = np.zeros(nm), np.zeros(nm), np.zeros(nm)
        self.fdbuf = np.zeros(nd)
        self.state = np.zeros(1)
        self.events = np.zeros(2, dtype=np.int64)
        self.rebuilt()
        self.factor(sim.dt)

    def factor(self, dt):
        """Factor M + dt/2 B_mm once (SuperLU, symmetric ordering; it is SPD)."""
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla
        A = (sp.diags(self.mass) + 0.5 * dt * self.Bmm).tocsc()
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
        L, U = lu.L.tocsc(), lu.U.tocsc()
        self.L = (L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data.real.copy())
        self.U = (U.indptr.astype(np.int64), U.indices.astype(np.int64), U.data.real.copy(),
                  U.diagonal().real.copy())
        self.perm = (lu.perm_r.astype(np.int64), lu.perm_c.astype(np.int64))
        self.factor_nnz = int(L.nnz + U.nnz)

    def clone(self, sim):
        """A copy for the copy ``sim`` of the Simulation (shared factors, own counters)."""
        import copy
        new = copy.copy(self)
        new.sim = sim
        for name in ("rhs", "ybuf", "sol", "fdbuf", "state", "events", "closed0", "opened",
                     "slipped"):
            setattr(new, name, getattr(self, name).copy())
        return new

    def rebuilt(self):
        """A new pair list: bank the events counted so far, flag the contacts closed now."""
        if hasattr(self, "opened"):
            self.events += [int(self.opened.sum()), int(self.slipped.sum())]
        self.closed0 = (self.sim._delta > 0).astype(np.uint8)
        self.opened = np.zeros(self.closed0.size, np.uint8)
        self.slipped = np.zeros(self.closed0.size, np.uint8)

    def counts(self):
        """(opened, slipped): contacts of the frozen network that opened or slipped so far."""
        return (int(self.events[0] + self.opened.sum()), int(self.events[1] + self.slipped.sum()))

    def reset_counts(self):
        self.events[:] = 0
        self.opened[:] = 0
        self.slipped[:] = 0

    def advance(self, nsteps, trace=None):
        sim = self.sim
        trace = _NO_TRACE if trace is None else trace
        t0, dt = sim.time, sim.dt
        if sim._wall_motion is not None:
            func, _, _ = sim._wall_motion
            targets = _targets(func, t0, dt, nsteps + 2)
            ref = sim._wall_ref
        else:
            targets = np.zeros((nsteps + 2, 3))
            ref = sim._x.copy()
        pi, pj, ps = sim._pairs
        Lp, Li, Lx = self.L
        Up, Ui, Ux, Ud = self.U
        perm_r, perm_c = self.perm
        done = kernels.advance_implicit(
            nsteps, dt, sim._x, sim._v, sim._w, sim._F, sim._T, sim._x_build, 0.5 * sim.skin,
            sim._inv_m, sim._inv_I, sim._mobile, sim.masses, sim.inertia, sim.gravity, ref,
            targets, sim.radii, pi, pj, ps, sim.box, sim._ft, sim._fn, sim._delta, sim._estar,
            sim._gstar, sim.mu, self.rot, sim._du, sim._dth, sim._Fd, sim._Td, sim._stats,
            sim._energy, self.mdofs, Lp, Li, Lx, Up, Ui, Ux, Ud, perm_r, perm_c, self.Bp,
            self.Bi, self.Bx, self.bw, self.rhs, self.ybuf, self.sol, self.fdbuf, self.state,
            self.closed0, self.opened, self.slipped, trace)
        sim.n_steps += done
        sim._k += done
        return done
