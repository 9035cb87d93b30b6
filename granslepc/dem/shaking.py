"""The DEM shaking experiment: the effective mass measured the way the paper measures it.

The bottom-wall grains (the cup) move rigidly along z, the grains follow by
the full Hertz-Mindlin DEM (:class:`~granslepc.dem.Simulation`), and the
force the grains exert on the wall grains is recorded. With the static
weight subtracted, ``M~(omega) = F/a - M_c = -F_gw(omega) / a(omega)``
(F_gw: force of the grains on the cup, a: cup acceleration; time dependence
e^{-i omega t}, so W sin(omega t) has complex amplitude i W).

Two drives:

- sinusoidal (``omega=``): W s(t) sin(omega t), s a smooth sin^2 ramp over the
  first half of the settling time; after the transients decay (``decay``
  e-folds of the slowest transient expected near omega, rate
  min(xi omega^2 / 2, 1/xi): the proportional-damping decay rate of a mode at
  omega, and the slow branch of an overdamped mode), the force is locked in
  over windows of whole periods, ``F^ = (2/N) sum_k F(t_k) e^{i omega t_k}``
  (exact for every harmonic but omega when a window is whole periods of an
  integer number of steps), until two consecutive windows agree to
  ``steady_tol``;
- broadband (``band=(a, b)``): one run with an exponential chirp from a/1.6 to
  1.6 b under a Tukey taper (its tapers outside the band), then free decay
  until the slowest transient in the band has decayed; F^(omega) / a^(omega)
  from the FFT of the force minus that of the packing left alone (the static
  weight and the relaxation of the file's residual imbalance, which would
  swamp the signal at the lowest frequencies), tail-tapered over its last 10
  %, and of the prescribed wall displacement (zero-padded to a power of two),
  at the FFT bins in the band. The record starts at rest and ends with the
  response decayed, so the ratio of the zero-padded transforms is the
  transfer function of the (linear, time-invariant) discrete dynamics at any
  bin: the record length is set by the decay of the transients, not by the
  frequency resolution, and the chirp need only be long enough for its
  spectrum to cover the band (default half a period of a/1.6: the wait for
  the transients, ``decay`` e-folds, is then most of the run, as it is of
  every sinusoidal run). The step resolves b as a sinusoidal run at b does
  (``steps_per_period``); above b, in the chirp's upper taper, it need only
  be stable (each frequency of a linear time-invariant system evolves on its
  own).

Amplitude: the static overlaps under gravity are ~1 nm with these moduli, so
the paper's 1 um would open every contact. The default is ``1e-3`` of the
smallest static overlap; a larger W than the smallest overlap is refused.
Linearity is checked by repeating the run at W/2; contacts of the static
state that open, or whose tangential force reaches the Coulomb cap (finite
mu), are counted and, by default, raise.

Time integration: :meth:`Simulation` with ``dashpots="implicit"``
(:func:`granslepc.dem.kernels.advance_implicit`): velocity Verlet for the
springs, the dashpots at the new velocity through (M + dt/2 B) factored once
(B frozen at the static contacts, valid while none opens), i.e. central
differences with averaged-velocity damping: second order in dt and stable
for omega_max dt < 2 at every xi, so the step is the undamped one (times
``dt_safety``) at every xi, further limited to ``steps_per_period`` steps
per period of the highest frequency driven. Without friction there are no
tangential springs and no rotations.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import ConvergenceError, InputError
from ..packing import Packing
from .simulation import DemDamping, Simulation, _check_number

__all__ = ["shake", "dem_damping"]

log = logging.getLogger(__name__)

#: The broadband chirp sweeps [a / CHIRP_MARGIN, b * CHIRP_MARGIN] for a band [a, b].
CHIRP_MARGIN = 1.6


def dem_damping(damping) -> DemDamping:
    """The DEM dashpots of a damping given as a DemDamping or a linear-model Damping.

    A :class:`granslepc.model.Damping` (anything with ``model`` in
    {"contact", "proportional"} and ``xi`` in s) maps to the DEM law the linear
    model linearizes: ``DemDamping.contact(xi)`` (means over the contacts of
    the starting state, wall-wall excluded) or ``DemDamping.proportional(xi)``.
    """
    if isinstance(damping, DemDamping):
        return damping
    model = getattr(damping, "model", None)
    xi = getattr(damping, "xi", None)
    if model not in ("contact", "proportional") or xi is None:
        raise InputError("damping must be a DemDamping or a Damping('contact' | "
                         f"'proportional', xi), got {damping!r}")
    return DemDamping.contact(xi) if model == "contact" else DemDamping.proportional(xi)


def _omega_list(omega):
    try:
        w = np.atleast_1d(np.asarray(omega, dtype=float))
    except (TypeError, ValueError):
        raise InputError(f"omega must be frequencies in rad/s, got {omega!r}") from None
    if w.ndim != 1 or w.size == 0:
        raise InputError(f"omega must be a non-empty 1-d array of rad/s, got shape {w.shape}")
    if not (np.isfinite(w).all() and (w > 0).all()):
        raise InputError(f"omega must be finite and > 0 rad/s (a cup shaken at a frequency), "
                         f"got {w[~(np.isfinite(w) & (w > 0))][:3]}")
    return w


class _Experiment:
    """The static state, its damping and the settings shared by every run."""

    def __init__(self, packing, damping, friction, mu, dt, dt_safety, amplitude,
                 steps_per_period, decay):
        if not isinstance(packing, Packing):
            raise InputError(f"shake needs a Packing, got {type(packing).__name__}")
        if friction not in ("slip", "stick"):
            raise InputError(f"friction must be 'slip' or 'stick', got {friction!r}")
        if mu is None:
            mu = 0.0 if friction == "slip" else math.inf
        mu = _check_number("mu", mu, allow_inf=True)
        if (friction == "slip") != (mu == 0.0):
            raise InputError(f"friction {friction!r} does not go with mu = {mu!r}: slip is "
                             "mu = 0, stick any mu > 0 (inf: perfect stick)")
        self.friction, self.mu = friction, mu
        self.damping = dem_damping(damping)
        if self.damping.model == "constant":
            raise InputError("shake compares with the linear model: use the 'contact' or "
                             "'proportional' damping")
        self.xi = float(self.damping.xi)
        if not self.xi > 0:
            raise InputError("shaking needs damping (xi > 0): without it the transients never "
                             "decay and no steady state exists")
        if not packing.fixed.any() or packing.fixed.all():
            raise InputError("shake needs wall grains (fixed) and mobile grains")
        self.steps_per_period = int(_check_number("steps_per_period", steps_per_period,
                                                  positive=True))
        self.decay = _check_number("decay", decay, positive=True)
        base = Simulation(packing, mu=mu, damping=self.damping, dashpots="implicit",
                          dt_safety=dt_safety)
        c = base.contacts()
        wall = packing.fixed[c.i] | packing.fixed[c.j]
        if not wall.any():
            raise InputError("the packing has no contact between a mobile grain and the walls: "
                             "the shaken cup does not touch it")
        self.min_overlap = float(c.overlap.min())
        if amplitude is None:
            amplitude = 1e-3 * self.min_overlap
        amplitude = _check_number("amplitude", amplitude, positive=True)
        if amplitude >= self.min_overlap:
            raise InputError(f"an amplitude of {amplitude:.3g} m would open contacts: the "
                             f"smallest static overlap is {self.min_overlap:.3g} m (default "
                             "amplitude 1e-3 of it)")
        self.amplitude = amplitude
        self.dt_stable = base.dt
        if dt is not None:
            dt = _check_number("dt", dt, positive=True)
        self.dt = dt
        self.base = base
        self.static = base.wall_force().copy()
        self._unshaken = {}
        self.n_contacts = len(c)
        self.info = {"dt_stable": self.dt_stable, "min_overlap": self.min_overlap,
                     "contacts": self.n_contacts,
                     "dt_undamped_explicit": Simulation(packing, mu=mu,
                                                        dt_safety=dt_safety).dt}

    def rate(self, omega):
        """Slowest decay rate (1/s) expected of transients near omega."""
        return min(0.5 * self.xi * omega * omega, 1.0 / self.xi)

    def step_for(self, omega_max):
        """A time step <= the stable one with at least steps_per_period per period."""
        limit = 2.0 * math.pi / omega_max / self.steps_per_period
        return min(self.dt_stable if self.dt is None else self.dt, limit)

    def unshaken(self, dt, steps):
        """Force on the walls, z, of the packing left alone for ``steps`` steps of ``dt``.

        The static weight, and the slow relaxation of the residual force
        imbalance of the packing file (max |F| / mg ~ 1e-7: with W ~ 1e-14 m
        that is more than the inertial signal at the lowest frequencies). The
        broadband record is taken minus this one; the cross terms are of order
        (imbalance displacement) x W / delta^2, negligible. Cached per (dt, steps).
        """
        key = (dt, steps)
        if key not in self._unshaken:
            sim = self.fresh(dt, np.zeros_like)
            self._unshaken[key] = sim.record_wall_force(steps)[:, 2]
        return self._unshaken[key]

    def fresh(self, dt, drive):
        """A copy of the static state at step dt, the cup moving by ``drive(t)`` (vectorized)."""
        sim = self.base.copy()
        sim.dt = dt

        def motion(t):
            out = np.zeros((t.shape[0], 3))
            out[:, 2] = drive(t)
            return out

        sim.move_fixed(motion, vectorized=True)
        sim.reset_contact_events()
        return sim


def _sinusoid(exp, omega, W, periods, steady_tol, max_windows):
    """M~ at omega from one lock-in run at cup amplitude W; (mass, opened, slipped, info)."""
    period = 2.0 * math.pi / omega
    spp = int(math.ceil(period / exp.step_for(omega) - 1e-9))
    dt = period / spp
    settle = max(2, int(math.ceil(exp.decay / exp.rate(omega) / period)))
    ramp = 0.5 * settle * period

    def drive(t):
        s = np.where(t < ramp, np.sin(0.5 * np.pi * np.minimum(t, ramp) / ramp) ** 2, 1.0)
        return W * s * np.sin(omega * t)

    sim = exp.fresh(dt, drive)
    sim.run(steps=settle * spp)
    n = periods * spp
    a_hat = -omega * omega * 1j * W
    previous, windows, values = None, 0, []
    while True:
        t = sim.time + dt * np.arange(1, n + 1)
        f = sim.record_wall_force(n)[:, 2] - exp.static[2]
        f_hat = 2.0 / n * np.sum(f * np.exp(1j * omega * t))
        value = -f_hat / a_hat
        values.append(value)
        windows += 1
        if previous is not None and abs(value - previous) <= steady_tol * abs(value):
            break
        if windows >= max_windows:
            raise ConvergenceError(
                f"shake at omega = {omega:.6g} rad/s: no steady state after {settle} + "
                f"{windows * periods} periods (consecutive lock-in windows differ by "
                f"{abs(value - previous) / abs(value):.2e} > steady_tol = {steady_tol:g}); "
                "raise decay= or max_windows=")
        previous = value
    opened, slipped = sim.contact_events()
    info = {"dt": dt, "steps": sim.n_steps, "settle_periods": settle, "windows": windows}
    return values[-1], opened, slipped, info


def _broadband(exp, a, b, W, chirp_periods, points):
    """M~ on the FFT bins in [a, b] from one chirp run; (omega, mass, opened, slipped, info)."""
    # an exponential chirp over [a / CHIRP_MARGIN, b * CHIRP_MARGIN], so that its tapers
    # (the first and last 10 % of its time, 10 % of its log-frequency span each) lie
    # outside the band
    lo, hi = a / CHIRP_MARGIN, b * CHIRP_MARGIN
    dt = exp.step_for(b)  # accurate up to b; above it, in the taper, stable
    t_chirp = chirp_periods * 2.0 * math.pi / lo
    t_decay = exp.decay / min(exp.rate(a), exp.rate(b))
    steps = int(math.ceil((t_chirp + t_decay) / dt))
    taper = 0.1 * t_chirp
    growth = math.log(hi / lo) / t_chirp

    def drive(t):
        on = (t > 0.0) & (t < t_chirp)
        tc = np.clip(t, 0.0, t_chirp)
        phase = lo / growth * np.expm1(growth * tc)
        s = np.minimum(1.0, np.sin(0.5 * np.pi * np.minimum(tc, t_chirp - tc) / taper) ** 2)
        s = np.where(np.minimum(tc, t_chirp - tc) < taper, s, 1.0)
        return np.where(on, W * s * np.sin(phase), 0.0)

    sim = exp.fresh(dt, drive)
    f = sim.record_wall_force(steps)[:, 2] - exp.unshaken(dt, steps)
    t = dt * np.arange(1, steps + 1)
    w = drive(t)
    tail = max(1, steps // 10)
    window = np.ones(steps)
    window[-tail:] = np.cos(0.5 * np.pi * np.arange(1, tail + 1) / tail) ** 2
    nfft = 1 << int(math.ceil(math.log2(2 * steps)))
    F = np.fft.rfft(f * window, nfft)
    Wf = np.fft.rfft(w, nfft)
    freq = 2.0 * math.pi * np.fft.rfftfreq(nfft, dt)
    inband = np.flatnonzero((freq >= a) & (freq <= b))
    if inband.size == 0:
        raise InputError(f"band ({a:g}, {b:g}) rad/s holds no FFT bin of the record; widen it")
    if points is not None and inband.size > points:
        inband = inband[np.unique(np.linspace(0, inband.size - 1, int(points)).round()
                                  .astype(int))]
    omega = freq[inband]
    # numpy's FFT has the kernel e^{-i omega t}; the e^{-i omega t} time dependence needs
    # sum_k x(t_k) e^{+i omega t_k}, its complex conjugate for real records
    mass = np.conj(-F[inband] / (-(omega**2) * Wf[inband]))
    opened, slipped = sim.contact_events()
    info = {"dt": dt, "steps": steps, "chirp_time": t_chirp, "decay_time": t_decay,
            "resolution": float(freq[1])}
    return omega, mass, opened, slipped, info


def shake(packing, *, damping, omega=None, band=None, amplitude=None, friction="slip", mu=None,
          check_linearity=True, steps_per_period=64, dt=None, dt_safety=0.5, decay=10.0,
          periods=8, steady_tol=1e-4, max_windows=8, chirp_periods=0.5, points=256,
          on_contact_events="raise", progress=None, comm=None):
    """The effective mass of a packing measured by shaking its cup in the DEM.

    Parameters
    ----------
    packing : Packing
        A settled packing (walls ``fixed``), as for :class:`granslepc.LinearModel`.
    damping : Damping or DemDamping
        The contact dashpots: ``Damping("contact" | "proportional", xi)`` of the
        linear model (mapped by :func:`dem_damping`) or a DemDamping; xi > 0.
    omega : array_like, optional
        Sinusoidal sweep: one run per frequency (rad/s, > 0).
    band : (float, float), optional
        Broadband: one chirp run over ``0 < a < b`` rad/s; M~ at the FFT bins in
        the band (``points`` of them, evenly spaced, or all if None).
    amplitude : float, optional
        Cup amplitude W in m; default 1e-3 of the smallest static overlap.
    friction : {"slip", "stick"}
        "slip": frictionless (mu = 0, no tangential springs, no rotations);
        "stick": Mindlin springs with mu (default inf, perfect stick).
    mu : float, optional
        Coulomb coefficient with "stick" (slips are counted when finite).
    check_linearity : bool
        Repeat every run at W/2; ``linearity`` = |M~(W) - M~(W/2)| / |M~(W)|.
    steps_per_period : int
        At least this many steps per period of the highest frequency driven
        (phase error ~ (2 pi / steps_per_period)^2 / 12).
    dt : float, optional
        Upper bound of the step (s); default the undamped stability bound
        times ``dt_safety``.
    decay : float
        e-folds of the slowest expected transient waited for (sinusoidal,
        before the lock-in) and recorded (broadband, after the chirp).
    periods : int
        Periods per lock-in window.
    steady_tol, max_windows : float, int
        Sinusoidal: windows until two consecutive ones agree to ``steady_tol``
        (relative), at most ``max_windows`` (then ConvergenceError).
    chirp_periods : float
        Broadband: chirp duration in periods of its lowest frequency a / 1.6
        (the record is this plus the decay of the transients).
    on_contact_events : {"raise", "report"}
        What to do when contacts open or slip during a run.
    progress : callable, optional
        ``progress(done, total)`` after each run (sinusoidal: frequencies and
        their halved-amplitude repeats).
    comm : mpi4py communicator, optional
        Sinusoidal: the frequencies are split across its ranks, results
        gathered (every rank returns the whole result). Default: this process.

    Returns
    -------
    EffectiveMass
        method "dem", with ``amplitude``, ``linearity`` and the contact events.

    Raises
    ------
    InputError
        Omega <= 0 or non-finite, both or neither of omega and band, an
        amplitude at or above the smallest overlap (it would open contacts), a
        packing without wall contacts, no damping, contacts that opened or
        slipped during a run (unless ``on_contact_events="report"``).
    ConvergenceError
        No steady state within ``max_windows`` lock-in windows.
    """
    from ..effective_mass import EffectiveMass

    if (omega is None) == (band is None):
        raise InputError("shake needs exactly one of omega= (sinusoidal sweep) or band= "
                         "(broadband chirp)")
    if on_contact_events not in ("raise", "report"):
        raise InputError(f"on_contact_events must be 'raise' or 'report', got "
                         f"{on_contact_events!r}")
    periods = int(_check_number("periods", periods, positive=True))
    steady_tol = _check_number("steady_tol", steady_tol, positive=True)
    max_windows = max(2, int(_check_number("max_windows", max_windows, positive=True)))
    if band is not None:
        try:
            a, b = (float(v) for v in band)
        except (TypeError, ValueError):
            raise InputError(f"band must be (a, b) in rad/s, got {band!r}") from None
        if not (math.isfinite(a) and math.isfinite(b) and 0 < a < b):
            raise InputError(f"band must be (a, b) with 0 < a < b rad/s, got {band!r}")
    else:
        w = _omega_list(omega)
    exp = _Experiment(packing, damping, friction, mu, dt, dt_safety, amplitude,
                      steps_per_period, decay)
    W = exp.amplitude
    common = {"method": "dem", "xi": exp.xi, "damping_model": exp.damping.model,
              "friction": friction, "amplitude": W}
    info = dict(exp.info, drive="broadband" if band is not None else "sinusoidal")

    def check_events(opened, slipped, where):
        if (opened or slipped) and on_contact_events == "raise":
            raise InputError(f"shake {where}: {opened} contact(s) opened and {slipped} reached "
                             f"the Coulomb cap at amplitude {W:.3g} m (smallest static overlap "
                             f"{exp.min_overlap:.3g} m): the response is not linear; lower "
                             "amplitude= (or pass on_contact_events='report')")

    if band is not None:
        runs = 2 if check_linearity else 1
        om, mass, opened, slipped, run = _broadband(exp, a, b, W, chirp_periods, points)
        check_events(opened, slipped, f"over the band ({a:g}, {b:g}) rad/s")
        if progress is not None:
            progress(1, runs)
        linearity = np.full(om.size, np.nan)
        if check_linearity:
            _, half, o2, s2, _ = _broadband(exp, a, b, 0.5 * W, chirp_periods, points)
            linearity = np.abs(mass - half) / np.abs(mass)
            run["half_amplitude_events"] = (o2, s2)
            if progress is not None:
                progress(2, runs)
        info.update(run)
        return EffectiveMass(omega=om, mass=mass, linearity=linearity,
                             opened_contacts=np.full(om.size, opened),
                             slipped_contacts=np.full(om.size, slipped), info=info, **common)

    from .._mpi import mpi_comm, on_every_rank
    mpi = None if comm is None else mpi_comm(comm)
    size, rank = (1, 0) if mpi is None else (mpi.size, mpi.rank)
    mine = np.array_split(np.arange(w.size), size)[rank]
    runs = mine.size * (2 if check_linearity else 1)
    out = {}

    def work():
        done = 0
        for i in mine:
            value, opened, slipped, run = _sinusoid(exp, float(w[i]), W, periods, steady_tol,
                                                    max_windows)
            check_events(opened, slipped, f"at omega = {w[i]:.6g} rad/s")
            done += 1
            if progress is not None:
                progress(done, runs)
            lin = np.nan
            if check_linearity:
                half, o2, s2, _ = _sinusoid(exp, float(w[i]), 0.5 * W, periods, steady_tol,
                                            max_windows)
                lin = abs(value - half) / abs(value)
                done += 1
                if progress is not None:
                    progress(done, runs)
            out[int(i)] = (value, lin, opened, slipped, run)

    if mpi is None:
        work()
    else:
        on_every_rank(mpi, work)
        for part in mpi.allgather(out):
            out.update(part)
    order = range(w.size)
    info["runs"] = [out[i][4] for i in order]
    return EffectiveMass(omega=w, mass=np.array([out[i][0] for i in order]),
                         linearity=np.array([out[i][1] for i in order]),
                         opened_contacts=np.array([out[i][2] for i in order]),
                         slipped_contacts=np.array([out[i][3] for i in order]),
                         info=info, **common)
