"""Continuation of one mode in xi, through its exceptional points and beyond.

Family (PHYSICS.md section 9): ``P(omega, xi) = omega^2 M + i omega xi C - K``,
M, C, K real symmetric, so P is complex symmetric and the left eigenvector of
a simple eigenvalue is x itself (transpose, no conjugate). Everything here is
in the problem's units.

Predictor
    The tangent ``d omega / d xi = -i omega x^T C x / x^T (2 omega M + i xi C) x``,
    with a second-order term from the change of the tangent since the
    previous point; the vector is extrapolated linearly from the last two.
Corrector
    Newton on the bordered system ``[P(w) P'(w)x; c^T 0] [dx; dw] =
    -[P(w)x; c^T x - 1]`` with ``c = conj(x_prev)``. Eliminating dx with one
    LU of P(w) gives ``v = P(w)^-1 P'(w) x``, ``x <- v / c^T v``,
    ``w <- w - 1 / c^T v``: one factorization and one solve per iteration. The
    eigenvalue is then taken as the root nearest w of the complex-symmetric
    Rayleigh functional ``x^T P(z) x = 0`` (three products, no solve), which
    makes the iteration locally cubic. While the last factorization still
    contracts the backward error by at least ``reuse_rate`` per iteration it is
    reused (residual inverse iteration, ``x <- x - P(sigma)^-1 P(w) x``) instead
    of factorizing again. On the sparse path a subspace corrector comes first
    (``ModeTracer._subspace``): Rayleigh-Ritz on a real basis of the mode's path
    that grows with every Newton eigenvector and every expansion
    (:class:`_PathBasis`), expanded with the factorization in use; Newton takes
    over when it stalls.
Step acceptance
    A step is accepted when (1) the corrector reaches the backward error
    ``eta_target`` within ``max_newton`` iterations, every iteration with a new
    factorization reducing it at least by half; (2) the complex-symmetric MAC
    of the new pair with the previous one, ``|x_a^T W x_b|^2 / (|x_a^T P'_a x_a|
    |x_b^T P'_b x_b|)`` with ``W = (w_a + w_b) M + i xi C`` (zero between
    distinct eigenpairs of one P, ``1 + O(h^2)`` between neighbouring pairs of
    one branch, >= 1 near an exceptional point), is at least ``mac_min`` = 0.9;
    (3) the pair stays on its side: Re w > 0 for a complex branch (not on the
    axis, not the mirror image), on the axis below it for an axis branch. If
    Newton itself fails, the eigensolver (SLEPc PEP, shift at the prediction,
    the previous vector as initial space) is asked at the same xi and its
    candidate with the largest MAC passing (2) and (3) is polished by Newton;
    if that fails, or (2) or (3) failed, the step is cut by 4.
Step size
    Three limits: a relative predictor error ``predictor_tol``; a predictor
    error of at most a tenth of the distance to the nearest other eigenvalue;
    and a step that closes that distance at most by ``gap_fraction`` at the two
    pairs' relative speed. The nearest other eigenvalue and its tangent are
    estimated after every step with the factorization in use (Arnoldi, a few
    solves, see ``ModeTracer._neighbour``; in a retrace with a factorization at
    the pair, ``neighbour_fresh``): without them a branch moving
    smoothly takes long steps and can jump across a narrow avoided crossing
    onto the other branch with a high MAC (the crowded overdamped branches of
    a packing do this). Below ``gap_floor`` two eigenvalues may pass each
    other (decoupled modes cross exactly) and the MAC tells them apart.
Exceptional points
    When ``Re w / |w|`` falls below ``ep_ratio`` on a complex branch heading
    for the axis, or ``|x^T P'(w) x|`` normalized falls below it on an axis
    branch heading for another one (two overdamped branches meeting and
    leaving the axis as a complex pair), the exceptional point is solved for:
    with ``w = -i s`` P is real, ``Q(s, xi) = -s^2 M + s xi C - K``, and the
    conditions ``Q x = 0``, ``x^T D x = 0`` (``D = dQ/ds = xi C - 2 s M``, i.e.
    ``x^T P'(w) x = 0``), ``c^T x = 1`` are n + 2 real equations in (x, s, xi):
    a fold of the real curve det Q = 0, solved by Newton on the bordered
    Jacobian ``[[Q, Dx, s Cx], [2 (Dx)^T, -2 x^T M x, x^T C x], [c^T, 0, 0]]``
    (nonsingular at a generic fold). One more solve with it gives the Jordan
    vector y (``Q y = -D x``) and ``xi''`` of the fold, hence the Puiseux
    expansion (:class:`_EP`) ``w = w_e + beta sqrt(xi_e - xi) + g (xi_e - xi)``,
    ``beta = sqrt(2 / |xi''|)``, ``x = x_e + i beta sqrt(xi_e - xi) y`` on the
    complex side and ``s = s_e -+ beta sqrt(xi - xi_e)`` on the axis side. It
    gives the pairs near xi_e on both sides (checked by MAC against the last
    pair of the branch where there is one) and the start of each branch past
    it. Each branch is a :class:`_Walker`; the rule that decides which
    continuation it takes through an exceptional point is the same in both
    directions: the member with Re w > 0 goes with the axis branch whose s
    decreases with xi (slow), the mirror image with the one whose s increases
    (fast). So the slow branch continues a mode past its critical damping, and
    with ``start="all"`` every eigenvalue is listed once at every xi.
Identity on the axis
    On the imaginary axis the MAC is not enough: a branch there moves in one
    dimension, through crowds of other overdamped branches, and a long step
    across a near-collision lands on a neighbour with a MAC near 1 (the N = 400
    frictional packing's highest modes do this at the default step sizes). But
    there Q(s, xi) is real symmetric, and by Sylvester's law of inertia the number
    of its negative eigenvalues just below the branch's s (an LDL^T,
    ``negatives`` of the family) changes only where another zero of det Q passes
    the branch. In a coupled family zeros of the same kind (both rising or both
    falling with xi) repel; zeros of opposite kinds meet at an exceptional point
    and come back to the axis at a second one, an excursion the steps may pass
    over as if they had crossed; decoupled modes cross exactly. The count, taken
    where the branch enters the axis, is checked at grid points
    (:meth:`ModeTracer._advance`); a failed check traces the intervals since the
    last passed one again with small steps. A crossing gives the same pair again,
    and the new count is kept; a jump does not.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.linalg as sla

from .._numba import ensure_cache
from .._roots import rayleigh_root
from ..errors import ContinuationWarning, ConvergenceError, InputError
from .operators import INERTIA_MAX, OPTIONS_PREFIX, SolveFailure

__all__ = ["TraceSettings", "ModeTracer", "BranchResult"]

log = logging.getLogger(__name__)
ensure_cache(__file__)  # a writable numba cache for the cache=True kernels below

_EPS = np.finfo(float).eps
#: LAPACK linear solves for the path basis's projected problems, without the checks of
#: scipy's and numpy's wrappers around them
_zgesv, = sla.get_lapack_funcs(("gesv",), dtype=complex)
_dgesv, = sla.get_lapack_funcs(("gesv",), dtype=float)


@dataclass(frozen=True)
class TraceSettings:
    """Numerical settings of the continuation (dimensionless).

    Attributes
    ----------
    eta_target : float
        Backward error every traced pair must meet.
    max_newton : int
        Corrector iterations per step.
    mac_min : float
        Smallest complex-symmetric MAC with the previous pair of an accepted step.
    predictor_tol : float
        Relative error of the predicted omega the step size aims at.
    ep_ratio : float
        ``Re w / |w|`` below which the exceptional point is solved for.
    reuse_rate : float
        A factorization is reused while it reduces the backward error by at
        least this factor per iteration.
    fallback_nev : int
        Eigenpairs asked from the eigensolver fallback.
    max_cuts : int
        Step cuts (by 4 each) before a step is given up.
    gap_fraction : float
        A step may close the distance to the nearest other eigenvalue by at most
        this fraction (at their estimated relative speed).
    gap_floor : float
        Relative distance below which two eigenvalues are let pass each other
        (decoupled modes may cross exactly); the MAC then tells them apart.
    krylov : int
        Krylov dimension (solves) of the neighbour estimate at every step.
    history : int
        Eigenvectors of the last points of a branch from which the path basis
        of the subspace corrector starts (again) when it is empty or full.
    basis_max : int
        Dimension of the path basis of a traced mode (its eigenvectors and the
        corrector's expansions) at which it starts again; at least
        ``2 (history + 1) + 2``, what a restart holds and one expansion.
    subspace_rate : float
        The subspace corrector goes on while each expansion reduces the
        backward error by at least this factor.
    subspace_max : int
        Expansions (solves) of the subspace corrector before it gives up.
    neighbour_every : int
        The neighbour estimate is renewed after a step with a new
        factorization, and at least every this many steps.
    neighbour_fresh : bool
        Make every neighbour estimate with a factorization at the pair itself
        (one more factorization per estimate), not with the one in use, which
        may be several steps old: shift-invert about an old shift finds the
        eigenvalues nearest that shift, and can miss the pair's nearest
        neighbour in a crowd (an overdamped branch of the N = 14 frictional
        packing then stepped across an avoided crossing at 1e-4 relative).
    axis_index : bool
        Check the identity of every overdamped branch at grid points by the
        inertia of ``Q(s, xi)`` just below it (one real sparse LDL^T each; see
        ``ModeTracer._advance``), and trace the intervals since the last passed
        check again with :meth:`strict` settings when one fails. Problems of more
        than ``operators.INERTIA_MAX`` unknowns are not checked (a warning says so).
    """

    eta_target: float
    max_newton: int = 8
    mac_min: float = 0.9
    predictor_tol: float = 1e-3
    ep_ratio: float = 0.05
    reuse_rate: float = 0.05
    fallback_nev: int = 4
    max_cuts: int = 12
    gap_fraction: float = 0.5
    gap_floor: float = 1e-6
    krylov: int = 3
    history: int = 5
    basis_max: int = 128
    subspace_rate: float = 0.5
    subspace_max: int = 10
    neighbour_every: int = 4
    neighbour_fresh: bool = False
    axis_index: bool = True

    def __post_init__(self):
        least = 2 * (self.history + 1) + 2
        if self.basis_max < least:
            raise ValueError(f"basis_max = {self.basis_max} is below 2 (history + 1) + 2 = "
                             f"{least}: a restarted path basis would have no room to grow")

    def strict(self) -> TraceSettings:
        """Smaller steps; a neighbour estimate at every step, at the pair, in a larger Krylov space.

        What an interval of an overdamped branch whose identity check failed is
        traced again with (several times the work of the defaults).
        """
        return dataclasses.replace(self, predictor_tol=min(self.predictor_tol, 1e-5),
                                   gap_fraction=min(self.gap_fraction, 0.1),
                                   neighbour_every=1, neighbour_fresh=True,
                                   krylov=max(self.krylov, 6))


@dataclass
class _Point:
    """An eigenpair of P(., xi) with its products (x of unit 2-norm, local rows)."""

    xi: float
    omega: complex
    x: np.ndarray
    Mx: np.ndarray
    Cx: np.ndarray
    residual: np.ndarray
    m: complex  # x^T M x (no conjugate)
    c: complex  # x^T C x
    hm: float  # x^H M x
    hc: float  # x^H C x
    eta: float
    h: float = np.inf  # next step size
    nb: _Point | None = None  # the nearest other eigenpair, estimated
    nb_age: int = 0  # steps since the estimate was made
    older: tuple = ()  # eigenvectors of the preceding points of the branch, newest first

    def gap_limit(self, fraction, floor) -> float:
        """Largest step that closes the gap to the estimated neighbour by ``fraction``."""
        if self.nb is None:
            return np.inf
        gap = max(abs(self.nb.omega - self.omega), floor * abs(self.omega))
        speed = abs(self.nb.tangent - self.tangent)
        return fraction * gap / speed if speed > 0 else np.inf

    @property
    def pprime(self) -> complex:
        """``x^T P'(w) x = 2 w x^T M x + i xi x^T C x``."""
        return 2 * self.omega * self.m + 1j * self.xi * self.c

    @property
    def tangent(self) -> complex:
        """``d w / d xi = -i w x^T C x / x^T P'(w) x``."""
        d = self.pprime
        return -1j * self.omega * self.c / d if d != 0 else complex(np.inf)

    @property
    def ratio(self) -> float:
        """``Re w / |w|``: 1 undamped, 0 on the imaginary axis."""
        return abs(self.omega.real) / abs(self.omega) if self.omega != 0 else 0.0

    @property
    def indicator(self) -> float:
        """``|x^T P' x| / (2 |w| x^H M x + xi x^H C x)`` in [0, 1]: 0 at an exceptional point."""
        den = 2 * abs(self.omega) * self.hm + self.xi * self.hc
        return abs(self.pprime) / den if den > 0 else 1.0

    @property
    def xi_c_estimate(self) -> float:
        """Where ``Re w`` would vanish if ``(Re w)^2`` fell linearly: ``xi - Re w / (2 Re w')``."""
        t = self.tangent
        if not np.isfinite(t) or t.real >= 0:
            return np.inf
        return self.xi - self.omega.real / (2 * t.real)


def _fold_ahead(pt: _Point, prev) -> float:
    """Where ``|x^T P' x|^2`` (linear in xi near an exceptional point) would vanish, or inf."""
    if prev is None:
        return np.inf
    a, b = abs(prev.pprime) ** 2, abs(pt.pprime) ** 2
    if not b < a:
        return np.inf
    return pt.xi + b * (pt.xi - prev.xi) / (a - b)


@dataclass
class _EP:
    """An exceptional point ``w_e = -i s`` with fold vector x and Jordan vector y (local, real).

    ``orientation`` +1: the two real (axis) branches exist for xi > xi_e (a mode
    becoming overdamped); -1: for xi < xi_e (two overdamped branches leaving
    the axis as a complex pair). With ``d = orientation (xi - xi_e)``: on the axis
    side (d > 0) ``s = s_e + sign beta sqrt(d) + g_s d``, ``x = x_e + sign beta
    sqrt(d) y``, sign = -orientation for the branch whose s decreases with xi
    ("slow"); on the complex side (d < 0) the Re w > 0 member is ``w = w_e + beta
    sqrt(-d) + g_c (-d)``, ``x = x_e + i beta sqrt(-d) y``.
    """

    xi: float
    s: float
    x: np.ndarray
    y: np.ndarray
    beta: float
    orientation: int
    g_s: float
    g_c: complex
    approach: float  # |xi_e - xi| of the point it was solved from

    @property
    def omega(self) -> complex:
        """``-i s_e``."""
        return -1j * self.s

    @property
    def reach(self) -> float:
        """|xi - xi_e| within which the expansion predicts pairs.

        There its next term is at most 1/20 of the half-distance ``beta sqrt(d)`` to
        the other branch: ``|g_c| d <= beta sqrt(d) / 20``. A pair taken from it is
        checked by its MAC with the previous pair of the same branch.
        """
        g = abs(self.g_c)
        r = (0.05 * self.beta / g) ** 2 if g > 0 else np.inf
        return float(min(r, 0.01 * self.xi))

    @property
    def reach_alone(self) -> float:
        """|xi - xi_e| within which a pair is taken from the expansion with no previous pair.

        Within :attr:`reach`, and close enough that both branches stay within
        ``1e-3 |w_e|`` of ``w_e`` (``beta sqrt(d) <= 1e-3 s``): an eigenvalue of another
        mode cannot be mistaken for them unless it is that close to the exceptional
        point itself.
        """
        return float(max(min(self.reach, (1e-3 * self.s / self.beta) ** 2), self.resolvable))

    @property
    def resolvable(self) -> float:
        """|xi - xi_e| at which the branches are ``1e-6 |w_e|`` apart.

        Closer, they are not resolved: a defective eigenvalue is determined to
        sqrt(eps) relative only.
        """
        return float((1e-6 * self.s / self.beta) ** 2)


@dataclass
class _Walker:
    """One branch followed along the grid.

    ``kind`` "complex": the eigenvalue is ``pt.omega`` (Re > 0) if ``sign`` = +1, its
    mirror ``-conj(pt.omega)`` if -1. "axis": on the imaginary axis, ``sign`` -1 for a
    branch whose s = -Im w decreases with xi (slow), +1 increasing (fast). At an
    exceptional point sign is kept with the meaning flipped: the Re > 0 member goes
    with the slow axis branch, the mirror with the fast one, in both directions.
    """

    kind: str
    sign: int
    pt: _Point | None
    prev: _Point | None = None
    ep: _EP | None = None  # located ahead, not yet passed
    tries: int = 0
    slot: str = "main"  # the family's factorization slot this branch works with
    passed: _EP | None = None  # the first exceptional point it went through (to the axis)
    index: int | None = None  # on the axis: negatives of Q just below its s (its identity)
    check: _Check | None = None  # the identity check's state (axis branches)
    left: _EP | None = None  # just passed, its expansion not yet followed out to its reach

    def value(self, pt=None) -> complex:
        """The eigenvalue this branch stands for at pt (default its current point)."""
        w = (self.pt if pt is None else pt).omega
        return -np.conj(w) if self.kind == "complex" and self.sign < 0 else w


#: Largest number of grid intervals between two identity checks of an overdamped branch.
CHECK_STRIDE = 8


@dataclass
class _Check:
    """The identity check of a branch: its last checked state and the pairs since."""

    snap: tuple  # (grid index, walker copy, its pair's step size)
    stride: int = 1  # grid intervals between checks
    pending: int = 0  # grid intervals since the last check
    seen: dict = dataclasses.field(default_factory=dict)  # grid index -> omega, unchecked
    last: tuple | None = None  # the last unchecked axis pair, the branch's count, the gap


@dataclass
class BranchResult:
    """One traced mode on the grid (problem units): its branch and, past xi_c, its partner.

    ``omega``/``eta`` (n_xi,): the traced branch and its backward errors (NaN where
    not computed); ``partner``/``partner_eta`` (n_xi,): the other overdamped branch
    after xi_c (NaN before); ``xi_c``/``omega_c``: the exceptional point (NaN if not
    reached); ``steps``, ``fallbacks``, ``exceptional_points``: the work done.
    """

    omega: np.ndarray
    eta: np.ndarray
    partner: np.ndarray
    partner_eta: np.ndarray
    xi_c: float = np.nan
    omega_c: complex = complex(np.nan, np.nan)
    steps: int = 0
    fallbacks: int = 0
    exceptional_points: int = 0
    checks: int = 0
    retraces: int = 0


class _NearEP(Exception):
    """Raised by the march when the exceptional point must be solved for; holds its state."""

    def __init__(self, pt, prev):
        super().__init__("near an exceptional point")
        self.pt, self.prev = pt, prev


class _PathBasis:
    """A real orthonormal basis V (local rows) of one traced mode's path, grown as it goes.

    The eigenvectors of one mode along its whole path in xi, through its
    exceptional point and on both overdamped branches after it, lie close to a
    space of small dimension: on the shipped N = 400 packing (1200 unknowns)
    the vectors of each traced mode of the paper's Fig. 4 have numerical rank
    50 to 110 at 1e-10 relative. The subspace corrector keeps one such basis per
    traced mode, shared by the mode and its partner branch: the eigenvectors
    Newton converged to and every expansion of the corrector are added to it, so
    that later steps find their pair in it with few solves or none.

    V is real (the real and imaginary parts of a vector are added), so that the
    projections ``P = [V^T M V, V^T C V, V^T K V]`` (3, q, q) are real
    symmetric and an axis branch's Ritz pairs lie exactly on the axis.
    ``W[j] = [v_j, M v_j, C v_j, K v_j]`` (size, 4, n_local) keeps each vector
    with its products: ``32 size`` bytes per local row (4 KiB at the default
    size 128, 4 GiB on a rank holding 1e6 rows).
    """

    def __init__(self, fam, size):
        self.fam = fam
        self.W = np.empty((size, 4, fam.rows[1] - fam.rows[0]))
        self.P = np.empty((3, size, size))
        self.q = 0

    @property
    def full(self) -> bool:
        return self.q == self.W.shape[0]

    def restart(self, vectors):
        """Empty V, then add ``vectors``."""
        self.q = 0
        for v in vectors:
            self.add(v)

    def add(self, v) -> int:
        """Add the real and imaginary parts of v, as far as they are not in span(V).

        Classical Gram-Schmidt, twice; a part whose component outside span(V) is
        below ``1e-12`` of its norm is dropped, and so is what does not fit.
        Returns the number of vectors added (0, 1 or 2).
        """
        fam, W, P = self.fam, self.W, self.P
        added = 0
        for part in (v.real, v.imag):
            q = self.q
            if q == W.shape[0]:
                break
            n0 = math.sqrt(_allsum(fam, part @ part))
            if not n0 > 0:
                continue
            u = part
            if q:
                V = W[:q, 0]
                for _ in range(2):
                    u = u - _allsum(fam, V @ u) @ V
            nu = math.sqrt(_allsum(fam, u @ u))
            if not nu > 1e-12 * n0:
                continue
            u = u / nu
            W[q, 0] = u
            W[q, 1:] = fam.apply(u.astype(complex)).real
            row = _allsum(fam, W[q, 1:] @ W[:q + 1, 0].T)  # (3, q + 1): v_q^T A V
            P[:, q, :q + 1] = row
            P[:, :q + 1, q] = row
            self.q = q + 1
            added += 1
        return added

    def coefficients(self, x):
        """``V^T x`` for a complex x (local rows; one sum over ranks)."""
        V = self.W[:self.q, 0]
        return _allsum(self.fam, V @ x.real + 1j * (V @ x.imag))

    def combine(self, y):
        """``[V y; M V y; C V y; K V y]`` (4, n_local), complex, for coefficients y."""
        q = self.q
        out = np.array([y.real, y.imag]) @ self.W[:q].reshape(q, -1)
        return (out[0] + 1j * out[1]).reshape(4, -1)

    def ritz(self, xi, z, y, axis):
        """The projected eigenpair from (z, y) by Rayleigh-functional iteration; (z, y).

        ``y <- Pp(z)^-1 Pp'(z) y`` with ``Pp(z) = z^2 Mp + i z xi Cp - Kp``, then z
        the root nearest z of ``y^T Pp(z) y = 0``: inverse iteration with the
        Rayleigh shift, locally cubic for a complex-symmetric family. Up to 8
        iterations, until z moves by less than ``1e-8 |z|`` (the next move would be
        below roundoff). On the axis (``axis``) in real arithmetic with ``z = -i s``.
        The pair is checked by the caller, with the full residual.
        """
        q = self.q
        Mp, Cp, Kp = self.P[:, :q, :q]
        if axis:
            y = np.ascontiguousarray(y.real)
        for _ in range(8):
            if axis:  # P(-i s) = -s^2 M + s xi C - K, P'(-i s) y = i (xi C - 2 s M) y
                s = -z.imag
                _, _, v, info = _dgesv((-s * s) * Mp + (s * xi) * Cp - Kp,
                                       (xi * Cp - (2 * s) * Mp) @ y)
            else:
                _, _, v, info = _zgesv((z * z) * Mp + (1j * z * xi) * Cp - Kp,
                                       (2 * z) * (Mp @ y) + (1j * xi) * (Cp @ y))
            if info != 0 or not np.all(np.isfinite(v)):
                break  # Pp(z) exactly singular: (z, y) as they are, the caller checks them
            y = v / np.linalg.norm(v)
            w = rayleigh_root(complex(y @ Mp @ y), complex(xi * (y @ Cp @ y)),
                              complex(y @ Kp @ y), complex(z))
            if axis:
                w = 1j * w.imag
            moved = abs(w - z)
            z = w
            if moved <= 1e-8 * abs(z):
                break
        return z, y


class ModeTracer:
    """Continuation of single modes of one family (see the module docstring).

    Parameters
    ----------
    family : SparseFamily or DenseFamily
    settings : TraceSettings

    Collective on the family's communicator.
    """

    def __init__(self, family, settings: TraceSettings):
        self.fam = family
        self.cfg = settings
        self._pep = None
        self._u0 = None
        self._basis = None  # the path basis of the mode being traced (sparse families)
        self.steps = 0
        self.fallbacks = 0
        self.folds = 0
        self.checks = 0  # inertia counts of the axis identity check
        self.retraces = 0  # failed checks (and branches lost on the axis) traced again
        self._size_warned = False

    # ================================================================ pairs
    def _evaluate(self, xi, x, guess, axis=False, fixed=False) -> _Point:
        """The pair (w, x) at xi with its residual and backward error.

        w is the Rayleigh root nearest ``guess`` (``guess`` itself if ``fixed``).
        """
        return self._pair(xi, x, self.fam.apply(x), guess, axis, fixed)

    def _pair(self, xi, x, A, guess, axis=False, fixed=False) -> _Point:
        """:meth:`_evaluate` with the products ``A = [M x; C x; K x]`` (3, n_local) given."""
        fam = self.fam
        x = np.asarray(x, complex)
        # x^T M x, x^T C x, x^T K x, x^H M x, x^H C x, x^H x: one sum over ranks
        s = _allsum(fam, _pair_sums(A, x))
        xx = s[5].real
        nx = math.sqrt(xx) if xx > 0 else 0.0
        if not (nx > 0 and math.isfinite(nx)):
            raise SolveFailure("the vector vanished")
        x, A = x / nx, A / nx
        m, c, k = complex(s[0]) / xx, complex(s[1]) / xx, complex(s[2]) / xx
        hm, hc = s[3].real / xx, s[4].real / xx
        w = complex(guess) if fixed else rayleigh_root(m, xi * c, k, complex(guess))
        if axis:
            w = 1j * w.imag
        r, rr = _residual(A, w * w, 1j * w * xi)
        rn = math.sqrt(_allsum(fam, rr))
        eta = float(rn / fam.weight(w, xi))
        return _Point(xi=float(xi), omega=complex(w), x=x, Mx=A[0], Cx=A[1], residual=r, m=m,
                      c=c, hm=float(hm), hc=float(hc), eta=eta)

    def _mac(self, a: _Point, b: _Point) -> float:
        """Complex-symmetric MAC of two pairs (1 for a pair with itself, 0 for distinct)."""
        xm, xc = self.fam.sums(np.dot(a.x, b.Mx), np.dot(a.x, b.Cx))
        num = (a.omega + b.omega) * xm + 1j * 0.5 * (a.xi + b.xi) * xc
        den = abs(a.pprime) * abs(b.pprime)
        if den == 0:
            return 0.0
        return float(abs(num) ** 2 / den)

    def _normalize(self, cvec, x):
        d = self.fam.sums(np.dot(cvec, x))[0]
        if d == 0 or not np.isfinite(d):
            raise SolveFailure("the vector is orthogonal to the normalization")
        return x / d

    # ============================================================ corrector
    def _correct(self, xi, omega, x, cvec, accept, axis=False, space=None, gap=None):
        """The pair at xi near the prediction (omega, x); (point, None) or (None, why).

        With ``space`` (eigenvectors of the preceding points of the branch, from
        which an empty or full path basis starts again) and ``gap`` (the distance
        to the estimated neighbour) the subspace corrector (:meth:`_subspace`, on
        the mode's path basis) is tried first with the factorization in use; if it
        does not reach the backward error with an accepted pair, Newton on the
        bordered system (a new factorization at its first iteration) takes over
        from the best accepted pair it found, or from the prediction. A pair
        Newton accepts goes into the path basis.
        """
        cfg, fam = self.cfg, self.fam
        best = None
        if space is not None and gap is not None and fam.shift is not None:
            try:
                done, best = self._subspace(xi, omega, x, cvec, accept, axis, space, gap)
            except SolveFailure as exc:
                log.debug("subspace corrector at xi = %.6g: %s", xi, exc)
                done = None
            if done is not None:
                return done, None
        try:
            if best is not None:
                cur = best
            else:
                x = self._normalize(cvec, np.asarray(x, complex))
                if axis:
                    x = x.real.astype(complex)
                cur = self._evaluate(xi, x, omega, axis)
            fresh_next = True
            sigma = None
            for _ in range(cfg.max_newton + 1):
                if cur.eta <= cfg.eta_target:
                    why = accept(cur)
                    if why is None and self._basis is not None:
                        self._basis.add(cur.x)  # Newton's pair: into the path basis (if room)
                    return (cur, None) if why is None else (None, why)
                fresh = fresh_next or sigma is None
                if fresh:
                    sigma = self._factor(cur.omega, xi)
                    v = fam.solve((2 * sigma) * cur.Mx + (1j * xi) * cur.Cx)
                else:
                    v = cur.x - fam.solve(cur.residual)
                v = self._normalize(cvec, v)
                if axis:
                    v = v.real.astype(complex)
                guess = cur.omega
                new = self._evaluate(xi, v, guess, axis)
                rate = new.eta / cur.eta if cur.eta > 0 else 0.0
                if not np.isfinite(new.eta):
                    return None, "newton"
                if fresh and rate > 0.5:
                    return None, "newton"  # no contraction from a new factorization
                fresh_next = rate > (0.1 if fresh else cfg.reuse_rate)
                cur = new
            return None, "newton"
        except SolveFailure as exc:
            log.debug("corrector at xi = %.6g: %s", xi, exc)
            return None, "newton"

    def _subspace(self, xi, omega_p, x_p, cvec, accept, axis, space, gap):
        """Rayleigh-Ritz corrector on the mode's path basis, with the factorization in use.

        On the path basis V (:class:`_PathBasis`; restarted from the eigenvectors
        ``space`` of the preceding points when it is empty or full) the
        projection of the family, ``z^2 V^T M V + i z xi V^T C V - V^T K V``, is
        solved for the pair nearest the prediction (:meth:`_PathBasis.ritz`,
        started from omega_p and the coefficients of x_p); it gives the Ritz pair
        ``(z, V y)``, for which ``x^T P(z) x = 0`` (z is its Rayleigh root, as in
        Newton). Until that pair reaches the backward error, V is expanded by
        ``P(sigma)^-1 r`` (r its residual, sigma the shift of the factorization in
        use, at an earlier point): residual inverse iteration accelerated by the
        subspace, so that eigenvalues near sigma that pull a plain iteration away
        are resolved in V instead. The expansions stay in V for the later steps.
        It stops after ``subspace_max`` expansions, or when an expansion reduces
        the backward error by less than ``subspace_rate`` (the factorization has
        gone stale). A pair farther than ``gap / 2`` from the prediction (``gap``:
        the distance from the preceding point to its estimated neighbour) is
        never taken.

        Returns
        -------
        (point, best): the converged pair if it passes ``accept`` (else None), and
        the accepted pair of least backward error seen (None if none).
        """
        fam, cfg, basis = self.fam, self.cfg, self._basis
        if basis.q == 0 or basis.full:
            basis.restart(space)
        y = basis.coefficients(x_p)
        z = omega_p
        best, prev = None, None
        for it in range(cfg.subspace_max + 1):
            z, y = basis.ritz(xi, z, y, axis)
            U = basis.combine(y)  # the Ritz vector u and M u, C u, K u
            d = fam.sums(np.dot(cvec, U[0]))[0]
            if d == 0 or not np.isfinite(d):
                break
            U = U / d
            if axis:
                U = U.real.astype(complex)
            cur = self._pair(xi, U[0], U[1:], z, axis)
            if not np.isfinite(cur.eta):
                break
            # the identity of the pair: as for Newton, whose basin it is, the step
            # control keeps the prediction within a tenth of the neighbour distance of
            # the branch; a Ritz pair farther than half of it is not taken
            ok = abs(cur.omega - omega_p) <= 0.5 * gap and accept(cur) is None
            if cur.eta <= cfg.eta_target:
                return (cur if ok else None), None
            if ok and (best is None or cur.eta < best.eta):
                best = cur
            if it == cfg.subspace_max or (prev is not None and cur.eta > cfg.subspace_rate * prev):
                break
            prev = cur.eta
            t = fam.solve(cur.residual)
            if basis.full:  # start again from the preceding points and this pair
                basis.restart((*space, cur.x))
                y, z, prev = basis.coefficients(cur.x), cur.omega, None
            added = basis.add(t)
            if not added:
                break
            y = np.concatenate([y, np.zeros(added)])
        return None, best

    def _factor(self, omega, xi):
        """Factorize P(omega, xi); an omega exact to roundoff (a zero pivot) is moved off."""
        try:
            self.fam.factor(omega, xi)
            return omega
        except SolveFailure:
            moved = omega * (1 + 64 * _EPS * (1 - 1j))
            self.fam.factor(moved, xi)
            return moved

    def _factor_at(self, pt: _Point):
        """Factorize P at the pair itself, off its eigenvalue by 1e-8 (not singular)."""
        return self._factor(pt.omega * (1 + 1e-8), pt.xi)

    # ============================================================ predictor
    def _predict(self, pt: _Point, prev, xi_new):
        h = xi_new - pt.xi
        t = pt.tangent
        w = pt.omega + h * t
        x = pt.x
        if prev is not None:
            hp = pt.xi - prev.xi
            w = w + 0.5 * h * h * (t - prev.tangent) / hp
            xp = self._normalize(np.conj(pt.x), prev.x)
            x = pt.x + (h / hp) * (pt.x - xp)
        return w, x

    def _identity(self, ref: _Point, axis):
        cfg = self.cfg

        def accept(new: _Point):
            if axis:
                if new.omega.imag >= 0:
                    return "axis-sign"
            elif new.omega.real <= 1e-8 * abs(new.omega):
                return "overshoot"  # on the axis, or the mirror image
            if self._mac(ref, new) < cfg.mac_min:
                return "identity"
            return None

        return accept

    # ============================================================= fallback
    def _fallback(self, xi, omega_p, ref_x, accept, axis=False, ref=None):
        """Eigensolver at xi, shift at the prediction, initial space ref_x; polished pair.

        Of the candidates that pass ``accept``, the one with the largest MAC with
        ``ref`` (if given), else the one nearest the prediction, is polished by
        the corrector. None if nothing qualifies.
        """
        from ..modes import PEPSolver

        self.fallbacks += 1
        problem = self.fam.qep(xi)
        if self._pep is None:
            self._pep = PEPSolver(problem, options_prefix=OPTIONS_PREFIX)
        else:
            self._pep.set_problem(problem)
        v = self.fam.vec(ref_x)
        try:
            w, X = self._pep.solve(complex(omega_p), self.cfg.fallback_nev,
                                   tol=max(self.cfg.eta_target, 1e-14), initial_space=[v])
        except (ConvergenceError, InputError) as exc:
            log.info("eigensolver fallback at xi = %.6g failed: %s", xi, exc)
            return None
        finally:
            v.destroy()
        cvec = np.conj(ref_x)
        best, best_score = None, -np.inf
        for j in np.argsort(np.abs(w - omega_p), kind="stable"):
            try:
                cand = self._evaluate(xi, self._normalize(cvec, X[:, j]), w[j], axis)
            except SolveFailure:
                continue
            if accept(cand) is not None:
                continue
            score = self._mac(ref, cand) if ref is not None else -abs(w[j] - omega_p)
            if score > best_score:
                best, best_score = cand, score
        if best is None:
            return None
        new, _ = self._correct(xi, best.omega, best.x, cvec, accept, axis)
        return new

    # ================================================================ march
    def _start(self, omega0, x0):
        cvec = np.conj(x0) / self.fam.sums(np.vdot(x0, x0).real)[0].real
        pt, _ = self._correct(0.0, complex(omega0), x0, cvec, lambda p: None)
        if pt is None:
            raise ConvergenceError(f"the undamped mode at omega_0 = "
                                   f"{omega0 * self.fam.frequency_unit:.6g} rad/s could not "
                                   "be refined to the backward error asked")
        t = pt.tangent
        pt.h = 0.02 * abs(pt.omega) / abs(t) if t != 0 and np.isfinite(t) else np.inf
        try:
            self.fam.factor(pt.omega * (1 + 1e-8), 0.0)
            pt.nb = self._neighbour(pt, None)
        except SolveFailure:
            pt.nb = None
        return pt

    def _start_vector(self):
        """A fixed pseudo-random unit vector (local rows, the same for any layout)."""
        if self._u0 is None:
            fam = self.fam
            r0, r1 = fam.rows
            u = np.random.default_rng(fam.n).standard_normal(fam.n)
            self._u0 = (u[r0:r1] / np.linalg.norm(u)).astype(complex)
        return self._u0

    def _neighbour(self, pt: _Point, seed):
        """The eigenpair nearest pt besides pt itself, estimated; a _Point or None.

        Arnoldi with the factorization in use (shift sigma near pt.omega) on
        ``S u = P(sigma)^-1 P'(sigma) u`` (whose dominant eigenvalues are
        ``-1 / (w_j - sigma)`` for the eigenvalues w_j nearest sigma), the component
        along x removed before and after each product (oblique projector
        ``x x^T P'(w) / x^T P'(w) x``), started from the previous estimate plus a
        fixed pseudo-random vector (the same on every rank and layout); then
        Rayleigh-Ritz of P on the Krylov space (a small quadratic eigenproblem).
        The Ritz pair nearest pt.omega is the estimate. ``krylov`` solves, no
        factorization (with ``neighbour_fresh``: one first, at the pair, unless the one
        in use is there already).
        """
        fam = self.fam
        if pt.indicator < self.cfg.ep_ratio:
            return None  # near an exceptional point the neighbour is the partner branch
        if self.cfg.neighbour_fresh and (
                fam.shift is None or abs(fam.shift - pt.omega) > 1e-6 * abs(pt.omega)):
            try:  # shift-invert about the pair itself
                self._factor_at(pt)
            except SolveFailure:
                return None
        if fam.shift is None:
            return None
        sigma, xi, w = fam.shift, pt.xi, pt.omega
        u = self._start_vector() if seed is None else self._start_vector() + seed.x
        k = self.cfg.krylov
        # x^T P'(w) v = (P'(w) x) . v (P' symmetric): the projector's coefficient is one
        # dot product with q = P'(w) x / x^T P'(w) x; P'(sigma) x is common to every step
        qx = ((2 * w) * pt.Mx + (1j * xi) * pt.Cx) / pt.pprime
        coef = np.array([2 * sigma, 1j * xi])  # P'(sigma) = coef . [M; C]
        px = coef @ np.array([pt.Mx, pt.Cx])
        try:
            if fam.kind == "dense":  # the same loop, compiled
                V, (Mp, Cp, Kp) = fam.deflated_krylov(u, pt.x, qx, px, coef, k)
            else:
                V, (Mp, Cp, Kp) = self._krylov(u, pt.x, qx, px, coef, k)
            if V.shape[1] == 0:
                return None
            found, z, y, m, c = _nearest_ritz(Mp, Cp, Kp, xi, w)
        except (SolveFailure, np.linalg.LinAlgError, sla.LinAlgError, ValueError):
            return None
        if not found:
            return None
        x = V @ y
        nx2 = float(np.real(_allsum(fam, np.vdot(x, x))))
        if not nx2 > 0:
            return None
        # x^T M x = y^T Mp y and x^T C x = y^T Cp y: the Ritz pair's tangent needs no product
        return _Point(xi=xi, omega=complex(z), x=x / np.sqrt(nx2), Mx=None, Cx=None,
                      residual=None, m=complex(m) / nx2, c=complex(c) / nx2,
                      hm=np.nan, hc=np.nan, eta=np.nan)

    def _krylov(self, u, x, qx, px, coef, k):
        """The Krylov space of :meth:`_neighbour`: V (n_local, q), q <= k, and V^T [M, C, K] V.

        ``k`` times ``v = P(sigma)^-1 (coef . [M u; C u] - (qx . u) px)`` with the
        factorization in use, ``v <- v - (qx . v) x``, classical Gram-Schmidt twice,
        ``u = v / |v|``; it stops early when less than 1e-10 of v is new.
        (``DenseFamily.deflated_krylov`` is the same loop compiled.)
        """
        fam = self.fam
        W = np.empty((4, len(u), k), complex)  # the Krylov vectors V and M V, C V, K V
        V = W[0]
        q = k
        for j in range(k):
            a = fam.sums(np.dot(qx, u))[0]
            if j:  # u = V[:, j - 1]: its products are kept for the projection
                A = fam.apply(u)
                W[1:, :, j - 1] = A
            else:
                A = fam.apply_mc(u)
            # P(sigma)^-1 P'(sigma) (u - a x), then its component along x removed
            v = fam.solve(coef @ A[:2] - a * px)
            v0 = math.sqrt(_allsum(fam, np.vdot(v, v).real))
            v = v - fam.sums(np.dot(qx, v))[0] * x
            if j:
                B = V[:, :j]
                for _ in range(2):  # classical Gram-Schmidt, twice
                    v = v - B @ _allsum(fam, B.T @ v.conj()).conj()
            nv = math.sqrt(_allsum(fam, np.vdot(v, v).real))
            if not nv > 1e-10 * v0:  # nothing new: the space is invariant (or v vanished)
                q = j
                break
            u = V[:, j] = v / nv
        if q == k:
            W[1:, :, k - 1] = fam.apply(V[:, k - 1])
        W = W[:, :, :q]
        return W[0], _allsum(fam, np.matmul(W[0].T[None], W[1:]))

    def _adapt(self, new: _Point, old: _Point, h, omega_p, order):
        """Next step size from the predictor error just seen.

        It aims at ``predictor_tol |w|`` and at most a tenth of the distance to the
        nearest other eigenvalue (estimated at the previous point).
        """
        err = abs(new.omega - omega_p)
        want = self.cfg.predictor_tol * abs(new.omega)
        if old.nb is not None:
            want = min(want, 0.1 * max(abs(old.nb.omega - old.omega),
                                       self.cfg.gap_floor * abs(old.omega)))
        f = 4.0 if err == 0 else (want / err) ** (1.0 / (order + 1))
        base = old.h if np.isfinite(old.h) else h
        new.h = float(min(max(h * f, 0.3 * h), 2 * max(h, base)))

    def _march(self, pt: _Point, prev, g, axis=False, threshold=None, xi_e=None):
        """Steps from pt to xi = g; returns (point at g, previous point).

        ``threshold``: raise _NearEP when an exceptional point is ahead and close
        (``Re w / |w|`` resp. the axis indicator below it); ``xi_e``: the one ahead
        is known, steps stay below it.
        """
        cfg = self.cfg
        cuts = 0
        while pt.xi < g:
            ahead = xi_e
            if ahead is None:
                ahead = _fold_ahead(pt, prev) if axis else pt.xi_c_estimate
                closeness = pt.indicator if axis else pt.ratio
                if threshold is not None and np.isfinite(ahead) and closeness < threshold:
                    raise _NearEP(pt, prev)
                near_fold = np.isfinite(ahead) and threshold is not None and \
                    closeness < 4 * threshold
            else:
                near_fold = True
            remaining = g - pt.xi
            h = min(pt.h, pt.gap_limit(cfg.gap_fraction, cfg.gap_floor), remaining)
            if remaining <= 1.25 * h:
                h = remaining
            if ahead < pt.xi + 2 * h:  # approach an exceptional point geometrically
                h = min(h, 0.5 * (ahead - pt.xi))
            xi_new = pt.xi + h if h < remaining else g
            omega_p, x_p = self._predict(pt, prev, xi_new)
            if axis:
                omega_p = 1j * omega_p.imag
            accept = self._identity(pt, axis)
            lus = self.fam.factorizations
            # the subspace corrector where a factorization is worth saving, and only with
            # a neighbour estimate (the distance that guards the branch's identity)
            subspace = self._basis is not None and pt.nb is not None
            new, why = self._correct(xi_new, omega_p, x_p, np.conj(pt.x), accept, axis,
                                     space=(pt.x, *pt.older) if subspace else None,
                                     gap=abs(pt.nb.omega - pt.omega) if subspace else None)
            if new is None and why == "newton" and not near_fold:
                # Newton failed: ask the eigensolver; a failed identity test (the vector
                # turned too far, or the pair left its side) is answered by a shorter step
                new = self._fallback(xi_new, omega_p, pt.x, accept, axis, ref=pt)
            if new is None:
                cuts += 1
                pt.h = h / 4
                if cuts > cfg.max_cuts or pt.h <= 1e-12 * max(pt.xi, h):
                    raise ConvergenceError(
                        f"continuation stalled at xi = {self._si_xi(pt.xi):.6g} s, omega = "
                        f"{pt.omega * self.fam.frequency_unit:.6g} rad/s ({why}): no step "
                        f"down to {pt.h / max(pt.xi, h):.1e} relative was accepted")
                continue
            cuts = 0
            self.steps += 1
            self._adapt(new, pt, h, omega_p, 1 if prev is None else 2)
            new.older = (pt.x, *pt.older)[:cfg.history - 1]
            if self.fam.factorizations > lus or pt.nb is None or \
                    pt.nb_age + 1 >= cfg.neighbour_every:
                new.nb = self._neighbour(new, pt.nb)
            else:  # carry the estimate along its tangent
                new.nb, new.nb_age = _carried(pt.nb, h), pt.nb_age + 1
            prev, pt = pt, new
        return pt, prev

    def _si_xi(self, xi):
        return xi / self.fam.frequency_unit

    # ==================================================== exceptional point
    def _fold(self, pt: _Point, estimate, orientation, member):
        """Newton on the exceptional-point system from pt; an _EP, or None.

        ``orientation`` +1 when pt is a complex pair heading for the axis, -1 when it
        is an axis pair whose branch meets another (see :class:`_EP`); ``member``
        ("complex", "slow", "fast") is pt's branch.
        """
        fam = self.fam
        self.folds += 1
        if orientation > 0:
            xx = fam.sums(np.dot(pt.x, pt.x))[0]
            x = (pt.x * np.exp(-0.5j * np.angle(xx))).real
        else:
            x = pt.x.real.copy()
        s = -pt.omega.imag
        span = max(pt.xi, 1e-300)
        xi = float(np.clip(estimate, pt.xi, pt.xi + 0.5 * span)) if np.isfinite(estimate) \
            else pt.xi
        c = x / fam.sums(np.dot(x, x))[0].real
        c_full = fam.gather(c)
        prev_size = np.inf
        converged = False
        try:
            for it in range(30):
                Mx, Cx, Kx = (a.real for a in fam.apply(x.astype(complex)))
                Dx = xi * Cx - 2 * s * Mx
                Qx = -s * s * Mx + s * xi * Cx - Kx
                xMx, xCx, xDx, cx, xn = (v.real for v in fam.sums(
                    np.dot(x, Mx), np.dot(x, Cx), np.dot(x, Dx), np.dot(c, x), np.dot(x, x)))
                rows = np.vstack([2 * fam.gather(Dx), c_full])
                corner = [[-2 * xMx, xCx], [0.0, 0.0]]
                dz, db = fam.fold_solve(s, xi, np.column_stack([Dx, s * Cx]), rows, corner,
                                        -Qx, [-xDx, -(cx - 1)])
                dxn = np.sqrt(fam.sums(np.dot(dz, dz))[0].real / xn)
                size = max(abs(db[0]) / s, abs(db[1]) / xi, dxn)
                x, s, xi = x + dz, s + db[0], xi + db[1]
                if not (np.isfinite(size) and s > 0 and xi > 0):
                    return None
                if size <= 1e-13 or (size <= 1e-8 and size >= 0.25 * prev_size):
                    converged = True  # quadratic convergence ended at roundoff level
                    break
                if it >= 6 and size > 0.5 * prev_size:
                    return None  # no quadratic convergence: not a regular fold here
                prev_size = size
            if not converged:
                return None
            # the Jordan vector y (Q y = -D x, c^T y = 0) and xi'' from one more solve
            Mx, Cx, Kx = (a.real for a in fam.apply(x.astype(complex)))
            Dx = xi * Cx - 2 * s * Mx
            xMx, xCx, xn = (v.real for v in fam.sums(np.dot(x, Mx), np.dot(x, Cx),
                                                     np.dot(x, x)))
            zx, zb = fam.fold_solve(s, xi, np.column_stack([Dx, s * Cx]),
                                    np.vstack([2 * fam.gather(Dx), c_full]),
                                    [[-2 * xMx, xCx], [0.0, 0.0]], np.zeros_like(x),
                                    [1.0, 0.0])
        except SolveFailure as exc:
            log.info("exceptional-point Newton failed: %s", exc)
            return None
        z_s = zb[0]
        if z_s == 0 or xCx <= 0:
            return None
        xi2 = -1.0 / (z_s * s * xCx)
        if not xi2 * orientation > 0:
            return None  # the real branches open the other way: not the point ahead
        nx = np.sqrt(xn)
        x, y = x / nx, (zx / z_s) / nx
        beta = float(np.sqrt(2.0 / abs(xi2)))
        delta = xi - pt.xi
        we = -1j * s
        if delta < -1e-9 * xi or \
                abs(pt.omega - we) > 3 * beta * np.sqrt(max(delta, 0.0)) + 1e-6 * s:
            return None  # not the point this branch is heading for
        g_c, g_s = 0j, 0.0
        # the next coefficient from pt, unless pt is so close that its own error
        # (sqrt(eps) relative at an exceptional point) would swamp it
        if delta > 1e-6 * xi:
            if orientation > 0:
                g_c = (pt.omega - we - beta * np.sqrt(delta)) / delta
                g_s = g_c.imag
            else:
                sgn = -orientation if member == "slow" else orientation
                g_s = (-pt.omega.imag - s - sgn * beta * np.sqrt(delta)) / delta
                g_c = 1j * g_s
        return _EP(xi=float(xi), s=float(s), x=x, y=y, beta=beta, orientation=orientation,
                   g_s=float(g_s), g_c=complex(g_c), approach=max(delta, 0.0))

    def _near(self, ep: _EP, xi, member, ref=None, required=True):
        """A pair near the exceptional point by its expansion (member: complex, slow, fast).

        With ``ref`` (a pair of the same branch) the result must also pass the MAC test
        against it. Not ``required``: None if the corrector fails (no eigensolver).
        Where neither the corrector nor (``required``) the eigensolver gives a pair
        within a quarter of the two members' distance of the expansion's (so close to
        the exceptional point that the two are not told apart: a grid point a few
        ulps from it), the expansion's own pair is taken if it meets the backward
        error (and the MAC test).
        """
        d = ep.orientation * (xi - ep.xi)
        if member == "complex":
            r = np.sqrt(max(-d, 0.0))
            omega_p = ep.omega + ep.beta * r + ep.g_c * max(-d, 0.0)
            x_p = ep.x + 1j * ep.beta * r * ep.y
        else:
            r = np.sqrt(max(d, 0.0))
            sgn = -ep.orientation if member == "slow" else ep.orientation
            omega_p = -1j * (ep.s + sgn * ep.beta * r + ep.g_s * max(d, 0.0))
            x_p = ep.x + sgn * ep.beta * r * ep.y
        sep = ep.beta * r
        axis = member != "complex"
        x_p = np.asarray(x_p, complex)
        cvec = np.conj(x_p) / self.fam.sums(np.vdot(x_p, x_p).real)[0].real

        def accept(new: _Point):
            if not axis and new.omega.real <= 0:
                return "overshoot"
            if abs(new.omega - omega_p) > 0.25 * sep:
                return "identity"
            if ref is not None and self._mac(ref, new) < self.cfg.mac_min:
                return "identity"
            return None

        # checked against a pair of its branch (a rung out along the expansion), the
        # subspace corrector may take it with the factorization in use; the identity
        # test is accept's (within a quarter of the branches' distance, MAC with ref)
        use = self._basis is not None and ref is not None
        new, why = self._correct(xi, omega_p, x_p, cvec, accept, axis,
                                 space=(x_p, ref.x) if use else None,
                                 gap=np.inf if use else None)
        if new is None and required:
            new = self._fallback(xi, omega_p, x_p, accept, axis)
        if new is None:
            own = self._evaluate(xi, x_p, omega_p, axis, fixed=True)
            if own.eta <= self.cfg.eta_target and accept(own) is None:
                new = own
        if new is None and not required:
            return None
        if new is None:
            raise ConvergenceError(
                f"no eigenpair found near the exceptional point at xi = "
                f"{self._si_xi(xi):.6g} s (xi_e = {self._si_xi(ep.xi):.6g} s, omega_e = "
                f"{ep.omega * self.fam.frequency_unit:.6g} rad/s, {member} branch)")
        new.h = max(abs(d), 1e-12 * ep.xi)
        new.nb = self._neighbour(new, None)
        return new

    # ================================================================= walk
    @staticmethod
    def _member(w: _Walker) -> str:
        if w.kind == "complex":
            return "complex"
        return "slow" if w.sign > 0 else "fast"

    def _walk(self, w: _Walker, g):
        """Advance the branch to xi = g through any exceptional point.

        Returns (pair at g, the first exceptional point reached or passed in this
        call whose axis branches lie beyond it, or None).
        """
        reached = None
        self.fam.select(w.slot)
        while True:
            ep = w.ep
            if ep is not None:
                snap = 16 * _EPS * ep.xi
                if g < ep.xi - snap:  # still before it
                    d = ep.xi - g
                    near = None
                    if d <= ep.reach_alone:
                        near = self._near(ep, g, self._member(w))
                    elif d <= ep.reach and w.pt is not None:
                        near = self._near(ep, g, self._member(w), ref=w.pt, required=False)
                    if near is not None:
                        w.pt, w.prev = near, None
                    else:
                        w.pt, w.prev = self._march(w.pt, w.prev, g, axis=w.kind == "axis",
                                                   xi_e=ep.xi)
                    return w.pt, reached
                if ep.orientation > 0 and reached is None:
                    reached = ep
                    if w.passed is None:
                        w.passed = ep
                if abs(g - ep.xi) <= snap:  # on it: the double eigenvalue
                    return self._evaluate(g, ep.x.astype(complex), ep.omega, axis=True,
                                          fixed=True), reached
                w.kind = "axis" if w.kind == "complex" else "complex"
                member = self._member(w)
                d = min(g - ep.xi, ep.reach_alone)
                w.pt, w.prev, w.ep, w.tries = self._near(ep, ep.xi + d, member), None, None, 0
                w.left = ep
                self._out(w, g)
                # the branch's identity on the axis, from a pair the expansion vouches for
                # (its distance to the other branch there is 2 beta sqrt(xi - xi_e))
                w.index = None
                if w.kind == "axis" and self._checking:
                    w.index = self._index(w.pt, 2 * ep.beta * math.sqrt(w.pt.xi - ep.xi))
                    if w.index is None:
                        log.info("identity count unresolved where the branch enters the "
                                 "axis at xi = %.6g; taken at a later grid point", w.pt.xi)
                continue
            if w.pt.xi >= g:
                return w.pt, reached
            if w.left is not None:  # a grid point just past an exceptional point came first
                self._out(w, g)
                if w.pt.xi >= g:
                    return w.pt, reached
            axis = w.kind == "axis"
            try:
                w.pt, w.prev = self._march(w.pt, w.prev, g, axis=axis,
                                           threshold=self.cfg.ep_ratio / 4 ** w.tries)
                return w.pt, reached
            except _NearEP as near:
                w.pt, w.prev = near.pt, near.prev
                estimate = _fold_ahead(w.pt, w.prev) if axis else w.pt.xi_c_estimate
                ep = self._fold(w.pt, estimate, -1 if axis else 1, self._member(w))
                if ep is None:
                    w.tries += 1
                    if w.tries > 3:
                        raise ConvergenceError(
                            f"an exceptional point ahead of xi = {self._si_xi(w.pt.xi):.6g} s "
                            f"(omega = {w.value() * self.fam.frequency_unit:.6g} rad/s) could "
                            "not be located: Newton on its conditions failed") from None
                    continue
                w.ep = ep

    def _out(self, w: _Walker, g):
        """Out along the expansion of the exceptional point ``w.left`` towards xi = g.

        From the branch's pair (taken from the expansion), in steps of 8 in
        ``xi - xi_e``, each pair checked against the last, up to g or the expansion's
        reach; where a pair fails (another eigenvalue close by) the march takes over.
        A grid point just past the exceptional point stops this short of the reach:
        ``w.left`` is kept, and the next call goes on from there, so that no march
        starts from a pair all but defective (whose tangent grows as
        ``|xi - xi_e|^(-1/2)``, and whose steps would have to grow from that distance).
        """
        ep, member = w.left, self._member(w)
        d = w.pt.xi - ep.xi
        while d < min(g - ep.xi, ep.reach):
            d = min(8 * d, g - ep.xi, ep.reach)
            rung = self._near(ep, ep.xi + d, member, ref=w.pt, required=False)
            if rung is None:
                w.left = None
                return
            w.pt = rung
        if d >= ep.reach:
            w.left = None

    # ============================================================= identity
    @property
    def _checking(self) -> bool:
        """Whether the identity of the overdamped branches is checked.

        ``axis_index``, and a problem of at most ``INERTIA_MAX`` unknowns: a count is a
        serial sparse LDL^T on rank 0, whose time grows about as n^2 (several seconds
        at 3e4 unknowns); above that a ContinuationWarning says once that it is not.
        """
        if not self.cfg.axis_index:
            return False
        if self.fam.n > INERTIA_MAX:
            if not self._size_warned:
                self._size_warned = True
                warnings.warn(
                    f"the identity of the overdamped branches is not checked: the inertia "
                    f"count (a serial sparse LDL^T) is limited to {INERTIA_MAX} unknowns, the "
                    f"problem has {self.fam.n}; past xi_c, crowded overdamped branches may "
                    "be traced onto a neighbour", ContinuationWarning, stacklevel=4)
            return False
        return True

    def _index(self, pt: _Point, gap=np.inf):
        """Negatives of ``Q(s - e, xi)`` for the axis pair ``pt`` (w = -i s); None if unresolved.

        ``e`` is ``1e-7 s``, or a quarter of the distance to the nearest other
        eigenvalue (``gap``, or the estimated neighbour's) if that is less, but at
        least 16 times the pair's error bound ``|r| / |x^T P' x|``; unresolved when that
        is not below half the distance.
        """
        s = -pt.omega.imag
        if pt.nb is not None:
            gap = min(gap, abs(pt.nb.omega - pt.omega))
        d = abs(pt.pprime)
        err = pt.eta * self.fam.weight(pt.omega, pt.xi) / d if d > 0 else np.inf
        e = max(min(1e-7 * s, 0.25 * gap), 16 * err)
        if not (e < 0.5 * gap and e < s):
            return None
        self.checks += 1
        try:
            return self.fam.negatives(s - e, pt.xi)
        except SolveFailure as exc:
            log.info("no identity count at xi = %.6g: %s", pt.xi, exc)
            return None

    @staticmethod
    def _gap(w: _Walker, pt: _Point) -> float:
        """Distance from pt to the other branch of the exceptional point ahead or just left.

        inf if there is none. ``w.left`` (a grid point a few ulps past it came first) is
        as close: without it the count of such a pair would be taken with an offset
        wider than the two branches' distance.
        """
        ep = w.ep if w.ep is not None else w.left
        return 2 * ep.beta * math.sqrt(abs(ep.xi - pt.xi)) if ep is not None else np.inf

    def _snapshot(self, w: _Walker, i):
        """The walker's state at grid point i, from which an interval can be traced again."""
        return i, dataclasses.replace(w), (None if w.pt is None else w.pt.h)

    def _advance(self, w: _Walker, grid, i, record):
        """:meth:`_walk` to ``grid[i]`` with the identity check of an overdamped branch.

        ``record(j, pair)`` stores the pair of grid point j (``pair`` None: NaN); it is
        called for i, and again for the grid points a retrace settles anew. Returns
        the exceptional point that took the branch to the axis in this call, if any.

        Why the count (:meth:`_index`) identifies an axis branch, and when it may
        change: the module docstring, "Identity on the axis". The count is taken
        where the branch enters the axis (:meth:`_walk`), then at grid points
        ``stride`` apart, the stride doubling after each passed check up to
        ``CHECK_STRIDE``, at the last grid point, and before the branch leaves the
        axis. A failed check, or a branch lost on the axis between checks, traces
        the intervals since the last passed check again (:meth:`_retrace`).
        """
        if w.check is None:  # a new walker: an interval is traced again from its start
            w.check = _Check(self._snapshot(w, i - 1))
        chk = w.check
        axis = w.kind == "axis" and w.index is not None and self._checking
        try:
            pair, ep = self._walk(w, grid[i])
        except ConvergenceError:
            if not axis:
                raise
            log.info("the overdamped branch was lost before xi = %.6g: traced again "
                     "from the last check", grid[i])
            return self._retrace(w, grid, i, record)
        record(i, pair)
        if w.kind == "axis" and w.index is None and pair is w.pt and self._checking:
            w.index = self._index(pair, self._gap(w, pair))  # entered unresolved
            if w.index is not None:
                w.check = _Check(self._snapshot(w, i))
            return ep
        if not (w.kind == "axis" and pair is w.pt and self._checking):
            if chk.last is not None:  # it left the axis: its last pair there is checked
                last, index, gap = chk.last
                count = self._index(last, gap)
                if count is not None and count != index:
                    return self._retrace(w, grid, i, record, (last, count, index))
            w.check = _Check(self._snapshot(w, i))  # nothing to check: start again here
            return ep
        gap = self._gap(w, pair)
        chk.seen[i] = pair.omega
        chk.last = (pair, w.index, gap)
        chk.pending += 1
        if chk.pending < chk.stride and i < len(grid) - 1:
            return ep
        count = self._index(pair, gap)
        if count is None:  # unresolved: not a pass; the next grid point tries again
            chk.pending = chk.stride - 1
            return ep
        if count != w.index:
            return self._retrace(w, grid, i, record, (pair, count, w.index))
        w.check = _Check(self._snapshot(w, i), stride=min(2 * chk.stride, CHECK_STRIDE))
        return ep

    def _retrace(self, w: _Walker, grid, i, record, failed=None):
        """Trace the grid intervals since the last passed check again, to grid point i.

        From the walker's state there, with a new factorization and neighbour
        estimate at its pair and :meth:`TraceSettings.strict` settings, checking the
        count at every grid point. ``failed``: (pair, its count, the branch's) of the
        failed check (None: the branch was lost). A pair whose count differs again is
        taken as a crossing if it is the pair of the first pass (the count then
        changes to its); otherwise the branch ends there (ConvergenceError, the grid
        points from there to i NaN). Returns the exceptional point that took the
        branch to the axis in this interval, if any.
        """
        j0, saved, h = w.check.snap
        if failed is not None:
            pair, count, index = failed
            log.info("identity check at xi = %.6g: %d negatives, the branch has %d; the "
                     "grid intervals from xi = %.6g are traced again", pair.xi, count, index,
                     grid[max(j0, 0)])
        seen = w.check.seen
        for f in dataclasses.fields(w):  # back to grid point j0 (xi_c, once passed, stays)
            if f.name not in ("check", "passed") or getattr(w, f.name) is None:
                setattr(w, f.name, getattr(saved, f.name))
        self.retraces += 1
        cfg, self.cfg = self.cfg, self.cfg.strict()
        reached = None
        j = j0 + 1
        try:
            if w.pt is not None:  # a factorization and a neighbour estimate at its pair
                w.pt.h = h / 8
                self.fam.select(w.slot)
                self._factor_at(w.pt)
                if self._basis is not None:
                    self._basis.restart((w.pt.x, *w.pt.older))
                w.pt.nb, w.pt.nb_age = self._neighbour(w.pt, None), 0
            while j <= i:
                pair, ep = self._walk(w, grid[j])
                reached = reached or ep
                record(j, pair)
                if w.kind == "axis" and pair is w.pt and w.index is None:
                    w.index = self._index(pair, self._gap(w, pair))
                elif w.kind == "axis" and pair is w.pt:
                    count = self._index(pair, self._gap(w, pair))
                    if count is not None and count != w.index:
                        first = seen.get(j)
                        if first is None or abs(pair.omega - first) > 1e-6 * abs(pair.omega):
                            raise ConvergenceError(
                                f"the overdamped branch at xi = {self._si_xi(grid[j]):.6g} s "
                                f"lost its identity: traced with smaller steps it is on "
                                f"another branch too ({count} negative eigenvalues of Q "
                                f"below it, not {w.index})")
                        w.index = count  # the same pair with smaller steps: a crossing
                j += 1
        except ConvergenceError:
            for k in range(j, i + 1):  # the first pass's pairs from here on are not kept
                record(k, None)
            raise
        finally:
            self.cfg = cfg
        w.check = _Check(self._snapshot(w, i))
        return reached

    # ================================================================ trace
    def trace(self, omega0, x0, grid) -> BranchResult:
        """Trace the mode starting at the undamped pair (omega0, x0) over the xi grid.

        Parameters
        ----------
        omega0 : float
            Undamped frequency (problem units), > 0.
        x0 : (n_local,) ndarray
            Its eigenvector (local rows).
        grid : (n_xi,) ndarray
            Increasing damping times (problem units), >= 0.

        Returns
        -------
        BranchResult (problem units): the branch from omega0 and, past its critical
        damping, the other overdamped branch.
        """
        n_xi = len(grid)
        nan = complex(np.nan, np.nan)
        res = BranchResult(omega=np.full(n_xi, nan), eta=np.full(n_xi, np.nan),
                      partner=np.full(n_xi, nan), partner_eta=np.full(n_xi, np.nan))
        steps0, fall0, folds0 = self.steps, self.fallbacks, self.folds
        checks0, retraces0 = self.checks, self.retraces
        self.fam.select("main")
        # one path basis per traced mode, for the mode and its partner branch
        self._basis = None if self.fam.kind == "dense" else \
            _PathBasis(self.fam, self.cfg.basis_max)
        main = _Walker("complex", +1, self._start(omega0, np.asarray(x0, complex)))
        partner = None
        going = {"branch": True, "partner": True}

        def record_main(j, pair):
            res.omega[j] = nan if pair is None else main.value(pair)
            res.eta[j] = np.nan if pair is None else pair.eta

        def record_partner(j, pair):
            res.partner[j] = nan if pair is None else partner.value(pair)
            res.partner_eta[j] = np.nan if pair is None else pair.eta

        for i, g in enumerate(grid):
            if going["branch"]:
                try:
                    ep = self._advance(main, grid, i, record_main)
                except ConvergenceError as exc:
                    if main.passed is None:
                        raise  # before xi_c: the mode itself is lost
                    self._ended(omega0, "branch", g, exc)
                    going["branch"] = False
                    if partner is None:  # lost in the same step that passed xi_c
                        res.xi_c, res.omega_c = main.passed.xi, main.passed.omega
                        partner = _Walker("complex", -1, None, ep=main.passed, slot="partner")
                else:
                    if ep is not None and partner is None:
                        res.xi_c, res.omega_c = ep.xi, ep.omega
                        partner = _Walker("complex", -1, None, ep=ep, slot="partner")
            if partner is not None and going["partner"]:
                try:
                    self._advance(partner, grid, i, record_partner)
                except ConvergenceError as exc:
                    self._ended(omega0, "partner", g, exc)
                    going["partner"] = False
        res.steps, res.fallbacks = self.steps - steps0, self.fallbacks - fall0
        res.exceptional_points = self.folds - folds0
        res.checks, res.retraces = self.checks - checks0, self.retraces - retraces0
        return res

    def _ended(self, omega0, which, xi, exc):
        """Warn that a branch past xi_c stops at xi (its later points stay NaN).

        Past the critical damping the overdamped branches of different modes can
        meet again (contact damping); where the continuation cannot get through
        such a point the branch ends there, rather than the whole trace.
        """
        warnings.warn(
            f"trace from omega_0 = {omega0 * self.fam.frequency_unit:.6g} rad/s: the "
            f"{'traced branch' if which == 'branch' else 'partner branch'} past xi_c ends "
            f"before xi = {self._si_xi(xi):.6g} s, its later points are NaN ({exc})",
            ContinuationWarning, stacklevel=3)

    def destroy(self):
        """Free the eigensolver of the fallback."""
        if self._pep is not None:
            self._pep.destroy()
            self._pep = None


def _allsum(fam, a):
    """Sum of a small local array over the family's ranks."""
    return fam.mpi.allreduce(a) if fam.mpi.size > 1 else a


def _carried(nb: _Point, h) -> _Point:
    """A neighbour estimate moved along its tangent by h (no new solve)."""
    moved = _Point(**{**nb.__dict__, "nb": None})
    moved.omega = nb.omega + h * nb.tangent
    moved.xi = nb.xi + h
    return moved


@nb.njit(cache=True)
def _pair_sums(A, x):  # pragma: no cover (compiled)
    """Local parts of ``x^T M x, x^T C x, x^T K x, x^H M x, x^H C x, x^H x``.

    A = [M x; C x; K x] (3, n_local).
    """
    out = np.zeros(6, np.complex128)
    for i in range(x.shape[0]):
        v = x[i]
        vc = np.conj(v)
        out[0] += A[0, i] * v
        out[1] += A[1, i] * v
        out[2] += A[2, i] * v
        out[3] += A[0, i] * vc
        out[4] += A[1, i] * vc
        out[5] += (v * vc).real
    return out


@nb.njit(cache=True)
def _residual(A, a, b):  # pragma: no cover (compiled)
    """``r = a M x + b C x - K x`` from A = [M x; C x; K x], and the local part of ``|r|^2``."""
    n = A.shape[1]
    r = np.empty(n, np.complex128)
    rr = 0.0
    for i in range(n):
        v = a * A[0, i] + b * A[1, i] - A[2, i]
        r[i] = v
        rr += v.real * v.real + v.imag * v.imag
    return r, rr


@nb.njit(cache=True)
def _nearest_ritz(Mp, Cp, Kp, xi, w):  # pragma: no cover (compiled)
    """Eigenpair of ``z^2 Mp + i z xi Cp - Kp`` nearest w other than w itself.

    The 2k companion matrix ``[[0, I], [Mp^-1 Kp, -i xi Mp^-1 Cp]]`` (LAPACK gesv,
    geev). Returns (found, z, y, y^T Mp y, y^T Cp y); found is False when no
    eigenvalue is finite and farther than ``1e-8 |w|`` from w.
    """
    k = Mp.shape[0]
    MiKC = np.linalg.solve(Mp, np.hstack((Kp, Cp)))
    L = np.zeros((2 * k, 2 * k), np.complex128)
    for i in range(k):
        L[i, k + i] = 1.0
    L[k:, :k] = MiKC[:, :k]
    L[k:, k:] = (-1j * xi) * MiKC[:, k:]
    z, Y = np.linalg.eig(L)
    best, dist = -1, np.inf
    for j in range(2 * k):
        d = abs(z[j] - w)
        if np.isfinite(z[j].real) and np.isfinite(z[j].imag) and d > 1e-8 * abs(w) \
                and d < dist:
            best, dist = j, d
    y = np.ascontiguousarray(Y[:k, max(best, 0)])
    if best < 0:
        return False, 0j, y, 0j, 0j
    return True, z[best], y, y @ (Mp @ y), y @ (Cp @ y)

