"""Contact damping (the paper's): four independent methods agree on every eigenvalue (N = 14)."""

import numpy as np
import pytest

from granslepc.modes import accepted_error, determinant_zeros, solve_modes, solve_state_space
from granslepc.testing import match

# Each method returns pairs with backward error eta <= 1e-12 and condition numbers
# kappa <= ~1e2 here, so each eigenvalue has relative error <= kappa eta ~ 1e-10;
# two methods then agree to 2e-10 < 1e-9 (the requirement).
AGREE = 1e-9


def contact_problem(shipped, friction):
    w0 = shipped.undamped(14, friction)
    base = shipped.problem(14, friction)
    xi = 0.5 * 2 / w0[-1] * base.model.time_unit  # half the top mode's xi_c (in s)
    return shipped.problem(14, friction, "contact", xi)


@pytest.mark.slow
@pytest.mark.parametrize("friction, n_eig", [("slip", 84), ("stick", 168)])
def test_four_methods_agree(shipped, friction, n_eig):
    p = contact_problem(shipped, friction)
    assert p.xi is None and 2 * p.n == n_eig
    dense = solve_modes(p, method="dense").full()
    assert len(dense) == n_eig
    w = dense.omega
    pep = solve_modes(p, nev=p.n, target=np.median(np.abs(w)), method="pep").full()
    ss = solve_state_space(p, nev=2 * p.n, target=np.median(np.abs(w)))
    w0 = shipped.undamped(14, friction) * p.frequency_unit
    det = determinant_zeros(p, np.concatenate([w0, -w0]))
    for other in (pep, ss, det):
        idx = match(other.omega, w)
        err = np.abs(other.omega[idx] - w) / np.abs(w)
        assert err.max() <= AGREE, (other.method, err.max())
        assert other.backward_error.max() <= accepted_error(1e-10), other.method
    assert dense.backward_error.max() <= accepted_error(1e-10)
    # damped modes: Im omega < 0; mirror pairs omega <-> -conj(omega)
    assert np.all(w.imag < 0)
    np.testing.assert_allclose(np.sort_complex(-np.conj(w)), np.sort_complex(w), rtol=1e-12)


def test_vectors_and_half(shipped):
    p = contact_problem(shipped, "stick")
    ms = solve_modes(p, method="dense")
    assert len(ms) == p.n and np.all(ms.omega.real >= 0)
    assert np.all(np.diff(ms.omega.real) >= 0)
    X = ms.gather_vectors()
    M, B, K = (A.toarray() for A in p.to_scipy())
    w = ms.omega_reduced
    R = M @ X * w**2 + 1j * B @ X * w - K @ X
    nM, nB, nK = (np.linalg.norm(A, 2) for A in (M, B, K))
    eta = np.linalg.norm(R, axis=0) / ((abs(w) ** 2 * nM + abs(w) * nB + nK)
                                       * np.linalg.norm(X, axis=0))
    # the reported backward error is this one (2-norms; Lanczos norms to 1e-8); each
    # residual carries roundoff of a few eps relative to the weight, so atol = 16 eps
    np.testing.assert_allclose(ms.backward_error, eta, rtol=1e-6, atol=16 * np.finfo(float).eps)
    novec = solve_modes(p, method="dense", vectors=False)
    assert novec.vectors is None
    np.testing.assert_allclose(novec.omega, ms.omega, rtol=1e-13)
