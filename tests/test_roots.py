"""granslepc._roots.rayleigh_root: the root nearest a guess of m z^2 + i b z - k = 0."""

import numpy as np
import pytest

from granslepc._roots import rayleigh_root

EPS = np.finfo(float).eps


def _exact_axis_roots(m, b, k):
    """Both roots of m z^2 + i b z - k = 0 for real m, b > 0 and b^2 > 4 m k, without
    cancellation: z = -i s with s = (b +- sqrt(b^2 - 4 m k)) / (2 m), the small one as
    2 k / (b + sqrt(b^2 - 4 m k))."""
    d = np.sqrt(b * b - 4 * m * k)
    return -1j * (b + d) / (2 * m), -1j * (2 * k) / (b + d)


@pytest.mark.parametrize("b", [3.0, 1e2, 3e3, 1e6, 1e12])
def test_both_overdamped_roots_to_a_few_eps(b):
    """The slow root is about k / b, far below b / m: still to a few eps relative, however
    heavy the damping (at b = 1e12, m |z|^2 is 1e-24 of b |z| at the slow root)."""
    m, k = 1.0, 2.0
    fast, slow = _exact_axis_roots(m, b, k)
    got_fast = rayleigh_root(complex(m), complex(b), complex(k), complex(fast * 1.1))
    got_slow = rayleigh_root(complex(m), complex(b), complex(k), complex(slow * 1.1))
    assert abs(got_fast - fast) <= 4 * EPS * abs(fast)
    assert abs(got_slow - slow) <= 4 * EPS * abs(slow)


def test_complex_roots_nearest_the_guess():
    """Underdamped: the roots are -i b / 2 +- sqrt(k - b^2 / 4) (m = 1); each guess gets
    its own, and complex coefficients (a complex-symmetric x) work the same way."""
    b, k = 0.3, 4.0
    right = -0.5j * b + np.sqrt(k - b * b / 4)
    left = -0.5j * b - np.sqrt(k - b * b / 4)
    assert abs(rayleigh_root(1 + 0j, b + 0j, k + 0j, 2 + 0j) - right) <= 4 * EPS * abs(right)
    assert abs(rayleigh_root(1 + 0j, b + 0j, k + 0j, -2 + 0j) - left) <= 4 * EPS * abs(left)
    m, bb, kk = 1.5 - 0.2j, 0.7 + 0.1j, 3.0 + 0.4j
    z = rayleigh_root(m, bb, kk, 1.4 + 0j)
    assert abs(m * z * z + 1j * bb * z - kk) <= 16 * EPS * (abs(m * z * z) + abs(bb * z) + abs(kk))
    other = (-1j * bb) / m - z  # the sum of the roots is -i b / m
    assert abs(z - 1.4) < abs(other - 1.4)


def test_no_quadratic_term():
    """x^T M x = 0: the equation is linear, i b z - k = 0, with its one root; with b = 0 too
    there is no root to take (the guess is returned), as for every coefficient 0."""
    z = rayleigh_root(0j, 1 + 0j, 2 + 0j, 0.5 + 0.5j)
    assert abs(z - (-2j)) <= EPS * 2
    assert rayleigh_root(0j, 0j, 2 + 0j, 0.5 + 0.5j) == 0.5 + 0.5j
    assert rayleigh_root(0j, 0j, 0j, 3 + 0j) == 3 + 0j


def test_constant_term_alone_returns_the_guess():
    """At a zero mode's guess (0, or roundoff) only k, itself roundoff, is left: no root is
    taken (its square root would move a zero mode to sqrt(eps))."""
    assert rayleigh_root(1 + 0j, 0j, 1e-16 + 0j, 1e-15 + 0j) == 1e-15 + 0j
    assert rayleigh_root(1 + 0j, 1e-18 + 0j, 1e-16 + 0j, 0j) == 0j
