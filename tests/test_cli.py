"""The command line: each subcommand's success path and bad input, and the README's commands.

Most calls run ``cli.main`` in this process (fast); the console script, the PETSc
option pass-through and the DEM run as real subprocesses.
"""

import re
import shlex
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

import granslepc
from granslepc import cli, data, jobs
from granslepc.io.catalog import Catalog
from tests.test_packing import make_packing

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = Path(sys.executable).parent / "granslepc"
N14 = str(data.packing_path("N14"))
SUBCOMMANDS = ("pack", "modes", "trace", "effmass", "shake", "paper", "figures", "info",
               "export", "convert", "petsc")


def run(*args, cwd=None):
    return subprocess.run([str(SCRIPT), *args], capture_output=True, text=True, cwd=cwd)


def call(capsys, *args):
    """``granslepc args`` in this process: (status, stdout, stderr)."""
    status = cli.main([*args, "-q"] if args and args[0] in ("modes", "trace", "effmass",
                                                             "shake", "paper") else list(args))
    out, err = capsys.readouterr()
    return status, out, err


def one_line_error(err, *words):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.fixture(scope="module")
def modes_catalog(tmp_path_factory):
    """A catalog of N = 14 modes at three xi, with eigenvectors."""
    path = tmp_path_factory.mktemp("cli") / "m.h5"
    assert cli.main(["modes", N14, "--xi-ms", "0.001", "0.01", "0.1", "--vectors", "--out",
                     str(path), "-q"]) == 0
    return path


# -- every subcommand ---------------------------------------------------------------

def test_console_script_lists_subcommands_and_each_help_shows_an_example():
    res = run("--help")
    assert res.returncode == 0, res.stderr
    for sub in SUBCOMMANDS:
        assert sub in res.stdout
    for sub in SUBCOMMANDS:
        res = run(sub, "--help")
        assert res.returncode == 0 and "example:" in res.stdout, sub
        example = res.stdout.split("example:")[1].strip().splitlines()[0].split()
        assert example[:2] == ["granslepc", sub], example


def test_version():
    res = subprocess.run([sys.executable, "-c", "import granslepc; print(granslepc.__version__)"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.strip() == granslepc.__version__


def test_modes_writes_a_catalog_equal_to_the_library_call(modes_catalog, tmp_path):
    cat = Catalog.open(modes_catalog)
    assert cat.is_complete and [x for x, _ in cat.mode_arrays("N14")] == [1e-6, 1e-5, 1e-4]
    assert cat.provenance["command_line"][:2] == ["granslepc", "modes"]
    system = {"packing": N14, "friction": "stick", "damping_model": "contact",
              "rattlers": "remove"}
    job = {"systems": {"N14": system}, "tasks": [{"kind": "modes", "system": "N14",
           "xi": [1e-6, 1e-5, 1e-4], "solve": {"method": "auto", "tol": 1e-10,
                                                 "vectors": True}}]}
    assert cat.job == job
    direct = jobs.run(tmp_path / "lib.h5", job)
    assert direct.differences(cat) == []
    d = cat.mode_arrays("N14")[0][1]
    assert d["vectors"].shape == (84, len(d["omega"]))


def test_modes_bad_input(capsys, tmp_path, modes_catalog):
    out = str(tmp_path / "c.h5")
    cases = [
        (["modes", N14, "--xi-ms", "-1", "--out", out], ["--xi-ms", ">= 0"]),
        (["modes", N14, "--xi-ms", "nan", "--out", out], ["--xi-ms"]),
        (["modes", N14, "--xi-ms", "0.01", "--out", str(tmp_path / "no" / "c.h5")],
         ["does not exist"]),
        (["modes", N14, "--xi-ms", "0.01", "--out", str(tmp_path / "c.txt")], [".h5"]),
        (["modes", N14, "--xi-ms", "0.01", "--out", str(modes_catalog)], ["exists", "--resume"]),
        (["modes", str(tmp_path / "none.h5"), "--xi-ms", "0.01", "--out", out],
         ["does not exist"]),
        (["modes", N14, "--xi-ms", "0.01", "--nev", "3", "--out", out], ["--target-rad-s"]),
        (["modes", N14, "--xi-ms", "0.01", "--window-rad-s", "2", "1", "--out", out],
         ["window"]),
        (["modes", N14, "--xi-ms", "0.01", "--out", out, "--method", "magic"], ["--method"]),
    ]
    for args, words in cases:
        status, _, err = call(capsys, *args)
        assert status == 2, args
        one_line_error(err, *words)
    assert list(tmp_path.iterdir()) == []


def test_resume_finishes_and_refuses_other_parameters(capsys, tmp_path, modes_catalog):
    out = tmp_path / "c.h5"
    assert call(capsys, "modes", N14, "--xi-ms", "0.001", "0.01", "0.1", "--vectors",
                "--out", str(out), "--resume")[0] == 0
    assert Catalog.open(out).differences(Catalog.open(modes_catalog)) == []
    status, _, err = call(capsys, "modes", N14, "--xi-ms", "0.001", "--out", str(out),
                          "--resume")
    assert status == 2
    one_line_error(err, "another job")
    assert call(capsys, "modes", N14, "--xi-ms", "0.001", "--out", str(out), "--force")[0] == 0
    assert len(Catalog.open(out).plan) == 1


def test_petsc_options_pass_through_with_the_prefix(tmp_path):
    out = tmp_path / "c.h5"
    res = run("modes", N14, "--xi-ms", "0.01", "--nev", "4", "--target-rad-s", "1.5e5",
              "--method", "pep", "--out", str(out), "-q", "-gs_modes_pep_type", "linear")
    assert res.returncode == 0, res.stderr
    cat = Catalog.open(out)
    assert cat.provenance["solver_options"] == {"gs_modes_pep_type": "linear"}
    assert cat.mode_arrays("N14")[0][1]["method"] == "pep:linear"
    res = run("modes", N14, "--xi-ms", "0.01", "--out", str(tmp_path / "d.h5"), "-q",
              "-pep_type", "linear")
    assert res.returncode == 2 and "unrecognized arguments: -pep_type" in res.stderr


@pytest.mark.parametrize("command,kind", [("trace", "trajectories"),
                                          ("effmass", "effective_mass"), ("shake", "shake")])
def test_trace_effmass_shake(command, kind, capsys, tmp_path):
    out = str(tmp_path / "c.h5")
    args = {"trace": ["--xi-ms", "1e-5", "1", "--steps", "4", "--start-rad-s", "1e5"],
            "effmass": ["--xi-ms", "0.08", "--omega-rad-s", "1e4", "2e5", "--points", "4"],
            "shake": ["--xi-ms", "0.08", "--omega-rad-s", "1e5"]}[command]
    status, _, err = call(capsys, command, N14, *args, "--out", out)
    try:
        jobs.require(kind)
    except granslepc.InputError:
        # until its computation exists, the subcommand refuses in one line, writing nothing
        assert status == 2
        one_line_error(err, ".".join(jobs.FUNCTIONS[kind]), "does not have yet")
        assert list(tmp_path.iterdir()) == []
    else:
        assert status == 0, err
        cat = Catalog.open(out)
        assert cat.is_complete
        if kind != "trajectories":  # the stored spectrum rebuilds the library's object
            spectrum = cat.effective_mass("N14", cat.spectra("N14")[0])
            assert len(spectrum) == {"effective_mass": 4, "shake": 1}[kind]
            assert spectrum.xi == 0.08e-3
    bad = {"trace": ["--xi-ms", "1", "1e-5", "--start-rad-s", "1e5"],
           "effmass": ["--xi-ms", "0.08", "--omega-rad-s", "2e5", "1e4", "--points", "4"],
           "shake": ["--xi-ms", "0.08", "--omega-rad-s", "-1e5"]}[command]
    status, _, err = call(capsys, command, N14, *bad, "--out", str(tmp_path / "d.h5"))
    assert status == 2
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1
    assert not (tmp_path / "d.h5").exists()


def test_paper_bad_input(capsys, tmp_path):
    # its success path (serially, and the driver under mpiexec -n 2, with equal catalogs)
    # is tests/test_drivers.py::test_paper_command_and_driver_agree
    status, _, err = call(capsys, "paper", "--out-dir", str(tmp_path / "a" / "b"))
    assert status == 2
    one_line_error(err, "does not exist")
    status, _, err = call(capsys, "paper", "--data-dir", str(tmp_path), "--out-dir",
                          str(tmp_path / "p"))
    assert status == 2
    one_line_error(err, "has no packing_N14.h5")
    assert list(tmp_path.iterdir()) == []


def test_info_packing_catalog_and_bad_files(capsys, tmp_path, modes_catalog):
    path = tmp_path / "p.h5"
    make_packing().save(path)
    status, out, _ = call(capsys, "info", str(path))
    assert status == 0 and "5 (3 mobile, 2 wall)" in out and "packing fraction" in out
    status, out, _ = call(capsys, "info", str(modes_catalog))
    assert status == 0 and "3 of 3 complete" in out and "at xi = 0.001, 0.01, 0.1 ms" in out
    status, _, err = call(capsys, "info", str(tmp_path / "missing.h5"))
    assert status == 2
    one_line_error(err, "does not exist")
    broken = tmp_path / "broken.h5"
    data = bytearray(modes_catalog.read_bytes())
    data[len(data) // 2] ^= 0xFF
    broken.write_bytes(bytes(data))
    status, _, err = call(capsys, "info", str(broken))
    assert status == 2
    one_line_error(err, "damaged")


def test_export_catalog_modes_for_paraview(capsys, tmp_path, modes_catalog):
    out = tmp_path / "shapes.xdmf"
    status, text, err = call(capsys, "export", str(modes_catalog), "--xi-ms", "0.001",
                             "--modes", "0", "5", "--out", str(out))
    assert status == 0, err
    root = ET.parse(out).getroot()
    names = [a.get("Name") for a in root.iter("Attribute")]
    assert names == ["radius", "fixed", "id", "mode_0_re", "mode_0_im", "mode_1_re",
                     "mode_1_im"]
    cat = Catalog.open(modes_catalog)
    xi, d = cat.mode_arrays("N14")[0]
    model = jobs.build_model(cat.packing("N14"), cat.job["systems"]["N14"])
    with h5py.File(tmp_path / "shapes.h5", "r") as f:
        u = f["mode_1_re"][()] + 1j * f["mode_1_im"][()]
        assert np.array_equal(f["positions"][()], cat.packing("N14").positions)
        assert f["mode_1_re"].attrs["omega_rad_per_s"] == d["omega"][5]
    ref = model.to_grains(d["vectors"][:, 5])[0]
    ref *= np.mean(cat.packing("N14").radii) / np.linalg.norm(ref, axis=1).max()
    # the export scales the translations so that the largest is one radius: a rescaling
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-15 * np.abs(ref).max())
    assert not u[cat.packing("N14").fixed].any()


def test_export_packing_and_bad_input(capsys, tmp_path, modes_catalog):
    status, _, err = call(capsys, "export", N14, "--out", str(tmp_path / "p.xdmf"))
    assert status == 0, err
    assert [a.get("Name") for a in ET.parse(tmp_path / "p.xdmf").getroot().iter("Attribute")] \
        == ["radius", "fixed", "id"]
    status, text, err = call(capsys, "export", N14, "--target-rad-s", "1e5", "--count", "2",
                             "--xi-ms", "0.001", "--out", str(tmp_path / "q.xdmf"))
    assert status == 0 and text.count("mode_") == 2, err
    for args, words in [
            ([str(modes_catalog), "--modes", "999", "--out", str(tmp_path / "r.xdmf")],
             ["mode 999 does not exist"]),
            ([str(modes_catalog), "--modes", "0", "--out", str(tmp_path / "r.vtk")], [".xdmf"]),
            ([N14, "--modes", "0", "--out", str(tmp_path / "r.xdmf")], ["--target-rad-s"])]:
        status, _, err = call(capsys, "export", *args)
        assert status == 2, args
        one_line_error(err, *words)
    assert not list(tmp_path.glob("r.*"))


def test_convert_round_trip_and_bad_output(capsys, tmp_path):
    src, xyz, back = tmp_path / "p.h5", tmp_path / "p.xyz", tmp_path / "q.h5"
    p = make_packing()
    p.save(src)
    assert call(capsys, "convert", str(src), str(xyz))[0] == 0
    assert call(capsys, "convert", str(xyz), str(back))[0] == 0
    q = granslepc.Packing.load(back)
    assert (q.positions == p.positions).all() and (q.fixed == p.fixed).all()
    status, _, err = call(capsys, "convert", str(src), str(tmp_path / "p.docx"))
    assert status == 2
    one_line_error(err, "cannot tell the format")
    status, _, err = call(capsys, "convert", str(src), str(tmp_path / "no" / "p.xyz"))
    assert status == 2
    one_line_error(err, "does not exist")


def test_petsc_subcommand(capsys):
    status, out, _ = call(capsys, "petsc")
    assert status == 0 and "complex128" in out
    status, _, err = call(capsys, "petsc", "--bogus")
    assert status == 2
    one_line_error(err, "unrecognized arguments")


def test_errors_exit_2_in_one_line(capsys, tmp_path):
    status, _, err = call(capsys, "bogus")
    assert status == 2
    one_line_error(err, "invalid choice")
    status, _, err = call(capsys)
    assert status == 2
    one_line_error(err, "required")


@pytest.mark.slow
def test_pack_writes_a_settled_packing_with_progress_and_checks_out_first(tmp_path):
    res = run("pack", "--grains", "0", "--seed", "1", "--out", str(tmp_path / "p.h5"))
    assert res.returncode == 2 and "grains" in res.stderr
    res = run("pack", "--grains", "400", "--seed", "1", "--out", str(tmp_path / "no" / "p.h5"))
    # the output is checked before the DEM runs: at once, and nothing is written
    assert res.returncode == 2 and "does not exist" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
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


def test_readme_command_line_examples_are_valid():
    """Every command in the README's command-line section parses (and is tested above)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Command line")[1].split("\n## ")[0]
    commands = [ln.strip() for ln in re.findall(r"```bash\n(.*?)```", section, flags=re.S)[0]
                .splitlines() if ln.strip().startswith("granslepc")]
    assert {c.split()[1] for c in commands} >= set(SUBCOMMANDS)
    parser = cli.build_parser()
    for c in commands:
        rest, _ = cli.split_petsc_options(shlex.split(c, comments=True)[1:])
        parser.parse_args(rest)


def test_readme_main_command_is_the_paper_job():
    readme = (ROOT / "README.md").read_text()
    assert "make main" in readme and "make test" in readme
    target = (ROOT / "Makefile").read_text().split("\nmain:")[1].split("\n\n")[0]
    assert "granslepc paper" in target
