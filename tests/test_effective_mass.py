"""The effective mass M~(omega): direct solves, the modal expansion, exact cases.

References (PHYSICS.md sections 6-7): M~(0) = mobile mass; Im M~ >= 0 for
omega > 0 (passivity); the high-frequency laws omega^2 M~ -> -K_wz (undamped)
and omega M~ -> i C_wz (dashpots), K_wz, C_wz the z stiffness and damping of
the contacts with the wall, computed here from the contact network; the chain
and grain-on-the-wall closed forms; the undamped sum rule.

Tolerances: a backward-stable LU solve gives M~ to ~ kappa(H) eps; on these
grids kappa(H) <= 1e4, hence 1e-10. The modal sum carries the eigenpairs'
errors, kappa eta with eta <= 1e-12 (solve_modes at tol 1e-10), hence 1e-8.
"""

import numpy as np
import pytest
import scipy.linalg as sla

import granslepc
import granslepc.data
from granslepc import EffectiveMass, InputError, effective_mass
from granslepc.model import Damping, LinearModel
from granslepc.modes import solve_modes
from granslepc.testing import chain_effective_mass, column_lattice, grain_on_wall

DATA = granslepc.data.DIRECTORY


@pytest.fixture(scope="module")
def n14():
    return granslepc.Packing.load(DATA / "packing_N14.h5")


@pytest.fixture(scope="module")
def n400():
    return granslepc.Packing.load(DATA / "packing_N400.h5")


def _omega_max(model):
    M, _, K = model.to_scipy()
    return float(np.sqrt(sla.eigh(K.toarray(), M.toarray(), eigvals_only=True)[-1])
                 * model.frequency_unit)


def _wall_z(model, which):
    """Sum over mobile-wall contacts of k (or c) along z: n_z^2 k_n + (1 - n_z^2) k_t, SI."""
    net = model.network
    from granslepc.network import MOBILE_WALL
    sel = net.kind == MOBILE_WALL
    nz = net.normals[sel, 2]
    p, q = net.pairs[sel].T
    rstar = net.radii[p] * net.radii[q] / (net.radii[p] + net.radii[q])
    a = np.sqrt(rstar * net.overlaps[sel])
    g = net.grains
    kn, kt = 2 * g.effective_young * a, 8 * g.effective_shear * a
    if model.friction == "slip":
        kt = 0 * kt
    if which == "c":
        if model.damping.model == "contact":
            kbar_n, kbar_t = model.mean_contact_stiffness
            kn, kt = np.full_like(kn, kbar_n), np.full_like(kt, kbar_t) * (kt.any())
        kn, kt = model.xi * kn, model.xi * kt
    return float((nz**2 * kn + (1 - nz**2) * kt).sum())


CASES = [(f, d) for f in ("slip", "stick") for d in ("contact", "proportional")]


@pytest.mark.parametrize("friction,damping", CASES)
def test_static_limit_is_the_mobile_mass(n14, friction, damping):
    m = LinearModel.from_packing(n14, friction=friction, damping=Damping(damping, 8e-5))
    em = effective_mass(m, [0.0, 1.0])
    assert abs(em.mass[0] / m.total_mass - 1) < 1e-10
    assert abs(m.total_mass / (14 * n14.grains.mass()) - 1) < 1e-12
    modal = effective_mass(m, 0.0, method="modal", modes=solve_modes(m, method="dense"))
    assert abs(modal.mass[0] / m.total_mass - 1) < 1e-8


@pytest.mark.parametrize("friction,damping", CASES)
@pytest.mark.parametrize("xi", [8e-6, 8e-5, 8e-4])
def test_passive_and_vanishing_above_the_highest_mode(n14, friction, damping, xi):
    m = LinearModel.from_packing(n14, friction=friction, damping=Damping(damping, xi))
    top = _omega_max(m)
    w = np.geomspace(1e-3 * top, 3 * top, 200)
    em = effective_mass(m, w)
    # Im M~ >= 0 up to the solve's roundoff
    assert (em.M2 >= -1e-12 * np.abs(em.mass)).all()
    assert em.M2.max() > 0
    # omega M~ -> i C_wz well above the highest mode and the highest damping rate
    # ~ xi omega_max^2, with relative corrections O(rate / omega)
    rate = top * max(1.0, xi * top)
    far = np.array([1e3, 1e4]) * rate
    hi = effective_mass(m, far)
    c_wz = _wall_z(m, "c")
    limit = 1j * c_wz / far
    assert np.all(np.abs(hi.mass / limit - 1) < 2 * rate / far)
    assert np.all(np.abs(hi.mass) < 1e-2 * m.total_mass)


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_undamped_high_frequency_law_and_sum_rule(n14, friction):
    m = LinearModel.from_packing(n14, friction=friction)
    top = _omega_max(m)
    far = np.array([1e2, 1e3]) * top
    hi = effective_mass(m, far)
    # omega^2 M~ -> -K_wz, relative corrections O((omega_max / omega)^2)
    k_wz = _wall_z(m, "k")
    assert np.all(np.abs(hi.mass * far**2 / -k_wz - 1) < 10 * (top / far) ** 2)
    # sum rule: Gamma_n = phi_n^T M 1_z, sum Gamma_n^2 = mobile mass
    M, _, K = m.to_scipy()
    lam, phi = sla.eigh(K.toarray(), M.toarray())
    ones_z = np.zeros(m.n_dof)
    ones_z[2::m.dofs_per_grain] = 1.0
    gamma = phi.T @ (M @ ones_z)
    assert abs((gamma**2).sum() * m.mass_unit / m.total_mass - 1) < 1e-10
    # the modal residues are omega_n0 Gamma_n^2 / 2 at +omega_n0 (and minus that at -omega_n0)
    modal = effective_mass(m, [1.0], method="modal", modes=solve_modes(m, method="dense"))
    w0 = np.sqrt(lam) * m.frequency_unit
    expected = np.concatenate([w0 * gamma**2 / 2, -w0 * gamma**2 / 2]) * m.mass_unit
    order_exp = np.argsort(np.concatenate([w0, -w0]))
    order = np.argsort(modal.poles.real)
    np.testing.assert_allclose(modal.poles[order].real, np.concatenate([w0, -w0])[order_exp],
                               rtol=1e-9)
    scale = np.abs(expected).max()
    assert np.abs(modal.residues[order] - expected[order_exp]).max() < 1e-8 * scale
    assert abs(sum(modal.residues[modal.poles.real > 0] / modal.poles[modal.poles.real > 0])
               * 2 / m.total_mass - 1) < 1e-8


def _columns(model, packing, xi):
    """(k, c) of every column's vertical springs, from the wall up, as the model sees them.

    The overlaps are computed from rounded positions (relative error ~ eps R / delta
    ~ 1e-9), so the exact chain is evaluated with each contact's own Hertz stiffness;
    contact damping: c = xi mean(k_n) over all contacts, proportional: c = xi k.
    """
    net = model.network
    g = net.grains
    p, q = net.pairs.T
    vertical = np.abs(net.normals[:, 2]) > 0.5
    rstar = net.radii[p] * net.radii[q] / (net.radii[p] + net.radii[q])
    kn = 2 * g.effective_young * np.sqrt(rstar * net.overlaps)
    kbar = model.mean_contact_stiffness[0]
    xy = np.round(packing.positions[:, :2] / packing.radii[0], 6)
    out = []
    for key in np.unique(xy[~packing.fixed], axis=0):
        sel = vertical & (xy[p] == key).all(axis=1)
        z = np.minimum(packing.positions[p[sel], 2], packing.positions[q[sel], 2])
        k = kn[sel][np.argsort(z)]
        c = xi * (np.full_like(k, kbar) if model.damping.model == "contact" else k)
        out.append((k, c))
    return out


def _closed_form_cases():
    one = grain_on_wall()
    chain = column_lattice(5, columns=(1, 1), overlap=1e-6)
    lattice = column_lattice(2, columns=(3, 3), overlap=1e-6, lateral_contacts=True)
    return [("grain on the wall", one, 1), ("vertical chain", chain, 5),
            ("column lattice", lattice, 2)]


@pytest.mark.parametrize("name,case,layers", _closed_form_cases(),
                         ids=["grain", "chain", "lattice"])
@pytest.mark.parametrize("friction,damping", CASES)
def test_closed_forms(name, case, layers, friction, damping):
    """PHYSICS.md 7.1-7.2: every column is the chain of masses and springs on the wall.

    The columns are not held laterally (frictionless), or can roll (one contact): they
    are kept with their zero modes (rattlers="keep", no regularization), which do not
    couple to the cup, and omega = 0 is left out (K is singular). The lateral contacts
    of the lattice have horizontal normals and, with friction,
    tangential springs that are not stretched because every column moves alike; the
    contact damping's mean stiffness is k itself (one overlap everywhere).
    """
    mass = case.expected["mass"]
    w_top = 2 * np.sqrt(case.expected["k"] / mass)
    for xi in (0.0, 0.1 / w_top):
        m = LinearModel.from_packing(case.packing, friction=friction,
                                     damping=Damping(damping, xi), rattlers="keep",
                                     regularization=0.0)
        w = np.linspace(0.0, 1.5 * w_top, 301)[1:]
        if xi == 0:  # off the resonances of the undamped chain
            w = w + 0.37 * (w[1] - w[0])
        exact = sum(chain_effective_mass(layers, k, mass, w, c=c)
                    for k, c in _columns(m, case.packing, xi))
        direct = effective_mass(m, w)
        assert np.abs(direct.mass - exact).max() < 1e-10 * np.abs(exact).max(), name
        if xi > 0:  # (the undamped expansion: test_undamped_high_frequency_law_and_sum_rule)
            modal = effective_mass(m, w, method="modal", modes=solve_modes(m, method="dense"))
            assert np.abs(modal.mass - exact).max() < 1e-8 * np.abs(exact).max(), name


def _modal_vs_direct(packing, friction, damping, xi, w):
    m = LinearModel.from_packing(packing, friction=friction, damping=Damping(damping, xi))
    modes = solve_modes(m, method="dense")
    modal = effective_mass(m, w, method="modal", modes=modes)
    direct = effective_mass(m, w)
    assert modal.poles.size == 2 * m.n_dof and modal.truncation is None
    # c = -i sum (m^T x)(x^T B_mw 1) vanishes with every mode
    assert abs(modal.constant) < 1e-8 * m.total_mass
    return np.abs(modal.mass - direct.mass).max() / np.abs(direct.mass).max()


@pytest.mark.parametrize("friction,damping", CASES)
def test_modal_equals_direct_n14(n14, friction, damping):
    w = np.linspace(0.0, 1e6, 400)
    for xi in (8e-6, 8e-5):
        assert _modal_vs_direct(n14, friction, damping, xi, w) < 1e-8


@pytest.mark.slow
def test_modal_equals_direct_n400_contact_slip(n400):
    """All 2n modes of the shipped N = 400 packing (dense QEP), at the paper's xi = 0.08 ms."""
    w = np.linspace(0.0, 6e4, 60)
    assert _modal_vs_direct(n400, "slip", "contact", 8e-5, w) < 1e-8


def _proportional_modes(model):
    """Every eigenpair of B = xi K exactly, from the undamped modes (PHYSICS.md section 5).

    omega = -i xi w0^2 / 2 +- sqrt(w0^2 - (xi w0^2 / 2)^2) with the undamped vector: both
    roots of every mode (overdamped ones on the imaginary axis), a complete set.
    """
    from granslepc.modes import ModeSet
    M, _, K = model.to_scipy()
    lam, phi = sla.eigh(K.toarray(), M.toarray())
    xi = model.xi_reduced
    root = np.sqrt(lam - (0.5 * xi * lam) ** 2 + 0j)
    w = np.concatenate([-0.5j * xi * lam + root, -0.5j * xi * lam - root])
    X = np.hstack([phi, phi]).astype(complex)
    return ModeSet(w * model.frequency_unit, X, np.zeros(w.size),
                   frequency_unit=model.frequency_unit, is_half=False)


@pytest.mark.slow
@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_modal_equals_direct_n400_proportional(n400, friction):
    """N = 400, B = xi K: the complete set of exact eigenpairs, so no dense QEP is needed.

    (The contact-damping stick case, whose dense QEP takes minutes here, is compared
    over 2000 frequencies in benchmarks/bench_effmass.py.)
    """
    m = LinearModel.from_packing(n400, friction=friction,
                                 damping=Damping("proportional", 8e-5))
    w = np.linspace(0.0, 6e4, 60)
    modal = effective_mass(m, w, method="modal", modes=_proportional_modes(m))
    direct = effective_mass(m, w)
    assert modal.poles.size == 2 * m.n_dof
    assert np.abs(modal.mass - direct.mass).max() < 1e-8 * np.abs(direct.mass).max()


def test_modal_from_a_window_states_its_truncation(n14):
    m = LinearModel.from_packing(n14, friction="stick", damping=Damping("contact", 8e-6))
    w = np.linspace(0.0, 2e5, 101)
    direct = effective_mass(m, w)
    window = solve_modes(m, window=(1e3, 4e5))
    modal = effective_mass(m, w, method="modal", modes=window, check=5)
    assert modal.poles.size < 2 * m.n_dof and modal.truncation is not None
    # the static correction makes omega = 0 exact
    assert abs(modal.mass[0] / m.total_mass - 1) < 1e-10
    # the stated estimate is the error at the check frequencies (the band ends among them)
    err = np.abs(modal.mass - direct.mass)
    assert modal.truncation == pytest.approx(err[[0, 25, 50, 75, 100]].max(), rel=1e-6)
    assert err.max() <= 1.5 * modal.truncation


def test_result_is_read_only_and_round_trips(n14):
    m = LinearModel.from_packing(n14, friction="slip", damping=Damping("contact", 8e-5))
    w = np.linspace(1e3, 1e5, 7)
    for em in (effective_mass(m, w),
               effective_mass(m, w, method="modal", modes=solve_modes(m, method="dense"))):
        d = em.to_arrays()
        for value in d.values():
            assert isinstance(value, (np.ndarray, str, float, complex))
        again = EffectiveMass.from_arrays(d)
        assert again == em
        with pytest.raises(ValueError):
            em.mass[0] = 0
        with pytest.raises(AttributeError):
            em.omega = w
        np.testing.assert_array_equal(em.M1, em.mass.real)
        np.testing.assert_array_equal(em.M2, em.mass.imag)
        assert repr(em).startswith("EffectiveMass(7 frequencies")
    assert set(d) == {"omega", "mass", "method", "xi", "damping_model", "friction", "poles",
                      "residues", "constant"}
    np.testing.assert_allclose(em.evaluate(w), em.mass, rtol=1e-14)
    import matplotlib
    matplotlib.use("Agg")
    ax = em.plot()
    assert ax.get_xlabel().startswith(r"$\omega$")


def test_progress_and_options(n14):
    m = LinearModel.from_packing(n14, friction="slip", damping=Damping("contact", 8e-5))
    calls = []
    em = effective_mass(m, [1e3, 2e3, 3e3], progress=lambda d, t: calls.append((d, t)),
                        solver_parameters={"pc_factor_mat_solver_type": "superlu_dist"})
    assert calls == [(1, 3), (2, 3), (3, 3)]
    assert em.info["options"]["pc_factor_mat_solver_type"] == "superlu_dist"
    ref = effective_mass(m, [1e3, 2e3, 3e3])
    np.testing.assert_allclose(em.mass, ref.mass, rtol=1e-11)


def test_sweep_reuses_factorizations_and_matches_one_lu_per_frequency(n14):
    """The sweep (GMRES on earlier factorizations, any frequency order) = one LU per frequency.

    Both solves stop at a relative residual of ~1e-15 (the LU solve's own), and
    kappa(H) <= 1e4 on this grid, hence 1e-11. The jump to 3e5 rad/s is beyond
    what the factorization at 2e4 carries: that solve falls back to a fresh one.
    """
    m = LinearModel.from_packing(n14, friction="stick", damping=Damping("contact", 8e-5))
    w = np.random.default_rng(3).permutation(np.concatenate([np.linspace(1e4, 2e4, 100),
                                                             [3e5, 0.0]]))
    fast = effective_mass(m, w)
    lu = effective_mass(m, w, solver_parameters={"ksp_type": "preonly", "pc_type": "lu"})
    assert np.abs(fast.mass - lu.mass).max() < 1e-11 * np.abs(lu.mass).max()
    assert lu.info["factorizations"] == w.size
    assert fast.info["factorizations"] < w.size // 10
    assert fast.info["options"]["pc_type"] == "cholesky"
    assert fast.info["max_backward_error"] < 1e-13


def test_bad_input(n14):
    m = LinearModel.from_packing(n14, friction="slip", damping=Damping("contact", 8e-5))
    for omega in (-1.0, [1.0, np.nan], [np.inf], [], "x"):
        with pytest.raises(InputError, match="omega"):
            effective_mass(m, omega)
    with pytest.raises(InputError, match="method"):
        effective_mass(m, 1.0, method="fast")
    with pytest.raises(InputError, match="modes="):
        effective_mass(m, 1.0, method="modal")
    with pytest.raises(InputError, match="LinearModel"):
        effective_mass(object(), 1.0)
    modes = solve_modes(m, method="dense")
    # modes of another model: other xi (same sizes), other friction (other sizes)
    other_xi = m.with_xi(8e-6)
    with pytest.raises(InputError, match="another model"):
        effective_mass(other_xi, 1.0, method="modal", modes=modes)
    stick = LinearModel.from_packing(n14, friction="stick", damping=Damping("contact", 8e-5))
    with pytest.raises(InputError, match="another model"):
        effective_mass(stick, 1.0, method="modal", modes=modes)
    no_vectors = solve_modes(m, method="dense", vectors=False)
    with pytest.raises(InputError, match="eigenvectors"):
        effective_mass(m, 1.0, method="modal", modes=no_vectors)
    # a packing whose grains do not touch the walls (kept, regularised)
    case = column_lattice(2, columns=(2, 2))
    p = case.packing
    pos = np.array(p.positions)
    pos[p.fixed, 2] -= 0.5 * p.radii[0]
    floating = p.replace(positions=pos)
    fm = LinearModel.from_packing(floating, rattlers="keep")
    with pytest.raises(InputError, match="no contact with the walls"):
        effective_mass(fm, 1.0)
    # a floppy grain kept without regularization: H(0) = K is singular
    und = LinearModel.from_packing(grain_on_wall().packing, rattlers="keep", regularization=0.0)
    with pytest.raises(InputError, match="singular"):
        effective_mass(und, 0.0)


@pytest.mark.mpi
def test_frequencies_split_across_ranks_agree(n14, comm):
    m = LinearModel.from_packing(n14, friction="stick", damping=Damping("contact", 8e-6))
    w = np.linspace(0.0, 3e5, 13)
    split = effective_mass(m, w, groups=comm.size)
    one = effective_mass(m, w, groups=1)
    np.testing.assert_allclose(split.mass, one.mass, rtol=1e-12)
    assert split.info["groups"] == comm.size
    modal = effective_mass(m, w, method="modal", modes=solve_modes(m, method="dense"))
    assert np.abs(modal.mass - one.mass).max() < 1e-8 * np.abs(one.mass).max()
    gathered = comm.allgather(split.to_arrays()["mass"])
    for other in gathered:
        np.testing.assert_array_equal(other, split.mass)


def test_module_and_function_share_the_name(n14):
    """granslepc.effective_mass is callable whichever way the module was imported first."""
    import importlib
    module = importlib.import_module("granslepc.effective_mass")
    m = LinearModel.from_packing(n14, friction="slip")
    assert granslepc.effective_mass(m, [0.0]).mass[0] == module.effective_mass(m, [0.0]).mass[0]
