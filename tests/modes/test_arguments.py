"""Every public argument of the mode solvers is validated: InputError naming it."""

import numpy as np
import pytest

from granslepc.errors import InputError
from granslepc.modes import determinant_zeros, solve_modes, solve_state_space, undamped_modes

NAN, INF = float("nan"), float("inf")

SOLVE_MODES = [  # (keyword arguments, words the message must contain)
    ({"nev": 5, "target": NAN}, "target must be a finite number"),
    ({"nev": 5, "target": INF}, "target must be a finite number"),
    ({"nev": 5, "target": "abc"}, "target must be a finite number"),
    ({"nev": 5, "target": None}, "nev needs a target"),
    ({"nev": 0, "target": 1.0}, "nev must be a positive integer"),
    ({"nev": 2.5, "target": 1.0}, "nev must be a positive integer"),
    ({"nev": True, "target": 1.0}, "nev must be a positive integer"),
    ({"nev": "3", "target": 1.0}, "nev must be a positive integer"),
    ({"window": (1, 2, 3)}, "window must be a pair"),
    ({"window": "ab"}, "window must be a pair"),
    ({"window": ("a", 2)}, r"window must be \(a, b\) of finite .*window\[0\] = 'a'"),
    ({"window": (1.0, NAN)}, r"window must be \(a, b\) of finite .*window\[1\] = nan"),
    ({"window": (1.0, 2j)}, r"window must be \(a, b\) of finite .*window\[1\] = 2j"),
    ({"window": (2.0, 1.0)}, "0 < a < b"),
    ({"tol": "x"}, r"tol must be in \(0, 1\)"),
    ({"tol": 0.0}, r"tol must be in \(0, 1\)"),
    ({"tol": NAN}, r"tol must be in \(0, 1\)"),
    ({"tol": True}, r"tol must be in \(0, 1\)"),
    ({"vectors": "yes"}, "vectors must be True or False"),
    ({"on_inaccurate": "ignore"}, "on_inaccurate must be one of"),
    ({"method": 3}, "method must be"),
    ({"method": "arpack"}, "method must be"),
    ({"solver_parameters": {"window_nev": -3}}, "window_nev is not a PETSc option"),
    ({"solver_parameters": {"window_count": "x"}}, "window_count is not a PETSc option"),
    ({"solver_parameters": [("pep_type", "toar")]}, "solver_parameters must be a dict"),
    ({"solver_parameters": {3: "x"}}, "keys must be option names"),
    ({"window": (1.0, 2.0), "window_nev": -3}, "window_nev must be a positive integer"),
    ({"window": (1.0, 2.0), "window_count": "exact"}, "window_count must be one of"),
    ({"options_prefix": ""}, "options_prefix"),
    ({"starts": []}, "starts must be a non-empty"),
    ({"starts": ["a"]}, "starts must be a non-empty"),
    ({"starts": [1.0], "nev": 2}, "give starts alone"),
    ({"comm": "world"}, "comm must be"),
]


@pytest.mark.parametrize("kwargs, words", SOLVE_MODES)
def test_solve_modes_names_the_bad_argument(shipped, kwargs, words):
    p = shipped.problem(14, "slip", "contact", 1e-7)
    with pytest.raises(InputError, match=words):
        solve_modes(p, **kwargs)


def test_problem_argument():
    with pytest.raises(InputError, match="needs a QuadraticEigenproblem"):
        solve_modes(np.eye(3))


def test_siblings_name_the_bad_argument(shipped):
    p = shipped.problem(14, "slip", "contact", 1e-7)
    for call, words in [
        (lambda: solve_state_space(p, nev="x", target=1.0), "nev must be a positive integer"),
        (lambda: solve_state_space(p, nev=4, target=NAN), "target must be a finite number"),
        (lambda: solve_state_space(p, nev=4, target=1.0, tol=2), "tol must be"),
        (lambda: determinant_zeros(p, "abc"), "starts must be"),
        (lambda: determinant_zeros(p, [1.0], max_it=0), "max_it must be a positive integer"),
        (lambda: undamped_modes(p, nev=2, target="abc"), "target must be a frequency"),
        (lambda: undamped_modes(p, nev=2, target=NAN), "target must be a frequency"),
        (lambda: undamped_modes(p, nev=1.5, target=1.0), r"nev must be in \[1, n = 42\]"),
        (lambda: undamped_modes(p, nev=2, target=1.0, tol=0), "tol must be"),
    ]:
        with pytest.raises(InputError, match=words):
            call()
