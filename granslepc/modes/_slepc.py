"""The SLEPc set-up shared by the mode solvers: shift-and-invert with a direct LU.

MUMPS is the LU package serially too: P(sigma), K - sigma M and A - sigma I are
indefinite, and PETSc's own LU does not pivot (on the N = 400 frictional
packing it was 6x slower and stalled TOAR). ``-<prefix>st_pc_factor_mat_solver_type
petsc`` selects it anyway.
"""

from __future__ import annotations

from .._petsc import PETSc, SLEPc
from ..errors import InputError

__all__ = ["DEFAULT_LU", "direct_st", "targeted_eps", "setup_error"]

DEFAULT_LU = "mumps"


def direct_st(st, st_type=SLEPc.ST.Type.SINVERT):
    """Give a spectral transformation the type ``st_type``, KSP preonly and an LU by MUMPS."""
    st.setType(st_type)
    ksp = st.getKSP()
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc = ksp.getPC()
    pc.setType(PETSc.PC.Type.LU)
    pc.setFactorSolverType(DEFAULT_LU)


def targeted_eps(eps, *, nev, ncv_max, tol, target):
    """Krylov-Schur for the ``nev`` eigenvalues nearest ``target``, shift-and-invert there.

    ncv = min(ncv_max, max(2 nev + 1, nev + 15)); relative convergence test;
    max_it = max(100, 10 nev). Every argument passed explicitly.
    """
    eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
    ncv = min(ncv_max, max(2 * nev + 1, nev + 15))
    eps.setDimensions(nev=nev, ncv=ncv, mpd=ncv)
    eps.setTolerances(tol=tol, max_it=max(100, 10 * nev))
    eps.setConvergenceTest(SLEPc.EPS.Conv.REL)
    eps.setTarget(target)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    direct_st(eps.getST())


#: PETSc error codes of a failed factorization: zero pivot in LU (71) or Cholesky
#: (81), and an error of the external package (76, MUMPS reports there).
_FACTOR_ERRORS = (71, 76, 81)


def setup_error(exc, singular: str, prefix: str):
    """The InputError for a failed ``setUp`` of a shift-and-invert solver.

    A failed factorization (``exc.ierr`` a factorization code) means the shift
    is (numerically) an eigenvalue: ``singular`` says so in the caller's terms.
    Anything else is a wrong setting (e.g. inconsistent dimensions from the
    solver parameters), reported as such with PETSc's message.
    """
    ierr = getattr(exc, "ierr", None)
    if ierr in _FACTOR_ERRORS:
        return InputError(f"{singular} (PETSc error {ierr})")
    text = " ".join(str(exc).split())
    return InputError(f"the solver set-up failed ({text}); check the solver parameters "
                      f"(options -{prefix}...)")
