"""numba's on-disk cache when neither the install nor $HOME is writable (granslepc._numba)."""

import os
import pwd
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import granslepc

PACKAGE = Path(granslepc.__file__).resolve().parent
TIMEOUT = 300  # s: a hung subprocess fails the test instead of the suite

# Imports the DEM (its kernels are decorated with cache=True), runs one kernel and
# reports the cache warnings, the cache directory and whether the kernel came from it.
CODE = """
import warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import granslepc.dem
    from granslepc.dem import neighbours
from granslepc._numba import CacheWarning
from granslepc.testing import column_lattice
p = column_lattice(2).packing
pairs = neighbours.build_pairs(p.positions, p.radii, p.box, p.periodic, 1e-4)
assert len(pairs[0]) == 8, pairs  # 2 x 2 columns of 2 grains on 4 wall grains
stats = neighbours._pairs_kernel.stats
print(granslepc.__file__)
print(sum(issubclass(w.category, CacheWarning) for w in caught))
print(stats.cache_path)
print(sum(stats.cache_hits.values()))
for w in caught:
    print("warning:", w.message)
"""


def _read_only(root):
    for dirpath, _, filenames in os.walk(root):
        for f in filenames:
            os.chmod(os.path.join(dirpath, f), 0o444)
        os.chmod(dirpath, 0o555)


def test_unwritable_install_and_home_fall_back_to_a_private_cache():
    # A read-only copy of the package (a system-wide install) and a read-only HOME;
    # NUMBA_CACHE_DIR unset. As root (permissions do not bind root) the subprocess
    # runs as "nobody", for whom the copy and HOME are read-only as well.
    as_root = os.getuid() == 0
    base = Path(tempfile.mkdtemp(prefix="granslepc-cache-test-"))
    try:
        os.chmod(base, 0o755)
        site = base / "site"
        shutil.copytree(PACKAGE, site / "granslepc",
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc"))
        _read_only(site)
        home = base / "home"
        home.mkdir(mode=0o555)
        os.chmod(home, 0o555)
        tmp = base / "tmp"
        tmp.mkdir()
        os.chmod(tmp, 0o1777)
        env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
        env.update(HOME=str(home), TMPDIR=str(tmp), PYTHONPATH=str(site))
        runs = []
        for _ in range(2):  # the second process must find the first one's cache
            res = subprocess.run([sys.executable, "-c", CODE], env=env, cwd=str(base),
                                 capture_output=True, text=True, timeout=TIMEOUT,
                                 user="nobody" if as_root else None)
            assert res.returncode == 0, res.stderr
            runs.append(res.stdout.splitlines())
        uid = pwd.getpwnam("nobody").pw_uid if as_root else os.getuid()
        fallback = tmp / f"granslepc-numba-{uid}"
        for out in runs:
            assert out[0] == str(site / "granslepc" / "__init__.py")  # the read-only copy ran
            assert out[1] == "1", out  # exactly one warning, though two modules cache kernels
            assert out[2].startswith(str(fallback)), out
            assert "not writable" in out[4] and "NUMBA_CACHE_DIR" in out[4]
        assert runs[0][3] == "0" and int(runs[1][3]) >= 1  # compiled once, then loaded
        st = fallback.lstat()
        assert stat.S_ISDIR(st.st_mode) and st.st_uid == uid
        assert stat.S_IMODE(st.st_mode) == 0o700  # private: a shared cache could be poisoned
    finally:
        for dirpath, _, _ in os.walk(base):
            os.chmod(dirpath, 0o755)
        shutil.rmtree(base)


def test_writable_cache_location_is_left_alone(tmp_path):
    # With a writable NUMBA_CACHE_DIR numba's own choice stands and nothing is said.
    code = ("import warnings; warnings.simplefilter('error')\n"
            "import granslepc.dem, numba\n"
            "print(numba.config.CACHE_DIR)\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=TIMEOUT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == str(tmp_path)
