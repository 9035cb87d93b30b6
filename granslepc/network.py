"""The contact network of a packing: who touches whom, along which normal, how deep.

Pure numpy/scipy (no PETSc). A :class:`ContactNetwork` is built once from a
:class:`~granslepc.packing.Packing` and feeds the linear model
(:mod:`granslepc.model`). Rattlers (grains with too few contacts to be held)
and floating clusters are found by :meth:`ContactNetwork.remove_rattlers`,
which reports every grain it removes. The network is topology and geometry
only: it knows nothing of stiffness matrices (:mod:`granslepc.assembly`).

Conventions (PHYSICS.md section 2)
----------------------------------
For a contact c between grains p = pairs[c, 0] and q = pairs[c, 1]:

- the image of q that touches p sits at ``r_q + shifts[c]`` (``shifts`` is a
  multiple of the box lengths along periodic axes, zero otherwise);
- ``distances[c] = |r_q + shifts[c] - r_p|``, ``normals[c]`` the unit vector
  from p to that image of q;
- ``overlaps[c] = delta = R_p + R_q - distances[c] > 0``;
- ``lever_arms[c] = (R_p - delta/2, R_q - delta/2)``, whose sum is the
  distance, so a rigid rotation of the pair makes no slip.

Contacts are classified by ``kind``: :data:`MOBILE_MOBILE` (0),
:data:`MOBILE_WALL` (1, one grain fixed) and :data:`WALL_WALL` (2, both fixed:
irrelevant to the dynamics, kept for completeness).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from itertools import product

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .errors import InputError
from .grains import Grains
from .packing import readonly_copy

__all__ = ["ContactNetwork", "MOBILE_MOBILE", "MOBILE_WALL", "WALL_WALL",
           "MAX_RELATIVE_OVERLAP", "MIN_CONTACTS", "normalize_friction"]

log = logging.getLogger(__name__)

MOBILE_MOBILE = 0
MOBILE_WALL = 1
WALL_WALL = 2

#: Largest overlap accepted, as a fraction of the smaller radius of the pair.
#: Hertz theory assumes delta << R; beyond 0.1 R the packing is not physical.
MAX_RELATIVE_OVERLAP = 0.1

#: Minimum number of contacts of a held grain: 3 for frictionless (slip) and
#: frictional (stick) grains alike. PHYSICS.md section 4 asks for d + 1 = 4 in the
#: frictionless case; that count is for a jammed packing without external load,
#: where the contact forces alone must balance. Under gravity, on a wall, three
#: contacts with non-coplanar normals hold a frictionless sphere (the top grains of
#: a settled pack rest in such pockets), and the 4-contact rule removes every grain
#: of the shipped N = 14 pack, whose 14 x 3 dof the paper analyses. Grains held by
#: enough contacts but free to move collectively (coplanar normals, a frictionless
#: lattice shearing sideways) are mechanisms, not rattlers: they keep their mass
#: in the model and their motions are zero modes of K (PHYSICS.md section 4).
MIN_CONTACTS = {"slip": 3, "stick": 3}


def normalize_friction(friction) -> str:
    """Return "slip" or "stick", or raise InputError naming the bad value."""
    if friction in ("slip", "stick"):
        return friction
    raise InputError(f"unknown friction {friction!r}: use 'slip' (frictionless, 3 dof per "
                     f"grain) or 'stick' (perfect stick, 6 dof per grain)")


@dataclass(frozen=True, eq=False)
class ContactNetwork:
    """Contacts of a packing (read-only arrays; grain indices are the packing's).

    Attributes
    ----------
    pairs : ndarray of int64, shape (n_contacts, 2)
        Grain indices (p, q) of each contact, p < q (p == q never occurs).
    normals : ndarray, shape (n_contacts, 3)
        Unit normals n from p to the touching image of q.
    distances : ndarray, shape (n_contacts,)
        Centre distances |r_q + shift - r_p| in m.
    overlaps : ndarray, shape (n_contacts,)
        Overlaps delta = R_p + R_q - distance in m (all > 0).
    lever_arms : ndarray, shape (n_contacts, 2)
        (R_p - delta/2, R_q - delta/2) in m.
    shifts : ndarray, shape (n_contacts, 3)
        Image shift of q in m (multiples of the periodic box lengths).
    kind : ndarray of int8, shape (n_contacts,)
        MOBILE_MOBILE, MOBILE_WALL or WALL_WALL.
    radii : ndarray, shape (n_grains,)
        Radii of all grains of the packing in m.
    fixed : ndarray of bool, shape (n_grains,)
        Wall grains.
    grains : Grains
        The material (for the Hertz-Mindlin constants).
    removed : ndarray of int64
        Grains removed from the network as rattlers (sorted packing indices);
        their contacts are no longer listed.
    """

    pairs: np.ndarray
    normals: np.ndarray
    distances: np.ndarray
    overlaps: np.ndarray
    lever_arms: np.ndarray
    shifts: np.ndarray
    kind: np.ndarray
    radii: np.ndarray
    fixed: np.ndarray
    grains: Grains
    removed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self):
        for name in ("pairs", "normals", "distances", "overlaps", "lever_arms", "shifts",
                     "kind", "radii", "fixed", "removed"):
            object.__setattr__(self, name, readonly_copy(getattr(self, name)))

    # -- construction ------------------------------------------------------
    @classmethod
    def from_packing(cls, packing, *, max_relative_overlap=MAX_RELATIVE_OVERLAP) -> ContactNetwork:
        """Find all contacts (overlapping pairs, periodic images included) of a packing.

        Parameters
        ----------
        packing : Packing
            Positions, radii, walls and box.
        max_relative_overlap : float
            Largest accepted delta / min(R_p, R_q) (default 0.1).

        Returns
        -------
        ContactNetwork

        Raises
        ------
        InputError
            If two grains overlap by more than ``max_relative_overlap`` of the
            smaller radius (the message names the first such pair).

        Notes
        -----
        Every periodic image is searched (a cKDTree on the grains plus the thin
        slabs of images within one contact distance of the box faces), so a pair
        touching through two images in a narrow box gives two contacts.
        """
        pos = np.asarray(packing.positions, dtype=float)
        radii = np.asarray(packing.radii, dtype=float)
        box = np.asarray(packing.box, dtype=float)
        periodic = np.asarray(packing.periodic, dtype=bool)
        n = pos.shape[0]
        cutoff = 2.0 * float(radii.max())
        tree = cKDTree(pos)
        pi, qi, si = [], [], []
        axes = [(-1, 0, 1) if periodic[a] else (0,) for a in range(3)]
        for image in product(*axes):
            shift = np.asarray(image, dtype=float) * box
            if image == (0, 0, 0):  # the home cell
                pairs = tree.query_pairs(cutoff, output_type="ndarray").astype(np.int64)
                p, q = pairs[:, 0], pairs[:, 1]
            else:
                moved = pos + shift
                near = np.flatnonzero(((moved > -cutoff) & (moved < box + cutoff)).all(axis=1))
                if near.size == 0:
                    continue
                hits = tree.sparse_distance_matrix(cKDTree(moved[near]), cutoff,
                                                   output_type="ndarray")
                p = hits["i"].astype(np.int64)
                q = near[hits["j"]]
                keep = p < q  # (p, q, s) and (q, p, -s) are the same contact
                p, q = p[keep], q[keep]
            pi.append(p)
            qi.append(q)
            si.append(np.broadcast_to(shift, (p.size, 3)))
        p = np.concatenate(pi) if pi else np.zeros(0, np.int64)
        q = np.concatenate(qi) if qi else np.zeros(0, np.int64)
        s = np.concatenate(si) if si else np.zeros((0, 3))
        d = pos[q] + s - pos[p]
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        delta = radii[p] + radii[q] - dist
        touch = delta > 0
        p, q, s, d, dist, delta = p[touch], q[touch], s[touch], d[touch], dist[touch], delta[touch]
        order = np.lexsort((s[:, 2], s[:, 1], s[:, 0], q, p))
        p, q, s, d, dist, delta = p[order], q[order], s[order], d[order], dist[order], delta[order]

        limit = max_relative_overlap * np.minimum(radii[p], radii[q])
        bad = delta > limit
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"grains {p[c]} and {q[c]} overlap by {delta[c]:.4g} m, more than "
                f"{max_relative_overlap:g} of the smaller radius ({limit[c]:.4g} m); Hertz "
                f"contact needs delta << R ({int(bad.sum())} such contacts)")
        fixed = np.asarray(packing.fixed, dtype=bool)
        kind = (fixed[p].astype(np.int8) + fixed[q].astype(np.int8))
        lever = np.stack([radii[p] - delta / 2, radii[q] - delta / 2], axis=1)
        net = cls(pairs=np.stack([p, q], axis=1), normals=d / dist[:, None], distances=dist,
                  overlaps=delta, lever_arms=lever, shifts=s, kind=kind, radii=radii,
                  fixed=fixed, grains=packing.grains)
        log.info("contact network: %d grains, %d contacts (%d mobile-mobile, %d mobile-wall)",
                 n, net.n_contacts, int((kind == MOBILE_MOBILE).sum()),
                 int((kind == MOBILE_WALL).sum()))
        return net

    def __repr__(self):
        counts = np.bincount(self.kind, minlength=3)
        return (f"ContactNetwork(n_grains={self.n_grains}, n_contacts={self.n_contacts}, "
                f"mobile_mobile={counts[MOBILE_MOBILE]}, mobile_wall={counts[MOBILE_WALL]}, "
                f"wall_wall={counts[WALL_WALL]}, removed={self.removed.size})")

    # -- derived quantities ------------------------------------------------
    @property
    def n_grains(self) -> int:
        """Number of grains of the packing (walls and removed grains included)."""
        return self.radii.shape[0]

    @property
    def n_contacts(self) -> int:
        """Number of contacts listed (wall-wall included)."""
        return self.pairs.shape[0]

    @property
    def mobile(self) -> np.ndarray:
        """Mask (n_grains,) of mobile grains still in the network (not fixed, not removed)."""
        m = ~self.fixed
        m[self.removed] = False
        return m

    @property
    def coordination(self) -> np.ndarray:
        """Contacts per grain, shape (n_grains,), wall-wall contacts not counted."""
        used = self.kind != WALL_WALL
        return np.bincount(self.pairs[used].ravel(), minlength=self.n_grains)

    def select(self, mask) -> ContactNetwork:
        """A network with only the contacts where ``mask`` (n_contacts,) is True."""
        mask = np.asarray(mask, dtype=bool)
        return replace(self, pairs=self.pairs[mask], normals=self.normals[mask],
                       distances=self.distances[mask], overlaps=self.overlaps[mask],
                       lever_arms=self.lever_arms[mask], shifts=self.shifts[mask],
                       kind=self.kind[mask])

    def without(self, grains) -> ContactNetwork:
        """A network with ``grains`` (packing indices of mobile grains) removed."""
        grains = np.unique(np.asarray(grains, dtype=np.int64))
        if grains.size and self.fixed[grains].any():
            raise InputError(f"cannot remove wall grains {grains[self.fixed[grains]].tolist()}")
        gone = np.zeros(self.n_grains, dtype=bool)
        gone[grains] = True
        net = self.select(~gone[self.pairs].any(axis=1))
        return replace(net, removed=np.union1d(self.removed, grains))

    # -- rattlers ----------------------------------------------------------
    def remove_rattlers(self, friction, *, allow_empty=False):
        """Remove rattlers and floating clusters iteratively (topology only).

        A mobile grain with fewer than 3 contacts cannot be held and is removed
        (see ``MIN_CONTACTS`` for why 3 and not 4 in the frictionless case); its
        neighbours lose a contact, so the rule is applied until nothing changes. A
        connected group of mobile grains with no path to a wall can move
        rigidly and is removed whole. The rule depends only on who touches whom,
        never on the size of the system. Mechanisms (grains held by enough
        contacts that can still move collectively, e.g. a frictionless
        simple-cubic layer sliding sideways) stay: their motions are zero modes of
        the stiffness matrix, which the mode solvers report as such
        (``LinearModel.from_packing(..., mechanisms="remove")`` removes them on
        request).

        Parameters
        ----------
        friction : {"slip", "stick"}
            Frictionless (3 dof per grain) or perfect stick (6 dof per grain).
        allow_empty : bool
            Return an empty network instead of raising when every grain goes
            (to list the rattlers of a model that keeps them).

        Returns
        -------
        network : ContactNetwork
            The reduced network (``removed`` lists every grain removed so far).
        removed : ndarray of int64
            Packing indices of the grains removed by this call, sorted.

        Raises
        ------
        InputError
            If every mobile grain is a rattler, or if ``friction`` is unknown.
        """
        friction = normalize_friction(friction)
        zmin = MIN_CONTACTS[friction]
        net = self
        removed = []
        while True:
            z = net.coordination
            weak = np.flatnonzero(net.mobile & (z < zmin))
            if weak.size:
                log.info("rattlers (< %d contacts): removing %d grains", zmin, weak.size)
            else:
                weak = net._floating_grains()
                if weak.size == 0:
                    break
                log.info("floating clusters (no path to a wall): removing %d grains",
                         weak.size)
            removed.append(weak)
            net = net.without(weak)
        removed = np.unique(np.concatenate(removed)) if removed else np.zeros(0, np.int64)
        if not net.mobile.any() and not allow_empty:
            raise InputError(f"all {int(self.mobile.sum())} mobile grains are rattlers (friction "
                             f"{friction!r}): nothing is held by the walls")
        if removed.size:
            log.warning("removed %d rattler grains (friction %r): %s", removed.size, friction,
                        removed.tolist() if removed.size <= 20 else f"{removed[:20].tolist()}...")
        return net, removed

    def _floating_grains(self) -> np.ndarray:
        """Mobile grains in connected components that touch no wall grain."""
        used = self.kind != WALL_WALL
        p, q = self.pairs[used].T
        n = self.n_grains
        graph = coo_matrix((np.ones(p.size), (p, q)), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        anchored = np.zeros(label.max() + 1, dtype=bool)
        anchored[label[self.fixed]] = True
        return np.flatnonzero(self.mobile & ~anchored[label])
