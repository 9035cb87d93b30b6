"""trace_modes: mode trajectories in xi and critical damping, against exact answers.

References (PHYSICS.md sections 5 and 9):
- proportional damping B = xi K: the roots -i xi w0^2 / 2 +- w0 sqrt(1 - (xi w0 / 2)^2),
  xi_c = 2 / w0, both overdamped roots past it;
- the commuting chain M = I, K = T, C = T^2: w^2 + i xi lam^2 w - lam = 0 per eigenvalue
  lam of T, xi_c = 2 / w0^3, w_c = -i w0;
- contact damping: an independent dense solve (scipy, the real companion pencil) at
  every grid point.
"""

import functools
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

import granslepc
import granslepc.data
from granslepc import InputError, QuadraticEigenproblem, Trajectories, trace_modes
from granslepc.continuation.trajectories import ARRAY_KEYS
from granslepc.model import Damping, LinearModel

EPS = np.finfo(float).eps
#: Every traced pair has backward error <= tol / 100 = 1e-12 (tol = 1e-10, the default);
#: its eigenvalue is then within kappa * 1e-12 of the exact one, kappa <= 1e2 along
#: these paths except near an exceptional point, where kappa ~ (xi_c / |xi - xi_c|)^(1/2)
#: (<= 1e3 on the grids below, whose points stay >= 1e-6 xi_c away from any xi_c).
PATH_RTOL = 1e-9


@functools.cache
def _model(n, friction, damping):
    pack = granslepc.data.packing(f"N{n}")
    return LinearModel.from_packing(pack, friction=friction, damping=Damping(damping, 0.0))


@functools.cache
def _undamped(n, friction):
    """omega_0 (rad/s) ascending and the eigenvectors, by scipy's dense eigh of (K, M)."""
    model = _model(n, friction, "contact")
    M, _, K = model.to_scipy()
    w2, X = sla.eigh(K.toarray(), M.toarray())
    return np.sqrt(w2) * model.frequency_unit, X


def _companion_eigvals(M, B, K):
    """All 2n eigenvalues omega of (omega^2 M + i omega B - K) by scipy (lambda = -i omega)."""
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -B]])
    E = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    return 1j * sla.eigvals(A, E)


def _dense_spectrum(model, xi):
    """All eigenvalues (rad/s) of a LinearModel at xi (s), by scipy, not granslepc's solvers."""
    M, B, K = (A.toarray() for A in model.with_xi(xi).to_scipy())
    return _companion_eigvals(M, B, K) * model.frequency_unit


def _proportional_roots(w0, xi):
    """(traced, partner) of PHYSICS.md 5 for w0 (rad/s, > 0) at xi (s): the Re > 0 root below
    2 / w0; past it the slow (traced) and the fast (partner) roots on the imaginary axis."""
    q = xi * w0 / 2
    under = -1j * xi * w0**2 / 2 + w0 * np.sqrt(np.clip(1 - q * q, 0, None))
    r = w0 * np.sqrt(np.clip(q * q - 1, 0, None))
    slow, fast = -1j * (xi * w0**2 / 2 - r), -1j * (xi * w0**2 / 2 + r)
    return np.where(q < 1, under, slow), np.where(q < 1, np.nan, fast)


# ------------------------------------------------------------------ proportional
def _check_proportional(tr, w0_ref):
    """tr against PHYSICS.md 5 with the reference omega_0 (independent eigh)."""
    w0 = np.abs(tr.omega_n0)
    np.testing.assert_allclose(w0, w0_ref, rtol=1e-11)
    xi = tr.xi[:, None]
    traced, partner = _proportional_roots(w0_ref[None, :], xi)
    mirror = tr.omega_n0 < 0
    # mirror columns hold -conj of the traced root below xi_c and the fast root past it
    traced = np.where(mirror[None, :], np.where(np.isnan(partner), -np.conj(traced), partner),
                      traced)
    partner = np.where(mirror[None, :], np.where(np.isnan(partner), np.nan,
                                                 _proportional_roots(w0_ref[None, :], xi)[0]),
                       partner)
    err = np.abs(tr.omega - traced) / w0_ref
    assert np.nanmax(err) <= PATH_RTOL, np.nanmax(err)
    assert not np.any(np.isnan(tr.omega))
    past = ~np.isnan(partner)
    np.testing.assert_array_equal(past, ~np.isnan(tr.partner))
    perr = np.abs(tr.partner[past] - partner[past]) / np.broadcast_to(w0_ref, past.shape)[past]
    assert perr.max() <= PATH_RTOL
    # past xi_c both branches are on the imaginary axis: one rising towards 0, one falling
    assert np.all(tr.omega[past].real == 0) and np.all(tr.partner[past].real == 0)
    # the critical damping: xi_c = 2 / w0 to 1e-6 (it is solved for, far better in fact)
    reached = np.isfinite(tr.xi_c)
    np.testing.assert_array_less(np.abs(tr.xi_c[reached] * w0_ref[reached] / 2 - 1), 1e-6)
    np.testing.assert_allclose(tr.omega_c[reached], -1j * w0_ref[reached], rtol=1e-6)
    assert np.all(tr.backward_error <= 1e-12)
    assert np.nanmax(tr.partner_backward_error) <= 1e-12
    # the proportional prediction alongside is exact here
    assert np.nanmax(tr.departure) <= PATH_RTOL
    assert np.nanmax(np.abs(tr.xi_c_departure)) <= 1e-6
    assert np.nanmax(np.abs(tr.circle_departure)) <= 1e-8
    return reached


def test_proportional_n14_all_modes():
    """Every mode of N = 14 frictionless (84 trajectories) through its xi_c, proportional."""
    model = _model(14, "slip", "proportional")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 1.1 * 2 / w0[0], 37)  # through every xi_c
    # method="dense": the continuation itself ("auto" takes the closed form, tested below)
    tr = trace_modes(model, xi, start="all", method="dense")
    assert tr.omega.shape == (37, 84) and tr.damping_model == "proportional"
    w0_cols = np.concatenate([w0, w0])
    reached = _check_proportional(tr, w0_cols)
    assert reached.all()


def test_proportional_closed_form_without_continuation():
    """method="auto" on a proportional family: every point in closed form from the
    undamped pair (no factorization, no step), the same checks against PHYSICS.md 5 with
    the independent eigh omega_0, and equal to the continuation."""
    model = _model(14, "slip", "proportional")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 1.1 * 2 / w0[0], 37)
    tr = trace_modes(model, xi, start="all")
    assert tr.method == "continuation:proportional" and tr.damping_model == "proportional"
    assert _check_proportional(tr, np.concatenate([w0, w0])).all()
    assert all(np.all(v == 0) for v in tr.work.values())
    # the continuation, checked against the same exact roots, agrees (both within
    # PATH_RTOL of them)
    cont = trace_modes(model, xi, start="all", method="dense")
    scale = np.abs(tr.omega_n0)[None, :]
    assert np.nanmax(np.abs(tr.omega - cont.omega) / scale) <= 2 * PATH_RTOL
    assert np.nanmax(np.abs(tr.partner - cont.partner) / scale) <= 2 * PATH_RTOL
    # a sparse start on the shipped N = 400 packing, and a problem declared B = xi K
    w4, _ = _undamped(400, "slip")
    start = [w4[300]]
    grid = np.linspace(1e-6, 1.5 * 2 / w4[300], 9)
    tr = trace_modes(_model(400, "slip", "proportional"), grid, start=start)
    assert tr.method == "continuation:proportional"
    assert _check_proportional(tr, w4[[300]]).all()


def test_proportional_n14_stick_and_n400_sparse():
    """Frictional N = 14 (dense path) and N = 400 frictionless (MUMPS) modes, proportional."""
    w0, _ = _undamped(14, "stick")
    xi = np.linspace(0.0, 5.1 / w0[20], 21)  # no point within 1e-6 of any xi_c
    tr = trace_modes(_model(14, "stick", "proportional"), xi, start=w0[[0, 20, 60]],
                     method="dense")
    assert tr.method == "continuation:dense"
    assert _check_proportional(tr, w0[[0, 20, 60]])[1:].all()

    w0, _ = _undamped(400, "slip")
    starts = [6.5e3, 15e3]
    idx = [int(np.argmin(np.abs(w0 - s))) for s in starts]
    xi = np.linspace(2e-5, 1.5 * 2 / w0[idx[0]], 16)  # a grid starting above 0
    tr = trace_modes(_model(400, "slip", "proportional"), xi, start=starts, method="mumps")
    assert tr.method == "continuation:mumps"
    assert _check_proportional(tr, w0[idx]).all()


# ------------------------------------------------------------- commuting chain
def _chain(n=8):
    T = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tocsr()
    return sp.identity(n, format="csr"), (T @ T).tocsr(), T


def _chain_trace(method, top, n_xi):
    """The chain traced from xi = 0 to ``top`` times its largest xi_c (n_xi geometric points
    from 0.2 of the smallest): (tr, xi, lam, w0, xi_c) with the exact lam = eig(T), w0 and
    xi_c = 2 / w0^3."""
    M, C, K = _chain()
    problem = QuadraticEigenproblem.from_matrices(M, C, K)
    lam = np.linalg.eigvalsh(K.toarray())
    w0 = np.sqrt(lam)
    xi_c = 2 / w0**3
    xi = np.concatenate([[0.0], np.geomspace(0.2 * xi_c.min(), top * xi_c.max(), n_xi)])
    return trace_modes(problem, xi, start=w0, method=method), xi, lam, w0, xi_c


@pytest.mark.parametrize("method", ["dense", "mumps"])
def test_commuting_chain_exact(method):
    """M = I, K = T, C = T^2: w^2 + i xi lam^2 w - lam = 0, xi_c = 2 / w0^3, w_c = -i w0."""
    tr, xi, lam, w0, xi_c = _chain_trace(method, 1.5, 40)
    assert tr.damping_model == "matrix"
    np.testing.assert_allclose(tr.xi_c, xi_c, rtol=1e-10)
    np.testing.assert_allclose(tr.omega_c, -1j * w0, rtol=1e-10)
    for j, lj in enumerate(lam):
        b = xi * lj * lj
        disc = np.sqrt((b * b - 4 * lj).astype(complex))
        roots = np.stack([(-1j * b + 1j * disc) / 2, (-1j * b - 1j * disc) / 2], axis=1)
        # below xi_c the root with Re > 0; past it the slow (|w| smaller) and the fast one
        under = xi < xi_c[j]
        r_under = np.where(roots[:, 0].real > 0, roots[:, 0], roots[:, 1])
        slow = np.where(np.abs(roots[:, 0]) < np.abs(roots[:, 1]), roots[:, 0], roots[:, 1])
        fast = np.where(np.abs(roots[:, 0]) < np.abs(roots[:, 1]), roots[:, 1], roots[:, 0])
        want = np.where(under, r_under, slow)
        assert np.max(np.abs(tr.omega[:, j] - want) / w0[j]) <= PATH_RTOL
        assert np.max(np.abs(tr.partner[~under, j] - fast[~under]) / w0[j]) <= PATH_RTOL
        assert np.all(np.isnan(tr.partner[under, j]))


def test_grid_point_on_the_exceptional_point():
    """A grid point on the computed xi_c gives the double eigenvalue for both branches
    (determined to sqrt(eps) only, 1.5e-8 relative, like any defective eigenvalue)."""
    M, C, K = _chain()
    problem = QuadraticEigenproblem.from_matrices(M, C, K)
    w0 = np.sqrt(np.linalg.eigvalsh(K.toarray()))
    first = trace_modes(problem, [0.0, 3 / w0[3] ** 3], start=[w0[3]])
    xi_c = first.xi_c[0]
    tr = trace_modes(problem, [0.0, 0.5 * xi_c, xi_c, 1.2 * xi_c], start=[w0[3]])
    assert tr.xi_c[0] == pytest.approx(xi_c, rel=16 * EPS)
    assert tr.omega[2, 0] == tr.partner[2, 0] == tr.omega_c[0]
    assert abs(tr.omega_c[0] + 1j * w0[3]) <= 1e-12 * w0[3]
    assert np.isnan(tr.partner[1, 0]) and np.isfinite(tr.partner[3, 0])


@pytest.mark.parametrize("method", ["dense", "mumps"])
@pytest.mark.parametrize("delta", [-1e-13, 1e-14, 1e-13, 1e-11])
def test_grid_point_a_few_ulps_from_the_exceptional_point(method, delta):
    """A grid point at xi_c (1 + delta), closer than the two roots there can be told
    apart (or nearly), changes nothing else: the point after it is the exact root, on
    both branches (before, a march started from the all but defective pair there and
    stalled: NaN and a warning). The pair at xi_c (1 + delta) itself is the root to
    the accuracy of a defective eigenvalue, sqrt(eps)."""
    M, C, K = _chain()
    problem = QuadraticEigenproblem.from_matrices(M, C, K)
    lam = np.linalg.eigvalsh(K.toarray())[3]
    w0 = np.sqrt(lam)
    xi_c = 2 / w0**3
    xi = np.array([0.0, 0.5 * xi_c, xi_c * (1 + delta), 1.2 * xi_c])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no branch may end
        tr = trace_modes(problem, xi, start=[w0], method=method)
    b = xi * lam * lam
    disc = np.sqrt((b * b - 4 * lam).astype(complex))
    r1, r2 = (-1j * b + 1j * disc) / 2, (-1j * b - 1j * disc) / 2
    slow = np.where(np.abs(r1) < np.abs(r2), r1, r2)
    fast = np.where(np.abs(r1) < np.abs(r2), r2, r1)
    assert abs(tr.omega[3, 0] - slow[3]) <= PATH_RTOL * w0
    assert abs(tr.partner[3, 0] - fast[3]) <= PATH_RTOL * w0
    near = slow[2] if delta > 0 else np.where(r1[2].real > 0, r1[2], r2[2])
    assert abs(tr.omega[2, 0] - near) <= 1e-7 * w0
    assert np.isnan(tr.partner[2, 0]) == (delta < 0)


@pytest.mark.parametrize("delta", [-1e-13, 1e-13, 1e-11])
def test_grid_point_a_few_ulps_from_xi_c_on_a_packing(delta):
    """The same on the N = 14 frictional packing (contact damping), the mode at
    9.31e4 rad/s, both paths: no branch ends, and the last grid point equals a trace
    whose grid keeps away from xi_c (there, before, the pair at xi_c (1 + delta) was not
    found: an error, or NaN from there on with a warning)."""
    model = _model(14, "stick", "contact")
    w00, xi_c = 93139.57180226564, 2.032907979675046e-05
    ref = trace_modes(model, [0.0, 1e-5, 2.5e-5], start=[w00], method="dense")
    assert ref.xi_c[0] == pytest.approx(xi_c, rel=1e-12)
    near = _dense_spectrum(model, xi_c * (1 + delta))  # every eigenvalue there, rad/s
    for method in ("dense", "mumps"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            tr = trace_modes(model, [0.0, 1e-5, xi_c * (1 + delta), 2.5e-5], start=[w00],
                             method=method)
        assert abs(tr.omega[3, 0] - ref.omega[2, 0]) <= PATH_RTOL * w00
        assert abs(tr.partner[3, 0] - ref.partner[2, 0]) <= PATH_RTOL * w00
        assert np.isnan(tr.partner[2, 0]) == (delta < 0)
        # the pair at xi_c (1 + delta): eigenvalues to the accuracy of a defective one
        for w in (tr.omega[2, 0], tr.partner[2, 0]) if delta > 0 else (tr.omega[2, 0],):
            assert np.min(np.abs(near - w)) <= 1e-7 * abs(w)
        # the entry counts were taken where the two branches are told apart (a count at
        # the pair a few ulps past xi_c, with an offset wider than their distance, would
        # give both the same count, and a needless retrace later)
        assert tr.work["retraces"][0] == 0


# -------------------------------------------------------------- contact damping
@functools.cache
def _contact_all():
    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 1.3 * 2 / w0[0], 60)
    return model, trace_modes(model, xi, start="all")


@pytest.mark.slow
def test_contact_n14_all_trajectories_are_eigenvalues_without_swaps():
    """All 84 trajectories of the paper's Fig. 3 (N = 14, contact damping): at every grid
    point each traced value is an eigenvalue of an independent dense solve, and the 84
    values are the whole spectrum, each once (a swapped branch would list one twice)."""
    model, tr = _contact_all()
    assert tr.omega.shape == (60, 84)
    assert np.all(np.isfinite(tr.xi_c))  # every mode critically damped within the grid
    assert not np.any(np.isnan(tr.omega))
    for i, xi in enumerate(tr.xi):
        dense = _dense_spectrum(model, xi)
        d = np.abs(tr.omega[i][:, None] - dense[None, :])
        nearest = np.argmin(d, axis=1)
        err = d[np.arange(84), nearest] / np.abs(dense[nearest])
        assert err.max() <= PATH_RTOL, (i, err.max())
        assert len(np.unique(nearest)) == 84, f"a branch was traced twice at xi = {xi:.3e}"
    assert tr.backward_error.max() <= 1e-12
    # each mode's partner is its own other branch: at xi_c both are omega_c
    j = int(np.argmin(np.abs(tr.xi - tr.xi_c[0])))
    assert abs(tr.omega[j, 0] - tr.omega_c[0]) <= 0.2 * abs(tr.omega_c[0])


@pytest.mark.slow
def test_coalescence_at_reported_xi_c():
    """Just below xi_c two eigenvalues (a mirror pair) lie off the axis near omega_c; just
    above, both are on it: the pair really coalesces at the reported xi_c."""
    model, tr = _contact_all()
    for j in (0, 20, 41):
        xi_c, wc = tr.xi_c[j], tr.omega_c[j]
        assert wc.real == 0 and wc.imag < 0
        for side in (-1, 1):
            w = _dense_spectrum(model, xi_c * (1 + side * 1e-6))
            near = w[np.argsort(np.abs(w - wc))[:3]]
            # the pair splits like sqrt(|xi - xi_c|): ~1e-3 |w_c| at 1e-6 xi_c
            assert np.all(np.abs(near[:2] - wc) <= 1e-2 * abs(wc))
            assert np.abs(near[2] - wc) > 3 * np.abs(near[1] - wc)
            if side < 0:
                assert np.all(np.abs(near[:2].real) > 1e-6 * abs(wc))
                assert abs(near[0] + np.conj(near[1])) <= 1e-9 * abs(wc)  # mirror images
            else:
                assert np.all(near[:2].real == 0)


# ----------------------------------------------------------------- near-crossing
def _rotated_diagonal(lam, c, seed=3):
    """M = I, K = Q diag(lam) Q^T, C = Q diag(c) Q^T, Q a random orthogonal matrix: decoupled
    modes with dense eigenvectors; mode j obeys w^2 + i xi c_j w - lam_j = 0."""
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((len(lam), len(lam))))
    K = Q @ np.diag(lam) @ Q.T
    C = Q @ np.diag(c) @ Q.T
    return QuadraticEigenproblem.from_matrices(np.eye(len(lam)), 0.5 * (C + C.T),
                                               0.5 * (K + K.T))


def _scalar_root(lam, c, xi, branch):
    """Root of w^2 + i xi c w - lam = 0: "under" (Re > 0), "slow" or "fast" on the axis."""
    b = xi * c
    disc = np.sqrt((4 * lam - b * b).astype(complex))
    if branch == "under":
        return (-1j * b + disc) / 2
    r = np.sqrt(np.clip(b * b - 4 * lam, 0, None))
    return -1j * (b - r) / 2 if branch == "slow" else -1j * (b + r) / 2


@pytest.mark.parametrize("method", ["auto", "mumps"])
def test_near_crossing_without_swap(method):
    """Decoupled modes in a rotated basis (dense eigenvectors), closer than the step:
    modes 0 and 1 stay within 1e-4 of each other over the whole path while each moves ~5e-2
    per grid step; the fast overdamped branches of modes 2 and 3 cross each other exactly
    between two grid points. Each trajectory stays on its own exact root."""
    lam = np.array([1.0, 1.0002, 0.25, 0.01, 6.0])
    c = np.array([1.0, 1.0001, 1.2, 1.0, 0.5])
    problem = _rotated_diagonal(lam, c)
    xi = np.linspace(0.0, 1.93, 39)  # no grid point within 1e-6 of an xi_c
    traced = [0, 1, 2, 3]
    tr = trace_modes(problem, xi, start=np.sqrt(lam[traced]), method=method)
    # the near pair is closer than the step: gap << motion per grid step
    w_a = _scalar_root(lam[0], c[0], xi, "under")
    w_b = _scalar_root(lam[1], c[1], xi, "under")
    assert np.max(np.abs(w_a - w_b)) < 0.01 * np.min(np.abs(np.diff(w_a)))
    # the two fast branches cross between grid points (their order changes)
    past = xi > 2 * np.sqrt(lam[2]) / c[2]
    s2 = -_scalar_root(lam[2], c[2], xi[past], "fast").imag
    s3 = -_scalar_root(lam[3], c[3], xi[past], "fast").imag
    assert s2[0] < s3[0] and s2[-1] > s3[-1]
    for col, j in enumerate(traced):
        xc = 2 * np.sqrt(lam[j]) / c[j]
        under = xi < xc
        want = np.where(under, _scalar_root(lam[j], c[j], xi, "under"),
                        _scalar_root(lam[j], c[j], xi, "slow"))
        err = np.abs(tr.omega[:, col] - want) / np.sqrt(lam[j])
        assert err.max() <= PATH_RTOL, (col, err.max())
        fast = _scalar_root(lam[j], c[j], xi[~under], "fast")
        assert np.all(np.abs(tr.partner[~under, col] - fast) <= PATH_RTOL * np.sqrt(lam[j]))
        if xc <= xi[-1]:
            np.testing.assert_allclose(tr.xi_c[col], xc, rtol=1e-10)
        else:
            assert np.isnan(tr.xi_c[col])


def _assert_same_trajectories(tr, ref, rtol):
    """tr equals ref: every traced and partner value to rtol of omega_n0, the same
    points past xi_c, and xi_c to 1e-10."""
    scale = np.abs(ref.omega_n0)[None, :]
    assert np.max(np.abs(tr.omega - ref.omega) / scale) <= rtol
    past = ~np.isnan(ref.partner)
    np.testing.assert_array_equal(past, ~np.isnan(tr.partner))
    assert np.max(np.abs(tr.partner - ref.partner)[past] /
                  np.broadcast_to(scale, past.shape)[past]) <= rtol
    np.testing.assert_allclose(tr.xi_c, ref.xi_c, rtol=1e-10)


@pytest.mark.parametrize("basis_max", [128, 16])
def test_sparse_path_equals_dense(monkeypatch, basis_max):
    """The sparse path (MUMPS, the subspace corrector on each mode's path basis) traces
    the same branches as the dense path (LAPACK, Newton alone), contact damping, N = 14,
    four modes through xi_c, and the corrector's pairs are most of them. With a path
    basis of 16 vectors it restarts all along the paths, and still agrees."""
    from granslepc.continuation.tracer import ModeTracer, _PathBasis

    restarts, taken = [], []
    restart, subspace = _PathBasis.restart, ModeTracer._subspace
    monkeypatch.setattr(_PathBasis, "restart",
                        lambda self, vectors: restarts.append(1) or restart(self, vectors))

    def counted(self, *args):
        done, best = subspace(self, *args)
        taken.append(done is not None)
        return done, best

    monkeypatch.setattr(ModeTracer, "_subspace", counted)
    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    starts = w0[[5, 20, 30, 41]]
    xi = np.linspace(0.0, 1.3 * 2 / starts[0], 40)
    dense = trace_modes(model, xi, start=starts, method="dense")
    sparse = trace_modes(model, xi, start=starts, method="mumps",
                         settings={"basis_max": basis_max})
    assert np.all(np.isfinite(dense.xi_c))
    _assert_same_trajectories(sparse, dense, PATH_RTOL)
    assert sparse.backward_error.max() <= 1e-12
    # the small basis restarted many times; the default one never filled up (n = 42)
    assert (len(restarts) > 20) if basis_max == 16 else not restarts
    assert sum(taken) > 0.5 * len(taken) > 0  # the corrector, not Newton, made most steps
    assert sum(taken) > 0.5 * sparse.work["steps"].sum()


def test_smaller_steps_on_request_trace_the_same_branches():
    """settings with smaller steps (the recipe of trace_modes' docstring) take more steps
    and give the same trajectories on N = 14 (contact damping, two modes through xi_c)."""
    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 1.3 * 2 / w0[10], 20)
    default = trace_modes(model, xi, start=w0[[10, 30]], method="mumps")
    strict = trace_modes(model, xi, start=w0[[10, 30]], method="mumps",
                         settings={"predictor_tol": 1e-5, "gap_fraction": 0.1,
                                   "neighbour_every": 1, "krylov": 6})
    assert np.all(strict.work["steps"] > 2 * default.work["steps"])
    _assert_same_trajectories(strict, default, PATH_RTOL)


# ------------------------------------------------------------------ the result
def test_trajectories_arrays_round_trip_and_plot():
    tr = trace_modes(_model(14, "slip", "proportional"), np.linspace(0, 3e-5, 7),
                     start=[1e5, 3e5])
    d = tr.to_arrays()
    assert set(d) == set(ARRAY_KEYS)
    assert all(isinstance(v, (np.ndarray, str, float)) for v in d.values())
    back = Trajectories.from_arrays(d)
    assert back == tr and back.work is None and tr.work is not None
    assert tr.omega.shape == (7, 2) and not tr.omega.flags.writeable
    with pytest.raises(AttributeError):
        tr.xi = None
    with pytest.raises(InputError):
        Trajectories.from_arrays({k: v for k, v in d.items() if k != "omega"})
    import matplotlib

    matplotlib.use("Agg")
    ax = tr.plot()
    assert "10^3" in ax.get_xlabel() and len(ax.lines) >= 2


# ------------------------------------------------------------------- bad input
def test_bad_input():
    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    good = np.linspace(0, 1e-5, 5)
    for bad in ([0, 2e-6, 1e-6], [0, 1e-6, 1e-6], [-1e-6, 1e-6], [0, np.nan], [0, np.inf],
                [], [[0, 1e-6]], "xi", ["0", "1e-6"], [False, True], [0, True], [0, [1e-6]],
                None):
        with pytest.raises(InputError, match="xi"):
            trace_modes(model, bad, start=[w0[3]])
    # so large that omega^2 M overflows at the fast roots (before: a PETSc error)
    for top in (1e100, 1e300, 1.7e308):
        with pytest.raises(InputError, match="floating-point range"):
            trace_modes(model, [0.0, top], start=[w0[3]])
    # numbers that are not floats are numbers
    from decimal import Decimal
    from fractions import Fraction
    for ok in (np.array([0.0, 1e-6], dtype=object), [Fraction(0), Decimal("1e-6")],
               np.array([0, 1e-6], np.float32)):
        assert trace_modes(model, ok, start=[w0[3]]).omega.shape == (2, 1)
    for bad, what in (([0.0], "> 0"), ([-w0[3]], "> 0"), ([np.nan], "finite"), ([], "empty"),
                      ("some", "'all'"), ([10 * w0[-1]], "far from every undamped mode"),
                      ([w0[3], w0[3] * (1 + 1e-3)], "same undamped mode"),
                      (None, "numbers"), ([str(w0[3])], "numbers")):
        with pytest.raises(InputError, match=what):
            trace_modes(model, good, start=bad)
    with pytest.raises(InputError, match="tol"):
        trace_modes(model, good, start=[w0[3]], tol=0)
    with pytest.raises(InputError, match="method"):
        trace_modes(model, good, start=[w0[3]], method="lapack")
    with pytest.raises(InputError, match="groups"):
        trace_modes(model, good, start=[w0[3]], groups=5)
    with pytest.raises(InputError, match="LinearModel"):
        trace_modes(model.to_scipy(), good, start=[w0[3]])
    for bad, what in (({"predictor": 1e-5}, "unknown continuation setting"),
                      ({"eta_target": 1e-12}, "set by tol"),
                      ({"krylov": 0}, "integer >= 1"), ({"krylov": 2.5}, "integer >= 1"),
                      ({"krylov": True}, "integer >= 1"), ({"mac_min": 1.5}, r"in \(0, 1\)"),
                      ({"gap_fraction": np.nan}, r"in \(0, 1\)"),
                      ({"basis_max": 8}, "basis_max = 8 is below"), ([1e-5], "dict"),
                      ({"axis_index": 1}, "True or False"),
                      ({"neighbour_fresh": "yes"}, "True or False")):
        with pytest.raises(InputError, match=what):
            trace_modes(model, good, start=[w0[3]], settings=bad)
    # no damping pattern
    M, _, K = _chain()
    undamped = QuadraticEigenproblem.from_matrices(M, None, K)
    with pytest.raises(InputError, match="no damping pattern"):
        trace_modes(undamped, good, start=[1.0])
    # a zero mode (a floppy motion: K has a null vector)
    Kz = sp.diags([0.0, 1.0, 2.0, 3.0]).tocsr()
    problem = QuadraticEigenproblem.from_matrices(sp.identity(4), sp.identity(4), Kz)
    with pytest.raises(InputError, match="zero mode"):
        trace_modes(problem, good, start=[1e-9])
    with pytest.raises(InputError, match="zero mode"):
        trace_modes(problem, good, start="all")


# -------------------------------------------------------------------------- MPI
def _mpi_case():
    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 1.5 * 2 / w0[30], 12)
    return model, xi, w0[[30, 41]]


@pytest.mark.mpi
def test_mpi_distributed_and_split_equal_serial(comm):
    """One distributed problem (MUMPS on every rank) and the modes split across one
    sub-communicator per rank both equal the serial computation (the dense path, which runs
    on rank 0 alone) to 1e-10, and every rank holds the same result."""
    model, xi, starts = _mpi_case()
    serial = trace_modes(model, xi, start=starts, method="dense")
    for method, groups in (("mumps", 1), ("mumps", comm.size), ("dense", comm.size)):
        tr = trace_modes(model, xi, start=starts, method=method, groups=groups)
        _assert_same_trajectories(tr, serial, 1e-10)
        assert np.all(tr.work["checks"] > 0)  # the overdamped branches' identity counts
        for other in comm.allgather(tr.to_arrays()):
            assert Trajectories.from_arrays(other) == Trajectories.from_arrays(tr.to_arrays())


@pytest.mark.mpi
def test_mpi_arguments_must_agree(comm):
    """A grid, start or settings that differ between ranks are refused on every rank
    (serially, where there is nothing to disagree with, the same call traces)."""
    model, xi, starts = _mpi_case()
    for mine in ({"xi": xi * (1 + 1e-3 * comm.rank), "start": starts},
                 {"xi": xi, "start": starts * (1 + 1e-3 * comm.rank)},
                 {"xi": xi, "start": starts, "settings": {"krylov": 3 + comm.rank}}):
        if comm.size == 1:
            assert trace_modes(model, mine["xi"][:3], start=mine["start"],
                               settings=mine.get("settings")).n_modes == 2
        else:
            with pytest.raises(InputError, match="differ"):
                trace_modes(model, mine["xi"], start=mine["start"],
                            settings=mine.get("settings"))


def _fail_walks_after(monkeypatch, which, xi_fail):
    """Make the continuation of one walker ('main' or 'partner') fail from xi_fail on."""
    from granslepc.continuation import tracer as tracer_module
    from granslepc.errors import ConvergenceError

    walk = tracer_module.ModeTracer._walk

    def failing(self, w, g):
        if w.slot == which and g >= xi_fail:
            raise ConvergenceError("no eigenpair found (made to fail by the test)")
        return walk(self, w, g)

    monkeypatch.setattr(tracer_module.ModeTracer, "_walk", failing)


@pytest.mark.parametrize("which", ["main", "partner"])
def test_a_branch_lost_past_xi_c_ends_with_nan_and_a_warning(monkeypatch, which):
    """Past xi_c a branch the continuation cannot follow (overdamped branches of different
    modes meeting again) ends there with NaN and a ContinuationWarning; xi_c, the points
    before, and the other branch are those of an undisturbed trace."""
    from granslepc.errors import ContinuationWarning

    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi_c0 = 2 / w0[0]
    xi = np.linspace(0.0, 3 * xi_c0, 13)
    ref = trace_modes(model, xi, start=[w0[0]], method="dense")
    assert np.isfinite(ref.xi_c[0]) and ref.xi_c[0] < xi[-3]
    fail_at = xi[-3]  # past xi_c (in reduced units inside the tracer)
    _fail_walks_after(monkeypatch, which, fail_at / model.time_unit)
    with pytest.warns(ContinuationWarning, match="ends before xi"):
        tr = trace_modes(model, xi, start=[w0[0]], method="dense")
    assert tr.xi_c[0] == ref.xi_c[0]
    lost, kept = (tr.omega, tr.partner) if which == "main" else (tr.partner, tr.omega)
    lost_ref, kept_ref = (ref.omega, ref.partner) if which == "main" \
        else (ref.partner, ref.omega)
    assert np.isfinite(lost_ref[-3:]).all() and np.isnan(lost[-3:]).all()
    # the intervals since the branch's last identity check were traced again (smaller
    # steps) before it was given up: the same eigenvalues, to the accuracy of the path
    assert tr.work["retraces"][0] >= 1
    np.testing.assert_allclose(lost[:-3], lost_ref[:-3], rtol=PATH_RTOL)
    np.testing.assert_array_equal(kept, kept_ref)


def test_a_branch_lost_before_xi_c_is_an_error(monkeypatch):
    """Before xi_c the mode itself would be lost (and its xi_c with it): that raises."""
    from granslepc.errors import ConvergenceError

    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 3 * 2 / w0[0], 13)
    _fail_walks_after(monkeypatch, "main", xi[2] / model.time_unit)
    with pytest.raises(ConvergenceError, match="made to fail"):
        trace_modes(model, xi, start=[w0[0]], method="dense")


def test_a_branch_lost_in_the_step_that_passes_xi_c_keeps_xi_c(monkeypatch):
    """The step that passes xi_c may meet a second exceptional point before the grid
    point: the branch ends there, but xi_c (already located) and the partner are kept."""
    from granslepc.continuation import tracer as tracer_module
    from granslepc.errors import ContinuationWarning, ConvergenceError

    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 3 * 2 / w0[0], 13)
    ref = trace_modes(model, xi, start=[w0[0]], method="dense")
    walk = tracer_module.ModeTracer._walk

    def failing(self, w, g):
        pair, ep = walk(self, w, g)
        if w.slot == "main" and ep is not None:
            raise ConvergenceError("a second exceptional point (made to fail by the test)")
        return pair, ep

    monkeypatch.setattr(tracer_module.ModeTracer, "_walk", failing)
    with pytest.warns(ContinuationWarning, match="traced branch past xi_c ends"):
        tr = trace_modes(model, xi, start=[w0[0]], method="dense")
    i = int(np.argmax(xi >= ref.xi_c[0]))  # the grid point whose step passed xi_c
    assert tr.xi_c[0] == ref.xi_c[0] and tr.omega_c[0] == ref.omega_c[0]
    np.testing.assert_array_equal(tr.omega[:i], ref.omega[:i])
    assert np.isfinite(ref.omega[i:]).all() and np.isnan(tr.omega[i:]).all()
    np.testing.assert_array_equal(tr.partner, ref.partner)


# ------------------------------------------------------- identity on the axis
def test_decoupled_branches_cross_on_the_axis():
    """Two decoupled oscillators (M = I, C = diag(1, 10), K = diag(1, 100)): past both
    xi_c = 2 the fast branch of the first and the slow branch of the second cross exactly
    on the imaginary axis. The identity check sees the count change, traces the interval
    again, finds the same pair, and keeps the crossing: every point is the exact root."""
    M = sp.identity(2, format="csr")
    C, K = sp.diags([1.0, 10.0]).tocsr(), sp.diags([1.0, 100.0]).tocsr()
    problem = QuadraticEigenproblem.from_matrices(M, C, K)
    xi = np.linspace(0.0, 6.0, 61)
    for method in ("dense", "mumps"):
        tr = trace_modes(problem, xi, start=[1.0, 10.0], method=method)
        np.testing.assert_allclose(tr.xi_c, [2.0, 2.0], rtol=1e-10)
        for j, (k, c) in enumerate(((1.0, 1.0), (100.0, 10.0))):
            b = xi * c
            r = np.sqrt((b * b - 4 * k).astype(complex))
            slow, fast = -0.5j * (b - r), -0.5j * (b + r)
            over = xi > 2.0
            assert np.max(np.abs(tr.omega[over, j] / slow[over] - 1)) <= PATH_RTOL
            assert np.max(np.abs(tr.partner[over, j] / fast[over] - 1)) <= PATH_RTOL
        # the crossing is in the grid, and each branch through it was traced again once
        s_fast, s_slow = -tr.partner[:, 0].imag, -tr.omega[:, 1].imag
        assert np.any(np.diff(np.sign(s_fast - s_slow)[over]) != 0)
        assert list(tr.work["retraces"]) == [1, 1]


def _other_axis_pair(tracer, mats, pair, side):
    """The eigenpair of ``mats`` = (M, C, K) (the tracer's family, dense) on the imaginary
    axis nearest ``pair`` but for it, above (side +1) or below (-1) it in s = -Im w, by
    scipy's dense companion solve; as the tracer's pair (local rows)."""
    M, C, K = mats
    n, xi = M.shape[0], pair.xi
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -xi * C]])
    E = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    lam, V = sla.eig(A, E)
    w = 1j * lam
    s, s0 = -w.imag, -pair.omega.imag
    ok = (np.abs(w.real) <= 1e-9 * np.abs(w)) & (side * (s - s0) > 1e-6 * s0)
    j = np.flatnonzero(ok)[np.argmin(np.abs(s[ok] - s0))]
    x = tracer.fam.local(V[:n, j].real.astype(complex))
    return tracer._evaluate(xi, x, 1j * w[j].imag, axis=True)


def _inject_jumps(monkeypatch, model, xi_at, sides, stall_at=None):
    """Put the traced branch (slot 'main') onto another axis branch at xi_at: on the first
    pass onto the one on ``sides[0]``, on a strict retrace onto ``sides[1]`` (None: not).
    ``stall_at``: the first pass also fails there (ConvergenceError)."""
    from granslepc.continuation import tracer as tracer_module
    from granslepc.errors import ConvergenceError

    mats = tuple(A.toarray() for A in model.with_xi(model.time_unit).to_scipy())
    walk = tracer_module.ModeTracer._walk
    made = []

    def jumping(self, w, g):
        strict = self.cfg.neighbour_every == 1
        if w.slot == "main" and not strict and g == stall_at:
            raise ConvergenceError("made to fail by the test")
        pair, ep = walk(self, w, g)
        side = sides[1] if strict else sides[0]
        if w.slot == "main" and w.kind == "axis" and g == xi_at and side is not None \
                and len(made) < 1 + strict:
            w.pt, w.prev = _other_axis_pair(self, mats, pair, side), None
            made.append(w.pt.omega)
            return w.pt, ep
        return pair, ep

    monkeypatch.setattr(tracer_module.ModeTracer, "_walk", jumping)
    return made


@pytest.mark.parametrize(("method", "case"), [("dense", "jump"), ("mumps", "jump"),
                                              ("dense", "stall"), ("dense", "unresolved")])
def test_a_jump_on_the_axis_is_caught_and_traced_again(monkeypatch, method, case):
    """A slow branch put onto the neighbouring axis eigenvalue (what a long step through a
    crowd of overdamped branches does) is caught by the inertia count, and the intervals
    since the last check are traced again: the trajectory is the undisturbed one. Also
    when the branch is lost (a stall) on the wrong branch before the next check, and when
    the counts after the jump cannot be resolved until the last grid point (an unresolved
    count is not a pass: the last one catches the jump)."""
    from granslepc.continuation import tracer as tracer_module

    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 3 * 2 / w0[0], 25)
    ref = trace_modes(model, xi, start=[w0[0]], method=method)
    at = 17
    assert ref.xi_c[0] < xi[at - 3] and ref.work["retraces"][0] == 0
    stall_at = xi[at + 1] / model.time_unit if case == "stall" else None
    made = _inject_jumps(monkeypatch, model, xi[at] / model.time_unit, (+1, None), stall_at)
    if case == "unresolved":
        index = tracer_module.ModeTracer._index
        blind = xi[at:-1] / model.time_unit  # from the jump to before the last grid point
        unresolved = []

        def blinded(self, pt, gap=np.inf):
            first_pass = self.cfg.neighbour_every != 1
            if first_pass and np.any(np.abs(blind - pt.xi) <= 1e-12 * blind):
                unresolved.append(pt.xi)
                return None
            return index(self, pt, gap)

        monkeypatch.setattr(tracer_module.ModeTracer, "_index", blinded)
    tr = trace_modes(model, xi, start=[w0[0]], method=method)
    if case == "unresolved":
        assert unresolved  # a scheduled check after the jump was unresolved
    assert len(made) == 1 and abs(made[0] * model.frequency_unit - ref.omega[at, 0]) > \
        1e-6 * abs(ref.omega[at, 0])  # it was put on another eigenvalue
    assert tr.work["retraces"][0] == 1
    _assert_same_trajectories(tr, ref, PATH_RTOL)


def test_an_avoided_crossing_in_a_crowd_is_not_stepped_across():
    """N = 14 frictional, contact damping: past xi_c the slow branch of the mode at
    4.63e5 rad/s falls through a crowd of other slow branches, with avoided crossings
    down to 1e-4 relative. Every traced axis value must keep the inertia of Q(s, xi)
    just below it that the branch had where it entered the axis (zeros of one kind
    repel: the count is constant along a branch), counted here by numpy's eigvalsh, and
    the sparse path must give the dense path's values. On the sparse path the default
    first pass steps across one crossing (its neighbour estimate, made about a
    factorization several steps old, misses the near neighbour); the count catches
    that, and the retrace, whose estimates are made about the pair itself
    (``neighbour_fresh``), stays on the branch. With ``neighbour_fresh`` from the start
    the branch is kept without the count."""
    model = _model(14, "stick", "contact")
    M, C, K = (A.toarray() for A in model.with_xi(model.time_unit).to_scipy())
    fu, tu = model.frequency_unit, model.time_unit

    def negatives(s, xi):  # s, xi in SI; Q in the model's units
        return int(np.count_nonzero(np.linalg.eigvalsh(
            -(s / fu) ** 2 * M + (s / fu) * (xi / tu) * C - K) < 0))

    xi = np.linspace(0.0, 1.31 * 2.0329079796752954e-05, 40)[:8]
    dense = trace_modes(model, xi, start=[463498.45778652], method="dense")
    sparse = trace_modes(model, xi, start=[463498.45778652], method="mumps")
    fresh = trace_modes(model, xi, start=[463498.45778652], method="mumps",
                        settings={"neighbour_fresh": True, "axis_index": False})
    xc, sc = dense.xi_c[0], -dense.omega_c[0].imag
    assert xc < xi[-1]
    # the count where the branch enters the axis: just below the slow one of the two
    # roots near s_c at xi_c (1 + 1e-4) (2 % apart there), by scipy's companion solve
    n, b = M.shape[0], xc * (1 + 1e-4) / tu
    lam = sla.eigvals(np.block([[np.zeros((n, n)), np.eye(n)], [-K, -b * C]]),
                      np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]]))
    s_axis = -(1j * lam[np.abs(lam.imag) <= 1e-9 * np.abs(lam)]).imag * fu
    pair = np.sort(s_axis[np.argsort(np.abs(s_axis - sc))[:2]])
    assert pair[1] - pair[0] > 0.01 * sc and pair[0] < sc < pair[1]
    entry = negatives(pair[0] * (1 - 1e-9), xc * (1 + 1e-4))
    # the case this test is for: the default first pass steps across and is retraced (if it
    # no longer does, the retrace's estimates need another case to be exercised)
    assert sparse.work["retraces"][0] >= 1 and fresh.work["retraces"][0] == 0
    for tr in (dense, sparse, fresh):
        for i in np.flatnonzero(xi > xc):
            s = -tr.omega[i, 0].imag
            assert tr.omega[i, 0].real == 0 and negatives(s * (1 - 1e-9), xi[i]) == entry
        _assert_same_trajectories(tr, dense, PATH_RTOL)


def test_a_branch_the_retrace_cannot_keep_ends_with_nan(monkeypatch):
    """If the retrace lands on another wrong branch than the first pass, the branch ends
    there with NaN and a warning; xi_c and the partner branch are kept."""
    from granslepc.errors import ContinuationWarning

    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 3 * 2 / w0[0], 25)
    ref = trace_modes(model, xi, start=[w0[0]], method="dense")
    at = 17
    made = _inject_jumps(monkeypatch, model, xi[at] / model.time_unit, (+1, -1))
    with pytest.warns(ContinuationWarning, match="lost its identity"):
        tr = trace_modes(model, xi, start=[w0[0]], method="dense")
    assert len(made) == 2
    assert np.all(np.isnan(tr.omega[at:, 0])) and np.all(np.isfinite(ref.omega[at:, 0]))
    np.testing.assert_allclose(tr.omega[:at, 0], ref.omega[:at, 0], rtol=PATH_RTOL)
    assert tr.xi_c[0] == ref.xi_c[0]
    np.testing.assert_array_equal(tr.partner[:, 0], ref.partner[:, 0])


def test_identity_check_can_be_switched_off():
    """settings={"axis_index": False}: no inertia count is taken (and the same branches
    result on a problem where no jump happens)."""
    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 3 * 2 / w0[0], 13)
    on = trace_modes(model, xi, start=[w0[0]], method="dense")
    off = trace_modes(model, xi, start=[w0[0]], method="dense", settings={"axis_index": False})
    assert on.work["checks"][0] > 0 and off.work["checks"][0] == 0
    _assert_same_trajectories(off, on, 0.0)


@pytest.mark.parametrize("method", ["dense", "mumps"])
def test_heavy_damping_far_past_xi_c(method):
    """The commuting chain traced to 1e6 times the largest xi_c: the slow branch, whose
    |w|^2 term is then 1e-12 of the damping term, is still the exact root to PATH_RTOL,
    and no branch is lost (the slow root from the product of the roots, no cancellation)."""
    tr, xi, lam, _, xi_c = _chain_trace(method, 1e6, 60)
    for j, lj in enumerate(lam):
        b = xi * lj * lj
        r = np.sqrt((b * b - 4 * lj).astype(complex))
        fast = -0.5j * (b + r)
        over = xi > 1.01 * xi_c[j]
        slow = -lj / fast[over]  # the product of the roots is -lj
        assert np.max(np.abs(tr.omega[over, j] / slow - 1)) <= PATH_RTOL
        assert np.max(np.abs(tr.partner[over, j] / fast[over] - 1)) <= PATH_RTOL


def test_identity_check_of_a_large_problem_is_skipped_with_a_warning(monkeypatch):
    """Above INERTIA_MAX unknowns the serial count is not taken: one ContinuationWarning
    says so, no count is taken, and the branches are those of axis_index=False."""
    from granslepc.continuation import tracer as tracer_module
    from granslepc.errors import ContinuationWarning

    model = _model(14, "slip", "contact")
    w0, _ = _undamped(14, "slip")
    xi = np.linspace(0.0, 3 * 2 / w0[0], 13)
    off = trace_modes(model, xi, start=w0[[0, 1]], method="dense",
                      settings={"axis_index": False})
    monkeypatch.setattr(tracer_module, "INERTIA_MAX", 10)  # N = 14 has 42 unknowns
    with pytest.warns(ContinuationWarning, match="not checked") as record:
        tr = trace_modes(model, xi, start=w0[[0, 1]], method="dense")
    assert sum("not checked" in str(r.message) for r in record) == 1
    assert np.all(tr.work["checks"] == 0)
    _assert_same_trajectories(tr, off, 0.0)
