"""The seven figures of the paper, drawn from a catalog (matplotlib, PNG and PDF).

Units are the paper's: frequencies in 10^3 rad/s, damping times xi in ms,
effective masses in g. Each ``figure_k(catalog)`` returns a
``matplotlib.figure.Figure`` (no pyplot state, the Agg renderer);
:func:`draw_all` writes ``fig<k>_<name>.png`` and ``.pdf`` files.

1. :func:`figure_packing` -- the packing in 3D, wall grains marked;
2. :func:`figure_effective_mass` -- M1 and M2 against omega: frequency-domain
   lines and DEM-shaking symbols at xi = 0.08 and 0.8 ms;
3. :func:`figure_trajectories` -- every traced trajectory of the small system
   (N = 14): continuation lines (the zeros of det H as xi varies) and the modes
   solved at fixed xi (points);
4. :func:`figure_circles` -- (a) the large system's modes at four xi, three
   traced trajectories (undamped modes nearest 6.5, 10.2, 15 x 10^3 rad/s) and
   the circles of radius 1/xi centred at -i/xi on which proportional damping
   puts every mode; (b) |omega_n(xi)| against xi;
5. :func:`figure_residues` -- the modes at xi = 0.06 ms with symbol area
   proportional to the modal residue |r_n| of M~, and the small-xi parabola
   Im omega = -(xi/2) Re omega^2 (PHYSICS.md section 5);
6. :func:`figure_dissipation` -- M2(omega) for increasing xi;
7. :func:`figure_critical_damping` -- xi_c against omega_n0 (log-log) with the
   proportional-damping line xi_c = 2/omega_n0.

Which data each figure uses when the catalog has several systems: figure 1 the
system with the most grains; figure 3 the smallest system with trajectories;
figure 4 the largest with trajectories and mode sets; figures 2, 5, 6 the
largest with effective-mass spectra; figure 7 every system's trajectories.
A figure whose data the catalog lacks raises :class:`FigureDataError` naming
what is missing; :func:`draw_all` skips it and reports it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .errors import InputError
from .io.integrity import atomic_path

__all__ = ["FIGURES", "FigureDataError", "draw_all", "figure_packing", "figure_effective_mass",
           "figure_trajectories", "figure_circles", "figure_residues", "figure_dissipation",
           "figure_critical_damping"]

log = logging.getLogger(__name__)

KRAD = 1e3  # the paper's frequency unit, 10^3 rad/s
MS = 1e-3   # the paper's unit of xi
#: xi (s) of the paper's Fig. 2, Fig. 5, and the undamped frequencies (rad/s) of Fig. 4.
FIG2_XI = (0.08e-3, 0.8e-3)
FIG5_XI = 0.06e-3
FIG4_TRACED = (6.5e3, 10.2e3, 15e3)


class FigureDataError(InputError):
    """The catalog lacks the data a figure needs (the message says which)."""


def _figure(width=7.0, height=5.0):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    return fig


# =============================================================================
# choosing the data
# =============================================================================

def _size(cat, s):
    return cat.packing(s).n_grains


def _pick(cat, what, need, largest=True):
    found = [s for s in cat.systems if need(s)]
    if not found:
        raise FigureDataError(f"{cat.path} has no system with {what}")
    return sorted(found, key=lambda s: _size(cat, s))[-1 if largest else 0]


def _has_trajectories(cat, s):
    return bool(cat.units(s, "trajectories"))


def _spectra(cat, s, method=None):
    out = []
    for name in cat.spectra(s):
        d = cat.spectrum_arrays(s, name)
        if method is None or d["method"] == method:
            out.append((name, d))
    return out


def _label_n(cat, s):
    p = cat.packing(s)
    return f"N = {p.n_mobile}"


# =============================================================================
# the figures
# =============================================================================

def figure_packing(cat, system=None):
    """Fig. 1: the packing in 3D; mobile grains coloured by height, wall grains dark."""
    s = system or _pick(cat, "a packing", lambda s: True)
    p = cat.packing(s)
    fig = _figure(7.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    pos = p.positions / MS  # mm
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    # marker area ~ (diameter in points)^2, from the axes' size and the data's extent
    points_per_mm = 0.55 * 72 * 6.0 / span.max()
    area = (2 * p.radii / MS * points_per_mm) ** 2
    mobile = ~p.fixed
    z = pos[mobile, 2]
    sc = ax.scatter(pos[mobile, 0], pos[mobile, 1], pos[mobile, 2], s=area[mobile], c=z,
                    cmap="viridis", depthshade=True, edgecolors="none", alpha=0.9)
    ax.scatter(pos[p.fixed, 0], pos[p.fixed, 1], pos[p.fixed, 2], s=area[p.fixed],
               c="0.25", marker="o", edgecolors="k", linewidths=0.3, depthshade=False)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="none", marker="o", ms=8, mfc=sc.cmap(0.6), mec="none",
                      label=f"{int(mobile.sum())} mobile grains"),
               Line2D([], [], ls="none", marker="o", ms=8, mfc="0.25", mec="k",
                      label=f"{int(p.fixed.sum())} wall grains (the cup, fixed)")]
    ax.set_box_aspect(tuple(span))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    fig.colorbar(sc, ax=ax, shrink=0.6, label="height z (mm)")
    ax.legend(handles=handles, loc="upper left", fontsize=8)
    ax.set_title(f"Packing {s}: {p.n_mobile} grains on a rough wall, R = "
                 f"{np.mean(p.radii) / MS:g} mm")
    return fig


def figure_effective_mass(cat, system=None, xi=FIG2_XI):
    """Fig. 2: M1 and M2 (g) against omega: direct lines and DEM symbols at each xi (s)."""
    s = system or _pick(cat, "effective-mass spectra",
                        lambda s: bool(_spectra(cat, s, "direct")))
    direct = _spectra(cat, s, "direct")
    dem = _spectra(cat, s, "dem")
    fig = _figure(10.0, 4.2)
    axes = fig.subplots(1, 2, sharex=True)
    colors = ["tab:blue", "tab:red", "tab:green", "tab:purple"]
    chosen = []
    for x in xi:  # the spectrum nearest each xi asked for, each drawn once
        left = [nd for nd in direct if nd[0] not in [c[0] for c in chosen]]
        if left:
            chosen.append(min(left, key=lambda nd: abs(np.log(nd[1]["xi"] / x))
                              if nd[1]["xi"] > 0 else np.inf))
    for k, (_, d) in enumerate(sorted(chosen, key=lambda nd: nd[1]["xi"])):
        c = colors[k % len(colors)]
        order = np.argsort(d["omega"])
        w = d["omega"][order] / KRAD
        for ax, part in zip(axes, (d["mass"].real, d["mass"].imag), strict=True):
            ax.plot(w, part[order] * 1e3, color=c, lw=1.5,
                    label=f"frequency domain, xi = {d['xi'] / MS:g} ms")
        near = [nd for nd in dem if np.isclose(nd[1]["xi"], d["xi"], rtol=1e-6)]
        for _, e in near:
            for ax, part in zip(axes, (e["mass"].real, e["mass"].imag), strict=True):
                ax.plot(e["omega"] / KRAD, part * 1e3, "o", color=c, mfc="none", ms=6,
                        label=f"DEM shaking, xi = {e['xi'] / MS:g} ms")
    if not dem:
        axes[1].text(0.98, 0.97, "no DEM shaking data in this catalog", ha="right",
                     va="top", transform=axes[1].transAxes, fontsize=8, color="0.4")
    total = cat.model_parameters(s).get("total_mass")
    for ax, name in zip(axes, ("M1 = Re M~", "M2 = Im M~"), strict=True):
        ax.set_xlabel(r"$\omega$ ($10^3$ rad/s)")
        ax.set_ylabel(f"{name} (g)")
        ax.axhline(0, color="0.7", lw=0.6)
        ax.grid(alpha=0.3)
    if total:
        axes[0].axhline(total * 1e3, color="0.5", ls=":", lw=1,
                        label=f"mobile mass {total * 1e3:.3g} g")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Effective mass of the {_label_n(cat, s)} pack on the shaken cup")
    return fig


def _trajectory_lines(ax, t, cmap="viridis", lw=0.8, partner=True, label=None):
    from matplotlib import colormaps

    w0 = t["omega_n0"]
    lo, hi = np.log(np.abs(w0).min()), np.log(np.abs(w0).max())
    cm = colormaps[cmap]
    for j in range(t["omega"].shape[1]):
        c = cm(0.5 if hi == lo else (np.log(abs(w0[j])) - lo) / (hi - lo))
        w, q = _branches(t, j)
        ax.plot(w.real / KRAD, w.imag / KRAD, color=c, lw=lw, label=label if j == 0 else None)
        if partner:
            ax.plot(q.real / KRAD, q.imag / KRAD, color=c, lw=lw, ls="--")
    return cm


def _branches(t, j):
    """Column j's traced branch and partner with the exceptional point omega_c inserted at xi_c.

    The grid rarely holds xi_c itself: the stored omega_c joins the underdamped
    part to the overdamped branches, as the trajectory does.
    """
    w, q = t["omega"][:, j], t["partner"][:, j]
    xc = t["xi_c"][j]
    if not np.isfinite(xc):
        return w, q
    before = t["xi"] < xc
    wc = np.array([t["omega_c"][j]])
    return (np.concatenate([w[before], wc, w[~before]]),
            np.concatenate([wc, q[~before]]))


def figure_trajectories(cat, system=None):
    """Fig. 3: every trajectory of the small system (lines) and its modes at fixed xi (points)."""
    s = system or _pick(cat, "traced trajectories", lambda s: _has_trajectories(cat, s),
                        largest=False)
    t = cat.trajectory_arrays(s)
    sets = cat.mode_arrays(s)
    fig = _figure(7.5, 5.5)
    ax = fig.add_subplot()
    _trajectory_lines(ax, t, label=f"continuation in xi, det H = 0 ({t['omega'].shape[1]} "
                                   "modes; dashed: partner branch past xi_c)")
    markers = "os^Dv<>p"
    for k, (x, d) in enumerate(sets):
        w = d["omega"] / KRAD
        ax.plot(w.real, w.imag, markers[k % len(markers)], ms=4, mfc="none", mew=0.8,
                label=f"{d['method']} modes at xi = {x / MS:g} ms")
    _complex_axes(ax, t["omega"][np.isfinite(t["omega"])])
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"{_label_n(cat, s)}: mode trajectories from xi = {t['xi'][0] / MS:.2g} to "
                 f"{t['xi'][-1] / MS:.2g} ms")
    return fig


def _complex_axes(ax, omega, margin=0.08):
    ax.set_xlabel(r"Re $\omega$ ($10^3$ rad/s)")
    ax.set_ylabel(r"Im $\omega$ ($10^3$ rad/s)")
    ax.axhline(0, color="0.6", lw=0.6)
    ax.axvline(0, color="0.6", lw=0.6)
    if omega.size:
        w = omega / KRAD
        re_hi = max(w.real.max(), 1e-12)
        im_lo = min(w.imag.min(), -1e-12)
        ax.set_xlim(-margin * re_hi, (1 + margin) * re_hi)
        ax.set_ylim((1 + margin) * im_lo, -margin * im_lo)
    ax.grid(alpha=0.3)


def _traced(t, targets):
    """Columns of t whose omega_n0 are nearest each target (distinct)."""
    cols = []
    for w in targets:
        order = np.argsort(np.abs(np.abs(t["omega_n0"]) - w))
        cols.append(next(int(j) for j in order if int(j) not in cols))
    return cols


def figure_circles(cat, system=None, traced=FIG4_TRACED):
    """Fig. 4: (a) modes at four xi, three trajectories and the circles; (b) |omega_n(xi)|."""
    s = system or _pick(cat, "trajectories and mode sets",
                        lambda s: _has_trajectories(cat, s) and bool(cat.units(s, "modes")))
    t = cat.trajectory_arrays(s)
    sets = cat.mode_arrays(s)[:4]
    if len(traced) > t["omega"].shape[1]:
        traced = traced[:t["omega"].shape[1]]
    cols = _traced(t, traced)
    fig = _figure(11.0, 4.8)
    ax, bx = fig.subplots(1, 2, width_ratios=(1.2, 1))
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    shown = t["omega"][:, cols]
    shown = shown[np.isfinite(shown)]
    phi = np.linspace(0, 2 * np.pi, 400)
    for k, (x, d) in enumerate(sets):
        c = colors[k % len(colors)]
        w = d["omega"] / KRAD
        ax.plot(w.real, w.imag, "o", ms=3, color=c, alpha=0.7,
                label=f"modes at xi = {x / MS:g} ms")
        r = 1 / x / KRAD if x > 0 else np.inf
        if np.isfinite(r):
            ax.plot(r * np.cos(phi), r * np.sin(phi) - r, color=c, lw=0.8, ls=":")
    for j in cols:
        w = _branches(t, j)[0] / KRAD
        ax.plot(w.real, w.imag, "k-", lw=1.4)
        ax.annotate(f"{abs(t['omega_n0'][j]) / KRAD:.3g}", (w.real[0], w.imag[0]),
                    textcoords="offset points", xytext=(3, 4), fontsize=7)
    ax.plot([], [], "k-", label="traced modes (labels: omega_n0), those nearest "
            + ", ".join(f"{v / KRAD:g}" for v in traced))
    ax.plot([], [], color="0.4", ls=":", label="circles radius 1/xi, centre -i/xi")
    _complex_axes(ax, shown if shown.size else np.concatenate([d["omega"] for _, d in sets]))
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"(a) {_label_n(cat, s)}: modes and trajectories")
    xi_ms = t["xi"] / MS
    for j in cols:
        a = np.abs(t["omega"][:, j]) / KRAD
        line, = bx.plot(xi_ms, a, lw=1.4,
                        label=f"omega_n0 = {abs(t['omega_n0'][j]) / KRAD:.3g}")
        if np.isfinite(t["xi_c"][j]):
            bx.axvline(t["xi_c"][j] / MS, color=line.get_color(), ls=":", lw=0.8)
        p = np.abs(t["partner"][:, j]) / KRAD
        bx.plot(xi_ms, p, color=line.get_color(), ls="--", lw=1)
    bx.set_xscale("log")
    bx.set_yscale("log")
    bx.set_xlabel("xi (ms)")
    bx.set_ylabel(r"$|\omega_n|$ ($10^3$ rad/s)")
    bx.grid(alpha=0.3, which="both")
    bx.legend(fontsize=7, title="dotted: xi_c; dashed: partner", title_fontsize=7)
    bx.set_title("(b) |omega_n| against xi")
    return fig


def figure_residues(cat, system=None, xi=FIG5_XI):
    """Fig. 5: the modes at xi (s) sized by their residue in M~, with the small-xi parabola."""
    s = system or _pick(cat, "a modal effective-mass spectrum (poles and residues)",
                        lambda s: bool(_spectra(cat, s, "modal")))
    name, d = min(_spectra(cat, s, "modal"), key=lambda nd: abs(nd[1]["xi"] - xi))
    poles, r = d["poles"], np.abs(d["residues"])
    half = poles.real >= 0
    poles, r = poles[half], r[half]
    big = r >= 1e-3 * r.max()
    fig = _figure(7.5, 5.5)
    ax = fig.add_subplot()
    w = poles / KRAD
    area = 400 * r / r.max()
    ax.scatter(w.real, w.imag, s=np.maximum(area, 1.0), facecolors="none",
               edgecolors="tab:blue", linewidths=0.8, label="modes (area ~ |residue| in M~)")
    x = d["xi"]
    # frame the underdamped modes (off the imaginary axis), as the paper does: those with
    # a visible residue, else all of them (a pack whose few underdamped modes barely
    # show in M~); overdamped ones far down the axis are left out and counted in a note
    off_axis = np.abs(poles.real) > 1e-6 * np.abs(poles)
    under = big & off_axis if (big & off_axis).any() else off_axis
    framed = poles[under] if under.any() else poles[big]
    re = np.linspace(0, 1.1 * max(framed.real.max() / KRAD, 1e-12), 300)
    ax.plot(re, -(x / 2) * (re * KRAD) ** 2 / KRAD, "k--", lw=1,
            label=r"Im $\omega$ = $-(\xi/2)$ Re $\omega^2$")
    _complex_axes(ax, framed)
    lo = 1.08 * min(framed.imag.min(), -1e-12) / KRAD
    hidden = int(np.sum(w.imag < lo))
    if hidden:
        ax.text(0.98, 0.02, f"{hidden} overdamped modes further down the axis not shown",
                ha="right", va="bottom", transform=ax.transAxes, fontsize=7, color="0.4")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(f"{_label_n(cat, s)}: modes at xi = {x / MS:g} ms sized by residue")
    return fig


def figure_dissipation(cat, system=None):
    """Fig. 6: M2(omega) (g) for increasing xi, from the frequency-domain spectra."""
    s = system or _pick(cat, "frequency-domain effective-mass spectra",
                        lambda s: bool(_spectra(cat, s, "direct")))
    spectra = sorted(_spectra(cat, s, "direct"), key=lambda nd: nd[1]["xi"])
    from matplotlib import colormaps

    cm = colormaps["plasma"]
    fig = _figure(7.5, 5.0)
    ax = fig.add_subplot()
    for k, (_, d) in enumerate(spectra):
        order = np.argsort(d["omega"])
        ax.plot(d["omega"][order] / KRAD, d["mass"].imag[order] * 1e3,
                color=cm(0.85 * k / max(len(spectra) - 1, 1)), lw=1.4,
                label=f"xi = {d['xi'] / MS:g} ms")
    ax.set_xlabel(r"$\omega$ ($10^3$ rad/s)")
    ax.set_ylabel("M2 = Im M~ (g)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title="increasing damping")
    ax.set_title(f"{_label_n(cat, s)}: dissipative part of the effective mass")
    return fig


def figure_critical_damping(cat, systems=None):
    """Fig. 7: xi_c (ms) against omega_n0 (10^3 rad/s), log-log, with xi_c = 2/omega_n0."""
    systems = systems or [s for s in cat.systems if _has_trajectories(cat, s)]
    if not systems:
        raise FigureDataError(f"{cat.path} has no traced trajectories")
    fig = _figure(6.5, 5.0)
    ax = fig.add_subplot()
    lo, hi = np.inf, 0.0
    for k, s in enumerate(systems):
        t = cat.trajectory_arrays(s)
        w0, xc = np.abs(t["omega_n0"]), t["xi_c"]
        ok = np.isfinite(xc)
        ax.loglog(w0[ok] / KRAD, xc[ok] / MS, "os^D"[k % 4], mfc="none", ms=5,
                  label=f"{_label_n(cat, s)} ({int(ok.sum())} of {ok.size} reach xi_c)")
        if ok.any():
            lo, hi = min(lo, w0[ok].min()), max(hi, w0[ok].max())
    if hi == 0.0:
        raise FigureDataError(f"no trajectory in {cat.path} reaches critical damping")
    w = np.geomspace(lo / 1.5, hi * 1.5, 50)
    ax.loglog(w / KRAD, 2 / w / MS, "k--", lw=1, label=r"$\xi_c = 2/\omega_{n0}$ "
                                                      "(proportional damping)")
    ax.set_xlabel(r"$\omega_{n0}$ ($10^3$ rad/s)")
    ax.set_ylabel(r"$\xi_c$ (ms)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Critical damping time of each mode")
    return fig


#: Figure number -> (file name, function).
FIGURES = {1: ("packing", figure_packing), 2: ("effective_mass", figure_effective_mass),
           3: ("trajectories", figure_trajectories), 4: ("circles", figure_circles),
           5: ("residues", figure_residues), 6: ("dissipation", figure_dissipation),
           7: ("critical_damping", figure_critical_damping)}


def draw_all(cat, out_dir, only=None, formats=("png", "pdf"), dpi=150) -> list:
    """Draw the figures of the catalog ``cat`` into ``out_dir`` (created if missing).

    Parameters
    ----------
    cat : Catalog
    out_dir : str or Path
    only : iterable of int, optional
        Figure numbers (default all seven). A figure asked for by number whose
        data are missing raises FigureDataError; without ``only`` such figures
        are skipped with a warning.
    formats : tuple of str
        "png" and/or "pdf".

    Returns
    -------
    list of Path
        The files written (atomically).
    """
    out = Path(out_dir)
    out.mkdir(parents=False, exist_ok=True)
    numbers = sorted(FIGURES) if only is None else sorted(set(only))
    written, skipped = [], []
    for k in numbers:
        if k not in FIGURES:
            raise InputError(f"no figure {k}: the figures are {sorted(FIGURES)}")
        name, draw = FIGURES[k]
        try:
            fig = draw(cat)
        except FigureDataError as exc:
            if only is not None:
                raise
            skipped.append(f"figure {k}: {exc}")
            log.warning("figure %d not drawn: %s", k, exc)
            continue
        for fmt in formats:
            path = out / f"fig{k}_{name}.{fmt}"
            with atomic_path(path) as tmp:
                fig.savefig(tmp, format=fmt, dpi=dpi)
            written.append(path)
    if not written and skipped:
        raise FigureDataError("no figure can be drawn from this catalog: " + "; ".join(skipped))
    return written
