"""The DEM shaking experiment and the implicit dashpots it runs on.

References: the exact effective mass of one grain on the wall (PHYSICS.md 7.1,
with the Hertz stiffness of the overlap the DEM sees) and the frequency-domain
solves of :func:`granslepc.effective_mass` on the shipped N = 14 packing
(PHYSICS.md section 8: the DEM must agree with them within 1 %; the
broadband run with the sinusoidal runs within 2 %).
"""

import math

import numpy as np
import pytest

import granslepc.data
from granslepc import EffectiveMass, InputError, Packing, effective_mass, shake
from granslepc.dem import DemDamping, Simulation
from granslepc.model import Damping, LinearModel
from granslepc.testing import chain_effective_mass, grain_on_wall

DATA = granslepc.data.DIRECTORY


@pytest.fixture(scope="module")
def n14():
    return Packing.load(DATA / "packing_N14.h5")


@pytest.mark.parametrize("mu", [0.0, math.inf])
@pytest.mark.parametrize("damping", [DemDamping.proportional(3e-6), DemDamping.contact(3e-6)])
def test_frozen_dashpot_matrix_is_the_dem_law(n14, mu, damping):
    """-B [v; w] equals the DEM's explicit dashpot forces and torques (to roundoff)."""
    sim = Simulation(n14, mu=mu, damping=damping, dashpots="implicit")
    B = sim.dashpot_matrix()
    n = sim.n_grains
    rng = np.random.default_rng(1)
    v = rng.normal(size=(n, 3)) * 1e-6
    w = rng.normal(size=(n, 3)) * 1e-6 / n14.radii[0]
    v[sim.fixed] = [0.0, 0.0, 3e-7]  # the cup moves rigidly
    w[sim.fixed] = 0.0
    if mu == 0.0:
        w[:] = 0.0
    explicit = Simulation(n14, mu=mu, damping=damping)
    f0, t0 = explicit.forces(), explicit.torques()
    explicit.velocities[:] = v
    explicit.angular_velocities[:] = w
    explicit.displace(np.zeros((n, 3)), np.zeros((n, 3)))
    df, dt = explicit.forces() - f0, explicit.torques() - t0
    gen = np.hstack([v, w]) if mu else v
    fd = -(B @ gen.ravel()).reshape(n, -1)
    scale = np.abs(df).max()
    assert scale > 0
    np.testing.assert_allclose(fd[:, :3], df, rtol=0, atol=1e-12 * scale)
    if mu:
        np.testing.assert_allclose(fd[:, 3:], dt, rtol=0, atol=1e-12 * np.abs(dt).max())
    # symmetric positive semi-definite
    assert abs(B - B.T).max() <= 1e-14 * abs(B).max()
    assert np.linalg.eigvalsh(B.toarray()).min() >= -1e-12 * abs(B).max()


def test_implicit_step_does_not_shrink_with_xi(n14):
    """At the paper's xi = 0.8 ms the explicit dashpots force a step ~100x smaller."""
    steps = {xi: Simulation(n14, mu=math.inf, damping=DemDamping.contact(xi),
                            dashpots="implicit").dt for xi in (0.0, 8e-5, 8e-4)}
    assert steps[8e-4] == steps[8e-5] == steps[0.0]
    explicit = Simulation(n14, mu=math.inf, damping=DemDamping.contact(8e-4)).dt
    assert explicit < steps[8e-4] / 50


def test_wall_wall_contacts_do_not_set_the_time_step(n14):
    """The step comes from the mobile grains' contacts; the walls' own (pressed far harder,
    fixed to each other) would make it about twice too small."""
    from granslepc.network import WALL_WALL, ContactNetwork
    net = ContactNetwork.from_packing(n14)
    ww = net.kind == WALL_WALL
    assert ww.any()
    p, q = net.pairs.T
    rstar = net.radii[p] * net.radii[q] / (net.radii[p] + net.radii[q])
    k = 2 * net.grains.effective_young * np.sqrt(rstar * net.overlaps)
    masses = n14.grains.mass(n14.radii)

    def step(grains, sel):
        ksum = np.bincount(p[sel], k[sel], n14.n_grains) + np.bincount(q[sel], k[sel],
                                                                      n14.n_grains)
        return 0.5 * 2 / math.sqrt(2 * (ksum[grains] / masses[grains]).max())

    sim = Simulation(n14, mu=0.0, dashpots="implicit")
    assert sim.dt == pytest.approx(step(~n14.fixed, ~ww), rel=1e-12)
    assert sim.dt > 1.5 * step(np.ones(n14.n_grains, bool), np.ones(len(k), bool))


def test_frictionless_step_bound_holds(n14):
    """dt_slip omega_max <= 2 dt_safety (Gershgorin on the translations: 2 max sum k_n / m)."""
    import scipy.linalg as sla
    sim = Simulation(n14, mu=0.0, dashpots="implicit")
    model = LinearModel.from_packing(n14, friction="slip")
    M, _, K = model.to_scipy()
    w_max = math.sqrt(sla.eigh(K.toarray(), M.toarray(), eigvals_only=True)[-1]) \
        * model.frequency_unit
    assert w_max * sim.dt <= 2 * sim.dt_safety
    assert w_max * sim.dt > 0.3 * sim.dt_safety  # and the bound is not wildly pessimistic


@pytest.mark.parametrize("friction", ["slip", "stick"])
@pytest.mark.parametrize("xi", [8e-5, 8e-4])
def test_shaken_grain_matches_the_exact_effective_mass(friction, xi):
    """One grain on the cup: sinusoidal lock-in against PHYSICS.md 7.1 at large xi.

    k from the overlap the DEM sees (rounded positions); the scheme is second order,
    error ~ (omega dt)^2 / 12 with 64 steps per period (~1e-3), and the Hertz
    nonlinearity O((W / delta)^2) at W = 1e-3 delta.
    """
    case = grain_on_wall()
    p = case.packing
    delta = 4 * p.radii[0] - float(np.diff(p.positions[:, 2])[0]) - 2 * p.radii[0]
    k = 2 * p.grains.effective_young * math.sqrt(p.radii[0] / 2 * delta)
    w0 = math.sqrt(k / case.expected["mass"])
    omega = np.array([0.5, 1.0, 2.0]) * w0
    em = shake(p, damping=Damping("proportional", xi), omega=omega, friction=friction)
    exact = chain_effective_mass(1, k, case.expected["mass"], omega, xi)
    assert np.abs(em.mass / exact - 1).max() < 2e-3
    assert (em.linearity < 1e-4).all()
    assert (em.opened_contacts == 0).all() and (em.slipped_contacts == 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("friction", ["slip", "stick"])
@pytest.mark.parametrize("xi", [8e-5, 8e-4])
def test_shaking_n14_agrees_with_the_frequency_domain(n14, friction, xi):
    """N = 14: DEM lock-in vs direct solves within 1 % (of |M~|) in M1 and M2 over the
    modes' range, broadband vs sinusoidal within 2 %, linear, no contact events."""
    d = Damping("contact", xi)
    model = LinearModel.from_packing(n14, friction=friction, damping=d)
    lo, hi = (2.5e4, 4e5) if friction == "slip" else (9e4, 6e5)
    omega = np.geomspace(lo, hi, 4)
    dem = shake(n14, damping=d, omega=omega, friction=friction)
    fd = effective_mass(model, omega)
    scale = np.abs(fd.mass)
    assert (np.abs(dem.M1 - fd.M1) < 0.01 * scale).all()
    assert (np.abs(dem.M2 - fd.M2) < 0.01 * scale).all()
    assert (dem.linearity < 1e-3).all()
    assert (dem.opened_contacts == 0).all() and (dem.slipped_contacts == 0).all()
    assert dem.info["runs"][0]["dt"] <= dem.info["dt_stable"]
    broad = shake(n14, damping=d, band=(lo, hi), friction=friction, points=16,
                  check_linearity=False)
    ref = effective_mass(model, broad.omega)
    assert (np.abs(broad.mass - ref.mass) < 0.01 * np.abs(ref.mass)).all()
    picks = broad.omega[[1, 8, 15]]
    sine = shake(n14, damping=d, omega=picks, friction=friction, check_linearity=False)
    assert (np.abs(broad.mass[[1, 8, 15]] - sine.mass) < 0.02 * np.abs(sine.mass)).all()


def test_dem_result_round_trips(n14):
    case = grain_on_wall()
    em = shake(case.packing, damping=Damping("contact", 8e-5), omega=[3e4], friction="stick",
               check_linearity=False)
    d = em.to_arrays()
    assert {"amplitude", "linearity", "opened_contacts", "slipped_contacts"} <= set(d)
    assert np.isnan(d["linearity"]).all()
    assert EffectiveMass.from_arrays(d) == em
    assert em.method == "dem" and em.damping_model == "contact" and em.friction == "stick"
    calls = []
    shake(case.packing, damping=Damping("contact", 8e-5), omega=[3e4, 4e4], friction="stick",
          progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 4), (2, 4), (3, 4), (4, 4)]


def test_contacts_that_open_are_reported():
    """Near resonance with little damping a cup amplitude 0.9 of the overlap opens it."""
    case = grain_on_wall()
    w0 = case.expected["omega"]
    kw = dict(damping=Damping("proportional", 0.02 / w0), omega=[w0], friction="stick",
              amplitude=0.9 * case.expected["overlap"], check_linearity=False)
    with pytest.raises(InputError, match="opened"):
        shake(case.packing, **kw)
    em = shake(case.packing, on_contact_events="report", **kw)
    assert em.opened_contacts[0] == 1


def test_shake_bad_input(n14):
    d = Damping("contact", 8e-5)
    for omega in ([0.0], [-1e4], [np.nan], [np.inf], []):
        with pytest.raises(InputError, match="omega"):
            shake(n14, damping=d, omega=omega)
    with pytest.raises(InputError, match="exactly one"):
        shake(n14, damping=d)
    with pytest.raises(InputError, match="exactly one"):
        shake(n14, damping=d, omega=[1e4], band=(1e4, 2e4))
    with pytest.raises(InputError, match="band"):
        shake(n14, damping=d, band=(2e4, 1e4))
    with pytest.raises(InputError, match="would open contacts"):
        shake(n14, damping=d, omega=[1e4], amplitude=1e-9)
    with pytest.raises(InputError, match="needs damping"):
        shake(n14, damping=Damping("contact", 0.0), omega=[1e4])
    with pytest.raises(InputError, match="friction"):
        shake(n14, damping=d, omega=[1e4], friction="rough")
    with pytest.raises(InputError, match="damping"):
        shake(n14, damping="heavy", omega=[1e4])
    with pytest.raises(InputError, match="Packing"):
        shake("packing.h5", damping=d, omega=[1e4])
    pos = np.array(n14.positions)
    pos[~n14.fixed, 2] += 0.5 * n14.radii[0]  # lift the grains off the cup
    with pytest.raises(InputError, match="walls"):
        shake(n14.replace(positions=pos), damping=d, omega=[1e4])


@pytest.mark.mpi
def test_sweep_split_across_ranks(comm):
    """Each rank shakes its share of the frequencies; every rank returns the whole sweep."""
    case = grain_on_wall()
    w0 = case.expected["omega"]
    omega = np.array([0.5, 0.9, 1.3, 2.0]) * w0
    kw = dict(damping=Damping("proportional", 0.6 / w0), omega=omega, friction="stick",
              check_linearity=False)
    split = shake(case.packing, comm=comm, **kw)
    alone = shake(case.packing, **kw)
    np.testing.assert_array_equal(split.mass, alone.mass)  # the same runs, bit for bit
    for other in comm.allgather(split.mass):
        np.testing.assert_array_equal(other, split.mass)
