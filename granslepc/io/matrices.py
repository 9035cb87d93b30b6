"""A linear model's matrices as files for other solvers (PETSc binary or Matrix Market).

Rank 0 does the file-system work and its errors are raised on every rank.
"""

from __future__ import annotations

import json
import os

from .._mpi import on_root
from .._petsc import PETSc
from ..assembly import gather_csr
from ..errors import InputError

__all__ = ["export_model"]


def export_model(model, directory, format="petsc"):
    """Write a LinearModel's M, K, B and wall coupling to ``directory`` for other solvers.

    Files: ``M``, ``K``, ``B`` (matrices), ``wall_K`` = K_mw 1_wz and
    ``wall_B`` = B_mw 1_wz (so f_w(omega) = -(wall_K - i omega wall_B), omega
    reduced), ``mass_weights``; extension ``.dat`` (PETSc binary, complex
    scalars, readable by PetscBinaryRead.m / petsc4py) or ``.mtx`` (Matrix
    Market, real, written by rank 0). ``units.json`` holds the conversion
    factors and the conventions. Collective on comm.
    """
    if format not in ("petsc", "matrix-market"):
        raise InputError(f"unknown export format {format!r}: use 'petsc' or 'matrix-market'")
    mpi = model.comm.tompi4py()
    # rank 0 does the file-system work; its errors are raised on every rank (no hang)
    on_root(mpi, lambda: os.makedirs(directory, exist_ok=True))
    wall_b = model.wall_damping.copy()
    wall_b.scale(model.xi_reduced)
    objects = {"M": model.M, "K": model.K, "B": model.B, "wall_K": model.wall_stiffness,
               "wall_B": wall_b, "mass_weights": model.mass_weights}
    if format == "petsc":
        for name, obj in objects.items():
            viewer = PETSc.Viewer().createBinary(os.path.join(directory, name + ".dat"), "w",
                                                 comm=model.comm)
            obj.view(viewer)
            viewer.destroy()
    else:
        import scipy.io
        gathered = {}
        for name, obj in objects.items():
            if isinstance(obj, PETSc.Mat):
                gathered[name] = gather_csr(obj).real.tocsr()
            else:
                gathered[name] = model.vector_to_numpy(obj).real[:, None]

        def write_mtx():
            for name, value in gathered.items():
                scipy.io.mmwrite(os.path.join(directory, name + ".mtx"), value,
                                 field="real", symmetry="general")

        on_root(mpi, write_mtx)

    def write_units():
        meta = {"length_unit_m": model.length_unit, "mass_unit_kg": model.mass_unit,
                "stiffness_unit_N_per_m": model.stiffness_unit, "time_unit_s": model.time_unit,
                "friction": model.friction, "dofs_per_grain": model.dofs_per_grain,
                "damping_model": model.damping.model, "xi_s": model.xi,
                "xi_reduced": model.xi_reduced, "n_dof": model.n_dof,
                "grain_ids": model.grain_ids.tolist(),
                "convention": "H(w) u = (-w^2 M - i w B + K) u = f_w(w) W, f_w = "
                              "-(wall_K - i w wall_B), all reduced; rotations as L0*theta"}
        with open(os.path.join(directory, "units.json"), "w") as fh:
            json.dump(meta, fh, indent=1)

    on_root(mpi, write_units)
