"""A new mode solver is one class: a toy strategy serves targets and windows through
solve_modes (validation, folding, refinement, the window count) with no other edit."""

import numpy as np
import pytest
import scipy.sparse as sp

from granslepc.errors import InputError
from granslepc.modes import ModeSolver, NearTarget, Pairs, accepted_error, solve_modes
from granslepc.problem import QuadraticEigenproblem

K_DIAG = np.linspace(1.0, 4.0, 24) ** 2
C = 0.05  # B = C K: proportional, so each mode solves w^2 + i C k w - k = 0 exactly


class DiagonalRoots(ModeSolver):
    """Toy strategy for M = I, B = C K, K diagonal: the roots of each scalar quadratic."""

    name = "diagonal"
    requests = (NearTarget,)

    def pairs(self, request, *, tol):
        k = K_DIAG
        disc = np.sqrt(4 * k - (C * k) ** 2 + 0j)
        w = np.concatenate([(disc - 1j * C * k) / 2, (-disc - 1j * C * k) / 2])
        e = np.eye(len(k))
        X = np.hstack([e, e])
        near = np.argsort(np.abs(w - request.target))[:request.nev]
        r0, r1 = self.problem.ownership_range
        return Pairs(w[near], X[r0:r1][:, near], "diagonal", {})


def toy_problem():
    K = sp.diags(K_DIAG).tocsr()
    return QuadraticEigenproblem.from_matrices(sp.eye(len(K_DIAG)), C * K, K)


def test_a_toy_strategy_serves_targets_and_windows():
    p = toy_problem()
    dense = solve_modes(p, method="dense")
    near = solve_modes(p, nev=5, target=2.5, method=DiagonalRoots)
    assert near.method == "diagonal" and len(near) == 5
    ref = dense.omega[np.argsort(np.abs(dense.omega - 2.5))[:5]]
    # both are exact to their backward error, kappa ~ 1 here: agreement to 2 tol / 100
    np.testing.assert_allclose(np.sort_complex(near.omega), np.sort_complex(ref),
                               rtol=2 * accepted_error(1e-10))
    # a window through the marching driver, checked by the exact inertia count
    win = solve_modes(p, window=(1.5, 3.0), method=DiagonalRoots, window_nev=4)
    inside = dense.omega[(dense.omega.real >= 1.5) & (dense.omega.real <= 3.0)]
    assert win.count["method"] == "inertia" and win.count["count"] == len(inside) == len(win)
    np.testing.assert_allclose(win.omega, inside, rtol=2 * accepted_error(1e-10))
    assert '"strategy": "diagonal"' in win.provenance


def test_a_strategy_refuses_requests_it_cannot_serve():
    p = toy_problem()
    with pytest.raises(InputError, match="'diagonal' cannot compute All"):
        solve_modes(p, method=DiagonalRoots)
    with pytest.raises(InputError, match="'determinant' cannot compute NearTarget"):
        solve_modes(p, nev=2, target=1.0, method="determinant")
