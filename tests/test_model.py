"""LinearModel: exact stiffnesses and frequencies, K properties, damping models, wall coupling,
finite differences of the DEM forces, export, bad input."""

import math

import numpy as np
import pytest
import scipy.io
import scipy.linalg as sl
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import granslepc.data
from granslepc import InputError, Packing
from granslepc._petsc import PETSc
from granslepc.assembly import assemble_rows, dof_layout
from granslepc.model import Damping, LinearModel
from granslepc.network import ContactNetwork
from granslepc.testing import column_lattice, grain_on_wall, rattler_packing, synthetic_packing

EPS = np.finfo(float).eps
SELF = PETSc.COMM_SELF
DATA = granslepc.data.DIRECTORY


@pytest.fixture(scope="module")
def settled():
    """The shipped 14-grain packing, settled by the DEM with friction (mu = 0.5)."""
    return Packing.load(DATA / "packing_N14.h5")


@pytest.fixture(scope="module")
def small():
    """A 300-grain jammed-like packing (rattlers removed by the model)."""
    return synthetic_packing(300, seed=7).packing


@pytest.fixture(scope="module")
def stick_model(small):
    return LinearModel.from_packing(small, friction="stick", damping=Damping("contact", 1e-4),
                                    comm=SELF)


@pytest.fixture(scope="module")
def slip_model(small):
    return LinearModel.from_packing(small, friction="slip", damping=Damping("contact", 1e-4),
                                    comm=SELF)


# -- damping parameters ----------------------------------------------------------

def test_damping_validation():
    assert Damping().model == "contact" and Damping().xi == 0.0
    assert Damping("proportional", 1).xi == 1.0
    for bad, match in [(dict(model="viscous"), "unknown damping model 'viscous'"),
                       (dict(xi=-1e-4), "finite and >= 0"), (dict(xi=math.inf), "finite"),
                       (dict(xi=math.nan), "finite"), (dict(xi="1ms"), "number of seconds")]:
        with pytest.raises(InputError, match=match):
            Damping(**bad)
    with pytest.raises(AttributeError):
        Damping().xi = 1.0  # frozen


# -- exact cases -------------------------------------------------------------------

@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_grain_on_wall_exact_stiffness(friction):
    """k_zz = Hertz tangent stiffness at F_n = m g; with friction k_xx = k_yy = k_t."""
    case = grain_on_wall()
    model = LinearModel.from_packing(case.packing, friction=friction, rattlers="keep",
                                     regularization=0.0, comm=SELF)
    assert model.n_grains == 1 and model.rattlers.tolist() == [1]
    M, B, K = model.to_scipy()
    K = K.toarray() * model.stiffness_unit
    # the overlap comes back from the positions: relative error eps * 2R / delta
    R, delta = case.packing.radii[1], case.expected["overlap"]
    tol = 8 * EPS * 2 * R / delta
    assert K[2, 2] == pytest.approx(case.expected["k"], rel=tol, abs=0)
    assert model.stiffness_unit == pytest.approx(case.expected["k"], rel=tol)
    m = M.toarray() * model.mass_unit
    assert m[2, 2] == pytest.approx(case.expected["mass"], rel=4 * EPS)
    omega = np.sqrt(K[2, 2] / m[2, 2])
    assert omega == pytest.approx(case.expected["omega"], rel=tol)
    f0 = model.vector_to_numpy(model.wall_force(0.0)).real * model.stiffness_unit
    np.testing.assert_allclose(f0[:3], [0, 0, case.expected["k"]], rtol=tol, atol=0)
    if friction == "stick":
        assert K[0, 0] == pytest.approx(case.expected["k_t"], rel=tol)
        inertia = 0.4 * case.expected["mass"] * R**2
        assert m[3, 3] * model.length_unit**2 == pytest.approx(inertia, rel=4 * EPS)


@pytest.mark.parametrize("lateral", [False, True])
def test_column_lattice_gives_the_chain_frequencies(lateral):
    """Frictionless columns: the z motion is the chain of PHYSICS.md 7.2, once per column."""
    n_layers, columns = 6, ((3, 3) if lateral else (2, 2))
    case = column_lattice(n_layers, columns=columns, overlap=1e-3, lateral_contacts=lateral)
    model = LinearModel.from_packing(case.packing, friction="slip", rattlers="keep",
                                     regularization=0.0, comm=SELF)
    M, _, K = model.to_scipy()
    z = np.arange(2, model.n_dof, 3)
    xy = np.setdiff1d(np.arange(model.n_dof), z)
    assert abs(K[z][:, xy]).max() == 0.0  # z decouples exactly
    lam = sl.eigh(K[z][:, z].toarray(), M[z][:, z].toarray(), eigvals_only=True)
    omega = np.sqrt(lam) * model.frequency_unit
    expected = np.sort(np.repeat(case.expected["omega"], columns[0] * columns[1]))
    tol = 8 * EPS * 2 / 1e-3 + 100 * EPS  # overlap from positions, then a dense eigensolve
    np.testing.assert_allclose(omega, expected, rtol=tol)
    # and they are eigenvalues of the whole problem
    lam_all = sl.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    w_all = np.sqrt(np.clip(lam_all, 0, None)) * model.frequency_unit
    assert np.abs(w_all[:, None] - expected[None, :]).min(axis=0).max() <= tol * expected.max()


# -- properties of K and B -----------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", ["slip_model", "stick_model"])
def test_symmetric_and_positive_semidefinite(name, request):
    model = request.getfixturevalue(name)
    assert model.removed_rattlers.size > 0  # the synthetic packing has some
    M, B, K = model.to_scipy()
    for A in (K, B):
        assert abs(A - A.T).max() <= 4 * EPS * abs(A).max()
        lam = sl.eigvalsh(A.toarray())
        assert lam[0] >= -1e-12 * lam[-1]
    # rattlers removed: K itself is positive definite (no zero mode left), its smallest
    # eigenvalue above eigh's roundoff (n eps ||K||; 16x margin). The frictionless model
    # keeps grains held by three nearly coplanar contacts (soft: 1e-10 of the top), which
    # are held, not rattlers: the rattler rule is topological, whatever the size
    lam = sl.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    assert lam[0] > 16 * len(lam) * EPS * lam[-1]
    assert sp.isspmatrix_csr(K) and K.dtype == np.float64
    assert M.nnz == model.n_dof


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_rigid_translation_with_the_wall_is_free(friction, small):
    """Full system (walls as dofs): K times a rigid translation of everything is 0;
    on the model, K 1_z = f_w(0) (the mobile part of the same statement)."""
    net, _ = ContactNetwork.from_packing(small).remove_rattlers(friction)
    everyone = np.flatnonzero(net.mobile | net.fixed)
    full = assemble_rows(net, dof_layout(net, friction, grain_ids=everyone),
                         prestress=False).K
    bs = 3 if friction == "slip" else 6
    norm = abs(full).max()
    for axis in range(3):
        t = np.zeros((everyone.size, bs))
        t[:, axis] = 1.0
        assert abs(full @ t.ravel()).max() <= 100 * EPS * norm
    model = LinearModel.from_packing(small, friction=friction, comm=SELF)
    _, _, K = model.to_scipy()
    tz = np.zeros((model.n_grains, bs))
    tz[:, 2] = 1.0
    f0 = model.vector_to_numpy(model.wall_force(0.0))
    assert abs(f0.imag).max() == 0.0
    np.testing.assert_allclose(K @ tz.ravel(), f0.real, rtol=0, atol=100 * EPS * norm)
    assert abs(f0).max() > 0.1  # the wall does push


def test_rigid_rotation_of_an_isolated_frictional_cluster():
    """The floating tetrahedron of the rattler case, with lever arms R - delta/2."""
    case = rattler_packing(overlap=1e-2)
    net = ContactNetwork.from_packing(case.packing)
    tet = case.expected["tetra"]
    layout = dof_layout(net, "stick", grain_ids=tet)
    K = assemble_rows(net, layout).K
    L0 = layout.units.length
    rng = np.random.default_rng(0)
    omega = rng.normal(size=3)
    centre = case.packing.positions[tet].mean(axis=0) + rng.normal(size=3) * L0
    x = np.zeros((tet.size, 6))
    x[:, :3] = np.cross(omega, case.packing.positions[tet] - centre) / L0
    x[:, 3:] = omega  # L0 theta / L0
    norm = abs(K).max() * np.abs(x).max()
    assert abs(K @ x.ravel()).max() <= 100 * EPS * norm
    # lever arms R instead of R - delta/2 would not be rigid
    wrong = x.copy()
    wrong[:, 3:] *= 1 + 1e-2
    assert abs(K @ wrong.ravel()).max() > 1e-4 * norm


def test_proportional_damping_is_exactly_xi_k(small):
    model = LinearModel.from_packing(small, friction="stick",
                                     damping=Damping("proportional", 3e-4), comm=SELF)
    _, B, K = model.to_scipy()
    xi = model.xi_reduced
    assert xi == pytest.approx(3e-4 / model.time_unit, rel=EPS)
    assert model.C is model.K
    assert (B - xi * K).count_nonzero() == 0
    assert abs(B).max() > 0


def test_contact_damping_does_not_commute_but_shares_sparsity(stick_model):
    _, B, K = stick_model.to_scipy()
    K.sort_indices()
    B.sort_indices()
    np.testing.assert_array_equal(K.indptr, B.indptr)
    np.testing.assert_array_equal(K.indices, B.indices)
    comm = (K @ B - B @ K)
    assert abs(comm).max() > 1e-3 * abs(K).max() * abs(B).max()
    # each contact's dashpot is xi mean(k): B / xi_r has k_n = mean(k_n) = 1 stiffness unit
    kn, kt = stick_model.mean_contact_stiffness
    assert kn == pytest.approx(stick_model.stiffness_unit, rel=4 * EPS)
    # one material: every contact has k_t / k_n = 8 G* / (2 E*) = 2(1-nu)/(2-nu) (0.889),
    # so the means do too, to the rounding of two pairwise sums (~log2(n) eps each)
    nu = stick_model.network.grains.poisson_ratio
    assert kt / kn == pytest.approx(2 * (1 - nu) / (2 - nu), rel=64 * EPS)


def test_with_xi_shares_k_and_c(stick_model):
    other = stick_model.with_xi(5e-4)
    assert other.K is stick_model.K and other.C is stick_model.C and other.M is stick_model.M
    assert other.xi == 5e-4 and stick_model.xi == 1e-4
    _, B1, _ = stick_model.to_scipy()
    _, B5, _ = other.to_scipy()
    np.testing.assert_allclose(B5.toarray(), 5 * B1.toarray(), rtol=4 * EPS, atol=0)
    prop = stick_model.with_damping(Damping("proportional", 1e-4))
    assert prop.K is stick_model.K and prop.C is prop.K
    with pytest.raises(InputError):
        stick_model.with_xi(-1.0)
    # and back: the contact C assembled alone equals the original one
    back = prop.with_damping(Damping("contact", 1e-4))
    assert back.K is stick_model.K and back.C is not back.K
    _, Bb, _ = back.to_scipy()
    assert abs(Bb - B1).max() == 0.0
    np.testing.assert_array_equal(back.vector_to_numpy(back.wall_force(1e4)),
                                  stick_model.vector_to_numpy(stick_model.wall_force(1e4)))


def test_proportional_wall_force(small):
    """B = xi K, so f_w(omega) = -(1 - i omega xi) K_mw 1_wz."""
    model = LinearModel.from_packing(small, friction="slip",
                                     damping=Damping("proportional", 2e-4), comm=SELF)
    kw = model.vector_to_numpy(model.wall_stiffness)
    omega = 4e4
    got = model.vector_to_numpy(model.wall_force(omega))
    expected = -(1 - 1j * omega * 2e-4) * kw
    np.testing.assert_allclose(got, expected, rtol=8 * EPS, atol=0)


def test_wall_force_against_full_blocks(small):
    """f_w(omega) = -(K_mw - i omega B_mw) 1_wz from the full matrices (walls as dofs)."""
    model = LinearModel.from_packing(small, friction="stick",
                                     damping=Damping("contact", 2e-4), comm=SELF)
    net = model.network
    everyone = np.flatnonzero(net.mobile | net.fixed)
    layout = dof_layout(net, "stick", grain_ids=everyone, units=model.layout.units)
    mean_k = tuple(k / model.stiffness_unit for k in model.mean_contact_stiffness)
    full = assemble_rows(net, layout, damping=mean_k)
    mobile_rows = (layout.index[model.grain_ids][:, None] * 6 + np.arange(6)).ravel()
    wall_z = layout.index[np.flatnonzero(net.fixed)] * 6 + 2
    one = np.ones(wall_z.size)
    omega = 2.5e4  # rad/s
    w = omega * model.time_unit
    expected = -(full.K[mobile_rows][:, wall_z] @ one
                 - 1j * w * model.xi_reduced * (full.C[mobile_rows][:, wall_z] @ one))
    got = model.vector_to_numpy(model.wall_force(omega))
    np.testing.assert_allclose(got, expected, rtol=0, atol=100 * EPS * abs(expected).max())
    # the interior blocks are the model's
    _, B, K = model.to_scipy()
    assert abs(full.K[mobile_rows][:, mobile_rows] - K).max() <= 4 * EPS * abs(K).max()


@pytest.mark.slow
@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_static_effective_mass_is_the_mobile_mass(friction, small):
    """M_eff(0) = mass_weights . K^{-1} f_w(0) = total mobile mass (PHYSICS.md section 6)."""
    model = LinearModel.from_packing(small, friction=friction, comm=SELF)
    _, _, K = model.to_scipy()
    f0 = model.vector_to_numpy(model.wall_force(0.0)).real
    u = spla.spsolve(K.tocsc(), f0)
    weights = model.vector_to_numpy(model.mass_weights).real
    m_eff = weights @ u * model.mass_unit
    mobile = small.masses[model.grain_ids].sum()
    assert model.total_mass == pytest.approx(mobile, rel=100 * EPS)
    cond = np.linalg.cond(K.toarray())
    assert m_eff == pytest.approx(mobile, rel=10 * cond * EPS)


def test_units_and_mass_matrix(stick_model, small):
    m = stick_model
    assert m.time_unit == pytest.approx(math.sqrt(m.mass_unit / m.stiffness_unit), rel=EPS)
    assert m.frequency_unit * m.time_unit == pytest.approx(1.0, rel=EPS)
    radii = small.radii[m.grain_ids]
    assert m.length_unit == pytest.approx(radii.mean(), rel=4 * EPS)
    M, _, _ = m.to_scipy()
    d = M.diagonal().reshape(-1, 6) * m.mass_unit
    np.testing.assert_allclose(d[:, :3], small.masses[m.grain_ids, None].repeat(3, 1), rtol=4 * EPS)
    inertia = small.grains.inertia(radii) / m.length_unit**2
    np.testing.assert_allclose(d[:, 3:], inertia[:, None].repeat(3, 1), rtol=4 * EPS)
    w = m.vector_to_numpy(m.mass_weights).real.reshape(-1, 6)
    np.testing.assert_array_equal(w[:, 2] * m.mass_unit, d[:, 2])
    assert (w[:, [0, 1, 3, 4, 5]] == 0).all()
    # grain bookkeeping: model grains, rattlers and walls partition the packing
    everything = np.concatenate([m.grain_ids, m.removed_rattlers, np.flatnonzero(small.fixed)])
    np.testing.assert_array_equal(np.sort(everything), np.arange(small.n_grains))
    assert m.dofs_per_grain == 6 and m.n_dof == 6 * m.n_grains
    assert "stick" in repr(m)


def test_keep_rattlers_regularises_them():
    case = rattler_packing()
    model = LinearModel.from_packing(case.packing, friction="stick", rattlers="keep",
                                     regularization=1e-6, comm=SELF)
    np.testing.assert_array_equal(model.rattlers, case.expected["rattlers_stick"])
    assert model.removed_rattlers.size == 0
    assert model.n_grains == case.packing.n_mobile
    M, _, K = model.to_scipy()
    zero = model.layout.index[case.expected["zero"]]
    block = K[zero * 6:(zero + 1) * 6][:, zero * 6:(zero + 1) * 6].toarray()
    np.testing.assert_array_equal(block, 1e-6 * np.eye(6))
    lam = sl.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    assert lam[0] > 0


def test_mechanisms_stay_with_their_mass_unless_removal_is_asked():
    """A frictionless simple-cubic lattice shears freely (a mechanism, 18 grains with 5-6
    contacts each): every grain stays, with its mass, so M~(0) is the whole mobile mass;
    asked to remove mechanisms, nothing is left. With friction the lattice is rigid."""
    case = column_lattice(2, columns=(3, 3), overlap=1e-3, lateral_contacts=True)
    packing = case.packing
    model = LinearModel.from_packing(packing, friction="slip", comm=SELF)
    assert model.n_grains == 18 and model.removed_rattlers.size == 0
    assert model.total_mass == pytest.approx(18 * case.expected["mass"], rel=4 * EPS)
    # the static effective mass M~(0) = 1_z^T M K^-1 (-f_w(0)) with K singular on the
    # mechanism: solve on the range of K (the wall force has no component in its null space)
    M, _, K = model.to_scipy()
    f0 = -model.vector_to_numpy(model.wall_stiffness).real  # f_w(0)
    u = sl.lstsq(K.toarray(), f0)[0]
    weights = model.vector_to_numpy(model.mass_weights).real
    assert weights @ u * model.mass_unit == pytest.approx(model.total_mass, rel=1e-9)
    with pytest.raises(InputError, match="all 18 mobile grains are rattlers or in mechanisms"):
        LinearModel.from_packing(packing, friction="slip", mechanisms="remove", comm=SELF)
    kept = LinearModel.from_packing(packing, friction="slip", mechanisms="remove",
                                    rattlers="keep", comm=SELF)
    assert kept.rattlers.size == 18
    rigid = LinearModel.from_packing(packing, friction="stick", mechanisms="remove", comm=SELF)
    assert rigid.n_grains == 18
    with pytest.raises(InputError, match="mechanisms option 'drop'"):
        LinearModel.from_packing(packing, mechanisms="drop", comm=SELF)


# -- finite differences of the DEM forces --------------------------------------------

def _dem_jacobian_error(packing, model, friction, rng, n_dirs=3):
    """max over random directions of |FD(F, T) + K u| / |K u| (SI, Richardson-extrapolated)."""
    from granslepc.dem import Simulation
    mu = 0.0 if friction == "slip" else math.inf
    bs = model.dofs_per_grain
    n = packing.n_grains
    ids = model.grain_ids
    L0 = model.length_unit
    _, _, K = model.to_scipy()
    h = 0.05 * model.network.overlaps.min()
    worst = 0.0

    def response(u):
        sim = Simulation(packing, mu=mu)
        du = np.zeros((n, 3))
        dth = np.zeros((n, 3))
        du[ids] = u[:, :3]
        if bs == 6:
            dth[ids] = u[:, 3:] / L0
        sim.displace(du, dth)
        out = sim.forces()[ids]
        if bs == 6:
            out = np.concatenate([out, sim.torques()[ids] / L0], axis=1)  # conjugate of L0 theta
        return out.ravel()

    for _ in range(n_dirs):
        u = rng.normal(size=(ids.size, bs))
        u /= np.abs(u).max()

        def fd(step, u=u):
            return (response(step * u) - response(-step * u)) / (2 * step)

        jac = (4 * fd(h) - fd(2 * h)) / 3  # dF/du along u, SI (N/m)
        ku = (K @ u.ravel()) * model.stiffness_unit
        worst = max(worst, np.linalg.norm(jac + ku) / np.linalg.norm(ku))
    return worst


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_k_is_the_jacobian_of_the_dem_forces_on_a_settled_packing(friction, settled):
    """K = -d(F, T)/d(u, theta) of the DEM's force routine, to 1e-6 relative (2-norm),
    on the shipped settled packing (overlaps 6e-11 .. 4e-8 m: the finite differences
    are limited by the rounding of the positions, eps |x| / h ~ 3e-7)."""
    rng = np.random.default_rng(3)
    # rattlers kept (unregularised): the DEM's forces include all contacts
    opts = dict(friction=friction, rattlers="keep", regularization=0.0, comm=SELF)
    for prestress in (True, False):
        model = LinearModel.from_packing(settled, prestress=prestress, **opts)
        assert _dem_jacobian_error(settled, model, friction, rng) <= 1e-6


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_k_is_the_jacobian_of_the_dem_forces_with_prestress(friction):
    """Large overlaps (a synthetic packing, delta up to ~2e-5 m): K with the prestress term
    is the Jacobian to 1e-7; without it K misses -(f/r) P, of relative size ~ delta / R,
    which the same comparison detects (> 1e-4)."""
    packing = synthetic_packing(300, seed=11).packing
    rng = np.random.default_rng(3)
    opts = dict(friction=friction, rattlers="keep", regularization=0.0, comm=SELF)
    model = LinearModel.from_packing(packing, prestress=True, **opts)
    assert _dem_jacobian_error(packing, model, friction, rng) <= 1e-7
    plain = LinearModel.from_packing(packing, prestress=False, **opts)
    assert _dem_jacobian_error(packing, plain, friction, rng, n_dirs=1) > 1e-4


# -- the shipped packings -------------------------------------------------------------

@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_settled_packing_has_no_rattlers(settled, friction):
    """The 14-grain packing (the paper's 14 x 3 frictionless dof): every grain is held.

    Its grains have 3 to 7 contacts; the ones with 3 rest in pockets under
    gravity, and K is positive definite with or without friction.
    """
    model = LinearModel.from_packing(settled, friction=friction, comm=SELF)
    assert model.removed_rattlers.size == 0 and model.n_grains == settled.n_mobile
    M, _, K = model.to_scipy()
    lam = sl.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    assert lam[0] > 1e-9 * lam[-1]


@pytest.mark.slow
@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_shipped_400_grain_packing(friction):
    """data/packing_N400.h5: positive definite after rattler removal, M_eff(0) = mobile mass."""
    packing = Packing.load(DATA / "packing_N400.h5")
    model = LinearModel.from_packing(packing, friction=friction,
                                     damping=Damping("contact", 1e-4), comm=SELF)
    assert model.removed_rattlers.size == 0  # 3 to 9 contacts per grain, K definite (below)
    M, B, K = model.to_scipy()
    assert abs(K - K.T).max() <= 4 * EPS * abs(K).max()
    lam = sl.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    assert lam[0] > 1e-12 * lam[-1]
    f0 = model.vector_to_numpy(model.wall_force(0.0)).real
    u = spla.spsolve(K.tocsc(), f0)
    m_eff = model.vector_to_numpy(model.mass_weights).real @ u * model.mass_unit
    assert m_eff == pytest.approx(model.total_mass, rel=10 * (lam[-1] / lam[0]) * EPS)


# -- export --------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["petsc", "matrix-market"])
def test_export_round_trip(tmp_path, stick_model, fmt):
    stick_model.export(tmp_path, format=fmt)
    M, B, K = stick_model.to_scipy()
    wall_k = stick_model.vector_to_numpy(stick_model.wall_stiffness).real
    if fmt == "matrix-market":
        for name, A in (("M", M), ("B", B), ("K", K)):
            back = scipy.io.mmread(tmp_path / f"{name}.mtx").tocsr()
            assert abs(back - A).max() <= 4 * EPS * abs(A).max()
        back = scipy.io.mmread(tmp_path / "wall_K.mtx").ravel()
        np.testing.assert_allclose(back, wall_k, rtol=4 * EPS, atol=0)
    else:
        for name, A in (("M", M), ("B", B), ("K", K)):
            viewer = PETSc.Viewer().createBinary(str(tmp_path / f"{name}.dat"), "r", comm=SELF)
            back = PETSc.Mat().load(viewer)
            i, j, v = back.getValuesCSR()
            back = sp.csr_matrix((v.real, j, i), shape=back.getSize())
            assert abs(back - A).max() == 0.0
        viewer = PETSc.Viewer().createBinary(str(tmp_path / "wall_K.dat"), "r", comm=SELF)
        np.testing.assert_array_equal(PETSc.Vec().load(viewer).getArray().real, wall_k)
    assert (tmp_path / "units.json").exists()
    with pytest.raises(InputError, match="unknown export format"):
        stick_model.export(tmp_path, format="hdf5")


# -- bad input -----------------------------------------------------------------------

def test_bad_inputs():
    R = 1e-3
    apart = Packing(positions=[[2e-3, 2e-3, 1e-3], [2e-3, 2e-3, 4e-3]], radii=[R, R],
                    fixed=[True, False], box=[4e-3, 4e-3, 6e-3])
    with pytest.raises(InputError, match="no contacts"):
        LinearModel.from_packing(apart, comm=SELF)
    with pytest.raises(InputError, match="all 1 mobile grains are rattlers"):
        LinearModel.from_packing(grain_on_wall().packing, comm=SELF)
    deep = Packing(positions=[[2e-3, 2e-3, 1e-3], [2e-3, 2e-3, 2.5e-3]], radii=[R, R],
                   fixed=[True, False], box=[4e-3, 4e-3, 6e-3])
    with pytest.raises(InputError, match="more than 0.1 of the smaller radius"):
        LinearModel.from_packing(deep, comm=SELF)
    ok = grain_on_wall().packing
    with pytest.raises(InputError, match="unknown friction 'sticky'"):
        LinearModel.from_packing(ok, friction="sticky", comm=SELF)
    with pytest.raises(InputError, match="damping must be a Damping"):
        LinearModel.from_packing(ok, damping="contact", comm=SELF)
    with pytest.raises(InputError, match="unknown rattlers option"):
        LinearModel.from_packing(ok, rattlers="drop", comm=SELF)
    with pytest.raises(InputError, match="finite and >= 0"):
        LinearModel.from_packing(ok, damping=Damping("contact", -1.0), comm=SELF)
    for bad in (-1e-8, math.nan, math.inf, "1e-8"):
        with pytest.raises(InputError, match="regularization must be a finite number >= 0"):
            LinearModel.from_packing(ok, rattlers="keep", regularization=bad, comm=SELF)
    with pytest.raises(InputError, match="kept rattlers only"):
        LinearModel.from_packing(ok, regularization=1e-8, comm=SELF)  # would be ignored


def test_to_grains_and_mpi4py_comm(small):
    from mpi4py import MPI
    model = LinearModel.from_packing(small, friction="stick", comm=MPI.COMM_SELF)
    assert model.comm.getSize() == 1
    x = np.arange(model.n_dof, dtype=float)
    u, theta = model.to_grains(x)
    assert u.shape == theta.shape == (small.n_grains, 3)
    i = 5
    g = model.grain_ids[i]
    np.testing.assert_array_equal(u[g], x[6 * i:6 * i + 3] * model.length_unit)
    np.testing.assert_array_equal(theta[g], x[6 * i + 3:6 * i + 6])
    assert (u[small.fixed] == 0).all() and (u[model.removed_rattlers] == 0).all()
    with pytest.raises(InputError, match="shape"):
        model.to_grains(x[:-1])
