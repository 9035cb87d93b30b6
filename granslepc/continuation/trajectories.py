"""Trajectories: complex mode frequencies as functions of the damping time xi."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["Trajectories", "ARRAY_KEYS"]

#: The keys of :meth:`Trajectories.to_arrays` (the catalog stores exactly these).
ARRAY_KEYS = ("xi", "omega", "omega_n0", "xi_c", "omega_c", "partner", "backward_error",
              "partner_backward_error", "method", "tol", "damping_model")

_FLOAT = ("xi", "omega_n0", "xi_c", "backward_error", "partner_backward_error")
_COMPLEX = ("omega", "omega_c", "partner")


def _frozen(a, dtype):
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


class Trajectories:
    """Mode trajectories omega_n(xi) of a damping family, each through its critical damping.

    Produced by :func:`granslepc.trace_modes`; read-only. SI units: xi in s,
    omega in rad/s. Time dependence ``exp(-i omega t)``, so damped modes have
    ``Im omega < 0``.

    Attributes
    ----------
    xi : (n_xi,) ndarray
        The damping times of the grid, increasing, s.
    omega : (n_xi, n_modes) complex ndarray
        The traced branch of each mode at each xi, rad/s. Below xi_c the
        underdamped mode (Re omega > 0 for a start at +omega_n0, its mirror
        image ``-conj(omega)`` for the mirror columns of ``start="all"``); at
        xi_c the double eigenvalue omega_c; past xi_c the overdamped branch on
        the imaginary axis that rises towards 0 (the slow one), or for a mirror
        column the one that falls (the fast one). NaN where not computed.
    omega_n0 : (n_modes,) ndarray
        Undamped frequency each trajectory starts from, rad/s (negative for
        mirror columns).
    xi_c : (n_modes,) ndarray
        Critical damping of each mode, s: where it meets its mirror image on
        the imaginary axis (an exceptional point), NaN if beyond the grid.
    omega_c : (n_modes,) complex ndarray
        ``omega`` at xi_c, ``-i s_c`` on the imaginary axis (NaN if not reached).
    partner : (n_xi, n_modes) complex ndarray
        The other overdamped branch past xi_c (NaN up to xi_c). With contact
        damping, overdamped branches of different modes can meet again and leave
        the axis as a complex pair (and return): a column follows its branch
        through such points by one rule, the member with Re omega > 0 going with
        the branch whose |omega| falls, the mirror image with the one whose
        |omega| rises (``granslepc.continuation.tracer``), so that with
        ``start="all"`` each row lists every eigenvalue once. Where the
        continuation cannot get through such a later point, that branch (or the
        traced one, past xi_c) ends there: its later points are NaN and a
        :class:`~granslepc.errors.ContinuationWarning` names the mode and xi.
    backward_error, partner_backward_error : (n_xi, n_modes) ndarray
        Backward error (Tisseur, 2-norms, as ``ModeSet.backward_error``) of
        every point of ``omega`` and ``partner``.
    method : str
        ``"continuation:<linear solver>"`` (``mumps`` or ``dense``), or
        ``"continuation:proportional"`` (closed form, no continuation: B = xi c K).
    tol : float
        Relative tolerance asked.
    damping_model : str
        ``"contact"`` or ``"proportional"`` for a LinearModel, ``"proportional"``
        or ``"matrix"`` (B given) for a QuadraticEigenproblem.
    work : dict or None
        Per column: ``factorizations``, ``solves`` (linear solves), ``steps``
        (continuation steps), ``fallbacks`` (eigensolver calls), ``checks``
        (inertia counts of the overdamped branches' identity check), ``retraces``
        (failed checks, and branches lost on the axis, after which the grid
        intervals since the last passed check were traced again); None for an
        object made by :meth:`from_arrays`. Not part of equality.

    Notes
    -----
    The proportional-damping prediction of PHYSICS.md section 5 (``B = xi K``
    with the same omega_n0) is alongside: :attr:`omega_proportional`,
    :attr:`xi_c_proportional` = 2 / omega_n0, and each mode's departure from
    it (:attr:`departure`, :attr:`xi_c_departure`, :attr:`circle_departure`).
    """

    __slots__ = ("_d", "_work")

    def __init__(self, *, xi, omega, omega_n0, xi_c, omega_c, partner, backward_error,
                 partner_backward_error, method, tol, damping_model, work=None):
        d = {"xi": xi, "omega": omega, "omega_n0": omega_n0, "xi_c": xi_c,
             "omega_c": omega_c, "partner": partner, "backward_error": backward_error,
             "partner_backward_error": partner_backward_error}
        for k in _FLOAT:
            d[k] = _frozen(d[k], float)
        for k in _COMPLEX:
            d[k] = _frozen(d[k], complex)
        n_xi, n_modes = len(d["xi"]), len(d["omega_n0"])
        for k in ("omega", "partner", "backward_error", "partner_backward_error"):
            if d[k].shape != (n_xi, n_modes):
                raise InputError(f"Trajectories: {k} must have shape ({n_xi}, {n_modes}), "
                                 f"got {d[k].shape}")
        for k in ("xi_c", "omega_c"):
            if d[k].shape != (n_modes,):
                raise InputError(f"Trajectories: {k} must have shape ({n_modes},), got "
                                 f"{d[k].shape}")
        if d["xi"].ndim != 1:
            raise InputError("Trajectories: xi must be one-dimensional")
        d["method"], d["tol"], d["damping_model"] = str(method), float(tol), str(damping_model)
        object.__setattr__(self, "_d", d)
        object.__setattr__(self, "_work", None if work is None else
                           {k: _frozen(v, int) for k, v in work.items()})

    def __setattr__(self, name, value):
        raise AttributeError("Trajectories is read-only")

    # ------------------------------------------------------------ results
    xi = property(lambda self: self._d["xi"], doc="Damping times of the grid, s, (n_xi,).")
    omega = property(lambda self: self._d["omega"],
                     doc="Traced branch, rad/s, (n_xi, n_modes) complex.")
    omega_n0 = property(lambda self: self._d["omega_n0"],
                        doc="Undamped frequency of each trajectory, rad/s, (n_modes,).")
    xi_c = property(lambda self: self._d["xi_c"], doc="Critical damping, s, (n_modes,).")
    omega_c = property(lambda self: self._d["omega_c"],
                       doc="omega at xi_c (on the imaginary axis), rad/s, (n_modes,).")
    partner = property(lambda self: self._d["partner"],
                       doc="The other overdamped branch past xi_c, rad/s, (n_xi, n_modes).")
    backward_error = property(lambda self: self._d["backward_error"],
                              doc="Backward error of each point of omega, (n_xi, n_modes).")
    partner_backward_error = property(lambda self: self._d["partner_backward_error"],
                                      doc="Backward error of each point of partner.")
    method = property(lambda self: self._d["method"], doc="How the points were computed.")
    tol = property(lambda self: self._d["tol"], doc="Relative tolerance asked.")
    damping_model = property(lambda self: self._d["damping_model"], doc="Damping model.")
    work = property(lambda self: self._work, doc="Work per column (see the class docstring).")

    @property
    def n_modes(self) -> int:
        """Number of trajectories (columns)."""
        return len(self._d["omega_n0"])

    @property
    def overdamped(self) -> np.ndarray:
        """(n_xi, n_modes) bool: xi >= xi_c (the points on the imaginary axis)."""
        return self._d["xi"][:, None] >= self._d["xi_c"][None, :]

    # ---------------------------------------------- proportional prediction
    @property
    def xi_c_proportional(self) -> np.ndarray:
        """``2 / |omega_n0|``, s: the critical damping if B were xi K (PHYSICS.md 5)."""
        return 2.0 / np.abs(self._d["omega_n0"])

    def _proportional(self):
        xi = self._d["xi"][:, None]
        w0 = self._d["omega_n0"][None, :]
        a = np.abs(w0)
        q = xi * a / 2
        with np.errstate(invalid="ignore"):
            under = -1j * xi * a * a / 2 + np.sign(w0) * a * np.sqrt(np.clip(1 - q * q, 0, None))
            root = a * np.sqrt(np.clip(q * q - 1, 0, None))
        slow = -1j * (xi * a * a / 2 - root)
        fast = -1j * (xi * a * a / 2 + root)
        over = q >= 1
        traced = np.where(w0 > 0, slow, fast)
        other = np.where(w0 > 0, fast, slow)
        return np.where(over, traced, under), np.where(over, other, complex(np.nan, np.nan))

    @property
    def omega_proportional(self) -> np.ndarray:
        """(n_xi, n_modes) complex, rad/s: the proportional-damping roots, same branch rule.

        ``-i xi w0^2 / 2 + w0 sqrt(1 - (xi w0 / 2)^2)`` below 2/|w0|; past it the
        slow root ``-i (xi w0^2/2 - |w0| sqrt((xi w0/2)^2 - 1))`` (the fast one
        for mirror columns).
        """
        return self._proportional()[0]

    @property
    def partner_proportional(self) -> np.ndarray:
        """The proportional prediction of ``partner`` (NaN below 2/|omega_n0|)."""
        return self._proportional()[1]

    @property
    def departure(self) -> np.ndarray:
        """``|omega - omega_proportional| / |omega_n0|``, (n_xi, n_modes)."""
        return np.abs(self._d["omega"] - self.omega_proportional) / np.abs(
            self._d["omega_n0"])[None, :]

    @property
    def xi_c_departure(self) -> np.ndarray:
        """``xi_c / (2 / |omega_n0|) - 1``, (n_modes,): 0 for proportional damping."""
        return self._d["xi_c"] / self.xi_c_proportional - 1

    @property
    def circle_departure(self) -> np.ndarray:
        """``xi |omega + i/xi| - 1``, (n_xi, n_modes): distance from the circle of radius 1/xi.

        Proportional damping puts every underdamped mode on the circle centred
        at ``-i/xi`` with radius ``1/xi`` (0 there); NaN at xi = 0 and past xi_c,
        where the prediction is not a circle.
        """
        xi = self._d["xi"][:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.abs(xi * self._d["omega"] + 1j) - 1
        out = np.where((xi > 0) & ~self.overdamped, out, np.nan)
        return out

    # ---------------------------------------------------------------- I/O
    def to_arrays(self) -> dict:
        """The arrays and scalars of the result (SI), keys :data:`ARRAY_KEYS`."""
        return {k: (np.array(v) if isinstance(v, np.ndarray) else v)
                for k, v in self._d.items()}

    @classmethod
    def from_arrays(cls, d) -> Trajectories:
        """Rebuild from :meth:`to_arrays` output (without work counters)."""
        keys = set(d)
        missing = [k for k in ARRAY_KEYS if k not in keys]
        extra = sorted(keys - set(ARRAY_KEYS))
        if missing or extra:
            raise InputError(f"Trajectories.from_arrays: missing keys {missing}, unknown keys "
                             f"{extra}")
        return cls(**{k: d[k] for k in ARRAY_KEYS})

    def __eq__(self, other):
        if not isinstance(other, Trajectories):
            return NotImplemented
        for k in ARRAY_KEYS:
            a, b = self._d[k], other._d[k]
            if isinstance(a, np.ndarray):
                if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None

    def __repr__(self):
        xi = self._d["xi"]
        reached = int(np.sum(np.isfinite(self._d["xi_c"])))
        return (f"Trajectories({self.n_modes} modes, {len(xi)} xi in [{xi[0]:.4g}, "
                f"{xi[-1]:.4g}] s, {reached} critically damped in range, "
                f"method={self.method!r}, damping={self.damping_model!r})")

    # --------------------------------------------------------------- plot
    def plot(self, ax=None, *, partner=True, prediction=True, legend=None):
        """Draw the trajectories in the complex plane, in the paper's units.

        Re and Im omega in 10^3 rad/s; the legend gives omega_n0 (10^3 rad/s)
        and xi_c (ms). Solid: the traced branch, through omega_c (a cross) at
        xi_c; dashed: the partner branch from omega_c on; dotted grey: the
        proportional-damping prediction. The axes are scaled to the traced
        branches (the fast partner branches run far down the imaginary axis).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Default: a new figure.
        partner : bool
            Also draw the partner branches.
        prediction : bool
            Also draw the proportional-damping prediction.
        legend : bool, optional
            Default: a legend when there are at most 10 trajectories.

        Returns
        -------
        matplotlib Axes
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        k = 1e-3
        xi, w, p = self._d["xi"], self._d["omega"], self._d["partner"]
        w0, xc, wc = self._d["omega_n0"], self._d["xi_c"], self._d["omega_c"]
        pred = self.omega_proportional if prediction else None
        shown = []
        for j in range(self.n_modes):
            label = f"$\\omega_{{n0}}$ = {w0[j] * k:.4g}"
            path, other = w[:, j], p[:, j]
            if np.isfinite(xc[j]):
                label += f", $\\xi_c$ = {xc[j] * 1e3:.4g} ms"
                at = int(np.searchsorted(xi, xc[j]))
                path = np.insert(path, at, wc[j])
                other = np.concatenate([[wc[j]], other[at:]])
            shown.append(path[np.isfinite(path)] * k)
            (line,) = ax.plot(path.real * k, path.imag * k, "-", lw=1.2, label=label)
            color = line.get_color()
            if np.isfinite(xc[j]):
                ax.plot([wc[j].real * k], [wc[j].imag * k], "x", color=color)
                if partner:
                    ax.plot(other.real * k, other.imag * k, "--", lw=1.0, color=color)
            if pred is not None:
                ax.plot(pred[:, j].real * k, pred[:, j].imag * k, ":", lw=0.8, color="0.5")
        z = np.concatenate(shown) if shown else np.zeros(0)
        if z.size:
            for lo, hi, setter in ((z.real.min(), z.real.max(), ax.set_xlim),
                                   (z.imag.min(), z.imag.max(), ax.set_ylim)):
                pad = 0.05 * max(hi - lo, 1e-12 * max(abs(lo), abs(hi), 1.0))
                setter(lo - pad, hi + pad)
        ax.set_xlabel(r"Re $\omega$ ($10^3$ rad/s)")
        ax.set_ylabel(r"Im $\omega$ ($10^3$ rad/s)")
        ax.set_title(f"$\\xi$ from {xi[0] * 1e3:.4g} to {xi[-1] * 1e3:.4g} ms")
        if legend or (legend is None and self.n_modes <= 10):
            ax.legend(fontsize="small")
        return ax
