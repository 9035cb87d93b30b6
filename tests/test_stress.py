"""Numerical stress tests of the mode solvers, each against an exact or independent answer.

Every test names, in its docstring, the failure it guards against. Exact
answers: proportional damping B = xi K (PHYSICS.md section 5), with the
undamped omega_n0 from scipy's dense ``eigh`` of (K, M) (independent of
granslepc's solvers), and chains of grains whose stiffness matrix is built here
from the Hertz law (independent of granslepc's assembly). Where no exact answer exists
(contact damping on a DEM packing), scipy's QZ of a scaled companion pencil of the same
matrices, each of its roots with its own backward error and condition number.

Tolerances. A computed mode omega with backward error eta and condition number
kappa has relative error at most ``kappa eta`` to first order
(``ModeSet.error_bound``). Tests require the error to be within a factor
``BOUND_FACTOR`` of that bound (the bound is first order: near a defective
eigenvalue the true error is of second order, measured up to 2.2 times the
first-order bound at exactly xi_c), plus the error of the reference itself:
``eigh`` gives omega_n0^2 to an absolute ``eps ||M^-1/2 K M^-1/2||``, i.e. omega_n0
to a relative ``eps (omega_max / omega_n0)^2`` (a factor 4 of slack).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment

import granslepc
from granslepc import Grains, Packing, effective_mass
from granslepc.model import Damping, LinearModel
from granslepc.modes import PEP_TYPES, solve_modes, solve_state_space, undamped_modes
from granslepc.problem import QuadraticEigenproblem

EPS = np.finfo(float).eps
BOUND_FACTOR = 10.0


# ----------------------------------------------------------------------------- helpers
def exact_roots(w0, xi):
    """All 2n roots of omega^2 + i xi w0^2 omega - w0^2 = 0 (B = xi K), both halves.

    Written without cancellation: the slow overdamped root is -i w0 / (a + s),
    a = xi w0 / 2, s = sqrt(a^2 - 1).
    """
    out = []
    for w in w0:
        a = xi * w / 2
        if a < 1:
            r = w * (np.sqrt((1 - a) * (1 + a)) - 1j * a)
            out += [r, -np.conj(r)]
        else:
            s = np.sqrt((a - 1) * (a + 1))
            out += [-1j * w * (a + s), -1j * w / (a + s)]
    return np.array(out)


def reference_error(w0, xi):
    """Relative error of exact_roots from the error of eigh's omega_n0 (see module docstring)."""
    rel = 4 * EPS * (w0.max() / w0) ** 2
    return np.repeat(rel, 2)


def match(computed, exact):
    """Pair computed and exact roots one to one (minimum total distance); (i, j) indices."""
    cost = np.abs(np.asarray(computed)[:, None] - np.asarray(exact)[None, :])
    return linear_sum_assignment(cost)


def assert_within_bounds(ms, exact, ref_err):
    """Every exact root is found once, within BOUND_FACTOR error bounds plus the reference's."""
    full = ms.full()
    assert len(full) == len(exact), (len(full), len(exact))
    i, j = match(full.omega, exact)
    err = np.abs(full.omega[i] - exact[j]) / np.abs(exact[j])
    allowed = BOUND_FACTOR * full.error_bound[i] + ref_err[j]
    worst = int(np.argmax(err / allowed))
    assert np.all(err <= allowed), (
        f"omega = {full.omega[i][worst]} vs exact {exact[j][worst]}: relative error "
        f"{err[worst]:.2e} > allowed {allowed[worst]:.2e} (bound {full.error_bound[i][worst]:.2e})")
    return err, full.condition[i], full.error_bound[i], j


def undamped(model):
    """omega_n0 (rad/s, ascending) of a model, by scipy's dense eigh of (K, M)."""
    M, _, K = model.to_scipy()
    return np.sqrt(sla.eigh(K.toarray(), M.toarray(), eigvals_only=True)) * model.frequency_unit


@pytest.fixture(scope="module")
def n14():
    return granslepc.data.packing("N14")


@pytest.fixture(scope="module")
def slip14(n14):
    model = LinearModel.from_packing(n14, friction="slip", damping=Damping("proportional", 0.0))
    return model, undamped(model)


# ----------------------------------------------------------------------------- units
@pytest.mark.parametrize("friction", ["slip", "stick"])
@pytest.mark.parametrize("damping", ["proportional", "contact"])
def test_si_and_reduced_units_give_the_same_modes(n14, friction, damping):
    """Guards against a wrong unit conversion at the boundary (frequency_unit, the time unit
    in B, L0 for rotations) and against solvers whose accuracy depends on the scaling of the
    coefficients: in SI with rotations as angles, M spans 1.7e-12 kg m^2 .. 4.2e-6 kg and K
    1e-1 .. 1e6 (N/m, N m/rad), ten orders of magnitude, against O(1) in reduced units.
    """
    model = LinearModel.from_packing(n14, friction=friction, damping=Damping(damping, 2e-7))
    M, B, K = model.to_scipy()
    # reduced dofs q = S q_SI with S = 1 on translations, L0 on rotations (dof L0 theta)
    bs = model.dofs_per_grain
    S = sp.diags(np.where(np.tile(np.arange(bs), model.n_grains) < 3, 1.0, model.length_unit))
    m0, k0, t0 = model.mass_unit, model.stiffness_unit, model.time_unit
    si = QuadraticEigenproblem.from_matrices(S @ M @ S * m0, S @ B @ S * (k0 * t0),
                                             S @ K @ S * k0)
    nM, _, nK = si.norms
    assert nK / nM > 1e10  # the raw SI problem really is badly scaled
    reduced = QuadraticEigenproblem.from_model(model)
    a = solve_modes(reduced, method="dense")
    b = solve_modes(si, method="dense")
    assert len(a) == len(b) == model.n_dof
    # both bounds are below 5e-11, so agreeing to 1e-10 is what they guarantee
    assert a.error_bound.max() < 5e-11 and b.error_bound.max() < 5e-11
    i, j = match(a.omega, b.omega)
    np.testing.assert_allclose(b.omega[j], a.omega[i], rtol=1e-10, atol=0)
    # the PEP path as well, 8 modes between two of the middle ones
    t = 0.5 * (a.omega[len(a) // 2] + a.omega[len(a) // 2 + 1])
    pa = solve_modes(reduced, nev=8, target=t, method="pep")
    pb = solve_modes(si, nev=8, target=t, method="pep")
    i, j = match(pa.omega, pb.omega)
    np.testing.assert_allclose(pb.omega[j], pa.omega[i], rtol=1e-10, atol=0)
    if damping == "proportional":  # B = xi K detected in SI, and the same omega_n0
        assert si.xi == pytest.approx(2e-7, rel=64 * EPS)
        i, j = match(a.omega, b.omega)
        np.testing.assert_allclose(b.omega_n0[j], a.omega_n0[i], rtol=1e-10, atol=0)


# ----------------------------------------------------------------------------- xi sweep
SWEEP = [1e-6, 1e-3, 0.1, 0.5, 0.9, 1.1, 2.0, 10.0, 30.0, 100.0, 300.0, 1e3]


@pytest.mark.parametrize("factor", SWEEP)
def test_xi_from_1e_6_to_1e3_xi_c(slip14, factor):
    """Guards against losing accuracy or roots as damping goes from negligible (omega
    nearly real) to overwhelming (every mode overdamped: a fast root -i xi w0^2 and a slow one
    near -i/xi per mode, 4 a^2 = (xi w0)^2 apart, up to 1e9 here): every one of the 2n roots
    found once, each within its reported error bound. xi_c = 2 / omega_min (lowest mode).
    """
    model, w0 = slip14
    xi = factor * 2 / w0.min()
    ms = solve_modes(model.with_xi(xi), method="dense")
    exact = exact_roots(w0, xi)
    assert_within_bounds(ms, exact, reference_error(w0, xi))
    assert not ms.flagged.any()


def test_heavy_contact_damping_every_root_to_its_backward_error(n14, slip14):
    """Guards against the slow roots of very heavy damping (tau = ||B~|| / sqrt(||K~||) of
    order 1e5 at 1e3 xi_c) missing their backward error by many orders: with one frequency
    scale their errors are of order eps tau^2 (28 pairs above 1e-12, the worst at 1e-8).
    The slow roots' second, scaled solve brings every pair to a few eps. Every root is
    returned: the half set holds one root per mirror pair and every root on the axis."""
    _, w0 = slip14
    model = LinearModel.from_packing(n14, friction="slip",
                                     damping=Damping("contact", 1e3 * 2 / w0.min()))
    ms = solve_modes(model, method="dense")
    assert ms.backward_error.max() <= 64 * EPS
    axis = np.abs(ms.omega.real) <= 1e-10 * np.abs(ms.omega)
    assert 2 * (len(ms) - axis.sum()) + axis.sum() == 2 * model.n_dof  # every root


@pytest.mark.parametrize("factor", [0.1, 0.9, 1.1, 10.0])
def test_xi_sweep_pep_near_a_target(slip14, factor):
    """Guards against the PEP path failing where the dense one works across the damping
    range: 6 modes near a target between two exact roots, each within its bound."""
    model, w0 = slip14
    xi = factor * 2 / w0.min()
    exact = exact_roots(w0, xi)
    half = np.sort_complex(exact[exact.real >= -1e-8 * np.abs(exact)])
    target = 0.5 * (half[len(half) // 2] + half[len(half) // 2 + 1])
    ms = solve_modes(model.with_xi(xi), nev=6, target=target, method="pep")
    assert len(ms) == 6
    i, j = match(ms.omega, exact)
    err = np.abs(ms.omega[i] - exact[j]) / np.abs(exact[j])
    assert np.all(err <= BOUND_FACTOR * ms.error_bound[i] + reference_error(w0, xi)[j])
    # they are the 6 nearest the target among the exact half set
    nearest = np.sort(np.abs(half - target))[:6]
    np.testing.assert_allclose(np.sort(np.abs(ms.omega - target)), nearest, rtol=1e-8)


@pytest.mark.parametrize("offset", [-1e-8, 0.0, 1e-8])
def test_xi_within_1e_8_of_xi_c(slip14, offset):
    """Guards against returning a coalescing pair as precise: at xi_c (1 + offset) the
    lowest mode's two roots meet at -i omega_0 (an exceptional point, defective, so no
    backward-stable method gets more than ~sqrt(eps) there). Results stay finite and
    bounded, every root is within its reported bound, and the two coalescing roots report
    it: a condition number 1e3 times that of every other root and an error bound that
    covers their error.
    """
    model, w0 = slip14
    xi = (1 + offset) * 2 / w0.min()
    ms = solve_modes(model.with_xi(xi), method="dense")
    assert np.all(np.isfinite(ms.omega))
    exact = exact_roots(w0, xi)
    assert np.abs(ms.omega).max() <= 1.01 * np.abs(exact).max()  # bounded
    err, kappa, bound, j = assert_within_bounds(ms, exact, reference_error(w0, xi))
    critical = np.abs(exact[j] + 1j * w0.min()) < 1e-3 * w0.min()  # the lowest mode's pair
    assert critical.sum() == 2
    assert kappa[critical].min() > 1e3 * kappa[~critical].max()
    assert bound[critical].min() > bound[~critical].max()  # reported as the least precise
    # the PEP path near the exceptional point: the pair, each within its bound
    target = -1j * w0.min() * (1 + 1e-3) + 1e-3 * w0.min()
    pep = solve_modes(model.with_xi(xi), nev=2, target=target, method="pep")
    i, jj = match(pep.omega, exact)
    perr = np.abs(pep.omega[i] - exact[jj]) / np.abs(exact[jj])
    assert np.all(perr <= BOUND_FACTOR * pep.error_bound[i] + reference_error(w0, xi)[jj])


# ----------------------------------------------------------------------------- chains
def chain_packing(radii, overlaps, width):
    """A vertical column of grains on a wall grain (radii[0]), overlaps[i] between i and i+1.

    Frictionless, no gravity: the overlaps are prescribed (not balanced), the z motion is
    a chain of masses and Hertz springs; the lateral motions are floppy (zero modes).
    """
    radii = np.asarray(radii, float)
    z = [radii[0]]
    for i, d in enumerate(overlaps):
        z.append(z[-1] + radii[i] + radii[i + 1] - d)
    pos = np.column_stack([np.full(len(z), width / 2), np.full(len(z), width / 2), z])
    fixed = np.zeros(len(z), bool)
    fixed[0] = True
    return Packing(positions=pos, radii=radii, fixed=fixed,
                   box=[width, width, z[-1] + 2 * radii.max()], gravity=[0.0, 0.0, 0.0])


def chain_frequencies(packing, grains=None):
    """omega_n0 of the z chain, from the Hertz law: k = 2 E* sqrt(R* delta) per contact."""
    grains = Grains() if grains is None else grains
    r, z = packing.radii, packing.positions[:, 2]
    delta = (r[:-1] + r[1:]) - np.diff(z)
    k = 2 * grains.effective_young * np.sqrt(r[:-1] * r[1:] / (r[:-1] + r[1:]) * delta)
    K = np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    m = grains.mass(r[1:])
    return np.sqrt(sla.eigh(K, np.diag(m), eigvals_only=True)), delta, k


def nonzero(ms, scale):
    return ms.select(np.abs(ms.omega) > 1e-6 * scale)


def test_polydisperse_chain_radius_ratio_1_to_10():
    """Guards against assembly or scaling errors with unequal grains: radii 1 mm and 0.1 mm
    alternate (masses 1000:1, R* of each contact 1/11 mm), so the reduced units (mean radius
    and mass) are far from every grain, and omega_n0 spans a factor 142. Each chain root
    (xi = 0.3 xi_c of the lowest mode: the upper modes are overdamped) is found once within
    its bound, by the dense path and by the PEP near the lowest mode.
    """
    Rb, Rs = 1e-3, 1e-4
    packing = chain_packing([Rb] + [Rs, Rb] * 3, [1e-3 * Rs] * 6, width=5e-3)
    w0, delta, _ = chain_frequencies(packing)
    xi = 0.3 * 2 / w0.min()
    model = LinearModel.from_packing(packing, friction="slip", rattlers="keep",
                                     regularization=0.0, damping=Damping("proportional", xi))
    np.testing.assert_allclose(np.sort(model.network.overlaps), np.sort(delta), rtol=1e-12)
    exact = exact_roots(w0, xi)
    ms = nonzero(solve_modes(model, method="dense"), w0.min())
    assert_within_bounds(ms, exact, reference_error(w0, xi))
    target = exact[np.argmin(np.abs(exact))] * (1 + 1e-3)
    pep = solve_modes(model, nev=1, target=target, method="pep")
    i, j = match(pep.omega, exact)
    err = np.abs(pep.omega[i] - exact[j]) / np.abs(exact[j])
    assert np.all(err <= BOUND_FACTOR * pep.error_bound[i] + reference_error(w0, xi)[j])


def test_nearly_disconnected_chain():
    """Guards against a weak link being cut (taken for no contact, a rattler or a zero
    mode) or its slow mode losing its digits: the upper three grains of a chain hang on one
    contact 4096 times softer than the others (overlap 2^-48 m against 2^-24 m, all
    positions exactly representable), so the lowest mode is 50 times below the next one and
    |omega|^2 ||M|| is 1e-5 of ||K||. Each root is found once within its bound; the slow
    one to 1e-11 relative.
    """
    R = 2.0 ** -10
    overlaps = [2.0 ** -24] * 6
    overlaps[3] = 2.0 ** -48
    packing = chain_packing([R] * 7, overlaps, width=2.0 ** -7)
    w0, delta, k = chain_frequencies(packing)
    assert np.array_equal(delta, overlaps) and k.min() / k.max() == 2.0 ** -12
    assert w0[1] / w0[0] > 40
    xi = 0.3 * 2 / w0.max()
    model = LinearModel.from_packing(packing, friction="slip", rattlers="keep",
                                     regularization=0.0, damping=Damping("proportional", xi))
    assert np.array_equal(np.sort(model.network.overlaps), np.sort(overlaps))
    exact = exact_roots(w0, xi)
    ms = nonzero(solve_modes(model, method="dense"), w0.min())
    err, _, _, j = assert_within_bounds(ms, exact, reference_error(w0, xi))
    slow = np.abs(np.abs(exact[j]) - w0[0]) < 1e-6 * w0[0]
    assert slow.sum() == 2 and err[slow].max() < 1e-11
    pep = solve_modes(model, nev=1, target=w0[0] * (1 + 1e-3), method="pep")
    assert abs(pep.omega[0] - exact[np.argmin(np.abs(exact - w0[0]))]) < 1e-11 * w0[0]


# ----------------------------------------------------------------------------- scaling
def badly_scaled(damping_norm, n=40, seed=7):
    """NLEVP-style: ||M|| ~ 1e-3, ||K|| ~ 1e9 (K a scaled second difference), B a random
    positive semi-definite matrix of 2-norm ``damping_norm``."""
    rng = np.random.default_rng(seed)
    M = np.diag(rng.uniform(0.5e-3, 1e-3, n))
    K = 0.25e9 * (np.diag(np.full(n, 2.0)) - np.diag(np.ones(n - 1), 1)
                  - np.diag(np.ones(n - 1), -1))
    Q = rng.standard_normal((n, n))
    B = Q @ Q.T
    return M, damping_norm * B / np.linalg.norm(B, 2), K


def independent_backward_errors(ms, M, B, K):
    """Tisseur's 2-norm backward error of each returned pair, computed here with numpy."""
    nM, nB, nK = (np.linalg.norm(A, 2) for A in (M, B, K))
    X = ms.gather_vectors()
    return np.array([np.linalg.norm((w * w * M + 1j * w * B - K) @ x)
                     / ((abs(w) ** 2 * nM + abs(w) * nB + nK) * np.linalg.norm(x))
                     for w, x in zip(ms.omega, X.T, strict=True)])


METHODS = ["dense", *[p if p != "jd" else pytest.param(p, marks=pytest.mark.xfail(
    strict=True, reason="SLEPc's PEP JD converges to 0 of 6 pairs on the badly scaled "
                        "problem (ConvergenceError), while it converges on the packings"))
    for p in PEP_TYPES if p != "stoar"], "statespace"]


@pytest.mark.parametrize("damping_norm", [1e-1, 1e3, 1e5])
@pytest.mark.parametrize("method", METHODS)
def test_badly_scaled_problem_to_machine_precision(method, damping_norm):
    """Guards against methods that are backward stable only for well-scaled coefficients
    (the companion linearization is not, unscaled: Higham, Li, Tisseur 2007): coefficient
    norms 1e-3 (M) and 1e9 (K), damping light (1e-1), moderate (1e3 = sqrt(||M|| ||K||))
    or heavy (1e5: overdamped modes). Asked for tol 1e-14, every pair has a backward error
    at most 64 eps, checked here independently of granslepc's own figure.
    """
    M, B, K = badly_scaled(damping_norm)
    prob = QuadraticEigenproblem.from_matrices(M, B, K)
    every = solve_modes(prob, method="dense", tol=1e-14)
    target = 0.5 * (every.omega[10] + every.omega[11])
    if method == "dense":
        ms = every
        assert len(ms.full()) == 2 * prob.n
    elif method == "statespace":
        ms = solve_state_space(prob, nev=6, target=target, tol=1e-14)
    else:
        ms = solve_modes(prob, nev=6, target=target, method="pep", tol=1e-14,
                         solver_parameters={"pep_type": method})
    eta = independent_backward_errors(ms, M, B, K)
    assert eta.max() <= 64 * EPS, eta.max()
    np.testing.assert_allclose(ms.backward_error, eta, rtol=1e-3, atol=EPS)
    if method != "dense":  # the same eigenvalues as the dense path, within both bounds
        i, j = match(ms.omega, every.full().omega)
        err = np.abs(ms.omega[i] - every.full().omega[j]) / np.abs(ms.omega[i])
        assert np.all(err <= BOUND_FACTOR * (ms.error_bound[i] + every.full().error_bound[j]))


# ----------------------------------------------------------------------------- polydisperse
# A 3-D packing made by granslepc's DEM with radii uniform in R (1 +- 0.88) (the
# distribution's ratio is 1:15.7; the 30 mobile grains drawn by seed 1 span 1:10.96).
# What a 1:10 ratio does to the numerics: masses span 1:1000 and rotational inertias
# 1:1e5 (m R^2), so M alone has a condition number ~1e3 (slip) and ~1e5 (stick) in reduced
# units whose mass is the mean grain's, far from both ends; contact stiffnesses spread with
# sqrt(R* delta) and the small grains, held by a few weak contacts, are near-rattlers
# whose soft motions give the lowest omega_n0 (slip: 3.9e3 rad/s against 1.1e6 for the
# fastest, a spread of 270). A solver or a scaling that is accurate only when every grain
# is alike loses digits in these modes, a rattler rule that miscounts contacts of small
# grains drops mass that moves with the cup, and a DEM wall made of large grains lets
# the small ones fall through (the protocol's floor, see generate_packing).
POLY_RATIO = 10.0


@pytest.fixture(scope="module")
def poly():
    from granslepc.dem import generate_packing

    packing = generate_packing(30, 1, polydispersity=0.88, mu=np.inf)
    return packing


def pep_errors(omega, X, M, B, K):
    """Tisseur's backward error and condition number of pairs (omega, x), with numpy 2-norms.

    eta = ||P(w) x|| / ((|w|^2 a_M + |w| a_B + a_K) ||x||) and, the left eigenvector being
    conj(x) (M, B, K real symmetric), kappa = (|w|^2 a_M + |w| a_B + a_K) ||x||^2 /
    (|w| |x^T P'(w) x|), P' = 2 w M + i B: |dw| / |w| <= kappa eta to first order.
    """
    aM, aB, aK = (np.linalg.norm(A, 2) for A in (M, B, K))
    X = np.asarray(X)
    w = np.asarray(omega)
    R = M @ X * w**2 + 1j * (B @ X) * w - K @ X
    scale = np.abs(w) ** 2 * aM + np.abs(w) * aB + aK
    xx = np.sum(np.abs(X) ** 2, axis=0)
    eta = np.linalg.norm(R, axis=0) / (scale * np.sqrt(xx))
    xpx = np.sum(X * (2 * (M @ X) * w + 1j * (B @ X)), axis=0)
    return eta, scale * xx / (np.abs(w) * np.abs(xpx))


def companion_reference(M, B, K):
    """All 2n roots of w^2 M + i w B - K = 0 by scipy's QZ on a scaled companion pencil.

    w = g mu, g = sqrt(||K|| / ||M||) (Fan, Lin, Van Dooren 2004): with v = [x; mu x],
    [[0, I], [K / a_K, -i g B / a_K]] v = mu [[I, 0], [0, M / a_M]] v. The eigenvector is
    the block of v with the larger norm (Higham, Li, Tisseur 2007). Returns omega (2n,),
    X (n, 2n), and each pair's eta and kappa (pep_errors), independent of granslepc.
    """
    n = M.shape[0]
    aM, aK = np.linalg.norm(M, 2), np.linalg.norm(K, 2)
    g = np.sqrt(aK / aM)
    eye, zero = np.eye(n), np.zeros((n, n))
    A = np.block([[zero, eye], [K / aK, -1j * g * B / aK]])
    E = np.block([[eye, zero], [zero, M / aM]])
    mu, V = sla.eig(A, E)
    top, bottom = V[:n], V[n:]
    X = np.where(np.linalg.norm(top, axis=0) >= np.linalg.norm(bottom, axis=0), top, bottom)
    omega = g * mu
    return (omega, X, *pep_errors(omega, X, M, B, K))


def within_bounds(omega, bound, ref_omega, ref_bound):
    """Pair one to one with the reference; relative error <= BOUND_FACTOR (both bounds)."""
    i, j = match(omega, ref_omega)
    assert len(i) == len(omega)
    err = np.abs(omega[i] - ref_omega[j]) / np.abs(ref_omega[j])
    allowed = BOUND_FACTOR * (bound[i] + ref_bound[j])
    worst = int(np.argmax(err / allowed))
    assert np.all(err <= allowed), (
        f"omega = {omega[i][worst]} vs reference {ref_omega[j][worst]}: relative error "
        f"{err[worst]:.2e} > allowed {allowed[worst]:.2e}")
    return j


def independent_rattlers(packing, network_pairs):
    """Mobile grains with fewer than 3 contacts, removed iteratively, from the pair list."""
    n = packing.n_grains
    active = ~packing.fixed
    while True:
        use = active[network_pairs].all(axis=1) | (
            packing.fixed[network_pairs].any(axis=1) & active[network_pairs].any(axis=1))
        z = np.bincount(network_pairs[use].ravel(), minlength=n)
        bad = active & (z < 3)
        if not bad.any():
            return np.flatnonzero(~packing.fixed & ~active)
        active &= ~bad


@pytest.mark.slow
def test_polydisperse_packing_is_a_real_3d_packing(poly):
    """Guards against a stress test on a packing that is not one: 3-D, laterally periodic,
    a fixed bottom wall, in static equilibrium, contacts everywhere, the ratio really 1:10,
    and no grain fallen through the wall (the floor beneath the rough wall holds them)."""
    from granslepc.dem import Simulation

    mobile = ~poly.fixed
    assert poly.n_mobile == 30 and list(poly.periodic) == [True, True, False]
    r = poly.radii[mobile]
    assert r.max() / r.min() >= POLY_RATIO
    assert poly.metadata["n_floor"] > 0 and poly.metadata["max_unbalanced_fresh"] < 1e-6
    wall_bottom = (poly.positions[poly.fixed, 2] - poly.radii[poly.fixed]).min()
    assert (poly.positions[mobile, 2] - r).min() >= wall_bottom
    z = Simulation(poly).coordination()[mobile]
    assert z.min() >= 3
    assert np.ptp(poly.positions[mobile], axis=0).min() > 2 * r.max()  # not a chain or layer


@pytest.mark.slow
@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_polydisperse_1_to_10_packing(poly, friction):
    """Guards against losing accuracy when grains differ by 1:10 (see the block comment
    above): complex modes (dense, and the PEP near a target) against scipy's QZ of a
    scaled companion pencil; omega_n0 against scipy's eigh(K, M); M~(0) against the mobile
    mass; backward errors at machine precision; rattlers as the contact rule says.

    Tolerances: each computed mode and each reference mode is within kappa eta of an exact
    root to first order (kappa, eta computed here with numpy from each one's own vector:
    pep_errors), so they agree within the sum of both bounds (times BOUND_FACTOR for the
    first-order neglect); eigh's omega_n0 is within 4 eps (omega_max/omega_n0)^2 relative
    (module docstring).
    """
    model0 = LinearModel.from_packing(poly, friction=friction,
                                      damping=Damping("proportional", 0.0))
    # rattlers: the network's rule, recounted here from its contact list
    keep = LinearModel.from_packing(poly, friction=friction, rattlers="keep")
    expected = independent_rattlers(poly, keep.network.pairs)
    np.testing.assert_array_equal(np.sort(model0.network.removed), expected)
    assert poly.metadata["n_rattlers"] == len(expected)  # the DEM's count agrees
    # the small grains are near-rattlers: cut one contact of the smallest grain with the
    # fewest, and the rule removes it (and whatever it held) exactly as recounted here
    net = keep.network
    z = net.coordination
    held = np.flatnonzero(net.mobile)
    weakest = held[np.lexsort((poly.radii[held], z[held]))[0]]
    assert z[weakest] == 3 and poly.radii[weakest] < 0.5 * poly.radii[held].max()
    cut = np.flatnonzero((net.pairs == weakest).any(axis=1))[0]
    reduced = net.select(np.arange(net.pairs.shape[0]) != cut)
    _, removed = reduced.remove_rattlers(friction)
    np.testing.assert_array_equal(removed, independent_rattlers(poly, reduced.pairs))
    assert weakest in removed
    mobile = model0.network.mobile
    assert np.array_equal(mobile, ~poly.fixed & ~np.isin(np.arange(poly.n_grains), expected))
    r = poly.radii[mobile]
    assert r.max() / r.min() >= POLY_RATIO  # the held grains still span 1:10
    w0 = undamped(model0)
    assert w0.min() > 0  # no zero mode: every held grain is held
    # xi at which the fastest 5% of the modes are overdamped (contact damping)
    xi = 2 / np.quantile(w0, 0.95)
    model = model0.with_damping(Damping("contact", xi))
    M, B, K = (A.toarray() for A in model.to_scipy())
    fu = model.frequency_unit

    # undamped frequencies: solve_modes' omega_n0 (proportional) and undamped_modes (GEP)
    prop = solve_modes(model0.with_xi(xi), method="dense")
    ref = reference_error(w0, xi)[::2]
    i, j = match(prop.full().omega_n0, w0)  # each omega_n0 twice in the full set: one is paired
    err = np.abs(prop.full().omega_n0[i] - w0[j]) / w0[j]
    assert np.all(err <= ref[j] + BOUND_FACTOR * prop.full().error_bound[i]), err.max()
    target = float(w0[len(w0) // 2])
    g0, X0 = undamped_modes(model, nev=4, target=target)
    # backward error and condition of each (lam = omega_0^2, x) of K x = lam M x, here:
    # |dlam| / lam <= kappa eta, and omega_0 = sqrt(lam) has half that relative error
    lam = (g0 / fu) ** 2
    aM, aK = np.linalg.norm(M, 2), np.linalg.norm(K, 2)
    res = np.linalg.norm(K @ X0 - M @ X0 * lam, axis=0)
    xx = np.sum(np.abs(X0) ** 2, axis=0)
    geta = res / ((aK + lam * aM) * np.sqrt(xx))
    gkappa = (aK + lam * aM) * xx / (lam * np.abs(np.sum(X0.conj() * (M @ X0), axis=0)))
    near = np.sort(w0[np.argsort(np.abs(w0 - target))[:4]])
    err = np.abs(g0 - near) / near
    assert np.all(err <= BOUND_FACTOR * gkappa * geta / 2 + ref[np.searchsorted(w0, near)]), err

    # complex modes, dense: every one of the 2n roots, against the companion reference
    ref_w, _, ref_eta, ref_kappa = companion_reference(M, B, K)
    ms = solve_modes(model, method="dense").full()
    assert len(ms) == 2 * model.n_dof and ms.zero_modes == 0 and not ms.flagged.any()
    eta, kappa = pep_errors(ms.omega_reduced, ms.gather_vectors(), M, B, K)
    assert eta.max() <= 64 * EPS, eta.max() / EPS  # granslepc's contract, checked here
    np.testing.assert_allclose(ms.backward_error, eta, rtol=1e-3, atol=EPS)
    np.testing.assert_allclose(ms.condition, kappa, rtol=1e-3)
    within_bounds(ms.omega_reduced, kappa * eta, ref_w, ref_kappa * ref_eta)
    # the reference is a real check: its own bounds are tight enough to catch a wrong digit
    assert (ref_kappa * ref_eta).max() < 1e-9

    # complex modes, PEP: 6 near a target between two middle damped modes
    half = np.sort_complex(ms.omega_reduced[ms.omega.real > 0])
    t = 0.5 * (half[len(half) // 2] + half[len(half) // 2 + 1])
    pep = solve_modes(model, nev=6, target=t * fu, method="pep")
    eta, kappa = pep_errors(pep.omega_reduced, pep.gather_vectors(), M, B, K)
    assert eta.max() <= 64 * EPS, eta.max() / EPS
    within_bounds(pep.omega_reduced, kappa * eta, ref_w, ref_kappa * ref_eta)
    nearest = np.sort(np.abs(ref_w - t))[:6]
    np.testing.assert_allclose(np.sort(np.abs(pep.omega_reduced - t)), nearest, rtol=1e-8)

    # static effective mass = the mass of the held grains, from their radii alone
    mobile_mass = float(poly.grains.mass(r).sum())
    meff = effective_mass(model, [0.0]).mass[0]
    assert abs(meff - mobile_mass) <= 1e-10 * mobile_mass, (meff, mobile_mass)
