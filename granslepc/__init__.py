"""granslepc: damped vibrations of granular packings.

Pipeline: Packing -> dem (packings) -> network (contacts) -> model (M, K, B)
-> problem (quadratic eigenproblem) -> modes (complex normal modes)
-> continuation (mode trajectories in the damping xi, critical damping).

PETSc-bound names (LinearModel, QuadraticEigenproblem, solve_modes, ...) are
imported on first use, so that the geometry and DEM parts load without PETSc.
Importing granslepc puts the complex PETSc/SLEPc build first on ``sys.path``
(:func:`granslepc._petsc.use_complex_build`, which imports nothing), so that
petsc4py and slepc4py imported next to granslepc are the build it uses.
The shipped packings: :mod:`granslepc.data`.
"""

from importlib import import_module

from . import data
from ._petsc import use_complex_build
from ._version import __version__
from .errors import (
    AccuracyError,
    CatalogError,
    ContinuationWarning,
    ConvergenceError,
    GranslepcError,
    InputError,
    PackingFileError,
    PetscBuildError,
)
from .grains import Grains
from .packing import Packing

use_complex_build()

_LAZY = {
    "generate_packing": "granslepc.dem",
    "Simulation": "granslepc.dem",
    "ContactNetwork": "granslepc.network",
    "LinearModel": "granslepc.model",
    "Damping": "granslepc.model",
    "QuadraticEigenproblem": "granslepc.problem",
    "solve_modes": "granslepc.modes",
    "ModeSet": "granslepc.modes",
    "solve_state_space": "granslepc.modes",
    "determinant_zeros": "granslepc.modes",
    "effective_mass": "granslepc.effective_mass",
    "EffectiveMass": "granslepc.effective_mass",
    "shake": "granslepc.dem.shaking",
    "trace_modes": "granslepc.continuation",
    "Trajectories": "granslepc.continuation",
    "Catalog": "granslepc.io.catalog",
}

__all__ = ["__version__", "data", "Grains", "Packing", "GranslepcError", "InputError",
           "PackingFileError", "CatalogError", "PetscBuildError", "ConvergenceError",
           "AccuracyError", "ContinuationWarning",
           *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'granslepc' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
