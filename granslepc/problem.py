"""The quadratic eigenproblem of a damped linear model, in the omega-form.

PHYSICS.md section 4: with time dependence ``exp(-i omega t)`` the dynamic
stiffness is ``H(omega) = -omega^2 M - i omega B + K`` and the normal modes are
the roots of

    P(omega) x = (omega^2 M + i omega B - K) x = -H(omega) x = 0,

a polynomial eigenproblem with coefficients ``[-K, iB, M]``, lowest degree
first (the order ``SLEPc.PEP.setOperators`` takes). The substitution
``omega = i lambda`` gives the real symmetric lambda-form
``Q(lambda) = lambda^2 M + lambda B + K = -P(omega)`` (the state-space form of
the paper, ``omega_n = i lambda_n``).

A :class:`QuadraticEigenproblem` holds M, B, K as distributed PETSc AIJ
matrices in the units the solver works in (reduced units for a packing) and
``frequency_unit``, the factor that turns those omega into SI rad/s. It knows
when ``B = xi K`` (proportional damping), so that mode sets can report the
undamped frequency ``omega_n0`` each mode continues from.
"""

from __future__ import annotations

import logging
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ._mpi import check_agree, petsc_comm, release
from ._petsc import PETSc, SLEPc
from .assembly import petsc_aij
from .errors import ConvergenceError, InputError

__all__ = ["QuadraticEigenproblem", "as_problem"]

log = logging.getLogger(__name__)

_EPS = np.finfo(float).eps


def _to_petsc(name, A, comm, n_expected=None):
    """A PETSc AIJ matrix (complex scalars) from scipy sparse, numpy or PETSc input."""
    if isinstance(A, PETSc.Mat):
        rows, cols = A.getSize()
        if rows != cols:
            raise InputError(f"{name} must be square, got shape ({rows}, {cols})")
        if A.getType() not in ("seqaij", "mpiaij", "aij"):
            A = A.convert("aij")
        return A
    if sp.issparse(A):
        A = sp.csr_matrix(A)
    else:
        try:
            A = np.asarray(A)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name} must be a numeric matrix ({exc})") from None
        if A.ndim != 2:
            raise InputError(f"{name} must be a 2-d matrix, got an array of shape {A.shape}")
        if A.dtype.kind not in "biufc":
            raise InputError(f"{name} must be a numeric matrix, got entries of type {A.dtype}")
        A = sp.csr_matrix(A)
    if A.shape[0] != A.shape[1]:
        raise InputError(f"{name} must be square, got shape {A.shape}")
    if A.shape[0] == 0:
        raise InputError(f"{name} is empty (n = 0): the problem has no degrees of freedom")
    if np.iscomplexobj(A.data) and np.any(A.data.imag != 0):
        raise InputError(f"{name} must be real (symmetric); it has complex entries")
    n = A.shape[0]
    if n_expected is not None and n != n_expected:
        raise InputError(f"M, B and K must have the same shape; {name} is {A.shape}, "
                         f"expected ({n_expected}, {n_expected})")
    if not np.all(np.isfinite(A.data)):
        raise InputError(f"{name} has non-finite entries (nan or inf)")
    layout = PETSc.Vec().createMPI(n, comm=comm)
    r0, r1 = layout.getOwnershipRange()
    layout.destroy()
    loc = A[r0:r1]
    loc.sort_indices()
    return petsc_aij(loc, n, 1, comm)


def _fingerprint_input(A):
    """What must agree across ranks of a from_matrices input (its entries, numpy/scipy).

    A PETSc Mat is distributed: only its type is compared.
    """
    if A is None or isinstance(A, PETSc.Mat):
        return type(A).__name__
    if sp.issparse(A):
        A = sp.csr_matrix(A)
        return [A.shape, A.indptr, A.indices, A.data]
    try:
        return np.asarray(A)
    except Exception:
        return repr(A)


def _local_csr(A: PETSc.Mat) -> sp.csr_matrix:
    """The rows this rank owns, as a scipy CSR matrix (n_local, n)."""
    r0, r1 = A.getOwnershipRange()
    indptr, indices, data = A.getValuesCSR()
    return sp.csr_matrix((data, indices, indptr), shape=(r1 - r0, A.getSize()[1]))


#: Options prefix of the Lanczos EPS that estimates the coefficients' 2-norms.
NORM_PREFIX = "gs_modes_norm_"


def _spectral_radius(A: PETSc.Mat, comm, Bm: PETSc.Mat | None = None) -> float:
    """Largest |eigenvalue| of a Hermitian A (or of the pencil (A, Bm)), 1e-8 relative.

    SLEPc EPS with the options prefix ``gs_modes_norm_`` (command line wins).
    """
    eps = SLEPc.EPS().create(comm)
    eps.setOptionsPrefix(NORM_PREFIX)
    eps.setOperators(A, Bm)
    eps.setProblemType(SLEPc.EPS.ProblemType.HEP if Bm is None else SLEPc.EPS.ProblemType.GHEP)
    eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.LARGEST_MAGNITUDE)
    n = A.getSize()[0]
    eps.setDimensions(nev=1, ncv=min(n, 20), mpd=min(n, 20))
    eps.setTolerances(tol=1e-8, max_it=1000)
    eps.getST().setType(SLEPc.ST.Type.SHIFT)
    if Bm is not None:
        ksp = eps.getST().getKSP()
        ksp.setType(PETSc.KSP.Type.PREONLY)
        ksp.getPC().setType(PETSc.PC.Type.JACOBI)  # only used for a diagonal Bm
    try:
        eps.setFromOptions()
        eps.solve()
        if eps.getConverged() < 1:
            raise ConvergenceError("the Lanczos estimate of a matrix 2-norm did not converge; "
                                   f"raise -{NORM_PREFIX}eps_max_it")
        return float(abs(eps.getEigenvalue(0)))
    finally:
        release(eps.destroy)


class QuadraticEigenproblem:
    """``P(omega) x = (omega^2 M + i omega B - K) x = 0`` with real symmetric M, B, K.

    Build it with :meth:`from_model` or :meth:`from_matrices`; the constructor
    takes already validated PETSc matrices.

    Parameters
    ----------
    M, B, K : PETSc.Mat
        Mass, damping and stiffness, (n, n) AIJ, same row layout, real
        symmetric, M positive definite, in the problem's units.
    comm : PETSc.Comm
        Communicator of the matrices.
    frequency_unit : float
        rad/s per unit of omega in the problem's units (1.0 for SI matrices).
    xi : float or None
        If not None, ``B = xi K`` exactly (proportional damping; xi in the
        problem's time unit, 1/frequency_unit seconds); 0 for ``B = 0``.
    model : LinearModel or None
        The model the problem comes from (for :meth:`with_xi`).
    """

    def __init__(self, M, B, K, *, comm, frequency_unit=1.0, xi=None, model=None):
        self.comm = comm
        self.M, self.B, self.K = M, B, K
        self.frequency_unit = float(frequency_unit)
        self.xi = None if xi is None else float(xi)
        self.model = model

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_model(cls, model, *, validate=True) -> QuadraticEigenproblem:
        """The eigenproblem of a :class:`granslepc.LinearModel` (reduced units).

        With ``model.damping.model == "proportional"`` the problem knows
        ``B = xi_reduced K``, ``xi_reduced = model.xi / model.time_unit``.

        Collective on model.comm.
        """
        if not all(hasattr(model, a) for a in ("M", "B", "K", "frequency_unit", "time_unit")):
            raise InputError(f"from_model needs a LinearModel, got {type(model).__name__}")
        comm = petsc_comm(getattr(model, "comm", None))
        xi = None
        damping = getattr(model, "damping", None)
        if damping is not None and getattr(damping, "model", None) == "proportional":
            xi = float(model.xi) / float(model.time_unit)
        prob = cls(model.M, model.B, model.K, comm=comm,
                   frequency_unit=float(model.frequency_unit), xi=xi, model=model)
        if validate:
            prob._validate()
        return prob

    @classmethod
    def from_matrices(cls, M, B, K, *, comm=None, frequency_unit=1.0,
                      xi=None) -> QuadraticEigenproblem:
        """The eigenproblem of given mass, damping and stiffness matrices.

        Parameters
        ----------
        M, B, K : scipy.sparse matrix, numpy array or PETSc.Mat
            (n, n) real symmetric; M positive definite; B may be None (zero).
            numpy/scipy input must be the same on every rank (each rank keeps
            its rows).
        comm : mpi4py or PETSc communicator, optional
            Default PETSc.COMM_WORLD.
        frequency_unit : float
            rad/s per unit of omega of these matrices (1.0: SI).
        xi : float, optional
            Declare ``B = xi K``; checked. If omitted, proportionality is
            detected (``||B - c K||_F <= 64 eps ||B||_F``, c from a Frobenius
            projection).

        Raises
        ------
        InputError
            Shapes, symmetry, non-finite or complex entries, M not positive
            definite, a declared xi that does not hold, or arguments that differ
            between ranks.

        Collective on comm.
        """
        comm = petsc_comm(comm)
        check_agree(comm, "QuadraticEigenproblem.from_matrices", frequency_unit=frequency_unit,
                    xi=xi, **{name: _fingerprint_input(A) for name, A in
                              (("M", M), ("B", B), ("K", K))})
        if isinstance(frequency_unit, bool) or not isinstance(frequency_unit, (int, float)) \
                or not np.isfinite(frequency_unit) or frequency_unit <= 0:
            raise InputError(f"frequency_unit must be a positive number, got {frequency_unit!r}")
        Mp = _to_petsc("M", M, comm)
        n = Mp.getSize()[0]
        Kp = _to_petsc("K", K, comm, n)
        if B is None:
            B = sp.csr_matrix((n, n))
        Bp = _to_petsc("B", B, comm, n)
        for name, A in (("K", Kp), ("B", Bp)):
            if A.getSize() != (n, n):
                raise InputError(f"M, B and K must have the same shape; {name} is "
                                 f"{A.getSize()}, M is ({n}, {n})")
        prob = cls(Mp, Bp, Kp, comm=comm, frequency_unit=frequency_unit)
        prob._validate()
        c = prob._proportionality()
        if xi is not None:
            if isinstance(xi, bool) or not isinstance(xi, (int, float)) or not np.isfinite(xi):
                raise InputError(f"xi must be a finite number (problem time units), got {xi!r}")
            if c is None or abs(c - xi) > 64 * _EPS * max(abs(xi), abs(c)):
                raise InputError(f"B is not xi*K for the declared xi = {xi!r}")
            prob.xi = float(xi)
        else:
            prob.xi = c
        return prob

    def with_xi(self, xi: float) -> QuadraticEigenproblem:
        """The same problem at another damping time xi (SI seconds), sharing K and C.

        Needs a problem built by :meth:`from_model`, or a proportional one.
        Collective on comm.
        """
        if self.model is not None:
            return QuadraticEigenproblem.from_model(self.model.with_xi(xi), validate=False)
        if self.xi is None:
            raise InputError("with_xi needs a problem from a LinearModel or with B = xi K")
        xr = float(xi) * self.frequency_unit
        B = self.K.copy()
        B.scale(xr)
        return QuadraticEigenproblem(self.M, B, self.K, comm=self.comm,
                                     frequency_unit=self.frequency_unit, xi=xr)

    # ---------------------------------------------------------------- validation
    def _validate(self):
        comm = self.comm.tompi4py()
        n = self.n
        for name, A in (("M", self.M), ("B", self.B), ("K", self.K)):
            if A.getSize() != (n, n):
                raise InputError(f"{name} has shape {A.getSize()}, expected ({n}, {n})")
            if A.getOwnershipRange() != self.M.getOwnershipRange():
                raise InputError(f"{name} has another row layout than M")
            loc = _local_csr(A)
            finite = comm.allreduce(bool(np.all(np.isfinite(loc.data))), op=_land())
            if not finite:
                raise InputError(f"{name} has non-finite entries (nan or inf)")
            amax = comm.allreduce(float(np.abs(loc.data).max(initial=0.0)), op=_max())
            imax = comm.allreduce(float(np.abs(loc.data.imag).max(initial=0.0)), op=_max())
            if imax > 4 * _EPS * amax:
                raise InputError(f"{name} must be real symmetric; its largest imaginary part "
                                 f"is {imax:.3g} (largest entry {amax:.3g})")
            At = A.transpose(PETSc.Mat())
            At.axpy(-1.0, A, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
            asym = At.norm(PETSc.NormType.INFINITY)
            At.destroy()
            if not asym <= 64 * _EPS * amax * max(1, self.n) ** 0.5:
                raise InputError(f"{name} is not symmetric: max row sum of |{name} - "
                                 f"{name}^T| is {asym:.3g} (largest entry {amax:.3g}); the "
                                 "modes assume real symmetric M, B, K")
        d = self.M.getDiagonal()
        dloc = d.getArray().real
        dmin = comm.allreduce(float(dloc.min(initial=np.inf)), op=_min())
        if not dmin > 0:
            raise InputError(f"M must be positive definite; its diagonal has an entry {dmin:.3g}")
        if not self.mass_is_diagonal:
            if n <= 6000:
                Mfull = self._gather(self.M).toarray().real
                try:
                    np.linalg.cholesky(Mfull)
                except np.linalg.LinAlgError:
                    raise InputError("M must be positive definite (its Cholesky "
                                     "factorization fails)") from None
            else:
                log.warning("M is not diagonal and too large for a dense check: positive "
                            "definiteness not verified")

    def _proportionality(self):
        """C with ``B = c K`` to 64 eps (Frobenius), or None."""
        comm = self.comm.tompi4py()
        Bl, Kl = _local_csr(self.B), _local_csr(self.K)
        bk = comm.allreduce(complex(Bl.multiply(Kl).sum()))
        kk = comm.allreduce(float(abs(Kl.multiply(Kl.conj()).sum())))
        bb = comm.allreduce(float(abs(Bl.multiply(Bl.conj()).sum())))
        if bb == 0:
            return 0.0
        if kk == 0:
            return None
        c = bk.real / kk
        dd = comm.allreduce(float(abs((Bl - c * Kl).multiply((Bl - c * Kl).conj()).sum())))
        if np.sqrt(dd) <= 64 * _EPS * np.sqrt(bb):
            return float(c)
        return None

    # ---------------------------------------------------------------- properties
    @property
    def n(self) -> int:
        """Number of degrees of freedom (global)."""
        return self.M.getSize()[0]

    @property
    def ownership_range(self) -> tuple[int, int]:
        """Rows owned by this rank, ``[r0, r1)``."""
        return self.M.getOwnershipRange()

    @property
    def is_proportional(self) -> bool:
        """True when ``B = xi K`` is known to hold (``xi`` is not None)."""
        return self.xi is not None

    @cached_property
    def mass_is_diagonal(self) -> bool:
        """True when M has no off-diagonal entries. Collective."""
        loc = _local_csr(self.M).tocoo()
        r0 = self.ownership_range[0]
        off = bool(np.any((loc.row + r0 != loc.col) & (loc.data != 0)))
        return not self.comm.tompi4py().allreduce(off, op=_lor())

    @cached_property
    def coefficients(self) -> tuple:
        """``(-K, iB, M)``: the omega-form coefficients, lowest degree first."""
        A0 = self.K.copy()
        A0.scale(-1.0)
        A1 = self.B.copy()
        A1.scale(1j)
        return (A0, A1, self.M)

    @property
    def lambda_coefficients(self) -> tuple:
        """``(K, B, M)``: the lambda-form coefficients, ``omega = i lambda``."""
        return (self.K, self.B, self.M)

    @cached_property
    def norms(self) -> tuple[float, float, float]:
        """Spectral norms ``(||M||_2, ||B||_2, ||K||_2)``, relative accuracy 1e-8.

        The 2-norm of a real symmetric matrix is its largest |eigenvalue|,
        computed by Lanczos (SLEPc EPS). Collective on comm.
        """
        out = []
        for A in (self.M, self.B, self.K):
            if A.norm(PETSc.NormType.FROBENIUS) == 0:
                out.append(0.0)
            elif A is self.M and self.mass_is_diagonal:
                out.append(float(A.getDiagonal().norm(PETSc.NormType.INFINITY)))
            elif A is self.B and self.xi is not None and self._norm_k is not None:
                out.append(abs(self.xi) * self._norm_k)
            else:
                val = _spectral_radius(A, self.comm)
                if A is self.K:
                    self._norm_k = val
                out.append(val)
        return tuple(out)

    _norm_k = None

    @cached_property
    def mass_min_eigenvalue(self) -> float:
        """Smallest eigenvalue of M (its smallest diagonal entry when diagonal). Collective."""
        if self.mass_is_diagonal:
            dloc = self.M.getDiagonal().getArray().real
            return self.comm.tompi4py().allreduce(float(dloc.min(initial=np.inf)), op=_min())
        return float(np.linalg.eigvalsh(self._gather(self.M).toarray().real).min())

    @cached_property
    def damping_bound(self) -> float:
        """Beta with ``-beta/2 <= Im omega`` for every mode with Re omega != 0.

        From ``x^H P(omega) x = 0``: ``omega = (-i b +- sqrt(4 m k - b^2)) / (2m)``
        with ``m = x^H M x``, ``b = x^H B x``, ``k = x^H K x``; Re omega != 0
        needs ``4mk > b^2`` and then ``Im omega = -b/(2m)``, so
        ``beta = ||B||_2 / lambda_min(M)`` bounds it. Collective.
        """
        return self.norms[1] / self.mass_min_eigenvalue

    def depth_bound(self, a: float = 0.0) -> float:
        """D with ``-D <= Im omega <= 0`` for every mode with ``Re omega >= a > 0``.

        With m, b, k as in :attr:`damping_bound`, such a mode has
        ``Im omega = -b/(2m)`` and ``|omega|^2 = k/m <= ||K||_2 / lambda_min(M)``, so
        ``D = min(beta/2, sqrt(||K||_2 / lambda_min(M) - a^2))``: for heavy damping far
        tighter than beta/2 alone. Collective.
        """
        top = self.norms[2] / self.mass_min_eigenvalue
        return float(min(0.5 * self.damping_bound, np.sqrt(max(top - a * a, 0.0))))

    def to_scipy(self) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """``(M, B, K)`` as real scipy CSR matrices, gathered on every rank. Collective."""
        return tuple(sp.csr_matrix(self._gather(A).real) for A in (self.M, self.B, self.K))

    def _gather(self, A: PETSc.Mat) -> sp.csr_matrix:
        loc = _local_csr(A)
        if self.comm.size == 1:
            return loc
        parts = self.comm.tompi4py().allgather(loc)
        return sp.vstack(parts).tocsr()

    def evaluate(self, omega: complex) -> PETSc.Mat:
        """The matrix ``P(omega) = omega^2 M + i omega B - K`` (a new AIJ Mat). Collective."""
        P = self.K.copy()
        P.scale(-1.0)
        P.axpy(1j * omega, self.B, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        P.axpy(omega * omega, self.M, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        return P

    def derivative(self, omega: complex) -> PETSc.Mat:
        """The matrix ``P'(omega) = 2 omega M + i B`` (a new AIJ Mat). Collective."""
        D = self.B.copy()
        D.scale(1j)
        D.axpy(2 * omega, self.M, structure=PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        return D

    def undamped_frequencies(self) -> np.ndarray:
        """All ``omega_n0 >= 0`` (problem units) from a dense eigh of (K, M), ascending.

        For small and medium problems (dense, O(n^3)). Collective.
        """
        import scipy.linalg as sla
        M, _, K = self.to_scipy()
        w2 = sla.eigh(K.toarray(), M.toarray(), eigvals_only=True)
        return np.sqrt(np.clip(w2, 0.0, None))

    def __repr__(self):
        damping = "B = 0" if self.xi == 0 else (f"B = {self.xi:.6g} K" if self.xi is not None
                                                   else "general B")
        return (f"QuadraticEigenproblem(n={self.n}, {damping}, "
                f"frequency_unit={self.frequency_unit:.6g} rad/s, ranks={self.comm.size})")


def _max():
    from mpi4py import MPI
    return MPI.MAX


def _min():
    from mpi4py import MPI
    return MPI.MIN


def _land():
    from mpi4py import MPI
    return MPI.LAND


def _lor():
    from mpi4py import MPI
    return MPI.LOR


def as_problem(problem, comm=None) -> QuadraticEigenproblem:
    """A QuadraticEigenproblem from one or from a LinearModel; ``comm`` must match. Collective."""
    if not isinstance(problem, QuadraticEigenproblem):
        if hasattr(problem, "K") and hasattr(problem, "M") and hasattr(problem, "frequency_unit"):
            problem = QuadraticEigenproblem.from_model(problem)
        else:
            raise InputError("needs a QuadraticEigenproblem (or a LinearModel) as problem, "
                             f"got {type(problem).__name__}")
    if comm is not None:
        from mpi4py import MPI

        from ._mpi import mpi_comm
        if MPI.Comm.Compare(mpi_comm(problem.comm), mpi_comm(comm)) not in (MPI.IDENT,
                                                                          MPI.CONGRUENT):
            raise InputError("comm differs from the communicator of the problem's matrices")
    return problem
