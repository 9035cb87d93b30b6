"""Shared problems for the mode tests: the shipped packings (granslepc.data), cached per session."""

import functools

import numpy as np

import granslepc
from granslepc.model import Damping, LinearModel
from granslepc.problem import QuadraticEigenproblem

DATA = granslepc.data.DIRECTORY
EPS = np.finfo(float).eps


@functools.cache
def packing(n):
    path = DATA / f"packing_N{n}.h5"
    if not path.exists():
        raise FileNotFoundError(f"{path} is not shipped")
    return granslepc.Packing.load(str(path))


@functools.cache
def model(n, friction):
    """The linear model of a shipped packing (no grain of either is a rattler)."""
    m = LinearModel.from_packing(packing(n), friction=friction, damping=Damping("contact", 0.0))
    assert m.n_grains == n, f"rattlers removed from the shipped N = {n} packing"
    return m


def problem(n, friction, damping="contact", xi=0.0):
    """QuadraticEigenproblem of a shipped packing with damping (xi in s)."""
    m = model(n, friction).with_damping(Damping(damping, xi))
    return QuadraticEigenproblem.from_model(m)


@functools.cache
def undamped(n, friction):
    """omega_n0 (problem units), ascending, from a dense eigh of (K, M)."""
    return problem(n, friction).undamped_frequencies()


def match(found, exact):
    """Index of the nearest found eigenvalue for each exact one; asserts one-to-one."""
    found, exact = np.asarray(found), np.asarray(exact)
    assert len(found) == len(exact), (len(found), len(exact))
    d = np.abs(exact[:, None] - found[None, :])
    idx = np.argmin(d, axis=1)
    assert len(np.unique(idx)) == len(idx), "two exact roots matched the same computed one"
    return idx


def exact_proportional(w0, xi):
    """PHYSICS.md 5: both roots of omega^2 + i xi w0^2 omega - w0^2 = 0 per w0 (problem units)."""
    w0 = np.asarray(w0, float)
    disc = 1 - (xi * w0 / 2) ** 2
    under = disc >= 0
    plus = np.where(under, -1j * xi * w0**2 / 2 + w0 * np.sqrt(np.abs(disc)),
                    -1j * (xi * w0**2 / 2 - w0 * np.sqrt(np.abs(disc))))
    minus = np.where(under, -1j * xi * w0**2 / 2 - w0 * np.sqrt(np.abs(disc)),
                     -1j * (xi * w0**2 / 2 + w0 * np.sqrt(np.abs(disc))))
    return plus, minus


def reference_error(w0):
    """Relative error of omega_n0 from eigh: absolute error of w0^2 ~ n eps ||K||/m gives
    |d w0| / w0 <= n eps (w0_max / w0)^2 / 2 (with a factor 4 of margin)."""
    w0 = np.asarray(w0, float)
    return 2 * len(w0) * EPS * (w0.max() / w0) ** 2
