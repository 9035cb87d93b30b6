"""The complex effective mass M~(omega) of a packing in a shaken cup.

PHYSICS.md section 6 (Hu, Makse, Valenza, Johnson, eq. "effmass"). The cup
(the wall grains) moves ``W e^{-i omega t}`` along z; moving the wall dofs to
the right-hand side of the linearized dynamics gives

    H(omega) u = f_w(omega) W,    H(omega) = -omega^2 M - i omega B + K,
    f_w(omega) = -(K_mw - i omega B_mw) 1_wz,

and the effective mass is ``M~(omega) = F/a - M_c = sum_i m_i u_{i,z} / W``
(z translations of the mobile grains), ``M1 = Re M~``, ``M2 = Im M~``.

Two ways to compute it, which must agree to solver precision:

- ``method="direct"``: the linear system H(omega) u = f_w(omega) at every
  frequency, solved to the backward error of a sparse LU solve (PETSc KSP,
  options prefix ``gs_meff_``): the frequencies are taken in increasing order,
  each solve starts from the best combination of the last few solutions,
  checked on its true residual, and corrected when needed by FGMRES
  preconditioned by a MUMPS factorization of H at an earlier frequency
  (complex-symmetric LDL^T; renewed when the corrections slow down, and
  whenever one does not converge), so that a factorization serves many
  frequencies and a solve takes about one triangular solve (see
  :class:`_FrequencySolver`; ``-gs_meff_ksp_type preonly`` gives one
  factorization per frequency). The matrix and its nonzero pattern are kept,
  so the symbolic analysis is done once. The frequencies are split across
  groups of MPI ranks (:func:`granslepc._mpi.split`) in contiguous ranges,
  each group solving its range on its own copy of H, or solved one after the
  other as one distributed problem (``groups=1``); the results are gathered in
  frequency order on every rank.
- ``method="modal"``: from the eigenpairs ``P(omega_n) x_n = 0`` of
  ``P(omega) = omega^2 M + i omega B - K = -H(omega)``. M, B, K are real
  symmetric, so with the complex-symmetric normalization
  ``x_n^T P'(omega_n) x_n = 1`` (``P' = 2 omega M + i B``, transpose without
  conjugate) ``H(omega)^{-1} = sum_n x_n x_n^T / (omega_n - omega)`` over all
  2n eigenvalues, and since ``f_w`` is linear in omega,

      M~(omega) = sum_n r_n / (omega_n - omega) + c,
      r_n = (m^T x_n)(x_n^T f_w(omega_n)),   c = -i sum_n (m^T x_n)(x_n^T B_mw 1_wz).

  With every mode, c vanishes in exact arithmetic (``sum_n x_n x_n^T = 0`` for a
  quadratic with non-singular M); it is computed and kept. Using
  ``x_n^T H(omega_n) = 0`` and a rigid translation of grains and walls,
  ``r_n = omega_n^2 (m^T x_n)^2``: undamped, the pair +-omega_n0 gives
  ``Gamma_n^2 omega_n0^2 / (omega_n0^2 - omega^2)`` with Gamma_n = phi_n^T M 1_z
  (PHYSICS.md section 6). The residues size the points of the paper's Fig. 5.
  From a partial set (a window), c is the static correction
  ``M~(0) - sum_n r_n / omega_n`` (exact at omega = 0, one LU of K), and the
  truncation error is estimated by direct solves at check frequencies.
"""

from __future__ import annotations

import contextlib
import logging
import math
import sys
import types
from dataclasses import dataclass, field

import numba as nb
import numpy as np
import scipy.sparse as sp

from ._blas import SMALL, single_threaded
from ._mpi import check_agree, collective, mpi_comm, on_every_rank, release, split
from ._numba import ensure_cache
from .errors import AccuracyError, InputError

ensure_cache(__file__)  # a writable numba cache for the cache=True kernel below

__all__ = ["EffectiveMass", "effective_mass", "METHODS"]

log = logging.getLogger(__name__)

METHODS = ("direct", "modal", "dem")

#: Frequencies are split across ranks (one copy of H per rank) up to this many dofs;
#: above it the default is one distributed problem.
SPLIT_MAX = 60000

#: |Re omega| <= AXIS_TOL |omega|: a mode on the imaginary axis, its own mirror image
#: (the convention of ModeSet.full()).
AXIS_TOL = 1e-8

#: |omega| <= ZERO_TOL sqrt(||K|| / ||M||) is a zero mode (as for the mode solvers).
ZERO_TOL = 1e-6

#: A zero mode whose relative coupling to the cup exceeds this is refused.
ZERO_COUPLING = 1e-6

#: Backward error above which a pair is taken not to belong to the model.
FOREIGN_ETA = 1e-6

#: A direct solve stops at the normwise backward error
#: ||H u - f||_2 / (||H|| ||u||_2 + ||f||_2) <= RESIDUAL_ETA: one unit roundoff, the
#: backward error of a backward-stable LU solve (fresh MUMPS solves reach 0.2 eps on the
#: shipped packings), so that M~ is as accurate as from an LU solve per frequency
#: (measured on N = 400, 2000 frequencies: within 6e-15 of max |M~| of fresh MUMPS solves,
#: as close as two LU packages are to each other; 4 eps gave 1e-12 at low frequency).
RESIDUAL_ETA = float(np.finfo(float).eps)

#: A solve that needed more Krylov iterations than this renews the factorization for
#: the next frequency (on the shipped N = 400 packing an iteration costs 1/12 (slip) to
#: 1/25 (stick) of a factorization; with the guesses from GUESS_DEPTH solutions, 1 was
#: the fastest of 1, 2, 3 on both: 2000 frequencies, stick 4.7, 6.2, 9 ms per frequency).
REUSE_ITERATIONS = 1

#: Krylov iterations allowed with an earlier factorization, and with a fresh one.
MAX_ITERATIONS = 12
FRESH_ITERATIONS = 4

#: Recent solutions whose best combination starts the next solve (4 left the starting
#: residual at ~1e-13 relative on the shipped N = 400 packing, 8 reaches ~1e-14; 12 and 16
#: were no better).
GUESS_DEPTH = 8

#: Largest backward error accepted from a direct solve (LU with partial pivoting
#: gives ~ n eps; MUMPS's static pivoting can lose a few digits more).
DIRECT_ETA = 1e-9

_ARRAY_KEYS = ("omega", "mass")
_MODAL_KEYS = ("poles", "residues", "constant")
_DEM_KEYS = ("amplitude", "linearity", "opened_contacts", "slipped_contacts")


def _frozen(a, dtype):
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class EffectiveMass:
    """The complex effective mass M~(omega) = M1 + i M2 at a set of frequencies.

    Read-only; made by :func:`effective_mass` (direct or modal) or
    :func:`granslepc.shake` (the DEM shaking experiment).

    Attributes
    ----------
    omega : (k,) ndarray
        Angular frequencies, rad/s, as asked (not sorted).
    mass : (k,) complex ndarray
        M~(omega) in kg (time dependence e^{-i omega t}; Im M~ >= 0 is dissipation).
    method : {"direct", "modal", "dem"}
    xi : float
        Damping time of the model, s.
    damping_model : str
        "contact", "proportional" (or the DEM's "constant").
    friction : {"slip", "stick"}
    poles, residues : (m,) complex ndarray or None
        Modal only: omega_n in rad/s and r_n in kg rad/s, so that
        ``M~ = sum r_n / (omega_n - omega) + constant``.
    constant : complex or None
        Modal only, kg.
    truncation : float or None
        Modal from a partial mode set only: the largest |modal - direct| (kg)
        at the check frequencies (an estimate of the truncation error, not a bound).
    amplitude : float or None
        DEM only: the cup amplitude W in m.
    linearity : (k,) ndarray or None
        DEM only: |M~(W) - M~(W/2)| / |M~(W)| (NaN where not checked).
    opened_contacts, slipped_contacts : (k,) int ndarray or None
        DEM only: contacts of the static state that opened, or reached the
        Coulomb cap, during the run at each frequency (all zero for a valid
        linear measurement).
    info : dict
        Diagnostics (time steps, solver options, ...); not part of
        :meth:`to_arrays` nor of equality.
    """

    omega: np.ndarray
    mass: np.ndarray
    method: str
    xi: float
    damping_model: str
    friction: str
    poles: np.ndarray | None = None
    residues: np.ndarray | None = None
    constant: complex | None = None
    truncation: float | None = None
    amplitude: float | None = None
    linearity: np.ndarray | None = None
    opened_contacts: np.ndarray | None = None
    slipped_contacts: np.ndarray | None = None
    info: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        if self.method not in METHODS:
            raise InputError(f"EffectiveMass.method must be one of {METHODS}, got "
                             f"{self.method!r}")
        set_ = object.__setattr__
        omega = _frozen(self.omega, float).reshape(-1)
        mass = _frozen(self.mass, complex).reshape(-1)
        if omega.shape != mass.shape:
            raise InputError(f"omega {omega.shape} and mass {mass.shape} must have the same "
                             "shape")
        set_(self, "omega", omega)
        set_(self, "mass", mass)
        set_(self, "xi", float(self.xi))
        set_(self, "damping_model", str(self.damping_model))
        set_(self, "friction", str(self.friction))
        if self.method == "modal":
            if self.poles is None or self.residues is None or self.constant is None:
                raise InputError("a modal EffectiveMass needs poles, residues and constant")
            poles = _frozen(self.poles, complex).reshape(-1)
            residues = _frozen(self.residues, complex).reshape(-1)
            if poles.shape != residues.shape:
                raise InputError("poles and residues must have the same shape")
            set_(self, "poles", poles)
            set_(self, "residues", residues)
            set_(self, "constant", complex(self.constant))
            if self.truncation is not None:
                set_(self, "truncation", float(self.truncation))
        if self.method == "dem":
            if self.amplitude is None:
                raise InputError("a DEM EffectiveMass needs the amplitude")
            set_(self, "amplitude", float(self.amplitude))
            k = omega.shape
            lin = np.full(k, np.nan) if self.linearity is None else self.linearity
            set_(self, "linearity", _frozen(lin, float).reshape(k))
            for name in ("opened_contacts", "slipped_contacts"):
                v = getattr(self, name)
                set_(self, name, _frozen(np.zeros(k, int) if v is None else v,
                                         np.int64).reshape(k))
        set_(self, "info", dict(self.info))

    # -- the paper's quantities ---------------------------------------------
    @property
    def M1(self) -> np.ndarray:
        """Re M~(omega), kg (elastic, in phase with the cup)."""
        return self.mass.real

    @property
    def M2(self) -> np.ndarray:
        """Im M~(omega), kg (dissipative, >= 0 for a passive packing)."""
        return self.mass.imag

    def __len__(self):
        return int(self.omega.shape[0])

    def evaluate(self, omega) -> np.ndarray:
        """Modal only: the expansion ``sum r_n / (omega_n - omega) + c`` at other omega (rad/s)."""
        if self.method != "modal":
            raise InputError("evaluate needs a modal EffectiveMass (poles and residues)")
        w = _check_omega(omega)
        return _modal_sum(self.poles, self.residues, self.constant, w)

    # -- serialisation --------------------------------------------------------
    def to_arrays(self) -> dict:
        """Plain numpy arrays, Python scalars and str (SI), the catalog's record."""
        d = {"omega": np.array(self.omega), "mass": np.array(self.mass),
             "method": self.method, "xi": self.xi, "damping_model": self.damping_model,
             "friction": self.friction}
        if self.method == "modal":
            d.update(poles=np.array(self.poles), residues=np.array(self.residues),
                     constant=complex(self.constant))
            if self.truncation is not None:
                d["truncation"] = float(self.truncation)
        if self.method == "dem":
            d.update(amplitude=float(self.amplitude), linearity=np.array(self.linearity),
                     opened_contacts=np.array(self.opened_contacts),
                     slipped_contacts=np.array(self.slipped_contacts))
        return d

    @classmethod
    def from_arrays(cls, d) -> EffectiveMass:
        """Rebuild from :meth:`to_arrays` output (e.g. read from a catalog)."""
        need = set(_ARRAY_KEYS) | {"method", "xi", "damping_model", "friction"}
        method = str(d.get("method", ""))
        if method == "modal":
            need |= set(_MODAL_KEYS)
        elif method == "dem":
            need |= set(_DEM_KEYS)
        missing = sorted(need - set(d))
        if missing:
            raise InputError(f"EffectiveMass.from_arrays: missing keys {missing}")
        kw = {k: d[k] for k in need}
        kw["method"] = method
        for key in ("xi", "amplitude", "truncation"):
            if key in d and (key != "truncation" or method == "modal"):
                kw[key] = float(np.asarray(d[key]))
        for key in ("damping_model", "friction"):
            kw[key] = str(np.asarray(d[key]).astype(str)) if not isinstance(d[key], str) \
                else d[key]
        if method == "modal":
            kw["constant"] = complex(np.asarray(d["constant"]))
        return cls(**kw)

    def __eq__(self, other):
        if not isinstance(other, EffectiveMass):
            return NotImplemented
        a, b = self.to_arrays(), other.to_arrays()
        if a.keys() != b.keys():
            return False
        for key, va in a.items():
            vb = b[key]
            if isinstance(va, np.ndarray):
                if va.shape != np.shape(vb) or not np.array_equal(va, vb, equal_nan=True):
                    return False
            elif va != vb and not (isinstance(va, float) and math.isnan(va) and math.isnan(vb)):
                return False
        return True

    __hash__ = None

    # -- output ---------------------------------------------------------------
    def plot(self, ax=None, **kwargs):
        """M1 and M2 against omega in the paper's units (10^3 rad/s, g). Returns the axes."""
        if ax is None:
            import matplotlib.pyplot as plt
            ax = plt.figure().gca()
        order = np.argsort(self.omega, kind="stable")
        w = self.omega[order] / 1e3
        style = {"marker": "o", "linestyle": "none"} if self.method == "dem" else {}
        style.update(kwargs)
        label = f"{self.method}, xi = {self.xi * 1e3:g} ms"
        ax.plot(w, self.M1[order] * 1e3, label=f"M1 ({label})", **style)
        ax.plot(w, self.M2[order] * 1e3, label=f"M2 ({label})", **style)
        ax.set_xlabel(r"$\omega$ ($10^3$ rad/s)")
        ax.set_ylabel(r"$\tilde M$ (g)")
        ax.legend()
        return ax

    def __repr__(self):
        if len(self) == 0:
            return f"EffectiveMass(0 frequencies, method={self.method!r})"
        return (f"EffectiveMass({len(self)} frequencies in [{self.omega.min():.6g}, "
                f"{self.omega.max():.6g}] rad/s, method={self.method!r}, xi={self.xi:.6g} s, "
                f"damping={self.damping_model!r}, friction={self.friction!r}"
                + (f", {self.poles.size} poles" if self.method == "modal" else "")
                + (f", W={self.amplitude:.3g} m" if self.method == "dem" else "") + ")")


# -- helpers ----------------------------------------------------------------------

def _check_omega(omega, positive=False) -> np.ndarray:
    """Omega as a 1-d float array, finite and >= 0 (> 0 if ``positive``), or InputError."""
    try:
        w = np.atleast_1d(np.asarray(omega, dtype=float))
    except (TypeError, ValueError):
        raise InputError(f"omega must be real frequencies in rad/s, got {omega!r}") from None
    if w.ndim != 1 or w.size == 0:
        raise InputError(f"omega must be a non-empty 1-d array of rad/s, got shape {w.shape}")
    if not np.isfinite(w).all():
        raise InputError("omega must be finite; got " + repr(w[~np.isfinite(w)][:3]))
    bad = w <= 0 if positive else w < 0
    if bad.any():
        raise InputError(f"omega must be {'> 0' if positive else '>= 0'} rad/s (omega = 0 is "
                         f"the static limit), got {w[bad][:3]}")
    return w


def _modal_sum(poles, residues, constant, omega, chunk=256):
    """sum_n r_n / (omega_n - omega) + c for each omega, in chunks of frequencies."""
    out = np.empty(omega.shape, complex)
    for s in range(0, omega.size, chunk):
        w = omega[s:s + chunk]
        out[s:s + chunk] = (residues[None, :] / (poles[None, :] - w[:, None])).sum(axis=1)
    return out + constant


def _local_rows(A) -> sp.csr_matrix:
    """The rows of a PETSc AIJ matrix this rank owns, scipy CSR (n_local, n), real."""
    r0, r1 = A.getOwnershipRange()
    indptr, indices, data = A.getValuesCSR()
    return sp.csr_matrix((np.asarray(data).real, indices, indptr), shape=(r1 - r0, A.getSize()[1]))


def _model_parts(model):
    """(K, B, M) local rows, (k_wall, b_wall, weights) local entries, reduced units.

    b_wall = B_mw 1_wz = xi_reduced C_mw 1_wz, so that f_w(w) = -(k_wall - i w b_wall).
    """
    for name in ("K", "B", "M", "wall_stiffness", "wall_damping", "mass_weights",
                 "time_unit", "mass_unit"):
        if not hasattr(model, name):
            raise InputError("effective_mass needs a LinearModel (its wall coupling and "
                             f"mass weights); got {type(model).__name__}")
    mats = tuple(_local_rows(A) for A in (model.K, model.B, model.M))
    kw = np.array(model.wall_stiffness.getArray(readonly=True)).real
    bw = np.array(model.wall_damping.getArray(readonly=True)).real * model.xi_reduced
    mw = np.array(model.mass_weights.getArray(readonly=True)).real
    return mats, (kw, bw, mw)


@contextlib.contextmanager
def _inserted(prefix, parameters):
    """Put ``parameters`` under ``prefix`` into the options database unless already set."""
    from ._petsc import PETSc
    opts = PETSc.Options()
    added = []
    try:
        for key, value in dict(parameters or {}).items():
            name = prefix + str(key).lstrip("-").removeprefix(prefix)
            if opts.hasName(name):
                continue  # the command line wins
            opts.setValue(name, None if value is None else
                          ("true" if value is True else "false" if value is False else str(value)))
            added.append(name)
        yield
    finally:
        for name in added:
            opts.delValue(name)


class _FrequencySolver:
    """H(w) = K - w^2 M - i w B on a communicator, solved frequency after frequency.

    Built from this rank's rows of K, B, M (scipy CSR with global columns) and
    the local entries of the wall vectors; one AIJ matrix holds the union of
    their patterns and its values are overwritten per frequency (in place on
    one rank: the matrix shares the value array, no copy per frequency). The
    solve (PETSc KSP, options prefix as given) is FGMRES, preconditioned by a
    MUMPS factorization of H at an earlier frequency of the sweep: LDL^T by
    default (H is complex symmetric, ``H^T = H``; MUMPS's symmetric mode
    factors exactly that, PETSc refuses it only for a Hermitian matrix), LU
    with another package. The symbolic analysis is done once; a new numeric
    factorization is made when the last solve needed more than
    ``REUSE_ITERATIONS`` Krylov iterations, and whenever a solve with the old
    one does not converge within ``MAX_ITERATIONS``.

    Every solve starts from the combination u0 = V y of the last
    ``GUESS_DEPTH`` solutions V that minimizes ||H V y - f||_2 (frequencies
    close together have nearly the same response). The products K V, B V
    (and M V, M as its diagonal when it is diagonal) are kept, so that
    ``H(w) V = K V - w^2 M V - i w B V`` costs no sparse product. The true
    residual of u0 comes from K u0 and B u0 (one pass over the pattern on one
    rank), the products the basis keeps; u0 is accepted when

        eta = ||H u - f||_2 / (||H|| ||u||_2 + ||f||_2) <= RESIDUAL_ETA,

    with ||H|| <= ||K||_inf + |w| ||B||_inf + w^2 ||M||_inf (an upper bound of
    the 2-norm of the complex-symmetric H); otherwise the correction
    ``H d = f - H u0`` is solved by the Krylov method from d = 0 and the true
    residual of u0 + d is checked the same way (a third correction, if
    rounding kept two above the target, uses a fresh factorization; a solve
    is then accepted up to DIRECT_ETA, as an LU solve would be). A sweep of
    closely spaced frequencies then costs about one triangular solve and a few
    sparse products per frequency. ``-<prefix>ksp_type preonly`` restores one
    factorization    and one triangular solve per frequency. Collective on comm.
    """

    def __init__(self, comm, K, B, M, kw, bw, mw, prefix, parameters):
        from ._petsc import PETSc
        self.comm = comm
        self.mpi = comm.tompi4py()
        n = K.shape[1]
        nloc = K.shape[0]
        lo = int(self.mpi.exscan(nloc) or 0) if comm.getSize() > 1 else 0
        indptr, indices, (self._k, self._b, self._m) = _on_union((K, B, M), lo)
        self._ip = indptr.astype(PETSc.IntType)
        self._ii = indices.astype(PETSc.IntType)
        self._data = np.zeros(indices.size, dtype=PETSc.ScalarType)
        self._mpos = np.flatnonzero(self._m)
        self._mval = self._m[self._mpos]
        # on one rank the matrices share their value arrays (MatCreateSeqAIJWithArrays):
        # a frequency's values are written in place and assemble() marks the change
        self._shared = comm.getSize() == 1

        def matrix(values):
            if self._shared:
                A = PETSc.Mat().createAIJWithArrays(((nloc, n), (nloc, n)),
                                                    (self._ip, self._ii, values), comm=comm)
            else:
                A = PETSc.Mat().createAIJ(((nloc, n), (nloc, n)),
                                          csr=(self._ip, self._ii, values), comm=comm)
                A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
            A.assemble()
            A.setOption(PETSc.Mat.Option.SYMMETRIC, True)  # complex symmetric, not Hermitian
            return A

        self.H = matrix(self._data)  # the operator at the current frequency
        self._pdata = np.zeros_like(self._data)
        self.P = matrix(self._pdata)  # the matrix of the factorization in use
        # K and B apart, for the products of each solution
        self._kdata = self._k.astype(PETSc.ScalarType)
        self._bdata = self._b.astype(PETSc.ScalarType)
        self.Kmat = matrix(self._kdata)
        self.Bmat = matrix(self._bdata)
        self._mdiag = _local_diagonal(M, lo)
        if self._mdiag is None:
            self._mmdata = self._m.astype(PETSc.ScalarType)
            self.Mmat = matrix(self._mmdata)
        else:
            self.Mmat = None
        if self._shared:
            self._ip64, self._ii64 = indptr.astype(np.int64), indices.astype(np.int64)
            self._kx, self._bx = np.empty((nloc, 2)), np.empty((nloc, 2))
        self._kw, self._bw = kw, bw
        self.f = self.H.createVecLeft()
        self.u = self.H.createVecRight()
        self.r = self.H.createVecLeft()
        self._work = self.H.createVecLeft()
        self.weights = self.H.createVecLeft()
        self.weights.getArray()[:] = mw
        self._norm_parts = [self.mpi.allreduce(_inf_norm(X), op=_max()) for X in (K, B, M)]
        opts = PETSc.Options()
        with _inserted(prefix, parameters):
            given = {k: opts.getString(prefix + k) if opts.hasName(prefix + k) else None
                     for k in ("pc_type", "pc_factor_mat_solver_type")}
            ksp = PETSc.KSP().create(comm)
            ksp.setOptionsPrefix(prefix)
            # flexible GMRES keeps the preconditioned vectors: the solution needs no
            # triangular solve after the last iteration (GMRES right-preconditioned does)
            ksp.setType(PETSc.KSP.Type.FGMRES)
            ksp.setPCSide(PETSc.PC.Side.RIGHT)  # the residual minimized is H d - r
            ksp.setTolerances(rtol=0.0, atol=0.0, max_it=MAX_ITERATIONS)
            pc = ksp.getPC()
            package = given["pc_factor_mat_solver_type"] or "mumps"
            symmetric = given["pc_type"] is None and package == "mumps"
            pc.setType(PETSc.PC.Type.CHOLESKY if symmetric else PETSc.PC.Type.LU)
            pc.setFactorSolverType(package)
            ksp.setOperators(self.H, self.P)
            ksp.setFromOptions()
            ksp.setInitialGuessNonzero(False)
        self.ksp = ksp
        self.recycle = ksp.getType() != PETSc.KSP.Type.PREONLY
        self.options = {"ksp_type": ksp.getType(), "pc_type": pc.getType(),
                        "pc_factor_mat_solver_type": pc.getFactorSolverType()
                        if pc.getType() in ("lu", "cholesky") else None}
        self._fresh = True  # no factorization yet
        # recent solutions V and their products K V, M V, B V (local rows), a ring of
        # GUESS_DEPTH columns each
        self._basis = np.zeros((4, nloc, GUESS_DEPTH), complex)
        self._kept = 0  # columns filled
        self._next = 0  # the column the next solution goes to
        self._W = np.empty((nloc, GUESS_DEPTH), complex)
        self.factorizations = 0
        self.iterations = 0
        self.last_eta = np.nan

    # ------------------------------------------------------------------ helpers
    def _products(self, u):
        """(K u, M u, B u) of a local array u, local rows.

        On one rank K u and B u are one pass over the union pattern
        (:func:`_two_products`, u read as its real and imaginary columns).
        """
        if self._shared:
            _two_products(self._ip64, self._ii64, self._k, self._b,
                          u.view(np.float64).reshape(-1, 2), self._kx, self._bx)
            ku, bu = self._kx.view(complex)[:, 0].copy(), self._bx.view(complex)[:, 0].copy()
            mu = self._mdiag * u if self._mdiag is not None else None
            if mu is not None:
                return ku, mu, bu
        self._work.setArray(u)
        out = []
        for A in (self.Kmat, self.Mmat, self.Bmat):
            if A is None:
                out.append(self._mdiag * u)
                continue
            A.mult(self._work, self.r)
            out.append(self.r.getArray().copy())
        if self._shared:
            out[0], out[2] = ku, bu
        return out

    def _residual(self, w, f, u):
        """((K u, M u, B u), f - H(w) u): the true residual and the products kept for V."""
        products = self._products(u)
        return products, f - (products[0] - (w * w) * products[1] - (1j * w) * products[2])

    def _norm(self, v) -> float:
        """Global 2-norm of a local array."""
        s = float(np.vdot(v, v).real)
        return math.sqrt(self.mpi.allreduce(s) if self.mpi.size > 1 else s)

    def _guess(self, w, f):
        """The combination u0 = V y of recent solutions with least ||H V y - f||_2."""
        m = self._kept
        V, KV, MV, BV = (X[:, :m] for X in self._basis)
        W = self._W[:, :m]
        np.multiply(MV, -w * w, out=W)
        W += KV
        W -= (1j * w) * BV
        if self.mpi.size == 1:
            # rcond at rounding level: the solutions of neighbouring frequencies are
            # nearly parallel and their small singular directions carry the extrapolation
            y = np.linalg.lstsq(W, f, rcond=W.shape[1] * np.finfo(float).eps)[0]
        else:  # normal equations: an initial guess need not be more accurate than sqrt(eps)
            G = self.mpi.allreduce(W.conj().T @ W)
            g = self.mpi.allreduce(W.conj().T @ f)
            lam, Q = np.linalg.eigh(G)
            keep = lam > 1e-14 * lam[-1]
            y = Q[:, keep] @ ((Q[:, keep].conj().T @ g) / lam[keep])
        return V @ y

    def _krylov(self, r, fresh, atol):
        """FGMRES for H d = r from d = 0, into self.u; (converged, PETSc error or None)."""
        from ._petsc import PETSc
        if fresh:
            np.copyto(self._pdata, self._data) if self._shared else \
                self.P.setValuesCSR(self._ip, self._ii, self._data)
            self.P.assemble()
            self.factorizations += 1
        if self.recycle:
            self.ksp.setTolerances(atol=atol,
                                   max_it=FRESH_ITERATIONS if fresh else MAX_ITERATIONS)
        self.f.setArray(r)
        self.ksp.setOperators(self.H, self.P)
        try:
            self.ksp.solve(self.f, self.u)
        except PETSc.Error as exc:
            return False, exc
        self.iterations += self.ksp.getIterationNumber()
        return self.ksp.getConvergedReason() > 0, None

    # -------------------------------------------------------------------- solve
    def solve(self, w: float) -> complex:
        """Sum_i m_i u_i,z of H(w) u = f_w(w), reduced units; w reduced. Collective."""
        # H's values, in place and without temporaries: M has few entries (its diagonal)
        np.multiply(self._b, -1j * w, out=self._data)
        self._data += self._k
        self._data[self._mpos] -= (w * w) * self._mval
        if not self._shared:
            self.H.setValuesCSR(self._ip, self._ii, self._data)
        self.H.assemble()  # on one rank the values changed in place: a new state
        f = -(self._kw - 1j * w * self._bw)
        fnorm = self._norm(f)
        nk, nb, nm = self._norm_parts
        normH = nk + abs(w) * nb + w * w * nm
        if self.recycle and self._kept:
            u = self._guess(w, f)
            products, r = self._residual(w, f, u)
        else:
            u, products, r = np.zeros_like(f), None, f  # u = 0: r = f exactly
        fresh = self._fresh or not self.recycle
        iterations, corrections = 0, 0
        while True:
            eta = self._norm(r) / (normH * self._norm(u) + fnorm)
            if (products is not None and eta <= RESIDUAL_ETA) or \
                    corrections == (3 if self.recycle else 1):
                break
            # the Krylov residual is an estimate: aim below the target by a margin; a
            # third correction (rounding kept the first two above it) refactors here
            d, used = self._correction(w, r, fresh or corrections == 2, 0.5 * RESIDUAL_ETA
                                       * (normH * self._norm(u) + fnorm))
            u = u + d
            iterations += used
            corrections += 1
            fresh = False  # the factorization in use has just served this frequency
            products, r = self._residual(w, f, u)
        if not eta <= DIRECT_ETA:
            raise AccuracyError(f"the LU solve of H(omega) at omega = {w:.6g} (reduced) has "
                                f"backward error {eta:.2e} > {DIRECT_ETA:g}: H is nearly "
                                "singular there")
        self.last_eta = float(eta)
        self._fresh = iterations > REUSE_ITERATIONS
        if self.recycle:
            for X, v in zip(self._basis, (u, *products), strict=True):
                X[:, self._next] = v
            self._next = (self._next + 1) % GUESS_DEPTH
            self._kept = min(self._kept + 1, GUESS_DEPTH)
        self.u.setArray(u)
        return complex(self.weights.tDot(self.u))

    def _correction(self, w, r, fresh, atol):
        """(d, iterations): the Krylov solution of H d = r, with a fresh factorization if needed."""
        from ._petsc import PETSc
        converged, error = self._krylov(r, fresh, atol)
        iterations = self.ksp.getIterationNumber()
        if not converged and not fresh:
            # the old factorization does not carry this frequency: a fresh one
            converged, error = self._krylov(r, True, atol)
            iterations += self.ksp.getIterationNumber()
        if error is not None:
            raise InputError(f"H(omega) could not be factorized at omega = {w:.6g} (reduced "
                             f"units): {error}; it is singular at an undamped mode frequency "
                             "(add damping or move omega)") from None
        reason = self.ksp.getConvergedReason()
        if reason in (PETSc.KSP.ConvergedReason.DIVERGED_PCSETUP_FAILED,
                      PETSc.KSP.ConvergedReason.DIVERGED_NANORINF) or \
                (not self.recycle and reason < 0):
            raise InputError(f"the LU solve of H(omega) failed at omega = {w:.6g} (reduced "
                             f"units), KSP reason {reason}: H is singular there (an undamped "
                             "mode frequency, or a floppy packing)")
        return self.u.getArray().copy(), iterations

    def destroy(self):
        for obj in (self.ksp, self.H, self.P, self.Kmat, self.Mmat, self.Bmat, self.f,
                    self.u, self.r, self._work, self.weights):
            if obj is not None:
                obj.destroy()


def _local_diagonal(A, row_offset):
    """The diagonal of this rank's rows of A (global columns) if A is diagonal, else None."""
    rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr)) + row_offset
    if A.nnz == A.shape[0] and (A.indices == rows).all():
        return A.data.astype(complex)
    return None


def _inf_norm(A) -> float:
    """Max row sum of |A| (an upper bound of the 2-norm of a symmetric A)."""
    return float(np.asarray(abs(A).sum(axis=1)).max(initial=0.0))


def _on_union(mats, row_offset=0):
    """Sparse matrices (same rows) on the union of their patterns: (indptr, indices, values).

    ``values`` holds one array per matrix, aligned with ``indices`` (zeros where
    a matrix has no entry); ``row_offset`` is the global index of the first row
    (the keys are global, so the columns may be global).
    """
    n = mats[0].shape[1]
    pattern = sum(abs(A) for A in mats).tocsr()
    pattern.sort_indices()
    nloc = pattern.shape[0]
    rows = np.repeat(np.arange(row_offset, row_offset + nloc, dtype=np.int64),
                     np.diff(pattern.indptr))
    key = rows * n + pattern.indices
    values = []
    for A in mats:
        A = A.tocoo()
        nz = A.data != 0  # explicit zeros need not be in the pattern
        k = (A.row[nz].astype(np.int64) + row_offset) * n + A.col[nz]
        out = np.zeros(pattern.nnz)
        np.add.at(out, np.searchsorted(key, k), A.data[nz])
        values.append(out)
    return pattern.indptr, pattern.indices, values


def _max():
    from mpi4py import MPI
    return MPI.MAX


def _gather_rows(mpi, A: sp.csr_matrix) -> sp.csr_matrix:
    """All rows of a row-distributed scipy CSR on every rank."""
    parts = mpi.allgather(A)
    return sp.vstack(parts, format="csr")


def _sweep(model, w, groups, prefix, parameters, progress):
    """M~ (reduced mass units) at reduced frequencies w, on every rank, in order."""
    from ._petsc import PETSc
    mpi = mpi_comm(model.comm)
    (K, B, M), (kw, bw, mw) = _model_parts(model)
    if groups is None:
        groups = mpi.size if (mpi.size > 1 and model.n_dof <= SPLIT_MAX) else 1
    if isinstance(groups, bool) or int(groups) != groups or not 1 <= groups <= mpi.size:
        raise InputError(f"groups must be an integer in [1, {mpi.size}], got {groups!r}")
    groups = int(groups)
    # each group takes a contiguous range of frequencies, in increasing order: the
    # solves reuse factorizations and solutions of the frequencies just before
    blocks = np.array_split(np.argsort(w, kind="stable"), groups)
    if groups == 1:
        comm, color, sub = model.comm, 0, None
    else:
        K, B, M = (_gather_rows(mpi, A) for A in (K, B, M))
        kw, bw, mw = (np.concatenate(mpi.allgather(v)) for v in (kw, bw, mw))
        sub, color = split(mpi, groups)
        comm = PETSc.Comm(sub)
        probe = PETSc.Vec().createMPI(model.n_dof, comm=comm)
        r0, r1 = probe.getOwnershipRange()
        probe.destroy()
        K, B, M = K[r0:r1], B[r0:r1], M[r0:r1]
        kw, bw, mw = kw[r0:r1], bw[r0:r1], mw[r0:r1]
    mine = blocks[color]
    solver = _FrequencySolver(comm, K, B, M, kw, bw, mw, prefix, parameters)
    out = np.empty(mine.size, complex)
    worst = [0.0]

    def work():
        for done, i in enumerate(mine, start=1):
            out[done - 1] = solver.solve(float(w[i]))
            worst[0] = max(worst[0], solver.last_eta)
            if progress is not None:
                progress(done, mine.size)

    try:
        # many small solves: BLAS threads do not pay (see granslepc._blas)
        with single_threaded(model.n_dof <= SMALL):
            if groups == 1:
                work()
            else:
                on_every_rank(sub, work)
    finally:
        options = dict(solver.options)
        counts = np.array([solver.factorizations, solver.iterations]) \
            if comm.getRank() == 0 else np.zeros(2, int)
        release(solver.destroy, *([] if sub is None else [sub.Free]))
    if groups == 1:
        values = np.empty(w.size, complex)
        values[mine] = out
    else:
        # every group's rank 0 holds its block; gather in frequency order
        lead = mpi.allgather((color, out if comm.getRank() == 0 else None))
        values = np.empty(w.size, complex)
        for c, vals in lead:
            if vals is not None:
                values[blocks[c]] = vals
    eta = mpi.allreduce(worst[0], op=_max())
    factorizations, iterations = (int(v) for v in mpi.allreduce(counts))
    return values, {"groups": groups, "max_backward_error": eta, "options": options,
                    "factorizations": factorizations, "krylov_iterations": iterations}


# -- modal expansion --------------------------------------------------------------

def _diagonal(A):
    """The diagonal of a sparse A if A is diagonal (a mass matrix), else None."""
    if A.nnz == A.shape[0] and (A.indices == np.repeat(np.arange(A.shape[0]),
                                                        np.diff(A.indptr))).all():
        return A.diagonal()
    return None


@nb.njit(cache=True)
def _two_products(indptr, indices, a, b, X, YA, YB):  # pragma: no cover (compiled)
    """``YA = A X`` and ``YB = B X`` for two CSR matrices on one pattern, X (n, m) real.

    One pass over the pattern: each row of X is read once for both products.
    """
    m = X.shape[1]
    for i in range(indptr.shape[0] - 1):
        for c in range(m):
            YA[i, c] = 0.0
            YB[i, c] = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            av = a[p]
            bv = b[p]
            for c in range(m):
                x = X[j, c]
                YA[i, c] += av * x
                YB[i, c] += bv * x


#: Columns (eigenvectors) per block in the modal products: the temporaries of a
#: block stay in cache instead of spanning n x 2n complex arrays.
COLUMN_BLOCK = 64


def _pair_terms(K, B, M, norms, X, w, b_is_xi_k, kw, bw, mw):
    """Per eigenpair (columns of X): backward error and the modal-sum coefficients.

    For each pair (w_j, x_j), with P(w) = w^2 M + i w B - K:
    eta_j = ||P(w_j) x_j||_2 / ((|w_j|^2 ||M|| + |w_j| ||B|| + ||K||) ||x_j||_2)
    (infinity norms of the matrices, an upper bound of their 2-norms),
    d_j = x_j^T P'(w_j) x_j, a_j = m^T x_j, b_j = x_j^T f_w(w_j), q_j = bw^T x_j, and
    scale_j = 2 |w_j| |x_j|^T M |x_j| + |x_j|^T |B x_j| (the size of the terms of d_j),
    and ||x_j||_2.
    ``b_is_xi_k``: the damping time xi if B = xi K exactly (proportional), else None.
    The products are done a block of COLUMN_BLOCK columns at a time.
    """
    mdiag = _diagonal(M)
    M = M.tocsr()
    indptr, indices, (kv, bv) = _on_union((K, B))
    indptr, indices = indptr.astype(np.int64), indices.astype(np.int64)
    n, k = X.shape
    out = [np.empty(k), np.empty(k, complex), np.empty(k, complex), np.empty(k, complex),
           np.empty(k, complex), np.empty(k), np.empty(k)]
    KX = np.empty((K.shape[0], 2 * COLUMN_BLOCK))
    BX = np.empty((K.shape[0], 2 * COLUMN_BLOCK))
    for s in range(0, k, COLUMN_BLOCK):
        e = min(k, s + COLUMN_BLOCK)
        Xb, wb = np.ascontiguousarray(X[:, s:e]), w[s:e]
        # complex columns read as real (n, 2 (e - s)) arrays: real and imaginary parts
        # interleaved, so that one real product does both
        cols = 2 * (e - s)
        _two_products(indptr, indices, kv, bv, Xb.view(np.float64), KX[:, :cols], BX[:, :cols])
        KXb = KX[:, :cols].view(complex)
        BXb = b_is_xi_k * KXb if b_is_xi_k is not None else BX[:, :cols].view(complex)
        MX = mdiag[:, None] * Xb if mdiag is not None else np.asarray(M @ Xb)
        xm = np.einsum("ij,ij->j", Xb, MX)
        xb = np.einsum("ij,ij->j", Xb, BXb)
        R = MX * (wb * wb)
        R += BXb * (1j * wb)
        R -= KXb
        xnorm = out[6][s:e] = np.linalg.norm(Xb, axis=0)
        out[0][s:e] = np.linalg.norm(R, axis=0) / (
            (np.abs(wb) ** 2 * norms[2] + np.abs(wb) * norms[1] + norms[0])
            * np.where(xnorm > 0, xnorm, 1.0))
        out[1][s:e] = 2.0 * wb * xm + 1j * xb
        ax = np.abs(Xb)
        out[5][s:e] = 2.0 * np.abs(wb) * np.einsum("ij,ij->j", ax, np.abs(MX)) \
            + np.einsum("ij,ij->j", ax, np.abs(BXb))
    out[2][:] = mw @ X
    kx, q = kw @ X, bw @ X
    out[3][:] = -(kx - 1j * w * q)
    out[4][:] = q
    return tuple(out)


def _residues(model, modes, mpi):
    """Poles, residues and constant terms (reduced units) of a ModeSet's expansion.

    Returns (poles, residues, constant_terms, max backward error, zero_dim): every
    mode and mirror image, less the zero modes that do not couple to the cup
    (zero_dim: the dimension of their space; each is a double eigenvalue).
    Columns are split across ranks, results gathered. Collective.
    """
    if getattr(modes, "vectors", None) is None and not hasattr(modes, "gather_vectors"):
        raise InputError(f"modes must be a ModeSet, got {type(modes).__name__}")
    if modes.vectors is None:
        raise InputError("the ModeSet has no eigenvectors (solve_modes(..., vectors=True) "
                         "keeps them); the modal expansion needs them")
    fu = float(model.frequency_unit)
    if not math.isclose(float(modes.frequency_unit), fu, rel_tol=1e-12):
        raise InputError(f"the modes belong to another model: their frequency unit "
                         f"{modes.frequency_unit:.9g} rad/s differs from this model's "
                         f"{fu:.9g} rad/s (other packing or friction)")
    X = np.asarray(modes.gather_vectors())
    if X.shape[0] != model.n_dof:
        raise InputError(f"the modes belong to another model: their vectors have "
                         f"{X.shape[0]} entries, this model has {model.n_dof} dofs")
    w = np.asarray(modes.omega, complex) / fu
    (K, B, M), (kw, bw, mw) = _model_parts(model)
    K, B, M = (_gather_rows(mpi, A) for A in (K, B, M))
    kw, bw, mw = (np.concatenate(mpi.allgather(v)) for v in (kw, bw, mw))
    norms = [_inf_norm(A) for A in (K, B, M)]
    share = np.array_split(np.arange(w.size), mpi.size)[mpi.rank]
    cols = slice(int(share[0]), int(share[-1]) + 1) if share.size else slice(0, 0)
    proportional = getattr(model.damping, "model", None) == "proportional"
    # B = xi K exactly for proportional damping (the model scales K)
    terms = _pair_terms(K, B, M, norms, X[:, cols], w[cols],
                        model.xi_reduced if proportional else None, kw, bw, mw)
    parts = mpi.allgather(terms)
    eta, d, a, b, q, scale, xn = (np.concatenate([p[k] for p in parts]) for k in range(7))
    bad = ~(eta <= FOREIGN_ETA)
    if bad.any():
        worst = int(np.argmax(np.where(np.isfinite(eta), eta, np.inf)))
        raise InputError(f"the modes belong to another model: {int(bad.sum())} of {w.size} "
                         f"pairs have backward error up to {eta[worst]:.2e} against this "
                         f"model's M, B, K (> {FOREIGN_ETA:g}; e.g. omega = "
                         f"{w[worst] * fu:.6g} rad/s). Solve the modes of this model "
                         "(same packing, friction, damping model and xi)")
    defective = ~(np.abs(d) > 1e3 * np.finfo(float).eps * scale)
    # zero modes (floppy motions of a frictionless or unbraced packing): in the kernels of
    # K and B they form Jordan blocks at omega = 0, computed as pairs |omega| ~ sqrt(eps)
    # (ZERO_TOL of the mode solvers); x^T f_w = x^T (K - i w B) 1_z = 0, so they do not
    # couple to the cup and are left out. One that couples cannot be expanded.
    zero = np.abs(w) <= ZERO_TOL * math.sqrt(norms[0] / max(norms[2], np.finfo(float).tiny))
    coupling = (np.abs(kw @ X) + np.abs(bw @ X)) / (xn * (np.abs(kw).sum() + np.abs(bw).sum()))
    if (zero & ~(coupling <= ZERO_COUPLING)).any():
        k = int(np.flatnonzero(zero & ~(coupling <= ZERO_COUPLING))[0])
        raise InputError(f"a zero mode (omega = {w[k] * fu:.3g} rad/s) couples to the cup "
                         f"(relative coupling {coupling[k]:.2e}): the packing is not held by "
                         "the walls; the modal expansion does not exist, use method='direct'")
    drop = zero
    if (defective & ~drop).any():
        k = int(np.flatnonzero(defective & ~drop)[0])
        raise InputError(f"the mode at omega = {w[k] * fu:.6g} rad/s is defective (x^T P' x "
                         "= 0: a critically damped mode at an exceptional point); the modal "
                         "expansion with simple poles does not exist there: use "
                         "method='direct'")
    keep = ~drop
    # each zero mode of the kernels is a double eigenvalue (a Jordan block): it accounts
    # for two of the 2n eigenvalues, however many copies of its vector were returned
    zero_dim = int(np.linalg.matrix_rank(X[:, drop])) if drop.any() else 0
    w, a, b, d, q = w[keep], a[keep], b[keep], d[keep], q[keep]
    r, c = _multiple_eigenvalues(w, X, np.flatnonzero(keep), a, b, q, d, M, B, mw, kw, bw)
    poles = w
    if modes.is_half:
        # mirror images -conj(w), vector conj(x): residue -conj(r), constant term conj(c)
        off = np.abs(w.real) > AXIS_TOL * np.abs(w)
        poles = np.concatenate([w, -np.conj(w[off])])
        r = np.concatenate([r, -np.conj(r[off])])
        c = np.concatenate([c, np.conj(c[off])])
    return poles, r, c, float(eta.max(initial=0.0)), zero_dim


#: Eigenvalues within CLUSTER_TOL |omega| of each other form one multiple eigenvalue.
CLUSTER_TOL = 1e-10


def _multiple_eigenvalues(w, X, columns, a, b, q, d, M, B, mw, kw, bw):
    """Residues r and constant terms c of every pole, multiple eigenvalues included.

    Eigenvectors of distinct eigenvalues are orthogonal in the mixed form
    x_j^T ((w_j + w_k) M + i B) x_k = 0, so a simple pole has r = a b / d,
    c = -i a q / d (d = x^T P' x). The vectors V of one multiple eigenvalue (a
    symmetry: identical columns, a tiled packing) need not be orthogonal: its
    part of H^{-1} is V G^{-1} V^T / (w - omega) with G = V^T P'(w) V, so the
    cluster's whole residue (m^T V) G^{-1} V^T f_w(w) goes on its first pole
    and the others get 0 (each still counts as one eigenvalue).
    """
    r = a * b / d
    c = -1j * a * q / d
    if w.size < 2:
        return r, c
    order = np.argsort(w.real, kind="stable")
    ws = w[order]
    gap = np.abs(np.diff(ws)) > CLUSTER_TOL * np.maximum(np.abs(ws[1:]), np.abs(ws[:-1]))
    starts = np.concatenate([[0], np.flatnonzero(gap) + 1, [w.size]])
    for s0, s1 in zip(starts[:-1], starts[1:], strict=True):
        if s1 - s0 < 2:
            continue
        idx = order[s0:s1]
        for sub in _split_by(w[idx], CLUSTER_TOL):  # the imaginary parts must agree too
            cl = idx[sub]
            if cl.size < 2:
                continue
            wc = w[cl].mean()
            V = X[:, columns[cl]]
            G = V.T @ (2.0 * wc * (M @ V) + 1j * (B @ V))
            av = mw @ V
            fv = -(kw @ V - 1j * wc * (bw @ V))
            r[cl] = 0.0
            c[cl] = 0.0
            r[cl[0]] = av @ np.linalg.solve(G, fv)
            c[cl[0]] = -1j * (av @ np.linalg.solve(G, bw @ V))
    return r, c


def _split_by(values, tol):
    """Index groups of ``values`` (complex) closer than tol |value| to a neighbour."""
    order = np.argsort(values.imag, kind="stable")
    v = values[order]
    gap = np.abs(np.diff(v)) > tol * np.maximum(np.abs(v[1:]), np.abs(v[:-1]))
    starts = np.concatenate([[0], np.flatnonzero(gap) + 1, [v.size]])
    return [order[s0:s1] for s0, s1 in zip(starts[:-1], starts[1:], strict=True)]


@collective("effective_mass")
def effective_mass(model, omega, *, method="direct", modes=None, comm=None, groups=None,
                   check=3, options_prefix="gs_meff_", solver_parameters=None,
                   progress=None) -> EffectiveMass:
    """The complex effective mass M~(omega) of a linear model (PHYSICS.md section 6).

    Parameters
    ----------
    model : LinearModel
        The packing's linear model (its damping and friction are used).
    omega : float or array_like, shape (k,)
        Angular frequencies in rad/s, finite and >= 0; omega = 0 is the static
        limit (the mobile mass).
    method : {"direct", "modal"}
        "direct": a sparse solve of H(omega) u = f_w per frequency, to the
        residual of an LU solve. "modal": the expansion over ``modes`` (no
        linear solve when the set is complete).
    modes : ModeSet, optional
        Modal only: eigenpairs of this model with vectors
        (:func:`granslepc.modes.solve_modes`), the Re omega >= 0 half or both
        halves. Complete (all 2n eigenvalues): the exact expansion. Partial (a
        window): the static correction c = M~(0) - sum r_n / omega_n (one LU of
        K) and a truncation estimate from direct solves at ``check``
        frequencies (the smallest, the largest and evenly spaced between).
    comm : mpi4py or PETSc communicator, optional
        Must be the model's (default).
    groups : int, optional
        Direct: number of rank groups the frequencies are split across, each
        with its own copy of H; 1 solves one distributed problem per frequency.
        Default: one group per rank up to SPLIT_MAX dofs, else 1.
    check : int
        Modal from a partial set: number of direct check frequencies (>= 1).
    options_prefix : str
        PETSc options prefix of the KSP (command line wins), e.g.
        ``-gs_meff_pc_factor_mat_solver_type superlu_dist``.
    solver_parameters : dict, optional
        KSP/PC options without the prefix, inserted around setFromOptions.
    progress : callable, optional
        ``progress(done, total)`` after each direct solve, on every rank, with
        the counts of that rank's group (rank 0's calls suffice for a bar).

    Returns
    -------
    EffectiveMass
        Identical on every rank; M~ in kg.

    Raises
    ------
    InputError
        Negative or non-finite omega, an unknown method, modes missing or from
        another model, a model without wall contacts, H(omega) singular.
    AccuracyError
        A direct solve with a backward error above DIRECT_ETA.

    Notes
    -----
    Collective on the model's communicator. The direct cost is zero to two
    triangular solves with a factorization of H per frequency (about one on
    a closely spaced sweep) and two to four sparse products, plus a numeric
    factorization every few (closely spaced) to every (widely spaced)
    frequencies; ``info`` counts both ("factorizations",
    "krylov_iterations"). The modal cost is two sparse products with the
    eigenvectors plus O(k x 2n) for the sum.
    """
    w = _check_omega(omega)
    if method not in ("direct", "modal"):
        raise InputError(f"method must be 'direct' or 'modal', got {method!r}")
    if not isinstance(options_prefix, str) or not options_prefix:
        raise InputError("options_prefix must be a non-empty string such as 'gs_meff_'")
    if not hasattr(model, "wall_force") or not hasattr(model, "comm"):
        raise InputError("effective_mass needs a LinearModel (its wall coupling and mass "
                         f"weights); got {type(model).__name__}")
    mpi = mpi_comm(model.comm)
    if comm is not None:
        from mpi4py import MPI
        if MPI.Comm.Compare(mpi, mpi_comm(comm)) not in (MPI.IDENT, MPI.CONGRUENT):
            raise InputError("comm differs from the communicator of the model's matrices")
    check_agree(mpi, "effective_mass", omega=w, method=method, groups=groups)
    kw_norm = model.wall_stiffness.norm()
    if not kw_norm > 0:
        raise InputError("the model has no contact with the walls (K_mw 1_wz = 0): the "
                         "shaken cup does not touch the packing")
    tu, mu = float(model.time_unit), float(model.mass_unit)
    common = {"xi": float(model.xi), "damping_model": str(model.damping.model),
              "friction": str(model.friction)}
    if method == "direct":
        if modes is not None:
            raise InputError("modes are used by method='modal' only")
        values, info = _sweep(model, w * tu, groups, options_prefix, solver_parameters,
                              progress)
        return EffectiveMass(omega=w, mass=values * mu, method="direct", info=info, **common)

    if modes is None:
        raise InputError("method='modal' needs modes= (a ModeSet of this model with vectors)")
    poles, r, c, eta, dropped = _residues(model, modes, mpi)
    fu = float(model.frequency_unit)
    complete = poles.size + 2 * dropped == 2 * model.n_dof
    info = {"modes": int(poles.size), "complete": bool(complete), "max_backward_error": eta,
            "uncoupled_zero_modes": dropped}
    if complete:
        constant = complex(c.sum())
        truncation = None
    else:
        if not (isinstance(check, (int, np.integer)) and not isinstance(check, bool)
                and check >= 1):
            raise InputError(f"check must be an integer >= 1, got {check!r}")
        try:
            static, _ = _sweep(model, np.zeros(1), groups, options_prefix, solver_parameters,
                               None)
        except InputError as exc:
            raise InputError(f"the ModeSet holds {poles.size + 2 * dropped} of the "
                             f"{2 * model.n_dof} eigenvalues, and the static correction of "
                             f"an incomplete set needs K, which is singular: {exc}") from None
        constant = complex(static[0] - (r / poles).sum())
        probe = np.unique(np.quantile(w, np.linspace(0.0, 1.0, int(check))))
        direct, _ = _sweep(model, probe * tu, groups, options_prefix, solver_parameters, None)
        modal = _modal_sum(poles, r, constant, probe * tu)
        truncation = float(np.abs(modal - direct).max() * mu)
        info.update(check_omega=probe, check_error=np.abs(modal - direct) * mu)
        log.info("modal effective mass from %d of %d eigenvalues: truncation estimate "
                 "%.3g kg", poles.size, 2 * model.n_dof, truncation)
    mass = _modal_sum(poles, r, constant, w * tu) * mu
    return EffectiveMass(omega=w, mass=mass, method="modal", poles=poles * fu,
                         residues=r * mu * fu, constant=constant * mu, truncation=truncation,
                         info=info, **common)


class _CallableModule(types.ModuleType):
    """The module, callable as :func:`effective_mass`.

    ``granslepc.effective_mass`` names both this module and its main function:
    once the module is imported, Python binds the package attribute to the
    module, so the module itself must behave as the function.
    """

    def __call__(self, *args, **kwargs):
        return effective_mass(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
