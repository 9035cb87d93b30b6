"""Backward errors (Tisseur's 2-norm definition) and the Newton refinement of pairs."""

import numpy as np
import scipy.sparse as sp

from granslepc.modes import accepted_error, pair_errors, refine_pairs
from granslepc.problem import QuadraticEigenproblem

W = np.linspace(0.5, 3.0, 20)
C = 0.1  # B = C K: omega^2 + i C w^2 omega - w^2 = 0 per diagonal entry


def problem():
    K = sp.diags(W**2).tocsr()
    return QuadraticEigenproblem.from_matrices(sp.eye(len(W)), C * K, K)


def exact(j):
    k = W[j] ** 2
    return (np.sqrt(4 * k - (C * k) ** 2) - 1j * C * k) / 2


def test_backward_error_and_condition_of_exact_and_perturbed_pairs():
    p = problem()
    e = np.eye(len(W))[:, [3, 7]].astype(complex)
    w = np.array([exact(3), exact(7)])
    eta, kappa = pair_errors(p, w, e)
    # exact pairs: roundoff only (a few eps of the weights)
    assert eta.max() <= 8 * np.finfo(float).eps
    # a relative eigenvalue error d gives eta = |P(w + dw) x| / weight, computed directly
    d = 1e-6
    eta2, _ = pair_errors(p, w * (1 + d), e)
    wp = w * (1 + d)
    k = W[[3, 7]] ** 2
    resid = np.abs(wp**2 + 1j * C * k * wp - k)
    nM, nB, nK = 1.0, C * W.max() ** 2, W.max() ** 2
    np.testing.assert_allclose(eta2, resid / (np.abs(wp) ** 2 * nM + np.abs(wp) * nB + nK),
                               rtol=1e-8)  # the norms are Lanczos estimates to 1e-8
    assert np.all(np.isfinite(kappa)) and np.all(kappa >= 1)


def test_refinement_reaches_the_accepted_error():
    p = problem()
    rng = np.random.default_rng(1)
    j = np.array([2, 11, 19])
    X = np.eye(len(W))[:, j] + 1e-4 * rng.standard_normal((len(W), 3))
    X /= np.linalg.norm(X, axis=0)
    w = np.array([exact(i) for i in j]) * (1 + 1e-5)
    target = accepted_error(1e-10)
    w2, X2, eta, _ = refine_pairs(p, w, X.astype(complex), target=target)
    assert eta.max() <= target
    np.testing.assert_allclose(w2, [exact(i) for i in j], rtol=1e-12)


def test_refinement_keeps_the_side_of_the_axis_when_asked():
    """At an exceptional point (mode 1 critically damped: b = 2 sqrt(k), the double root
    -2i) a pair given slightly off the axis is refined onto the axis, where its Rayleigh
    root lies, unless keep_side is set (a complete set: the fold counted it as a mirror
    pair, and on the axis it would stand for one eigenvalue): then it is kept as given."""
    from granslepc.modes.modeset import AXIS_TOL

    k = np.array([1.0, 4.0, 9.0])
    b = np.array([0.5, 4.0, 1.0])
    p = QuadraticEigenproblem.from_matrices(sp.eye(3), sp.diags(b).tocsr(),
                                            sp.diags(k).tocsr())
    x = np.eye(3)[:, [1]].astype(complex)
    w = np.array([1e-6 - 2j])  # off the axis by 5e-7 relative
    moved, _, eta, _ = refine_pairs(p, w, x, target=1e-20)
    assert abs(moved[0].real) <= AXIS_TOL * abs(moved[0])
    assert abs(moved[0] + 2j) <= 4 * np.finfo(float).eps * 2
    kept, _, eta_kept, _ = refine_pairs(p, w, x, target=1e-20, keep_side=True)
    assert kept[0] == w[0] and eta_kept[0] > eta[0]
