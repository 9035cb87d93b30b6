"""The continuation's linear algebra (SparseFamily, DenseFamily) against plain scipy.

Both families must give the products M x, C x, K x, and solves with their
factorization of P(omega, xi) = omega^2 M + i omega xi C - K, that a dense scipy
computation gives: products to the rounding bound of a dot product, solves to the
backward error of an LU with partial pivoting.
"""

import numpy as np
import pytest
import scipy.sparse as sp

from granslepc.continuation.operators import DenseFamily, SparseFamily
from granslepc.problem import QuadraticEigenproblem

EPS = np.finfo(float).eps


def _matrices(n=30, seed=3):
    """Real symmetric M (diagonal), C, K of different sparsity patterns."""
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, 0.15, random_state=seed)
    K = (A @ A.T + sp.eye(n)).tocsr()
    Bm = sp.random(n, n, 0.05, random_state=seed + 1)
    C = (Bm + Bm.T + 0.1 * sp.eye(n)).tocsr()
    M = sp.diags(rng.uniform(1, 2, n)).tocsr()
    return M, C, K


def _families(M, C, K):
    problem = QuadraticEigenproblem.from_matrices(M, C, K)
    norms = problem.norms
    sparse = SparseFamily(problem.M, problem.B, problem.K, comm=problem.comm, norms=norms,
                          frequency_unit=1.0)
    dense = DenseFamily(M.toarray(), C.toarray(), K.toarray(), norms=norms,
                        frequency_unit=1.0)
    return sparse, dense


@pytest.mark.parametrize("which", ["sparse", "dense"])
def test_products_and_solves_match_scipy(which):
    M, C, K = _matrices()
    n = M.shape[0]
    fam = dict(zip(("sparse", "dense"), _families(M, C, K), strict=True))[which]
    rng = np.random.default_rng(7)
    X = rng.standard_normal((n, 5)) + 1j * rng.standard_normal((n, 5))
    for j in range(X.shape[1]):
        x = X[:, j]
        single = fam.apply(x)
        mc = fam.apply_mc(x)
        assert np.shape(single) == (3, n) and np.shape(mc) == (2, n)
        # a dot product of m terms is exact to m eps times the sum of |terms| (complex: 2x)
        for i, A in enumerate((M, C, K)):
            bound = 2 * np.diff(A.tocsr().indptr).max() * EPS * (abs(A) @ np.abs(x))
            assert np.all(np.abs(single[i] - A @ x) <= bound + 1e-300)
            if i < 2:
                np.testing.assert_array_equal(mc[i], single[i])
    # P(omega, xi) factored, then solved: the backward error of an LU with partial
    # pivoting, |P y - b| <= c n eps |P| |y| (c = 8 covers the complex arithmetic)
    omega, xi = 1.7 - 0.3j, 0.4
    P = (omega * omega * M + 1j * omega * xi * C - K).toarray()
    fam.factor(omega, xi)
    assert fam.shift == omega and fam.factorizations == 1
    for j in range(2):
        b = X[:, j]
        y = fam.solve(b)
        assert np.all(np.abs(P @ y - b) <= 8 * n * EPS * (np.abs(P) @ np.abs(y)))
    assert fam.solves == 2
    fam.destroy()


def test_dense_exactly_singular_is_a_solve_failure():
    """A zero pivot (P exactly singular) is reported, not solved with."""
    from granslepc.continuation.operators import SolveFailure

    n = 4
    M, C = np.eye(n), np.zeros((n, n))
    K = np.diag([1.0, 4.0, 9.0, 16.0])
    fam = DenseFamily(M, C, K, norms=(1.0, 0.0, 16.0), frequency_unit=1.0)
    with pytest.raises(SolveFailure):
        fam.factor(2.0, 0.0)  # omega^2 = 4 is an eigenvalue of (K, M): P = 4 I - K
    fam.factor(2.5, 0.0)
    y = fam.solve(np.ones(n, complex))
    np.testing.assert_allclose((6.25 * M - K) @ y, np.ones(n), rtol=0, atol=8 * n * EPS * 16)


def test_dense_compiled_krylov_equals_the_generic_loop():
    """DenseFamily.deflated_krylov (compiled) gives the Krylov space of the tracer's loop.

    Both run the same steps in different summation orders: they agree to rounding
    amplified by the condition number of P(sigma), ``64 n eps cond(P)``. Also with one
    vector (k = 1).
    """
    from granslepc.continuation.tracer import ModeTracer, TraceSettings

    M, C, K = _matrices()
    n = M.shape[0]
    _, fam = _families(M, C, K)
    tracer = ModeTracer(fam, TraceSettings(eta_target=1e-12, krylov=4))
    rng = np.random.default_rng(11)
    x = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    x /= np.linalg.norm(x)
    Mx, Cx = M @ x, C @ x
    sigma, xi, w = 1.3 - 0.2j, 0.3, 1.25 - 0.21j
    fam.factor(sigma, xi)
    P = (sigma * sigma * M + 1j * sigma * xi * C - K).toarray()
    tol = 64 * n * EPS * np.linalg.cond(P)
    qx = (2 * w * Mx + 1j * xi * Cx) / (x @ (2 * w * Mx + 1j * xi * Cx))
    coef = np.array([2 * sigma, 1j * xi])
    px = coef @ np.array([Mx, Cx])
    u = rng.standard_normal(n).astype(complex)
    V0, P0 = tracer._krylov(u, x, qx, px, coef, 4)
    solves = fam.solves
    V1, P1 = fam.deflated_krylov(u, x, qx, px, coef, 4)
    assert fam.solves == solves + 4
    assert V1.shape == V0.shape == (n, 4) and P1.shape == P0.shape == (3, 4, 4)
    assert np.max(np.abs(V1 - V0)) <= tol
    for A, B in zip(P0, P1, strict=True):
        assert np.max(np.abs(A - B)) <= tol * np.max(np.abs(A))
    # orthonormal, and deflated: no component along x in the P'(w)-weighted sense
    np.testing.assert_allclose(V1.conj().T @ V1, np.eye(4), atol=tol)
    assert np.max(np.abs(qx @ V1)) <= tol
    solves = fam.solves
    (V0, P0), (V1, P1) = (f(u, x, qx, px, coef, 1) for f in
                          (tracer._krylov, fam.deflated_krylov))
    assert fam.solves == solves + 2 and V1.shape == V0.shape == (n, 1)
    assert np.max(np.abs(V1 - V0)) <= tol
    assert np.max(np.abs(P1 - P0)) <= tol * np.max(np.abs(P0))


def test_krylov_stops_on_an_invariant_space():
    """Decoupled modes (diagonal M, C, K), the start vector in the span of two of them:
    the third Krylov vector has nothing new, and both the compiled and the generic loop
    stop there with the same two vectors (one solve each for the third attempt)."""
    from granslepc.continuation.tracer import ModeTracer, TraceSettings

    n = 6
    lam = np.array([1.0, 2.0, 3.5, 5.0, 7.0, 9.0])
    c = np.array([0.2, 0.3, 0.1, 0.4, 0.5, 0.6])
    M, C, K = np.eye(n), np.diag(c), np.diag(lam)
    fam = DenseFamily(M, C, K, norms=(1.0, 0.6, 9.0), frequency_unit=1.0)
    tracer = ModeTracer(fam, TraceSettings(eta_target=1e-12, krylov=4))
    xi = 0.3
    w = complex(-0.5j * xi * c[2] + np.sqrt(lam[2] - (xi * c[2] / 2) ** 2))  # mode 2's root
    x = np.eye(n)[2].astype(complex)
    Mx, Cx = M @ x, C @ x
    sigma = 1.1 * w
    fam.factor(sigma, xi)
    pp = 2 * w * Mx + 1j * xi * Cx
    qx = pp / (x @ pp)
    coef = np.array([2 * sigma, 1j * xi])
    px = coef @ np.array([Mx, Cx])
    u = (np.eye(n)[0] + np.eye(n)[1]).astype(complex)
    for krylov in (tracer._krylov, fam.deflated_krylov):
        solves = fam.solves
        V, P = krylov(u, x, qx, px, coef, 4)
        assert V.shape == (n, 2) and P.shape == (3, 2, 2)
        assert fam.solves == solves + 3
        assert np.max(np.abs(V[2:])) <= 16 * EPS  # in span(e0, e1)
        np.testing.assert_allclose(V.conj().T @ V, np.eye(2), atol=16 * EPS)


def test_a_path_basis_too_small_to_restart_in_is_refused():
    from granslepc.continuation.tracer import TraceSettings

    with pytest.raises(ValueError, match=r"basis_max = 13 is below 2 \(history \+ 1\) \+ 2 = 14"):
        TraceSettings(eta_target=1e-12, history=5, basis_max=13)
    assert TraceSettings(eta_target=1e-12, history=5, basis_max=14).basis_max == 14


def _counts_case():
    """The test matrices and points (s, xi) where Q(s, xi) = -s^2 M + s xi C - K has no
    eigenvalue within 1e-8 ||Q|| of zero (so its inertia is decided beyond roundoff)."""
    M, C, K = _matrices()
    points = []
    for s in np.linspace(0.05, 12.0, 40):
        for xi in (0.3, 2.0, 9.0):
            ev = np.linalg.eigvalsh((-s * s * M + s * xi * C - K).toarray())
            if np.min(np.abs(ev)) > 1e-8 * np.max(np.abs(ev)):
                points.append((s, xi, int(np.sum(ev < 0))))
    counts = {c for _, _, c in points}
    assert len(points) >= 100 and len(counts) >= 10  # the points span many inertias
    return (M, C, K), points


@pytest.mark.parametrize("which", ["sparse", "dense"])
def test_inertia_of_q_matches_eigvalsh(which):
    """negatives(s, xi), the identity count of the overdamped branches, equals the number
    of negative eigenvalues of Q(s, xi) that numpy's eigvalsh gives."""
    from granslepc.continuation.operators import sparse_negatives

    (M, C, K), points = _counts_case()
    fam = dict(zip(("sparse", "dense"), _families(M, C, K), strict=True))[which]
    assert [fam.negatives(s, xi) for s, xi, _ in points] == [c for _, _, c in points]
    fam.destroy()
    if which == "sparse":  # and the sparse LDL^T gave them (no dense fallback)
        assert all(sparse_negatives((-s * s * M + s * xi * C - K).tocsc()) == c
                   for s, xi, c in points)


@pytest.mark.mpi
def test_inertia_of_q_on_two_ranks(comm):
    """The distributed family's count (rows gathered on rank 0, the count sent to every
    rank) equals eigvalsh's on every rank."""
    (M, C, K), points = _counts_case()
    sparse, _ = _families(M, C, K)
    assert comm.size == 1 or sparse.rows != (0, sparse.n)  # distributed on > 1 rank
    assert [sparse.negatives(s, xi) for s, xi, _ in points] == [c for _, _, c in points]
    sparse.destroy()


def test_inertia_with_two_by_two_pivots_and_no_diagonal():
    """A zero diagonal forces 2 x 2 pivots on the dense LDL^T, and rules out the sparse one
    (diagonal pivots only): it says so (None) and the family counts densely."""
    from granslepc.continuation.operators import dense_negatives, sparse_negatives

    rng = np.random.default_rng(5)
    for n in (2, 7, 40):
        A = rng.standard_normal((n, n))
        A = A + A.T
        np.fill_diagonal(A, 0.0)
        want = int(np.sum(np.linalg.eigvalsh(A) < 0))
        assert dense_negatives(A) == want
        assert sparse_negatives(sp.csc_matrix(A)) in (None, want)
    assert sparse_negatives(sp.csc_matrix(np.array([[0.0, 1.0], [1.0, 0.0]]))) is None
    # the family's count where the sparse one cannot be used: Q(0) = -K, zero diagonal
    n = 6
    K = sp.csr_matrix(np.kron(np.eye(n // 2), [[0.0, 1.0], [1.0, 0.0]]))
    assert sparse_negatives(sp.csc_matrix(-K)) is None
    problem = QuadraticEigenproblem.from_matrices(sp.identity(n, format="csr"), None, K)
    fam = SparseFamily(problem.M, problem.M, problem.K, comm=problem.comm,
                       norms=(1.0, 1.0, 1.0), frequency_unit=1.0)
    assert fam.negatives(0.0, 0.0) == n // 2
    fam.destroy()
