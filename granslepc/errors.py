"""Exceptions raised by granslepc. Each names the problem in words."""

__all__ = ["GranslepcError", "InputError", "PackingFileError", "CatalogError",
           "PetscBuildError", "ConvergenceError", "ContinuationWarning", "AccuracyError"]


class GranslepcError(Exception):
    """Base class of every error granslepc raises on purpose."""


class InputError(GranslepcError, ValueError):
    """A parameter, array or file content is invalid; the message names it."""


class PackingFileError(GranslepcError, OSError):
    """A file is not a readable granslepc packing (wrong format, truncated, other schema)."""


class CatalogError(GranslepcError, OSError):
    """A catalog file is damaged, truncated, of another schema, or cannot be resumed as asked."""


class PetscBuildError(GranslepcError, ImportError):
    """petsc4py/slepc4py are missing or are not the complex-scalar build."""


class ConvergenceError(GranslepcError, RuntimeError):
    """An iterative solver (DEM relaxation, eigensolver, Newton) did not converge."""


class AccuracyError(GranslepcError, RuntimeError):
    """A result misses its accuracy requirement (e.g. a backward error above tolerance)."""


class ContinuationWarning(RuntimeWarning):
    """A traced branch past its critical damping ends early (its later points are NaN)."""
