"""The interface every mode solver implements, and the built-in strategies' names.

A strategy is one class: it takes the problem and its options, and turns a
request (:mod:`granslepc.modes.requests`) into raw eigenpairs::

    class MySolver(ModeSolver):
        name = "mine"
        requests = (NearTarget,)          # the request types pairs() handles

        def pairs(self, request, *, tol):
            ...                            # problem units
            return Pairs(omega, X_local, method="mine")

``solve_modes(problem, nev=..., target=..., method=MySolver)`` then validates,
folds, merges, refines and checks its pairs like those of the built-in
strategies; a strategy that handles :class:`NearTarget` also serves windows
(shifts marched across them, with the independent count). Nothing else needs
editing.

A strategy that can return eigenvalues alone sets ``skips_vectors = True`` and
accepts ``pairs(request, tol=, vectors=False)``, returning a complete set
(``Pairs.complete``) with ``vectors=None``; ``solve_modes(..., vectors=False,
errors=False)`` then asks it for that (the backward errors are not computed).
"""

from __future__ import annotations

from .._mpi import release
from .options import OptionsManager

__all__ = ["ModeSolver", "supports"]


class ModeSolver:
    """Base of the mode-solver strategies (PEPSolver, DenseSolver, StateSpaceSolver, ...).

    Parameters
    ----------
    problem : QuadraticEigenproblem
    options_prefix : str
        Non-empty PETSc options prefix (under ``gs_modes_`` by default).
    solver_parameters : dict, optional
        PETSc/SLEPc options without the prefix.

    Subclasses set ``name`` and ``requests`` and implement :meth:`pairs`; those
    that own PETSc objects free them in :meth:`destroy` (also on ``with``
    exit). Collective on problem.comm.
    """

    name = ""
    requests = ()
    skips_vectors = False

    def __init__(self, problem, *, options_prefix="gs_modes_", solver_parameters=None):
        self.problem = problem
        self.options = OptionsManager(solver_parameters, options_prefix)

    def pairs(self, request, *, tol):
        """Raw eigenpairs (:class:`~granslepc.modes.requests.Pairs`) for ``request``."""
        raise NotImplementedError(f"{type(self).__name__}.pairs")

    def destroy(self):
        """Free the PETSc/SLEPc objects (none here)."""

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        release(self.destroy, error=exc)  # after the ranks agreed, if this one raised
        return False


def supports(strategy, request_type) -> bool:
    """Whether ``strategy`` (a class) serves ``request_type``, directly or by marching."""
    from .requests import NearTarget, Window
    handled = tuple(getattr(strategy, "requests", ()))
    return request_type in handled or (request_type is Window and NearTarget in handled)
