"""The paper's state-space cross-check: ``A = [[0, I], [-M^-1 K, -M^-1 B]]`` with SLEPc EPS.

``y = [x, xdot]``, ``ydot = A y`` (Meirovitch); ``A y = lambda y`` and
``omega = i lambda``. The state is stored interleaved (state dof ``2i`` is
``x_i``, ``2i + 1`` is ``xdot_i``) so every rank owns the states of its own
rows. For a non-diagonal M the equivalent pencil
``([[0, I], [-K, -B]], [[I, 0], [0, M]])`` is solved instead (same
eigenvalues, no inverse formed).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from .._mpi import check_agree, collective, release
from .._petsc import PETSc, SLEPc
from ..errors import ConvergenceError, InputError
from ..problem import _local_csr, as_problem
from ._checks import choice, flag, number, positive_int, tolerance
from ._slepc import factor_defaults, targeted_eps
from .finalize import finalize
from .requests import All, NearTarget, Pairs
from .strategy import ModeSolver

__all__ = ["solve_state_space", "state_space_matrix", "StateSpaceSolver"]


def _interleave(blocks, nl, n):
    """Local rows (2 n_local, 2n) of a 2x2 block matrix in interleaved order.

    blocks : dict {(block_row, block_col): (n_local, n) sparse}.
    """
    rows, cols, vals = [], [], []
    for (ro, co), blk in blocks.items():
        c = blk.tocoo()
        rows.append(2 * c.row + ro)
        cols.append(2 * c.col + co)
        vals.append(c.data)
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(2 * nl, 2 * n))
    A.sort_indices()
    return A


def _petsc_from_local(A, n, comm):
    nl = A.shape[0]
    mat = PETSc.Mat().createAIJ(size=((nl, 2 * n), (nl, 2 * n)), comm=comm,
                                csr=(A.indptr.astype(PETSc.IntType),
                                     A.indices.astype(PETSc.IntType),
                                     A.data.astype(PETSc.ScalarType)))
    mat.assemble()
    return mat


def state_space_matrix(problem):
    """``(A, E)``: the state matrix (E None for diagonal M) or the pencil. Collective."""
    n = problem.n
    r0, r1 = problem.ownership_range
    nl = r1 - r0
    K, B, M = (_local_csr(X) for X in (problem.K, problem.B, problem.M))
    eye = sp.csr_matrix((np.ones(nl), (np.arange(nl), np.arange(r0, r1))), shape=(nl, n))
    if problem.mass_is_diagonal:
        minv = sp.diags(1.0 / problem.M.getDiagonal().getArray().real)
        A = _interleave({(0, 1): eye, (1, 0): -minv @ K, (1, 1): -minv @ B}, nl, n)
        return _petsc_from_local(A, n, problem.comm), None
    A = _interleave({(0, 1): eye, (1, 0): -K, (1, 1): -B}, nl, n)
    E = _interleave({(0, 0): eye, (1, 1): M}, nl, n)
    return _petsc_from_local(A, n, problem.comm), _petsc_from_local(E, n, problem.comm)


class StateSpaceSolver(ModeSolver):
    """The eigenvalues of the state matrix A nearest a target: SLEPc EPS, shift-and-invert.

    Krylov-Schur on ``A`` (or the pencil ``(A, E)`` for a non-diagonal M), the
    options under the solver's prefix (``-gs_modes_eps_type``...). ``nev``
    counts eigenvalues of A, both mirror halves. Collective on problem.comm.
    """

    name = "statespace"
    requests = (NearTarget,)

    def pairs(self, request, *, tol):
        """Converged pairs of A near ``request.target``, problem units (omega = i lambda)."""
        problem, manager = self.problem, self.options
        n = problem.n
        nev = int(request.nev)
        if not 1 <= nev <= 2 * n:
            raise InputError(f"nev must be in [1, 2n = {2 * n}], got {nev}")
        A, E = state_space_matrix(problem)
        eps = SLEPc.EPS().create(problem.comm)
        try:
            eps.setOptionsPrefix(manager.prefix)
            eps.setOperators(A, E)
            eps.setProblemType(SLEPc.EPS.ProblemType.NHEP if E is None
                               else SLEPc.EPS.ProblemType.GNHEP)
            targeted_eps(eps, nev=nev, ncv_max=2 * n, tol=tol, target=-1j * request.target)
            with manager.inserted_options(check=True, defaults=factor_defaults(2 * n)):
                eps.setFromOptions()
                eps.solve()
                used = manager.used_options()
            nconv = eps.getConverged()
            if nconv < nev:
                raise ConvergenceError(
                    f"state-space EPS converged {nconv} of {nev} eigenpairs; raise "
                    f"-{manager.prefix}eps_max_it or -{manager.prefix}eps_ncv")
            r0, r1 = problem.ownership_range
            omega = np.empty(nconv, complex)
            X = np.empty((r1 - r0, nconv), complex)
            y = A.createVecRight()
            mpi = problem.comm.tompi4py()
            for i in range(nconv):
                omega[i] = 1j * eps.getEigenpair(i, y)
                x = y.getArray()[0::2]
                X[:, i] = x / np.sqrt(mpi.allreduce(np.sum(np.abs(x) ** 2)))
            y.destroy()
        finally:  # also when SLEPc did not converge: nothing leaks
            release(eps.destroy, A.destroy, *([] if E is None else [E.destroy]))
        return Pairs(omega, X, "statespace", used)


@collective("solve_state_space")
def solve_state_space(problem, *, nev, target, tol=1e-10, vectors=True,
                      options_prefix="gs_modes_ss_", solver_parameters=None,
                      on_inaccurate="raise"):
    """Modes from the state-space matrix with SLEPc EPS (Krylov-Schur, shift-and-invert).

    Parameters
    ----------
    problem : QuadraticEigenproblem
    nev : int
        Eigenvalues of A nearest the target (both mirror halves count), at most 2n.
    target : float or complex
        rad/s; the EPS target is ``lambda_t = -i target / frequency_unit``.
    tol, vectors, options_prefix, solver_parameters, on_inaccurate
        As in :func:`solve_modes` (EPS options, e.g. ``-gs_modes_ss_eps_type``).

    Returns
    -------
    ModeSet
        The full set found (``is_half`` False), method "statespace", vectors the
        x-block of the state vectors; backward errors for the quadratic problem.

    Collective on problem.comm.
    """
    check_agree(getattr(problem, "comm", None), "solve_state_space",
                nev=nev, target=target, tol=tol, vectors=vectors, options_prefix=options_prefix,
                solver_parameters=solver_parameters, on_inaccurate=on_inaccurate)
    problem = as_problem(problem)
    nev = positive_int("nev", nev, 2 * problem.n, f" (nev must be in [1, 2n = {2 * problem.n}])")
    t = number("target", target) / problem.frequency_unit
    tolerance(tol)
    flag("vectors", vectors)
    choice("on_inaccurate", on_inaccurate, ("raise", "flag"))
    with StateSpaceSolver(problem, options_prefix=options_prefix,
                          solver_parameters=solver_parameters) as solver:
        found = solver.pairs(NearTarget(t, nev), tol=tol)
    order = np.argsort(np.abs(found.omega - t), kind="stable")[:nev]
    found = replace(found, omega=found.omega[order], vectors=found.vectors[:, order])
    return finalize(problem, found, All(), tol=tol, vectors=vectors,
                    on_inaccurate=on_inaccurate, half=False)
