"""numba's on-disk cache of compiled kernels, made to work wherever granslepc runs.

``@numba.njit(cache=True)`` stores the machine code of a kernel next to its
source (``__pycache__``) or in the user's cache directory (``~/.cache/numba``,
or ``$NUMBA_CACHE_DIR``). When none of them is writable (a system-wide,
read-only install and an unwritable ``$HOME``, as in some batch jobs and
containers) numba refuses to decorate the kernel at all (``RuntimeError:
cannot cache function ...: no locator available``). :func:`ensure_cache` is
called by every module with cached kernels before its decorators run: it finds
out whether numba has a place for that module's cache and, if not, points
numba's cache at a private directory of this user in the temporary directory
(``<tmp>/granslepc-numba-<uid>``, mode 0700, reused by later processes), with
one warning. A directory of that name that is not a private directory of this
user (a symlink, another owner, group or world access: a cache could then be
poisoned) is not used; a fresh ``mkdtemp`` directory is used instead.

The redirection sets ``numba.config.CACHE_DIR`` for this process, so other
cached numba functions of the process use that directory too.
"""

from __future__ import annotations

import os
import stat
import tempfile
import warnings

__all__ = ["ensure_cache", "CacheWarning"]


class CacheWarning(RuntimeWarning):
    """numba's default cache locations are not writable; another directory is used."""


def _can_cache(source_file: str) -> bool:
    """Whether numba finds a writable cache for kernels defined in ``source_file``.

    Decorates a probe function whose code claims ``source_file`` as its file:
    numba looks for a cache location when ``cache=True`` is applied (nothing is
    compiled), exactly as for the module's own kernels.
    """
    import numba

    scope = {}
    exec(compile("def _granslepc_cache_probe():\n    return 0\n", source_file, "exec"), scope)
    try:
        numba.njit(cache=True)(scope["_granslepc_cache_probe"])
    except RuntimeError as exc:
        if "no locator available" in str(exc):
            return False
        raise
    return True


def _private_directory(path: str) -> bool:
    """True if ``path`` is a real directory owned by this user with no group/other access."""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return (stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid()
            and not st.st_mode & (stat.S_IRWXG | stat.S_IRWXO))


def _fallback_directory() -> str:
    """The private cache directory of this user in the temporary directory (made if needed)."""
    path = os.path.join(tempfile.gettempdir(), f"granslepc-numba-{os.getuid()}")
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError:
        return tempfile.mkdtemp(prefix="granslepc-numba-")
    if not _private_directory(path):
        return tempfile.mkdtemp(prefix="granslepc-numba-")
    return path


def ensure_cache(source_file: str) -> None:
    """Make ``@numba.njit(cache=True)`` usable for the kernels of ``source_file``.

    If numba has a writable cache location for that file (``$NUMBA_CACHE_DIR``,
    the ``__pycache__`` next to it, the user's cache directory), nothing
    changes. Otherwise numba's cache directory becomes a private directory in
    the temporary directory, and a :class:`CacheWarning` says so (once: after
    the redirection every later module finds a location).
    """
    if _can_cache(source_file):
        return
    import numba

    path = _fallback_directory()
    numba.config.CACHE_DIR = path
    if not _can_cache(source_file):  # the temporary directory is not usable either
        raise OSError(f"numba cannot cache compiled kernels: neither the directory of "
                      f"{source_file}, the user cache directory, nor {path} is writable; set "
                      "NUMBA_CACHE_DIR to a writable directory")
    warnings.warn(f"numba's cache locations (next to {os.path.dirname(source_file)}, and in "
                  f"$HOME) are not writable; compiled kernels are cached in {path} instead "
                  "(set NUMBA_CACHE_DIR to choose another directory)", CacheWarning,
                  stacklevel=2)
