"""The linear model of a packing: mass, stiffness and damping matrices in reduced units.

:class:`LinearModel` turns a settled :class:`~granslepc.packing.Packing` into
distributed PETSc AIJ matrices M, K and C (B = xi C) of the linearized
dynamics about the static state (PHYSICS.md sections 2-4, 6)::

    H(omega) u = (-omega^2 M - i omega B + K) u = f_w(omega) W,

time dependence e^{-i omega t}, for the mobile grains (walls prescribed, rattlers
removed or regularised). Inside, everything is in reduced units (length
``length_unit``, mass ``mass_unit``, stiffness ``stiffness_unit``, time
``time_unit = sqrt(mass_unit / stiffness_unit)``, rotations as L0 * theta);
the conversion factors are properties of the model, SI at the boundary.

Damping (:class:`Damping`):

- ``"contact"`` (the paper's, eqs. 6-7): every contact gets a dashpot block
  equal to its stiffness block with k_n, k_t replaced by xi * mean(k_n),
  xi * mean(k_t), the means over the contacts used (mobile-mobile and
  mobile-wall contacts of the model's grains); same projections and lever
  arms. B does not commute with K.
- ``"proportional"``: B = xi K exactly (built by scaling K), the analytic
  reference case of PHYSICS.md section 5.

The paper's k^N = k_n R^{1/2} x^{1/2} is twice the tangent stiffness k_n = 2 E* a
used here (per unit change of the centre distance); likewise k^T = 2 k_t. The
damping forces agree: xi k^N xdot = xi k_n deltadot since delta = 2x.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ._mpi import check_agree, collective, mpi_comm, on_every_rank, petsc_comm
from ._petsc import PETSc  # noqa: F401  (PETSc-bound: importing the model checks the build)
from .assembly import (
    assemble_rows,
    contact_stiffnesses,
    dof_layout,
    gather_csr,
    grain_ranges,
    mark_symmetric,
    petsc_aij,
    petsc_diagonal,
    petsc_vec,
    release_memory,
    used_contacts,
    zero_mode_grains,
)
from .errors import InputError
from .network import MOBILE_MOBILE, MOBILE_WALL, ContactNetwork, normalize_friction

__all__ = ["Damping", "LinearModel", "DAMPING_MODELS"]

log = logging.getLogger(__name__)

DAMPING_MODELS = ("contact", "proportional")


@dataclass(frozen=True)
class Damping:
    """Damping model and its time constant.

    Parameters
    ----------
    model : {"contact", "proportional"}
        ``"contact"``: the paper's dashpots xi * mean(k) on every contact
        (same projections and lever arms as the springs). ``"proportional"``:
        B = xi K exactly.
    xi : float
        Damping time xi in s (the paper quotes it in ms), finite and >= 0.

    Raises
    ------
    InputError
        For an unknown model name or a negative, infinite or non-numeric xi.
    """

    model: str = "contact"
    xi: float = 0.0

    def __post_init__(self):
        if self.model not in DAMPING_MODELS:
            raise InputError(f"unknown damping model {self.model!r}: use one of {DAMPING_MODELS}")
        xi = self.xi
        if isinstance(xi, bool) or not isinstance(xi, (int, float, np.integer, np.floating)):
            raise InputError(f"damping xi must be a number of seconds, got {xi!r}")
        if not math.isfinite(xi) or xi < 0:
            raise InputError(f"damping xi must be finite and >= 0 (in s), got {xi!r}")
        object.__setattr__(self, "xi", float(xi))


def _remove_rattlers(network, friction, mechanisms, allow_empty):
    """Rattlers (topology), then, when asked, the grains of zero modes of K, until stable."""
    reduced, found = network.remove_rattlers(friction, allow_empty=True)
    while mechanisms and reduced.mobile.any():
        floppy = zero_mode_grains(reduced, friction)
        if floppy.size == 0:
            break
        log.warning("mechanisms='remove': removing the %d grains of zero modes of K",
                    floppy.size)
        reduced, more = reduced.without(floppy).remove_rattlers(friction, allow_empty=True)
        found = np.union1d(found, np.union1d(floppy, more))
    if not reduced.mobile.any() and not allow_empty:
        raise InputError(f"all {int(network.mobile.sum())} mobile grains are rattlers"
                         f"{' or in mechanisms' if mechanisms else ''} (friction "
                         f"{friction!r}): nothing is held by the walls")
    return reduced, found


class LinearModel:
    """M, K, C (B = xi C) and the wall coupling of a packing, as distributed PETSc objects.

    Build with :meth:`from_packing`. Rows are owned by contiguous ranges of
    grains (block size ``dofs_per_grain``); all matrices are real-valued AIJ
    in the complex-scalar PETSc, in reduced units.

    Attributes
    ----------
    comm : PETSc.Comm
    friction : {"slip", "stick"}
    damping : Damping
    xi : float
        Damping time in s.
    dofs_per_grain : int
        3 (slip) or 6 (stick); dof order per grain (u_x, u_y, u_z[, L0 theta_x,
        L0 theta_y, L0 theta_z]).
    n_grains, n_dof : int
        Mobile grains in the model and their dofs.
    grain_ids : ndarray of int64, shape (n_grains,)
        Packing index of each model grain (model grain i has dofs
        i * dofs_per_grain ...).
    removed_rattlers : ndarray of int64
        Packing indices of the grains removed as rattlers (empty with
        ``rattlers="keep"``); ``rattlers`` lists those found either way.
    network : ContactNetwork
        The network the model was built from (after rattler removal).
    M, K, C, B : PETSc.Mat
        Mass, stiffness, damping per unit reduced xi, damping (B = xi_reduced C).

    Notes
    -----
    K is the exact Jacobian of the DEM's contact forces and torques
    (``granslepc.dem.Simulation``) about the static state with unloaded
    tangential springs: K = -d(F, T/L0)/d(u, L0 theta), checked by finite
    differences in the tests; with ``prestress=True`` it includes the geometric
    term of the normal forces (relative size ~ delta / R), without it K is the
    PHYSICS.md section 2 block with lever arms R - delta/2.

    Treat the matrices as read-only: models made by :meth:`with_xi` and
    :meth:`with_damping` share them, and on one rank K and C use the numpy
    arrays they were assembled in. Copy before modifying (``K.copy()``).
    """

    def __init__(self, *, comm, network, layout, friction, damping, prestress, rattlers,
                 removed, regularization, K, C, M, k_wall, c_wall, mass_weights, grain_range,
                 mean_stiffness):
        self._comm = comm
        self._network = network
        self._layout = layout
        self._friction = friction
        self._damping = damping
        self._prestress = prestress
        self._rattler_mode = rattlers
        self._rattlers = removed
        self._regularization = regularization
        self._K, self._C, self._M = K, C, M
        self._k_wall, self._c_wall = k_wall, c_wall
        self._mass_weights = mass_weights
        self._grain_range = grain_range
        self._mean_stiffness = mean_stiffness
        self._B = None

    # -- construction ------------------------------------------------------
    @classmethod
    @collective("LinearModel.from_packing", lambda *args, comm=None, **kwargs: mpi_comm(comm))
    def from_packing(cls, packing, grains=None, *, friction="slip", damping=None,
                     prestress=False, rattlers="remove", regularization=None,
                     mechanisms="keep", comm=None) -> LinearModel:
        """Linearize the contact mechanics of a settled packing.

        Parameters
        ----------
        packing : Packing
            The static state (walls = ``packing.fixed``).
        grains : Grains, optional
            Material; default ``packing.grains``.
        friction : {"slip", "stick"}
            "slip": frictionless, normal springs only, 3 dof per grain.
            "stick": perfect stick, Mindlin tangential springs with lever arms,
            6 dof per grain.
        damping : Damping, optional
            Default ``Damping()`` (contact model, xi = 0).
        prestress : bool
            Add the geometric stiffness -(f/r) [P -P; -P P] of the normal forces.
        rattlers : {"remove", "keep"}
            "remove" (default): rattlers and floating clusters are removed
            (:meth:`ContactNetwork.remove_rattlers`, logged, listed in
            ``removed_rattlers``). "keep": they stay, and ``regularization``
            is added to the diagonal of their dofs.
        regularization : float, optional
            Reduced stiffness (units of ``stiffness_unit``) tying each kept
            rattler dof to the ground; default 1e-8 with ``rattlers="keep"``.
            0 keeps K exactly as linearized (singular when rattlers exist).
        mechanisms : {"keep", "remove"}
            Grains that are held (enough contacts, a path to a wall) but move in
            a zero mode of K, e.g. a frictionless simple-cubic lattice shearing
            sideways. "keep" (default): they stay, with their mass, and the mode
            solvers report each zero mode once (``ModeSet.zero_modes``).
            "remove": the grains of every zero mode are removed like rattlers
            (dense, at most ``assembly.ZERO_MODE_MAX_DOF`` dofs), and the
            rattler rule is applied again to what remains.
        comm : PETSc.Comm or mpi4py communicator, optional
            Default PETSc.COMM_WORLD.

        Returns
        -------
        LinearModel

        Raises
        ------
        InputError
            No contacts, every grain a rattler, an overlap beyond 0.1 R, an
            unknown friction, damping or rattler option.

        Notes
        -----
        Collective on comm. Every rank builds the (numpy) contact network,
        then assembles only the rows of its own grains. The arguments (the
        packing included) must be equal on every rank: a mismatch raises
        InputError on all of them.
        """
        if not all(hasattr(packing, a) for a in ("positions", "radii", "fixed", "grains")):
            raise InputError(f"packing must be a Packing, got {type(packing).__name__}")
        check_agree(comm, "LinearModel.from_packing", friction=friction, damping=damping,
                    prestress=prestress, rattlers=rattlers, regularization=regularization,
                    mechanisms=mechanisms, grains=grains,
                    packing=[getattr(packing, f, None) for f in
                             ("positions", "radii", "fixed", "box", "periodic", "gravity")])
        friction = normalize_friction(friction)
        damping = Damping() if damping is None else damping
        if not isinstance(damping, Damping):
            raise InputError(f"damping must be a Damping, got {type(damping).__name__}")
        if rattlers not in ("remove", "keep"):
            raise InputError(f"unknown rattlers option {rattlers!r}: use 'remove' or 'keep'")
        if mechanisms not in ("remove", "keep"):
            raise InputError(f"unknown mechanisms option {mechanisms!r}: use 'keep' or "
                             "'remove'")
        if regularization is not None:
            if rattlers != "keep":
                raise InputError("regularization applies to kept rattlers only: pass "
                                 "rattlers='keep' with it")
            if isinstance(regularization, bool) or not isinstance(
                    regularization, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(regularization) or regularization < 0:
                raise InputError(f"regularization must be a finite number >= 0 (stiffness "
                                 f"units), got {regularization!r}")
        if grains is not None and grains != packing.grains:
            packing = packing.replace(grains=grains)
        comm = petsc_comm(comm)

        network = ContactNetwork.from_packing(packing)
        if not ((network.kind == MOBILE_MOBILE) | (network.kind == MOBILE_WALL)).any():
            raise InputError("the packing has no contacts between mobile grains or with the "
                             "walls: there is nothing to linearize")
        if not network.mobile.any():
            raise InputError("the packing has no mobile grains (all are walls)")
        reduced, found = _remove_rattlers(network, friction, mechanisms == "remove",
                                          allow_empty=rattlers == "keep")
        if rattlers == "remove":
            network, removed, reg = reduced, found, None
        else:
            removed = found
            reg = 1e-8 if regularization is None else float(regularization)
            if found.size:
                log.warning("keeping %d rattler grains, regularised by %g stiffness units",
                            found.size, reg)
        layout = dof_layout(network, friction)
        return cls._assemble(comm, network, layout, friction, damping, bool(prestress),
                             rattlers, removed, reg)

    @classmethod
    def _assemble(cls, comm, network, layout, friction, damping, prestress, rattlers, removed,
                  reg, K=None, k_wall=None):
        bs = layout.dofs_per_grain
        ranges = grain_ranges(layout.n_grains, comm.getSize())
        g0, g1 = int(ranges[comm.getRank()]), int(ranges[comm.getRank() + 1])
        used = network.select(used_contacts(network, layout.index))
        k_n, k_t, _ = contact_stiffnesses(used)
        mean = (float(k_n.mean()) / layout.units.stiffness,
                float(k_t.mean()) / layout.units.stiffness)
        regularization = None
        if reg is not None and removed.size:
            regularization = (layout.index[removed], reg)
        contact = damping.model == "contact"
        n_dof = layout.n_dof
        # On one rank PETSc uses the CSR arrays in place, so K and C are built in one
        # pass; on several it copies them, so they are built one after the other and
        # each numpy copy is dropped as soon as PETSc has it (peak: 1.5x the storage).
        passes = []
        if K is None and contact and comm.getSize() == 1:
            passes.append((True, True))
        else:
            if K is None:
                passes.append((True, False))
            if contact:
                passes.append((False, True))
        c_wall = None
        for stiff, damp in passes:
            rows = on_every_rank(comm, lambda stiff=stiff, damp=damp: assemble_rows(
                network, layout, (g0, g1), prestress=prestress, damping=mean if damp else None,
                regularization=regularization, stiffness=stiff))
            k_csr, c_csr = rows.K, rows.C
            if stiff:
                k_wall = petsc_vec(rows.k_wall, n_dof, bs, comm)
            if damp:
                c_wall = petsc_vec(rows.c_wall, n_dof, bs, comm)
            del rows
            if stiff:
                K = petsc_aij(k_csr, n_dof, bs, comm, symmetric=True)
            del k_csr
            if damp:
                C = petsc_aij(c_csr, n_dof, bs, comm, symmetric=True)
            del c_csr
            if comm.getSize() > 1:
                release_memory()
        if not contact:  # proportional damping: C is K itself
            C, c_wall = K, k_wall
        M = petsc_diagonal(layout.mass_diagonal[g0 * bs:g1 * bs], n_dof, bs, comm)
        weights = np.zeros((g1 - g0, bs))
        weights[:, 2] = layout.mass_diagonal[g0 * bs:g1 * bs].reshape(-1, bs)[:, 2]
        model = cls(comm=comm, network=network, layout=layout, friction=friction,
                    damping=damping, prestress=prestress, rattlers=rattlers, removed=removed,
                    regularization=reg, K=K, C=C, M=M,
                    k_wall=k_wall, c_wall=c_wall,
                    mass_weights=petsc_vec(weights.ravel(), n_dof, bs, comm),
                    grain_range=(g0, g1), mean_stiffness=mean)
        log.info("linear model: %d grains, %d dof, friction %s, damping %s", layout.n_grains,
                 n_dof, friction, damping)
        return model

    def with_damping(self, damping) -> LinearModel:
        """The same model with another damping; shares M and K (and C if the model name is kept).

        Changing only xi never re-assembles; changing the damping model
        assembles the new C once. Collective on comm.
        """
        if not isinstance(damping, Damping):
            raise InputError(f"damping must be a Damping, got {type(damping).__name__}")
        if damping.model == self._damping.model:
            new = LinearModel.__new__(LinearModel)
            new.__dict__.update(self.__dict__)
            new._damping = damping
            new._B = None
            return new
        reg = self._regularization if self._rattler_mode == "keep" else None
        return LinearModel._assemble(self._comm, self._network, self._layout, self._friction,
                                     damping, self._prestress, self._rattler_mode,
                                     self._rattlers, reg, K=self._K, k_wall=self._k_wall)

    def with_xi(self, xi) -> LinearModel:
        """The same model with damping time ``xi`` (s); shares M, K and C."""
        return self.with_damping(Damping(self._damping.model, xi))

    # -- read-only properties ---------------------------------------------
    comm = property(lambda self: self._comm, doc="PETSc communicator of the matrices.")
    friction = property(lambda self: self._friction, doc='"slip" or "stick".')
    damping = property(lambda self: self._damping, doc="The Damping.")
    prestress = property(lambda self: self._prestress, doc="Whether K has the geometric term.")
    network = property(lambda self: self._network, doc="The ContactNetwork used.")
    layout = property(lambda self: self._layout, doc="The DofLayout (assembly.DofLayout).")
    M = property(lambda self: self._M, doc="Mass matrix (reduced units), PETSc AIJ.")
    K = property(lambda self: self._K, doc="Stiffness matrix (reduced units), PETSc AIJ.")
    C = property(lambda self: self._C, doc="Damping per unit reduced xi; B = xi_reduced C.")
    mass_weights = property(lambda self: self._mass_weights,
                            doc="Vec of m_i / mass_unit on the z translations, 0 elsewhere.")
    grain_range = property(lambda self: self._grain_range,
                           doc="Model grains [g0, g1) whose rows this rank owns.")

    @property
    def xi(self) -> float:
        """Damping time xi in s."""
        return self._damping.xi

    @property
    def xi_reduced(self) -> float:
        """Xi / time_unit."""
        return self._damping.xi / self.time_unit

    @property
    def B(self):
        """Damping matrix B = xi_reduced C (reduced units), PETSc AIJ, same sparsity as K."""
        if self._B is None:
            B = self._C.copy()
            B.scale(self.xi_reduced)
            self._B = mark_symmetric(B)
        return self._B

    @property
    def dofs_per_grain(self) -> int:
        """3 (slip: translations) or 6 (stick: translations and L0 theta)."""
        return self._layout.dofs_per_grain

    @property
    def n_grains(self) -> int:
        """Number of mobile grains in the model."""
        return self._layout.n_grains

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom, n_grains * dofs_per_grain."""
        return self._layout.n_dof

    @property
    def grain_ids(self) -> np.ndarray:
        """Packing indices of the model's grains, shape (n_grains,)."""
        return self._layout.grain_ids

    @property
    def removed_rattlers(self) -> np.ndarray:
        """Packing indices of the grains removed as rattlers (empty if kept)."""
        if self._rattler_mode == "keep":
            return np.zeros(0, dtype=np.int64)
        return self._rattlers

    @property
    def rattlers(self) -> np.ndarray:
        """Packing indices of the rattlers found (removed or kept and regularised)."""
        return self._rattlers

    @property
    def mean_contact_stiffness(self) -> tuple:
        """(mean k_n, mean k_t) over the contacts used, in N/m (the contact damping's)."""
        s = self._layout.units.stiffness
        return (self._mean_stiffness[0] * s, self._mean_stiffness[1] * s)

    @property
    def length_unit(self) -> float:
        """Length unit in m (mean radius of the model's grains)."""
        return self._layout.units.length

    @property
    def mass_unit(self) -> float:
        """Mass unit in kg (mean mass of the model's grains)."""
        return self._layout.units.mass

    @property
    def stiffness_unit(self) -> float:
        """Stiffness unit in N/m (mean tangent k_n = 2 E* a of the contacts used)."""
        return self._layout.units.stiffness

    @property
    def time_unit(self) -> float:
        """Time unit sqrt(mass_unit / stiffness_unit) in s."""
        return self._layout.units.time

    @property
    def frequency_unit(self) -> float:
        """Angular frequency unit 1 / time_unit in rad/s."""
        return self._layout.units.frequency

    @property
    def total_mass(self) -> float:
        """Mass of the model's (mobile) grains in kg."""
        return float(self._layout.mass_diagonal.reshape(-1, self.dofs_per_grain)[:, 0].sum()
                     * self.mass_unit)

    # -- wall coupling -----------------------------------------------------
    def wall_force(self, omega):
        """Wall coupling f_w(omega) = -(K_mw - i omega B_mw) 1_wz (PHYSICS.md section 6).

        Parameters
        ----------
        omega : float
            Angular frequency in rad/s (SI); converted to omega * time_unit inside.

        Returns
        -------
        PETSc.Vec
            Reduced units (force per unit wall displacement, in stiffness units),
            so that H(omega) u = f_w W with u / W dimensionless and
            M_eff(omega) = (mass_weights . u / W) * mass_unit. Collective on comm.
        """
        if isinstance(omega, bool) or not isinstance(omega, (int, float, np.integer, np.floating)) \
                or not math.isfinite(omega):
            raise InputError(f"omega must be a finite real frequency in rad/s, got {omega!r}")
        w = float(omega) * self.time_unit
        f = self._k_wall.copy()
        f.axpy(-1j * w * self.xi_reduced, self._c_wall)
        f.scale(-1.0)
        return f

    @property
    def wall_stiffness(self):
        """K_mw 1_wz (reduced), a Vec: f_w(0) = -wall_stiffness."""
        return self._k_wall

    @property
    def wall_damping(self):
        """C_mw 1_wz (reduced, per unit reduced xi), a Vec: B_mw 1_wz = xi_reduced * this."""
        return self._c_wall

    # -- conversions -------------------------------------------------------
    def to_scipy(self):
        """(M, B, K) as real scipy CSR in reduced units, gathered on every rank.

        For small systems and tests. Collective on comm.
        """
        return tuple(gather_csr(A).real.tocsr() for A in (self.M, self.B, self.K))

    def vector_to_numpy(self, v) -> np.ndarray:
        """All entries of a PETSc Vec of this model on every rank. Collective on comm."""
        parts = self._comm.tompi4py().allgather(v.getArray(readonly=True).copy())
        return np.concatenate(parts)

    def to_grains(self, x):
        """Per-grain motion of a model vector (all n_dof entries, e.g. a mode).

        Parameters
        ----------
        x : array_like, shape (n_dof,)
            Reduced-unit dofs (translations and L0 theta per grain).

        Returns
        -------
        u : ndarray, shape (n_packing_grains, 3)
            Translations in m (x times length_unit); zero for walls and removed
            rattlers, so rows match ``packing.positions``.
        theta : ndarray, shape (n_packing_grains, 3) or None
            Rotations in rad (friction "stick"), None for "slip".
        """
        x = np.asarray(x)
        if x.shape != (self.n_dof,):
            raise InputError(f"x must have shape ({self.n_dof},), got {x.shape}")
        bs = self.dofs_per_grain
        per = x.reshape(-1, bs)
        n = self._network.n_grains
        u = np.zeros((n, 3), dtype=x.dtype)
        u[self.grain_ids] = per[:, :3] * self.length_unit
        if bs == 3:
            return u, None
        theta = np.zeros((n, 3), dtype=x.dtype)
        theta[self.grain_ids] = per[:, 3:]  # the dof is L0 theta in units of L0: theta
        return u, theta

    def export(self, directory, format="petsc"):
        """Write M, K, B and the wall coupling to ``directory`` for other solvers.

        See :func:`granslepc.io.matrices.export_model` (files, formats, units).
        Collective on comm.
        """
        from .io.matrices import export_model
        export_model(self, directory, format)

    def __repr__(self):
        return (f"LinearModel(n_grains={self.n_grains}, n_dof={self.n_dof}, "
                f"friction={self.friction!r}, damping={self.damping!r}, "
                f"prestress={self.prestress}, removed_rattlers={self.removed_rattlers.size})")
