"""Dynamics of small clusters: energy conservation, moving walls, damping models, copies."""

import math

import numpy as np
import pytest

import granslepc.data
from granslepc import Grains, InputError
from granslepc.dem import DemDamping, Simulation, protocol

G = Grains()


@pytest.fixture(scope="module")
def cluster():
    """20 grains jammed at 1 MPa in a fully periodic box (frictionless compression)."""
    rng = np.random.default_rng([7, 0])
    packing, pressure = protocol._jam(G.radius * np.ones(20), rng, G, 1e6,
                                      protocol.ProtocolSettings(), lambda *a: None)
    assert abs(pressure / 1e6 - 1) < 0.05
    return packing


def _vibrate(sim, rng, fraction):
    """Random velocities and spins with kinetic energy ``fraction`` of the elastic energy."""
    n = sim.n_grains
    v = rng.normal(size=(n, 3))
    v -= v.mean(axis=0)
    w = rng.normal(size=(n, 3)) / G.radius
    ke = 0.5 * (sim.masses[:, None] * v**2).sum() + 0.5 * (sim.inertia[:, None] * w**2).sum()
    scale = math.sqrt(fraction * sim.elastic_energy() / ke)
    sim.velocities[:] = scale * v
    sim.angular_velocities[:] = scale * w
    sim.displace(np.zeros((n, 3)), np.zeros((n, 3)))


@pytest.mark.slow
@pytest.mark.parametrize("mu", [0.0, math.inf])
def test_energy_drift_undamped_jammed_cluster(cluster, mu):
    """Total energy drift below 1e-6 relative over 1e4 steps, no damping, no gravity.

    Vibrations of kinetic energy 1e-4 of the elastic energy (the linear regime).
    Frictionless, the error is the O(dt^2) one of velocity Verlet (~1e-8 here);
    with stick springs the incremental Mindlin law, whose k_t follows sqrt(delta),
    adds a non-conservative part that grows like the cube of the amplitude
    (1.4e-7 here, 3e-6 at ten times the energy).
    """
    sim = Simulation(cluster, mu=mu, gravity=np.zeros(3))
    sim.dt = sim.dt / 4
    n_contacts = len(sim.contacts())
    _vibrate(sim, np.random.default_rng(1), 1e-4)
    e0 = sim.total_energy()
    energies = []
    sim.run(steps=10_000, callback=lambda s: energies.append(s.total_energy()),
            callback_every=10)
    assert len(energies) == 1000
    assert len(sim.contacts()) == n_contacts, "small vibrations keep the contact network"
    drift = np.abs(np.array(energies) - e0).max() / e0
    assert drift < 1e-6
    # and it did vibrate: the kinetic energy is not negligible
    assert sim.kinetic_energy() > 1e-6 * e0


@pytest.mark.parametrize("damping", [DemDamping.proportional(2e-8),
                                     DemDamping.contact(2e-8)])
def test_energy_balance_damped_stick_cluster(cluster, damping):
    """kinetic + elastic + dissipated (normal and tangential dashpots, with spins) = E0."""
    sim = Simulation(cluster, mu=math.inf, gravity=np.zeros(3), damping=damping)
    sim.dt = sim.dt / 4
    _vibrate(sim, np.random.default_rng(5), 1e-4)
    e0 = sim.total_energy()
    k0 = sim.kinetic_energy()
    sim.run(steps=10_000)
    assert sim.dissipated_energy > 0.2 * k0  # the dashpots did work
    assert abs(sim.total_energy() + sim.dissipated_energy - e0) / e0 < 1e-6


def test_contact_damping_uses_mean_stiffness(cluster):
    sim = Simulation(cluster, mu=math.inf, gravity=np.zeros(3),
                     damping=DemDamping.contact(1e-7))
    c = sim.contacts()
    a = np.sqrt(G.radius / 2 * c.overlap)
    kn, kt = sim.contact_stiffness_means
    assert abs(kn / np.mean(2 * G.effective_young * a) - 1) < 1e-12
    assert abs(kt / np.mean(8 * G.effective_shear * a) - 1) < 1e-12
    given = Simulation(cluster, gravity=np.zeros(3), damping=DemDamping.contact(1e-7, 2e5, 1e5))
    assert given.contact_stiffness_means == (2e5, 1e5)
    _vibrate(sim, np.random.default_rng(2), 1e-3)
    k0 = sim.kinetic_energy()
    sim.run(steps=2000)
    assert sim.kinetic_energy() < k0 and sim.dissipated_energy > 0


def test_contact_damping_mean_is_the_linear_models():
    """On the shipped N = 14 packing (walls pressed together far harder than the mobile
    grains) the DEM's mean stiffnesses leave out wall-wall contacts, like the linear model.

    Both compute each overlap from the positions (absolute error ~ eps 2R), so k ~ sqrt(delta)
    agrees to ~ eps 2R / delta_min per contact.
    """
    from granslepc import Packing
    from granslepc._petsc import PETSc
    from granslepc.model import LinearModel
    packing = Packing.load(granslepc.data.packing_path("N14"))
    sim = Simulation(packing, mu=math.inf, damping=DemDamping.contact(1e-6))
    model = LinearModel.from_packing(packing, friction="stick", comm=PETSc.COMM_SELF)
    assert model.removed_rattlers.size == 0  # same contacts on both sides
    from granslepc.network import WALL_WALL, ContactNetwork
    assert (ContactNetwork.from_packing(packing).kind == WALL_WALL).any()  # some to leave out
    c = sim.contacts()
    # the DEM does not even list pairs of two wall grains (they never move relative to
    # each other): every contact it sees involves a mobile grain
    mobile = ~(packing.fixed[c.i] & packing.fixed[c.j])
    assert mobile.all()
    tol = 8 * np.finfo(float).eps * 2 * G.radius / c.overlap[mobile].min()
    np.testing.assert_allclose(sim.contact_stiffness_means, model.mean_contact_stiffness,
                               rtol=tol, atol=0)


def test_copy_is_independent_and_symmetric_differences(cluster):
    """Two copies displaced by +h u and -h u give a central difference of the forces."""
    sim = Simulation(cluster, mu=math.inf, gravity=np.zeros(3))
    rng = np.random.default_rng(3)
    n = sim.n_grains
    u = rng.normal(size=(n, 3))
    th = rng.normal(size=(n, 3)) / G.radius
    h = 1e-3 * sim.contacts().overlap.min()
    plus, minus = sim.copy(), sim.copy()
    plus.displace(h * u, h * th)
    minus.displace(-h * u, -h * th)
    np.testing.assert_array_equal(sim.positions, cluster.positions)
    assert not np.array_equal(plus.positions, minus.positions)
    d1 = (plus.forces() - minus.forces()) / (2 * h)
    plus2, minus2 = sim.copy(), sim.copy()
    plus2.displace(2 * h * u, 2 * h * th)
    minus2.displace(-2 * h * u, -2 * h * th)
    d2 = (plus2.forces() - minus2.forces()) / (4 * h)
    # a smooth response: the central differences agree to O(h^2)
    assert np.abs(d1 - d2).max() < 1e-4 * np.abs(d1).max()


def test_moving_wall_is_followed_and_pushes():
    """A grain resting on a fixed grain; the wall moves up, the grain is lifted with it."""
    from granslepc import Packing
    R = G.radius
    m = G.mass()
    delta = (m * 9.8 / (4 / 3 * G.effective_young * math.sqrt(R / 2))) ** (2 / 3)
    p = Packing(positions=[[3e-3, 3e-3, 1e-3], [3e-3, 3e-3, 3e-3 - delta]], radii=[R, R],
                fixed=[True, False], box=[6e-3, 6e-3, 1e-2], periodic=np.array([True, True, False]))
    sim = Simulation(p, mu=math.inf, damping=DemDamping.proportional(1e-6))
    # static equilibrium at the Hertz overlap carrying the weight
    assert sim.max_unbalanced_ratio() < 1e-9
    np.testing.assert_allclose(sim.wall_force(), [0, 0, -m * 9.8], rtol=1e-9, atol=1e-15)
    amplitude = 1e-2 * delta
    period = 200 * sim.dt
    def wall(t):
        return np.array([0.0, 0.0, amplitude * math.sin(2 * math.pi * t / period)])

    per_grain = sim.copy()
    sim.move_fixed(wall)
    per_grain.move_fixed(lambda t: wall(t)[None, :])  # (n_fixed, 3): the step-by-step path
    sim.run(steps=50)
    per_grain.run(steps=50)
    np.testing.assert_allclose(per_grain.positions, sim.positions, rtol=0, atol=1e-15 * R)
    np.testing.assert_allclose(per_grain.forces(), sim.forces(), rtol=0,
                               atol=1e-6 * m * 9.8)
    np.testing.assert_allclose(sim.positions[0, 2] - 1e-3,
                               amplitude * math.sin(2 * math.pi * sim.time / period),
                               rtol=0, atol=1e-12 * amplitude + 1e-18)
    assert sim.positions[1, 2] > 3e-3 - delta
    assert sim.wall_work != 0.0
    sim.move_fixed(None)
    t = sim.time
    sim.dt = sim.dt / 2  # changing the step keeps the time simulated so far
    assert sim.time == t
    sim.run(steps=2)
    assert abs(sim.time - (t + 2 * sim.dt)) <= 4 * np.finfo(float).eps * sim.time
    z = sim.positions[0, 2]
    sim.run(steps=10)
    assert sim.positions[0, 2] == z
    with pytest.raises(InputError):
        sim.move_fixed(3.0)
    with pytest.raises(InputError, match="shape"):
        sim.move_fixed(lambda t: np.zeros(2))
    with pytest.raises(InputError):
        sim.run(steps=1, until=1.0)


@pytest.mark.parametrize("xi", [0.0, 1e-6])
def test_energy_balance_with_a_shaken_wall(xi):
    """kinetic + elastic + gravitational + dissipated - wall work is conserved while the wall
    moves (amplitude 0.3 of the static overlap: the contact stays closed).

    Balance over a window [t1, t2] after the start. Undamped, the only error is Verlet's
    and the trapezoidal wall work's, O(dt^2): a quarter when dt halves. With dashpots,
    their work is summed with the power at the end of each step, which adds the
    end-point term dt (P(t2) - P(t1)) / 2 <= dt max|P|, about 2 dt / (t2 - t1) of the
    dissipated energy (max|P| ~ twice the mean): first order, not accumulating.
    """
    def run(factor):
        sim = _resting_grain(damping=DemDamping.proportional(xi) if xi else None)
        sim.dt = sim.dt * factor
        delta = 2 * G.radius - (sim.positions[1, 2] - sim.positions[0, 2])
        amplitude, period = 0.3 * delta, 2e-5
        sim.move_fixed(lambda t: np.array([0.0, 0.0, amplitude * math.sin(2 * math.pi * t
                                                                           / period)]))
        t1, t2 = 1e-5, 5e-5
        sim.run(until=t1)
        e1 = sim.total_energy() + sim.dissipated_energy - sim.wall_work
        w1, d1 = sim.wall_work, sim.dissipated_energy
        sim.run(until=t2)
        assert len(sim.contacts()) == 1
        residual = sim.total_energy() + sim.dissipated_energy - sim.wall_work - e1
        return residual, abs(sim.wall_work - w1), sim.dissipated_energy - d1, sim.dt, t2 - t1

    (coarse, work, dissipated, dt, window), (fine, *_) = run(1.0), run(0.5)
    assert work > 0
    if xi == 0:
        assert abs(coarse) < 1e-2 * work and abs(fine) < abs(coarse) / 3  # second order
    else:
        assert dissipated > 0.1 * work  # the dashpots matter
        assert abs(coarse) < 2 * dt / window * dissipated
        assert abs(fine) < 0.6 * abs(coarse)  # first order (the end-point term)


def _resting_grain(**kw):
    from granslepc import Packing
    R = G.radius
    m = G.mass()
    delta = (m * 9.8 / (4 / 3 * G.effective_young * math.sqrt(R / 2))) ** (2 / 3)
    p = Packing(positions=[[3e-3, 3e-3, 1e-3], [3e-3, 3e-3, 3e-3 - delta]], radii=[R, R],
                fixed=[True, False], box=[6e-3, 6e-3, 1e-2], periodic=np.array([True, True, False]))
    return Simulation(p, mu=math.inf, **kw)


def test_time_step_follows_the_damped_stability_bound(caplog):
    """dt(xi) = dt(0) (sqrt(1 + zeta^2) - zeta), zeta = xi omega / 2 (PHYSICS.md section 8)."""
    undamped = _resting_grain()
    omega = 2 * undamped.dt_safety / undamped.dt
    xi = 0.8e-3
    damped = _resting_grain(damping=DemDamping.proportional(xi))
    zeta = xi * omega / 2
    assert zeta > 10  # the dashpots, not the springs, limit the step
    expected = undamped.dt / (math.sqrt(1 + zeta**2) + zeta)  # = sqrt(1 + zeta^2) - zeta
    assert abs(damped.dt / expected - 1) < 1e-12
    # stable at that step: a kicked grain comes back to rest without blowing up
    damped.velocities[1] = [1e-7, -2e-7, 1e-7]
    damped.displace(np.zeros((2, 3)), np.zeros((2, 3)))
    e0 = damped.total_energy()
    damped.run(steps=5000)
    assert damped.total_energy() <= e0
    assert np.abs(damped.velocities[1]).max() < 2e-7
    with caplog.at_level("WARNING", logger="granslepc.dem.simulation"):
        _resting_grain(damping=DemDamping.proportional(xi), dt=10 * expected)
    assert "stability bound" in caplog.text


def test_history_survives_rebuilds_and_periodic_wrap():
    """A loaded tangential spring carried rigidly across the box keeps its force."""
    from granslepc import Packing
    R = G.radius
    L = 6e-3
    n = np.array([0.0, 0.6, 0.8])
    c = np.array([3e-3, 3e-3, 3e-3])
    r = 2 * R - 1e-6
    p = Packing(positions=[c - r / 2 * n, c + r / 2 * n], radii=[R, R], fixed=[False, False],
                box=[L, L, L], periodic=np.array([True, True, True]), gravity=[0, 0, 0])
    sim = Simulation(p, mu=math.inf)
    du = np.zeros((2, 3))
    du[1] = 5e-8 * np.cross(n, [1.0, 0.0, 0.0])
    sim.displace(du, np.zeros((2, 3)))
    f0 = sim.forces().copy()
    ft0 = sim.contacts().tangential_force[0].copy()
    assert np.linalg.norm(ft0) > 0
    step = np.tile([0.35 * R, 0.1 * R, 0.0], (2, 1))  # beyond the half skin every time
    for _ in range(30):  # 10.5 R along x: across the periodic boundary, many rebuilds
        sim.displace(step, np.zeros((2, 3)))
    assert sim.positions[0, 0] > L
    assert len(sim.contacts()) == 1
    eps = np.finfo(float).eps
    tol = 1e3 * eps * np.linalg.norm(f0)
    assert np.linalg.norm(sim.contacts().tangential_force[0] - ft0) < tol
    # the overlap is recomputed from positions rounded to |x| eps at each of 30 moves
    tol_n = 1.5 * 30 * eps * np.abs(sim.positions).max() / 1e-6 * np.abs(f0).max()
    assert np.abs(sim.forces() - f0).max() < tol_n
    wrapped = sim.to_packing()
    assert (wrapped.positions[:, :] >= 0).all() and (wrapped.positions < L).all()


@pytest.mark.parametrize("mu", [0.0, math.inf])
def test_proportional_dashpots_are_xi_times_the_stiffness(mu):
    """Dashpot response = xi x (stiffness response) of the same displacement (B = xi K).

    On the shipped N = 14 packing: F(v) - F(0) against xi (F(+h v) - F(-h v)) / (2h),
    forces and torques. They differ only by the prestress (geometric) term of the
    stiffness, a force (f/r) P (u_j - u_i) on j per contact, which the dashpots do not
    have: it is computed here and added to the dashpot side; what is left is the
    finite-difference error O((h/delta)^2) and the roundoff of the displaced positions.
    """
    from granslepc import Packing
    packing = Packing.load(granslepc.data.packing_path("N14"))
    xi = 1e-6
    sim = Simulation(packing, mu=mu, damping=DemDamping.proportional(xi))
    n = sim.n_grains
    rng = np.random.default_rng(4)
    v = rng.normal(size=(n, 3)) * 1e-9
    w = rng.normal(size=(n, 3)) * 1e-9 / G.radius
    v[sim.fixed] = 0.0
    w[sim.fixed] = 0.0
    base = np.concatenate([sim.forces(), sim.torques() / G.radius])
    moving = sim.copy()
    moving.velocities[:] = v
    moving.angular_velocities[:] = w
    moving.displace(np.zeros((n, 3)), np.zeros((n, 3)))
    damp = np.concatenate([moving.forces(), moving.torques() / G.radius]) - base
    h = 1e-3 * sim.contacts().overlap.min() / 1e-9

    def central(step):
        plus, minus = sim.copy(), sim.copy()
        plus.displace(step * v, step * w)
        minus.displace(-step * v, -step * w)
        return (np.concatenate([plus.forces(), plus.torques() / G.radius])
                - np.concatenate([minus.forces(), minus.torques() / G.radius])) / (2 * step)

    stiff, coarse = central(h), central(2 * h)
    # the O(h^2) error of the central difference: a third of its change when h doubles;
    # and its roundoff: the displacement h v is added to positions |x| ~ 1e-2 m, so it is
    # rounded to eps |x| absolute, relative eps |x| / (h |v|)
    fd_error = np.linalg.norm(coarse - stiff) / 3 / np.linalg.norm(stiff)
    roundoff = np.finfo(float).eps * np.abs(sim.positions).max() / (h * np.sqrt(np.mean(
        v[~sim.fixed] ** 2)))
    c = sim.contacts()
    r = np.linalg.norm(c.branch, axis=1)
    nrm = c.branch / r[:, None]
    du = v[c.j] - v[c.i]
    geo = (c.normal_force / r)[:, None] * (du - (du * nrm).sum(axis=1)[:, None] * nrm)
    K_geo = np.zeros((n, 3))
    np.add.at(K_geo, c.j, geo)
    np.add.at(K_geo, c.i, -geo)
    geometric = np.concatenate([K_geo, np.zeros((n, 3))])
    rel = np.linalg.norm(damp - xi * (stiff - geometric)) / np.linalg.norm(damp)
    assert np.linalg.norm(damp) > 0
    assert rel < 2 * fd_error + roundoff


@pytest.mark.parametrize("ratio", [0.8, 1.0, 1.5])
def test_shaken_grain_on_the_wall_matches_the_exact_effective_mass(ratio):
    """PHYSICS.md 7.1: one grain on the driven wall, proportional dashpots.

    The wall moves W cos(omega t) (W = 1e-3 of the static overlap); after the
    transients the grain's displacement, locked in over five periods, gives
    M~/m = u/W = k (1 - i omega xi) / (k (1 - i omega xi) - m omega^2) with k the
    Hertz tangent stiffness at F_n = m g. Velocity Verlet with the predicted
    end-of-step velocity in the dashpots is second order: error < (omega dt)^2,
    plus the Hertz nonlinearity of the first harmonic, O((W / delta)^2).
    """
    R, m, E = G.radius, G.mass(), G.effective_young
    delta = (m * 9.8 / (4 / 3 * E * math.sqrt(R / 2))) ** (2 / 3)
    k = 2 * E * math.sqrt(R / 2 * delta)
    w0 = math.sqrt(k / m)
    zeta = 0.3
    xi = 2 * zeta / w0
    omega = ratio * w0
    period = 2 * math.pi / omega
    steps_per_period = 400
    from granslepc import Packing
    p = Packing(positions=[[3e-3, 3e-3, 1e-3], [3e-3, 3e-3, 3e-3 - delta]], radii=[R, R],
                fixed=[True, False], box=[6e-3, 6e-3, 1e-2], periodic=np.array([True, True, False]))
    sim = Simulation(p, mu=math.inf, damping=DemDamping.proportional(xi),
                     dt=period / steps_per_period)
    amplitude = 1e-3 * delta
    z0 = sim.positions[1, 2]
    sim.move_fixed(lambda t: np.array([0.0, 0.0, amplitude * math.cos(omega * t)]))
    transient = int(math.ceil(25 / (zeta * w0) / period))  # e^-25 of the free response left
    sim.run(steps=transient * steps_per_period)
    u, t = [], []
    sim.run(steps=5 * steps_per_period,
            callback=lambda s: (u.append(s.positions[1, 2] - z0), t.append(s.time)))
    u, t = np.array(u), np.array(t)
    response = 2 * np.mean(u * np.cos(omega * t)) + 2j * np.mean(u * np.sin(omega * t))
    exact = k * (1 - 1j * omega * xi) / (k * (1 - 1j * omega * xi) - m * omega**2)
    assert abs(response / amplitude / exact - 1) < (omega * sim.dt) ** 2 + 1e-5
