"""The complex-scalar PETSc set-up in granslepc._petsc.

Each import order is run in a fresh interpreter (subprocess): which petsc4py
an interpreter gets is decided by its first import, so it cannot be tested in
the interpreter that runs the suite.
"""

import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np

from granslepc._petsc import COMPLEX_PETSC_DIR

# OpenMPI refuses to start as root without these (the Makefile's MPIEXEC says the same)
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1"}
TIMEOUT = 300  # s: a hung import or MPI start fails the test instead of the suite


def run_python(code, env=None, cwd=None, mpi=0):
    """Run ``code`` in a fresh interpreter (under ``mpiexec -n mpi`` if mpi > 0)."""
    base = {k: v for k, v in os.environ.items() if k not in ("PETSC_DIR", "SLEPC_DIR")}
    base.update(MPI_ENV)
    base.update(env or {})
    cmd = [sys.executable, "-c", textwrap.dedent(code)]
    if mpi:
        cmd = [shutil.which("mpiexec"), "-n", str(mpi), *cmd]
    return subprocess.run(cmd, env=base, cwd=cwd, capture_output=True, text=True,
                          timeout=TIMEOUT)


def test_complex_scalars():
    from granslepc._petsc import PETSc, SLEPc, petsc_info
    assert np.dtype(PETSc.ScalarType).kind == "c"
    info = petsc_info()
    assert info["scalar_type"] == "complex128"
    assert tuple(PETSc.Sys.getVersion()[:2]) >= (3, 18)
    assert SLEPc.Sys.getVersion()[:2] == PETSc.Sys.getVersion()[:2]


# A user's own petsc4py/slepc4py next to granslepc: the same complex build, and
# granslepc accepts the user's PETSc objects.
USER_PETSC = """
    import sys
    import numpy as np
    {imports}
    assert np.dtype(PETSc.ScalarType).kind == "c", PETSc.ScalarType
    assert PETSc.__file__.startswith({petsc_dir!r}), PETSc.__file__
    from slepc4py import SLEPc
    from granslepc._petsc import PETSc as GP, SLEPc as GS
    assert GP is PETSc and GS is SLEPc
    comm = PETSc.COMM_WORLD
    n = 6
    A = PETSc.Mat().createAIJ(size=(n, n), nnz=1, comm=comm)
    r0, r1 = A.getOwnershipRange()
    for i in range(r0, r1):
        A[i, i] = float(i + 1)
    A.assemble()
    I = PETSc.Mat().createAIJ(size=(n, n), nnz=1, comm=comm)
    for i in range(r0, r1):
        I[i, i] = 1.0
    I.assemble()
    from granslepc import QuadraticEigenproblem, solve_modes
    prob = QuadraticEigenproblem.from_matrices(I, None, A, comm=comm)
    ms = solve_modes(prob, method="dense")
    # undamped, M = I, K = diag(1..n): omega = sqrt(1..n), to the refinement's 1e-10
    assert np.allclose(ms.omega.real, np.sqrt(np.arange(1, n + 1)), rtol=1e-10, atol=0)
    sys.stdout.write("ok %d\\n" % comm.getSize())  # one write per rank: no interleaving
    sys.stdout.flush()
"""


def test_user_imports_petsc4py_after_granslepc():
    res = run_python(USER_PETSC.format(
        imports="import granslepc\n    from petsc4py import PETSc",
        petsc_dir=COMPLEX_PETSC_DIR), cwd="/")
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["ok", "1"]


def test_user_initialises_petsc4py_after_granslepc():
    # petsc4py.init with the user's own arguments, before PETSc is imported
    res = run_python(USER_PETSC.format(
        imports="import granslepc\n    import petsc4py\n    petsc4py.init(sys.argv)\n"
                "    from petsc4py import PETSc",
        petsc_dir=COMPLEX_PETSC_DIR), cwd="/")
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["ok", "1"]


def test_user_imports_slepc4py_first_after_granslepc():
    res = run_python("""
        import granslepc
        from slepc4py import SLEPc
        from petsc4py import PETSc
        import numpy as np
        assert np.dtype(PETSc.ScalarType).kind == "c"
        assert SLEPc.Sys.getVersion()[:2] == PETSc.Sys.getVersion()[:2]
        print("ok")
    """, cwd="/")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


def test_user_imports_petsc4py_after_granslepc_under_mpiexec():
    res = run_python(USER_PETSC.format(
        imports="import granslepc\n    from petsc4py import PETSc",
        petsc_dir=COMPLEX_PETSC_DIR), cwd="/", mpi=2)
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.split() == ["ok", "2", "ok", "2"]


def test_import_granslepc_loads_no_petsc_and_works_without_it():
    # No petsc4py/slepc4py on this "machine": both imports blocked. The geometry,
    # the DEM and the contact network still work; PETSc-bound names fail clearly.
    res = run_python("""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("petsc4py", "slepc4py"):
                    raise ModuleNotFoundError(f"No module named {name!r}")
        sys.meta_path.insert(0, Block())
        import granslepc
        heavy = {"petsc4py", "slepc4py", "mpi4py", "h5py", "numba"} & set(sys.modules)
        assert not heavy, heavy
        from granslepc.testing import column_lattice
        from granslepc.network import ContactNetwork
        from granslepc.dem import Simulation
        case = column_lattice(3)
        net = ContactNetwork.from_packing(case.packing)
        assert net.n_contacts > 0
        Simulation(case.packing).forces()
        try:
            granslepc.LinearModel
        except granslepc.PetscBuildError as exc:
            assert "petsc4py cannot be imported" in str(exc), exc
            print("ok")
    """, cwd="/")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok"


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
    env = {"PETSC_DIR": str(tmp_path)}
    # The user's choice is honoured: after import granslepc their petsc4py is the one found...
    res = run_python("""
        import granslepc
        from petsc4py import PETSc
        print(PETSc.__file__)
    """, env=env, cwd="/")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == str(site / "PETSc.py")
    # ...and checked like any other: granslepc refuses a real-scalar build.
    for code in ("import granslepc._petsc as p; p.PETSc", "from granslepc import LinearModel"):
        res = run_python(code, env=env, cwd="/")
        assert res.returncode != 0
        assert "PetscBuildError" in res.stderr
        assert "real-scalar build" in res.stderr
        assert "python3-petsc4py-complex" in res.stderr
