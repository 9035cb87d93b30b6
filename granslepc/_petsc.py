"""The one place where petsc4py and slepc4py are imported.

Debian installs a real-scalar and a complex-scalar PETSc side by side; its
``petsc4py.pth`` picks one from ``PETSC_DIR`` once, at interpreter start-up
(and, with neither ``PETSC_DIR`` nor the ``/usr/lib/petsc`` alternative set,
none at all). granslepc needs complex scalars (the eigenproblem
omega^2 M + i omega B - K is complex), so :func:`use_complex_build` puts the
complex builds' Python directories first on ``sys.path``. ``import granslepc``
calls it: it only looks at two directories and imports nothing, so the
geometry and DEM parts still load fast, and without PETSc. After it, a user's
own ``from petsc4py import PETSc`` (or slepc4py) finds the same complex build
that granslepc uses. A user never sets PETSC_DIR/SLEPC_DIR; if they do, their
choice is honoured and checked like any other.

petsc4py and slepc4py themselves are imported, initialised and checked on
first use of ``PETSc`` or ``SLEPc`` (a module attribute resolved on demand)::

    from ._petsc import PETSc, SLEPc

A missing petsc4py/slepc4py or a real-scalar build raises
:class:`~granslepc.errors.PetscBuildError` there.
"""

from __future__ import annotations

import functools
import os
import sys

from .errors import PetscBuildError

# PETSc and SLEPc are resolved by the module __getattr__ below, on first use
__all__ = ["PETSc", "SLEPc", "COMPLEX_PETSC_DIR", "COMPLEX_SLEPC_DIR",  # noqa: F822
           "petsc_info", "use_complex_build"]

COMPLEX_PETSC_DIR = "/usr/lib/petscdir/petsc3.18/x86_64-linux-gnu-complex"
COMPLEX_SLEPC_DIR = "/usr/lib/slepcdir/slepc3.18/x86_64-linux-gnu-complex"

_INSTALL_HINT = (
    "granslepc needs petsc4py/slepc4py built with complex scalars. On Debian: "
    "apt-get install python3-petsc4py-complex python3-slepc4py-complex "
    "(or run 'make setup' in the granslepc source tree); with pip: build petsc "
    "with PETSC_CONFIGURE_OPTIONS=--with-scalar-type=complex (see README)."
)


def use_complex_build() -> None:
    """Put the Python directories of the PETSc/SLEPc build to use first on ``sys.path``.

    The build is ``$PETSC_DIR`` (``$SLEPC_DIR``) when set, else Debian's
    complex build (:data:`COMPLEX_PETSC_DIR`, :data:`COMPLEX_SLEPC_DIR`), which
    is then also exported as ``PETSC_DIR``/``SLEPC_DIR`` for child processes.
    A directory that does not exist is skipped (e.g. petsc4py from pip), and
    nothing changes for a package already imported. Imports nothing; idempotent.
    """
    for module, env, default in (("petsc4py", "PETSC_DIR", COMPLEX_PETSC_DIR),
                                 ("slepc4py", "SLEPC_DIR", COMPLEX_SLEPC_DIR)):
        if module in sys.modules:
            continue  # already imported by the caller; checked on first use
        root = os.environ.get(env) or default
        if not os.environ.get(env) and os.path.isdir(default):
            os.environ[env] = default  # for child processes and petsc4py.lib's own lookups
        site = os.path.join(root, "lib", "python3", "dist-packages")
        if os.path.isdir(site):
            if sys.path and sys.path[0] == site:
                continue
            if site in sys.path:
                sys.path.remove(site)
            sys.path.insert(0, site)


@functools.cache
def _import():
    """Import, initialise and check petsc4py and slepc4py (once; errors are not cached)."""
    use_complex_build()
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


def __getattr__(name):
    if name == "PETSc":
        return _import()[0]
    if name == "SLEPc":
        return _import()[1]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def petsc_info() -> dict:
    """Versions and scalar type of the PETSc/SLEPc in use."""
    PETSc, SLEPc = _import()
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

