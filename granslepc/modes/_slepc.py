"""The SLEPc set-up shared by the mode solvers: shift-and-invert with a direct LU.

MUMPS is the LU package serially too: P(sigma), K - sigma M and A - sigma I are
indefinite, and PETSc's own LU does not pivot (on the N = 400 frictional
packing it was 6x slower and stalled TOAR). ``-<prefix>st_pc_factor_mat_solver_type
petsc`` selects it anyway.

Up to ``PARTIAL_PIVOTING_MAX`` rows the LU pivots as SuperLU does by default
(MUMPS's relative threshold CNTL(1) = 1 instead of its 0.01): the eigenvectors
are no more accurate than the solves that build them, and on the N = 400
frictional packing (n = 2400) the largest backward error of the 50 PEP pairs
nearest a target on the cloud fell from 4.7e-15 to 1.2e-15 for 1.7 % more fill
and no measurable time. On the synthetic 4000-grain packing (n = 22110) the
factorization took 25-60 % longer at the strict threshold and the solves gained
nothing measurable (relative residual 1.0e-14 against 7.9e-15), so larger
problems keep MUMPS's default. ``-<prefix>st_mat_mumps_cntl_1`` overrides it.
"""

from __future__ import annotations

from .._petsc import PETSc, SLEPc
from ..errors import InputError

__all__ = ["DEFAULT_LU", "PARTIAL_PIVOTING_MAX", "direct_st", "factor_defaults",
           "targeted_eps", "setup_error"]

DEFAULT_LU = "mumps"

#: Shifted matrices up to this many rows are factored with partial pivoting (module doc).
PARTIAL_PIVOTING_MAX = 10000


def factor_defaults(rows: int) -> dict:
    """The ST's own LU options (names under the solver's prefix) for a ``rows``-row shift.

    For :meth:`~granslepc.modes.options.OptionsManager.inserted_options`'s
    ``defaults``: the user's options win, and a MUMPS option left unread because
    another package was chosen is no error.
    """
    return {"st_mat_mumps_cntl_1": 1.0} if rows <= PARTIAL_PIVOTING_MAX else {}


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
