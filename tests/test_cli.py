"""The command line and the README's commands."""

import subprocess
import sys
from pathlib import Path

import granslepc
from granslepc import cli
from tests.test_packing import make_packing

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = Path(sys.executable).parent / "granslepc"


def run(*args, cwd=None):
    return subprocess.run([str(SCRIPT), *args], capture_output=True, text=True, cwd=cwd)


def test_console_script_help_lists_subcommands():
    res = run("--help")
    assert res.returncode == 0, res.stderr
    for sub in ("paper", "info", "pack", "convert", "petsc"):
        assert sub in res.stdout


def test_version():
    res = subprocess.run([sys.executable, "-c", "import granslepc; print(granslepc.__version__)"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.strip() == granslepc.__version__


def test_info(tmp_path):
    path = tmp_path / "p.h5"
    make_packing().save(path)
    res = run("info", str(path))
    assert res.returncode == 0, res.stderr
    assert "5 (3 mobile, 2 wall)" in res.stdout and "packing fraction" in res.stdout


def test_errors_exit_nonzero(tmp_path):
    res = run("info", str(tmp_path / "missing.h5"))
    assert res.returncode == 2 and "does not exist" in res.stderr
    res = run("pack", "--grains", "0", "--seed", "1", "--out", str(tmp_path / "p.h5"))
    assert res.returncode == 2 and "grains" in res.stderr
    assert not (tmp_path / "p.h5").exists()
    res = run("pack", "--grains", "10", "--seed", "1", "--out", str(tmp_path / "no" / "p.h5"))
    assert res.returncode == 2 and "does not exist" in res.stderr
    res = run("bogus")
    assert res.returncode != 0
    assert list(tmp_path.iterdir()) == []


def test_convert_round_trip(tmp_path):
    src, xyz, back = tmp_path / "p.h5", tmp_path / "p.xyz", tmp_path / "q.h5"
    p = make_packing()
    p.save(src)
    assert run("convert", str(src), str(xyz)).returncode == 0
    res = run("convert", str(xyz), str(back))
    assert res.returncode == 0, res.stderr
    q = granslepc.Packing.load(back)
    assert (q.positions == p.positions).all() and (q.fixed == p.fixed).all()


def test_petsc_subcommand():
    res = run("petsc")
    assert res.returncode == 0 and "complex128" in res.stdout


def test_paper_main_job_prints_default_packing_summary():
    assert cli.default_packing_path().exists(), "the shipped default packing is missing"
    res = run("paper")
    assert res.returncode == 0, res.stderr
    assert "400 mobile" in res.stdout and "packing fraction" in res.stdout


def test_readme_main_command():
    readme = (ROOT / "README.md").read_text()
    assert "make main" in readme and "make test" in readme
    res = subprocess.run(["make", "-s", "main"], cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "400 mobile" in res.stdout


def test_pack_writes_a_settled_packing_with_progress(tmp_path):
    out = tmp_path / "p14.h5"
    res = run("pack", "--grains", "14", "--seed", "3", "--out", str(out),
              "--progress-interval", "0")
    assert res.returncode == 0, res.stderr
    for stage in ("insert", "settle", "done"):
        assert stage in res.stderr
    p = granslepc.Packing.load(out)
    assert p.n_mobile == 14 and p.metadata["seed"] == 3
    assert p.metadata["max_unbalanced"] <= p.metadata["equilibrium_tolerance"]
    assert [f.name for f in tmp_path.iterdir()] == ["p14.h5"]
