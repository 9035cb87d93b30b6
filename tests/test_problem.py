"""QuadraticEigenproblem: construction from matrices and models, validation."""

import numpy as np
import pytest
import scipy.sparse as sp

from granslepc._petsc import PETSc
from granslepc.errors import InputError
from granslepc.problem import QuadraticEigenproblem

EPS = np.finfo(float).eps


def _matrices(n=40, seed=0):
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, 0.1, random_state=seed)
    K = (A @ A.T + 0.1 * sp.eye(n)).tocsr()
    M = sp.diags(rng.uniform(1, 2, n)).tocsr()
    B = (sp.diags(rng.uniform(0, 0.05, n)) + 0.01 * K).tocsr()
    return M, B, K


@pytest.mark.parametrize("kind", ["scipy", "numpy", "petsc"])
def test_inputs_agree(kind):
    M, B, K = _matrices()
    if kind == "numpy":
        args = [X.toarray() for X in (M, B, K)]
    elif kind == "petsc":
        args = [QuadraticEigenproblem.from_matrices(M, B, K).M,
                QuadraticEigenproblem.from_matrices(M, B, K).B,
                QuadraticEigenproblem.from_matrices(M, B, K).K]
    else:
        args = [M, B, K]
    p = QuadraticEigenproblem.from_matrices(*args, frequency_unit=2.0)
    Ms, Bs, Ks = p.to_scipy()
    for X, Y in zip((Ms, Bs, Ks), (M, B, K), strict=True):
        assert abs(X - Y).max() == 0
    assert p.frequency_unit == 2.0 and p.xi is None and p.n == 40
    # coefficients lowest degree first: [-K, iB, M]
    A0, A1, A2 = p.coefficients
    x = A0.createVecRight()
    x.setRandom()
    y = A0.createVecLeft()
    A1.mult(x, y)
    z = p.B.createVecLeft()
    p.B.mult(x, z)
    np.testing.assert_allclose(y.getArray(), 1j * z.getArray(), rtol=1e-15)
    # 2-norms from Lanczos (1e-8 relative)
    dense = [np.linalg.norm(X.toarray(), 2) for X in (M, B, K)]
    np.testing.assert_allclose(p.norms, dense, rtol=1e-7)
    # P(omega) evaluation
    w = 0.7 - 0.1j
    P = p.evaluate(w)
    ref = w**2 * M + 1j * w * B - K
    got = sp.csr_matrix(p._gather(P))
    assert abs(got - ref).max() <= 4 * EPS * abs(ref).max()


def test_proportional_detected_and_declared():
    M, _, K = _matrices()
    p = QuadraticEigenproblem.from_matrices(M, 0.3 * K, K)
    assert p.xi == pytest.approx(0.3, rel=1e-14) and p.is_proportional
    assert QuadraticEigenproblem.from_matrices(M, None, K).xi == 0.0
    with pytest.raises(InputError, match="xi"):
        QuadraticEigenproblem.from_matrices(M, 0.3 * K, K, xi=0.2)


def test_bad_matrices():
    M, B, K = _matrices()
    n = M.shape[0]
    with pytest.raises(InputError, match="same shape"):
        QuadraticEigenproblem.from_matrices(M, B, K[:-1, :-1])
    with pytest.raises(InputError, match="square"):
        QuadraticEigenproblem.from_matrices(M, B, K[:, :-1])
    A = K.tolil()
    A[0, 1] += 1.0
    with pytest.raises(InputError, match="K is not symmetric"):
        QuadraticEigenproblem.from_matrices(M, B, A.tocsr())
    Kn = K.copy()
    Kn.data[0] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        QuadraticEigenproblem.from_matrices(M, B, Kn)
    with pytest.raises(InputError, match="real"):
        QuadraticEigenproblem.from_matrices(M, B * 1j, K)
    Mneg = M.copy()
    Mneg.data[3] = -1.0
    with pytest.raises(InputError, match="positive definite"):
        QuadraticEigenproblem.from_matrices(Mneg, B, K)
    Mnd = (M + 5.0 * sp.eye(n, k=1) + 5.0 * sp.eye(n, k=-1)).tocsr()  # indefinite
    with pytest.raises(InputError, match="positive definite"):
        QuadraticEigenproblem.from_matrices(Mnd, B, K)
    with pytest.raises(InputError, match="frequency_unit"):
        QuadraticEigenproblem.from_matrices(M, B, K, frequency_unit=-1.0)


def test_from_model_proportional():
    import granslepc
    from granslepc.model import Damping, LinearModel
    path = granslepc.data.packing_path("N14")
    m = LinearModel.from_packing(granslepc.Packing.load(str(path)), friction="stick",
                                 damping=Damping("proportional", 1e-7))
    p = QuadraticEigenproblem.from_model(m)
    assert p.xi == pytest.approx(1e-7 / m.time_unit, rel=1e-14)
    assert p.frequency_unit == m.frequency_unit
    q = p.with_xi(2e-7)
    assert q.xi == pytest.approx(2e-7 / m.time_unit, rel=1e-14)
    assert isinstance(p.K, PETSc.Mat)


def test_norm_eps_takes_its_options_prefix():
    """The Lanczos EPS behind problem.norms reads -gs_modes_norm_* (command line wins)."""
    from granslepc.errors import ConvergenceError
    from granslepc.problem import NORM_PREFIX

    assert NORM_PREFIX == "gs_modes_norm_"
    n = 60
    K = sp.diags([np.full(n, 2.0), -np.ones(n - 1), -np.ones(n - 1)], [0, 1, -1]).tocsr()
    opts = PETSc.Options()
    opts.setValue(NORM_PREFIX + "eps_max_it", "1")
    opts.setValue(NORM_PREFIX + "eps_ncv", "3")
    try:
        p = QuadraticEigenproblem.from_matrices(sp.eye(n), None, K)
        with pytest.raises(ConvergenceError, match="gs_modes_norm_eps_max_it"):
            p.norms  # noqa: B018
    finally:
        opts.delValue(NORM_PREFIX + "eps_max_it")
        opts.delValue(NORM_PREFIX + "eps_ncv")
    fresh = QuadraticEigenproblem.from_matrices(sp.eye(n), None, K)
    assert fresh.norms[2] == pytest.approx(2 + 2 * np.cos(np.pi / (n + 1)), rel=1e-8)
