"""Independent counts of a window's modes, on problems whose eigenvalues are known exactly."""

import numpy as np
import pytest
import scipy.sparse as sp

from granslepc.modes import counting

W = np.linspace(0.5, 3.0, 26)  # undamped frequencies of M = I, K = diag(W^2)


def exact_modes(xi):
    k = W**2
    return (np.sqrt(4 * k - (xi * k) ** 2 + 0j) - 1j * xi * k) / 2


@pytest.mark.parametrize("xi", [0.0, 0.1, 0.5])
def test_inertia_and_contour_counts_are_exact(xi):
    M, K = sp.eye(len(W)).tocsr(), sp.diags(W**2).tocsr()
    w = exact_modes(xi)
    under = w.real > 0
    for a, b in ((0.95, 1.75), (0.55, 2.95), (2.25, 2.35)):  # ends between modes
        expected = int(np.sum(under & (w.real >= a) & (w.real <= b)))
        assert counting.inertia_count(M, K, xi, a, b) == expected
        depth = xi * W.max() ** 2 / 2 if xi else 1.0
        assert counting.contour_count(M, xi * K, K, a, b, depth) == expected
    # a list of known eigenvalues smooths the phase but does not change the count
    known = np.concatenate([w, -np.conj(w[under])])
    assert counting.contour_count(M, xi * K, K, a, b, depth, known=known) == expected


def test_overdamped_certificate_only_when_every_mode_is_overdamped():
    M, K = sp.eye(len(W)).tocsr(), sp.diags(W**2).tocsr()
    xi_c = 2 / W.min()  # the lowest mode is critically damped here, the others beyond
    assert counting.overdamped_shift(M, 1.5 * xi_c * K, K) is not None
    assert counting.overdamped_shift(M, 0.99 * xi_c * K, K) is None
