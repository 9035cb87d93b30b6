"""The batch drivers: run serially and under mpiexec -n 2; errors end the whole job.

The drivers call granslepc.trace_modes, effective_mass and the paper's job; where
a granslepc lacks them, each driver must refuse at once with one message, on one
rank and on two. Where they exist, the serial and the two-rank catalogs agree.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from granslepc import data, jobs
from granslepc.io.catalog import Catalog

ROOT = Path(__file__).resolve().parent.parent
DRIVERS = ROOT / "drivers"
N14 = str(data.packing_path("N14"))
ENV = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
       "OMPI_MCA_rmaps_base_oversubscribe": "1"}
# generous: a hang (a rank left waiting) is what these limits catch, not slowness
TIMEOUT = 600


def launch(args, ranks=1, cwd=None):
    prefix = [] if ranks == 1 else ["mpiexec", "-n", str(ranks)]
    return subprocess.run([*prefix, sys.executable, *args], capture_output=True, text=True,
                          env=ENV, cwd=cwd, timeout=TIMEOUT)


CASES = {
    "trace_modes.py": (["trajectories"], lambda out: [
        N14, "--out", out, "--xi-ms", "1e-4", "0.1", "--steps", "8", "--start-rad-s", "1e5",
        "2e5", "--friction", "stick", "--damping", "contact"]),
    "effective_mass.py": (["effective_mass"], lambda out: [
        N14, "--out", out, "--xi-ms", "0.001", "--omega-rad-s", "5e4", "5e5", "--points",
        "12", "--block", "5"]),
}


@pytest.mark.parametrize("driver", sorted(CASES))
def test_driver_serial_and_two_ranks(driver, tmp_path):
    kinds, args = CASES[driver]
    lacking = [k for k in kinds if jobs.missing({"tasks": [{"kind": k}]})]
    one, two = str(tmp_path / "one.h5"), str(tmp_path / "two.h5")
    r1 = launch([str(DRIVERS / driver), *args(one)])
    r2 = launch([str(DRIVERS / driver), *args(two)], ranks=2)
    if lacking:
        for r in (r1, r2):
            assert r.returncode != 0
            lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error")]
            assert len(lines) == 1 and "does not have yet" in lines[0], r.stderr
        assert list(tmp_path.iterdir()) == []
        return
    assert r1.returncode == 0, r1.stderr
    assert r2.returncode == 0, r2.stderr
    a, b = Catalog.open(one), Catalog.open(two)
    assert a.provenance["ranks"] == 1 and b.provenance["ranks"] == 2
    assert a.is_complete and b.is_complete
    # the same results on one and two ranks, to the solvers' rounding
    assert_same_results(a, b, rtol=1e-10)


def _close(x, y, rtol, where):
    """Plan parameters equal up to rounding (numbers relative, the rest exactly)."""
    if isinstance(x, dict):
        assert x.keys() == y.keys(), where
        for k in x:
            _close(x[k], y[k], rtol, f"{where}/{k}")
    elif isinstance(x, list) and x and isinstance(x[0], float):
        np.testing.assert_allclose(x, y, rtol=rtol, err_msg=where)
    else:
        assert x == y, where


def _axis_sorted(w):
    """Eigenvalues in an order that rounding cannot change: Re below 1e-8 |w| counts as 0
    (the overdamped modes on the imaginary axis, which ModeSet sorts by Re first)."""
    w = np.where(np.abs(w.real) <= 1e-8 * np.abs(w), 1j * w.imag, w)
    return np.sort_complex(w)


def assert_same_results(a, b, rtol):
    """Two runs of one job agree to ``rtol`` of each array's largest entry.

    Backward errors (eps-sized residual norms summed over the ranks' rows) are held to
    the accepted bound, and condition numbers are not compared: near an exceptional
    point and in the clusters of overdamped modes they are themselves ill-conditioned.
    """
    assert list(a.plan) == list(b.plan)
    _close(a.plan, b.plan, rtol, "plan")
    for s in a.systems:
        assert a.packing(s) == b.packing(s)
    for u in a.completed:
        x, y = a.arrays(u), b.arrays(u)
        assert x.keys() == y.keys(), u
        scale = max(np.abs(x.get("mass", np.zeros(1))).max(), 1e-300)
        for k in x:
            if k in ("backward_error", "partner_backward_error"):
                for d in (x, y):
                    eta = d[k][np.isfinite(d[k])]
                    if eta.size == 0:
                        # none finite: eigenvalues alone (errors=False, which the
                        # provenance says) or a partner branch that was never reached
                        assert k == "partner_backward_error" \
                            or "not computed" in str(d.get("provenance")), (u, k)
                        continue
                    assert eta.max() <= max(d["tol"] / 100, 64 * np.finfo(float).eps), (u, k)
            elif k == "condition" or k == "provenance":
                continue
            elif k == "omega" and "modes" in u:
                np.testing.assert_allclose(_axis_sorted(x[k]), _axis_sorted(y[k]), rtol=0,
                                           atol=rtol * np.abs(x[k]).max(), err_msg=u)
            elif k == "constant":
                assert abs(x[k] - y[k]) <= rtol * scale, u
            elif isinstance(x[k], np.ndarray) and x[k].dtype.kind in "fc":
                finite = np.isfinite(x[k])
                assert np.array_equal(finite, np.isfinite(y[k])), (u, k)
                np.testing.assert_allclose(x[k][finite], y[k][finite], rtol=0,
                                           atol=rtol * np.abs(x[k][finite]).max(initial=0),
                                           err_msg=f"{u}/{k}")
            else:
                assert np.array_equal(x[k], y[k]) if isinstance(x[k], np.ndarray) \
                    else x[k] == y[k], (u, k)


@pytest.mark.slow
def test_paper_command_and_driver_agree(tmp_path):
    """The paper's job, serially by the command line and by the driver on two ranks.

    A tiny run: --quick grids, and the N = 14 packing standing in for both shipped
    ones (a data directory holding it under both names), so that every kind of unit
    (mode sets, trajectories, direct, modal and DEM spectra) and every figure is made.
    """
    data = tmp_path / "data"
    data.mkdir()
    for name in ("packing_N14.h5", "packing_N400.h5"):
        (data / name).write_bytes(Path(N14).read_bytes())
    serial = subprocess.run([str(Path(sys.executable).parent / "granslepc"), "paper",
                             "--data-dir", str(data), "--out-dir", str(tmp_path / "one"),
                             "--quick", "-q"], capture_output=True, text=True, env=ENV,
                            timeout=TIMEOUT)
    assert serial.returncode == 0, serial.stderr
    res = launch([str(DRIVERS / "paper.py"), "--data-dir", str(data), "--out-dir",
                  str(tmp_path / "two"), "--quick"], ranks=2)
    assert res.returncode == 0, res.stderr
    a = Catalog.open(tmp_path / "one" / "paper.h5")
    b = Catalog.open(tmp_path / "two" / "paper.h5")
    assert a.is_complete and b.is_complete and b.provenance["ranks"] == 2
    kinds = {u.split("/")[2] for u in a.completed}
    assert kinds == {"modes", "trajectories", "effective_mass"}
    methods = {a.spectrum_arrays(s, n)["method"] for s in a.systems for n in a.spectra(s)}
    assert methods == {"direct", "modal", "dem"}
    assert_same_results(a, b, rtol=1e-10)
    for out in ("one", "two"):
        assert len(list((tmp_path / out / "figures").glob("*.png"))) == 7
        assert len(list((tmp_path / out / "figures").glob("*.pdf"))) == 7


HELPER = textwrap.dedent("""
    import argparse, sys
    sys.path.insert(0, {drivers!r})
    from mpi4py import MPI
    from _driver import run_driver

    def main(case, value):
        rank = MPI.COMM_WORLD.rank
        if case == "one-rank-fails":
            if rank == 1:
                raise RuntimeError("rank 1 cannot read its share")
            MPI.COMM_WORLD.Barrier()  # rank 0 would wait here forever without the abort
        elif case == "all-fail":
            raise ValueError("bad parameter on every rank")
        print("finished", rank)

    p = argparse.ArgumentParser(prog="helper.py")
    p.add_argument("case")
    p.add_argument("--value", type=int, default=0)
    argv = sys.argv[1:]
    if argv[0] == "ranks-differ":
        argv = ["ranks-differ", "--value", str(MPI.COMM_WORLD.rank)]
    run_driver(main, p, argv)
""")


@pytest.mark.parametrize("case,words,once", [
    ("one-rank-fails", "rank 1 cannot read its share", False),
    ("all-fail", "ValueError: bad parameter on every rank", True),
    ("ranks-differ", "value = 0 on rank 0 but 1 on rank 1", True)])
def test_an_error_on_any_rank_ends_the_job_with_its_message(case, words, once, tmp_path):
    script = tmp_path / "helper.py"
    script.write_text(HELPER.format(drivers=str(DRIVERS)))
    res = launch([str(script), case], ranks=2)
    assert res.returncode != 0
    said = [ln for ln in res.stderr.splitlines() if words in ln]
    assert said, res.stderr
    if once:  # every rank raised the same error: it is printed once, no abort
        assert len(said) == 1, res.stderr
    assert "finished" not in res.stdout


def test_help_shows_the_invocation():
    for driver in ("trace_modes.py", "effective_mass.py", "paper.py"):
        head = (DRIVERS / driver).read_text().split('"""')[1]
        assert "mpiexec -n" in head and f"drivers/{driver}" in head
        assert "Things to try" in head
        res = launch([str(DRIVERS / driver), "--help"])
        assert res.returncode == 0 and "usage" in res.stdout
