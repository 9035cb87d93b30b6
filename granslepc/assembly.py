"""Assembly of the linearized contact mechanics into sparse matrices.

Two halves:

- numpy/scipy (no PETSc needed): the degree-of-freedom layout and reduced units
  (:func:`dof_layout`), the per-contact Hertz-Mindlin tangent stiffnesses
  (:func:`contact_stiffnesses`), the per-contact blocks (:func:`contact_blocks`)
  and the rows of K, C and of the wall coupling owned by a range of grains
  (:func:`assemble_rows`), as scipy CSR. :func:`scipy_stiffness` gives the whole
  K for small systems (the rattler null-space check uses it).
- PETSc: :func:`petsc_aij` hands one rank's CSR rows to a distributed AIJ
  matrix in one call (in place on one rank, MatCreateSeqAIJWithArrays; one
  copy on several, MatCreateMPIAIJWithArrays), :func:`petsc_diagonal` and
  :func:`petsc_vec` build M and vectors. PETSc is imported only there.

The sparsity structure and the contact blocks are vectorized numpy (in chunks
of contacts, to bound the temporaries); the blocks are added into the CSR
values by one compiled loop (numba), so there is neither a Python loop per
contact or entry nor a triplet array the size of the matrix. Peak memory on
one rank is the CSR storage plus chunk-sized temporaries.

Stiffness of one contact (PHYSICS.md section 2)
-----------------------------------------------
With n the unit normal from p to q, P = I - n n^T, N v = n x v, lever arms
l_p, l_q and dof order (u_p, theta_p, u_q, theta_q), the relative displacement
of the contact points is Delta_n = g_n . x and Delta_t = G_t x with

    g_n = [-n, 0, n, 0],     G_t = [-P, l_p N, P, l_q N],

and the contact block is K_c = k_n g_n g_n^T + k_t G_t^T G_t (symmetric, PSD,
zero on rigid motions). The optional prestress (geometric) term of the
central force f is -(f/r) [P -P; -P P] on the translations. Frictionless
("slip"): translations only, K_c = k_n g_n g_n^T.

k_n = dF_n/d delta = 2 E* a and k_t = 8 G* a with a = sqrt(R* delta) are the
tangent stiffnesses per unit relative displacement of the contact points:
k_n = k^N / 2 and k_t = k^T / 2 in the paper's notation (the paper's x and s
are half the overlap and half the relative shear displacement).

Reduced units: lengths in ``length_unit`` (mean radius of the model's grains),
masses in ``mass_unit`` (their mean mass), stiffnesses in ``stiffness_unit``
(mean k_n over the contacts used). Rotations enter as L0 * theta with
L0 = length_unit, so every dof is a length and the rotational mass is
I / L0^2.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.sparse as sp

from .errors import InputError
from .network import WALL_WALL, normalize_friction

__all__ = ["Units", "DofLayout", "dof_layout", "contact_stiffnesses", "contact_blocks",
           "used_contacts", "assemble_rows", "scipy_stiffness", "grain_ranges",
           "petsc_aij", "petsc_diagonal", "petsc_vec", "gather_csr", "release_memory",
           "mark_symmetric"]

#: Contacts processed per vectorized chunk (bounds temporaries to ~40 MB).
CHUNK = 16384


@dataclass(frozen=True)
class Units:
    """Reduced units of a linear model, SI values.

    Attributes
    ----------
    length : float
        Length unit in m (mean radius of the model's grains).
    mass : float
        Mass unit in kg (mean mass of the model's grains).
    stiffness : float
        Stiffness unit in N/m (mean tangent normal stiffness k_n over the
        contacts used).
    """

    length: float
    mass: float
    stiffness: float

    @property
    def time(self) -> float:
        """Time unit sqrt(mass / stiffness) in s."""
        return float(np.sqrt(self.mass / self.stiffness))

    @property
    def frequency(self) -> float:
        """Angular frequency unit 1 / time in rad/s."""
        return 1.0 / self.time


@dataclass(frozen=True, eq=False)
class DofLayout:
    """Which grains carry degrees of freedom, in which order, and their masses.

    Attributes
    ----------
    grain_ids : ndarray of int64, shape (n_grains,)
        Packing indices of the model's grains, increasing; model grain i owns
        dofs [i * dofs_per_grain, (i + 1) * dofs_per_grain).
    index : ndarray of int64, shape (n_packing_grains,)
        Model index of each packing grain, -1 for walls and removed grains.
    dofs_per_grain : int
        3 (u_x, u_y, u_z) or 6 (u_x, u_y, u_z, L0 theta_x, L0 theta_y, L0 theta_z).
    mass_diagonal : ndarray, shape (n_dof,)
        Diagonal of M in reduced units (m / mass_unit; I / (L0^2 mass_unit)).
    units : Units
        The reduced units.
    """

    grain_ids: np.ndarray
    index: np.ndarray
    dofs_per_grain: int
    mass_diagonal: np.ndarray
    units: Units

    @property
    def n_grains(self) -> int:
        """Number of grains carrying dofs."""
        return int(self.grain_ids.size)

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom, n_grains * dofs_per_grain."""
        return self.n_grains * self.dofs_per_grain


def contact_stiffnesses(network):
    """Hertz-Mindlin tangent stiffnesses and normal force of every contact (SI).

    Returns
    -------
    k_n, k_t, f_n : ndarray, shape (n_contacts,)
        k_n = 2 E* a (N/m), k_t = 8 G* a (N/m), f_n = (4/3) E* sqrt(R*) delta^{3/2} (N),
        with a = sqrt(R* delta), R* = R_p R_q / (R_p + R_q), E* and G* from the
        material (:class:`~granslepc.grains.Grains`).
    """
    g = network.grains
    rp, rq = network.radii[network.pairs[:, 0]], network.radii[network.pairs[:, 1]]
    rstar = rp * rq / (rp + rq)
    delta = network.overlaps
    a = np.sqrt(rstar * delta)
    k_n = 2.0 * g.effective_young * a
    k_t = 8.0 * g.effective_shear * a
    f_n = 4.0 / 3.0 * g.effective_young * np.sqrt(rstar) * delta**1.5
    return k_n, k_t, f_n


def used_contacts(network, index) -> np.ndarray:
    """Mask of contacts between model grains or a model grain and a wall."""
    p, q = network.pairs.T
    inside = (index >= 0) | network.fixed
    return (network.kind != WALL_WALL) & inside[p] & inside[q] & ((index[p] >= 0) | (index[q] >= 0))


def dof_layout(network, friction, grain_ids=None, units=None) -> DofLayout:
    """The dof layout and reduced units of a model of ``network``.

    Parameters
    ----------
    network : ContactNetwork
    friction : {"slip", "stick"}
    grain_ids : array_like of int, optional
        Packing indices of the model's grains (default: the network's mobile grains).
    units : Units, optional
        Reduced units (default: mean radius, mean mass, mean k_n of the contacts used).

    Raises
    ------
    InputError
        If there are no grains or no contacts to build a model from.
    """
    friction = normalize_friction(friction)
    bs = 3 if friction == "slip" else 6
    if grain_ids is None:
        grain_ids = np.flatnonzero(network.mobile)
    grain_ids = np.unique(np.asarray(grain_ids, dtype=np.int64))
    if grain_ids.size == 0:
        raise InputError("the model has no mobile grains")
    index = np.full(network.n_grains, -1, dtype=np.int64)
    index[grain_ids] = np.arange(grain_ids.size)
    radii = network.radii[grain_ids]
    mass = network.grains.mass(radii)
    if units is None:
        used = used_contacts(network, index)
        if not used.any():
            raise InputError("the packing has no contacts involving its mobile grains")
        k_n, _, _ = contact_stiffnesses(network.select(used))
        units = Units(length=float(radii.mean()), mass=float(mass.mean()),
                      stiffness=float(k_n.mean()))
    if bs == 3:
        diag = np.repeat(mass / units.mass, 3)
    else:
        inertia = network.grains.inertia(radii) / units.length**2
        diag = np.concatenate([np.repeat(mass[:, None], 3, 1), np.repeat(inertia[:, None], 3, 1)],
                              axis=1).ravel() / units.mass
    return DofLayout(grain_ids=grain_ids, index=index, dofs_per_grain=bs,
                     mass_diagonal=diag, units=units)


def _cross_matrices(n):
    """[n]x for each row of n (c, 3) -> (c, 3, 3), so that N v = n x v."""
    N = np.zeros(n.shape[:-1] + (3, 3))
    N[..., 0, 1], N[..., 0, 2] = -n[..., 2], n[..., 1]
    N[..., 1, 0], N[..., 1, 2] = n[..., 2], -n[..., 0]
    N[..., 2, 0], N[..., 2, 1] = -n[..., 1], n[..., 0]
    return N


def contact_parts(normals, lever_arms, friction):
    """The unit-stiffness parts of the contact blocks.

    Returns
    -------
    normal : ndarray, shape (c, 2 bs, 2 bs)
        g_n g_n^T.
    tangential : ndarray, shape (c, 2 bs, 2 bs) or None
        G_t^T G_t (None for "slip").
    projector : ndarray, shape (c, 3, 3)
        P = I - n n^T (for the prestress term).
    """
    c = normals.shape[0]
    bs = 3 if friction == "slip" else 6
    P = np.eye(3) - normals[:, :, None] * normals[:, None, :]
    g = np.zeros((c, 2 * bs))
    g[:, :3], g[:, bs:bs + 3] = -normals, normals
    normal = g[:, :, None] * g[:, None, :]
    tangential = None
    if bs == 6:
        N = _cross_matrices(normals)
        G = np.empty((c, 3, 12))
        G[:, :, 0:3] = -P
        G[:, :, 3:6] = lever_arms[:, 0, None, None] * N
        G[:, :, 6:9] = P
        G[:, :, 9:12] = lever_arms[:, 1, None, None] * N
        tangential = np.einsum("cki,ckj->cij", G, G)
    return normal, tangential, P


def _combine(parts, k_n, k_t, geometric=None):
    normal, tangential, P = parts
    K = k_n[:, None, None] * normal
    if tangential is not None:
        K += k_t[:, None, None] * tangential
    if geometric is not None:
        bs = K.shape[1] // 2
        gP = geometric[:, None, None] * P
        t0, t1 = slice(0, 3), slice(bs, bs + 3)
        K[:, t0, t0] -= gP
        K[:, t1, t1] -= gP
        K[:, t0, t1] += gP
        K[:, t1, t0] += gP
    return K


def contact_blocks(normals, lever_arms, k_n, k_t, friction, geometric=None):
    """Stiffness blocks of a set of contacts.

    Parameters
    ----------
    normals : ndarray, shape (c, 3)
        Unit normals from p to q.
    lever_arms : ndarray, shape (c, 2)
        (l_p, l_q), in the same length unit as the rotational dofs (L0 theta).
    k_n, k_t : ndarray, shape (c,)
        Normal and tangential stiffness per unit relative displacement.
    friction : {"slip", "stick"}
        "slip": translations only, blocks (c, 6, 6), dofs (u_p, u_q);
        "stick": blocks (c, 12, 12), dofs (u_p, L0 theta_p, u_q, L0 theta_q).
    geometric : ndarray, shape (c,), optional
        f / r of the prestress term -(f/r) [P -P; -P P] (same units as k_n).

    Returns
    -------
    ndarray, shape (c, 2 bs, 2 bs)
        k_n g_n g_n^T + k_t G_t^T G_t (+ prestress), see the module docstring.
    """
    return _combine(contact_parts(normals, lever_arms, friction), np.asarray(k_n, float),
                    np.asarray(k_t, float), geometric)


def grain_ranges(n_grains, size):
    """Contiguous grain ranges of ``size`` ranks, PETSc's default split: (size + 1,) offsets."""
    counts = np.full(size, n_grains // size, dtype=np.int64)
    counts[: n_grains % size] += 1
    return np.concatenate([[0], np.cumsum(counts)])


def _accumulate(target, positions, blocks):
    """target[positions[i]] += blocks[i], positions may repeat (sort + reduceat)."""
    if positions.size == 0:
        return
    pos, summed = _reduce(positions, blocks)
    target[pos] += summed


def _reduce(positions, blocks):
    """Sum the blocks that share a position: (unique positions, summed blocks)."""
    if positions.size > 1 and (positions[1:] < positions[:-1]).any():
        order = np.argsort(positions, kind="stable")
        positions, blocks = positions[order], blocks[order]
    new = np.empty(positions.size, dtype=bool)
    new[0] = True
    np.not_equal(positions[1:], positions[:-1], out=new[1:])
    if new.all():
        return positions, blocks
    starts = np.flatnonzero(new)
    return positions[starts], np.add.reduceat(blocks, starts, axis=0)


@nb.njit(cache=True)
def _scatter_add(data, base, stride, kpos, blocks, which, rows, cols, bs):  # pragma: no cover
    """data[base[k] + a stride[k] + b] += blocks[which[i], rows + a, cols + b], k = kpos[i].

    The compiled inner loop of the assembly: adds the (bs, bs) sub-block at
    (rows, cols) of the selected contact blocks into the CSR values, in place
    (repeated k are summed). Compiled, so that no temporary the size of the
    matrix is needed.
    """
    for i in range(kpos.shape[0]):
        k = kpos[i]
        c = which[i]
        for a in range(bs):
            off = base[k] + a * stride[k]
            for b in range(bs):
                data[off + b] += blocks[c, rows + a, cols + b]


class _BlockRows:
    """Scalar CSR layout of block rows [g0, g1) with known block columns.

    Block k (row i, column j) holds entry (a, b) at data[base[k] + a * stride[k] + b],
    with base[k] = bptr[i] bs^2 + (k - bptr[i]) bs and stride[k] = nb_i bs: each
    scalar row of block row i lists its nb_i blocks' bs columns in order.
    """

    def __init__(self, keys, n, g0, g1, bs):
        self.keys = keys
        self.n, self.bs = n, bs
        nloc = g1 - g0
        block_rows, block_cols = np.divmod(keys, n)
        local = block_rows - g0
        nb = np.bincount(local, minlength=nloc)
        bptr = np.concatenate([[0], np.cumsum(nb)])
        k = np.arange(keys.size)
        self.base = bptr[local] * bs * bs + (k - bptr[local]) * bs
        self.stride = nb[local] * bs
        self.nnz = keys.size * bs * bs
        # the CSR arrays are int32 (PETSc's index type here): refuse what would wrap
        if self.nnz > np.iinfo(np.int32).max:
            raise InputError(f"{self.nnz} nonzeros in the rows of grains [{g0}, {g1}) overflow "
                             f"the 32-bit CSR indices: use more ranks")
        if n * bs > np.iinfo(np.int32).max:
            raise InputError(f"{n * bs} degrees of freedom overflow the 32-bit CSR indices")
        self.indptr = np.concatenate([[0], np.cumsum(np.repeat(nb * bs, bs))]).astype(np.int32)
        cols = (block_cols[:, None] * bs + np.arange(bs)).ravel().astype(np.int32)
        self.indices = np.empty(self.nnz, dtype=np.int32)
        row_of = np.repeat(np.arange(nloc), nb * bs)
        t = np.arange(cols.size)
        for a in range(bs):  # scalar rows (i, a) of every block row i at once
            shift = bptr[:-1] * bs * (bs - 1) + a * nb * bs
            self.indices[t + shift[row_of]] = cols
        self.shape = (nloc * bs, n * bs)

    def position(self, rows, cols):
        """Block index of (model grain rows, cols) pairs (they must exist)."""
        return np.searchsorted(self.keys, rows * self.n + cols)

    def zeros(self, dtype):
        return np.zeros(self.nnz, dtype=dtype)

    def add(self, data, kpos, blocks, which, rows, cols):
        """Add blocks[which[i], rows:rows+bs, cols:cols+bs] to block kpos[i] of ``data``."""
        _scatter_add(data, self.base, self.stride, kpos, blocks, which, rows, cols, self.bs)

    def matrix(self, data):
        """The CSR matrix on ``data`` (no copy)."""
        return sp.csr_matrix((data, self.indices, self.indptr), shape=self.shape, copy=False)


@dataclass(frozen=True, eq=False)
class RowBlocks:
    """One rank's rows of K and C (scipy CSR, global columns) and of the wall coupling.

    ``K``, ``C``: shape ((g1 - g0) * bs, n_dof) CSR with complex values (the
    PETSc scalar), C is None when not asked; ``k_wall``, ``c_wall``: shape
    ((g1 - g0) * bs,), K_mw 1_wz and C_mw 1_wz.
    """

    K: sp.csr_matrix | None
    C: sp.csr_matrix | None
    k_wall: np.ndarray
    c_wall: np.ndarray


def assemble_rows(network, layout, rows=None, *, prestress=False, damping=None,
                  regularization=None, dtype=complex, stiffness=True):
    """Assemble the rows of K (and C) owned by model grains ``rows = (g0, g1)``.

    Parameters
    ----------
    network : ContactNetwork
    layout : DofLayout
    rows : (int, int), optional
        Model grain range [g0, g1) (default: all).
    prestress : bool
        Add the geometric term of the normal forces to K.
    damping : (float, float) or None
        (k_n, k_t) in reduced units of the contact damping model: C is then
        assembled with these uniform stiffnesses on every contact used (same
        projections and lever arms as K, no prestress). None: no C.
    regularization : (ndarray of int, float) or None
        (model grain indices, reduced stiffness) added to the diagonal of those
        grains' dofs (the "keep rattlers" option).
    stiffness : bool
        Assemble K (default); False assembles only C (then ``K`` is None and
        ``k_wall`` is zero).
    dtype : numpy dtype
        Of the CSR values: complex (default, PETSc's scalar, so that PETSc can
        use the arrays without a conversion) or float.

    Returns
    -------
    RowBlocks

    Notes
    -----
    The CSR structure is computed first (vectorized); the contact blocks,
    computed per chunk of contacts (vectorized), are then added in place into
    the CSR values by a compiled loop (numba), so peak memory is the CSR
    matrices themselves plus chunk-sized temporaries: no triplets, no
    conversion.
    """
    bs = layout.dofs_per_grain
    friction = "slip" if bs == 3 else "stick"
    n = layout.n_grains
    g0, g1 = (0, n) if rows is None else rows
    nloc = g1 - g0
    index = layout.index
    units = layout.units
    used = used_contacts(network, index)
    a, b = index[network.pairs[:, 0]], index[network.pairs[:, 1]]
    mine = used & (((a >= g0) & (a < g1)) | ((b >= g0) & (b < g1)))
    net = network.select(mine)
    a, b = a[mine], b[mine]

    # block sparsity of the owned rows: diagonal + one block per mobile-mobile neighbour
    both = (a >= 0) & (b >= 0)
    ea, eb = a[both], b[both]
    own_a, own_b = (ea >= g0) & (ea < g1), (eb >= g0) & (eb < g1)
    keys = np.unique(np.concatenate([
        np.arange(g0, g1, dtype=np.int64) * (n + 1),
        ea[own_a] * n + eb[own_a], eb[own_b] * n + ea[own_b]]))
    layout_rows = _BlockRows(keys, n, g0, g1, bs)
    Kd = layout_rows.zeros(dtype) if stiffness else None
    Cd = layout_rows.zeros(dtype) if damping is not None else None
    k_wall = np.zeros((nloc, bs))
    c_wall = np.zeros((nloc, bs))

    k_n, k_t, f_n = contact_stiffnesses(net)
    k_n, k_t = k_n / units.stiffness, k_t / units.stiffness
    geo = f_n / net.distances / units.stiffness if prestress else None
    lever = net.lever_arms / units.length
    for s in range(0, net.n_contacts, CHUNK):
        sl = slice(s, s + CHUNK)
        ca, cb = a[sl], b[sl]
        parts = contact_parts(net.normals[sl], lever[sl], friction)
        blocks, targets = [], []
        if stiffness:
            blocks.append(_combine(parts, k_n[sl], k_t[sl], None if geo is None else geo[sl]))
            targets.append((Kd, k_wall))
        if damping is not None:
            ones = np.ones(ca.size)
            blocks.append(_combine(parts, damping[0] * ones, damping[1] * ones))
            targets.append((Cd, c_wall))
        del parts
        for (i, j), (gi, gj) in (((0, 0), (ca, ca)), ((1, 1), (cb, cb)),
                                 ((0, 1), (ca, cb)), ((1, 0), (cb, ca))):
            rows_i = slice(i * bs, (i + 1) * bs)
            sel = (gi >= g0) & (gi < g1) & (gj >= 0)
            if sel.any():
                which = np.flatnonzero(sel)
                kpos = layout_rows.position(gi[which], gj[which])
                for blk, (data, _) in zip(blocks, targets, strict=True):
                    layout_rows.add(data, kpos, blk, which, i * bs, j * bs)
            # wall coupling: mobile rows of slot i, the wall's z translation of slot j
            selw = (gi >= g0) & (gi < g1) & (gj < 0) & (i != j)
            if selw.any():
                for blk, (_, wall) in zip(blocks, targets, strict=True):
                    _accumulate(wall, gi[selw] - g0, blk[selw][:, rows_i, j * bs + 2])
    if regularization is not None:
        ids, value = regularization
        ids = np.asarray(ids, dtype=np.int64)
        ids = ids[(ids >= g0) & (ids < g1)]
        if ids.size and value != 0.0 and stiffness:
            eye = np.broadcast_to(value * np.eye(bs), (1, bs, bs))
            layout_rows.add(Kd, layout_rows.position(ids, ids), eye,
                            np.zeros(ids.size, dtype=np.int64), 0, 0)
    return RowBlocks(K=None if Kd is None else layout_rows.matrix(Kd),
                     C=None if Cd is None else layout_rows.matrix(Cd),
                     k_wall=k_wall.ravel(), c_wall=c_wall.ravel())


def scipy_stiffness(network, friction, layout=None, *, prestress=False) -> sp.csr_matrix:
    """The whole stiffness matrix K (reduced units) as real scipy CSR, for small systems."""
    layout = dof_layout(network, friction) if layout is None else layout
    return assemble_rows(network, layout, prestress=prestress, dtype=float).K


#: ``zero_mode_grains`` is dense (eigh of K): at most this many dofs.
ZERO_MODE_MAX_DOF = 8000


def zero_mode_grains(network, friction, *, rtol=1e-9) -> np.ndarray:
    """Packing indices of the grains that move in a zero mode of K (dense, small systems).

    The zero modes are the eigenvectors of the mass-scaled stiffness
    ``M^-1/2 K M^-1/2`` with eigenvalue ``<= rtol`` times the largest; a grain
    carries one when its share of their squared amplitude exceeds 1e-6.
    Mechanisms stay in a model unless asked otherwise
    (``LinearModel.from_packing(..., mechanisms="remove")``).

    Raises
    ------
    InputError
        More than ``ZERO_MODE_MAX_DOF`` dofs (a dense eigendecomposition).
    """
    from scipy.linalg import eigh

    layout = dof_layout(network, friction)
    if layout.n_dof > ZERO_MODE_MAX_DOF:
        raise InputError(f"finding the zero modes of K is dense: {layout.n_dof} dof is more "
                         f"than {ZERO_MODE_MAX_DOF}; keep the mechanisms (the mode solvers "
                         "report them as zero modes)")
    K = scipy_stiffness(network, friction, layout).toarray()
    w = 1.0 / np.sqrt(layout.mass_diagonal)
    lam, vec = eigh(w[:, None] * K * w[None, :])
    zero = lam <= rtol * max(lam.max(), 0.0)
    if not zero.any():
        return np.zeros(0, np.int64)
    weight = (np.abs(vec[:, zero]) ** 2).sum(axis=1).reshape(-1, layout.dofs_per_grain).sum(1)
    return layout.grain_ids[weight > 1e-6]


# -- PETSc ---------------------------------------------------------------------

def mark_symmetric(A):
    """Declare a real symmetric PETSc matrix symmetric and Hermitian, for good.

    Without MAT_SYMMETRY_ETERNAL a solver that merely inspects the matrix (SLEPc's
    Hermitian EPS does) can leave it flagged "not symmetric", and a later
    ``isSymmetric`` then answers False without looking. Copies do not inherit
    the flags. Returns A.
    """
    from ._petsc import PETSc
    opt = PETSc.Mat.Option
    A.setOption(opt.SYMMETRIC, True)
    A.setOption(opt.HERMITIAN, True)
    A.setOption(opt.SYMMETRY_ETERNAL, True)
    return A


def petsc_aij(csr, n_dof, bs, comm, symmetric=False):
    """Distributed AIJ matrix from this rank's rows (scipy CSR with global columns).

    The local rows must be this rank's contiguous block of ``n_dof`` (block size
    ``bs``). On one rank the matrix uses the CSR arrays in place when they
    already have PETSc's index and scalar types (MatCreateSeqAIJWithArrays; the
    Mat keeps them alive); on several ranks PETSc copies them once
    (MatCreateMPIAIJWithArrays) and the caller may drop its copy. With
    ``symmetric`` the matrix is declared symmetric (:func:`mark_symmetric`).
    Collective on comm.
    """
    from ._petsc import PETSc
    nloc = csr.shape[0]
    arrays = (csr.indptr.astype(PETSc.IntType, copy=False),
              csr.indices.astype(PETSc.IntType, copy=False),
              csr.data.astype(PETSc.ScalarType, copy=False))
    A = PETSc.Mat().createAIJWithArrays(((nloc, n_dof), (nloc, n_dof)), arrays, comm=comm)
    A.setBlockSize(bs)  # petsc4py 3.18 ignores bsize here
    if comm.getSize() > 1:
        A.setAttr("__csr__", None)  # PETSc copied the arrays: let petsc4py drop its reference
    A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
    A.assemble()
    return mark_symmetric(A) if symmetric else A


def release_memory():
    """Give freed heap memory back to the system (glibc ``malloc_trim``; no-op elsewhere).

    Open MPI's memory hooks stop glibc from returning large freed blocks to
    the system, so without this the numpy copies of the matrices that PETSc
    has already copied would stay in the resident set of every rank.
    """
    global _LIBC
    if _LIBC is None:
        try:
            _LIBC = ctypes.CDLL("libc.so.6")
            _LIBC.malloc_trim.argtypes = [ctypes.c_size_t]
        except (OSError, AttributeError):
            _LIBC = False
    if _LIBC:
        _LIBC.malloc_trim(0)


_LIBC = None


def petsc_diagonal(diag_local, n_dof, bs, comm):
    """Distributed diagonal AIJ matrix from this rank's diagonal entries. Collective on comm."""
    nloc = int(np.asarray(diag_local).size)
    lo = comm.tompi4py().exscan(nloc) if comm.getSize() > 1 else 0
    lo = lo or 0  # exscan gives None on rank 0
    csr = sp.csr_matrix((np.asarray(diag_local, dtype=float),
                         np.arange(lo, lo + nloc), np.arange(nloc + 1)), shape=(nloc, n_dof))
    return petsc_aij(csr, n_dof, bs, comm, symmetric=True)


def petsc_vec(values_local, n_dof, bs, comm):
    """Distributed Vec holding this rank's entries (copied). Collective on comm."""
    from ._petsc import PETSc
    v = PETSc.Vec().createMPI((values_local.size, n_dof), bsize=bs, comm=comm)
    v.getArray()[:] = values_local
    return v


def gather_csr(A) -> sp.csr_matrix:
    """All rows of a PETSc AIJ matrix as scipy CSR on every rank. Collective on A's comm."""
    indptr, indices, data = A.getValuesCSR()
    comm = A.getComm().tompi4py()
    n_rows, n_cols = A.getSize()
    parts = comm.allgather((indptr, indices, data))
    ptr = [np.asarray(parts[0][0], dtype=np.int64)]
    for p in parts[1:]:
        ptr.append(np.asarray(p[0][1:], dtype=np.int64) + ptr[-1][-1])
    return sp.csr_matrix((np.concatenate([p[2] for p in parts]),
                          np.concatenate([p[1] for p in parts]),
                          np.concatenate(ptr)), shape=(n_rows, n_cols))
