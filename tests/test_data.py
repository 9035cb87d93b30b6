"""Shipped data (granslepc.data): described in its README, loads, found from anywhere."""

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import granslepc
import granslepc.data
from granslepc import InputError

DATA = granslepc.data.DIRECTORY
ROOT = Path(__file__).resolve().parent.parent
TIMEOUT = 600  # s: a hung build fails the test instead of the suite


def _data_files(directory):
    """Files under ``directory`` that are data: not the README, not the module's code."""
    return {p.relative_to(directory).as_posix() for p in directory.rglob("*")
            if p.is_file() and p.name != "README.md" and p.suffix not in (".py", ".pyc")
            and "__pycache__" not in p.parts}


def test_no_orphaned_or_missing_data_files():
    readme = (DATA / "README.md").read_text()
    files = _data_files(DATA)
    assert files, "granslepc/data ships no files"
    orphans = sorted(f for f in files if f not in readme)
    assert not orphans, f"data files not described in granslepc/data/README.md: {orphans}"
    named = set(re.findall(r"[\w./-]+\.h5", readme))
    missing = sorted(n for n in named if not (DATA / n).exists())
    assert not missing, f"granslepc/data/README.md names files that do not exist: {missing}"


def test_shipped_packings_load_and_record_provenance():
    assert granslepc.data.names() == ("N14", "N400")
    for n in (14, 400):
        p = granslepc.data.packing(f"N{n}")
        assert p == granslepc.Packing.load(DATA / f"packing_N{n}.h5")
        assert p.n_mobile == n
        assert p.n_fixed > 0
        assert list(p.periodic) == [True, True, False]
        assert "seed" in p.metadata and "granslepc_version" in p.metadata


@pytest.mark.parametrize("name", ["N401", "400", 400, "packing_N400.h5", "../N400", None])
def test_unknown_packing_names_list_the_shipped_ones(name):
    with pytest.raises(InputError, match="N14, N400"):
        granslepc.data.packing_path(name)


def test_found_from_any_working_directory(tmp_path):
    res = subprocess.run([sys.executable, "-c",
                          "import granslepc; print(granslepc.data.packing('N14').n_mobile)"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "14"


def test_non_editable_install_ships_the_packings(tmp_path):
    # Build a wheel from a copy of the sources (so that the build leaves nothing in
    # the tree), unpack it (what pip install does) and load the packings from there.
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "granslepc", src / "granslepc",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))
    wheels = tmp_path / "wheels"
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                          "--no-build-isolation", "--no-index", "-w", str(wheels), str(src)],
                         capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0, res.stdout + res.stderr
    (wheel,) = wheels.glob("granslepc-*.whl")
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        shipped = set(z.namelist())
        z.extractall(site)
    for f in ("README.md", "packing_N14.h5", "packing_N400.h5"):
        assert f"granslepc/data/{f}" in shipped
    code = ("import granslepc, granslepc.data\n"
            "print(granslepc.__file__)\n"
            "print(granslepc.data.packing('N400').n_mobile)\n")
    env = dict(os.environ, PYTHONPATH=str(site))
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == [str(site / "granslepc" / "__init__.py"), "400"]
