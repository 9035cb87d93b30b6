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
