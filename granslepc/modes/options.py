"""Solver parameters inserted into the PETSc options database, command line first.

A solver object owns a non-empty options prefix (``gs_modes_`` by default)
and a dict of parameters. The parameters are put into the global PETSc
options database only around ``setFromOptions()`` and ``solve()``; an option
that is already set (on the command line, or by the user through
``PETSc.Options()``) is never overridden, so ``-gs_modes_pep_type jd`` on the
command line wins over code. After the context the database is as before.

A parameter that no PETSc/SLEPc object ever reads (a misspelt name, or an
option of another solver type) is an error, not silently ignored: PETSc marks
every option an object queries as used, and ``inserted_options(check=True)``
raises :class:`~granslepc.errors.InputError` naming the parameters that were
inserted but never used in any context of this manager. petsc4py 3.18 has no
binding of ``PetscOptionsUsed``, so it is called through ctypes on the PETSc
library the process has loaded.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import itertools

from .._petsc import PETSc
from ..errors import InputError

__all__ = ["OptionsManager"]

_counter = itertools.count()


@functools.cache
def _options_used():
    """``PetscOptionsUsed`` of the loaded PETSc library (ctypes), or None if not found."""
    PETSc.Sys.getVersion()  # make sure petsc4py (and so libpetsc) is loaded
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({line.split()[-1] for line in fh if "/libpetsc" in line
                            and ".so" in line})
    except OSError:
        return None
    for path in paths:
        try:
            fn = ctypes.CDLL(path).PetscOptionsUsed
        except (OSError, AttributeError):
            continue
        fn.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
        fn.restype = ctypes.c_int
        return fn
    return None


def _is_used(name: str) -> bool | None:
    """Whether an option of the global database has been queried (None: cannot tell)."""
    fn = _options_used()
    if fn is None:
        return None
    flag = ctypes.c_int(0)
    if fn(None, name.encode(), ctypes.byref(flag)) != 0:
        return None
    return bool(flag.value)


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
        self._inserted = set()  # parameters inserted in some context of this manager
        self._used = set()  # ... and those some PETSc object read

    def value(self, key: str, default=None):
        """Value of ``key`` as the solver will see it: command line first, then parameters."""
        opts = PETSc.Options()
        if opts.hasName(self.prefix + key):
            return opts.getString(self.prefix + key, default)
        return self.parameters.get(key, default)

    @contextlib.contextmanager
    def inserted_options(self, *, check=False, defaults=None):
        """Insert the parameters not already set; remove them again afterwards.

        ``defaults`` (names without the prefix) are inserted too where neither
        the database nor the parameters set them: the solver's own choices,
        which the user overrides like any option and which are never reported
        unused (e.g. a MUMPS option when another LU package was chosen).

        With ``check=True``, a body that ends without an exception is followed
        by :meth:`check_used`: the parameters inserted in any context of this
        manager that no PETSc object has read raise InputError.
        """
        opts = PETSc.Options()
        added, own = [], []
        try:
            for key, value in self.parameters.items():
                name = self.prefix + key
                if opts.hasName(name):
                    continue  # the command line (or an earlier user setting) wins
                opts.setValue(name, _format(value))
                added.append(key)
            for key, value in (defaults or {}).items():
                if key not in self.parameters and not opts.hasName(self.prefix + key):
                    opts.setValue(self.prefix + key, _format(value))
                    own.append(key)
            yield
        finally:
            for key in added:
                self._inserted.add(key)
                if _is_used(self.prefix + key) is not False:
                    self._used.add(key)
                opts.delValue(self.prefix + key)
            for key in own:
                opts.delValue(self.prefix + key)
        if check:
            self.check_used()

    def check_used(self):
        """Raise InputError if a parameter was inserted but never read by any PETSc object."""
        unused = sorted(self._inserted - self._used)
        if unused:
            raise InputError(
                "solver parameter(s) " + ", ".join(repr(k) for k in unused) + " were not "
                f"read by any PETSc/SLEPc object (options -{self.prefix}<name>): a misspelt "
                "name, or an option of another solver type")

    def used_options(self) -> dict:
        """Every database option under this prefix plus the parameters (database first)."""
        opts = PETSc.Options()
        out = {f"{self.prefix}{k}": _format(v) for k, v in self.parameters.items()}
        for name, value in opts.getAll().items():
            if name.startswith(self.prefix):
                out[name] = value
        return out
