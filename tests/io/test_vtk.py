"""VTK PolyData: what ParaView reads back equals the packing, binary and ASCII."""


import numpy as np
import pytest
from io_cases import parse_vtp, random_packing

from granslepc.io.vtk import write_vtp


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

