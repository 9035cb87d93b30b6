"""The seven figures, redrawn from a catalog written by a tiny run.

The tiny catalog is the shipped N = 14 packing with proportional damping
(B = xi K), where every result is known exactly (PHYSICS.md section 5), so
each record is computed honestly without the continuation and effective-mass
modules: the mode sets by ``solve_modes`` (dense), the trajectories by the
closed form omega_n(xi) from the undamped modes (their backward errors computed
from the matrices), the effective mass by dense solves of H(omega) u = f_w, and
the modal spectrum by the exact partial fractions, checked against those solves.
No DEM shaking is in it (that figure then says so).
"""

import struct
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from granslepc import cli, data, jobs
from granslepc.figures import FIGURES, FigureDataError, draw_all
from granslepc.io.catalog import Catalog, CatalogWriter, unit_name

ROOT = Path(__file__).resolve().parent.parent
N14 = str(data.packing_path("N14"))
SYSTEM = {"packing": N14, "friction": "stick", "damping_model": "proportional",
          "rattlers": "remove"}
MODE_XI = [1e-6, 3e-6, 6e-6, 1e-5]                # s: below and across xi_c = 2/omega_n0
TRACE_XI = list(np.geomspace(1e-7, 1e-4, 60))
SPECTRUM_XI = [1e-6, 3e-6, 1e-5, 3e-5]
OMEGA = list(np.geomspace(5e4, 1e6, 60))
MODAL_XI = 3e-6
EPS = np.finfo(float).eps


def reduced(model):
    M, _, K = model.to_scipy()
    return M.toarray(), K.toarray()


def roots(w0, x):
    """Both roots of w^2 + i x w0^2 w - w0^2 = 0 (B = xi K), without cancellation.

    Returns (first, second): below xi_c the mode with Re w > 0 and its mirror; above,
    the slow (nearer 0) and the fast overdamped branch. The larger root comes from the
    formula, the other from the product of the roots, -w0^2.
    """
    b, c = 1j * x * w0**2, -(w0**2) + 0j * x
    sq = np.sqrt(b * b - 4 * c)
    sq = np.where((np.conj(b) * sq).real >= 0, sq, -sq)
    big = -(b + sq) / 2
    small = c / big
    under = (x * w0 / 2) ** 2 < 1
    first = np.where(under, np.where(big.real > 0, big, small), small)
    second = np.where(under, np.where(big.real > 0, small, big), big)
    return first, second, under


def trajectory_block(model, cols, xi):
    """Closed-form trajectories (PHYSICS.md section 5) of the undamped modes ``cols``."""
    M, K = reduced(model)
    lam, phi = sla.eigh(K, M)
    w0 = np.sqrt(lam[cols])                      # reduced units
    tu, fu = model.time_unit, model.frequency_unit
    x = np.asarray(xi)[:, None] / tu             # reduced xi
    omega, other, under = roots(w0, x)
    partner = np.where(under, np.nan + 0j, other)
    nM, nK = np.linalg.norm(M, 2), np.linalg.norm(K, 2)

    def eta(w):
        out = np.full(w.shape, np.nan)
        for i, j in zip(*np.nonzero(np.isfinite(w)), strict=True):
            v = phi[:, cols[j]]
            P = w[i, j] ** 2 * M + 1j * w[i, j] * x[i, 0] * K - K
            scale = abs(w[i, j]) ** 2 * nM + abs(w[i, j]) * x[i, 0] * nK + nK
            out[i, j] = np.linalg.norm(P @ v) / (scale * np.linalg.norm(v))
        return out

    xi_c = 2 / w0 * tu
    reached = xi_c <= xi[-1]
    return {"xi": np.asarray(xi, float), "omega": omega * fu, "omega_n0": w0 * fu,
            "xi_c": np.where(reached, xi_c, np.nan),
            "omega_c": np.where(reached, -1j * w0 * fu, np.nan + 0j),
            "partner": partner * fu, "backward_error": eta(omega),
            "partner_backward_error": eta(partner), "method": "closed form (proportional)",
            "tol": 1e-10, "damping_model": "proportional"}


def direct_spectrum(model, xi, omega):
    """M~(omega) = mass_weights . u, H(omega) u = f_w(omega) (dense solves, PHYSICS.md 6)."""
    m = model.with_xi(xi)
    M, B, K = (A.toarray() for A in m.to_scipy())
    weights = m.vector_to_numpy(m.mass_weights).real
    mass = []
    for w in omega:
        wr = w * m.time_unit
        f = m.vector_to_numpy(m.wall_force(w))
        u = np.linalg.solve(-wr**2 * M - 1j * wr * B + K, f)
        mass.append(weights @ u * m.mass_unit)
    return {"omega": np.asarray(omega, float), "mass": np.array(mass), "method": "direct",
            "xi": float(xi), "damping_model": "proportional", "friction": "stick"}


def modal_spectrum(model, xi, omega):
    """The exact partial fractions of M~ under B = xi K: poles omega_n, residues r_n.

    M~ = sum_n G_n^2 (1 - i w xi) w0^2 / ((1 - i w xi) w0^2 - w^2), G_n = phi_n^T M 1_z;
    each term is r+/(w+ - w) + r-/(w- - w) with r+- = G^2 (1 - i w+- xi) w0^2 / (w+- - w-+).
    """
    M, K = reduced(model)
    lam, phi = sla.eigh(K, M)
    ones_z = np.zeros(model.n_dof)
    ones_z[2::model.dofs_per_grain] = 1.0
    gamma = phi.T @ M @ ones_z
    keep = lam > 1e-10 * lam.max()
    w0, g2 = np.sqrt(lam[keep]), gamma[keep] ** 2
    x = xi / model.time_unit
    wp, wm, _ = roots(w0, x)
    rp = g2 * (1 - 1j * wp * x) * w0**2 / (wp - wm)
    rm = g2 * (1 - 1j * wm * x) * w0**2 / (wm - wp)
    poles, res = np.concatenate([wp, wm]), np.concatenate([rp, rm])
    wr = np.asarray(omega) * model.time_unit
    mass = (res[None, :] / (poles[None, :] - wr[:, None])).sum(axis=1)
    fu, mu = model.frequency_unit, model.mass_unit
    return {"omega": np.asarray(omega, float), "mass": mass * mu, "method": "modal",
            "xi": float(xi), "damping_model": "proportional", "friction": "stick",
            "poles": poles * fu, "residues": res * mu * fu, "constant": 0j}


def tiny_catalog(path):
    from granslepc.io.formats import read_packing

    packing = read_packing(N14)
    model = jobs.build_model(packing, SYSTEM)
    n = model.n_dof
    blocks = [list(range(k, min(k + 21, n))) for k in range(0, n, 21)]
    units = [(unit_name("N14", "modes", k), {"kind": "modes", "system": "N14", "xi": x})
             for k, x in enumerate(MODE_XI)]
    units += [(unit_name("N14", "trajectories", k), {"kind": "trajectories", "system": "N14",
                                                     "xi": TRACE_XI, "columns": cols})
              for k, cols in enumerate(blocks)]
    spectra = [(f"direct-{x * 1e3:g}ms", x) for x in SPECTRUM_XI]
    units += [(unit_name("N14", "effective_mass", 0, name), {"kind": "effective_mass",
               "system": "N14", "xi": x, "omega": OMEGA}) for name, x in spectra]
    units.append((unit_name("N14", "effective_mass", 0, "modal"),
                  {"kind": "effective_mass", "system": "N14", "xi": MODAL_XI, "omega": OMEGA}))
    record = jobs._model_record(model, SYSTEM, MODE_XI)
    job = {"systems": {"N14": SYSTEM}, "tasks": [], "note": "tiny run for the figure tests"}
    from granslepc.modes import solve_modes

    with CatalogWriter.create(path, job=job, systems={"N14": (packing, record)},
                              units=units) as w:
        for k, x in enumerate(MODE_XI):
            ms = solve_modes(model.with_xi(x), method="dense")
            w.commit(unit_name("N14", "modes", k), jobs.modeset_arrays(ms, False))
        for k, cols in enumerate(blocks):
            w.commit(unit_name("N14", "trajectories", k), trajectory_block(model, cols,
                                                                           TRACE_XI))
        for name, x in spectra:
            w.commit(unit_name("N14", "effective_mass", 0, name),
                     direct_spectrum(model, x, OMEGA))
        w.commit(unit_name("N14", "effective_mass", 0, "modal"),
                 modal_spectrum(model, MODAL_XI, OMEGA))
    return Catalog.open(path)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return tiny_catalog(tmp_path_factory.mktemp("fig") / "tiny.h5")


def test_the_tiny_catalog_is_consistent(tiny):
    """The records agree with each other where physics says they must."""
    t = tiny.trajectory_arrays("N14")
    assert t["omega"].shape == (len(TRACE_XI), 84)
    # the closed form satisfies the eigenproblem: backward errors at rounding level
    assert np.nanmax(t["backward_error"]) < 1e3 * EPS
    # mode sets solved densely lie on the closed-form trajectories (xi on the grid or not)
    model = jobs.build_model(tiny.packing("N14"), SYSTEM)
    for x, d in tiny.mode_arrays("N14"):
        exact = trajectory_block(model, list(range(84)), [x])
        ref = np.concatenate([exact["omega"][0], exact["partner"][0]])
        ref = ref[np.isfinite(ref)]
        ref = np.where(ref.real < 0, -np.conj(ref), ref)
        dist = np.abs(d["omega"][:, None] - ref[None, :]).min(axis=1)
        # each dense eigenvalue within its error bound kappa * eta (first order), and a
        # margin of 1e3 for the second-order term near the exceptional points
        bound = 1e3 * np.maximum(d["condition"] * d["backward_error"], EPS) * np.abs(
            d["omega"])
        assert np.all(dist <= bound), (x, (dist / np.abs(d["omega"])).max())
    # the modal partial fractions equal the direct solves; M~(0) is the mobile mass
    modal = tiny.spectrum_arrays("N14", "modal")
    direct = direct_spectrum(model, MODAL_XI, OMEGA)
    np.testing.assert_allclose(modal["mass"], direct["mass"], rtol=1e-9)
    m0 = modal_spectrum(model, MODAL_XI, [1e-9])["mass"][0]
    assert abs(m0 - model.total_mass) <= 1e-9 * model.total_mass
    for name in tiny.spectra("N14"):  # passivity: M2 >= 0
        assert np.all(tiny.spectrum_arrays("N14", name)["mass"].imag >= -1e-12 *
                      model.total_mass)


def png_size(path):
    head = Path(path).read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", head[16:24])


def test_every_figure_redraws_from_the_tiny_catalog(tiny, tmp_path):
    written = draw_all(tiny, tmp_path / "figs")
    names = sorted(p.name for p in written)
    assert names == sorted(f"fig{k}_{n}.{ext}" for k, (n, _) in FIGURES.items()
                           for ext in ("png", "pdf"))
    for p in written:
        if p.suffix == ".png":
            w, h = png_size(p)
            assert w >= 600 and h >= 450, (p, w, h)
        else:
            assert p.read_bytes()[:5] == b"%PDF-"
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == names  # no temporaries


def test_missing_data_is_reported_not_drawn(tmp_path):
    cat = jobs.run(tmp_path / "m.h5", {"systems": {"N14": SYSTEM}, "tasks": [
        {"kind": "modes", "system": "N14", "xi": [1e-6], "solve": {"method": "dense"}}]})
    with pytest.raises(FigureDataError, match="trajectories"):
        draw_all(cat, tmp_path / "a", only=[3])
    written = draw_all(cat, tmp_path / "b", formats=("png",))
    assert [p.name for p in written] == ["fig1_packing.png"]


def test_figures_subcommand(tiny, tmp_path, capsys):
    assert cli.main(["figures", str(tiny.path), "--out", str(tmp_path / "f"), "--only", "1",
                     "7", "--format", "png"]) == 0
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["fig1_packing.png",
                                                                  "fig7_critical_damping.png"]
    capsys.readouterr()
    for args, words in [([str(tiny.path), "--out", str(tmp_path / "g"), "--only", "9"],
                         "no figure 9"),
                        ([str(tmp_path / "none.h5"), "--out", str(tmp_path / "g")],
                         "does not exist"),
                        ([str(tiny.path), "--out", str(tmp_path / "x" / "y")], "does not exist")]:
        assert cli.main(["figures", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "g").exists()
