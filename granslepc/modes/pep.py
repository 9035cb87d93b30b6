"""SLEPc PEP with shift-and-invert for ``(omega^2 M + i omega B - K) x = 0``.

:class:`PEPSolver` owns one ``SLEPc.PEP`` and can be reused with new
operators, a new target and an initial space (continuation in xi). Defaults,
all set explicitly (SLEPc 3.18 and later read omitted arguments differently):

- type TOAR on the omega-form ``[-K, iB, M]``, problem type GENERAL; STOAR
  runs on the real symmetric lambda-form ``[K, B, M]`` (``omega = i lambda``,
  problem type HERMITIAN), the only form in which its symmetric Lanczos applies,
  so it needs a target on the imaginary omega axis (a real lambda shift). Its
  Lanczos uses the indefinite pseudo-inner product of the symmetric
  linearization, which breaks down (SLEPc reason DIVERGED_BREAKDOWN, e.g. on the
  cloud of damped modes of the N = 400 frictional packing) unless the problem
  is hyperbolic, every mode overdamped (Campos and Roman 2016): STOAR is
  accepted only with a certificate of that (``counting.overdamped_shift``,
  dense, n <= counting.DENSE_MAX) and refused up front otherwise;
- QARNOLDI without scaling (SLEPc 3.18 mis-scales its target otherwise);
- ST sinvert at the target, KSP preonly + LU by MUMPS (serial and parallel,
  see DEFAULT_LU), with partial pivoting up to ``_slepc.PARTIAL_PIVOTING_MAX``
  rows; JD gets ST precond with the same LU as preconditioner;
- scaling PEP_SCALE_SCALAR with ``alpha = sqrt(||K||_2 / ||M||_2)`` (Fan,
  Lin, Van Dooren), relative convergence test, refinement NONE (granslepc
  refines itself, see :mod:`granslepc.modes.refine`; slepc4py 3.18's
  ``setRefine`` without a scheme would ask for MBE);
- ``which = TARGET_MAGNITUDE``.

Every option can be overridden with the solver's prefix (``-gs_modes_pep_type
qarnoldi``, ``-gs_modes_st_pc_factor_mat_solver_type mumps``); the command
line wins over ``solver_parameters``.

Known traps handled here: ``PEPSetTarget`` alone does not reset a solved PEP,
so every solve calls ``setOperators`` again; TOAR uses only the first two
vectors of an initial space, so only those are passed.
"""

from __future__ import annotations

import logging

import numpy as np

from .._petsc import PETSc, SLEPc
from ..errors import ConvergenceError, InputError
from . import counting
from ._slepc import DEFAULT_LU, direct_st, factor_defaults, setup_error
from .finalize import accepted_error
from .requests import NearTarget, Pairs
from .strategy import ModeSolver

__all__ = ["PEPSolver", "PEP_TYPES", "DEFAULT_LU"]

log = logging.getLogger(__name__)

PEP_TYPES = ("toar", "stoar", "qarnoldi", "linear", "jd")



class PEPSolver(ModeSolver):
    """Reusable shift-and-invert PEP solver of one :class:`QuadraticEigenproblem`.

    As a strategy it serves :class:`NearTarget` requests (and so windows, by
    marching shifts); :meth:`solve` is the direct call (continuation in xi).

    Parameters
    ----------
    problem : QuadraticEigenproblem
    options_prefix : str
        Non-empty PETSc options prefix.
    solver_parameters : dict, optional
        Options without the prefix, e.g. ``{"pep_type": "qarnoldi", "pep_max_it": 300}``.

    Collective on problem.comm.
    """

    name = "pep"
    requests = (NearTarget,)

    def __init__(self, problem, *, options_prefix="gs_modes_", solver_parameters=None):
        super().__init__(problem, options_prefix=options_prefix,
                         solver_parameters=solver_parameters)
        self.pep = None
        self.last_options = {}

    def pairs(self, request, *, tol):
        """Converged pairs near ``request.target`` (problem units).

        SLEPc is asked for :func:`accepted_error` of ``tol``: a Krylov method
        converges geometrically, so the extra digits cost a restart or two, while
        refining a pair afterwards costs an LU per Newton step (on the synthetic
        1e4-grain problem, 50 pairs at SLEPc tol 1e-10 had eta up to 7e-12, and
        each LU of P(w) there takes 4-6 s).
        """
        nev = min(int(request.nev), 2 * self.problem.n)
        omega, X = self.solve(complex(request.target), nev, tol=accepted_error(tol))
        return Pairs(omega, X, f"pep:{self.pep_type}", dict(self.last_options))

    def _hyperbolic(self) -> bool:
        """Whether every mode is certified overdamped (computed once per problem). Collective."""
        if getattr(self, "_certified", (None, None))[0] is not self.problem:
            self._certified = (self.problem, counting.certify_overdamped(self.problem) is not None)
        return self._certified[1]

    def set_problem(self, problem):
        """Use new operators (same size and layout) in the next solve."""
        if problem.n != self.problem.n:
            raise InputError("PEPSolver.set_problem: the new problem has another size")
        self.problem = problem

    @property
    def pep_type(self) -> str:
        """The PEP type the next solve uses (command line first)."""
        t = str(self.options.value("pep_type", "toar")).lower()
        if t not in PEP_TYPES:
            raise InputError(f"pep_type {t!r} is not one of {', '.join(PEP_TYPES)} "
                             f"(option -{self.options.prefix}pep_type)")
        return t

    def _configure(self, target: complex, nev: int, tol: float, max_it: int,
                   initial_space=None):
        prob = self.problem
        comm = prob.comm
        ptype = self.pep_type
        lam_form = ptype == "stoar"
        if lam_form and abs(complex(target).real) > 1e-12 * abs(target):
            raise InputError(
                "pep_type stoar works on the real symmetric lambda-form (omega = i lambda) "
                "and needs a real shift lambda, i.e. a target on the imaginary omega axis "
                f"(overdamped modes); got target {target:.6g}. Use toar for other targets")
        if lam_form and not self._hyperbolic():
            raise InputError(
                "pep_type stoar needs a hyperbolic problem (every mode overdamped): its "
                "Lanczos uses the indefinite inner product of the symmetric linearization, "
                "which breaks down on underdamped modes, and no certificate mu with "
                "mu^2 M + mu B + K negative definite was found (counting.overdamped_shift, "
                f"n <= {counting.DENSE_MAX}); use toar")
        if self.pep is None:
            self.pep = SLEPc.PEP().create(comm)
            self.pep.setOptionsPrefix(self.options.prefix)
        pep = self.pep
        ops = list(prob.lambda_coefficients if lam_form else prob.coefficients)
        pep.setOperators(ops)  # also resets a solved PEP
        pep.setType(ptype)
        pep.setProblemType(SLEPc.PEP.ProblemType.HERMITIAN if lam_form
                           else SLEPc.PEP.ProblemType.GENERAL)
        n = prob.n
        # 3 nev: on the synthetic 1e4-grain problem (n = 55674, 50 pairs, tol 1e-12)
        # 151 took 3 restarts and 69 s where 101 took 8 and 99 s (MUMPS solves dominate)
        ncv = min(2 * n, max(3 * nev, nev + 15))
        pep.setDimensions(nev=nev, ncv=ncv, mpd=ncv)
        pep.setTolerances(tol=tol, max_it=max_it)
        pep.setConvergenceTest(SLEPc.PEP.Conv.REL)
        nM, _, nK = prob.norms
        alpha = float(np.sqrt(nK / nM)) if nK > 0 else 1.0
        sigma = -1j * target if lam_form else target
        # QARNOLDI in SLEPc 3.18 with scalar scaling and sinvert converges to the
        # eigenvalues near a wrongly scaled target (seen on the N = 14 packing):
        # no scaling for it (reduced units keep its coefficients of order one)
        scale = SLEPc.PEP.Scale.NONE if ptype == "qarnoldi" else SLEPc.PEP.Scale.SCALAR
        pep.setScale(scale, alpha=alpha, Dl=None, Dr=None, its=5,
                     lbda=float(abs(target)) if target != 0 else 1.0)
        pep.setRefine(SLEPc.PEP.Refine.NONE, npart=1, tol=tol, its=1,
                      scheme=SLEPc.PEP.RefineScheme.SCHUR)
        pep.setTarget(sigma)
        pep.setWhichEigenpairs(SLEPc.PEP.Which.TARGET_MAGNITUDE)
        direct_st(pep.getST(), SLEPc.ST.Type.PRECOND if ptype == "jd" else SLEPc.ST.Type.SINVERT)
        if ptype == "linear":
            pep.setLinearExplicitMatrix(False)
        if initial_space is not None and len(initial_space):
            pep.setInitialSpace(list(initial_space)[:2])
        with self.options.inserted_options(defaults=factor_defaults(n)):
            pep.setFromOptions()
        return lam_form

    def solve(self, target: complex, nev: int, *, tol=1e-10, max_it=None,
              initial_space=None):
        """Converged eigenpairs near ``target`` (problem units).

        Parameters
        ----------
        target : complex
            Shift and target, problem units.
        nev : int
            Number of eigenpairs wanted (SLEPc may return more).
        tol : float
            SLEPc relative tolerance.
        max_it : int, optional
            Maximum restarts (default max(100, 10 nev)).
        initial_space : list of PETSc.Vec, optional
            Only the first two are used (TOAR).

        Returns
        -------
        omega : (nconv,) complex, problem units
        X_local : (n_local, nconv) complex, unit 2-norm columns

        Raises
        ------
        ConvergenceError
            Fewer than ``nev`` pairs converged; names the options to change.
        InputError
            The target is (numerically) an eigenvalue: P(target) is singular.

        Collective on problem.comm.
        """
        prob = self.problem
        max_it = int(max_it or max(100, 10 * nev))
        lam_form = self._configure(target, nev, tol, max_it, initial_space)
        max_it = self.pep.getTolerances()[1]
        pep = self.pep
        with self.options.inserted_options(check=True, defaults=factor_defaults(prob.n)):
            try:
                pep.setUp()
            except PETSc.Error as exc:
                raise setup_error(
                    exc, f"the shift-and-invert factorization of P({target:.6g}) failed; "
                    "the target is (numerically) an eigenvalue, e.g. a zero mode of rattlers "
                    "or floppy motions at omega = 0: choose a target away from it",
                    self.options.prefix) from None
            self._check_shift(target)
            pep.solve()
            self.last_options = self.options.used_options()
            self.last_options.update({f"{self.options.prefix}pep_type": pep.getType(),
                                      f"{self.options.prefix}pep_tol": repr(tol)})
        nconv = pep.getConverged()
        reason = pep.getConvergedReason()
        if nconv < nev:
            its = pep.getIterationNumber()
            raise ConvergenceError(
                f"SLEPc PEP ({pep.getType()}) converged {nconv} of {nev} eigenpairs near "
                f"{target:.6g} in {its} iterations (reason {reason}); raise "
                f"-{self.options.prefix}pep_max_it (now {max_it}) or "
                f"-{self.options.prefix}pep_ncv, or loosen the tolerance (SLEPc tol now "
                f"{tol:.1e})")
        omega = np.empty(nconv, dtype=complex)
        r0, r1 = prob.ownership_range
        X = np.empty((r1 - r0, nconv), dtype=complex)
        mpi = prob.comm.tompi4py()
        xr = prob.M.createVecRight()
        for i in range(nconv):
            val = pep.getEigenpair(i, xr)
            omega[i] = 1j * val if lam_form else val
            x = xr.getArray()
            X[:, i] = x / np.sqrt(mpi.allreduce(np.sum(np.abs(x) ** 2)))
        xr.destroy()
        return omega, X

    def _check_shift(self, target):
        """Raise if P(target) is numerically singular: ||P|| ||P^-1 b|| / ||b|| > 1e-3/eps."""
        st = self.pep.getST()
        if st.getType() != SLEPc.ST.Type.SINVERT:
            return
        ksp = st.getKSP()
        A = ksp.getOperators()[0]
        b, y = A.createVecs()
        b.setRandom()
        try:
            ksp.solve(b, y)
        except PETSc.Error:
            y.set(np.inf)
        ratio = y.norm() * A.norm(PETSc.NormType.INFINITY) / b.norm()
        b.destroy()
        y.destroy()
        if not np.isfinite(ratio) or ratio > 1e-3 / np.finfo(float).eps:
            raise InputError(
                f"P({target:.6g}) is numerically singular (condition > {ratio:.1e}): the "
                "target coincides with an eigenvalue, e.g. a zero mode (rattlers, floppy "
                "motions at omega = 0). Choose a target away from it")

    def destroy(self):
        """Free the SLEPc object."""
        if self.pep is not None:
            self.pep.destroy()
            self.pep = None
