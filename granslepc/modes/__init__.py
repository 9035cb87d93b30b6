"""Complex normal modes of ``(omega^2 M + i omega B - K) x = 0``.

- :func:`solve_modes` -> :class:`ModeSet`: SLEPc PEP (nev near a target, or a
  window with an independent count) or the dense path;
- cross-checks usable on their own: :func:`solve_state_space` (the paper's
  state-space matrix with SLEPc EPS) and :func:`determinant_zeros` (Newton on
  log det H);
- :class:`PEPSolver`: the reusable SLEPc object (continuation);
- :func:`undamped_modes` (sparse, SLEPc) and :func:`damped_estimate` (the
  damped frequency an undamped mode predicts: targets, starting points);
- :func:`backward_errors`, :func:`refine_pairs`.
"""

from .determinant import determinant_zeros
from .modeset import ModeSet
from .pep import PEP_TYPES, PEPSolver
from .refine import backward_errors, refine_pairs
from .solve import solve_modes
from .statespace import solve_state_space
from .undamped import damped_estimate, undamped_modes

__all__ = ["solve_modes", "ModeSet", "PEPSolver", "PEP_TYPES", "solve_state_space",
           "determinant_zeros", "backward_errors", "refine_pairs", "undamped_modes",
           "damped_estimate"]
