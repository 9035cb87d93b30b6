"""Material properties of the grains and the Hertz-Mindlin constants derived from them.

Everything here is SI. The paper's notation (Hu, Makse, Valenza, Johnson,
"Frequency-dependent attenuation and elasticity in unconsolidated earth
materials: effect of damping", eqs. 2-5) uses x, half the overlap, and the
constants k_n = 4G/(1-nu), k_t = 8G/(2-nu). The textbook form uses the full
overlap delta = 2x with an effective modulus and radius; both are provided and
agree (see ``docs`` in the README and PHYSICS.md section 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = ["Grains"]


@dataclass(frozen=True)
class Grains:
    """Material of the grains (all grains of a packing share one material).

    Parameters
    ----------
    radius : float
        Default grain radius R in m, used when a packing is generated without
        explicit radii. Per-grain radii live in :class:`Packing.radii`.
    density : float
        Mass density rho in kg/m^3.
    shear_modulus : float
        Shear modulus G of the grain material in Pa.
    poisson_ratio : float
        Poisson ratio nu, in (-1, 0.5).

    Notes
    -----
    Defaults are the paper's: R = 1 mm, rho = 1000 kg/m^3, G = 161 GPa,
    nu = 0.2, so m = 4/3 pi R^3 rho = 4.18879e-6 kg and I = 2/5 m R^2.
    """

    radius: float = 1.0e-3
    density: float = 1000.0
    shear_modulus: float = 161.0e9
    poisson_ratio: float = 0.2

    def __post_init__(self):
        for name in ("radius", "density", "shear_modulus"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value > 0):
                raise InputError(f"Grains.{name} must be a finite positive number, got {value!r}")
        nu = self.poisson_ratio
        if not (_is_real(nu) and -1.0 < nu < 0.5):
            raise InputError(f"Grains.poisson_ratio must lie in (-1, 0.5), got {nu!r}")

    # -- paper constants -------------------------------------------------
    @property
    def kn(self) -> float:
        """Paper's normal constant k_n = 4G/(1-nu) in Pa (eq. 2)."""
        return 4.0 * self.shear_modulus / (1.0 - self.poisson_ratio)

    @property
    def kt(self) -> float:
        """Paper's tangential constant k_t = 8G/(2-nu) in Pa (eq. 3)."""
        return 8.0 * self.shear_modulus / (2.0 - self.poisson_ratio)

    # -- textbook constants for a pair of identical materials ------------
    @property
    def effective_young(self) -> float:
        """E* with 1/E* = 2(1-nu^2)/E = (1-nu)/G for two grains of this material, in Pa."""
        return self.shear_modulus / (1.0 - self.poisson_ratio)

    @property
    def effective_shear(self) -> float:
        """G* with 1/G* = 2(2-nu)/G for two grains of this material, in Pa."""
        return self.shear_modulus / (2.0 * (2.0 - self.poisson_ratio))

    # -- per-grain quantities --------------------------------------------
    def mass(self, radii=None):
        """Mass 4/3 pi R^3 rho in kg, of ``radii`` (array, m) or of the default radius."""
        r = self.radius if radii is None else np.asarray(radii, dtype=float)
        return 4.0 / 3.0 * np.pi * r**3 * self.density

    def inertia(self, radii=None):
        """Moment of inertia 2/5 m R^2 of a solid sphere in kg m^2."""
        r = self.radius if radii is None else np.asarray(radii, dtype=float)
        return 0.4 * self.mass(r) * r**2

    def to_dict(self) -> dict:
        """Plain dict of the fields (for HDF5 attributes and catalogs)."""
        return {"radius": float(self.radius), "density": float(self.density),
                "shear_modulus": float(self.shear_modulus),
                "poisson_ratio": float(self.poisson_ratio)}


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
