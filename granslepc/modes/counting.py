"""Independent counts of the modes in a window ``a <= Re omega <= b`` (0 < a < b).

Two counts, neither using the computed eigenpairs:

``inertia`` (exact, proportional damping ``B = xi K`` only)
    Each undamped ``omega_0^2`` (eigenvalue of (K, M)) gives one mode with
    ``Re omega = f(omega_0) = omega_0 sqrt(1 - (xi omega_0 / 2)^2) > 0`` if
    ``omega_0 < 2/xi`` (PHYSICS.md 5). ``f(omega_0) = r`` for
    ``omega_0^2 = s_-+(r) = (2/xi^2)(1 -+ sqrt(1 - xi^2 r^2))`` (``r < 1/xi``),
    so the window is one or two intervals of ``omega_0^2``, counted by
    Sylvester's law of inertia: the number of eigenvalues of (K, M) below s is
    the number of negative pivots of an LDL^T of ``K - s M``. Exact in exact
    arithmetic; numerically exact unless an ``omega_0^2`` lies within roundoff
    of an interval end. Dense LDL^T (Bunch-Kaufman) on rank 0: n <= DENSE_MAX.

``contour`` (general damping)
    The argument principle: the number of zeros of ``det P`` inside a
    rectangle ``[a, b] x [-D - h, h]`` is the winding number of
    ``det P(z)`` along its boundary. Given a list of computed eigenvalues
    ``w_k`` the winding number of ``q(z) = det P(z) / prod_k (z - w_k)`` is
    counted instead and the ``w_k`` inside are added: the count is the same
    (``det P`` decides it), but when the list is complete q's phase is smooth
    and a few dozen boundary points resolve it, while the phase of ``det P``
    alone turns by 2 pi per enclosed mode (at least 16 points per mode). A mode
    missing from the list adds one 2 pi turn of q's phase, concentrated near
    it, which the adaptive sampling resolves. ``D`` bounds ``-Im omega`` for
    every mode with Re omega >= a (``QuadraticEigenproblem.depth_bound``), and
    no mode has Im omega > 0 when B and K are positive semidefinite, so the
    rectangle holds exactly the
    window's modes. The phase of ``det P(z)`` comes from a sparse LU (SuperLU,
    rank 0) as the sum of the arguments of U's diagonal plus the permutation
    signs. The phase's rate along the boundary comes without any 2 pi
    ambiguity from the Cauchy-Riemann equations, as minus the rate of change
    of ``log|q|`` along the inward normal (one extra evaluation per point); a
    step is accepted when Simpson's and the trapezoid rule's integrals of that
    rate agree to 0.2 rad and the sampled phase change matches Simpson's to
    0.3 rad modulo 2 pi, otherwise it is halved. This rules out the aliasing
    (a change of 2 pi k + d read as d) that sampling the phase alone cannot
    detect. It can still be fooled by two or more eigenvalues that sit much
    closer to the boundary than a step length, between sample points, on the
    same side: the 16 initial steps per edge, the deflation by the computed
    list, and windows whose ends avoid eigenvalues make that unlikely, not
    impossible. Valid when B, K
    are positive semidefinite and no eigenvalue lies within about 1e-9 |z| of
    the boundary (then the refinement cap is hit and an error names it).
    Overdamped modes (on the imaginary axis) close to the left edge each turn
    the phase there by about pi: a heavily damped problem can exhaust the
    point budget, which is reported, never guessed.

``overdamped_shift`` (a certificate that every mode is overdamped)
    Proves, when it succeeds, that the window holds no mode at all.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._mpi import on_root
from ..errors import AccuracyError, InputError

__all__ = ["window_intervals", "inertia_count", "contour_count", "overdamped_shift",
           "certify_overdamped", "DENSE_MAX"]

#: The dense counts and certificates (LDL^T, Cholesky on rank 0) take n <= DENSE_MAX.
DENSE_MAX = 8000


def _below(K, M, s: float) -> int:
    """Number of eigenvalues of (K, M) below s, by the inertia of K - s M (dense LDL^T)."""
    A = (K - s * M).toarray()
    _, D, _ = sla.ldl(A, lower=True, hermitian=True, check_finite=False)
    # D is block diagonal with 1x1 and 2x2 blocks; count negative eigenvalues blockwise
    n = D.shape[0]
    neg, i = 0, 0
    while i < n:
        if i + 1 < n and D[i + 1, i] != 0:
            neg += int(np.sum(np.linalg.eigvalsh(D[i:i + 2, i:i + 2]) < 0))
            i += 2
        else:
            neg += int(D[i, i] < 0)
            i += 1
    return neg


def window_intervals(xi: float, a: float, b: float) -> list:
    """The ``omega_0^2`` intervals whose modes have Re omega in [a, b], for ``B = xi K``.

    ``f(omega_0) = omega_0 sqrt(1 - (xi omega_0 / 2)^2)`` rises from 0 to its maximum
    1/xi at ``omega_0^2 = 2/xi^2`` and falls back to 0 at critical damping, so
    ``a <= f <= b`` is ``[s_-(a), s_-(b)]`` and ``[s_+(b), s_+(a)]``, one interval
    ``[s_-(a), s_+(a)]`` when ``b >= 1/xi``, none when ``a >= 1/xi``; ``B = 0``:
    ``[a^2, b^2]``. Problem units, a list of ``(lo, hi)``.
    """
    if xi == 0:
        return [(a * a, b * b)]

    def s(r, sign):
        return (2.0 / xi**2) * (1.0 + sign * np.sqrt(max(0.0, 1.0 - (xi * r) ** 2)))

    if a * xi >= 1:
        return []
    if b * xi >= 1:
        return [(s(a, -1), s(a, +1))]
    return [(s(a, -1), s(b, -1)), (s(b, +1), s(a, +1))]


def inertia_count(M, K, xi: float, a: float, b: float) -> int:
    """Number of modes with Re omega in [a, b] for ``B = xi K`` (problem units).

    M, K : scipy sparse (n, n); 0 < a < b. See the module docstring.
    """
    if K.shape[0] > DENSE_MAX:
        raise InputError(f"the inertia count is dense (n <= {DENSE_MAX}); use the contour count")
    return sum(_below(K, M, hi) - _below(K, M, lo) for lo, hi in window_intervals(xi, a, b))


def overdamped_shift(M, B, K, *, per_decade=2, decades=10):
    """A certificate that every mode is overdamped: mu < 0 with ``Q(mu) < 0``, or None.

    ``Q(mu) = mu^2 M + mu B + K`` is the lambda-form (``omega = i lambda``). If
    ``-Q(mu)`` is positive definite for one real mu, the quadratic eigenproblem is
    hyperbolic (Duffin's overdamping condition generalized, see Guo, Higham,
    Tisseur 2009): all 2n eigenvalues lambda are real, so every omega lies on the
    imaginary axis and no window ``a <= Re omega <= b`` (a > 0) holds a mode.

    First the free necessary condition ``B_ii^2 > 4 M_ii K_ii`` for every i
    (hyperbolicity at the unit vectors). Candidates: ``mu = -beta 10^(-t)``,
    ``beta = ||B||_1 / min diag M``, t on a grid of ``per_decade`` points per
    decade over ``decades`` decades (for diagonal M every fast root lies within
    beta; the gap between the slow and fast roots is what is sought; the grid
    only affects whether a certificate is found, never its validity).
    Each test is a dense Cholesky of ``-Q(mu) - tau I`` with
    ``tau = gamma_(n+1) trace(-Q(mu)) + 3u (mu^2 ||M||_1 + |mu| ||B||_1 + ||K||_1)``,
    ``gamma_m = m u / (1 - m u)``: by Demmel's bound for Cholesky the computed
    factor is exact for a perturbation of 2-norm below the first term, the
    second covers the rounding in forming Q(mu), so success proves ``-Q(mu)``
    positive definite.
    Dense (n <= DENSE_MAX), on one process.
    """
    n = K.shape[0]
    if n > DENSE_MAX:
        return None
    # necessary (x = a unit vector in (x^T B x)^2 > 4 (x^T M x)(x^T K x)): free, and it
    # spares the Cholesky grid in every lightly damped problem
    if np.any(B.diagonal() ** 2 <= 4.0 * M.diagonal() * K.diagonal()):
        return None
    Md, Bd, Kd = (A.toarray() for A in (M, B, K))
    mmin = float(np.min(np.diag(Md)))
    beta = float(np.abs(Bd).sum(axis=0).max()) / mmin if mmin > 0 else 0.0
    if not beta > 0:
        return None  # no damping (or a singular mass): modes are not overdamped
    u = np.finfo(float).eps / 2
    gamma = (n + 1) * u / (1 - (n + 1) * u)
    norm1 = [float(np.abs(X).sum(axis=0).max()) for X in (Md, Bd, Kd)]
    for t in np.arange(0.0, decades + 1e-9, 1.0 / per_decade):
        mu = -beta * 10.0 ** (-t)
        A = -(mu * mu * Md + mu * Bd + Kd)
        # Cholesky's error (Demmel) plus the rounding of forming A, entrywise at most
        # 3u (mu^2 |M| + |mu| |B| + |K|), whose 2-norm the 1-norms bound
        tau = gamma * float(np.trace(A)) + 3 * u * (mu * mu * norm1[0] + abs(mu) * norm1[1]
                                                    + norm1[2])
        if tau < 0:
            continue
        A[np.diag_indices(n)] -= tau
        try:
            sla.cholesky(A, lower=True, overwrite_a=True, check_finite=False)
        except sla.LinAlgError:
            continue
        return float(mu)
    return None


def certify_overdamped(problem):
    """:func:`overdamped_shift` of a QuadraticEigenproblem (problem units). Collective.

    Rank 0 tests; its result (mu or None) or error reaches every rank.
    """
    M, B, K = problem.to_scipy()
    return on_root(problem.comm, lambda: overdamped_shift(M, B, K))


def _parity(perm: np.ndarray) -> int:
    """(-1)^(n - number of cycles) of a permutation, by pointer jumping."""
    n = len(perm)
    label = np.arange(n)
    q = np.asarray(perm)
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        label = np.minimum(label, label[q])
        q = q[q]
    cycles = len(np.unique(label))
    return 1 if (n - cycles) % 2 == 0 else -1


def _logdet(M, B, K, z: complex) -> complex:
    """Log det P(z) = log|det| + i arg (arg modulo 2 pi), from a sparse LU."""
    P = (z * z) * M + (1j * z) * B - K
    lu = spla.splu(sp.csc_matrix(P), permc_spec="COLAMD")
    d = lu.U.diagonal()
    if np.any(d == 0) or not np.all(np.isfinite(d)):
        raise _Singular(z)
    sign = _parity(lu.perm_r) * _parity(lu.perm_c)
    ang = float(np.sum(np.angle(d)))
    if sign < 0:
        ang += np.pi
    return complex(float(np.sum(np.log(np.abs(d)))), ang)


class _Singular(Exception):
    pass


def _wrap(x: float) -> float:
    return (x + np.pi) % (2 * np.pi) - np.pi


class Unresolved(AccuracyError):
    """The phase along the contour needs more points than allowed.

    A list with missing modes, or an eigenvalue on the contour.
    """


def contour_count(M, B, K, a: float, b: float, depth: float, *, known=None,
                  max_points=None) -> int:
    """Number of eigenvalues in ``[a, b] x [-depth - h, h]`` by the argument principle.

    ``depth`` bounds ``-Im omega`` of every mode with Re omega in [a, b]
    (``QuadraticEigenproblem.depth_bound(a)``).

    M, B, K : scipy sparse (n, n); problem units. ``known``: computed
    eigenvalues used to smooth the phase (module docstring); the result does
    not depend on them unless the sampling fails, which raises.
    ``max_points``: determinant evaluations allowed (default 1000 with a known
    list, whose phase is smooth when complete, else 20000); beyond it
    :class:`Unresolved` is raised.
    """
    if max_points is None:
        max_points = 1000 if known is not None else 20000
    h = 0.05 * (b - a) + 1e-3 * b
    lo, hi = -depth * (1 + 1e-6) - h, h
    known = np.zeros(0, complex) if known is None else np.asarray(known, complex)
    inside = int(np.sum((known.real >= a) & (known.real <= b) & (known.imag >= lo)
                        & (known.imag <= hi)))
    corners = [complex(a, hi), complex(a, lo), complex(b, lo), complex(b, hi)]
    scale = max(abs(c) for c in corners)
    cache = {}
    budget = [max_points]

    def logq(z):
        if z not in cache:
            budget[0] -= 1
            if budget[0] < 0:
                raise Unresolved(
                    f"window count: more than {max_points} determinant evaluations on the "
                    f"contour around Re omega in [{a:.6g}, {b:.6g}]; an eigenvalue lies "
                    "(almost) on the window edge, or modes are missing from the list: move the "
                    "window ends slightly, or raise window_nev")
            try:
                val = _logdet(M, B, K, z)
            except _Singular:
                raise AccuracyError(f"window count: P is singular at {z:.6g} on the contour; "
                                    "move the window ends slightly") from None
            cache[z] = val - complex(np.sum(np.log(np.abs(z - known))),
                                     np.sum(np.angle(z - known)))
        return cache[z]

    eps_n = 1e-7 * scale

    def rate(z, t):
        """Rate d(arg q)/ds along the unit tangent t.

        By Cauchy-Riemann, from the change of log|q| along the inward normal i t
        (no 2 pi ambiguity).
        """
        return -(logq(z + 1j * t * eps_n).real - logq(z).real) / eps_n

    total = 0.0
    for k in range(4):  # counter-clockwise: down the left edge, right, up, back left
        z1, z2 = corners[k], corners[(k + 1) % 4]
        t = (z2 - z1) / abs(z2 - z1)
        m = 16
        nodes = [z1 + (z2 - z1) * s for s in np.linspace(0.0, 1.0, m + 1)]
        stack = [(nodes[i], nodes[i + 1]) for i in range(m)][::-1]
        while stack:
            p, q = stack.pop()
            length = abs(q - p)
            mid = 0.5 * (p + q)
            rp, rm, rq = rate(p, t), rate(mid, t), rate(q, t)
            trap = 0.5 * length * (rp + rq)
            simpson = length * (rp + 4 * rm + rq) / 6
            miss = _wrap(logq(q).imag - logq(p).imag - simpson)
            # the wrapped phase change fixes the change modulo 2 pi; the rate
            # integral (Simpson, checked against the trapezoid) picks the branch
            if abs(simpson - trap) < 0.2 and abs(miss) < 0.3:
                total += simpson + miss
            else:
                if length < 1e-9 * scale:
                    raise AccuracyError(
                        f"window count: an eigenvalue lies within {1e-9 * scale:.2e} of the "
                        f"contour near {p:.6g}; move the window ends slightly")
                stack.append((mid, q))
                stack.append((p, mid))
    count = total / (2 * np.pi)
    if abs(count - round(count)) > 0.05:
        raise AccuracyError(f"window count: winding number {count:.4f} is not an integer")
    return int(round(count)) + inside
