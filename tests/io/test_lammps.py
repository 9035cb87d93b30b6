"""LAMMPS data and dump files: exact values, their conventions, errors naming the line."""

import gzip

import numpy as np
import pytest
from io_cases import DIAM, EPS, HI, LO, RHO, TYPES, XYZ, data_text, shift_tol, write

from granslepc import Grains, InputError, PackingFileError
from granslepc.io.formats import read_packing
from granslepc.io.lammps import read_lammps_data, read_lammps_dump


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


