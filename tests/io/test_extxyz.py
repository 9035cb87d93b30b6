"""Extended XYZ: exact round trips (nm overlaps survive), foreign files, frames, errors."""

import numpy as np
import pytest
from io_cases import random_packing, write

from granslepc import Grains, InputError, PackingFileError
from granslepc.io.extxyz import read_extxyz, write_extxyz
from granslepc.io.formats import write_packing


def test_extxyz_round_trip_is_exact(tmp_path):
    p = random_packing()
    path = tmp_path / "p.xyz"
    write_extxyz(p, path)
    q = read_extxyz(path)
    assert q == p  # every array bit-identical, material and metadata with their types
    assert {k: type(v) for k, v in q.metadata.items()} == \
        {k: type(v) for k, v in p.metadata.items()}
    header = path.read_text().splitlines()[1]
    assert "Properties=species:S:1:pos:R:3:radius:R:1:fixed:L:1" in header
    assert 'pbc="T F T"' in header and f'Lattice="{p.box[0]!r} 0.0 0.0 0.0' in header
    write_packing(q, tmp_path / "again.extxyz")
    assert (tmp_path / "again.extxyz").read_text() == path.read_text()


def test_extxyz_foreign_file(tmp_path):
    # as ASE or OVITO write them: other columns, no material keys, no pbc, an Origin
    text = ("3\n"
            'Properties=id:I:1:radius:R:1:species:S:1:pos:R:3:force:R:3 Time=0.5 '
            'Lattice="4.0 0.0 0.0 0.0 4.0 0.0 0.0 0.0 8.0" Origin="-2 -2 0"\n'
            "1 0.5 W -1.5 -1.5 0.5 0 0 1\n"
            "2 0.5 G 0.0 0.0 3.0 0 0 1\n"
            "3 0.5 G 2.5 1.0 7.0 0 0 1\n")
    p = read_extxyz(write(tmp_path / "ase.xyz", text), fixed_species=("W",),
                    periodic=(True, True, False))
    np.testing.assert_array_equal(p.positions, [[0.5, 0.5, 0.5], [2, 2, 3], [0.5, 3, 7]])
    assert p.fixed.tolist() == [True, False, False] and p.grains == Grains()
    assert p.gravity.tolist() == [0.0, 0.0, -9.8] and dict(p.metadata) == {}
    # the extxyz convention: with a Lattice and no pbc, every axis is periodic
    q = read_extxyz(write(tmp_path / "pbc.xyz", text.replace("2.5 1.0", "1.5 1.0")))
    assert q.periodic.tolist() == [True, True, True]
    assert q.positions[2].tolist() == [3.5, 3.0, 7.0]


def test_extxyz_frames(tmp_path):
    p = random_packing(n=6)
    a, b = tmp_path / "a.xyz", tmp_path / "b.xyz"
    write_extxyz(p, a)
    write_extxyz(p.replace(radii=p.radii * 0.5), b)
    both = write(tmp_path / "both.xyz", a.read_text() + b.read_text())
    assert read_extxyz(both, frame=0) == p
    assert read_extxyz(both) == read_extxyz(b)
    with pytest.raises(InputError, match="no frame 2; the file has 2 frame"):
        read_extxyz(both, frame=2)


def test_extxyz_errors(tmp_path):
    write_extxyz(random_packing(n=4), tmp_path / "good.xyz")
    good = (tmp_path / "good.xyz").read_text().splitlines(keepends=True)
    cases = [
        (["four\n", *good[1:]], PackingFileError, r"line 1: expected the number of atoms"),
        ([good[0], good[1].replace("radius:R:1:", ""), *good[2:]], InputError,
         r"line 2: Properties=.* lacks radius:R:1"),
        ([good[0], good[1].rstrip()[:-1] + "\n", *good[2:]],
         PackingFileError, r"line 2: expected a closing double quote"),
        ([*good[:4], good[4].rsplit(" ", 2)[0] + "\n", *good[5:]], PackingFileError,
         r"line 5: expected an atom line with 6 values"),
        ([*good[:5], good[5].replace(" T\n", " maybe\n").replace(" F\n", " maybe\n")],
         PackingFileError, r"line 6: expected T or F in the fixed column, got 'maybe'"),
        (good[:-1], PackingFileError, r"line 6: expected 4 atom lines .* truncated"),
        ([good[0], good[1].replace(' 0.0 0.0 0.0 ', ' 0.0 1.0 0.0 ', 1), *good[2:]], InputError,
         r"line 2: Lattice .* is not orthogonal"),
    ]
    for lines, kind, pattern in cases:
        path = write(tmp_path / "bad.xyz", "".join(lines))
        with pytest.raises(kind, match=r"bad.xyz, " + pattern):
            read_extxyz(path)

