"""Atomic file writes: a reader never sees a half-written file, and a crash after the write
leaves the whole new file or the whole old one (DESIGN.md section 6: flushed to disk, then
renamed). The one module of the platform that the learned models' package may import."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def temporary_beside(path: str | os.PathLike, suffix: str = ".tmp") -> tuple[int, str]:
    """A new temporary file in ``path``'s folder (made if missing), for ``replace_with``:
    its descriptor and name."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)


def replace_with(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Puts the finished temporary file ``tmp`` in place of ``path``: flushed to disk, given
    the mode a plain ``open`` would give it (``mkstemp`` makes 0600), then renamed."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Writes ``data`` to a temporary file beside ``path``, then puts it in place."""
    fd, tmp = temporary_beside(path)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        return replace_with(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def unwritable_reason(folder: str | os.PathLike) -> str | None:
    """Why ``folder`` cannot take files (made if missing), or None when it can: a file is made
    and removed there, which is the only reliable test (permissions, read-only mounts, root)."""
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        return e.strerror or type(e).__name__
    return None
