"""The proportional shortcut (B = xi K: the undamped problem and the closed-form roots),
the "auto" rule that picks it, and eigenvalues without vectors.

References: the exact roots of PHYSICS.md 5 (granslepc.testing.exact_proportional, not
the code under test) from omega_0 known in closed form (diagonal problems) or from
scipy's dense eigh of (K, M) (shipped packings). Tolerances (:func:`rel_bound`): the
relative error of omega_0^2 that each route guarantees (SLEPc's relative residual
criterion at accepted_error(tol) for the EPS of a Hermitian problem with M = I;
roundoff, n eps (w0_max / w0)^2 as granslepc.testing.reference_error, for eigh, once for
the solver and once for the reference), times the exact condition of the map omega_0 ->
omega (large only beside critical damping), plus 64 eps.
"""

import json

import numpy as np
import pytest
import scipy.sparse as sp

from granslepc.modes import accepted_error, solve_modes
from granslepc.modes import proportional as prop
from granslepc.problem import QuadraticEigenproblem
from granslepc.testing import EPS, exact_proportional, match, reference_error

# omega_0 of the diagonal problem (M = I, K = diag(W0^2)): distinct, plus one double pair
W0 = np.concatenate([np.linspace(0.2, 6.0, 140), [2.55, 2.55]])


def exact_half(w0, xi, w0_error=None):
    """The Re omega >= 0 roots of every w0 (one per underdamped, two per overdamped).

    With ``w0_error`` (the relative error of each w0, (k,)): also the bound of each
    root's relative error, ``|d log omega / d log w0| w0_error + 64 eps``; the
    derivative in closed form, with ``a = xi w0 / 2``: ``|s - a^2/s - 2ia|``
    (underdamped, ``s = sqrt(1 - a^2)``, ``|omega| = w0``) and
    ``|2a -+ (t + a^2/t)| / (a -+ t)`` (the slow and fast overdamped roots,
    ``t = sqrt(a^2 - 1)``).
    """
    w0 = np.asarray(w0, float)
    plus, minus = exact_proportional(w0, xi)
    a = xi * w0 / 2
    over = a > 1
    roots = np.concatenate([plus, minus[over]])
    if w0_error is None:
        return roots
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sqrt(np.abs(1 - a * a))
        d_under = np.abs(s - a * a / s - 2j * a)
        d_slow = np.abs(2 * a - s - a * a / s) / (a - s)
        d_fast = np.abs(2 * a + s + a * a / s) / (a + s)
    amp = np.concatenate([np.where(over, d_slow, d_under), d_fast[over]])
    err = np.concatenate([w0_error, w0_error[over]])
    return roots, amp * err + 64 * EPS


def rel_bound(w0, xi, w0_error):
    """Bounds of the relative errors of the roots of exact_half(w0, xi), same order."""
    return exact_half(w0, xi, np.broadcast_to(np.asarray(w0_error, float), np.shape(w0)))[1]


#: SLEPc's EPS at tol = 1e-10: relative residual accepted_error(tol) of omega_0^2 (M = I:
#: the eigenvalue error is at most the residual), i.e. at most half of it in omega_0
EPS_W0_ERROR = accepted_error(1e-10)


def assert_close(found, exact, bound):
    """|found - exact| <= bound |exact| per value (found already paired to exact)."""
    err = np.abs(np.asarray(found) - exact) / np.abs(exact)
    assert np.all(err <= bound), (err.max(), bound[np.argmax(err / bound)])


@pytest.fixture
def sparse(monkeypatch):
    """The sparse (EPS) route for every target and window, however small or large."""
    monkeypatch.setattr(prop, "PROPORTIONAL_DENSE_MAX", 0)
    monkeypatch.setattr(prop, "SPARSE_FRACTION", 1.0)


def diagonal_problem(xi, comm=None):
    K = sp.diags(W0**2).tocsr()
    return QuadraticEigenproblem.from_matrices(sp.eye(len(W0)), xi * K, K, comm=comm)


def pair_up(found, exact):
    """Index of a distinct found value for each exact one, nearest first (ties allowed)."""
    found, exact = np.asarray(found), np.asarray(exact)
    assert len(found) == len(exact)
    d = np.abs(exact[:, None] - found[None, :])
    out = np.full(len(exact), -1)
    for k in np.argsort(d, axis=None):
        e, f = divmod(int(k), len(found))
        if out[e] < 0 and f not in out:
            out[e] = f
    return out


def _branch_samples(xi, lo, hi, top):
    """Roots of omega_0 outside (lo, hi), branch by branch, sampled finely (continuous)."""
    wc = 2 / xi
    out = []
    for p, q in ((0.0, min(lo, wc)), (max(hi, 0.0), wc)):
        if p < q:
            out.append(exact_half(np.linspace(p, q, 20001), xi))
    for p, q in ((wc, lo), (max(hi, wc), top)):
        if p < q:
            # fine near the exceptional point, geometric far beyond (the slow roots tend
            # to -i/xi, the fast ones run off)
            w = np.unique(np.concatenate([np.linspace(p, min(q, 2 * p), 20001),
                                          np.geomspace(min(q, 2 * p), q, 20001)]))
            a = xi * w / 2
            s = np.sqrt((a - 1) * (a + 1))
            out += [-1j * w * (a + s), -1j * w / (a + s)]
    return out


@pytest.mark.parametrize("xi", [0.05, 0.4, 1.5])
def test_outside_distance_is_the_least_distance_to_every_outside_mode(xi):
    """Exact, not only a bound: between the sampled minimum and the least distance to a
    sample less the step to the next one (the branches are continuous curves, sampled
    finely; omega_0 up to 1e6 / xi, where the slow roots are within 1e-12 of -i/xi),
    up to roundoff."""
    rng = np.random.default_rng(7)
    wc = 2 / xi
    top = 1e6 / xi
    a_top = xi * top / 2
    tail = top / (a_top + np.sqrt((a_top - 1) * (a_top + 1))) - 1 / xi
    for _ in range(40):
        lo, hi = np.sort(rng.uniform(0, 3 * wc, 2))
        r = rng.uniform(0, 2.5 * wc)
        phi = rng.uniform(-np.pi / 2, np.pi / 2)
        for t in (r * np.exp(1j * phi), complex(0, -r), complex(r, 0),
                  exact_half([0.5 * (lo + hi)], xi)[0]):
            t = complex(abs(t.real), t.imag)
            got = prop.outside_distance(t, xi, lo, hi)
            branches = _branch_samples(xi, lo, hi, top=top)
            sampled = min(np.abs(b - t).min() for b in branches)
            lower = min((np.minimum(np.abs(b[1:] - t), np.abs(b[:-1] - t))
                         - np.abs(np.diff(b))).min() for b in branches)
            # roundoff of the closed forms: eps-sized relative to the numbers they cancel
            # (|t - c| - R, with |t - c| <= |t| + 1/xi); 64 eps of margin
            # and the samples stop at omega_0 = top, where the slow root is still `tail`
            # from its limit -i/xi
            slack = 64 * EPS * (abs(t) + 1 / xi) + tail
            assert lower - slack <= got <= sampled + slack


@pytest.mark.parametrize("xi", [0.0, 0.3, 0.9])
def test_sparse_route_gives_exactly_the_nearest_modes(sparse, xi):
    """Forced onto the EPS route: the nev modes nearest targets on the circle of damped
    modes, on the imaginary axis (slow and fast overdamped roots) and on the real axis are
    exactly the nearest exact roots, each within :func:`rel_bound` of the EPS route."""
    p = diagonal_problem(xi)
    exact, bound = exact_half(W0, xi), rel_bound(W0, xi, EPS_W0_ERROR)
    targets = [exact[40] + 0.01 - 0.02j, 3.0 + 0.0j, 0.75 - 0.2j]
    if xi > 0:
        targets += [-1.3j / xi, -3.0j / xi]
    for t in targets:
        ms = solve_modes(p, nev=12, target=t)
        assert ms.method == "proportional:eps"
        near = np.argsort(np.abs(exact - complex(abs(t.real), t.imag)))[:12]
        i = pair_up(ms.omega, exact[near])
        assert_close(ms.omega[i], exact[near], bound[near])
        assert ms.backward_error.max() <= accepted_error(1e-10)


def test_sparse_route_eigenvalues_alone(sparse):
    """errors=False on the EPS route: the same roots, nothing of the damped problem
    computed (NaN backward errors, said in the provenance)."""
    xi = 0.3
    p = diagonal_problem(xi)
    t = exact_half(W0, xi)[40] + 0.01 - 0.02j
    full = solve_modes(p, nev=12, target=t)
    alone = solve_modes(p, nev=12, target=t, vectors=False, errors=False)
    assert alone.method == full.method == "proportional:eps"
    assert alone.vectors is None and np.all(np.isnan(alone.backward_error))
    assert "not computed" in json.loads(alone.provenance)["backward_error"]
    # the same Krylov solve maps to the same roots, bit for bit
    assert np.array_equal(np.sort_complex(alone.omega), np.sort_complex(full.omega))


def test_sparse_route_windows_are_exact_and_counted(sparse):
    xi = 0.3
    p = diagonal_problem(xi)
    exact, bound = exact_half(W0, xi), rel_bound(W0, xi, EPS_W0_ERROR)
    for a, b in ((0.9, 1.7), (2.5, 3.4), (1.2, 4.0)):  # b >= 1/xi: one omega_0^2 interval
        ms = solve_modes(p, window=(a, b))
        inside = (exact.real >= a) & (exact.real <= b)
        assert ms.method == "proportional:eps"
        assert len(ms) == inside.sum() == ms.count["count"] and ms.count["method"] == "inertia"
        i = pair_up(ms.omega, exact[inside])
        assert_close(ms.omega[i], exact[inside], bound[inside])


def test_too_many_pairs_for_krylov_hand_over_to_eigh(monkeypatch):
    """A window holding most modes: the sparse route stops asking for more pairs beyond
    max(64, n/8) and the dense eigh answers instead, with the same exact modes."""
    monkeypatch.setattr(prop, "PROPORTIONAL_DENSE_MAX", 0)
    xi = 0.3
    # eigh's roundoff (the diagonal reference is exact)
    exact, bound = exact_half(W0, xi), rel_bound(W0, xi, reference_error(W0))
    ms = solve_modes(diagonal_problem(xi), window=(1.2, 4.0))
    inside = (exact.real >= 1.2) & (exact.real <= 4.0)
    assert inside.sum() > 64 and ms.method == "proportional:dense"
    i = pair_up(ms.omega, exact[inside])
    assert_close(ms.omega[i], exact[inside], bound[inside])


def test_auto_picks_the_shortcut_and_says_so(shipped):
    """N = 14 frictional, B = xi K with its upper quarter of modes overdamped: every mode
    against the exact roots and against the quadratic problem solved densely; the
    provenance names the rule."""
    w0 = shipped.undamped(14, "stick")
    k = 3 * len(w0) // 4  # the modes above it overdamped
    xi_r = 2 / (0.5 * (w0[k] + w0[k + 1]))
    p = shipped.problem(14, "stick", "proportional",
                        xi_r * shipped.problem(14, "stick").model.time_unit)
    ms = solve_modes(p)
    chosen = json.loads(ms.provenance)["chosen"]
    assert ms.method == "proportional:dense" and chosen["strategy"] == "proportional"
    assert "B = xi K" in chosen["rule"]
    over = xi_r * w0 / 2 > 1  # both roots on the imaginary axis
    assert over.any() and not over.all()
    # eigh's roundoff twice: the solver's and the reference's
    half, bound = exact_half(w0, xi_r), rel_bound(w0, xi_r, 2 * reference_error(w0))
    i = match(ms.omega_reduced, half)
    assert_close(ms.omega_reduced[i], half, bound)
    assert ms.backward_error.max() <= accepted_error(1e-10)
    # the quadratic problem solved densely, without the shortcut, meets its promise
    # (kappa eta <= tol) against the same exact roots
    qep = solve_modes(p, method="dense")
    j = match(qep.omega_reduced, half)
    assert_close(qep.omega_reduced[j], half, bound + 1e-10)
    contact = solve_modes(shipped.problem(14, "stick", "contact", 2e-7))
    assert json.loads(contact.provenance)["chosen"]["strategy"] == "dense"


@pytest.mark.parametrize("damping", ["contact", "proportional"])
def test_eigenvalues_alone_say_that_no_backward_error_was_computed(shipped, damping):
    p = shipped.problem(14, "stick", damping, 2e-7)
    full = solve_modes(p)
    alone = solve_modes(p, vectors=False, errors=False)
    assert alone.vectors is None and len(alone) == len(full)
    assert np.all(np.isnan(alone.backward_error)) and np.all(np.isnan(alone.condition))
    assert "not computed" in json.loads(alone.provenance)["backward_error"]
    i = match(alone.omega, full.omega)
    if damping == "proportional":  # both against the exact roots (eigh's roundoff twice)
        w0 = shipped.undamped(14, "stick")
        half = exact_half(w0, p.xi)
        bound = rel_bound(w0, p.xi, 2 * reference_error(w0))
        j = match(alone.omega_reduced, half)
        assert_close(alone.omega_reduced[j], half, bound)
    # the same eigenvalues as with vectors, both within what solve_modes promises at
    # tol = 1e-10 (kappa eta <= tol; the eigenvalue-only paths round differently)
    assert_close(alone.omega[i], full.omega, np.full(len(full), 2e-10))


@pytest.mark.slow
def test_shipped_n400_through_the_sparse_route(shipped):
    """N = 400 frictionless (n = 1200 > PROPORTIONAL_DENSE_MAX), 20 modes near a target
    between two modes, and a window, against the exact roots from eigh."""
    w0 = shipped.undamped(400, "slip")
    xi_r = 0.1 * 2 / w0[len(w0) // 2]
    p = shipped.problem(400, "slip", "proportional",
                        xi_r * shipped.problem(400, "slip").model.time_unit)
    exact = exact_half(w0, xi_r)
    # the EPS's error and the reference's (eigh) roundoff
    bound = rel_bound(w0, xi_r, EPS_W0_ERROR + reference_error(w0))
    fu = p.frequency_unit
    t = 0.5 * (exact[600] + exact[601])
    ms = solve_modes(p, nev=20, target=t * fu)
    assert ms.method == "proportional:eps"
    near = np.argsort(np.abs(exact - t))[:20]
    i = match(ms.omega_reduced, exact[near])
    assert_close(ms.omega_reduced[i], exact[near], bound[near])
    a, b = exact[300].real, exact[330].real
    win = solve_modes(p, window=(a * fu * 1.0001, b * fu * 0.9999))
    inside = exact[(exact.real >= a * 1.0001) & (exact.real <= b * 0.9999)]
    assert len(win) == len(inside) == win.count["count"]


@pytest.mark.mpi
def test_sparse_route_under_mpi(sparse, comm):
    """Distributed rows: every rank gets the same modes, the exact nearest ones."""
    xi = 0.3
    p = diagonal_problem(xi, comm=comm)
    exact, bound = exact_half(W0, xi), rel_bound(W0, xi, EPS_W0_ERROR)
    t = exact[70] + 0.005
    ms = solve_modes(p, nev=10, target=t)
    near = np.argsort(np.abs(exact - t))[:10]
    i = pair_up(ms.omega, exact[near])
    assert_close(ms.omega[i], exact[near], bound[near])
    every = comm.allgather(ms.omega)
    assert all(np.array_equal(every[0], w) for w in every)
    win = solve_modes(p, window=(1.0, 2.0))
    assert len(win) == np.sum((exact.real >= 1.0) & (exact.real <= 2.0))


def test_without_vectors_the_backward_errors_are_still_computed(shipped):
    """vectors=False drops the vectors, not the accuracy check: errors=True is the default."""
    p = shipped.problem(14, "stick", "contact", 2e-7)
    ms = solve_modes(p, method="dense", vectors=False)
    assert ms.vectors is None
    assert np.all(np.isfinite(ms.backward_error))
    assert ms.backward_error.max() <= accepted_error(ms.tol)
