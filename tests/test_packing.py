"""Packing data model: validation, HDF5 round trip, atomic writes, MPI loading."""

import h5py
import numpy as np
import pytest

import granslepc
from granslepc import Grains, InputError, Packing, PackingFileError
from granslepc.io import integrity, packing_file


def make_packing(n=5, seed=0, **changes):
    rng = np.random.default_rng(seed)
    box = np.array([10e-3, 10e-3, 20e-3])
    fields = dict(
        positions=rng.uniform(1e-3, 9e-3, size=(n, 3)) * [1, 1, 2],
        radii=rng.uniform(0.8e-3, 1.2e-3, size=n),
        fixed=np.arange(n) < 2,
        box=box,
        grains=Grains(density=2500.0),
        metadata={"seed": seed, "protocol": "test", "ok": True, "pressure": 1.5},
    )
    fields.update(changes)
    return Packing(**fields)


def test_defaults_are_the_papers():
    g = Grains()
    assert g.radius == 1e-3 and g.density == 1000.0
    assert g.shear_modulus == 161e9 and g.poisson_ratio == 0.2
    assert g.mass() == pytest.approx(4.18879e-6, rel=1e-6)
    assert g.inertia() == pytest.approx(1.67552e-12, rel=1e-5)
    # kt/kn = 2(1-nu)/(2-nu), PHYSICS.md section 2
    assert g.kt / g.kn == pytest.approx(2 * 0.8 / 1.8, rel=1e-15)
    # paper's k_n = 4 E*: F = (2/3) k_n sqrt(R) x^1.5 equals (4/3) E* sqrt(R/2) (2x)^1.5
    R, x = 1e-3, 1e-9
    assert (2 / 3) * g.kn * np.sqrt(R) * x**1.5 == pytest.approx(
        (4 / 3) * g.effective_young * np.sqrt(R / 2) * (2 * x) ** 1.5, rel=1e-14)


def test_summary_and_derived():
    p = make_packing()
    assert p.n_grains == 5 and p.n_fixed == 2 and p.n_mobile == 3
    text = p.summary()
    for word in ("grains", "wall", "box", "packing fraction"):
        assert word in text
    assert 0 < p.packing_fraction < 1
    with pytest.raises(ValueError):
        p.positions[0, 0] = 1.0  # read-only


def test_minimum_image():
    p = make_packing()
    d = p.minimum_image([[9e-3, -9e-3, 15e-3]])
    np.testing.assert_allclose(d, [[-1e-3, 1e-3, 15e-3]], rtol=1e-12)


BAD = {
    "nan position": dict(positions=np.array([[np.nan, 1e-3, 1e-3]] + [[2e-3] * 3] * 4)),
    "inf position": dict(positions=np.array([[np.inf, 1e-3, 1e-3]] + [[2e-3] * 3] * 4)),
    "negative radius": dict(radii=[1e-3, -1e-3, 1e-3, 1e-3, 1e-3]),
    "zero radius": dict(radii=[1e-3, 0.0, 1e-3, 1e-3, 1e-3]),
    "nan radius": dict(radii=[1e-3, np.nan, 1e-3, 1e-3, 1e-3]),
    "positions shape": dict(positions=np.ones((5, 2)) * 1e-3),
    "radii length": dict(radii=[1e-3] * 4),
    "fixed length": dict(fixed=[True, False]),
    "fixed dtype": dict(fixed=np.array([0.5] * 5)),
    "outside box": dict(positions=np.array([[11e-3, 1e-3, 1e-3]] + [[2e-3] * 3] * 4)),
    "negative coordinate": dict(positions=np.array([[-1e-3, 1e-3, 1e-3]] + [[2e-3] * 3] * 4)),
    "empty": dict(positions=np.zeros((0, 3)), radii=np.zeros(0), fixed=np.zeros(0, bool)),
    "box shape": dict(box=[1.0, 1.0]),
    "box negative": dict(box=[10e-3, -10e-3, 20e-3]),
    "periodic shape": dict(periodic=[True, False]),
    "gravity nan": dict(gravity=[0, 0, np.nan]),
    "grain larger than periodic box": dict(radii=[6e-3] + [1e-3] * 4),
    "grains type": dict(grains="glass"),
    "metadata value": dict(metadata={"x": [1, 2]}),
}


#: What the message of each BAD case must name (the field, or the problem).
NAMED = {"nan position": "positions of grain 0 is not finite",
         "inf position": "positions of grain 0 is not finite",
         "negative radius": "radii of grain 1 is not positive",
         "zero radius": "radii of grain 1 is not positive",
         "nan radius": "radii of grain 1 is not finite",
         "positions shape": "positions must have shape", "radii length": "radii must have shape",
         "fixed length": "fixed must have shape", "fixed dtype": "fixed must be booleans",
         "outside box": "grain 0 .* outside the box",
         "negative coordinate": "grain 0 .* outside the box", "empty": "empty",
         "box shape": "box must have shape", "box negative": "box lengths",
         "periodic shape": "periodic must be", "gravity nan": "gravity must be finite",
         "grain larger than periodic box": "periodic axis x", "grains type": "grains must be",
         "metadata value": "metadata"}


@pytest.mark.parametrize("case", BAD)
def test_validation_errors(case):
    with pytest.raises(InputError, match=NAMED[case]):
        make_packing(**BAD[case])


def test_validation_names_the_grain():
    pos = make_packing().positions.copy()
    pos[3, 1] = np.nan
    with pytest.raises(InputError, match="grain 3"):
        make_packing(positions=pos)


@pytest.mark.parametrize("field,value", [("radius", -1.0), ("density", np.nan),
                                          ("shear_modulus", 0.0), ("poisson_ratio", 0.5)])
def test_bad_grains(field, value):
    with pytest.raises(InputError, match=field):
        Grains(**{field: value})


def test_hdf5_round_trip_bit_identical(tmp_path):
    p = make_packing(n=50, seed=3)
    path = tmp_path / "p.h5"
    p.save(path)
    q = Packing.load(path)
    for name in ("positions", "radii", "fixed", "box", "periodic", "gravity"):
        a, b = getattr(p, name), getattr(q, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert q.grains == p.grains and dict(q.metadata) == dict(p.metadata)
    with h5py.File(path) as f:
        assert f.attrs["schema_version"] == packing_file.SCHEMA_VERSION
        assert f.attrs["granslepc_version"] == granslepc.__version__
        assert f["grains"].attrs["density"] == 2500.0
    assert list(tmp_path.iterdir()) == [path]  # no temporary left behind


def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch):
    p = make_packing()
    target = tmp_path / "p.h5"

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(h5py.Group, "create_dataset", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        p.save(target)
    assert list(tmp_path.iterdir()) == []


def test_interrupted_write_keeps_old_file(tmp_path, monkeypatch):
    old, new = make_packing(seed=1), make_packing(seed=2)
    target = tmp_path / "p.h5"
    old.save(target)
    monkeypatch.setattr(h5py.Group, "create_dataset",
                        lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        new.save(target)
    monkeypatch.undo()
    assert Packing.load(target) == old
    assert [f.name for f in tmp_path.iterdir()] == ["p.h5"]


def test_load_rejects_foreign_truncated_and_other_schema(tmp_path):
    with pytest.raises(PackingFileError, match="does not exist"):
        Packing.load(tmp_path / "missing.h5")
    text = tmp_path / "text.h5"
    text.write_text("not hdf5")
    with pytest.raises(PackingFileError, match="not a readable HDF5"):
        Packing.load(text)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = 1
    with pytest.raises(PackingFileError, match="not a granslepc packing"):
        Packing.load(foreign)
    good = tmp_path / "good.h5"
    make_packing().save(good)
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(PackingFileError):
        Packing.load(truncated)
    with h5py.File(good, "r+") as f:  # as another program would: the seal no longer fits
        f.attrs["schema_version"] = 99
    with pytest.raises(PackingFileError, match="damaged"):
        Packing.load(good)
    integrity.seal(good)  # as a future granslepc would write it
    with pytest.raises(PackingFileError, match="schema_version 99"):
        Packing.load(good)
    with h5py.File(good, "r+") as f:
        f.attrs["schema_version"] = packing_file.SCHEMA_VERSION
        f.attrs["complete"] = False
    integrity.seal(good)
    with pytest.raises(PackingFileError, match="incomplete"):
        Packing.load(good)


def test_save_into_missing_directory(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        make_packing().save(tmp_path / "nope" / "p.h5")


@pytest.mark.mpi
def test_load_identical_on_every_rank(comm, tmp_path_factory):
    path = None
    if comm.rank == 0:
        path = str(tmp_path_factory.mktemp("mpi") / "p.h5")
        make_packing(n=30, seed=7).save(path)
    path = comm.bcast(path)
    p = Packing.load(path, comm=comm)
    digests = comm.allgather(p.positions.tobytes() + p.radii.tobytes() + p.fixed.tobytes())
    assert all(d == digests[0] for d in digests)
    assert p == make_packing(n=30, seed=7)


@pytest.mark.mpi
def test_load_error_raised_on_every_rank(comm, tmp_path_factory):
    path = None
    if comm.rank == 0:
        path = str(tmp_path_factory.mktemp("mpi") / "missing.h5")
    path = comm.bcast(path)
    with pytest.raises(PackingFileError):
        Packing.load(path, comm=comm)


@pytest.mark.mpi
def test_any_error_of_rank_0_is_raised_on_every_rank(comm):
    """Not only granslepc's own errors: any exception of the reading rank reaches all ranks."""
    from granslepc.io.packing_file import on_root

    def work():
        if comm.rank == 0:
            raise KeyError("unexpected")
        return "never run on the other ranks"

    with pytest.raises(KeyError, match="unexpected"):
        on_root(comm, work)
    assert on_root(comm, lambda: comm.rank) == 0  # rank 0's result everywhere
