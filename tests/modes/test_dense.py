"""The dense path: every eigenpair of small problems, diagonal and full mass matrices."""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from granslepc.modes import accepted_error, backward_errors, dense_modes
from granslepc.problem import QuadraticEigenproblem


def random_problem(n, diagonal_mass, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    K = A @ A.T + n * np.eye(n)
    Bh = rng.standard_normal((n, n))
    B = 0.1 * (Bh @ Bh.T)
    if diagonal_mass:
        M = np.diag(1.0 + rng.random(n))
    else:
        C = rng.standard_normal((n, n))
        M = C @ C.T / n + np.eye(n)
    return QuadraticEigenproblem.from_matrices(sp.csr_matrix(M), sp.csr_matrix(B),
                                               sp.csr_matrix(K)), (M, B, K)


@pytest.mark.parametrize("diagonal_mass", [True, False])
def test_every_pair_against_the_generalized_linearization(diagonal_mass):
    n = 12
    p, (M, B, K) = random_problem(n, diagonal_mass)
    omega, X = dense_modes(p)
    assert omega.shape == (2 * n,) and X.shape == (n, 2 * n)
    # reference: the lambda-form companion pencil (omega = i lambda), scipy's QZ
    Z, eye = np.zeros((n, n)), np.eye(n)
    lam = sla.eig(np.block([[Z, eye], [-K, -B]]), np.block([[eye, Z], [Z, M]]),
                  right=False)
    ref = np.sort_complex(1j * lam)
    got = np.sort_complex(omega)
    # both backward stable on well-scaled data (kappa ~ 1..100): agreement to 1e-10
    np.testing.assert_allclose(got, ref, rtol=1e-10)
    assert backward_errors(p, omega, X).max() <= accepted_error(1e-10)
    np.testing.assert_allclose(np.linalg.norm(X, axis=0), 1.0, rtol=1e-14)


def test_eigenvalues_only():
    p, _ = random_problem(8, True, seed=3)
    omega, X = dense_modes(p, vectors=False)
    assert X is None
    np.testing.assert_allclose(np.sort_complex(omega), np.sort_complex(dense_modes(p)[0]),
                               rtol=1e-13)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_eigenvalues_of_a_commuting_family_to_a_few_eps(seed):
    """Exact roots: M = I, K = Q diag(k) Q^T, B = Q diag(b) Q^T (each mode its own quadratic).

    k spans two decades and the damping ratios 0.01-0.5. The eigenvalue QZ gives the
    companion matrix carries that linearization's backward error, 35-55 eps relative
    at the top of this spectrum (measured); the complex-symmetric Rayleigh root of
    the computed vector, which replaces it where it lowers the residual, carries the
    square of the vector's error: 6-9 eps measured. The bound, 16 eps, separates the
    two.
    """
    n = 60
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    k = np.geomspace(1.0, 100.0, n)
    b = 2 * rng.uniform(0.01, 0.5, n) * np.sqrt(k)
    K, B = (Q * k) @ Q.T, (Q * b) @ Q.T
    p = QuadraticEigenproblem.from_matrices(sp.identity(n, format="csr"),
                                            sp.csr_matrix((B + B.T) / 2),
                                            sp.csr_matrix((K + K.T) / 2))
    disc = np.sqrt(4 * k - b * b + 0j)
    exact = np.concatenate([(disc - 1j * b) / 2, (-disc - 1j * b) / 2])
    omega, X = dense_modes(p)
    err = np.abs(omega[:, None] - exact[None, :]).min(axis=1) / np.abs(omega)
    assert err.max() <= 16 * np.finfo(float).eps
    # every exact root found once
    assert len(set(np.abs(exact[:, None] - omega[None, :]).argmin(axis=1))) == 2 * n
    assert backward_errors(p, omega, X).max() <= 16 * np.finfo(float).eps
