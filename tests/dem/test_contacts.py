"""Contact law of the DEM against exact answers (PHYSICS.md sections 2 and 7.3)."""

import math

import numpy as np
import pytest

from granslepc import Grains, InputError, Packing
from granslepc.dem import DemDamping, Simulation

EPS = np.finfo(float).eps
G = Grains()
R = G.radius


def pair(x0, x1, *, box=(1e-2, 1e-2, 1e-2), periodic=(False, False, False), radii=(R, R),
         fixed=(False, False)):
    return Packing(positions=[x0, x1], radii=radii, fixed=fixed, box=box,
                   periodic=np.array(periodic), gravity=[0.0, 0.0, 0.0])


def pressed_pair(overlap, **kw):
    c = np.array([5e-3, 5e-3, 5e-3])
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    return pair(c - (R - overlap / 2) * n, c + (R - overlap / 2) * n, **kw), n


@pytest.mark.slow
@pytest.mark.parametrize("v0", [0.05, 1.0])
def test_head_on_hertz_collision(v0):
    """Maximum overlap and contact time of an elastic collision (PHYSICS.md 7.3).

    With dt = t_c / 2000 the Verlet error is ~ (omega dt)^2 ~ (pi / 2000)^2 = 2.5e-6, and
    sampling the maximum (or interpolating the contact ends) every dt costs as much:
    tolerance 1e-5. The contact-time constant is the exact one,
    t_c = (4/5) B(2/5, 1/2) (15/16)^{2/5} (m*^2 / (R* E*^2 v0))^{1/5}, 2.868266 (the
    rounded 2.868 of PHYSICS.md is off by 1e-4).
    """
    from scipy.special import beta

    m = G.mass()
    mstar, rstar, estar = m / 2, R / 2, G.effective_young
    dmax = (15 * mstar * v0**2 / (16 * estar * math.sqrt(rstar))) ** 0.4
    tc = 0.8 * beta(0.4, 0.5) * (15 / 16) ** 0.4 * (mstar**2 / (rstar * estar**2 * v0)) ** 0.2
    gap = 0.05 * dmax  # some 30 steps of approach before the contact
    sim = Simulation(pair([4e-3, 5e-3, 5e-3], [4e-3 + 2 * R + gap, 5e-3, 5e-3]), mu=math.inf,
                     dt=tc / 2000)
    sim.velocities[0, 0], sim.velocities[1, 0] = v0 / 2, -v0 / 2
    times, overlaps = [], []

    def record(s):
        times.append(s.time)
        overlaps.append(2 * R - (s.positions[1, 0] - s.positions[0, 0]))

    sim.run(until=gap / v0 + 1.2 * tc, callback=record)
    t, d = np.array(times), np.array(overlaps)
    on = np.flatnonzero(d > 0)
    assert on.size and on[0] > 0 and on[-1] < d.size - 1, "the grains must touch, then separate"
    # contact start and end by linear interpolation of the overlap
    a, b = on[0], on[-1]
    t_in = t[a - 1] + (t[a] - t[a - 1]) * (-d[a - 1]) / (d[a] - d[a - 1])
    t_out = t[b] + (t[b + 1] - t[b]) * d[b] / (d[b] - d[b + 1])
    assert abs(d.max() / dmax - 1) < 1e-5
    assert abs((t_out - t_in) / tc - 1) < 1e-5
    # elastic: the rebound speed equals the impact speed (Verlet is symplectic: the
    # (omega dt)^2 energy error during the contact does not accumulate; measured 2e-9)
    vrel = sim.velocities[0, 0] - sim.velocities[1, 0]
    assert abs(vrel / v0 + 1) < 1e-6


def test_tangential_spring_objective_under_rigid_rotation():
    """A pre-loaded contact rotated rigidly keeps its force, rotated with it."""
    p, n = pressed_pair(1e-6)
    sim = Simulation(p, mu=math.inf)
    t = np.cross(n, [0.0, 0.0, 1.0])
    t /= np.linalg.norm(t)
    shear = 2e-8
    du = np.zeros((2, 3))
    du[1] = shear * t
    sim.displace(du, np.zeros((2, 3)))
    f0 = sim.forces()[1]
    tau0 = sim.torques()
    ft0 = sim.contacts().tangential_force[0]
    assert np.linalg.norm(ft0) > 0.5 * 8 * G.effective_shear * math.sqrt(R / 2 * 1e-6) * shear
    for axis in ([0.0, 0.0, 1.0], [1.0, -0.3, 0.2], n):
        s = sim.copy()
        k = np.asarray(axis) / np.linalg.norm(axis)
        theta = 1e-6
        rot = (math.cos(theta) * np.eye(3) + math.sin(theta) * np.cross(np.eye(3), k)
               + (1 - math.cos(theta)) * np.outer(k, k))
        centre = s.positions.mean(axis=0)
        new = (s.positions - centre) @ rot.T + centre
        s.displace(new - s.positions, np.tile(theta * k, (2, 1)))
        f1 = s.forces()[1]
        # second-order error of the incremental update: k_t theta^2 |branch| + theta^2 |F|
        kt = 8 * G.effective_shear * math.sqrt(R / 2 * 1e-6)
        tol = 4 * (kt * theta**2 * 2 * R + theta**2 * np.linalg.norm(f0)) \
            + 1e3 * EPS * np.linalg.norm(f0)
        assert np.linalg.norm(f1 - rot @ f0) < tol
        assert np.linalg.norm(s.torques() - tau0 @ rot.T) < tol * 2 * R


@pytest.mark.parametrize("mu", [0.3, math.inf])
def test_stick_below_and_slide_above_coulomb_cap(mu):
    overlap = 1e-6
    p, n = pressed_pair(overlap)
    sim = Simulation(p, mu=mu)
    a = math.sqrt(R / 2 * overlap)
    fn = 4 / 3 * G.effective_young * a * overlap
    kt = 8 * G.effective_shear * a
    t = np.cross(n, [0.0, 0.0, 1.0])
    t /= np.linalg.norm(t)
    slip_at = 0.3 * fn / kt
    steps = 40
    h = 2.0 * slip_at / steps
    du = np.zeros((2, 3))
    du[1] = h * t
    for k in range(1, steps + 1):
        sim.displace(du, np.zeros((2, 3)))
        c = sim.contacts()
        d = c.overlap[0]
        assert abs(c.normal_force[0] / (4 / 3 * G.effective_young * math.sqrt(R / 2 * d) * d)
                   - 1) < 1e3 * EPS
        ft = c.tangential_force[0]
        s = k * h
        # the chord shear lengthens the branch by s^2 / (2r), which changes k_t along the
        # path, and turns the tangent plane (and the force with it) by s / r
        rel = (s**2 / (4 * R)) / overlap + s / (2 * R) + 1e3 * EPS
        expected = kt * s if (mu == math.inf or kt * s <= mu * fn) else mu * fn
        assert np.linalg.norm(ft + expected * t) <= 2 * rel * expected
    # Newton's third law and the torque lever arms R - delta/2
    f = sim.forces()
    assert np.linalg.norm(f.sum(axis=0)) < 1e3 * EPS * fn
    c = sim.contacts()
    lever = R - c.overlap[0] / 2
    normal = c.branch[0] / np.linalg.norm(c.branch[0])
    tq = -lever * np.cross(normal, c.tangential_force[0])
    assert np.linalg.norm(sim.torques()[0] - tq) < 1e3 * EPS * np.linalg.norm(tq)
    assert np.linalg.norm(sim.torques()[1] - tq) < 1e3 * EPS * np.linalg.norm(tq)
    if mu < math.inf:
        assert sim.dissipated_energy > 0


def test_periodic_image_sees_the_same_force():
    """A pair touching across the x boundary equals its unwrapped copy."""
    L = 6e-3
    box = (L, L, L)
    n = np.array([1.0, 0.2, -0.1]) / np.linalg.norm([1.0, 0.2, -0.1])
    r = 2 * R - 1e-6
    x0 = np.array([0.4e-3, 3e-3, 3e-3])
    x1 = x0 - r * n
    wrapped = pair(x0, x1 + [L, 0, 0], box=box, periodic=(True, True, True))
    inside = pair(x0 + [2.5e-3, 0, 0], x1 + [2.5e-3, 0, 0], box=box,
                  periodic=(False, False, False))
    sims = [Simulation(p, mu=0.5, damping=DemDamping.constant(1e-3)) for p in (wrapped, inside)]
    for s in sims:
        s.velocities[0] = [0.0, 1e-3, -2e-3]
        s.angular_velocities[1] = [0.5, 0.0, 0.3]
        s.run(steps=5)
    f = [s.forces() for s in sims]
    tq = [s.torques() for s in sims]
    scale = np.abs(f[1]).max()
    assert scale > 0
    assert np.abs(f[0] - f[1]).max() < 1e-8 * scale  # positions differ by round-off of L
    assert np.abs(tq[0] - tq[1]).max() < 1e-8 * scale * R
    assert len(sims[0].contacts()) == 1


@pytest.mark.parametrize("damping", [DemDamping.proportional(2e-7),
                                     DemDamping.constant(1.0, 0.5)])
def test_energy_balance_with_damping(damping):
    """kinetic + elastic + dissipated is conserved through a damped oblique collision.

    Frictionless (normal dashpot only; spin is free). Velocity
    Verlet with the dashpot work accounted over the displacement it drives is
    second order while the grains touch; the step in which the contact opens
    (where the Hertz force is not smooth and a constant dashpot jumps) adds a
    first-order part, so the balance error must fall at least ~4x when dt is
    divided by 4.
    """
    def run(factor):
        p, _ = pressed_pair(2e-7)
        s = Simulation(p, mu=0.0, damping=damping)
        s.dt = s.dt * factor
        s.velocities[0] = [0.02, -0.01, 0.03]
        s.angular_velocities[1] = [10.0, -20.0, 5.0]
        s.displace(np.zeros((2, 3)), np.zeros((2, 3)))  # forces with these velocities
        e0 = s.total_energy()
        s.run(until=3e-5)
        assert len(s.contacts()) == 0, "the grains must have separated"
        assert s.dissipated_energy > 0.05 * e0
        return abs(s.total_energy() + s.dissipated_energy - e0) / e0

    coarse, fine = run(0.25), run(0.0625)
    assert coarse < 2e-3
    assert fine < coarse / 3


def test_bad_simulation_inputs():
    p, _ = pressed_pair(1e-7)
    for kw in ({"mu": -1.0}, {"mu": float("nan")}, {"dt": 0.0}, {"dt": float("inf")},
               {"skin": -1e-4}, {"damping": "strong"}):
        with pytest.raises(InputError):
            Simulation(p, **kw)
    with pytest.raises(InputError):
        DemDamping("viscous", xi=1.0)
    with pytest.raises(InputError):
        DemDamping.proportional(-1e-3)
    small = pair([1e-3, 1e-3, 1e-3], [3.5e-3, 1e-3, 1e-3], box=(4.2e-3, 1e-2, 1e-2),
                 periodic=(True, False, False))
    with pytest.raises(InputError, match="periodic box length"):
        Simulation(small)


def test_booleans_are_not_numbers():
    p, _ = pressed_pair(1e-7)
    for kw in ({"mu": True}, {"dt": True}, {"skin": True}):
        with pytest.raises(InputError, match=next(iter(kw))):
            Simulation(p, **kw)
    with pytest.raises(InputError, match="DemDamping.xi"):
        DemDamping.proportional(True)


def test_stress_needs_a_fully_periodic_box():
    p, _ = pressed_pair(1e-7)  # not periodic
    with pytest.raises(InputError, match="periodic along x, y and z"):
        Simulation(p).pressure()


def test_displace_names_a_bad_shape():
    sim = Simulation(pressed_pair(1e-7)[0])
    with pytest.raises(InputError, match=r"du must have shape \(3,\) or \(2, 3\)"):
        sim.displace(np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(InputError, match="dtheta"):
        sim.displace(np.zeros(3), np.zeros((2, 2)))
