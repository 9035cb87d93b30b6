"""Import/export formats: LAMMPS data and dump files, extended XYZ, VTK PolyData."""

import base64
import gzip
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from granslepc import Grains, InputError, Packing, PackingFileError
from granslepc.io import formats, packing_file
from granslepc.io.formats import (
    read_extxyz,
    read_lammps_data,
    read_lammps_dump,
    read_packing,
    write_extxyz,
    write_packing,
    write_vtp,
)

EPS = np.finfo(float).eps

# Five grains (atom IDs 1..5, type 2 = wall) in a box with a non-zero origin,
# given in the file's coordinates. Rows are in the order of LAMMPS IDs.
LO = LO_ = np.array([-2.0e-3, -2.0e-3, 1.0e-3])
HI = HI_ = np.array([2.0e-3, 2.0e-3, 7.0e-3])
XYZ = XYZ_ = np.array([[-1.5e-3, -1.5e-3, 1.5e-3],
                [0.5e-3, -1.0e-3, 2.0e-3],
                [1.25e-3, 1.5e-3, 3.0e-3],
                [-0.75e-3, 0.25e-3, 4.5e-3],
                [0.0, 0.0, 6.0e-3]])
DIAM = DIAM_ = np.array([1.0e-3, 0.8e-3, 1.2e-3, 1.0e-3, 0.9e-3])
TYPES = np.array([2, 1, 1, 1, 1])
RHO = 2500.0


def shift_tol(values):
    """Rounding of x - lo: half an ulp of the result, bounded by eps * max |x|, |lo|."""
    return 2 * EPS * max(np.abs(values).max(), np.abs(LO).max())


def data_text(*, style="sphere", order=(3, 1, 5, 2, 4), n_header=5, rho=None, image=True,
              extra="", unit=1.0):
    rho = np.full(5, RHO) if rho is None else rho
    XYZ, DIAM, LO, HI = (a / unit for a in (XYZ_, DIAM_, LO_, HI_))
    rows = []
    for i in order:
        k = i - 1
        flags = " 0 1 0" if image else ""
        rows.append(f"{i} {TYPES[k]} {DIAM[k]!r} {rho[k]!r} {XYZ[k, 0]!r} {XYZ[k, 1]!r} "
                    f"{XYZ[k, 2]!r}{flags}")
    style_comment = f" # {style}" if style else ""
    return ("LAMMPS data file via write_data, version 2 Aug 2023, timestep = 1000\n\n"
            f"{n_header} atoms\n2 atom types\n\n"
            f"{LO[0]!r} {HI[0]!r} xlo xhi\n{LO[1]!r} {HI[1]!r} ylo yhi\n"
            f"{LO[2]!r} {HI[2]!r} zlo zhi\n\n"
            f"Atoms{style_comment}\n\n" + "\n".join(rows) + "\n" + extra +
            "\nVelocities\n\n" + "\n".join(f"{i} 0 0 0 0 0 0" for i in order) + "\n")


def write(path, text):
    path.write_text(text)
    return path


def error_text(excinfo):
    return str(excinfo.value)


# -- LAMMPS data -------------------------------------------------------------

def test_lammps_data_sphere_shifted_sorted_and_density_from_file(tmp_path):
    path = write(tmp_path / "pack.data", data_text())
    p = read_lammps_data(path, fixed_types=(2,), grains=Grains(shear_modulus=29e9))
    assert p.n_grains == 5 and p.fixed.tolist() == [True, False, False, False, False]
    np.testing.assert_allclose(p.box, HI - LO, rtol=0, atol=shift_tol(HI))
    np.testing.assert_allclose(p.positions, XYZ - LO, rtol=0, atol=shift_tol(XYZ))
    np.testing.assert_array_equal(p.radii, DIAM / 2)
    assert p.periodic.tolist() == [True, True, False]
    assert p.gravity.tolist() == [0.0, 0.0, -9.8]
    assert p.grains.density == RHO and p.grains.shear_modulus == 29e9
    assert "2500.0 kg/m^3" in p.metadata["density_source"]
    assert p.metadata["source_format"] == "lammps-data"


def test_lammps_data_length_scale_and_no_style_comment(tmp_path):
    mm = data_text(style=None, unit=1e-3)  # the same numbers in mm
    p = read_lammps_data(write(tmp_path / "mm.data", mm), length_scale=1e-3,
                         periodic=(True, False, False))
    # x/1e-3, lo/1e-3, their difference, times 1e-3: four roundings
    np.testing.assert_allclose(p.positions, XYZ - LO, rtol=0, atol=4 * shift_tol(XYZ))
    np.testing.assert_allclose(p.radii, DIAM / 2, rtol=2 * EPS)
    assert p.periodic.tolist() == [True, False, False] and p.n_fixed == 0


def test_lammps_data_densities_within_rounding_are_one_material(tmp_path):
    rho = RHO * (1 + np.array([0, 1, -1, 2, 0]) * EPS)
    p = read_lammps_data(write(tmp_path / "a.data", data_text(rho=rho)))
    assert abs(p.grains.density - RHO) <= 2 * EPS * RHO


def test_lammps_data_wraps_periodic_axes(tmp_path):
    text = data_text().replace(f" {XYZ[4, 0]!r} {XYZ[4, 1]!r} {XYZ[4, 2]!r}",
                               f" {HI[0] + 0.5e-3!r} 0.0 {XYZ[4, 2]!r}")
    p = read_lammps_data(write(tmp_path / "w.data", text))
    assert abs(p.positions[4, 0] - 0.5e-3) <= shift_tol(HI)


@pytest.mark.parametrize("change, kind, words", [
    (dict(style="atomic"), InputError, ["'atomic'", "line 10", "sphere"]),
    (dict(style="hybrid sphere dipole"), InputError, ["'hybrid'"]),
    (dict(rho=np.array([RHO, RHO, 2650.0, RHO, RHO])), InputError,
     ["different densities", "2650.0", "one material", "atom 3, line 12"]),
    (dict(n_header=6), PackingFileError, ["line 18", "6 atom lines", "found only 5"]),
    (dict(n_header=4), PackingFileError, ["line 16", "end of the Atoms section"]),
    (dict(image=False, extra="6 1 0.001 2500 0 0 0.002 0 0 0\n"), PackingFileError,
     ["line 17", "an atom line 'atom-ID atom-type diameter density x y z"]),
])
def test_lammps_data_errors_name_file_line_and_problem(tmp_path, change, kind, words):
    n_header = change.pop("n_header", 5 + ("extra" in change))
    path = write(tmp_path / "bad.data", data_text(n_header=n_header, **change))
    with pytest.raises(kind) as excinfo:
        read_lammps_data(path)
    message = error_text(excinfo)
    assert str(path) in message
    for word in words:
        assert word in message


def test_lammps_data_malformed_values(tmp_path):
    good = data_text()
    cases = [
        (good.replace(f"3 1 {DIAM[2]!r}", "3 1 big"), "line 12", "a diameter", "'big'"),
        (good.replace("2 atom types\n", "two atom types\n"), "line 4", "header line", "'two"),
        (good.replace(f"{LO[1]!r} {HI[1]!r} ylo yhi\n", ""), "no 'ylo yhi' line", "", ""),
        (good.replace(f"{LO[0]!r} {HI[0]!r} xlo", f"{LO[0]!r} xlo"), "line 6", "'lo hi xlo xhi'",
         ""),
        (good.replace("Atoms # sphere", "Atom # sphere"), "line 10", "section keyword", "'Atom"),
        (good.replace("Atoms # sphere", "Masses"), "no Atoms section", "", ""),
        (good.replace(f"\n5 {TYPES[4]}", f"\n3 {TYPES[4]}"), "atom ID 3 appears twice",
         "lines 12 and 14", ""),
    ]
    for text, *words in cases:
        path = write(tmp_path / "m.data", text)
        with pytest.raises((PackingFileError, InputError)) as excinfo:
            read_lammps_data(path)
        for word in [str(path), *words]:
            assert word in error_text(excinfo), (word, error_text(excinfo))


def test_lammps_data_type_labels(tmp_path):
    text = data_text().replace("\n\nAtoms", "\n\nAtom Type Labels\n\n1 grain\n2 wall\n\nAtoms")
    text = text.replace(f"\n1 2 {DIAM[0]!r}", f"\n1 wall {DIAM[0]!r}")  # a type by its label
    path = write(tmp_path / "labels.data", text)
    assert read_lammps_data(path, fixed_types=("wall",)).fixed.tolist() == [True] + [False] * 4
    assert read_lammps_data(path, fixed_types=2) == read_lammps_data(path, fixed_types=("wall",))
    with pytest.raises(InputError, match=r"type label\(s\) \['walls'\] .*labels: \['grain', "):
        read_lammps_data(path, fixed_types=("walls",))
    with pytest.raises(PackingFileError, match=r"line 18: expected an integer atom-type or a "
                                               r"label .*, got 'rock'"):
        read_lammps_data(write(tmp_path / "rock.data", text.replace("\n1 wall", "\n1 rock")))


def test_lammps_data_outside_box_and_unknown_fixed_type(tmp_path):
    text = data_text().replace(f"{XYZ[1, 2]!r} 0 1 0", f"{HI[2] + 1e-3!r} 0 1 0")
    with pytest.raises(InputError, match=r"line 15: atom 2 .* outside the box"):
        read_lammps_data(write(tmp_path / "o.data", text))
    with pytest.raises(InputError, match=r"fixed_types names atom type\(s\) \[3\]"):
        read_lammps_data(write(tmp_path / "t.data", data_text()), fixed_types=(2, 3))
    with pytest.raises(InputError, match="triclinic"):
        read_lammps_data(write(tmp_path / "tri.data", data_text().replace(
            "\n\nAtoms", "\n0.1 0 0 xy xz yz\n\nAtoms")))


# -- LAMMPS dump -------------------------------------------------------------

def dump_snapshot(timestep, columns, xyz, radius, *, flags="pp ff pp"):
    lines = [f"ITEM: TIMESTEP\n{timestep}\n", "ITEM: NUMBER OF ATOMS\n5\n",
             f"ITEM: BOX BOUNDS {flags}\n"
             + "".join(f"{a!r} {b!r}\n" for a, b in zip(LO, HI, strict=True)),
             f"ITEM: ATOMS {' '.join(columns)}\n"]
    values = {"id": np.arange(1, 6), "type": TYPES, "radius": radius, "diameter": 2 * radius,
              "vx": np.zeros(5), "mass": np.pi / 6 * (2 * radius) ** 3 * RHO}
    for axis, a in enumerate("xyz"):
        values[a] = xyz[:, axis]
        values[a + "s"] = (xyz[:, axis] - LO[axis]) / (HI[axis] - LO[axis])
    for k in (4, 0, 2, 3, 1):  # a dump is not sorted by ID
        lines.append(" ".join(repr(values[c][k].item()) for c in columns) + "\n")
    return "".join(lines)


XYZ2 = XYZ + np.array([0.1e-3, -0.1e-3, 0.2e-3])
COLS1 = ["id", "type", "x", "y", "z", "radius"]
COLS2 = ["z", "radius", "vx", "id", "y", "type", "x", "mass"]


def test_lammps_dump_two_snapshots_shuffled_columns(tmp_path):
    path = write(tmp_path / "run.lammpstrj",
                 dump_snapshot(0, COLS1, XYZ, DIAM / 2) + dump_snapshot(500, COLS2, XYZ2, DIAM / 4))
    last = read_lammps_dump(path, fixed_types=(2,))
    first = read_lammps_dump(path, timestep=0)
    np.testing.assert_allclose(last.positions, XYZ2 - LO, rtol=0, atol=shift_tol(XYZ2))
    np.testing.assert_array_equal(last.radii, DIAM / 4)
    assert last.periodic.tolist() == [True, False, True]
    assert last.fixed.tolist() == [True, False, False, False, False]
    assert last.metadata["timestep"] == 500
    assert abs(last.grains.density - RHO) <= 8 * EPS * RHO  # from mass / (pi/6 d^3)
    np.testing.assert_allclose(first.positions, XYZ - LO, rtol=0, atol=shift_tol(XYZ))
    np.testing.assert_array_equal(first.radii, DIAM / 2)
    assert first.metadata["timestep"] == 0 and first.grains.density == Grains().density
    assert read_packing(path, timestep=0) == first


def test_lammps_dump_scaled_coordinates_and_diameter(tmp_path):
    text = dump_snapshot(7, ["xs", "ys", "zs", "type", "id", "diameter"], XYZ, DIAM / 2,
                         flags="pp pp fm")
    p = read_lammps_dump(write(tmp_path / "dump.scaled", text))
    # x = lo + xs (hi - lo), then shifted by lo: a few roundings of size eps * |x|.
    np.testing.assert_allclose(p.positions, XYZ - LO, rtol=0, atol=4 * shift_tol(XYZ))
    np.testing.assert_allclose(p.radii, DIAM / 2, rtol=EPS)
    assert p.periodic.tolist() == [True, True, False]


def test_lammps_dump_errors(tmp_path):
    two = dump_snapshot(0, COLS1, XYZ, DIAM / 2) + dump_snapshot(500, COLS2, XYZ2, DIAM / 4)
    path = write(tmp_path / "a.dump", two)
    with pytest.raises(InputError, match="no snapshot with timestep 250.*timesteps 0, 500"):
        read_lammps_dump(path, timestep=250)
    # a truncated last snapshot: the last is refused, the first still reads
    lines = two.splitlines(keepends=True)
    path = write(tmp_path / "cut.dump", "".join(lines[:-2]))
    with pytest.raises(PackingFileError, match=r"cut.dump, line 27: expected 5 atom lines "
                                               r"for timestep 500 .*truncated after 3"):
        read_lammps_dump(path)
    assert read_lammps_dump(path, timestep=0).n_grains == 5
    bad = two.replace(f"{XYZ2[0, 2]!r} {DIAM[0] / 4!r}", f"{XYZ2[0, 2]!r} abc")
    path = write(tmp_path / "bad.dump", bad)
    with pytest.raises(PackingFileError, match=r"bad.dump, line 25: expected a number in "
                                               r"column 'radius', got 'abc'"):
        read_lammps_dump(path)
    path = write(tmp_path / "nor.dump", dump_snapshot(0, ["id", "type", "x", "y", "z"], XYZ,
                                                      DIAM))
    with pytest.raises(InputError, match="neither a 'radius' nor a 'diameter'"):
        read_lammps_dump(path)
    path = write(tmp_path / "item.dump", two.replace("ITEM: NUMBER OF ATOMS", "ITEM: ATOM COUNT"))
    with pytest.raises(PackingFileError, match=r"item.dump, line 3: expected one of ITEM"):
        read_lammps_dump(path)
    path = write(tmp_path / "gz.dump.gz", "")
    path.write_bytes(gzip.compress(two.encode()))
    assert read_packing(path).metadata["timestep"] == 500


# -- extended XYZ ------------------------------------------------------------

def random_packing(n=40, seed=3):
    rng = np.random.default_rng(seed)
    box = np.array([6e-3, 5e-3, 9e-3]) * (1 + rng.random(3) / 3)
    return Packing(positions=rng.random((n, 3)) * box, radii=0.3e-3 * (1 + rng.random(n)),
                   fixed=rng.random(n) < 0.3, box=box, periodic=[True, False, True],
                   gravity=[0.0, 1e-17 / 3, -9.80665],
                   grains=Grains(radius=0.7e-3, density=2650.0 / 3, shear_modulus=29e9,
                                 poisson_ratio=0.2 / 3),
                   metadata={"seed": 3, "protocol": 'cup "A", 1 mm\\2', "phi": 0.6 / 7,
                             "settled": True, "odd key": "x=1", "count": -12,
                             "path": "/tmp/a b.data"})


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


# -- VTK PolyData ------------------------------------------------------------

def parse_vtp(path):
    root = ET.parse(path).getroot()
    assert root.tag == "VTKFile" and root.get("type") == "PolyData"
    assert root.get("byte_order") == "LittleEndian" and root.get("header_type") == "UInt64"
    dtypes = {"Float64": "<f8", "Int32": "<i4", "Int64": "<i8", "UInt8": "<u1"}

    def values(da):
        dtype = np.dtype(dtypes[da.get("type")])
        if da.get("format") == "binary":
            raw = base64.b64decode(da.text.strip())
            nbytes = int(np.frombuffer(raw[:8], "<u8")[0])
            assert nbytes == len(raw) - 8
            return np.frombuffer(raw[8:], dtype)
        assert da.get("format") == "ascii"
        return np.array(da.text.split(), dtype=dtype)

    piece = root.find("PolyData/Piece")
    n = int(piece.get("NumberOfPoints"))
    assert int(piece.get("NumberOfVerts")) == n
    points = piece.find("Points/DataArray")
    out = {"n": n, "points": values(points).reshape(-1, int(points.get("NumberOfComponents")))}
    for group in ("PointData", "Verts"):
        for da in piece.find(group).findall("DataArray"):
            out[da.get("Name")] = values(da)
    for da in root.find("PolyData/FieldData").findall("DataArray"):
        out[da.get("Name")] = values(da)
    return out


@pytest.mark.parametrize("binary", [True, False])
def test_vtp_parses_back(tmp_path, binary):
    p = random_packing()
    path = tmp_path / "p.vtp"
    write_vtp(p, path, binary=binary)
    v = parse_vtp(path)
    assert v["n"] == p.n_grains
    np.testing.assert_array_equal(v["points"], p.positions)  # both encodings are exact
    np.testing.assert_array_equal(v["radius"], p.radii)
    np.testing.assert_array_equal(v["fixed"], p.fixed.astype(int))
    np.testing.assert_array_equal(v["id"], np.arange(p.n_grains))
    np.testing.assert_array_equal(v["connectivity"], np.arange(p.n_grains))
    np.testing.assert_array_equal(v["offsets"], np.arange(1, p.n_grains + 1))
    np.testing.assert_array_equal(v["box"], p.box)
    np.testing.assert_array_equal(v["periodic"], p.periodic.astype(int))
    np.testing.assert_array_equal(v["gravity"], p.gravity)


# -- atomic writes -----------------------------------------------------------

def test_failed_write_leaves_nothing_and_keeps_old_file(tmp_path, monkeypatch):
    p = random_packing(n=3 * formats._CHUNK // 2)  # two chunks of rows
    chunks = list(formats._extxyz_chunks(p))
    assert len(chunks) == 3

    real = formats._extxyz_chunks
    monkeypatch.setattr(formats, "_extxyz_chunks", lambda packing: _failing(real, packing))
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

    monkeypatch.setattr(packing_file.os, "fsync", broken_fsync)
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
