"""The README's Python example runs as written, from any directory, and its results are checked."""

import pathlib
import re

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_readme_example_runs(monkeypatch, tmp_path):
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)  # not the repository: the example must not rely on the cwd
    scope = {}
    exec(compile(blocks[0], "README.md", "exec"), scope)  # noqa: S102
    every, window, near = scope["every"], scope["window"], scope["near"]
    assert len(every) == scope["model"].n_dof
    a, b = 2e4, 2.5e4
    ref = every.omega[(every.omega.real >= a) & (every.omega.real <= b)]
    np.testing.assert_allclose(window.omega, ref, rtol=1e-10)
    assert window.count["count"] == len(ref) > 0
    assert len(near) == 50 and near.backward_error.max() <= 1e-12
    assert list(tmp_path.iterdir()) == []  # and it writes nothing
