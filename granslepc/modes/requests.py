"""What a mode solver is asked for, and what it hands back (problem units).

Requests are small frozen values; every strategy of :mod:`granslepc.modes`
takes one in ``pairs(request, tol=...)`` and returns :class:`Pairs`:

- :class:`NearTarget`: the ``nev`` modes nearest ``target`` (Re omega >= 0 half);
- :class:`Window`: every mode with ``a <= Re omega <= b``, 0 < a < b;
- :class:`All`: every mode;
- :class:`Starts`: one mode per starting point (Newton-type methods).

Frequencies here are in the problem's units (``omega / frequency_unit``);
:func:`granslepc.modes.solve_modes` converts from SI rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["NearTarget", "Window", "All", "Starts", "Pairs"]


@dataclass(frozen=True)
class NearTarget:
    """The ``nev`` modes nearest ``target`` (a target with Re < 0 stands for its mirror)."""

    target: complex
    nev: int

    def select(self, omega: np.ndarray) -> np.ndarray:
        """Indices of the ``nev`` eigenvalues (of a half set) nearest the target."""
        t = complex(self.target)
        t = -np.conj(t) if t.real < 0 else t
        return np.argsort(np.abs(omega - t), kind="stable")[:self.nev]


@dataclass(frozen=True)
class Window:
    """Every mode with ``a <= Re omega <= b`` (0 < a < b)."""

    a: float
    b: float

    def select(self, omega: np.ndarray) -> np.ndarray:
        """Indices of the eigenvalues inside the window."""
        return np.flatnonzero((omega.real >= self.a) & (omega.real <= self.b))


@dataclass(frozen=True)
class All:
    """Every mode."""

    def select(self, omega: np.ndarray) -> np.ndarray:
        """All indices."""
        return np.arange(len(omega))


@dataclass(frozen=True)
class Starts:
    """One mode per starting point (``points``: a tuple of complex, problem units)."""

    points: tuple

    def select(self, omega: np.ndarray) -> np.ndarray:
        """All indices (one mode was computed per start)."""
        return np.arange(len(omega))


@dataclass(frozen=True, eq=False)
class Pairs:
    """Eigenpairs as a strategy found them (problem units, either mirror half, unmerged).

    Attributes
    ----------
    omega : (k,) complex ndarray
    vectors : (n_local, k) complex ndarray or None
        Local rows, unit 2-norm columns (None: eigenvalues alone, a complete set).
    method : str
        "pep:<type>", "dense", "statespace", "determinant", ...
    options : dict
        The solver options used (prefix included).
    complete : bool
        True when ``omega`` lists each eigenvalue it holds exactly once: every
        eigenvalue, both mirror halves (the dense path), or the Re omega >= 0 half
        of those it holds with the axis modes once (the proportional path). Folding
        then needs no merging, and ``vectors`` may be None (eigenvalues alone).
    """

    omega: np.ndarray
    vectors: np.ndarray
    method: str
    options: dict = field(default_factory=dict)
    complete: bool = False
