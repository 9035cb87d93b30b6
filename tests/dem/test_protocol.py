"""The packing protocol and the shipped packings (data/)."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import granslepc.data
from granslepc import Grains, InputError, Packing
from granslepc.dem import ProtocolSettings, Simulation, generate_packing

ROOT = Path(__file__).resolve().parents[2]
DATA = granslepc.data.DIRECTORY


def _slab_fraction(packing, z_lo, z_hi):
    """Solid fraction of the slab z_lo < z < z_hi (exact sphere-slab intersections)."""
    z, r = packing.positions[:, 2], packing.radii
    a = np.clip(z_lo - z, -r, r)
    b = np.clip(z_hi - z, -r, r)
    # volume of a sphere of radius r between heights a and b from its centre
    vol = math.pi * ((r**2 * b - b**3 / 3) - (r**2 * a - a**3 / 3))
    return float(vol.sum() / (packing.box[0] * packing.box[1] * (z_hi - z_lo)))


@pytest.mark.parametrize("n", [14, 400])
def test_shipped_packings_are_in_static_equilibrium(n):
    packing = Packing.load(DATA / f"packing_N{n}.h5")
    assert packing.n_mobile == n
    assert list(packing.periodic) == [True, True, False]
    np.testing.assert_array_equal(packing.gravity, [0.0, 0.0, -9.8])
    meta = packing.metadata
    for key in ("seed", "mu", "target_pressure", "n_rattlers", "max_unbalanced",
                "max_unbalanced_fresh", "granslepc_version", "mean_coordination",
                "packing_fraction"):
        assert key in meta
    # net force on every mobile grain below 1e-6 of its weight, from the positions alone
    # (fresh tangential history), for stick and for frictionless contacts
    for mu in (math.inf, 0.0):
        sim = Simulation(packing, mu=mu)
        ratio = sim.max_unbalanced_ratio()
        assert ratio < 1e-6
        assert abs(ratio / meta["max_unbalanced_fresh"] - 1) < 1e-6
    # the wall carries the weight of the mobile grains
    weight = sim.masses[~sim.fixed].sum() * 9.8
    np.testing.assert_allclose(sim.wall_force(), [0, 0, -weight], rtol=0,
                               atol=1e-6 * weight)
    # it stays static under the dynamics with friction, and the walls never move
    sim = Simulation(packing, mu=float(meta["mu"]))
    walls = sim.positions[sim.fixed].copy()
    start = sim.positions.copy()
    sim.run(steps=2000)
    np.testing.assert_array_equal(sim.positions[sim.fixed], walls)
    overlap = sim.contacts().overlap.min()
    assert np.abs(sim.positions - start).max() < 1e-3 * overlap
    # structure in the physical range of frictionless Hertz packings at low pressure
    z = sim.coordination()[~sim.fixed]
    assert z.min() >= 3
    assert 4.5 < z.mean() <= 6.5 or n == 14
    assert meta["n_rattlers"] == 0
    if n == 400:
        r = packing.radii.max()
        top = packing.positions[~packing.fixed, 2].max()
        bulk = _slab_fraction(packing, 4 * r, top - 3 * r)
        assert 0.60 < bulk < 0.66, bulk


def test_same_seed_same_packing_bitwise():
    a = generate_packing(14, 5)
    b = generate_packing(14, 5)
    assert a == b
    np.testing.assert_array_equal(a.positions, b.positions)
    c = generate_packing(14, 6)
    assert not np.array_equal(a.positions, c.positions)
    assert a.n_mobile == 14 and c.n_mobile == 14
    assert a.metadata["seed"] == 5
    assert a.metadata["max_unbalanced_fresh"] < 1e-6


def test_polydisperse_packing_and_progress():
    stages = []

    def progress(stage, fraction, message):
        assert 0.0 <= fraction <= 1.0 and isinstance(message, str)
        stages.append(stage)

    p = generate_packing(20, 3, Grains(radius=2e-3), polydispersity=0.2, mu=math.inf,
                         progress=progress)
    assert p.n_mobile == 20
    assert p.radii.min() >= 1.6e-3 and p.radii.max() <= 2.4e-3 and np.ptp(p.radii) > 0
    assert Simulation(p).max_unbalanced_ratio() < 1e-6
    for stage in ("insert", "compress", "release", "settle", "polish", "done"):
        assert stage in stages
    assert stages[-1] == "done"


@pytest.mark.parametrize("kwargs, match", [
    ({"n_grains": 0}, "n_grains"),
    ({"n_grains": -3}, "n_grains"),
    ({"n_grains": 2.5}, "n_grains"),
    ({"seed": -1}, "seed"),
    ({"polydispersity": float("nan")}, "polydispersity"),
    ({"polydispersity": 0.9}, "polydispersity"),
    ({"target_pressure": -1.0}, "target_pressure"),
    ({"target_pressure": float("inf")}, "target_pressure"),
    ({"target_pressure": 1e10}, "unreachable"),
    ({"target_pressure": 1.0}, "unreachable"),
    ({"mu": -0.1}, "mu"),
    ({"mu": float("nan")}, "mu"),
    ({"n_grains": 2}, "box is too small"),
    ({"progress": 3}, "progress"),
])
def test_bad_inputs_raise(kwargs, match):
    args = {"n_grains": 14, "seed": 1, **kwargs}
    with pytest.raises(InputError, match=match):
        generate_packing(args.pop("n_grains"), args.pop("seed"), **args)


def test_bad_settings_raise():
    with pytest.raises(InputError, match="initial_packing_fraction"):
        ProtocolSettings(initial_packing_fraction=0.6)
    with pytest.raises(InputError, match="equilibrium_tolerance"):
        ProtocolSettings(equilibrium_tolerance=-1.0)


def test_driver_writes_nothing_on_bad_input(tmp_path):
    script = ROOT / "drivers" / "make_packings.py"
    run = subprocess.run([sys.executable, str(script), "--sizes", "0", "--out-dir",
                          str(tmp_path)], capture_output=True, text=True)
    assert run.returncode != 0
    assert "InputError" in run.stderr and "n_grains" in run.stderr
    assert list(tmp_path.iterdir()) == []
    run = subprocess.run([sys.executable, str(script), "--sizes", "14", "--out-dir",
                          str(tmp_path / "missing")], capture_output=True, text=True)
    assert run.returncode != 0 and not (tmp_path / "missing").exists()


def test_driver_makes_a_packing(tmp_path):
    script = ROOT / "drivers" / "make_packings.py"
    run = subprocess.run([sys.executable, str(script), "--sizes", "14", "--seed", "9",
                          "--out-dir", str(tmp_path)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    p = Packing.load(tmp_path / "packing_N14.h5")
    assert p.n_mobile == 14 and p.metadata["seed"] == 9
    assert p == generate_packing(14, 9)


@pytest.mark.parametrize("ratio", [3.0, 10.0])
def test_rough_wall_gets_a_floor_the_smallest_grains_cannot_pass(ratio):
    """Between three touching spheres of radius R passes any sphere below 0.155 R: with a
    radius ratio above 1:6.46 the small grains would fall through the rough wall of grains
    (the release under gravity then never converges, a grain in free fall below the wall).
    The wall gets a floor of touching fixed grains of radius r_f <= r_min on a square lattice
    of the periodic box, whose holes pass only spheres below (sqrt 2 - 1) r_f; below that
    ratio the walls are as before (no floor)."""
    from granslepc.dem.protocol import _make_walls

    rng = np.random.default_rng(4)
    n, L = 60, 6e-3
    radii = np.where(rng.uniform(size=n) < 0.5, 1e-3 / ratio, 1e-3)
    jammed = Packing(positions=rng.uniform(size=(n, 3)) * L, radii=radii,
                     fixed=np.zeros(n, bool), box=[L, L, L], periodic=[True, True, True],
                     gravity=np.zeros(3))
    packing, n_wall, _, n_floor = _make_walls(jammed, 10)
    floor = np.zeros(packing.n_grains, bool)
    floor[packing.n_grains - n_floor:] = True
    assert packing.fixed[floor].all() and n_wall == int(packing.fixed.sum())
    if ratio < 1 / (2 / math.sqrt(3) - 1):
        assert n_floor == 0
        return
    rf = packing.radii[floor]
    assert n_floor > 0 and np.ptp(rf) == 0 and rf[0] <= 1e-3 / ratio
    xy = packing.positions[floor, :2]
    sx, sy = (np.diff(np.unique(np.round(xy[:, k] / 1e-9))) * 1e-9 for k in (0, 1))
    assert np.ptp(sx) < 1e-12 and np.ptp(sy) < 1e-12  # a regular lattice...
    assert round(L / sx[0]) * sx[0] == pytest.approx(L, rel=1e-12)  # ...of the periodic box
    assert min(sx[0], sy[0]) == pytest.approx(2 * rf[0], rel=1e-12)  # touching, no overlap
    # the largest sphere through a hole of the lattice is smaller than the smallest grain
    assert math.hypot(sx[0], sy[0]) / 2 - rf[0] < packing.radii[~floor].min()
    # the floor is flat, beneath the rough wall and touching its lowest point
    rough = packing.fixed & ~floor
    top = packing.positions[floor, 2] + rf
    assert np.ptp(top) == 0
    assert top[0] == pytest.approx((packing.positions[rough, 2] - packing.radii[rough]).min(),
                                   abs=1e-15)
    assert (packing.positions[:, 2] - packing.radii).min() == pytest.approx(0.0, abs=1e-15)
