"""Built-in discrete-element method: Hertz-Mindlin spheres, and the paper's packing protocol.

- :class:`Simulation`: the DEM state and its velocity-Verlet time stepping
  (forces, torques, energies, quasi-static increments, moving walls).
- :class:`DemDamping`: the contact dashpots (constant, proportional, contact).
- :func:`generate_packing`: random insertion, frictionless jamming, walls,
  gravity settling (Hu, Makse, Valenza, Johnson, "DEM SIMULATIONS").
- :func:`shake`: the effective mass measured by shaking the cup (sinusoidal
  lock-in or broadband chirp).
"""

from .protocol import ProtocolSettings, generate_packing
from .shaking import shake
from .simulation import Contacts, DemDamping, Simulation

__all__ = ["Simulation", "DemDamping", "Contacts", "generate_packing", "ProtocolSettings",
           "shake"]
