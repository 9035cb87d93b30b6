"""Shipped data: every file under data/ is described in data/README.md and loads."""

import re
from pathlib import Path

import granslepc

DATA = Path(__file__).resolve().parent.parent / "data"


def test_no_orphaned_or_missing_data_files():
    readme = (DATA / "README.md").read_text()
    files = {p.relative_to(DATA).as_posix() for p in DATA.rglob("*")
             if p.is_file() and p.name != "README.md"}
    assert files, "data/ ships no files"
    orphans = sorted(f for f in files if f not in readme)
    assert not orphans, f"data files not described in data/README.md: {orphans}"
    named = set(re.findall(r"[\w./-]+\.h5", readme))
    missing = sorted(n for n in named if not (DATA / n).exists())
    assert not missing, f"data/README.md names files that do not exist: {missing}"


def test_shipped_packings_load_and_record_provenance():
    for n in (14, 400):
        p = granslepc.Packing.load(DATA / f"packing_N{n}.h5")
        assert p.n_mobile == n
        assert p.n_fixed > 0
        assert list(p.periodic) == [True, True, False]
        assert "seed" in p.metadata and "granslepc_version" in p.metadata
