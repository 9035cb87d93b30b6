"""Solver options: prefix, parameters inserted only around the solve, command line wins;
every PEP type selectable."""

import numpy as np
import pytest

from granslepc._petsc import PETSc
from granslepc.errors import InputError
from granslepc.modes import PEP_TYPES, accepted_error, solve_modes
from granslepc.testing import match


def test_command_line_wins_and_parameters_are_removed(shipped):
    p = shipped.problem(14, "stick", "contact", 1e-7)
    opts = PETSc.Options()
    opts.setValue("gs_modes_pep_type", "qarnoldi")  # as if given on the command line
    try:
        ms = solve_modes(p, nev=5, target=shipped.undamped(14,
                                                           "stick")[20] * 1.001 * p.frequency_unit,
                         method="pep", solver_parameters={"pep_type": "toar", "pep_ncv": 40})
    finally:
        opts.delValue("gs_modes_pep_type")
    assert ms.method == "pep:qarnoldi"
    assert ms.options["gs_modes_pep_ncv"] == "40"
    assert not opts.hasName("gs_modes_pep_ncv")  # inserted only around the solve


@pytest.mark.parametrize("pep_type", PEP_TYPES)
def test_every_pep_type(shipped, pep_type):
    p = shipped.problem(14, "stick", "contact", 1e-7)
    w0 = shipped.undamped(14, "stick")
    fu = p.frequency_unit
    target = 0.5 * (w0[20] + w0[21]) * fu
    if pep_type == "stoar":
        # stoar runs on the real symmetric lambda-form: its shift lambda = -i omega must
        # be real, so its target is on the imaginary omega axis, and its Lanczos needs a
        # hyperbolic problem: every mode overdamped (the lowest at 1.5 xi_c)
        p = shipped.problem(14, "stick", "proportional",
                    1.5 * 2 / w0[0] * shipped.problem(14, "stick").model.time_unit)
        target = -0.3j * fu
    nev = 4 if pep_type == "jd" else 8
    dense = solve_modes(p, method="dense")
    ms = solve_modes(p, nev=nev, target=target, method="pep",
                     solver_parameters={"pep_type": pep_type, "pep_max_it": 2000})
    assert ms.method == f"pep:{pep_type}"
    ref = dense.omega[np.argsort(np.abs(dense.omega - target))[:nev]]
    idx = match(ms.omega, ref)
    # both sides meet kappa eta <= tol = 1e-10
    assert np.max(np.abs(ms.omega[idx] - ref) / np.abs(ref)) <= 2e-10
    assert ms.backward_error.max() <= accepted_error(1e-10)


def test_stoar_needs_an_imaginary_target_and_a_hyperbolic_problem(shipped):
    p = shipped.problem(14, "stick", "contact", 1e-7)
    with pytest.raises(InputError, match="stoar"):
        solve_modes(p, nev=4, target=p.frequency_unit, method="pep",
                    solver_parameters={"pep_type": "stoar"})
    # underdamped modes: refused up front (its pseudo-Lanczos breaks down on them, as on
    # the N = 400 frictional cloud of damped modes), not left to fail in SLEPc
    with pytest.raises(InputError, match="stoar needs a hyperbolic problem"):
        solve_modes(p, nev=4, target=-0.3j * p.frequency_unit, method="pep",
                    solver_parameters={"pep_type": "stoar"})


def test_a_parameter_no_solver_reads_is_an_error(shipped):
    """Guards against a misspelt option being silently ignored (the solve then runs with
    the defaults the user meant to change)."""
    p = shipped.problem(14, "stick", "contact", 1e-7)
    target = shipped.undamped(14, "stick")[20] * 1.001 * p.frequency_unit
    with pytest.raises(InputError, match=r"'pep_tipe'.*not read"):
        solve_modes(p, nev=2, target=target, method="pep",
                    solver_parameters={"pep_tipe": "toar", "pep_ncv": 30})
    # an option of another PEP type is not read by TOAR either
    with pytest.raises(InputError, match=r"'pep_linear_explicitmatrix'"):
        solve_modes(p, nev=2, target=target, method="pep",
                    solver_parameters={"pep_linear_explicitmatrix": True})
    # options read at factorization time (MUMPS, through the ST's KSP) count as read
    ms = solve_modes(p, nev=2, target=target, method="pep",
                     solver_parameters={"st_mat_mumps_icntl_14": 40, "pep_ncv": 30})
    assert len(ms) == 2
    assert not PETSc.Options().hasName("gs_modes_pep_tipe")  # removed after the error


def test_unread_parameters_of_the_state_space_and_undamped_solvers(shipped):
    from granslepc.modes import solve_state_space, undamped_modes

    p = shipped.problem(14, "stick", "contact", 1e-7)
    target = shipped.undamped(14, "stick")[20] * 1.001 * p.frequency_unit
    with pytest.raises(InputError, match=r"'eps_tipe'"):
        solve_state_space(p, nev=2, target=target, solver_parameters={"eps_tipe": "arnoldi"})
    with pytest.raises(InputError, match=r"'eps_nevv'"):
        undamped_modes(p, nev=2, target=target, solver_parameters={"eps_nevv": 3})
    w, _ = undamped_modes(p, nev=2, target=target, solver_parameters={"eps_max_it": 500})
    assert len(w) == 2


def test_a_wrong_setting_is_not_reported_as_a_singular_shift(shipped):
    """Guards against blaming the target for a set-up error of the user's options (an ncv
    that does not fit nev and mpd used to be reported as "the target is an undamped
    frequency")."""
    from granslepc.modes import undamped_modes

    p = shipped.problem(14, "stick", "contact", 1e-7)
    target = shipped.undamped(14, "stick")[20] * 1.001 * p.frequency_unit
    with pytest.raises(InputError, match=r"set-up failed.*ncv.*check the solver parameters") \
            as info:
        undamped_modes(p, nev=2, target=target, solver_parameters={"eps_ncv": 24})
    assert "undamped frequency" not in str(info.value)


def test_the_shift_is_factored_with_partial_pivoting_unless_told_otherwise(shipped):
    """The ST's LU pivots as SuperLU does (CNTL(1) = 1) on small problems; the user's
    setting wins, and the default is no unread-parameter error with another package."""
    from granslepc.modes import PEPSolver
    p = shipped.problem(14, "stick", "contact", 1e-7)
    w0 = shipped.undamped(14, "stick")
    target = 0.5 * (w0[20] + w0[21])
    for parameters, want in ((None, 1.0), ({"st_mat_mumps_cntl_1": 0.01}, 0.01)):
        solver = PEPSolver(p, solver_parameters=parameters)
        try:
            solver.solve(target, 4)
            factor = solver.pep.getST().getKSP().getPC().getFactorMatrix()
            assert factor.getMumpsCntl(1) == want
            assert float(solver.last_options["gs_modes_st_mat_mumps_cntl_1"]) == want
        finally:
            solver.destroy()
    assert not PETSc.Options().hasName("gs_modes_st_mat_mumps_cntl_1")
    ms = solve_modes(p, nev=4, target=target * p.frequency_unit, method="pep",
                     solver_parameters={"st_pc_factor_mat_solver_type": "petsc"})
    assert ms.backward_error.max() <= accepted_error(1e-10)
