"""Contact network: contacts and their geometry, periodic images, rattlers, bad input."""

from itertools import product

import numpy as np
import pytest

from granslepc import InputError, Packing
from granslepc.network import (
    MOBILE_MOBILE,
    MOBILE_WALL,
    WALL_WALL,
    ContactNetwork,
    normalize_friction,
)
from granslepc.testing import (
    column_lattice,
    grain_on_wall,
    pair_through_two_images,
    rattler_packing,
    synthetic_packing,
)

EPS = np.finfo(float).eps


def _brute_force_contacts(packing):
    """All overlapping (p < q, image) triples by an O(n^2 27) search."""
    pos, radii, box = packing.positions, packing.radii, packing.box
    found = set()
    for image in product(*[(-1, 0, 1) if p else (0,) for p in packing.periodic]):
        s = np.array(image) * box
        d = pos[None, :, :] + s - pos[:, None, :]
        gap = np.linalg.norm(d, axis=2) - radii[:, None] - radii[None, :]
        for p, q in zip(*np.nonzero(gap < 0), strict=True):
            if p < q:
                found.add((int(p), int(q), *image))
    return found


def _as_set(net, box):
    images = np.rint(net.shifts / box).astype(int)
    return {(int(p), int(q), *map(int, s)) for (p, q), s in zip(net.pairs, images, strict=True)}


@pytest.mark.parametrize("seed", [0, 1])
def test_contacts_match_brute_force(seed):
    packing = synthetic_packing(250, seed=seed).packing
    net = ContactNetwork.from_packing(packing)
    assert _as_set(net, packing.box) == _brute_force_contacts(packing)
    assert net.n_contacts > 3 * packing.n_grains  # jammed-like: z > 6


def test_contact_geometry():
    packing = synthetic_packing(250, seed=2).packing
    net = ContactNetwork.from_packing(packing)
    p, q = net.pairs.T
    branch = packing.positions[q] + net.shifts - packing.positions[p]
    np.testing.assert_allclose(net.normals * net.distances[:, None], branch, rtol=0,
                               atol=4 * EPS * packing.box.max())
    np.testing.assert_allclose(np.linalg.norm(net.normals, axis=1), 1.0, rtol=0, atol=4 * EPS)
    np.testing.assert_allclose(net.overlaps, packing.radii[p] + packing.radii[q] - net.distances,
                               rtol=0, atol=0)
    assert (net.overlaps > 0).all()
    np.testing.assert_allclose(net.lever_arms.sum(axis=1), net.distances, rtol=4 * EPS)
    np.testing.assert_array_equal(net.lever_arms[:, 0], packing.radii[p] - net.overlaps / 2)
    kind = packing.fixed[p].astype(int) + packing.fixed[q]
    np.testing.assert_array_equal(net.kind, kind)
    assert {MOBILE_MOBILE, MOBILE_WALL, WALL_WALL} <= set(net.kind.tolist())
    z = np.bincount(net.pairs[net.kind != WALL_WALL].ravel(), minlength=packing.n_grains)
    np.testing.assert_array_equal(net.coordination, z)
    with pytest.raises(ValueError):
        net.pairs[0, 0] = 1  # read-only
    assert repr(net).startswith(f"ContactNetwork(n_grains={packing.n_grains}, "
                                f"n_contacts={net.n_contacts}")


def test_grain_on_wall_contact():
    case = grain_on_wall()
    net = ContactNetwork.from_packing(case.packing)
    assert net.n_contacts == 1 and net.kind[0] == MOBILE_WALL
    np.testing.assert_array_equal(net.pairs[0], [0, 1])
    np.testing.assert_allclose(net.normals[0], [0, 0, 1], rtol=0, atol=EPS)
    R = case.packing.radii[0]
    # the overlap is recovered from positions: absolute error ~ eps * 2R
    assert abs(net.overlaps[0] - case.expected["overlap"]) <= 4 * EPS * 2 * R


def test_periodic_images_of_a_lattice():
    """Simple-cubic lattice, 3 x 3 periodic: every mobile grain has 4 lateral + 2 vertical
    contacts (top layer 5), contacts across the box carry the image shift."""
    case = column_lattice(3, columns=(3, 3), overlap=1e-3, lateral_contacts=True)
    packing = case.packing
    net = ContactNetwork.from_packing(packing)
    z = net.coordination
    layer = np.rint((packing.positions[:, 2] - packing.radii) / (2 * packing.radii[0]))
    assert (z[layer == 1] == 6).all() and (z[layer == 2] == 6).all() and (z[layer == 3] == 5).all()
    crossing = np.abs(net.shifts).sum(axis=1) > 0
    assert crossing.sum() == 2 * 3 * 4  # 3 x 3 columns, 4 layers: one wrap per row, x and y
    np.testing.assert_allclose(net.overlaps, case.expected["overlap"],
                               rtol=0, atol=8 * EPS * packing.radii[0])


def test_pair_touching_through_two_images():
    """In a box only slightly wider than two grains, a pair touches on both sides."""
    case = pair_through_two_images()
    net = ContactNetwork.from_packing(case.packing)
    assert net.n_contacts == case.expected["n_contacts"] == 2
    np.testing.assert_allclose(sorted(net.normals[:, 0]), [-1, 1], rtol=0, atol=EPS)
    # overlaps from positions: absolute error ~ eps * 4R
    np.testing.assert_allclose(net.overlaps, case.expected["overlap"], rtol=0,
                               atol=8 * EPS * 4 * case.packing.radii[0])


def test_overlap_beyond_physical_limit():
    R = 1e-3
    packing = Packing(positions=[[2e-3, 2e-3, 1e-3], [2e-3, 2e-3, 1e-3 + 1.8 * R]],
                      radii=[R, R], fixed=[True, False], box=[4e-3, 4e-3, 5e-3])
    with pytest.raises(InputError, match="overlap by .* more than 0.1 of the smaller radius"):
        ContactNetwork.from_packing(packing)
    assert ContactNetwork.from_packing(packing, max_relative_overlap=0.3).n_contacts == 1


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_rattlers_removed_exactly(friction):
    case = rattler_packing()
    net = ContactNetwork.from_packing(case.packing)
    z = net.coordination
    assert z[case.expected["bridge"]] == 3 and z[case.expected["top"]] == 1
    assert (z[case.expected["tetra"]] == 3).all() and z[case.expected["zero"]] == 0
    reduced, removed = net.remove_rattlers(friction)
    np.testing.assert_array_equal(removed, case.expected[f"rattlers_{friction}"])
    np.testing.assert_array_equal(reduced.removed, removed)
    assert not reduced.mobile[removed].any()
    assert (reduced.pairs[:, :, None] != removed[None, None, :]).all()  # their contacts are gone
    # the rest is rigid and keeps all its contacts
    assert reduced.n_contacts == net.n_contacts - 2 - 1 - 6
    assert (reduced.coordination[reduced.mobile] >= (4 if friction == "slip" else 3)).all()


def test_rattler_cascade_with_friction():
    """With friction the bridge (3 contacts) is held until the grain on it (1 contact) goes."""
    case = rattler_packing()
    net = ContactNetwork.from_packing(case.packing)
    b, t = case.expected["bridge"], case.expected["top"]
    assert net.without([t]).coordination[b] == 2
    reduced, removed = net.remove_rattlers("stick")
    assert b in removed and t in removed


def test_a_floppy_lattice_is_a_mechanism_not_rattlers():
    """A frictionless simple-cubic lattice has 5-6 contacts per grain and a path to the
    wall from each: no grain is a rattler, whatever the lattice's size (it shears freely,
    a mechanism that the model keeps and the solvers report as zero modes)."""
    for columns, layers in (((3, 3), 2), ((4, 4), 6)):
        packing = column_lattice(layers, columns=columns, overlap=1e-3,
                                 lateral_contacts=True).packing
        net = ContactNetwork.from_packing(packing)
        for friction in ("slip", "stick"):
            kept, removed = net.remove_rattlers(friction)
            assert removed.size == 0 and kept.mobile.sum() == columns[0] * columns[1] * layers


def test_unknown_friction():
    assert normalize_friction("stick") == "stick"
    with pytest.raises(InputError, match="unknown friction 'rough'"):
        ContactNetwork.from_packing(grain_on_wall().packing).remove_rattlers("rough")


def test_removal_is_never_silent(caplog):
    case = rattler_packing()
    net = ContactNetwork.from_packing(case.packing)
    with caplog.at_level("WARNING", logger="granslepc.network"):
        _, removed = net.remove_rattlers("stick")
    assert f"removed {removed.size} rattler grains" in caplog.text
    assert str(case.expected["bridge"]) in caplog.text
