"""ModeSet is frozen; to_arrays gives plain arrays and from_arrays rebuilds an equal set."""

import json

import numpy as np
import pytest

from granslepc.modes import ModeSet, WindowCount, solve_modes


def test_frozen_and_plain_round_trip(shipped):
    p = shipped.problem(14, "stick", "proportional", 1e-7)
    fu = p.frequency_unit
    w0 = shipped.undamped(14, "stick")
    ms = solve_modes(p, window=(w0[10] * 1.0001 * fu, w0[20] * 0.9999 * fu), method="dense")
    with pytest.raises(AttributeError, match="read-only"):
        ms.count = None
    with pytest.raises(ValueError):
        ms.omega[0] = 0
    assert isinstance(ms.count, WindowCount) and ms.count.agrees()
    d = ms.to_arrays()
    assert set(d) == {"omega", "backward_error", "condition", "flagged", "omega_n0", "method",
                      "tol", "is_half", "frequency_unit", "zero_modes", "vectors", "provenance"}
    for key, value in d.items():
        assert isinstance(value, (np.ndarray, str, float, int, bool)), key
    assert d["vectors"].shape == (p.n, len(ms))
    prov = json.loads(d["provenance"])
    assert prov["asked"]["method"] == "dense" and prov["chosen"]["strategy"] == "dense"
    assert prov["count"]["count"] == len(ms)
    back = ModeSet.from_arrays(d)
    assert back == ms and back.count == ms.count and back.comm is None
    np.testing.assert_array_equal(back.gather_vectors(), d["vectors"])
    assert back.full() == ms.full()
    assert ModeSet.from_arrays(ms.to_arrays(vectors=False)) != ms  # vectors differ


def test_auto_records_what_it_chose(shipped):
    p = shipped.problem(14, "slip", "contact", 1e-7)
    ms = solve_modes(p, nev=3, target=shipped.undamped(14, "slip")[20] * p.frequency_unit)
    prov = json.loads(ms.provenance)
    assert prov["asked"]["method"] == "auto" and prov["asked"]["nev"] == 3
    assert prov["chosen"]["strategy"] == "dense"  # n = 42 <= DENSE_AUTO_MAX
