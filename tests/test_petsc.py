"""The complex-scalar PETSc check in granslepc._petsc."""

import subprocess
import sys
import textwrap

import numpy as np


def test_complex_scalars():
    from granslepc._petsc import PETSc, SLEPc, petsc_info
    assert np.dtype(PETSc.ScalarType).kind == "c"
    info = petsc_info()
    assert info["scalar_type"] == "complex128"
    assert tuple(PETSc.Sys.getVersion()[:2]) >= (3, 18)
    assert SLEPc.Sys.getVersion()[:2] == PETSc.Sys.getVersion()[:2]


def test_real_scalar_build_is_refused(tmp_path):
    # A stand-in real-scalar petsc4py, found through PETSC_DIR like Debian's real build.
    site = tmp_path / "lib" / "python3" / "dist-packages" / "petsc4py"
    site.mkdir(parents=True)
    (site / "__init__.py").write_text(textwrap.dedent("""
        __version__ = "3.18.0"
        def init(args=None):
            pass
    """))
    (site / "PETSc.py").write_text("import numpy\nScalarType = numpy.float64\n")
    code = ("import granslepc._petsc\n")
    env = {"PETSC_DIR": str(tmp_path), "PATH": "/usr/bin:/bin"}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert res.returncode != 0
    assert "PetscBuildError" in res.stderr
    assert "real-scalar build" in res.stderr
    assert "python3-petsc4py-complex" in res.stderr
