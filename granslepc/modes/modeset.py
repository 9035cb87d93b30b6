"""ModeSet: complex normal modes with their accuracy and provenance."""

from __future__ import annotations

import numpy as np

__all__ = ["ModeSet", "AXIS_TOL"]

#: |Re omega| <= AXIS_TOL |omega| puts a mode on the imaginary axis (overdamped or
#: zero modes, each its own mirror image). Roundoff puts ~1e-15 |omega| there;
#: genuinely underdamped modes up to 0.9999 xi_c keep |Re omega| >= 1e-2 |omega|.
AXIS_TOL = 1e-8


class ModeSet:
    """Complex normal modes ``P(omega_n) x_n = 0`` of a :class:`QuadraticEigenproblem`.

    Read-only results; produced by :func:`granslepc.solve_modes`.

    Attributes
    ----------
    omega : (k,) complex ndarray
        Eigenfrequencies in SI rad/s, sorted by Re omega, then Im omega.
        Damped modes have ``Im omega < 0``. By default only the ``Re omega >= 0``
        half of the mirror pairs ``omega <-> -conj(omega)`` (see :meth:`full`).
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
    options : dict
        Solver options used (prefix included).
    flagged : (k,) bool ndarray
        Pairs that miss the requested backward error (only if accepted on
        request, ``on_inaccurate="flag"``).
    zero_modes : int
        Number of modes with ``|omega| <= zero_tol`` (rattlers, floppy motions).
    count : dict or None
        For window solves: the independent count (``{"method", "count", "found"}``).
    """

    def __init__(self, omega, vectors, backward_error, *, frequency_unit, omega_n0=None,
                 method="", options=None, flagged=None, zero_modes=0, count=None,
                 ownership_range=None, comm=None, is_half=True, tol=None, condition=None):
        omega = np.asarray(omega, dtype=complex)
        order = np.lexsort((omega.imag, omega.real))
        self._omega = omega[order]
        self._omega.setflags(write=False)
        self._vectors = None if vectors is None else np.ascontiguousarray(vectors[:, order])
        if self._vectors is not None:
            self._vectors.setflags(write=False)
        self._eta = np.asarray(backward_error, dtype=float)[order]
        self._eta.setflags(write=False)
        self._omega_n0 = None if omega_n0 is None else np.asarray(omega_n0, dtype=float)[order]
        self._kappa = (np.full(len(omega), np.nan) if condition is None
                       else np.asarray(condition, float)[order])
        self._flagged = (np.zeros(len(omega), bool) if flagged is None
                         else np.asarray(flagged, bool)[order])
        self.frequency_unit = float(frequency_unit)
        self.method = method
        self.options = dict(options or {})
        self.zero_modes = int(zero_modes)
        self.count = count
        self.ownership_range = ownership_range
        self.comm = comm
        self.is_half = is_half
        self.tol = tol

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
        return np.vstack(self.comm.tompi4py().allgather(self._vectors))

    def full(self) -> ModeSet:
        """Both halves: every mode with Re omega > 0 also as ``-conj(omega)``, vector conj(x).

        ``P(-conj w) conj(x) = conj(P(w) x)`` because M, B, K are real. Modes on
        the imaginary axis are their own mirror and appear once.
        """
        if not self.is_half:
            return self
        w = self._omega
        off = np.abs(w.real) > AXIS_TOL * np.abs(w)
        omega = np.concatenate([w, -np.conj(w[off])])
        vec = None if self._vectors is None else np.hstack(
            [self._vectors, np.conj(self._vectors[:, off])])
        def cat(a):
            return None if a is None else np.concatenate([a, a[off]])

        return ModeSet(omega, vec, cat(self._eta), frequency_unit=self.frequency_unit,
                       condition=cat(self._kappa),
                       omega_n0=cat(self._omega_n0), method=self.method, options=self.options,
                       flagged=cat(self._flagged), zero_modes=self.zero_modes,
                       count=self.count, ownership_range=self.ownership_range,
                       comm=self.comm, is_half=False, tol=self.tol)

    def select(self, mask) -> ModeSet:
        """The modes where ``mask`` (k,) is true."""
        mask = np.asarray(mask, bool)
        def pick(a):
            return None if a is None else a[mask]

        return ModeSet(self._omega[mask], None if self._vectors is None else
                       self._vectors[:, mask], self._eta[mask], condition=self._kappa[mask],
                       frequency_unit=self.frequency_unit, omega_n0=pick(self._omega_n0),
                       method=self.method, options=self.options, flagged=self._flagged[mask],
                       zero_modes=self.zero_modes, count=self.count,
                       ownership_range=self.ownership_range, comm=self.comm,
                       is_half=self.is_half, tol=self.tol)

    def __repr__(self):
        if len(self) == 0:
            return f"ModeSet(0 modes, method={self.method!r})"
        return (f"ModeSet({len(self)} modes, Re omega in [{self._omega.real.min():.6g}, "
                f"{self._omega.real.max():.6g}] rad/s, max backward error "
                f"{self._eta.max():.2e}, method={self.method!r}"
                f"{', half' if self.is_half else ', full'})")
