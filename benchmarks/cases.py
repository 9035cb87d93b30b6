"""The problems the suite measures, and references that do not come from the solver measured.

- :func:`case`: a packing's model and reduced problem, by name: ``"N14"``,
  ``"N400"`` (the shipped, DEM-settled packings), ``"S4000"``, ``"S10000"``, ...
  (:func:`granslepc.testing.synthetic_packing`: a jittered fcc lattice, about half
  the neighbour pairs touching, not in force balance), with friction and damping.
- :func:`exact_near` and :func:`exact_all`: the exact roots of proportional damping
  (PHYSICS.md 5) from undamped frequencies computed by scipy (LAPACK ``eigh`` of
  (K, M) up to 3000 dofs, ARPACK ``eigsh`` shift-and-invert with a real SuperLU
  beyond), so that no granslepc or SLEPc code enters the reference.
- :func:`paper_state_space`: the paper's own method (the state matrix
  ``A = [[0, I], [-M^-1 K, -M^-1 B]]`` and a dense ``numpy.linalg.eig``), a peer and,
  for contact damping, the independent dense reference.
- :func:`cloud_target`: a target on the cloud of damped modes between two of them.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

#: Dense eigh for the reference up to this many dofs, ARPACK above.
REFERENCE_DENSE_MAX = 3000


@functools.lru_cache(maxsize=8)
def packing(name: str):
    """The packing called ``name``: "N14", "N400" (shipped) or "S<n>" (synthetic, seed 1)."""
    import granslepc
    from granslepc.testing import synthetic_packing
    if name.startswith("N"):
        return granslepc.data.packing(name)
    return synthetic_packing(int(float(name[1:])), seed=1).packing


def case(name: str, friction="stick", damping="proportional", xi=2e-7, comm=None):
    """``(model, problem)`` of a named packing (reduced units), damping time xi in s."""
    from granslepc.model import Damping, LinearModel
    from granslepc.problem import QuadraticEigenproblem
    model = LinearModel.from_packing(packing(name), friction=friction,
                                     damping=Damping(damping, xi), comm=comm)
    return model, QuadraticEigenproblem.from_model(model)


def si_problem(model):
    """The same problem from the SI matrices (what a user exports), B = xi C in SI."""
    from granslepc.problem import QuadraticEigenproblem
    M, B, K = model.to_scipy()
    bs = model.dofs_per_grain
    S = sp.diags(np.where(np.tile(np.arange(bs), model.n_grains) < 3, 1.0, model.length_unit))
    m0, k0, t0 = model.mass_unit, model.stiffness_unit, model.time_unit
    return QuadraticEigenproblem.from_matrices(S @ M @ S * m0, S @ B @ S * (k0 * t0),
                                               S @ K @ S * k0)


def roots(w0, xi):
    """Both roots of ``omega^2 + i xi w0^2 omega - w0^2 = 0`` per w0, Re >= 0 half first."""
    w0 = np.asarray(w0, float)
    a = 0.5 * xi * w0
    s = np.sqrt(np.abs((1 - a) * (1 + a)))
    under = a < 1
    plus = np.where(under, w0 * (s - 1j * a), -1j * w0 * (a - s))
    minus = np.where(under, -np.conj(plus), -1j * w0 * (a + s))
    return np.concatenate([plus, minus[~under]])  # the Re >= 0 half, axis roots included


def _undamped_dense(problem):
    M, _, K = problem.to_scipy()
    return np.sqrt(np.clip(sla.eigh(K.toarray(), M.toarray(), eigvals_only=True), 0, None))


def _undamped_arpack(problem, center, k):
    """The k omega_0 nearest ``center`` (problem units) by scipy's eigsh, shift-invert."""
    M, _, K = problem.to_scipy()
    w2 = spla.eigsh(K.tocsc(), k=k, M=M.tocsc(), sigma=center**2, which="LM",
                    return_eigenvectors=False, tol=0)
    return np.sqrt(np.clip(np.sort(w2), 0, None))


def roots_error(w0, xi, n, w0_max):
    """A bound of the relative error of :func:`roots` (same order) from the omega_0 error.

    A symmetric eigensolver (eigh; eigsh to full accuracy) gets omega_0^2 to within
    ``n eps w0_max^2``, i.e. ``|d w0| / w0 <= n eps (w0_max / w0)^2 / 2``; the map to
    the roots amplifies it by its own condition (measured by a finite difference: near
    critical damping the square root makes it large). A factor 4 of margin.
    """
    w0 = np.asarray(w0, float)
    rel = 0.5 * n * np.finfo(float).eps * (w0_max / np.maximum(w0, 1e-300)) ** 2
    over = 0.5 * xi * w0 >= 1

    def branches(w):  # roots' layout, with the branch of each w0 held fixed
        a = 0.5 * xi * w
        s = np.sqrt(np.abs((1 - a) * (1 + a)))
        plus = np.where(~over, w * (s - 1j * a), -1j * w * (a - s))
        return np.concatenate([plus, (-1j * w * (a + s))[over]])

    h = 1e-7
    a, b = branches(w0), branches(w0 * (1 + h))
    amp = np.abs(b - a) / (h * np.maximum(np.abs(a), 1e-300))
    rel_all = np.concatenate([rel, rel[over]])
    return 4 * np.maximum(amp, 1.0) * rel_all + 4 * np.finfo(float).eps


def exact_all(problem, with_error=False):
    """Every exact root (Re >= 0 half) of a proportional problem, problem units
    (and a bound of the relative error of each, :func:`roots_error`)."""
    w0 = _undamped_dense(problem)
    w = roots(w0, problem.xi)
    return (w, roots_error(w0, problem.xi, problem.n, w0.max())) if with_error else w


def exact_near(problem, target, nev, with_error=False):
    """The exact roots (Re >= 0 half) nearest ``target`` (problem units), at least 3 nev
    (and a bound of the relative error of each, :func:`roots_error`).

    Proportional damping; from omega_0 by eigh (n <= REFERENCE_DENSE_MAX) or eigsh.
    """
    if problem.n <= REFERENCE_DENSE_MAX:
        w, e = exact_all(problem, with_error=True)
    else:
        c = float(np.sqrt(abs(target**2 / (1 - 1j * problem.xi * target))))
        w0 = _undamped_arpack(problem, c, min(problem.n - 2, 4 * nev))
        w = roots(w0, problem.xi)
        # the largest omega_0 (||K|| / m) bounds the error of the shift-inverted ones too
        M, _, K = problem.to_scipy()
        w0_max = float(np.sqrt(spla.norm(K, 1) / M.diagonal().min()))
        e = roots_error(w0, problem.xi, problem.n, w0_max)
    keep = np.argsort(np.abs(w - target))[:3 * nev]
    return (w[keep], e[keep]) if with_error else w[keep]


def reference_errors(problem, omega, X):
    """A first-order bound ``4 kappa eta`` of the relative error of each reference pair
    (its own backward error and condition number, problem units)."""
    from granslepc.modes import pair_errors
    eta, kappa = pair_errors(problem, omega, X)
    return 4 * kappa * eta + 4 * np.finfo(float).eps


def within(found, reference, reference_error, tol):
    """``(ok, worst error, its bound)``: every nonzero found value within ``tol`` plus the
    reference's own error bound of the reference value nearest it (relative)."""
    found = np.asarray(found)
    found = found[found != 0]
    if len(found) == 0:
        return True, 0.0, tol
    j = np.abs(found[:, None] - np.asarray(reference)[None, :]).argmin(axis=1)
    err = np.abs(found - np.asarray(reference)[j]) / np.abs(found)
    bound = tol + np.asarray(reference_error)[j]
    k = int(np.argmax(err / bound))
    return bool(np.all(err <= bound)), float(err[k]), float(bound[k])


def paper_state_space(problem, vectors=True):
    """The paper's method: ``numpy.linalg.eig`` of ``[[0, I], [-M^-1 K, -M^-1 B]]``.

    Returns ``(omega, X)`` in problem units, both halves (X: the position block, unit
    columns, or None). M diagonal (granslepc's models).
    """
    M, B, K = problem.to_scipy()
    n = problem.n
    minv = 1.0 / M.diagonal()
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -(minv[:, None] * K.toarray())
    A[n:, n:] = -(minv[:, None] * B.toarray())
    if not vectors:
        return 1j * np.linalg.eigvals(A), None
    lam, V = np.linalg.eig(A)
    X = V[:n] / np.linalg.norm(V[:n], axis=0)
    return 1j * lam, X


def half(omega, X=None):
    """The Re omega >= 0 half of a complete set (axis modes once), with its vectors."""
    omega = np.asarray(omega)
    keep = omega.real >= -1e-8 * np.abs(omega)
    return (omega[keep], None if X is None else X[:, keep])


def cloud_target(problem, w0=0.707):
    """A target between two damped modes near the undamped frequency ``w0`` (reduced).

    The mean of the damped estimates of the two undamped modes nearest w0: on the cloud
    of damped modes (a real target above it converges slowly, ARPACK alike), and not on
    an eigenvalue (for proportional damping the estimate is exact).
    """
    from granslepc.modes import damped_estimate, undamped_modes
    fu = problem.frequency_unit
    _, X = undamped_modes(problem, nev=2, target=w0 * fu)
    return complex(np.mean(damped_estimate(problem, X))) / fu


def rel_errors(found, reference):
    """Relative distance of each found value to the nearest reference value."""
    found, reference = np.asarray(found), np.asarray(reference)
    if len(found) == 0:
        return np.zeros(0)
    d = np.abs(found[:, None] - reference[None, :]).min(axis=1)
    return d / np.maximum(np.abs(found), 1e-300)


def missing(found, reference_nearest):
    """How many of the reference's nearest values have no found value within 1e-6."""
    if len(reference_nearest) == 0:
        return 0
    if len(found) == 0:
        return len(reference_nearest)
    d = np.abs(np.asarray(reference_nearest)[:, None] - np.asarray(found)[None, :]).min(axis=1)
    return int(np.sum(d > 1e-6 * np.abs(reference_nearest)))
