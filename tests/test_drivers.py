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
    assert a.differences(b, rtol=1e-10) == []


def test_paper_driver_refuses_at_once_or_names_its_output(tmp_path):
    res = launch([str(DRIVERS / "paper.py"), "--out-dir", str(tmp_path / "p"), "--quick"],
                 ranks=2)
    if jobs.missing({"tasks": [{"kind": k} for k in jobs.TASK_KINDS]}):
        assert res.returncode != 0
        lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error")]
        assert len(lines) == 1 and "trace_modes" in lines[0], res.stderr
        assert not (tmp_path / "p").exists()
    else:
        assert res.returncode == 0, res.stderr
        assert len(list((tmp_path / "p" / "figures").glob("*.png"))) == 7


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
