"""Solver parameters inserted into the PETSc options database, command line first.

A solver object owns a non-empty options prefix (``gs_modes_`` by default)
and a dict of parameters. The parameters are put into the global PETSc
options database only around ``setFromOptions()`` and ``solve()``; an option
that is already set (on the command line, or by the user through
``PETSc.Options()``) is never overridden, so ``-gs_modes_pep_type jd`` on the
command line wins over code. After the context the database is as before.
"""

from __future__ import annotations

import contextlib
import itertools

from .._petsc import PETSc
from ..errors import InputError

__all__ = ["OptionsManager"]

_counter = itertools.count()


def _format(value) -> str | None:
    """PETSc's string form of a parameter value (None for a flag)."""
    if value is None:
        return None
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, complex):
        return f"{value.real!r}{value.imag:+.17g}i"
    return str(value)


class OptionsManager:
    """Own a prefix and a dict of solver parameters.

    Parameters
    ----------
    parameters : dict or None
        Option names without the prefix (``{"pep_type": "toar"}``) mapped to
        values; ``None`` or ``True`` for a flag.
    prefix : str
        Non-empty options prefix ending with ``_``.
    """

    def __init__(self, parameters: dict | None, prefix: str):
        if not prefix or not isinstance(prefix, str):
            raise InputError("options_prefix must be a non-empty string such as 'gs_modes_'")
        if not prefix.endswith("_"):
            prefix = prefix + "_"
        self.prefix = prefix
        self.parameters = {}
        for key, value in dict(parameters or {}).items():
            key = str(key).lstrip("-")
            if key.startswith(prefix):
                key = key[len(prefix):]
            self.parameters[key] = value

    def value(self, key: str, default=None):
        """Value of ``key`` as the solver will see it: command line first, then parameters."""
        opts = PETSc.Options()
        if opts.hasName(self.prefix + key):
            return opts.getString(self.prefix + key, default)
        return self.parameters.get(key, default)

    @contextlib.contextmanager
    def inserted_options(self):
        """Insert the parameters not already set; remove them again afterwards."""
        opts = PETSc.Options()
        added = []
        try:
            for key, value in self.parameters.items():
                name = self.prefix + key
                if opts.hasName(name):
                    continue  # the command line (or an earlier user setting) wins
                opts.setValue(name, _format(value))
                added.append(name)
            yield
        finally:
            for name in added:
                opts.delValue(name)

    def used_options(self) -> dict:
        """Every database option under this prefix plus the parameters (database first)."""
        opts = PETSc.Options()
        out = {f"{self.prefix}{k}": _format(v) for k, v in self.parameters.items()}
        for name, value in opts.getAll().items():
            if name.startswith(self.prefix):
                out[name] = value
        return out
