"""Complex normal modes of ``(omega^2 M + i omega B - K) x = 0``.

- :func:`solve_modes` -> :class:`ModeSet`: validate the arguments, choose a
  strategy, run it, check its pairs;
- the strategies (one interface, ``pairs(request, tol=)``,
  :mod:`granslepc.modes.strategy`): :class:`PEPSolver` (SLEPc PEP, reusable:
  continuation), :class:`DenseSolver` (LAPACK), :class:`StateSpaceSolver`
  (the paper's state-space matrix with SLEPc EPS), :class:`DeterminantSolver`
  (Newton on log det H), :class:`ProportionalSolver` (``B = xi K``: the undamped
  problem and the closed-form roots; chosen by "auto"); the requests
  :class:`NearTarget`, :class:`Window`, :class:`All`, :class:`Starts`;
- cross-checks usable on their own: :func:`solve_state_space`,
  :func:`determinant_zeros`, :func:`dense_modes`;
- :func:`undamped_modes` (sparse, SLEPc) and :func:`damped_estimate` (the
  damped frequency an undamped mode predicts: targets, starting points);
- accuracy: :func:`accepted_error`, :func:`backward_errors`,
  :func:`pair_errors`, :func:`refine_pairs`.
"""

from .dense import DenseSolver, dense_modes
from .determinant import DeterminantSolver, determinant_zeros
from .finalize import accepted_error
from .modeset import ModeSet, WindowCount
from .pep import PEP_TYPES, PEPSolver
from .proportional import ProportionalSolver
from .refine import backward_errors, pair_errors, refine_pairs
from .requests import All, NearTarget, Pairs, Starts, Window
from .solve import METHODS, solve_modes
from .statespace import StateSpaceSolver, solve_state_space
from .strategy import ModeSolver
from .undamped import damped_estimate, undamped_modes

__all__ = ["solve_modes", "ModeSet", "WindowCount", "PEPSolver", "PEP_TYPES", "DenseSolver",
           "StateSpaceSolver", "DeterminantSolver", "ProportionalSolver", "ModeSolver", "METHODS",
           "NearTarget", "Window", "All", "Starts", "Pairs", "solve_state_space",
           "determinant_zeros", "dense_modes", "accepted_error", "backward_errors",
           "pair_errors", "refine_pairs", "undamped_modes", "damped_estimate"]
