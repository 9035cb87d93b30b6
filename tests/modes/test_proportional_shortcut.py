"""The proportional shortcut (B = xi K: the undamped problem and the closed-form roots),
the "auto" rule that picks it, and eigenvalues without vectors.

References: the exact roots of PHYSICS.md 5 from omega_0 known in closed form (diagonal
problems) or from scipy's dense eigh of (K, M) (shipped packings, whose own error is
granslepc.testing.reference_error); the quadratic problem solved without the shortcut
(method="dense") for agreement.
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


def exact_half(w0, xi):
    """The Re omega >= 0 roots of every w0 (one per underdamped, two per overdamped)."""
    omega, _ = prop.proportional_roots(np.asarray(w0), xi)
    return omega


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
    finely; omega_0 up to 1e6 / xi, where the slow roots are within 1e-12 of -i/xi)."""
    rng = np.random.default_rng(7)
    wc = 2 / xi
    for _ in range(40):
        lo, hi = np.sort(rng.uniform(0, 3 * wc, 2))
        r = rng.uniform(0, 2.5 * wc)
        phi = rng.uniform(-np.pi / 2, np.pi / 2)
        for t in (r * np.exp(1j * phi), complex(0, -r), complex(r, 0),
                  exact_half([0.5 * (lo + hi)], xi)[0]):
            t = complex(abs(t.real), t.imag)
            got = prop.outside_distance(t, xi, lo, hi)
            branches = _branch_samples(xi, lo, hi, top=1e6 / xi)
            sampled = min(np.abs(b - t).min() for b in branches)
            lower = min((np.minimum(np.abs(b[1:] - t), np.abs(b[:-1] - t))
                         - np.abs(np.diff(b))).min() for b in branches)
            # roundoff of the closed forms (cancellation in |t - c| - R): 1e-10 relative
            assert lower - 1e-10 * abs(t) <= got <= sampled + 1e-10 * abs(t)


@pytest.mark.parametrize("xi", [0.0, 0.3, 0.9])
def test_sparse_route_gives_exactly_the_nearest_modes(sparse, xi):
    """Forced onto the EPS route: the nev modes nearest targets on the circle of damped
    modes, on the imaginary axis (slow and fast overdamped roots) and on the real axis are
    exactly the nearest exact roots. Frequencies to 1e-12 (SLEPc at accepted_error(1e-10)
    = 1e-12 and kappa ~ 1 away from critical damping)."""
    p = diagonal_problem(xi)
    exact = exact_half(W0, xi)
    targets = [exact[40] + 0.01 - 0.02j, 3.0 + 0.0j, 0.75 - 0.2j]
    if xi > 0:
        targets += [-1.3j / xi, -3.0j / xi]
    for t in targets:
        ms = solve_modes(p, nev=12, target=t)
        assert ms.method == "proportional:eps"
        ref = exact[np.argsort(np.abs(exact - complex(abs(t.real), t.imag)))[:12]]
        i = pair_up(ms.omega, ref)
        np.testing.assert_allclose(ms.omega[i], ref, rtol=1e-12, atol=1e-13)
        assert ms.backward_error.max() <= accepted_error(1e-10)


def test_sparse_route_windows_are_exact_and_counted(sparse):
    xi = 0.3
    p = diagonal_problem(xi)
    exact = exact_half(W0, xi)
    for a, b in ((0.9, 1.7), (2.5, 3.4), (1.2, 4.0)):  # b >= 1/xi: one omega_0^2 interval
        ms = solve_modes(p, window=(a, b))
        inside = exact[(exact.real >= a) & (exact.real <= b)]
        assert ms.method == "proportional:eps"
        assert len(ms) == len(inside) == ms.count["count"] and ms.count["method"] == "inertia"
        i = pair_up(ms.omega, inside)
        np.testing.assert_allclose(ms.omega[i], inside, rtol=1e-12)


def test_too_many_pairs_for_krylov_hand_over_to_eigh(monkeypatch):
    """A window holding most modes: the sparse route stops asking for more pairs beyond
    max(64, n/8) and the dense eigh answers instead, with the same exact modes."""
    monkeypatch.setattr(prop, "PROPORTIONAL_DENSE_MAX", 0)
    xi = 0.3
    exact = exact_half(W0, xi)
    ms = solve_modes(diagonal_problem(xi), window=(1.2, 4.0))
    inside = exact[(exact.real >= 1.2) & (exact.real <= 4.0)]
    assert len(inside) > 64 and ms.method == "proportional:dense"
    i = pair_up(ms.omega, inside)
    np.testing.assert_allclose(ms.omega[i], inside, rtol=1e-12)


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
    plus, minus = exact_proportional(w0, xi_r)
    over = xi_r * w0 / 2 >= 1  # both roots on the imaginary axis
    assert over.any() and not over.all()
    half = np.concatenate([plus, minus[over]])
    ref_err = np.concatenate([reference_error(w0), reference_error(w0)[over]])
    i = match(ms.omega_reduced, half)
    err = np.abs(ms.omega_reduced[i] - half) / np.abs(half)
    assert np.all(err <= 1e-12 + 2 * ref_err)
    assert ms.backward_error.max() <= accepted_error(1e-10)
    qep = solve_modes(p, method="dense")
    j, k = match(ms.omega, qep.omega), np.arange(len(qep))
    # both within their first-order bounds of the truth
    bound = ms.error_bound[j] + qep.error_bound[k] + 64 * EPS
    assert np.all(np.abs(ms.omega[j] - qep.omega[k]) <= 4 * bound * np.abs(qep.omega[k]))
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
    # the same eigenvalues, within the first-order bound of the pairs with vectors (the
    # eigenvalue-only paths round differently)
    i = match(alone.omega, full.omega)
    tol = 4 * full.error_bound + 64 * EPS
    assert np.all(np.abs(alone.omega[i] - full.omega) <= tol * np.abs(full.omega))


@pytest.mark.slow
def test_shipped_n400_through_the_sparse_route(shipped):
    """N = 400 frictionless (n = 1200 > PROPORTIONAL_DENSE_MAX), 20 modes near a target
    between two modes, and a window, against the exact roots from eigh."""
    w0 = shipped.undamped(400, "slip")
    xi_r = 0.1 * 2 / w0[len(w0) // 2]
    p = shipped.problem(400, "slip", "proportional",
                        xi_r * shipped.problem(400, "slip").model.time_unit)
    exact = exact_half(w0, xi_r)
    fu = p.frequency_unit
    t = 0.5 * (exact[600] + exact[601])
    ms = solve_modes(p, nev=20, target=t * fu)
    assert ms.method == "proportional:eps"
    ref = exact[np.argsort(np.abs(exact - t))[:20]]
    i = match(ms.omega_reduced, ref)
    src = np.argsort(np.abs(exact - t))[:20]
    ref_err = reference_error(w0)[src]
    np.testing.assert_array_less(np.abs(ms.omega_reduced[i] - ref) / np.abs(ref),
                                 1e-12 + 2 * ref_err)
    a, b = exact[300].real, exact[330].real
    win = solve_modes(p, window=(a * fu * 1.0001, b * fu * 0.9999))
    inside = exact[(exact.real >= a * 1.0001) & (exact.real <= b * 0.9999)]
    assert len(win) == len(inside) == win.count["count"]


@pytest.mark.mpi
def test_sparse_route_under_mpi(sparse, comm):
    """Distributed rows: every rank gets the same modes, the exact nearest ones."""
    xi = 0.3
    p = diagonal_problem(xi, comm=comm)
    exact = exact_half(W0, xi)
    t = exact[70] + 0.005
    ms = solve_modes(p, nev=10, target=t)
    ref = exact[np.argsort(np.abs(exact - t))[:10]]
    i = pair_up(ms.omega, ref)
    np.testing.assert_allclose(ms.omega[i], ref, rtol=1e-12)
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
