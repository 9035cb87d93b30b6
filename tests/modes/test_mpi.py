"""Serial and mpiexec -n 2 give the same eigenvalues (run under both)."""

import numpy as np
import pytest
from mode_cases import match, problem, undamped

from granslepc.modes import solve_modes, solve_state_space


@pytest.mark.mpi
def test_parallel_equals_serial_reference(comm):
    """The PEP (MUMPS, distributed) and the state-space EPS agree with the dense path
    (rank 0, broadcast) to 1e-10 relative: each has kappa eta <= tol = 1e-10... and well
    below it here (kappa <= 1e2, eta <= 1e-12)."""
    p = problem(14, "stick", "contact", 1e-7)
    assert p.comm.size == comm.size
    w0 = undamped(14, "stick")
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
def test_parallel_window(comm):
    w0 = undamped(14, "stick")
    p = problem(14, "stick", "contact", 1e-7)
    fu = p.frequency_unit
    dense = solve_modes(p, method="dense")
    a, b = 0.5 * (dense.omega.real[19] + dense.omega.real[20]), 0.5 * (
        dense.omega.real[44] + dense.omega.real[45])
    win = solve_modes(p, window=(a, b), method="pep", solver_parameters={"window_nev": 10})
    assert len(win) == 25 and win.count["count"] == 25
    np.testing.assert_allclose(win.omega, dense.omega[20:45], rtol=1e-10)
    assert w0[-1] * fu > b
