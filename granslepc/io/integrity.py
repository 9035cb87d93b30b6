r"""Integrity of granslepc's HDF5 files: a checksum HDF5 never parses, and atomic writes.

A *sealed* file carries its own SHA-256 in the HDF5 user block, the first
:data:`USERBLOCK` bytes of the file, which HDF5 reserves for the application
and skips (the superblock then sits at byte 512, where every HDF5 reader
looks for it)::

    bytes [0, 512)     the integrity block, ASCII, then zero bytes up to 512:
                           granslepc-integrity 1\n
                           sha256 <64 lowercase hex digits>\n
                           size <decimal number of bytes after the block>\n
    bytes [512, end)   the HDF5 file proper; sha256 is that of these bytes

Check one by hand: ``tail -c +513 FILE | sha256sum`` prints the digest of the
second line, and ``stat -c %s FILE`` is 512 + size.

:func:`verify` reads the block and hashes the file before any HDF5 code sees
it. Any change to any byte is detected: the block must be exactly its
canonical rendering (zero padding included), the size must match, the digest
must match. So random bytes written anywhere, or a truncation, give the
caller's error class with the reason in words, never an HDF5 traceback, a
crash inside the HDF5 library, or a silently changed value. A file that
begins with the plain HDF5 signature (written before sealing existed) is
*unsealed*: :func:`verify` returns ``False`` and the caller decides whether
to accept it.

Writers never touch the target until the new content is complete:
:func:`atomic_path` writes to a temporary name in the target's directory,
fsyncs and renames it onto the target; :func:`sealed_writer` creates a fresh
sealed HDF5 file that way, :func:`sealed_update` changes a copy of an existing
sealed file and renames it back, so the target is always either the old or
the new complete file. Both build the HDF5 image in memory and write it with
plain file writes: an I/O error (disk full, file-size limit) is an ``OSError``
of that write, never an error inside the HDF5 library.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import re
import secrets
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

__all__ = ["USERBLOCK", "MAGIC", "HDF5_SIGNATURE", "atomic_path", "seal", "verify",
           "sealed_writer", "sealed_update", "open_verified", "stale_temporaries"]

#: Size of the HDF5 user block holding the integrity block, bytes.
USERBLOCK = 512
#: First line of the integrity block.
MAGIC = b"granslepc-integrity 1\n"
#: The eight bytes an HDF5 superblock starts with.
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_CHUNK = 1 << 20
_BLOCK_RE = re.compile(rb"granslepc-integrity 1\nsha256 ([0-9a-f]{64})\nsize ([0-9]{1,20})\n")


def _block(digest: str, size: int) -> bytes:
    text = MAGIC + f"sha256 {digest}\nsize {size}\n".encode("ascii")
    return text + b"\0" * (USERBLOCK - len(text))


def _digest(f, start: int) -> tuple[str, int]:
    """SHA-256 hex digest and length of the bytes of the open binary file ``f`` from ``start``."""
    h = hashlib.sha256()
    f.seek(start)
    n = 0
    while chunk := f.read(_CHUNK):
        h.update(chunk)
        n += len(chunk)
    return h.hexdigest(), n


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def _temporary(path: Path) -> Path:
    """A new, empty file ``.<name>.<random>.part`` next to ``path`` (created with O_EXCL)."""
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.part"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue


def stale_temporaries(path) -> list[Path]:
    """Temporary files :func:`atomic_path` left next to ``path`` (a writer killed mid-write)."""
    path = Path(path)
    return sorted(path.parent.glob(f".{path.name}.*.part"))


@contextmanager
def atomic_path(path):
    """Yield a new temporary path next to ``path``; rename it onto ``path`` on success.

    The temporary file ``.<name>.<random>.part`` is created with ``O_EXCL`` and
    the usual umask-derived permissions. After the body, the file is fsynced,
    renamed onto ``path`` and the directory fsynced. On any exception the
    temporary file is removed and ``path`` is left as it was.

    Raises
    ------
    InputError
        If the directory of ``path`` does not exist.
    """
    path = Path(path)
    directory = path.parent
    if not directory.is_dir():
        raise InputError(f"cannot write {path}: directory {directory} does not exist")
    tmp = _temporary(path)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(directory)


def _block_for(content: bytes) -> bytes:
    """The integrity block of an HDF5 image whose user block is ``content[:USERBLOCK]``."""
    if content[USERBLOCK:USERBLOCK + len(HDF5_SIGNATURE)] != HDF5_SIGNATURE:
        raise ValueError(f"no HDF5 superblock at byte {USERBLOCK}: the file was not created "
                         f"with userblock_size={USERBLOCK}")
    body = memoryview(content)[USERBLOCK:]
    return _block(hashlib.sha256(body).hexdigest(), len(body))


def seal(path) -> str:
    """Write the integrity block into the user block of the closed HDF5 file ``path``.

    The file must have been created with ``userblock_size=USERBLOCK``. Returns
    the hex digest. The file is fsynced.
    """
    with open(path, "r+b") as f:
        head = f.read(USERBLOCK + len(HDF5_SIGNATURE))
        if head[USERBLOCK:] != HDF5_SIGNATURE:
            raise ValueError(f"{path} has no HDF5 superblock at byte {USERBLOCK}: it was not "
                             f"created with userblock_size={USERBLOCK}")
        digest, size = _digest(f, USERBLOCK)
        f.seek(0)
        f.write(_block(digest, size))
        f.flush()
        os.fsync(f.fileno())
    return digest


def _write_sealed(tmp: Path, image: bytes) -> None:
    """Write the HDF5 ``image`` with its integrity block to ``tmp`` (plain file writes)."""
    with open(tmp, "wb") as f:
        f.write(_block_for(image))
        f.write(memoryview(image)[USERBLOCK:])
        f.flush()


def verify(path, error=OSError, what="file") -> bool:
    """Check the integrity block of ``path`` before anything parses it.

    Parameters
    ----------
    path : str or Path
    error : type
        Exception class raised on damage (e.g. PackingFileError); its message
        names the file and what is wrong.
    what : str
        What the file should be, for the messages ("packing file", "catalog").

    Returns
    -------
    bool
        True for a sealed file whose content matches its checksum; False for
        an unsealed HDF5 file (plain HDF5 signature at byte 0, e.g. written
        before sealing existed), whose content cannot be checked.

    Raises
    ------
    error
        Missing file, not HDF5, damaged integrity block, wrong size
        (truncated or extended), checksum mismatch.
    """
    path = Path(path)
    try:
        f = open(path, "rb")
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist") from None
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    with f:
        head = f.read(USERBLOCK)
        if head.startswith(HDF5_SIGNATURE):
            return False
        if not head:
            raise error(f"{what} {path} is empty")
        if head.startswith(MAGIC) and len(head) < USERBLOCK:
            raise error(f"{path} is damaged (truncated): it ends at byte {len(head)}, inside "
                        "its integrity block")
        if not head.startswith(MAGIC):
            if len(head) < USERBLOCK or f.read(len(HDF5_SIGNATURE)) != HDF5_SIGNATURE:
                raise error(f"{path} is not a readable HDF5 file (no HDF5 signature and no "
                            f"granslepc integrity block)")
            raise error(f"{path} is damaged: its integrity block (bytes 0-{USERBLOCK - 1}) "
                        "does not begin with the granslepc-integrity line")
        fields = _BLOCK_RE.match(head)
        digest, size = (fields[1].decode(), int(fields[2])) if fields else (None, None)
        if digest is None or head != _block(digest, size):
            raise error(f"{path} is damaged: its integrity block (bytes 0-{USERBLOCK - 1}) "
                        "is not well formed")
        actual, n = _digest(f, USERBLOCK)
    if n != size:
        how = "truncated" if n < size else "extended"
        raise error(f"{path} is damaged ({how}): it holds {USERBLOCK + n} bytes, its integrity "
                    f"block records {USERBLOCK + size}")
    if actual != digest:
        raise error(f"{path} is damaged: the SHA-256 of its content ({actual[:16]}...) differs "
                    f"from the one recorded when it was written ({digest[:16]}...)")
    return True


def open_verified(path, error=OSError, what="file", require_seal=False):
    """:func:`verify` ``path``, then open it read-only with h5py.

    Returns ``(h5py.File, sealed)``. With ``require_seal`` an unsealed file
    raises ``error``. Errors of h5py while opening become ``error``.
    """
    import h5py

    sealed = verify(path, error, what)
    if require_seal and not sealed:
        raise error(f"{path} has no granslepc integrity block: it was not written by "
                    f"granslepc as a {what}, or was modified by another program")
    try:
        return h5py.File(path, "r"), sealed
    except Exception as exc:  # h5py raises OSError, RuntimeError, KeyError... on bad files
        raise error(f"{path} is not a readable HDF5 file ({type(exc).__name__}: {exc})") \
            from None


@contextmanager
def sealed_writer(path, **kwargs):
    """Create a new sealed HDF5 file at ``path`` atomically; yields the open h5py.File.

    The HDF5 file is built in memory (h5py on a ``BytesIO``), so HDF5 never
    writes to the disk and a full disk or a file-size limit is a plain
    ``OSError`` of the final write; the image is then sealed, written under a
    temporary name, fsynced and renamed onto ``path``. On any exception nothing
    is left and an existing ``path`` is untouched. ``kwargs`` go to ``h5py.File``.
    """
    import h5py

    with atomic_path(path) as tmp:
        buffer = io.BytesIO()
        with h5py.File(buffer, "w", userblock_size=USERBLOCK, **kwargs) as f:
            yield f
        _write_sealed(tmp, buffer.getbuffer())


@contextmanager
def sealed_update(path, error=OSError, what="file"):
    """Add to the sealed HDF5 file ``path`` atomically; yields a writable h5py.File of a copy.

    ``path`` is verified and read into memory; the body changes that copy (h5py
    on a ``BytesIO``, HDF5 never writes to the disk), which is then resealed,
    written under a temporary name and renamed onto ``path``. A crash at any
    moment leaves ``path`` as it was before or as it is after, both complete.
    Costs a read, a hash and a write of the whole file per update, and memory
    for two copies.
    """
    import h5py

    path = Path(path)
    if not verify(path, error, what):
        raise error(f"{path} has no granslepc integrity block; refusing to update it")
    with atomic_path(path) as tmp:
        buffer = io.BytesIO(path.read_bytes())
        with h5py.File(buffer, "r+") as f:
            yield f
        _write_sealed(tmp, buffer.getbuffer())
