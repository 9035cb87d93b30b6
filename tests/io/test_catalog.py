"""Catalogs: exact storage of result dicts, crash safety under SIGKILL, damage, schema."""

import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from granslepc import data, jobs
from granslepc.errors import CatalogError, InputError
from granslepc.io import catalog, integrity
from granslepc.io.catalog import Catalog, CatalogWriter
from tests.io.test_integrity import damaged_copies, open_each
from tests.test_packing import make_packing

ROOT = Path(__file__).resolve().parents[2]
N14 = str(data.packing_path("N14"))
# Cheap units: all modes of N = 14 (stick, 84 dof) at several xi by the dense path,
# from light damping to overdamped.
XI = [1e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3]
JOB = {"systems": {"N14": {"packing": N14, "friction": "stick", "damping_model": "contact"}},
       "tasks": [{"kind": "modes", "system": "N14", "xi": XI, "solve": {"method": "dense"}}]}


def every_kind_of_value():
    rng = np.random.default_rng(1)
    return {"omega": rng.normal(size=5) + 1j * rng.normal(size=5),
            "grid": rng.normal(size=(3, 4)), "flags": np.array([True, False, True]),
            "counts": np.arange(4, dtype=np.int64), "empty": np.zeros(0, complex),
            "nan": np.array([np.nan, 1.0]), "names": np.array(["a", "bcd"]),
            "method": "pep:toar", "tol": 1e-10, "is_half": True, "zero_modes": 3,
            "constant": 2.5 - 1.5j, "provenance": json.dumps({"asked": "auto"})}


def test_result_dicts_round_trip_exactly(tmp_path):
    d = every_kind_of_value()
    with integrity.sealed_writer(tmp_path / "f.h5") as f:
        catalog.write_arrays(f.create_group("u"), d)
    with h5py.File(tmp_path / "f.h5", "r") as f:
        back = catalog.read_arrays(f["u"])
    assert set(back) == set(d)
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            assert back[k].dtype == v.dtype and back[k].shape == v.shape, k
            assert np.array_equal(back[k], v, equal_nan=v.dtype.kind in "fc"), k
        else:
            assert type(back[k]) is type(v) and back[k] == v, k


@pytest.mark.parametrize("bad", [{"x": None}, {"x": [1, 2]}, {"a/b": 1.0},
                                 {catalog.UNIT_ATTR: 1}, {"x": np.array([object()])}])
def test_unstorable_values_are_refused(bad, tmp_path):
    with integrity.sealed_writer(tmp_path / "f.h5") as f, pytest.raises(InputError):
        catalog.write_arrays(f.create_group("u"), bad)


def test_unit_names():
    assert catalog.unit_name("N14", "modes", 3) == "systems/N14/modes/0003"
    name = catalog.unit_name("N400", "effective_mass", 12, "direct-0.08ms")
    assert catalog.split_unit(name) == {"system": "N400", "kind": "effective_mass",
                                        "spectrum": "direct-0.08ms", "index": 12}
    for bad in ("systems/N14/modes", "systems/N14/shapes/0000", "x/N14/modes/0000",
                "systems/N14/modes/3"):
        with pytest.raises(InputError):
            catalog.split_unit(bad)
    with pytest.raises(InputError):
        catalog.unit_name("a/b", "modes", 0)


def small_writer(path, units=3):
    p = make_packing(n=6, seed=4)
    names = [(catalog.unit_name("S", "modes", k), {"xi": 1e-5 * (k + 1), "kind": "modes"})
             for k in range(units)]
    return CatalogWriter.create(path, job={"what": "test"}, units=names,
                                systems={"S": (p, {"friction": "slip"})}, command_line=["test"])


def fake_modes(k):
    """A stored mode set (the values do not matter to the storage layer under test)."""
    return {"omega": np.array([1.0 + k, 2.0 - 0.5j]), "backward_error": np.array([1e-15, 2e-15]),
            "method": "dense", "tol": 1e-10, "is_half": True}


def test_partial_catalog_says_what_is_complete_and_resume_continues(tmp_path):
    path = tmp_path / "c.h5"
    w = small_writer(path)
    w.commit("systems/S/modes/0000", fake_modes(0))
    w.close()
    cat = Catalog.open(path)
    assert cat.completed == ("systems/S/modes/0000",)
    assert cat.pending == ("systems/S/modes/0001", "systems/S/modes/0002")
    assert not cat.is_complete and "1 of 3 complete" in cat.summary()
    with CatalogWriter.resume(path) as w:
        assert w.pending == cat.pending
        with pytest.raises(InputError, match="already committed"):
            w.commit("systems/S/modes/0000", fake_modes(0))
        with pytest.raises(InputError, match="not a unit of the plan"):
            w.commit("systems/S/modes/0007", fake_modes(0))
        for u in w.pending:
            w.commit(u, fake_modes(int(u[-1])))
    cat = Catalog.open(path)
    assert cat.is_complete and cat.provenance["command_line"] == ["test"]
    assert np.array_equal(cat.arrays("systems/S/modes/0002")["omega"], fake_modes(2)["omega"])
    assert cat.packing("S") == make_packing(n=6, seed=4)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.h5"]


def test_second_writer_is_refused_while_one_works(tmp_path):
    path = tmp_path / "c.h5"
    with small_writer(path):
        with pytest.raises(CatalogError, match="another process"):
            CatalogWriter.resume(path)
    CatalogWriter.resume(path).close()


def test_existing_catalog_is_not_overwritten_unasked(tmp_path):
    path = tmp_path / "c.h5"
    small_writer(path).close()
    with pytest.raises(CatalogError, match="exists"):
        small_writer(path)


def test_unknown_schema_version_is_refused(tmp_path):
    path = tmp_path / "c.h5"
    small_writer(path).close()
    with h5py.File(path, "r+") as f:
        f.attrs["schema_version"] = 2
    with pytest.raises(CatalogError, match="damaged"):  # changed behind the seal's back
        Catalog.open(path)
    integrity.seal(path)  # as a future granslepc would write it
    with pytest.raises(CatalogError, match="schema_version 2"):
        Catalog.open(path)
    with pytest.raises(CatalogError, match="schema_version 2"):
        CatalogWriter.resume(path)


def test_unsealed_or_foreign_files_are_not_catalogs(tmp_path):
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = 1
    with pytest.raises(CatalogError, match="no granslepc integrity block"):
        Catalog.open(plain)
    packing = tmp_path / "p.h5"
    make_packing().save(packing)
    with pytest.raises(CatalogError, match="not a granslepc catalog"):
        Catalog.open(packing)
    with pytest.raises(CatalogError, match="does not exist"):
        Catalog.open(tmp_path / "missing.h5")


def test_damaged_or_truncated_catalog_gives_catalog_error(tmp_path):
    good = tmp_path / "good.h5"
    with small_writer(good) as w:
        w.commit("systems/S/modes/0000", fake_modes(0))
    paths = damaged_copies(good, tmp_path, seed=3)
    outcome = open_each(paths, "Catalog.open", "CatalogError")
    assert len(outcome) == len(paths) >= 21
    wrong = {p: o for p, o in outcome.items() if o[0] != "CatalogError"}
    assert not wrong, wrong
    half = str(tmp_path / f"cut_to_{good.stat().st_size // 2}.h5")
    assert "truncated" in outcome[half][1]


# -- SIGKILL at many points, then resume ------------------------------------------------

KILLER = textwrap.dedent("""
    import json, os, signal, sys
    import h5py
    from granslepc import jobs
    from granslepc.io import integrity
    import granslepc.modes

    point, nth, path, job = sys.argv[1], int(sys.argv[2]), sys.argv[3], json.loads(sys.argv[4])
    calls = [0]

    def trap(owner, name, after=False):
        real = getattr(owner, name)

        def wrapper(*args, **kwargs):
            calls[0] += 1
            if calls[0] == nth and not after:
                os.kill(os.getpid(), signal.SIGKILL)
            result = real(*args, **kwargs)
            if calls[0] == nth and after:
                os.kill(os.getpid(), signal.SIGKILL)
            return result
        setattr(owner, name, wrapper)

    {"replace-before": lambda: trap(integrity.os, "replace"),
     "replace-after": lambda: trap(integrity.os, "replace", after=True),
     "written": lambda: trap(integrity, "_write_sealed", after=True),
     "dataset": lambda: trap(h5py.Group, "create_dataset"),
     "sealing": lambda: trap(integrity, "_block_for"),
     "fsync": lambda: trap(integrity.os, "fsync"),
     "solve": lambda: trap(granslepc.modes, "solve_modes"),
     }[point]()
    jobs.run(path, job, resume=True)
    print("finished without being killed")
""")

# (where, which call): before the first rename (no catalog yet), after the third
# rename (two units), with a unit's temporary file written but not renamed, in the
# middle of writing a unit's datasets, before sealing a unit, before an fsync, inside
# a solve.
KILL_POINTS = [("replace-before", 1), ("replace-after", 3), ("written", 2), ("dataset", 27),
               ("sealing", 4), ("fsync", 9), ("solve", 5)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.h5"
    return jobs.run(path, JOB)


@pytest.mark.slow
@pytest.mark.parametrize("point,nth", KILL_POINTS)
def test_sigkill_anywhere_then_resume_equals_uninterrupted(point, nth, tmp_path, reference):
    path = tmp_path / "cat.h5"
    res = subprocess.run([sys.executable, "-c", KILLER, point, str(nth), str(path),
                          json.dumps(JOB)], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == -signal.SIGKILL, (res.returncode, res.stdout, res.stderr[-2000:])
    names = sorted(p.name for p in tmp_path.iterdir())
    # whatever is left: maybe the catalog, maybe a temporary .part and the lock; nothing else
    assert all(n == "cat.h5" or (n.startswith(".cat.h5.") and n.endswith((".part", ".lock")))
               for n in names), names
    if path.exists():  # it opens, and says what is complete: a prefix of the plan
        cat = Catalog.open(path)
        assert cat.plan == reference.plan
        assert cat.completed == reference.completed[:len(cat.completed)]
        assert len(cat.completed) < len(XI)
        for u in cat.completed:
            assert not catalog._dict_differences(cat.arrays(u), reference.arrays(u), 0.0)
    resumed = jobs.run(path, JOB, resume=True)
    assert resumed.is_complete
    assert resumed.differences(reference) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cat.h5"]


def test_resume_refuses_another_job(tmp_path, reference):
    other = json.loads(json.dumps(JOB))
    other["tasks"][0]["xi"] = XI[:2]
    path = tmp_path / "c.h5"
    jobs.run(path, other)
    with pytest.raises(CatalogError, match="another job"):
        jobs.run(path, JOB, resume=True)
    with pytest.raises(CatalogError, match="exists"):
        jobs.run(path, JOB)


def test_mode_catalog_holds_what_the_solver_returned(reference):
    """The stored sets are the dense solver's at each xi: same omega, errors within tol."""
    from granslepc.model import Damping, LinearModel
    from granslepc.modes import solve_modes

    assert [x for x, _ in reference.mode_arrays("N14")] == XI
    model = LinearModel.from_packing(reference.packing("N14"), friction="stick",
                                     damping=Damping("contact", XI[2]))
    direct = solve_modes(model, method="dense")
    _, stored = reference.mode_arrays("N14")[2]
    assert np.array_equal(stored["omega"], direct.omega)
    # the object from_arrays rebuilds equals the solver's (asked the same: no vectors kept)
    assert reference.modes("N14", XI[2]) == solve_modes(model, method="dense", vectors=False)
    # solve_modes' contract: every pair within max(tol / 100, 64 eps)
    assert stored["backward_error"].max() <= max(stored["tol"] / 100, 64 * np.finfo(float).eps)
    assert reference.model_parameters("N14")["n_dof"] == 84
    assert np.array_equal(reference.model_parameters("N14")["xi"], XI)


def test_merge_joins_blocks_and_refuses_mismatches():
    t = [{"xi": np.array([1e-5, 2e-5]), "omega": np.full((2, k), 1.0 + k),
          "omega_n0": np.full(k, float(k)), "method": "pep", "tol": 1e-10} for k in (1, 2)]
    m = catalog.merge("trajectories", t)
    assert m["omega"].shape == (2, 3) and m["omega_n0"].tolist() == [1.0, 2.0, 2.0]
    t[1]["xi"] = np.array([1e-5, 3e-5])
    with pytest.raises(CatalogError, match="'xi'"):
        catalog.merge("trajectories", t)
    e = [{"omega": np.array([1.0, 2.0]), "mass": np.array([1 + 0j, 2]), "xi": 1e-4},
         {"omega": np.array([3.0]), "mass": np.array([3 + 0j]), "xi": 1e-4}]
    assert catalog.merge("effective_mass", e)["omega"].tolist() == [1.0, 2.0, 3.0]


@pytest.mark.mpi
def test_ranks_write_one_catalog_equal_to_a_serial_one(comm, tmp_path_factory):
    base = Path(comm.bcast(str(tmp_path_factory.mktemp("mpi")) if comm.rank == 0 else None))
    job = json.loads(json.dumps(JOB))
    job["tasks"][0]["xi"] = XI[:3]
    both = jobs.run(base / "all.h5", job, comm=comm)
    assert both.provenance["ranks"] == comm.size
    one = jobs.run(base / "one.h5", job, comm=MPI.COMM_SELF) if comm.rank == 0 else None
    one = comm.bcast(one)
    # omega: the dense path solves on one rank, the same arithmetic. The backward errors
    # are residual norms of size eps summed over the ranks' rows: their rounding is of
    # their own size, so they are compared with the acceptance bound instead
    differ = both.differences(one, rtol=1e-12)
    assert all(d.endswith("/backward_error") for d in differ), differ
    for u in both.completed:
        assert np.array_equal(both.arrays(u)["omega"], one.arrays(u)["omega"])
        bound = max(JOB["tasks"][0]["solve"].get("tol", 1e-10) / 100, 64 * np.finfo(float).eps)
        assert both.arrays(u)["backward_error"].max() <= bound
