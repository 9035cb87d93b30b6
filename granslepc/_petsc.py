"""The one place where petsc4py and slepc4py are imported.

Debian installs a real-scalar and a complex-scalar PETSc side by side; its
``petsc4py.pth`` picks one from ``PETSC_DIR`` once, at interpreter start-up.
granslepc needs complex scalars (the eigenproblem omega^2 M + i omega B - K is
complex), so before the first import it puts the complex builds' Python
directories first on ``sys.path``. A user never sets PETSC_DIR/SLEPC_DIR; if
they do, their choice is honoured and checked like any other.

Usage (in modules that need PETSc)::

    from ._petsc import PETSc, SLEPc
"""

from __future__ import annotations

import os
import sys

from .errors import PetscBuildError

__all__ = ["PETSc", "SLEPc", "COMPLEX_PETSC_DIR", "COMPLEX_SLEPC_DIR", "petsc_info"]

COMPLEX_PETSC_DIR = "/usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-complex"
COMPLEX_SLEPC_DIR = "/usr/lib/slepcdir/slepc3.18/x86_64-linux-gnu-complex"

_INSTALL_HINT = (
    "granslepc needs petsc4py/slepc4py built with complex scalars. On Debian: "
    "apt-get install python3-petsc4py-complex python3-slepc4py-complex "
    "(or run 'make setup' in the granslepc source tree); with pip: build petsc "
    "with PETSC_CONFIGURE_OPTIONS=--with-scalar-type=complex (see README)."
)


def _prefer_complex_build():
    if "petsc4py" in sys.modules:
        return  # already imported by the caller; checked below
    for env, default in (("PETSC_DIR", COMPLEX_PETSC_DIR), ("SLEPC_DIR", COMPLEX_SLEPC_DIR)):
        root = os.environ.get(env) or default
        if not os.environ.get(env) and os.path.isdir(default):
            os.environ[env] = default  # for child processes and petsc4py.lib's own lookups
        site = os.path.join(root, "lib", "python3", "dist-packages")
        if os.path.isdir(site):
            if site in sys.path:
                sys.path.remove(site)
            sys.path.insert(0, site)


def _import():
    _prefer_complex_build()
    try:
        import petsc4py
    except ImportError as exc:
        raise PetscBuildError(f"petsc4py cannot be imported ({exc}). {_INSTALL_HINT}") from None
    if "petsc4py.PETSc" not in sys.modules:
        petsc4py.init(sys.argv)
    from petsc4py import PETSc as _PETSc

    if _PETSc.ScalarType().dtype.kind != "c":
        raise PetscBuildError(
            f"petsc4py at {os.path.dirname(petsc4py.__file__)} is a real-scalar build "
            f"(ScalarType {_PETSc.ScalarType.__name__}). {_INSTALL_HINT}")
    try:
        import slepc4py
        if "slepc4py.SLEPc" not in sys.modules:
            slepc4py.init(sys.argv)
        from slepc4py import SLEPc as _SLEPc
    except ImportError as exc:
        raise PetscBuildError(f"slepc4py cannot be imported ({exc}). {_INSTALL_HINT}") from None
    return _PETSc, _SLEPc


PETSc, SLEPc = _import()


def petsc_info() -> dict:
    """Versions and scalar type of the PETSc/SLEPc in use."""
    import petsc4py
    import slepc4py
    return {
        "petsc_version": ".".join(map(str, PETSc.Sys.getVersion())),
        "slepc_version": ".".join(map(str, SLEPc.Sys.getVersion())),
        "petsc4py": petsc4py.__version__,
        "slepc4py": slepc4py.__version__,
        "scalar_type": PETSc.ScalarType.__name__,
        "petsc_dir": os.path.dirname(petsc4py.__file__),
    }
