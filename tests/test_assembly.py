"""Assembly: contact blocks against PHYSICS.md, CSR rows, PETSc matrices, serial vs parallel."""

import numpy as np
import pytest
import scipy.sparse as sp
from mpi4py import MPI

from granslepc.assembly import (
    _accumulate,
    assemble_rows,
    contact_blocks,
    dof_layout,
    gather_csr,
    grain_ranges,
    petsc_aij,
)
from granslepc.model import Damping, LinearModel
from granslepc.network import ContactNetwork
from granslepc.testing import pair_through_two_images, rattler_packing, synthetic_packing

EPS = np.finfo(float).eps


def _cross(n):
    return np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])


def test_frictional_block_is_the_physics_formula():
    """The 12x12 block equals PHYSICS.md's K_n + K_t + K_geo written out block by block."""
    rng = np.random.default_rng(1)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    lp, lq, kn, kt, f_r = 0.93, 1.21, 1.7, 1.3, 0.05
    got = contact_blocks(n[None], np.array([[lp, lq]]), np.array([kn]), np.array([kt]),
                         "stick", geometric=np.array([f_r]))[0]
    nn, P, N, Z = np.outer(n, n), np.eye(3) - np.outer(n, n), _cross(n), np.zeros((3, 3))
    Kn = kn * np.block([[nn, Z, -nn, Z], [Z, Z, Z, Z], [-nn, Z, nn, Z], [Z, Z, Z, Z]])
    Kt = kt * np.block([[P, -lp * N, -P, -lq * N],
                        [lp * N, lp**2 * P, -lp * N, lp * lq * P],
                        [-P, lp * N, P, lq * N],
                        [lq * N, lp * lq * P, -lq * N, lq**2 * P]])
    Kg = -f_r * np.block([[P, Z, -P, Z], [Z, Z, Z, Z], [-P, Z, P, Z], [Z, Z, Z, Z]])
    np.testing.assert_allclose(got, Kn + Kt + Kg, rtol=0, atol=20 * EPS * (kn + kt))
    slip = contact_blocks(n[None], np.array([[lp, lq]]), np.array([kn]), np.array([kt]),
                          "slip")[0]
    np.testing.assert_allclose(slip, kn * np.block([[nn, -nn], [-nn, nn]]), rtol=0,
                               atol=10 * EPS * kn)


def test_accumulate_sums_repeated_positions():
    target = np.zeros((4, 2, 2))
    blocks = np.arange(5 * 4, dtype=float).reshape(5, 2, 2)
    pos = np.array([3, 1, 3, 0, 3])
    _accumulate(target, pos, blocks)
    expected = np.zeros((4, 2, 2))
    np.add.at(expected, pos, blocks)
    np.testing.assert_array_equal(target, expected)


def test_grain_ranges_are_contiguous_and_cover():
    r = grain_ranges(10, 3)
    np.testing.assert_array_equal(r, [0, 4, 7, 10])
    np.testing.assert_array_equal(grain_ranges(2, 4), [0, 1, 2, 2, 2])


@pytest.mark.parametrize("friction", ["slip", "stick"])
def test_row_ranges_stack_to_the_whole_matrix(friction):
    """Rows assembled by pieces (as the ranks do) equal the whole assembly, wall coupling too."""
    net = ContactNetwork.from_packing(synthetic_packing(300, seed=3).packing)
    net, _ = net.remove_rattlers(friction)
    layout = dof_layout(net, friction)
    whole = assemble_rows(net, layout, prestress=True, damping=(1.0, 0.8))
    cuts = grain_ranges(layout.n_grains, 3)
    parts = [assemble_rows(net, layout, (int(a), int(b)), prestress=True, damping=(1.0, 0.8))
             for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    for name in ("K", "C"):
        stacked = sp.vstack([getattr(p, name) for p in parts]).tocsr()
        assert abs(stacked - getattr(whole, name)).max() == 0.0
    np.testing.assert_array_equal(np.concatenate([p.k_wall for p in parts]), whole.k_wall)
    np.testing.assert_array_equal(np.concatenate([p.c_wall for p in parts]), whole.c_wall)


def test_petsc_aij_round_trip(comm):
    from granslepc._petsc import PETSc
    pcomm = PETSc.COMM_SELF
    A = sp.random(30, 30, density=0.2, random_state=np.random.default_rng(0), format="csr")
    M = petsc_aij(A, 30, 3, pcomm)
    assert M.getBlockSize() == 3
    assert M.getType() in ("seqaij", "mpiaij")
    assert abs(gather_csr(M) - A).max() == 0.0


PARALLEL_CASES = {
    "slip": dict(friction="slip"),
    "stick": dict(friction="stick"),
    "stick-proportional-prestress": dict(friction="stick", prestress=True,
                                         damping=Damping("proportional", 2e-4)),
    "slip-keep": dict(friction="slip", rattlers="keep", regularization=1e-3),
}


@pytest.mark.mpi
@pytest.mark.parametrize("case", sorted(PARALLEL_CASES))
def test_parallel_assembly_equals_serial(comm, case):
    """Matrices on COMM_WORLD (any number of ranks), gathered, equal a COMM_SELF assembly."""
    from granslepc._petsc import PETSc
    opts = {"damping": Damping("contact", 2e-4), **PARALLEL_CASES[case]}
    packing = rattler_packing().packing if case == "slip" else \
        synthetic_packing(400, seed=5).packing
    par = LinearModel.from_packing(packing, comm=PETSc.COMM_WORLD, **opts)
    ser = LinearModel.from_packing(packing, comm=PETSc.COMM_SELF, **opts)
    assert par.comm.getSize() == comm.size
    lo, hi = par.K.getOwnershipRange()
    g0, g1 = par.grain_range
    assert (lo, hi) == (g0 * par.dofs_per_grain, g1 * par.dofs_per_grain)
    for a, b in zip(par.to_scipy(), ser.to_scipy(), strict=True):
        assert a.shape == b.shape
        scale = abs(b).max()
        assert abs(a - b).max() <= 4 * EPS * scale
    fa = par.vector_to_numpy(par.wall_force(3e4))
    fb = ser.vector_to_numpy(ser.wall_force(3e4))
    np.testing.assert_allclose(fa, fb, rtol=0, atol=4 * EPS * abs(fb).max())
    np.testing.assert_array_equal(par.vector_to_numpy(par.mass_weights),
                                  ser.vector_to_numpy(ser.mass_weights))
    np.testing.assert_array_equal(par.removed_rattlers, ser.removed_rattlers)
    assert MPI.COMM_WORLD.allreduce(par.n_dof) == comm.size * ser.n_dof


def test_two_contacts_between_one_pair_are_summed():
    """A pair touching through two periodic images: both contacts land in one block."""
    net = ContactNetwork.from_packing(pair_through_two_images().packing)
    assert net.n_contacts == 2
    layout = dof_layout(net, "slip")
    K = assemble_rows(net, layout, dtype=float).K.toarray()
    expected = np.zeros((6, 6))
    expected[0, 0] = expected[3, 3] = 2.0  # two springs of k_n = 1 stiffness unit each
    expected[0, 3] = expected[3, 0] = -2.0
    np.testing.assert_allclose(K, expected, rtol=0, atol=8 * EPS)


@pytest.mark.mpi
def test_parallel_export_equals_serial_matrices(comm):
    """PETSc binary export from all ranks reads back, on one rank, as the serial matrices."""
    import shutil
    import tempfile

    import scipy.io

    from granslepc._petsc import PETSc
    packing = synthetic_packing(200, seed=9).packing
    damping = Damping("contact", 1e-4)
    par = LinearModel.from_packing(packing, friction="stick", damping=damping,
                                   comm=PETSc.COMM_WORLD)
    # one directory for all ranks (pytest's tmp_path is per process)
    directory = comm.bcast(tempfile.mkdtemp() if comm.rank == 0 else None, root=0)
    par.export(directory, format="petsc")
    par.export(directory, format="matrix-market")
    if comm.rank == 0:
        ser = LinearModel.from_packing(packing, friction="stick", damping=damping,
                                       comm=PETSc.COMM_SELF)
        for name, A in zip(("M", "B", "K"), ser.to_scipy(), strict=True):
            viewer = PETSc.Viewer().createBinary(f"{directory}/{name}.dat", "r",
                                                 comm=PETSc.COMM_SELF)
            back = PETSc.Mat().load(viewer)
            assert abs(gather_csr(back).real - A).max() <= 4 * EPS * abs(A).max()
            mm = scipy.io.mmread(f"{directory}/{name}.mtx").tocsr()
            assert abs(mm - A).max() <= 4 * EPS * abs(A).max()
    comm.Barrier()
    if comm.rank == 0:
        shutil.rmtree(directory)


def test_model_matrices_stay_declared_symmetric():
    """SLEPc's Hermitian EPS on K must not leave it flagged non-symmetric (the flags are
    eternal on the model's matrices, and copies do not inherit them)."""
    from granslepc._petsc import PETSc, SLEPc
    model = LinearModel.from_packing(synthetic_packing(200, seed=4).packing, friction="stick",
                                     damping=Damping("contact", 1e-4), comm=PETSc.COMM_SELF)
    for A in (model.M, model.K, model.C, model.B):
        eps = SLEPc.EPS().create(PETSc.COMM_SELF)
        eps.setOperators(A)
        eps.setProblemType(SLEPc.EPS.ProblemType.HEP)
        eps.setDimensions(nev=1)
        eps.solve()
        eps.destroy()
        assert A.isSymmetric(0.0) and A.isSymmetricKnown() == (True, True)
    copy = model.K.copy()
    copy.scale(1j)
    assert copy.isHermitianKnown() == (False, False)  # i K is not Hermitian


@pytest.mark.mpi
def test_export_error_is_raised_on_every_rank(comm):
    """Rank 0 creates the directory: if it cannot, every rank raises (none waits for it)."""
    import os
    import tempfile

    from granslepc._petsc import PETSc
    model = LinearModel.from_packing(rattler_packing().packing, friction="slip",
                                     comm=PETSc.COMM_WORLD)
    blocker = None
    if comm.rank == 0:
        fd, blocker = tempfile.mkstemp()  # a file where the directory should go
        os.close(fd)
    blocker = comm.bcast(blocker, root=0)
    for fmt in ("petsc", "matrix-market"):
        with pytest.raises(FileExistsError):
            model.export(blocker, format=fmt)
    comm.Barrier()
    if comm.rank == 0:
        os.unlink(blocker)


@pytest.mark.mpi
def test_assembly_error_on_one_rank_is_raised_on_every_rank(comm, monkeypatch):
    """Each rank assembles its own rows: a failure there (say, an index overflow on the
    rank with the densest rows) must reach every rank, not leave them in a collective."""
    import granslepc.model as model_module
    from granslepc._petsc import PETSc
    from granslepc.errors import InputError

    real = model_module.assemble_rows

    def failing_on_last_rank(*args, **kwargs):
        if comm.rank == comm.size - 1:
            raise InputError("rows of the last rank cannot be assembled")
        return real(*args, **kwargs)

    monkeypatch.setattr(model_module, "assemble_rows", failing_on_last_rank)
    with pytest.raises(InputError, match="rows of the last rank"):
        LinearModel.from_packing(rattler_packing().packing, friction="slip",
                                 comm=PETSc.COMM_WORLD)
