"""Sparse undamped modes and the damped frequency each one predicts."""

import numpy as np
import pytest

from granslepc.errors import InputError
from granslepc.modes import damped_estimate, solve_modes, undamped_modes
from granslepc.testing import EPS, exact_proportional


@pytest.mark.parametrize("n, friction", [(14, "stick"), (400, "slip")])
def test_undamped_modes_match_dense_eigh(shipped, n, friction):
    p = shipped.problem(n, friction)
    fu = p.frequency_unit
    w0 = shipped.undamped(n, friction)
    k = 10
    mid = len(w0) // 2
    omega0, X = undamped_modes(p, nev=k, target=w0[mid] * fu)
    assert len(omega0) == k and X.shape == (p.n, k)
    # the k exact omega_0 nearest the target
    ref = np.sort(w0[np.argsort(np.abs(w0 - w0[mid]), kind="stable")[:k]])
    # omega_0^2 to 1e-10 relative (SLEPc tol; eigh is backward stable): omega_0 to half that
    np.testing.assert_allclose(omega0 / fu, ref, rtol=1e-10)
    M = p.to_scipy()[0]
    G = X.conj().T @ (M @ X)
    np.testing.assert_allclose(G, np.eye(k), atol=1e-8)


@pytest.mark.slow
def test_damped_estimate_is_exact_for_proportional_damping(shipped):
    w0 = shipped.undamped(400, "slip")
    tu = shipped.problem(400, "slip").model.time_unit
    xi = 0.5 * 2 / w0[-1]  # every mode underdamped, the top one at half its xi_c
    p = shipped.problem(400, "slip", "proportional", xi * tu)
    fu = p.frequency_unit
    omega0, X = undamped_modes(p, nev=6, target=w0[-1] * fu)  # the top (most damped) six
    est = damped_estimate(p, X) / fu
    # the Rayleigh quotients are exact to second order in the vectors' error:
    # what is left is eigh's (reference_error: 2 n eps at the top)
    exact, _ = exact_proportional(omega0 / fu, xi)
    np.testing.assert_allclose(est, exact, rtol=1e-10)
    # overdamped (every mode of N = 14 at 3 xi_c of its top one): the slow root,
    # on the imaginary axis
    top = shipped.undamped(14, "stick")[-1]
    xi2 = 3 * 2 / top
    p2 = shipped.problem(14, "stick", "proportional", xi2 * shipped.problem(14,
                                                                            "stick").model.time_unit)
    fu2 = p2.frequency_unit
    w, X2 = undamped_modes(p2, nev=1, target=top * fu2)
    e2 = damped_estimate(p2, X2)[0] / fu2
    slow, _ = exact_proportional(w / fu2, xi2)
    assert e2.real == 0 and e2.imag < 0
    np.testing.assert_allclose(e2, slow[0], rtol=1e-10)


@pytest.mark.slow
def test_damped_estimate_is_first_order_for_contact_damping(shipped):
    """The estimate's error shrinks with the square of the damping."""
    w0 = shipped.undamped(400, "stick")
    tu = shipped.problem(400, "stick").model.time_unit
    errors = []
    for scale in (0.02, 0.01):
        p = shipped.problem(400, "stick", "contact", scale * 2 / w0[0] * tu)
        fu = p.frequency_unit
        target = w0[0] * fu
        _, X = undamped_modes(p, nev=1, target=target)
        est = damped_estimate(p, X)[0]
        exact = solve_modes(p, nev=1, target=est, method="pep").omega[0]
        errors.append(abs(est - exact) / abs(exact))
    assert errors[1] > 100 * EPS
    assert 3.0 < errors[0] / errors[1] < 5.0


def test_undamped_bad_requests(shipped):
    p = shipped.problem(14, "stick")
    with pytest.raises(InputError, match="nev"):
        undamped_modes(p, nev=p.n + 1, target=1.0)
    with pytest.raises(InputError, match="target"):
        undamped_modes(p, nev=2, target=-1.0)


@pytest.mark.slow
def test_undamped_modes_nearest_in_omega_not_omega_squared(shipped):
    """SLEPc ranks by |omega^2 - t^2|, which favours modes below t; the result must be
    the nev nearest in omega (a case with many modes per shift, N = 400 frictionless)."""
    p = shipped.problem(400, "slip")
    fu = p.frequency_unit
    w0 = shipped.undamped(400, "slip")
    t = w0[600] * 1.0001
    nev = 150
    omega0, _ = undamped_modes(p, nev=nev, target=t * fu)
    ref = np.sort(w0[np.argsort(np.abs(w0 - t), kind="stable")[:nev]])
    np.testing.assert_allclose(omega0 / fu, ref, rtol=1e-10)


def test_undamped_target_on_an_undamped_frequency_is_named():
    import scipy.sparse as sp

    from granslepc.problem import QuadraticEigenproblem
    w = np.linspace(0.1, 3.0, 30)
    M = sp.identity(30, format="csr")
    p = QuadraticEigenproblem.from_matrices(M, 0 * M, sp.diags(w**2).tocsr())
    with pytest.raises(InputError, match="undamped frequency"):
        undamped_modes(p, nev=3, target=w[10])


def test_undamped_target_below_the_spectrum_is_one_solve(monkeypatch):
    """A target below every omega_0: the nearest are the lowest, known complete after one
    EPS (the omega-interval the converged pairs cover reaches down to 0). The search used
    to double its request up to all n modes, since it took 0 as an unknown lower end."""
    import scipy.sparse as sp

    from granslepc.modes import undamped as undamped_module
    from granslepc.problem import QuadraticEigenproblem
    n = 200
    w = np.linspace(5.0, 50.0, n)
    M = sp.identity(n, format="csr")
    p = QuadraticEigenproblem.from_matrices(M, 0 * M, sp.diags(w**2).tocsr())
    calls = []
    solve = undamped_module._solve_gep

    def counted(problem, manager, ask, *args):
        calls.append(ask)
        return solve(problem, manager, ask, *args)

    monkeypatch.setattr(undamped_module, "_solve_gep", counted)
    omega0, _ = undamped_modes(p, nev=3, target=0.5)
    np.testing.assert_allclose(omega0, w[:3], rtol=1e-10)
    assert calls == [3]
