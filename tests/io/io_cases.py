"""Small packings and file texts shared by the I/O tests."""

import base64
import xml.etree.ElementTree as ET

import numpy as np

from granslepc import Grains, Packing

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

