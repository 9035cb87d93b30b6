"""Continuation in the damping time xi: mode trajectories and critical damping.

- :func:`trace_modes` -> :class:`Trajectories`: each mode followed from its
  undamped frequency by a tangent predictor and a Newton corrector on the
  bordered system, through its exceptional point (critical damping xi_c,
  solved for directly) and along both overdamped branches beyond;
- :mod:`~granslepc.continuation.tracer`: the predictor, corrector,
  step-acceptance rule and exceptional-point solve;
- :mod:`~granslepc.continuation.operators`: the family
  ``omega^2 M + i omega xi C - K`` with MUMPS (PETSc) or LAPACK solves.
"""

from .trace import trace_modes
from .trajectories import Trajectories

__all__ = ["trace_modes", "Trajectories"]
