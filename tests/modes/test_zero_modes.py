"""A degenerate spectrum keeps every copy; zero modes (mechanisms) are listed once each.

Run serially and under mpiexec -n 2 (the zero modes come from a distributed solve).

The frictionless simple-cubic lattice of 54 grains (3 x 3 laterally periodic columns of
6 on a wall, uniform overlap 2e-6 R, PHYSICS.md 7.2): its vertical motion is nine
independent copies of the chain of 6 masses, so every chain frequency is 9-fold; its
36 lateral motions (rows of grains sliding past each other) are floppy, zero modes.
"""

import numpy as np
import pytest

from granslepc.model import Damping, LinearModel
from granslepc.modes import accepted_error, solve_modes
from granslepc.testing import column_lattice

EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def lattice():
    case = column_lattice(6, columns=(3, 3), overlap=2e-6, lateral_contacts=True)
    model = LinearModel.from_packing(case.packing, friction="slip", rattlers="keep",
                                     regularization=0.0, damping=Damping("proportional", 1e-12))
    return case, model


@pytest.mark.mpi
def test_every_copy_of_a_multiple_eigenvalue_and_each_zero_mode_once(lattice):
    case, model = lattice
    assert model.n_grains == 54 and model.rattlers.size == 0
    ms = solve_modes(model, method="dense")
    n = model.n_dof
    assert len(ms) == n  # a full solve lists every mode once: 126 vibrating, 36 zero
    assert ms.zero_modes == 36 and np.sum(ms.omega == 0) == 36
    chain = case.expected["omega"]  # the exact chain frequencies, rad/s (74 728.77 first)
    assert chain[0] == pytest.approx(74728.77, abs=0.01)
    w = ms.omega[ms.omega != 0]
    # Reference accuracy: the overlap delta = 2e-9 m comes from centres ~1e-2 m apart
    # (rounding eps |z| each), and omega ~ delta^(1/4); xi = 1e-12 s moves omega by
    # (xi omega / 2)^2 ~ 1e-15 relative, and the pairs carry kappa eta ~ n eps (kappa ~ 1)
    rtol = EPS * case.packing.positions[:, 2].max() / case.expected["overlap"] + 64 * n * EPS
    for f in chain:
        assert np.sum(np.abs(w.real - f) <= rtol * f) == 9, f
    # the 72 lateral modes: each row of 3 grains along x or y (a periodic ring, springs
    # k) slides freely (a zero mode) or vibrates at sqrt(3 k / m), twice per row
    ring = np.sqrt(3 * case.expected["k"] / case.expected["mass"])
    assert np.sum(np.abs(w.real - ring) <= rtol * ring) == 72
    assert len(w) == 9 * len(chain) + 72
    assert ms.backward_error.max() <= accepted_error(1e-10)
    # the zero modes' vectors are null vectors of K: backward error at omega = 0
    X = ms.gather_vectors()[:, ms.omega == 0]
    _, _, K = model.to_scipy()
    np.testing.assert_allclose(np.linalg.norm(X, axis=0), 1.0, rtol=16 * EPS * n)
    assert np.abs(K @ X).max() <= accepted_error(1e-10) * abs(K).max() * np.sqrt(n)


@pytest.mark.mpi
def test_a_window_counts_multiplicity(lattice):
    case, model = lattice
    first = case.expected["omega"][0]
    for method in ("pep", "dense"):
        win = solve_modes(model, window=(0.9 * first, 1.1 * first), method=method)
        assert len(win) == 9 and win.count["count"] == 9 == win.count["found"]
        rtol = EPS * case.packing.positions[:, 2].max() / case.expected["overlap"]
        np.testing.assert_allclose(win.omega.real, first, rtol=rtol + 64 * model.n_dof * EPS)


def test_zero_modes_near_a_target(lattice):
    _, model = lattice
    near = solve_modes(model, nev=40, target=1e3, method="pep")
    assert near.zero_modes == 36 and len(near) == 40
