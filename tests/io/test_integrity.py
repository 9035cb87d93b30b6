"""Sealed HDF5 files: any damage is a clear error before HDF5 parses the file."""

import json
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from granslepc import Packing, PackingFileError
from granslepc.io import integrity, packing_file
from tests.test_packing import make_packing

N_PLACES = 20


def damaged_copies(good, directory, seed=0):
    """Copies of ``good``: bytes changed at N_PLACES places (one file each, and one with all),
    the integrity block's lines hit on purpose, truncations and an extension."""
    data = good.read_bytes()
    rng = np.random.default_rng(seed)
    places = sorted(rng.choice(np.arange(len(data)), N_PLACES, replace=False).tolist())
    # each field of the integrity block, the superblock and the last byte, on purpose
    places += [3, len(integrity.MAGIC) + 10, len(integrity.MAGIC) + 75, 300,
               integrity.USERBLOCK, integrity.USERBLOCK + 40, len(data) - 1]
    files = []

    def hit(buf, at):
        n = int(rng.integers(1, 9))
        for k in range(at, min(at + n, len(buf))):
            buf[k] ^= int(rng.integers(1, 256))  # XOR with non-zero: the byte really changes

    everywhere = bytearray(data)
    for i, at in enumerate(places):
        buf = bytearray(data)
        hit(buf, at)
        hit(everywhere, at)
        files.append((directory / f"hit{i}_at{at}.h5", bytes(buf)))
    files.append((directory / "everywhere.h5", bytes(everywhere)))
    for keep in (len(data) // 2, len(data) - 1, integrity.USERBLOCK + 8, integrity.USERBLOCK,
                 100, 0):
        files.append((directory / f"cut_to_{keep}.h5", data[:keep]))
    files.append((directory / "extended.h5", data + b"\0" * 16))
    for path, content in files:
        path.write_bytes(content)
    return [p for p, _ in files]


def open_each(paths, opener, error):
    """``opener(path)`` for each path in a subprocess (a crash inside HDF5 would end it with a
    signal and fail the test): {path: [outcome, message]}, outcome "opened", ``error`` or the
    name of any other exception."""
    script = textwrap.dedent(f"""
        import json, sys
        import granslepc
        from granslepc.io.catalog import Catalog
        out = {{}}
        for path in sys.argv[1:]:
            try:
                {opener}(path)
                out[path] = ["opened", ""]
            except granslepc.{error} as exc:
                out[path] = ["{error}", str(exc)]
            except BaseException as exc:
                out[path] = [type(exc).__name__, str(exc)]
        print(json.dumps(out))
    """)
    res = subprocess.run([sys.executable, "-c", script, *map(str, paths)],
                         capture_output=True, text=True)
    assert res.returncode == 0, f"the reader died ({res.returncode}): {res.stderr[-2000:]}"
    return json.loads(res.stdout)


def test_damaged_or_truncated_packing_file_gives_packing_file_error(tmp_path):
    good = tmp_path / "good.h5"
    make_packing(n=40, seed=5).save(good)
    paths = damaged_copies(good, tmp_path)
    outcome = open_each(paths, "granslepc.Packing.load", "PackingFileError")
    wrong = {p: o for p, o in outcome.items() if o[0] != "PackingFileError"}
    assert not wrong, wrong
    for path, (_, message) in outcome.items():
        assert path in message and ("damaged" in message or "empty" in message), message
    cut = [m for p, (_, m) in outcome.items() if "cut_to" in p and not p.endswith("_0.h5")]
    assert all("truncated" in m for m in cut), cut
    assert "empty" in outcome[str(tmp_path / "cut_to_0.h5")][1]


def test_sealed_file_layout_is_checkable_by_hand(tmp_path):
    path = tmp_path / "p.h5"
    make_packing().save(path)
    data = path.read_bytes()
    block = data[:integrity.USERBLOCK].rstrip(b"\0").decode().splitlines()
    assert block[0] == "granslepc-integrity 1"
    import hashlib
    assert block[1] == "sha256 " + hashlib.sha256(data[integrity.USERBLOCK:]).hexdigest()
    assert block[2] == f"size {len(data) - integrity.USERBLOCK}"
    assert data[integrity.USERBLOCK:integrity.USERBLOCK + 8] == integrity.HDF5_SIGNATURE
    with h5py.File(path, "r") as f:  # any HDF5 reader still reads it
        assert f.userblock_size == integrity.USERBLOCK
        assert f.attrs["format"] == packing_file.FORMAT


def write_unsealed(packing, path):
    """A packing file as granslepc wrote them before sealing (plain HDF5 from byte 0)."""
    with h5py.File(path, "w") as f:
        f.attrs["format"] = packing_file.FORMAT
        f.attrs["schema_version"] = packing_file.SCHEMA_VERSION
        f.attrs["granslepc_version"] = "0.1.0"
        f.attrs["created"] = "2025-01-01T00:00:00+00:00"
        f.attrs["n_grains"] = packing.n_grains
        f.attrs["n_fixed"] = packing.n_fixed
        packing_file.write_group(f, packing)
        f.attrs["complete"] = True


def test_unsealed_old_files_stay_readable_and_can_be_sealed_unchanged(tmp_path):
    p = make_packing(n=30, seed=2)
    old, new = tmp_path / "old.h5", tmp_path / "new.h5"
    write_unsealed(p, old)
    assert integrity.verify(old) is False
    assert Packing.load(old) == p
    packing_file.seal_packing_file(old, new)
    assert integrity.verify(new) is True
    assert Packing.load(new) == p
    with h5py.File(old, "r") as a, h5py.File(new, "r") as b:
        assert packing_file._differences(a, b) == []
        assert b.attrs["created"] == "2025-01-01T00:00:00+00:00"


def test_shipped_packings_are_sealed():
    for path in sorted(packing_file.Path(__file__).resolve().parents[2].glob("data/*.h5")):
        assert integrity.verify(path) is True, path


def test_sealed_update_is_all_or_nothing(tmp_path):
    path = tmp_path / "f.h5"
    with integrity.sealed_writer(path) as f:
        f["a"] = np.arange(3)
    before = path.read_bytes()
    with pytest.raises(RuntimeError, match="boom"):
        with integrity.sealed_update(path) as f:
            f["b"] = np.arange(4)
            raise RuntimeError("boom")
    assert path.read_bytes() == before and integrity.stale_temporaries(path) == []
    with integrity.sealed_update(path) as f:
        f["b"] = np.arange(4)
    assert integrity.verify(path)
    with h5py.File(path, "r") as f:
        assert sorted(f) == ["a", "b"]


def test_unsealed_file_refused_where_a_seal_is_required(tmp_path):
    path = tmp_path / "plain.h5"
    with h5py.File(path, "w") as f:
        f["x"] = 1
    with pytest.raises(PackingFileError, match="no granslepc integrity block"):
        integrity.open_verified(path, PackingFileError, "catalog", require_seal=True)
