"""Windows in Re omega: the PEP's modes equal the dense path's, and the count agrees."""

import numpy as np
from mode_cases import match, problem, undamped

from granslepc.modes import solve_modes


def test_window_n400_contact_damping_matches_dense():
    w0 = undamped(400, "slip")
    base = problem(400, "slip")
    p = problem(400, "slip", "contact", 0.3 * 2 / w0[-1] * base.model.time_unit)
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
    assert win.backward_error.max() <= 1e-12


def test_window_proportional_inertia_count():
    w0 = undamped(14, "stick")
    base = problem(14, "stick")
    xi_r = 0.99 * 2 / w0[-1]
    p = problem(14, "stick", "proportional", xi_r * base.model.time_unit)
    fu = p.frequency_unit
    dense = solve_modes(p, method="dense")
    a, b = 0.5 * (dense.omega.real[9] + dense.omega.real[10]), 0.5 * (
        dense.omega.real[39] + dense.omega.real[40])
    for method in ("pep", "dense"):
        win = solve_modes(p, window=(a, b), method=method,
                          solver_parameters={"window_nev": 8})
        assert win.count["method"] == "inertia" and win.count["count"] == 30
        assert len(win) == 30
        np.testing.assert_allclose(win.omega, dense.omega[10:40], rtol=1e-10)
    # the contour count, asked for explicitly, agrees
    win = solve_modes(p, window=(a, b), method="pep",
                      solver_parameters={"window_nev": 8, "window_count": "contour"})
    assert win.count == {"method": "contour", "count": 30, "found": 30,
                         "shifts": win.count["shifts"]}
    assert fu > 0
