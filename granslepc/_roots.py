"""The Rayleigh root of a complex-symmetric quadratic eigenproblem, without cancellation.

For a vector x of ``P(z) = z^2 M + i z B - K`` (M, B, K symmetric, P complex
symmetric) the Rayleigh functional is the root z of ``x^T P(z) x = 0``, the
scalar quadratic ``m z^2 + i b z - k = 0`` with ``m = x^T M x``, ``b = x^T B x``,
``k = x^T K x``. Its root nearest an estimate of the eigenvalue has the
eigenvector's error squared (the left eigenvector is x itself), which is why
the dense solver, the refinement and the continuation all take it.

:func:`rayleigh_root` is compiled; call it from Python, or from kernels of this file
only: numba's cache of a kernel in another file would not notice a change here.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ._numba import ensure_cache

ensure_cache(__file__)  # a writable numba cache for the cache=True kernel below

__all__ = ["rayleigh_root"]


@nb.njit(cache=True)
def rayleigh_root(m, b, k, guess):  # pragma: no cover (compiled)
    """Root nearest ``guess`` of ``m z^2 + i b z - k = 0``; ``guess`` if there is none.

    The root of larger modulus comes from the sign that does not cancel, the
    other from the product of the roots, ``-k / m``: a slow overdamped root is
    tiny beside ``b / m`` and the textbook formula would lose its digits; it stays
    exact to roundoff however heavy the damping (``|m z^2|`` far below ``|b z|``).
    For ``m = 0`` the equation is linear, with the one root ``k / (i b)``.

    ``guess`` is returned where the constant term alone matters at the guess
    (``|m| |guess|^2 + |b| |guess| <= 1e-8 |k|``): there is no root near it to take
    (a zero mode, whose ``k`` is roundoff and whose root would be ``sqrt(k / m)``,
    roundoff's square root); so it is when every coefficient vanishes, and for
    ``b = k = 0`` (a double root at 0, which ``np.roots`` would give).

    Parameters are complex scalars (pass ``complex(...)``: one compiled signature).
    """
    near = abs(m) * abs(guess) ** 2 + abs(b) * abs(guess)
    if near <= 1e-8 * abs(k) or (near == 0 and k == 0):
        return guess
    if m == 0:  # b != 0 here: with m = b = 0 the test above returned the guess
        return k / (1j * b)
    ib = 1j * b
    disc = np.sqrt(ib * ib + 4 * m * k)
    q = -0.5 * (ib + disc if abs(ib + disc) >= abs(ib - disc) else ib - disc)
    if q == 0:
        return guess
    r1, r2 = q / m, -k / q
    return r1 if abs(r1 - guess) <= abs(r2 - guess) else r2
