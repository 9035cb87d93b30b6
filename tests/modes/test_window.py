"""Windows in Re omega: the PEP's modes equal the dense path's, and the count agrees."""

import numpy as np
import pytest

from granslepc.errors import AccuracyError, InputError
from granslepc.modes import accepted_error, counting, solve_modes
from granslepc.testing import match


@pytest.mark.slow
def test_window_n400_contact_damping_matches_dense(shipped):
    w0 = shipped.undamped(400, "slip")
    base = shipped.problem(400, "slip")
    p = shipped.problem(400, "slip", "contact", 0.3 * 2 / w0[-1] * base.model.time_unit)
    fu = p.frequency_unit
    dense = solve_modes(p, method="dense")
    a, b = 0.8 * fu, 1.1 * fu
    ref = dense.omega[(dense.omega.real >= a) & (dense.omega.real <= b)]
    assert len(ref) > 50
    win = solve_modes(p, window=(a, b), method="pep")
    assert len(win) == len(ref)  # none missing, none extra
    assert win.count["method"] == "contour" and win.count["count"] == len(ref)
    idx = match(win.omega, ref)
    # both sides have kappa eta <= 1e-10: agreement to 2e-10 relative
    assert np.max(np.abs(win.omega[idx] - ref) / np.abs(ref)) <= 2e-10
    assert win.backward_error.max() <= accepted_error(1e-10)


def test_window_proportional_inertia_count(shipped):
    w0 = shipped.undamped(14, "stick")
    base = shipped.problem(14, "stick")
    xi_r = 0.99 * 2 / w0[-1]
    p = shipped.problem(14, "stick", "proportional", xi_r * base.model.time_unit)
    fu = p.frequency_unit
    dense = solve_modes(p, method="dense")
    a, b = 0.5 * (dense.omega.real[9] + dense.omega.real[10]), 0.5 * (
        dense.omega.real[39] + dense.omega.real[40])
    for method in ("pep", "dense"):
        win = solve_modes(p, window=(a, b), method=method,
                          window_nev=8)
        assert win.count["method"] == "inertia" and win.count["count"] == 30
        assert len(win) == 30
        np.testing.assert_allclose(win.omega, dense.omega[10:40], rtol=1e-10)
    # the contour count, asked for explicitly, agrees
    win = solve_modes(p, window=(a, b), method="pep",
                      window_nev=8, window_count="contour")
    assert win.count == {"method": "contour", "count": 30, "found": 30,
                         "shifts": win.count["shifts"]}
    assert fu > 0


@pytest.mark.slow
def test_overdamped_certificate_exact_for_proportional_damping(shipped):
    """A certificate exists iff every mode is overdamped (xi w0 > 2 for the lowest w0).

    With B = xi K the lowest mode's two roots on the imaginary axis are
    lambda = w0 (zeta -+ sqrt(zeta^2 - 1)), zeta = xi w0 / 2; they bound the gap
    in which Q(mu) < 0, so mu must lie strictly between them.
    """
    for n, friction in ((14, "stick"), (400, "slip")):
        w0 = shipped.undamped(n, friction)
        lowest = w0[w0 > 1e-6 * w0[-1]][0]
        tu = shipped.problem(n, friction).model.time_unit
        over = shipped.problem(n, friction, "proportional", 1.5 * 2 / lowest * tu)
        M, B, K = over.to_scipy()
        mu = counting.overdamped_shift(M, B, K)
        assert mu is not None
        zeta = 1.5
        slow, fast = lowest * (zeta - np.sqrt(zeta**2 - 1)), lowest * (zeta + np.sqrt(zeta**2 - 1))
        assert slow < -mu < fast
        # one mode underdamped (the lowest, at 0.99 of its critical damping): no
        # certificate can exist, since Q(mu) < 0 forces every eigenvalue onto the axis
        under = shipped.problem(n, friction, "proportional", 0.99 * 2 / lowest * tu)
        assert counting.overdamped_shift(*under.to_scipy()) is None


@pytest.mark.slow
def test_depth_bound_holds_for_every_mode(shipped):
    # light damping (beta/2 binds) and heavy damping (sqrt(||K||/lambda_min(M)) binds,
    # 20x sharper; frictionless N = 400 at 0.08 ms keeps 115 modes off the axis)
    for p in (shipped.problem(14, "stick", "contact", 2e-6), shipped.problem(400, "slip",
                                                                             "contact", 8e-5)):
        dense = solve_modes(p, method="dense")
        w = dense.omega / p.frequency_unit
        assert np.sum(w.real > 0) >= 2
        for a in (0.0, 0.3 * w.real.max(), 0.9 * w.real.max()):
            sel = w.real >= max(a, 1e-12)
            assert np.all(-w.imag[sel] <= p.depth_bound(a) * (1 + 1e-12))
    assert p.depth_bound(0.0) < 0.05 * p.damping_bound


@pytest.mark.slow
def test_window_in_an_overdamped_problem_fails_fast_with_the_reason(shipped):
    # frictional N = 400 with contact damping 0.08 ms: every mode is overdamped
    # (the lowest stick omega_n0 is 3.5e4 rad/s); this window once ran for minutes
    p = shipped.problem(400, "stick", "contact", 8e-5)
    with pytest.raises(InputError, match="every mode is overdamped"):
        solve_modes(p, window=(6e3, 7e3), method="pep")


@pytest.mark.slow
def test_unresolved_count_one_more_round_or_dense(shipped, monkeypatch):
    calls = []
    real = counting.contour_count
    fail_until = [0]

    def unresolved(*args, **kwargs):
        calls.append(1)
        if len(calls) <= fail_until[0]:
            raise counting.Unresolved("forced")
        return real(*args, **kwargs)

    monkeypatch.setattr(counting, "contour_count", unresolved)
    w0 = shipped.undamped(14, "stick")
    p = shipped.problem(14, "stick", "contact", 0.3 * 2 / w0[-1] * shipped.problem(14,
                                                                                   "stick").model.time_unit)
    fu = p.frequency_unit
    window = (0.2 * w0[-1] * fu, 0.4 * w0[-1] * fu)
    params = {"window_nev": 8, "window_count": "contour"}  # keyword arguments
    # asked for the PEP: one more round with more pairs, then a clear error
    fail_until[0] = 10
    with pytest.raises(AccuracyError, match="could not be resolved.*method='dense'"):
        solve_modes(p, window=window, method="pep", **params)
    assert len(calls) == 2
    # ... and the second round is what it is for: a count that resolves there is accepted
    calls.clear()
    fail_until[0] = 1
    ms = solve_modes(p, window=window, method="pep", **params)
    assert len(calls) == 2 and ms.count["count"] == len(ms) > 0
    # method="auto" above DENSE_AUTO_MAX: solved densely at once, and the dense path's
    # count (every eigenvalue known) resolves
    calls.clear()
    w0 = shipped.undamped(400, "slip")
    p = shipped.problem(400, "slip", "contact", 0.3 * 2 / w0[-1] * shipped.problem(400,
                                                                                   "slip").model.time_unit)
    fu = p.frequency_unit
    ms = solve_modes(p, window=(0.2 * w0[-1] * fu, 0.25 * w0[-1] * fu))
    assert ms.method == "dense" and len(calls) == 2
    assert ms.count["count"] == len(ms) > 0


def test_full_set_keeps_axis_modes_single():
    from granslepc.modes.finalize import full_set
    w = full_set(np.array([-2j, 3 - 1j, 0.5 - 0.1j]))
    np.testing.assert_array_equal(w, [-2j, 3 - 1j, 0.5 - 0.1j, -3 - 1j, -0.5 - 0.1j])


@pytest.mark.slow
def test_window_beside_many_overdamped_modes(shipped):
    """Frictionless N = 400, contact damping 0.08 ms: 2285 of the 2400 eigenvalues lie
    on the imaginary axis, 1276 of them beside the window's left edge. The dense path's
    count (every eigenvalue known, each once) resolves; method='auto' gets there after
    the PEP's count could not."""
    p = shipped.problem(400, "slip", "contact", 8e-5)
    window = (6e3, 7e3)
    dense = solve_modes(p, window=window, method="dense")
    assert dense.count["count"] == len(dense) == 2
    auto = solve_modes(p, window=window)
    assert auto.method == "dense"  # the PEP's count ran out of points: dense fallback
    np.testing.assert_allclose(auto.omega, dense.omega, rtol=1e-10)
    assert auto.count["count"] == 2


@pytest.mark.parametrize("method", ["dense", "pep"])
def test_window_without_vectors_keeps_the_backward_errors(shipped, method):
    # vectors=False only drops the vectors from the result: every pair of a window is still
    # checked on its backward error (a NaN error would pass the eta > target check
    # silently). Only errors=False asks for eigenvalues alone.
    p = shipped.problem(14, "stick", "contact", 2e-7)  # xi in s
    fu = p.frequency_unit
    full = solve_modes(p, window=(0.3 * fu, 0.9 * fu), method=method)
    bare = solve_modes(p, window=(0.3 * fu, 0.9 * fu), method=method, vectors=False)
    assert bare.vectors is None and len(bare) == len(full) > 0
    assert np.all(np.isfinite(bare.backward_error))
    assert bare.backward_error.max() <= accepted_error(1e-10)
    assert np.all(np.isfinite(bare.condition))
    alone = solve_modes(p, window=(0.3 * fu, 0.9 * fu), method="dense", vectors=False,
                        errors=False)
    assert len(alone) == len(full) and np.all(np.isnan(alone.backward_error))
    assert "not computed" in str(alone.provenance)
