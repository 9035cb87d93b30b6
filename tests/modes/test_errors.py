"""Bad input and hard cases raise errors that name what to change."""

import numpy as np
import pytest
import scipy.sparse as sp

from granslepc.errors import AccuracyError, ConvergenceError, InputError
from granslepc.modes import accepted_error, solve_modes
from granslepc.problem import QuadraticEigenproblem


def chain_with_free_end(n=30):
    """A free-free chain: K has the rigid translation as null vector (two zero modes,
    omega = 0 twice, since B = 0.01 K annihilates it too)."""
    main = np.full(n, 2.0)
    main[[0, -1]] = 1.0
    K = sp.diags([main, -np.ones(n - 1), -np.ones(n - 1)], [0, 1, -1]).tocsr()
    return QuadraticEigenproblem.from_matrices(sp.eye(n), 0.01 * K, K)


def test_zero_modes_detected_and_target_at_zero():
    p = chain_with_free_end()
    ms = solve_modes(p, method="dense")
    # the double zero (a Jordan block, computed as two values ~sqrt(eps) apart) is one
    # floppy motion, listed once with omega = 0 and the rigid translation as its vector
    assert ms.zero_modes == 1 and len(ms) == p.n
    x = ms.gather_vectors()[:, ms.omega == 0][:, 0]
    np.testing.assert_allclose(np.abs(x), 1 / np.sqrt(p.n), rtol=1e-8)
    assert ms.backward_error.max() <= accepted_error(1e-10)
    with pytest.raises(InputError, match="target"):
        solve_modes(p, nev=3, target=0.0, method="pep")
    # a target away from zero works and finds the zero mode among the nearest
    near = solve_modes(p, nev=3, target=0.05, method="pep")
    assert near.zero_modes >= 1


def test_bad_requests(shipped):
    p = shipped.problem(14, "stick", "contact", 1e-7)
    fu = p.frequency_unit
    with pytest.raises(InputError, match="nev"):
        solve_modes(p, nev=p.n + 1, target=fu)
    with pytest.raises(InputError, match="target"):
        solve_modes(p, nev=3)
    with pytest.raises(InputError, match="either window"):
        solve_modes(p, nev=3, target=fu, window=(1, 2))
    with pytest.raises(InputError, match="0 < a < b"):
        solve_modes(p, window=(0.0, fu))
    with pytest.raises(InputError, match="method"):
        solve_modes(p, method="arpack")
    top = shipped.undamped(14, "stick")[-1] * fu
    with pytest.raises(InputError, match="holds no mode"):
        solve_modes(p, window=(2 * top, 3 * top), method="pep")
    with pytest.raises(InputError, match="holds no mode"):
        solve_modes(p, window=(2 * top, 3 * top), method="dense")


def test_non_convergence_names_the_option(shipped):
    w0 = shipped.undamped(400, "slip")
    p = shipped.problem(400, "slip", "contact", 1e-7)
    with pytest.raises(ConvergenceError, match="pep_max_it"):
        solve_modes(p, nev=200, target=w0[500] * p.frequency_unit, method="pep",
                    solver_parameters={"pep_max_it": 1, "pep_ncv": 210})


def test_inaccurate_pairs_raise_or_are_flagged(shipped, monkeypatch):
    """A pair whose backward error cannot be met raises, or is flagged on request."""
    from granslepc.modes import finalize as finalize_mod
    p = shipped.problem(14, "stick", "contact", 1e-7)
    monkeypatch.setattr(finalize_mod, "accepted_error", lambda tol: 1e-300)
    with pytest.raises(AccuracyError, match="backward error"):
        solve_modes(p, method="dense")
    ms = solve_modes(p, method="dense", on_inaccurate="flag")
    assert ms.flagged.all() and len(ms) == p.n


def test_a_nan_backward_error_is_a_miss_not_a_pass(shipped, monkeypatch):
    # A pair whose residual could not be formed (NaN eta) must not pass the eta <= target
    # check by the rules of NaN comparison.
    import granslepc.modes.finalize as finalize

    refine = finalize.refine_pairs

    def one_nan(*args, **kwargs):
        omega, X, eta, kappa = refine(*args, **kwargs)
        eta = eta.copy()
        eta[3] = np.nan
        return omega, X, eta, kappa

    monkeypatch.setattr(finalize, "refine_pairs", one_nan)
    p = shipped.problem(14, "slip", "contact", 2e-7)
    with pytest.raises(AccuracyError, match="1 eigenpair"):
        solve_modes(p, method="dense")
    flagged = solve_modes(p, method="dense", on_inaccurate="flag")
    assert flagged.flagged.sum() == 1 and np.isnan(flagged.backward_error[flagged.flagged][0])
