"""The broadband shaking run against the exact effective mass of one grain on the cup.

Reference: PHYSICS.md 7.1 (one grain on the wall, the Hertz stiffness of the
overlap the DEM sees), as in test_shaking.py for the sinusoidal runs.
"""

import math

import numpy as np
import pytest

from granslepc import shake
from granslepc.model import Damping
from granslepc.testing import chain_effective_mass, grain_on_wall


def _grain():
    case = grain_on_wall()
    p = case.packing
    delta = 4 * p.radii[0] - float(np.diff(p.positions[:, 2])[0]) - 2 * p.radii[0]
    k = 2 * p.grains.effective_young * math.sqrt(p.radii[0] / 2 * delta)
    return p, k, case.expected["mass"]


@pytest.mark.parametrize("xi", [8e-5, 8e-4])
def test_broadband_grain_matches_the_exact_effective_mass(xi):
    """The chirp's FFT ratio at every bin of the band, short chirp or long, matches
    the exact M~ as the sinusoidal runs do: second-order scheme with 64 steps per
    period at the band's top, error ~ (2 pi / 64)^2 / 12 ~ 8e-4, plus the Hertz
    nonlinearity O((W / delta)^2) at W = 1e-3 delta. The record is the chirp plus the
    decay of the transients, whatever the resolution."""
    p, k, m = _grain()
    w0 = math.sqrt(k / m)
    band = (0.5 * w0, 2.0 * w0)
    d = Damping("proportional", xi)
    results = {}
    for periods in (0.5, 4.0):
        em = shake(p, damping=d, band=band, friction="slip", points=24,
                   check_linearity=False, chirp_periods=periods)
        exact = chain_effective_mass(1, k, m, em.omega, xi)
        assert np.abs(em.mass / exact - 1).max() < 2e-3
        assert em.omega.min() >= band[0] and em.omega.max() <= band[1]
        info = em.info
        # chirp + decay, to the step
        assert info["steps"] * info["dt"] == pytest.approx(
            info["chirp_time"] + info["decay_time"], abs=info["dt"])
        results[periods] = info["steps"]
    assert results[0.5] < results[4.0]
