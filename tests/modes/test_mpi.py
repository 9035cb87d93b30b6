"""Serial and mpiexec -n 2 give the same eigenvalues (run under both)."""

import numpy as np
import pytest

from granslepc.errors import InputError
from granslepc.modes import damped_estimate, solve_modes, solve_state_space, undamped_modes
from granslepc.testing import match


@pytest.mark.mpi
def test_parallel_equals_serial_reference(shipped, comm):
    """The PEP (MUMPS, distributed) and the state-space EPS agree with the dense path
    (rank 0, broadcast) to 1e-10 relative: each has kappa eta <= tol = 1e-10... and well
    below it here (kappa <= 1e2, eta <= 1e-12)."""
    p = shipped.problem(14, "stick", "contact", 1e-7)
    assert p.comm.size == comm.size
    w0 = shipped.undamped(14, "stick")
    target = 0.5 * (w0[30] + w0[31]) * p.frequency_unit
    dense = solve_modes(p, method="dense")
    pep = solve_modes(p, nev=20, target=target, method="pep")
    ref = dense.omega[np.argsort(np.abs(dense.omega - target))[:20]]
    idx = match(pep.omega, ref)
    assert np.max(np.abs(pep.omega[idx] - ref) / np.abs(ref)) <= 1e-10
    ss = solve_state_space(p, nev=12, target=target)
    full = dense.full().omega
    near = full[np.argsort(np.abs(full - target))[:12]]
    idx = match(ss.omega, near)
    assert np.max(np.abs(ss.omega[idx] - near) / np.abs(near)) <= 1e-10
    # every rank holds the same eigenvalues
    allw = comm.allgather(pep.omega)
    for w in allw:
        np.testing.assert_array_equal(w, pep.omega)
    # vectors are distributed: the local rows assemble to unit vectors
    X = pep.gather_vectors()
    assert X.shape == (p.n, 20)
    np.testing.assert_allclose(np.linalg.norm(X, axis=0), 1.0, rtol=1e-12)


@pytest.mark.mpi
def test_parallel_window(shipped, comm):
    w0 = shipped.undamped(14, "stick")
    p = shipped.problem(14, "stick", "contact", 1e-7)
    fu = p.frequency_unit
    dense = solve_modes(p, method="dense")
    a, b = 0.5 * (dense.omega.real[19] + dense.omega.real[20]), 0.5 * (
        dense.omega.real[44] + dense.omega.real[45])
    win = solve_modes(p, window=(a, b), method="pep", window_nev=10)
    assert len(win) == 25 and win.count["count"] == 25
    np.testing.assert_allclose(win.omega, dense.omega[20:45], rtol=1e-10)
    assert w0[-1] * fu > b


@pytest.mark.mpi
def test_parallel_undamped_modes_and_overdamped_window(shipped, comm):
    p = shipped.problem(14, "stick")
    fu = p.frequency_unit
    w0 = shipped.undamped(14, "stick")
    # the target just off the undamped frequency w0[40]: exactly on it, K - target^2 M is
    # singular to roundoff and whether the factorization meets a zero pivot depends on
    # the machine's rounding (then the solver refuses the target, as it must)
    target = w0[40] * (1 + 1e-7)
    omega0, X = undamped_modes(p, nev=6, target=target * fu)
    ref = np.sort(w0[np.argsort(np.abs(w0 - target), kind="stable")[:6]])
    np.testing.assert_allclose(omega0 / fu, ref, rtol=1e-10)
    est = damped_estimate(p, X)  # undamped problem: the estimate is omega_0 itself
    np.testing.assert_allclose(est, omega0, rtol=1e-10)
    for w in comm.allgather(omega0):
        np.testing.assert_array_equal(w, omega0)
    # every mode overdamped: every rank raises the same certified error
    over = shipped.problem(14, "stick", "proportional", 1.5 * 2 / w0[0] * p.model.time_unit)
    with pytest.raises(InputError, match="every mode is overdamped"):
        solve_modes(over, window=(0.1 * w0[0] * fu, 0.2 * w0[0] * fu), method="pep")


@pytest.mark.mpi
def test_arguments_that_differ_between_ranks_raise_on_every_rank(shipped, comm):
    """A mismatch (nev on one rank, method on another) is an InputError on every rank,
    never a hang; on one rank nothing can differ and the same calls run."""
    import scipy.sparse as sp

    from granslepc.model import LinearModel
    from granslepc.problem import QuadraticEigenproblem

    p = shipped.problem(14, "stick", "contact", 1e-7)
    target = shipped.undamped(14, "stick")[30] * 1.001 * p.frequency_unit
    calls = [
        ("nev = 3 on rank 0 but 4",
         lambda: solve_modes(p, nev=3 + comm.rank, target=target, method="pep")),
        ("method = 'pep' on rank 0 but 'dense'",
         lambda: solve_modes(p, nev=3, target=target, method=("pep", "dense")[comm.rank % 2])),
        ("friction = 'slip' on rank 0 but 'stick'",
         lambda: LinearModel.from_packing(shipped.packing(14), friction=("slip",
                                                                         "stick")[comm.rank % 2])),
        ("frequency_unit = 1.0 on rank 0 but 2.0",
         lambda: QuadraticEigenproblem.from_matrices(sp.eye(6), None, sp.eye(6),
                                                     frequency_unit=1.0 + comm.rank)),
        ("K = ", lambda: QuadraticEigenproblem.from_matrices(
            sp.eye(6), None, (1.0 + comm.rank) * sp.eye(6))),
    ]
    for words, call in calls:
        if comm.size == 1:
            call()
        else:
            with pytest.raises(InputError, match=words):
                call()


@pytest.mark.mpi
def test_an_error_on_one_rank_reaches_every_rank(comm, shipped, monkeypatch):
    """Rank 0's dense work failing, or one rank's share of the assembly failing, raises the
    same error on every rank: none is left waiting in a collective call."""
    from granslepc import model as model_mod
    from granslepc.model import LinearModel
    from granslepc.modes import dense as dense_mod

    p = shipped.problem(14, "stick", "contact", 1e-7)

    def broken(*args, **kwargs):
        raise MemoryError("rank 0 ran out of memory")

    monkeypatch.setattr(dense_mod, "_dense_rank0", broken)
    with pytest.raises(MemoryError, match="rank 0 ran out"):
        solve_modes(p, method="dense")
    monkeypatch.undo()

    real = model_mod.assemble_rows

    def fails_on_last_rank(*args, **kwargs):
        if comm.rank == comm.size - 1:
            raise ValueError(f"assembly failed on rank {comm.rank}")
        return real(*args, **kwargs)

    monkeypatch.setattr(model_mod, "assemble_rows", fails_on_last_rank)
    with pytest.raises(ValueError, match=f"assembly failed on rank {comm.size - 1}"):
        LinearModel.from_packing(shipped.packing(14), friction="slip")
