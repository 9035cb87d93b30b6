"""Cell-list neighbour search with a skin, and transfer of contact history.

A candidate pair (i, j, s) with i < j is kept when the distance between the
centre of i and the image of j shifted by ``s * box`` (``s`` an integer
3-vector, non-zero only along periodic axes) is below R_i + R_j + skin.
Positions are *unwrapped* (they may leave the box along periodic axes), so
the image ``s`` of a pair is a continuous function of the motion and the
key (i, j, s) identifies a contact across list rebuilds. Every periodic box
length must exceed twice the largest cut-off (2 R_max + skin), so that a pair
interacts through one image at most.

The cost of a build is O(N): grains are binned in cells at least one cut-off
wide and each grain looks at its 27 neighbouring cells (fewer when an axis
has fewer than three cells). Builds are triggered by the caller when some
grain has moved more than half the skin since the last build.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .._numba import ensure_cache

ensure_cache(__file__)  # a writable numba cache for the cache=True kernels below

__all__ = ["build_pairs", "transfer_history"]


@nb.njit(cache=True)
def _axis_cells(c, nc, periodic):
    """Distinct neighbour cell indices of cell ``c`` along one axis (at most 3)."""
    out = np.empty(3, dtype=np.int64)
    m = 0
    for off in (-1, 0, 1):
        k = c + off
        if periodic:
            k = k % nc
        elif k < 0 or k >= nc:
            continue
        dup = False
        for q in range(m):
            if out[q] == k:
                dup = True
        if not dup:
            out[m] = k
            m += 1
    return out[:m]


@nb.njit(cache=True)
def _pairs_kernel(x, radii, box, periodic, skin, lo, ncell, csize, fill, fixed, pi, pj, ps):
    n = x.shape[0]
    ncx, ncy, ncz = ncell[0], ncell[1], ncell[2]
    ntot = ncx * ncy * ncz
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        idx = np.empty(3, dtype=np.int64)
        for a in range(3):
            xa = x[i, a]
            if periodic[a]:
                xa = xa - np.floor(xa / box[a]) * box[a]
            k = int(np.floor((xa - lo[a]) / csize[a]))
            if k < 0:
                k = 0
            if k >= ncell[a]:
                k = ncell[a] - 1
            idx[a] = k
        cell[i] = (idx[0] * ncy + idx[1]) * ncz + idx[2]
    count = np.zeros(ntot + 1, dtype=np.int64)
    for i in range(n):
        count[cell[i] + 1] += 1
    for c in range(ntot):
        count[c + 1] += count[c]
    order = np.empty(n, dtype=np.int64)
    pos = count[:-1].copy()
    for i in range(n):
        order[pos[cell[i]]] = i
        pos[cell[i]] += 1
    m = 0
    for i in range(n):
        c = cell[i]
        cz = c % ncz
        cy = (c // ncz) % ncy
        cx = c // (ncz * ncy)
        nbx = _axis_cells(cx, ncx, periodic[0])
        nby = _axis_cells(cy, ncy, periodic[1])
        nbz = _axis_cells(cz, ncz, periodic[2])
        for ax in nbx:
            for ay in nby:
                for az in nbz:
                    cc = (ax * ncy + ay) * ncz + az
                    for q in range(count[cc], count[cc + 1]):
                        j = order[q]
                        if j <= i or (fixed[i] and fixed[j]):
                            continue
                        cut = radii[i] + radii[j] + skin
                        r2 = 0.0
                        s0 = 0
                        s1 = 0
                        s2 = 0
                        for a in range(3):
                            d = x[j, a] - x[i, a]
                            s = 0
                            if periodic[a]:
                                s = -int(np.round(d / box[a]))
                                d += s * box[a]
                            r2 += d * d
                            if a == 0:
                                s0 = s
                            elif a == 1:
                                s1 = s
                            else:
                                s2 = s
                        if r2 < cut * cut:
                            if fill:
                                pi[m] = i
                                pj[m] = j
                                ps[m, 0] = s0
                                ps[m, 1] = s1
                                ps[m, 2] = s2
                            m += 1
    return m


def build_pairs(x, radii, box, periodic, skin, fixed=None):
    """Candidate contact pairs within R_i + R_j + skin, except pairs of two fixed grains.

    Two fixed grains never move relative to each other under a rigid wall
    motion: their contact force is constant, cancels in the total force on
    the walls and acts on no mobile grain, so it is not computed.

    Parameters
    ----------
    x : ndarray, shape (n, 3)
        Unwrapped centres in m.
    radii : ndarray, shape (n,)
        Radii in m.
    box : ndarray, shape (3,)
        Box lengths in m (used along periodic axes).
    periodic : ndarray of bool, shape (3,)
        Periodic axes.
    skin : float
        Verlet skin in m.
    fixed : ndarray of bool, shape (n,), optional
        Fixed grains (walls); pairs of two fixed grains are left out.

    Returns
    -------
    pi, pj : ndarray of int64, shape (n_pairs,)
        Grain indices, ``pi < pj``, sorted by the key ``pi * n + pj``.
    ps : ndarray of int64, shape (n_pairs, 3)
        Image of ``pj`` seen from ``pi``: the separation is ``x[pj] + ps * box - x[pi]``.
    """
    n = x.shape[0]
    cut = 2.0 * float(radii.max()) + skin
    periodic = np.asarray(periodic, dtype=np.bool_)
    wrapped = np.where(periodic, x - np.floor(x / box) * box, x)
    lo = np.where(periodic, 0.0, wrapped.min(axis=0))
    extent = np.where(periodic, box, wrapped.max(axis=0) - lo + 1e-12 * cut)
    ncell = np.maximum(1, np.floor(extent / cut)).astype(np.int64)
    # keep the grid O(N) for very dilute systems
    while ncell.prod() > 8 * n + 27:
        ncell = np.maximum(1, ncell // 2)
    csize = extent / ncell
    empty_i = np.empty(0, dtype=np.int64)
    empty_s = np.empty((0, 3), dtype=np.int64)
    fixed = np.zeros(n, dtype=np.bool_) if fixed is None else np.asarray(fixed, dtype=np.bool_)
    m = _pairs_kernel(x, radii, box, periodic, skin, lo, ncell, csize, False, fixed,
                      empty_i, empty_i, empty_s)
    pi = np.empty(m, dtype=np.int64)
    pj = np.empty(m, dtype=np.int64)
    ps = np.empty((m, 3), dtype=np.int64)
    _pairs_kernel(x, radii, box, periodic, skin, lo, ncell, csize, True, fixed, pi, pj, ps)
    order = np.argsort(pi * n + pj, kind="stable")
    return pi[order], pj[order], ps[order]


@nb.njit(cache=True)
def _transfer_kernel(old_key, old_shift, old_ft, new_key, new_shift, new_ft):
    q = 0
    nold = old_key.shape[0]
    for k in range(new_key.shape[0]):
        while q < nold and old_key[q] < new_key[k]:
            q += 1
        if q < nold and old_key[q] == new_key[k] and old_shift[q, 0] == new_shift[k, 0] \
                and old_shift[q, 1] == new_shift[k, 1] and old_shift[q, 2] == new_shift[k, 2]:
            for a in range(3):
                new_ft[k, a] = old_ft[q, a]


def transfer_history(n, old, new):
    """Carry the tangential spring forces of surviving contacts to a new pair list.

    Parameters
    ----------
    n : int
        Number of grains (the key of a pair is ``i * n + j``).
    old, new : tuple (pi, pj, ps)
        Old and new pair lists as returned by :func:`build_pairs`.
    old_ft : ndarray, shape (n_old, 3)
        Tangential spring forces of the old pairs (passed as ``old[3]``).

    Returns
    -------
    ndarray, shape (n_new, 3)
        Spring forces for the new list: the old value where the key (i, j, image)
        matches, zero for new pairs.
    """
    pi0, pj0, ps0, ft0 = old
    pi1, pj1, ps1 = new
    ft1 = np.zeros((pi1.shape[0], 3))
    if pi0.shape[0] and pi1.shape[0]:
        _transfer_kernel(pi0 * n + pj0, ps0, ft0, pi1 * n + pj1, ps1, ft1)
    return ft1
