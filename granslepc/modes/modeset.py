"""ModeSet: complex normal modes with their accuracy and provenance (read-only).

A :class:`ModeSet` is a frozen value: nothing is mutated after construction.
:meth:`ModeSet.to_arrays` gives plain numpy arrays, Python scalars and strings
(identical on every rank, vectors gathered, SI units) and
:meth:`ModeSet.from_arrays` rebuilds an equal ModeSet (without a
communicator): the form catalogs store.

A window solve carries a :class:`WindowCount`, the independent count of the
modes in its window (frozen; read like a mapping for ``count["count"]``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

__all__ = ["ModeSet", "WindowCount", "AXIS_TOL"]

#: |Re omega| <= AXIS_TOL |omega| puts a mode on the imaginary axis (overdamped or
#: zero modes, each its own mirror image). Roundoff puts ~1e-15 |omega| there;
#: genuinely underdamped modes up to 0.9999 xi_c keep |Re omega| >= 1e-2 |omega|.
AXIS_TOL = 1e-8

_KEYS = ("method", "count", "found", "shifts")


@dataclass(frozen=True)
class WindowCount(Mapping):
    """The independent count of the modes with ``a <= Re omega <= b``.

    Attributes
    ----------
    method : {"inertia", "contour"}
        How it was counted (:mod:`granslepc.modes.counting`).
    count : int or None
        The number of modes in the window, each with its multiplicity; None
        when the count could not be resolved (never in a returned ModeSet).
    found : int or None
        Modes the solver found in the window (equal to ``count`` in a returned
        ModeSet).
    shifts : int or None
        Shifts the marching solver used (None for the dense path).

    Reads like the mapping ``{"method", "count", "found", "shifts"}``.
    """

    method: str
    count: int | None
    found: int | None = None
    shifts: int | None = None

    @property
    def resolved(self) -> bool:
        """Whether the count was established."""
        return self.count is not None

    def agrees(self) -> bool:
        """Resolved, and equal to the number of modes found."""
        return self.count is not None and self.count == self.found

    def __getitem__(self, key):
        if key not in _KEYS:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(_KEYS)

    def __len__(self):
        return len(_KEYS)

    def __eq__(self, other):
        if isinstance(other, Mapping):
            return dict(self.items()) == dict(other.items())
        return NotImplemented

    __hash__ = None


def _ro(a, dtype):
    a = np.array(a, dtype=dtype, copy=True)
    a.setflags(write=False)
    return a


class ModeSet:
    """Complex normal modes ``P(omega_n) x_n = 0`` of a :class:`QuadraticEigenproblem`.

    Read-only results; produced by :func:`granslepc.modes.solve_modes`.

    Attributes
    ----------
    omega : (k,) complex ndarray
        Eigenfrequencies in SI rad/s, sorted by Re omega, then Im omega.
        Damped modes have ``Im omega < 0``. By default only the ``Re omega >= 0``
        half of the mirror pairs ``omega <-> -conj(omega)`` (see :meth:`full`).
        A zero mode (a null vector x of K with B x = 0: a floppy motion) is
        listed once, with omega exactly 0.
    vectors : (n_local, k) complex ndarray or None
        The rows of the eigenvectors this rank owns (unit 2-norm), or None.
    backward_error : (k,) ndarray
        ``eta_n = ||P(w) x|| / ((|w|^2 ||M||_2 + |w| ||B||_2 + ||K||_2) ||x||)``,
        2-norms, w the eigenvalue in problem units.
    condition : (k,) ndarray
        Condition number kappa of each eigenvalue; ``error_bound = kappa eta``
        bounds its relative error to first order.
    omega_n0 : (k,) ndarray or None
        Undamped frequency (rad/s) each mode continues from, where known
        exactly: proportional damping ``B = xi K`` gives
        ``omega_n0^2 = omega^2 / (1 - i xi omega)``.
    method : str
        "pep:<type>", "dense", "statespace" or "determinant".
    options : mapping
        Solver options used (prefix included).
    flagged : (k,) bool ndarray
        Pairs that miss the requested backward error (only if accepted on
        request, ``on_inaccurate="flag"``).
    zero_modes : int
        Number of zero modes listed (each once).
    count : WindowCount or None
        For window solves: the independent count.
    provenance : str
        JSON: what was asked (``"asked"``), what was chosen (``"chosen"``: the
        method "auto" picked, a fallback and why) and the count.
    """

    __slots__ = ("_omega", "_vectors", "_eta", "_omega_n0", "_kappa", "_flagged",
                 "frequency_unit", "method", "options", "zero_modes", "count",
                 "ownership_range", "comm", "is_half", "tol", "provenance")

    def __init__(self, omega, vectors, backward_error, *, frequency_unit, omega_n0=None,
                 method="", options=None, flagged=None, zero_modes=0, count=None,
                 ownership_range=None, comm=None, is_half=True, tol=None, condition=None,
                 provenance=None):
        omega = np.asarray(omega, dtype=complex)
        order = np.lexsort((omega.imag, omega.real))
        k = len(omega)
        fields = {
            "_omega": _ro(omega[order], complex),
            "_vectors": None if vectors is None else _ro(np.asarray(vectors)[:, order], complex),
            "_eta": _ro(np.asarray(backward_error, float)[order], float),
            "_omega_n0": (None if omega_n0 is None
                          else _ro(np.asarray(omega_n0, float)[order], float)),
            "_kappa": _ro(np.full(k, np.nan) if condition is None
                          else np.asarray(condition, float)[order], float),
            "_flagged": _ro(np.zeros(k, bool) if flagged is None
                            else np.asarray(flagged, bool)[order], bool),
            "frequency_unit": float(frequency_unit),
            "method": str(method),
            "options": MappingProxyType(dict(options or {})),
            "zero_modes": int(zero_modes),
            "count": count,
            "ownership_range": None if ownership_range is None else tuple(ownership_range),
            "comm": comm,
            "is_half": bool(is_half),
            "tol": None if tol is None else float(tol),
            "provenance": provenance if isinstance(provenance, str)
            else json.dumps(provenance or {}, sort_keys=True, default=_plain),
        }
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name, value):
        raise AttributeError(f"ModeSet is read-only: cannot set {name!r}")

    def __delattr__(self, name):
        raise AttributeError(f"ModeSet is read-only: cannot delete {name!r}")

    def _replace(self, **changes) -> ModeSet:
        """A ModeSet with some constructor arguments changed (already sorted)."""
        args = dict(omega=self._omega, vectors=self._vectors, backward_error=self._eta,
                    frequency_unit=self.frequency_unit, omega_n0=self._omega_n0,
                    method=self.method, options=self.options, flagged=self._flagged,
                    zero_modes=self.zero_modes, count=self.count,
                    ownership_range=self.ownership_range, comm=self.comm,
                    is_half=self.is_half, tol=self.tol, condition=self._kappa,
                    provenance=self.provenance)
        args.update(changes)
        omega = args.pop("omega")
        vectors = args.pop("vectors")
        eta = args.pop("backward_error")
        return ModeSet(omega, vectors, eta, **args)

    # ------------------------------------------------------------------ results
    @property
    def omega(self) -> np.ndarray:
        """Eigenfrequencies, SI rad/s, (k,) complex."""
        return self._omega

    @property
    def omega_reduced(self) -> np.ndarray:
        """Eigenfrequencies in the problem's units (omega / frequency_unit)."""
        return self._omega / self.frequency_unit

    @property
    def vectors(self):
        """Local rows of the eigenvectors, (n_local, k) complex, or None."""
        return self._vectors

    @property
    def backward_error(self) -> np.ndarray:
        """Backward error of each pair (2-norm definition in the class docstring)."""
        return self._eta

    @property
    def condition(self) -> np.ndarray:
        """Condition number kappa of each eigenvalue (Tisseur 2000, same norms as eta)."""
        return self._kappa

    @property
    def error_bound(self) -> np.ndarray:
        """First-order bound ``kappa eta`` of the relative error of each omega."""
        return self._kappa * self._eta

    @property
    def omega_n0(self):
        """Undamped frequency of each mode, rad/s, or None where not known."""
        return self._omega_n0

    @property
    def flagged(self) -> np.ndarray:
        """True for pairs that miss the requested backward error (accepted on request)."""
        return self._flagged

    def __len__(self):
        return len(self._omega)

    def gather_vectors(self) -> np.ndarray:
        """Full eigenvectors (n, k) on every rank. Collective."""
        if self._vectors is None:
            raise ValueError("this ModeSet was computed with vectors=False")
        if self.comm is None or self.comm.size == 1:
            return np.array(self._vectors)
        return np.vstack(self.comm.tompi4py().allgather(np.asarray(self._vectors)))

    def full(self) -> ModeSet:
        """Both halves: every mode with Re omega > 0 also as ``-conj(omega)``, vector conj(x).

        ``P(-conj w) conj(x) = conj(P(w) x)`` because M, B, K are real. Modes on
        the imaginary axis are their own mirror and appear once.
        """
        if not self.is_half:
            return self
        w = self._omega
        off = np.abs(w.real) > AXIS_TOL * np.abs(w)

        def cat(a):
            return None if a is None else np.concatenate([a, a[off]])

        return self._replace(
            omega=np.concatenate([w, -np.conj(w[off])]),
            vectors=None if self._vectors is None else np.hstack(
                [self._vectors, np.conj(self._vectors[:, off])]),
            backward_error=cat(self._eta), condition=cat(self._kappa),
            omega_n0=cat(self._omega_n0), flagged=cat(self._flagged), is_half=False)

    def select(self, mask) -> ModeSet:
        """The modes where ``mask`` (k,) is true."""
        mask = np.asarray(mask, bool)

        def pick(a):
            return None if a is None else a[mask]

        zero = int(np.sum(self._omega[mask] == 0))
        return self._replace(omega=self._omega[mask],
                             vectors=None if self._vectors is None else self._vectors[:, mask],
                             backward_error=self._eta[mask], condition=self._kappa[mask],
                             omega_n0=pick(self._omega_n0), flagged=self._flagged[mask],
                             zero_modes=zero)

    # ------------------------------------------------------------- plain arrays
    def to_arrays(self, *, vectors=True) -> dict:
        """The ModeSet as plain arrays, scalars and str, identical on every rank (SI).

        Keys: ``omega`` (k,) complex rad/s, ``backward_error``, ``condition``
        (k,), ``flagged`` (k,) bool, ``omega_n0`` (k,) (absent when unknown),
        ``method``, ``tol``, ``is_half``, ``frequency_unit``, ``zero_modes``,
        ``provenance`` (JSON str: also the options and the window count) and,
        with ``vectors`` and vectors kept, ``vectors`` (n, k) complex, gathered.
        Collective when vectors are included.
        """
        out = {"omega": np.array(self._omega), "backward_error": np.array(self._eta),
               "condition": np.array(self._kappa), "flagged": np.array(self._flagged),
               "method": self.method, "tol": float("nan") if self.tol is None else self.tol,
               "is_half": self.is_half, "frequency_unit": self.frequency_unit,
               "zero_modes": self.zero_modes, "provenance": self._full_provenance()}
        if self._omega_n0 is not None:
            out["omega_n0"] = np.array(self._omega_n0)
        if vectors and self._vectors is not None:
            out["vectors"] = self.gather_vectors()
        return out

    def _full_provenance(self) -> str:
        p = json.loads(self.provenance) if self.provenance else {}
        p["options"] = dict(self.options)
        p["count"] = None if self.count is None else dict(self.count.items())
        return json.dumps(p, sort_keys=True, default=_plain)

    @classmethod
    def from_arrays(cls, d) -> ModeSet:
        """The ModeSet that :meth:`to_arrays` described (no communicator; vectors whole)."""
        p = json.loads(d.get("provenance") or "{}")
        options = p.pop("options", {}) or {}
        count = p.pop("count", None)
        vec = d.get("vectors")
        tol = float(d["tol"])
        return cls(np.asarray(d["omega"], complex), None if vec is None else np.asarray(vec),
                   np.asarray(d["backward_error"], float), condition=d["condition"],
                   frequency_unit=float(d["frequency_unit"]), omega_n0=d.get("omega_n0"),
                   method=str(d["method"]), options=options, flagged=d["flagged"],
                   zero_modes=int(d["zero_modes"]),
                   count=None if count is None else WindowCount(**count),
                   ownership_range=None if vec is None else (0, np.shape(vec)[0]),
                   is_half=bool(d["is_half"]), tol=None if np.isnan(tol) else tol,
                   provenance=json.dumps(p, sort_keys=True))

    def __eq__(self, other):
        """Same modes, accuracy and provenance; vectors compared where both have the same rows.

        Local (not collective): ModeSets whose vectors cover different rows differ.
        """
        if not isinstance(other, ModeSet):
            return NotImplemented
        a, b = self.to_arrays(vectors=False), other.to_arrays(vectors=False)
        if a.keys() != b.keys():
            return False
        for key, value in a.items():
            if isinstance(value, np.ndarray):
                if not np.array_equal(value, b[key], equal_nan=value.dtype.kind in "fc"):
                    return False
            elif value != b[key] and not (value != value and b[key] != b[key]):
                return False
        if (self._vectors is None) != (other._vectors is None):
            return False
        return self._vectors is None or (
            self._vectors.shape == other._vectors.shape
            and np.array_equal(self._vectors, other._vectors))

    __hash__ = None

    def __repr__(self):
        if len(self) == 0:
            return f"ModeSet(0 modes, method={self.method!r})"
        return (f"ModeSet({len(self)} modes, Re omega in [{self._omega.real.min():.6g}, "
                f"{self._omega.real.max():.6g}] rad/s, max backward error "
                f"{self._eta.max():.2e}, method={self.method!r}"
                f"{', half' if self.is_half else ', full'})")


def _plain(value):
    """JSON form of numpy scalars and complex numbers."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, complex):
        return [value.real, value.imag]
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")
