"""Proportional damping B = xi K: every mode against the exact roots of PHYSICS.md 5."""

import numpy as np
import pytest

from granslepc.modes import accepted_error, solve_modes
from granslepc.testing import EPS, exact_proportional, match, reference_error

RTOL = 1e-10  # the requirement, relative


def _check(ms, w0, xi, fu, sel=None):
    """Compare ModeSet (full) with the exact roots for the modes with w0 in sel.

    Tolerance per mode: RTOL plus the error of the reference itself (reference_error)
    plus kappa * eta of the computed pair (first-order forward error bound).
    """
    plus, minus = exact_proportional(w0, xi)
    exact = np.concatenate([plus, minus])
    w0both = np.concatenate([w0, w0])
    full = ms.full()
    found = full.omega_reduced
    if sel is not None:
        keep = np.concatenate([sel, sel])
        exact, w0both = exact[keep], w0both[keep]
        idx = np.array([np.argmin(np.abs(found - e)) for e in exact])
        assert len(np.unique(idx)) == len(idx)
    else:
        idx = match(found, exact)
    err = np.abs(found[idx] - exact) / np.abs(exact)
    bound = RTOL + 2 * reference_error(w0both)[...] + 4 * full.error_bound[idx]
    assert np.all(err <= bound), (err.max(), exact[np.argmax(err / bound)])
    return err, full.backward_error[idx]


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_n14_dense_every_mode(shipped, friction):
    w0 = shipped.undamped(14, friction)
    for frac_mode in (-1, len(w0) // 2):  # all underdamped; about half overdamped
        xi_c = 2 / w0[frac_mode]
        xi_r = 0.99 * xi_c
        p = shipped.problem(14, friction, "proportional", xi_r * shipped.problem(14,
                                                                                 friction).model.time_unit)
        assert p.xi == pytest.approx(xi_r, rel=1e-14)
        ms = solve_modes(p, method="dense")
        # modes up to 0.99 xi_c of each mode, and the overdamped ones beyond 1.01 xi_c
        ratio = xi_r * w0 / 2
        sel = (ratio <= 0.99) | (ratio >= 1.01)
        err, eta = _check(ms, w0, xi_r, p.frequency_unit, sel)
        assert eta.max() <= accepted_error(1e-10)
        # circle identity |omega|^2 = -2 Im omega / xi for the underdamped modes
        w = ms.omega_reduced
        under = np.abs(w.real) > 1e-8 * np.abs(w)
        lhs = np.abs(w[under]) ** 2
        assert np.all(np.abs(lhs + 2 * w[under].imag / xi_r) <= 1e-10 * lhs)
        # omega_n0 reported from omega: equals the eigh frequencies
        got = np.sort(ms.omega_n0[under]) / p.frequency_unit
        ref = np.sort(w0[ratio < 1])
        np.testing.assert_allclose(got, ref, rtol=1e-10 + 2 * reference_error(ref).max())


def test_n14_pep_and_circle(shipped):
    friction = "stick"
    w0 = shipped.undamped(14, friction)
    xi_r = 0.99 * 2 / w0[-1]
    base = shipped.problem(14, friction)
    p = shipped.problem(14, friction, "proportional", xi_r * base.model.time_unit)
    target = np.median(w0) * p.frequency_unit
    ms = solve_modes(p, nev=20, target=target, method="pep")
    assert len(ms) == 20 and ms.method == "pep:toar"
    w = ms.omega_reduced
    # each found mode is one of the exact roots
    plus, _ = exact_proportional(w0, xi_r)
    for x, kap, eta in zip(w, ms.condition, ms.backward_error, strict=True):
        e = np.min(np.abs(plus - x)) / abs(x)
        assert e <= RTOL + 4 * kap * eta + 2 * reference_error(w0).max()
    lhs = np.abs(w) ** 2
    assert np.all(np.abs(lhs + 2 * w.imag / xi_r) <= 1e-10 * lhs)
    assert ms.backward_error.max() <= accepted_error(1e-10)


@pytest.mark.slow
def test_n400_frictionless_dense_every_mode(shipped):
    w0 = shipped.undamped(400, "slip")
    xi_r = 0.99 * 2 / w0[-1]
    p = shipped.problem(400, "slip", "proportional", xi_r * shipped.problem(400,
                                                                            "slip").model.time_unit)
    ms = solve_modes(p, method="dense")
    assert len(ms) == p.n
    err, eta = _check(ms, w0, xi_r, p.frequency_unit)
    assert eta.max() <= accepted_error(1e-10)
    w = ms.omega_reduced
    lhs = np.abs(w) ** 2
    assert np.all(np.abs(lhs + 2 * w.imag / xi_r) <= 1e-10 * lhs + 64 * EPS * lhs.max())


@pytest.mark.slow
def test_n400_frictional_pep_near_target(shipped):
    w0 = shipped.undamped(400, "stick")
    xi_r = 0.99 * 2 / w0[-1]
    p = shipped.problem(400, "stick", "proportional", xi_r * shipped.problem(400,
                                                                             "stick").model.time_unit)
    # a target on the curve of the modes (slightly off a root): from a real target the
    # heavily damped modes all sit at nearly the same distance and shift-invert stalls
    t0 = w0[len(w0) // 3]
    target = (t0 * np.sqrt(1 - (xi_r * t0 / 2) ** 2) - 0.5j * xi_r * t0**2) * (1 + 1e-3) \
        * p.frequency_unit
    ms = solve_modes(p, nev=50, target=target)
    assert len(ms) == 50
    plus, _ = exact_proportional(w0, xi_r)
    w = ms.omega_reduced
    # the 50 exact roots nearest the target are exactly the ones found
    t = target / p.frequency_unit
    nearest = plus[np.argsort(np.abs(plus - t))[:50]]
    idx = match(w, nearest)
    err = np.abs(w[idx] - nearest) / np.abs(nearest)
    assert np.all(err <= RTOL + 4 * ms.error_bound[idx] + 2 * reference_error(w0).max())
    lhs = np.abs(w) ** 2
    assert np.all(np.abs(lhs + 2 * w.imag / xi_r) <= 1e-10 * lhs)
    assert ms.backward_error.max() <= accepted_error(1e-10)


@pytest.mark.parametrize("xi", [0.0, 1e-20])
def test_undamped_limit(shipped, xi):
    """xi -> 0: omega = +- omega_n0 to 1e-12 (plus the reference's own error)."""
    w0 = shipped.undamped(14, "stick")
    p = shipped.problem(14, "stick", "contact", xi)
    ref = reference_error(w0)
    for ms in (solve_modes(p, method="dense"),
               # undamped: the roots are on the real axis, so aim between two
               solve_modes(p, nev=30, target=0.5 * (w0[10] + w0[11]) * p.frequency_unit,
                           method="pep")):
        w = ms.full().omega_reduced
        for x, kap, eta in zip(w, ms.full().condition, ms.full().backward_error, strict=True):
            k = np.argmin(np.abs(np.abs(x.real) - w0))
            assert abs(abs(x) - w0[k]) <= (1e-12 + ref[k] + 4 * kap * eta) * w0[k]
            assert abs(x.imag) <= (1e-12 + 4 * kap * eta) * w0[k] + xi * w0[k] ** 2
        if ms.method == "dense":
            np.testing.assert_allclose(np.sort(np.abs(ms.omega_reduced)), w0,
                                       rtol=1e-12 + ref.max())
