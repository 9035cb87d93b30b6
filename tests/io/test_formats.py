"""Dispatch by file name and atomic writes, for every format."""

import os

import pytest
from io_cases import data_text, parse_vtp, random_packing, write

from granslepc import InputError, PackingFileError
from granslepc.io import _text, extxyz, formats
from granslepc.io.formats import read_lammps_data, read_packing, write_extxyz, write_packing
from granslepc.io.vtk import write_vtp

# -- atomic writes -----------------------------------------------------------

def test_failed_write_leaves_nothing_and_keeps_old_file(tmp_path, monkeypatch):
    p = random_packing(n=3 * _text._CHUNK // 2)  # two chunks of rows
    chunks = list(extxyz._extxyz_chunks(p))
    assert len(chunks) == 3

    real = extxyz._extxyz_chunks
    monkeypatch.setattr(extxyz, "_extxyz_chunks", lambda packing: _failing(real, packing))
    with pytest.raises(OSError, match="No space left"):
        write_extxyz(p, tmp_path / "new.xyz")
    assert os.listdir(tmp_path) == []
    old = write(tmp_path / "old.xyz", "previous content\n")
    with pytest.raises(OSError, match="No space left"):
        write_packing(p, old)
    assert os.listdir(tmp_path) == ["old.xyz"] and old.read_text() == "previous content\n"


def _failing(real, packing):
    it = real(packing)
    yield next(it)
    yield next(it)
    raise OSError("No space left on device")


def test_failed_fsync_leaves_nothing(tmp_path, monkeypatch):
    def broken_fsync(fd):
        raise OSError("I/O error")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="I/O error"):
        write_vtp(random_packing(n=5), tmp_path / "p.vtp")
    assert os.listdir(tmp_path) == []


def test_write_into_missing_directory(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        write_extxyz(random_packing(n=4), tmp_path / "nowhere" / "p.xyz")


# -- dispatch ----------------------------------------------------------------

def test_dispatch_by_name(tmp_path):
    p = random_packing(n=5)
    data = write(tmp_path / "data.cup", data_text())
    assert formats.format_of(data) == "lammps-data"
    assert read_packing(data, fixed_types=(2,)) == read_lammps_data(data, fixed_types=(2,))
    write_packing(p, tmp_path / "p.extxyz")
    assert read_packing(tmp_path / "p.extxyz") == p
    write_packing(p, tmp_path / "p.h5")
    assert read_packing(tmp_path / "p.h5") == p
    write_packing(p, tmp_path / "view.vtp", binary=False)
    assert parse_vtp(tmp_path / "view.vtp")["n"] == 5
    assert read_packing(tmp_path / "p.extxyz", format="extxyz") == p
    with pytest.raises(InputError, match=r"cannot tell the format of .*p.csv.*\.lammpstrj"):
        read_packing(tmp_path / "p.csv")
    with pytest.raises(InputError, match="unknown packing file format 'pdb'"):
        write_packing(p, tmp_path / "p.xyz", format="pdb")
    with pytest.raises(InputError, match="cannot tell the format"):
        write_packing(p, tmp_path / "p.data")


@pytest.mark.mpi
def test_read_on_root_broadcasts_packing_and_errors(comm, tmp_path):
    path = bad = None
    if comm.rank == 0:
        path, bad = tmp_path / "p.xyz", tmp_path / "bad.xyz"
        write_extxyz(random_packing(n=7), path)
        bad.write_text("7\nLattice=\"1 0 0 0 1 0 0 0 1\"\n")
    path, bad = comm.bcast((path, bad), root=0)  # only rank 0 has the files
    p = read_packing(path, comm=comm)
    assert p == random_packing(n=7)
    with pytest.raises(PackingFileError, match="truncated"):
        read_packing(bad, comm=comm)
