"""The direct sweep of M~(omega) against a dense solve per frequency, to solver precision.

The sweep reuses factorizations and starts from combinations of earlier
solutions (granslepc.effective_mass._FrequencySolver); its stated stopping
test is the normwise backward error <= RESIDUAL_ETA (one unit roundoff), with
||H|| bounded by ||K||_inf + w ||B||_inf + w^2 ||M||_inf. Then
||u - u_exact||_2 <= ||H^-1||_2 ||r||_2 <= ||H^-1||_2 RESIDUAL_ETA (||H|| ||u|| + ||f||),
and |M~ - m^T u_dense| is bounded by ||m||_2 times that plus the dense solve's own
||H^-1||_2 ||r_dense||_2: the tolerance below, per frequency, from the condition
of H(omega) computed densely on the shipped N = 14 packing.
"""

import numpy as np
import pytest

import granslepc.data
from granslepc import effective_mass
from granslepc._blas import single_threaded
from granslepc.effective_mass import RESIDUAL_ETA
from granslepc.model import Damping, LinearModel


@pytest.fixture(scope="module")
def n14():
    return granslepc.data.packing("N14")


def _dense_reference(model, w):
    """(m^T u, error bound) per reduced frequency from dense solves of H(w) u = f_w(w)."""
    M, B, K = (A.toarray() for A in model.to_scipy())
    kw = model.vector_to_numpy(model.wall_stiffness).real
    bw = model.vector_to_numpy(model.wall_damping).real * model.xi_reduced
    mw = model.vector_to_numpy(model.mass_weights).real
    norms = [np.abs(A).sum(axis=1).max() for A in (K, B, M)]
    value, bound = [], []
    for s in w:
        H = K - s * s * M - 1j * s * B
        f = -(kw - 1j * s * bw)
        u = np.linalg.solve(H, f)
        inv = 1.0 / np.linalg.svd(H, compute_uv=False)[-1]  # ||H^-1||_2
        normH = norms[0] + s * norms[1] + s * s * norms[2]
        r_dense = np.linalg.norm(H @ u - f)
        r_sweep = RESIDUAL_ETA * (normH * np.linalg.norm(u) + np.linalg.norm(f))
        value.append(mw @ u)
        # the factor 1.01 covers ||u_sweep|| vs ||u||; the last term m^T u's own rounding
        bound.append(np.linalg.norm(mw) * inv * (1.01 * r_sweep + r_dense)
                     + 4 * np.finfo(float).eps * np.abs(mw) @ np.abs(u))
    return np.array(value), np.array(bound)


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_sweep_is_as_accurate_as_a_solve_per_frequency(n14, friction):
    """A closely spaced sweep across the modes: every frequency within the bound, and
    the reuse exercised (far fewer factorizations than frequencies)."""
    model = LinearModel.from_packing(n14, friction=friction, damping=Damping("contact", 8e-5))
    omega = np.linspace(0.0, 6e5, 241)
    em = effective_mass(model, omega)
    with single_threaded():  # 84 x 84 dense solves: threads only contend
        ref, bound = _dense_reference(model, omega * model.time_unit)
    err = np.abs(em.mass / model.mass_unit - ref)
    assert (err <= bound).all(), (err / bound).max()
    assert em.info["factorizations"] < omega.size / 4
