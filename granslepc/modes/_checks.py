"""Validation of the mode solvers' public arguments: an InputError naming the argument."""

from __future__ import annotations

import numbers

import numpy as np

from ..errors import InputError

__all__ = ["number", "positive_int", "tolerance", "choice", "flag", "frequencies"]


def number(name, value, *, real=False):
    """``value`` as a finite complex (or float with ``real``), else InputError naming it."""
    kind = numbers.Real if real else numbers.Number
    if isinstance(value, bool) or not isinstance(value, kind) or not np.isfinite(value):
        what = "a finite real number" if real else "a finite number"
        raise InputError(f"{name} must be {what}, got {value!r}")
    return float(value) if real else complex(value)


def positive_int(name, value, upper=None, hint=""):
    """``value`` as an int in [1, upper], else InputError naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    if upper is not None and value > upper:
        raise InputError(f"{name} = {value} exceeds {upper}{hint}")
    return int(value)


def tolerance(tol):
    """A relative tolerance in (0, 1)."""
    if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not 0 < tol < 1:
        raise InputError(f"tol must be in (0, 1) (a number), got {tol!r}")
    return float(tol)


def choice(name, value, options):
    """``value`` if it is one of ``options`` (strings), else InputError listing them."""
    if not isinstance(value, str) or value not in options:
        raise InputError(f"{name} must be one of {', '.join(map(repr, options))}, got {value!r}")
    return value


def flag(name, value):
    """``value`` if it is a bool."""
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def frequencies(name, values):
    """A non-empty 1-d array of finite complex frequencies."""
    pts = np.atleast_1d(np.asarray(values))
    if pts.ndim != 1 or pts.size == 0 or pts.dtype.kind not in "iufc" \
            or not np.all(np.isfinite(pts)):
        raise InputError(f"{name} must be a non-empty 1-d sequence of finite frequencies "
                         f"(rad/s), got {values!r}")
    return pts.astype(complex)
