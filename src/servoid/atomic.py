"""Atomic output: write to a temporary file beside the target, then rename it into place.

An interrupted command therefore never leaves a truncated output behind.  The output's
mode follows the umask, as for a file written with ``open`` (0644 under umask 022).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import ServoidError

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_path"]


def _umask() -> int:
    """The process's umask (read by setting and restoring it; there is no read-only call)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class atomic_path:
    """Context manager yielding a temporary path that is renamed to ``path`` on success."""

    def __init__(self, path, *, overwrite: bool = True):
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise ServoidError(f"output {str(self.path)!r} exists; pass --force to overwrite it or choose another name")
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)

    def __enter__(self) -> Path:
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent or ".")
        os.close(fd)
        # mkstemp creates the file 0600; an output gets the mode a plain open() would give it
        os.chmod(tmp, 0o666 & ~_umask())
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)
        return False


def atomic_write_bytes(path, data: bytes, *, overwrite: bool = True) -> Path:
    with atomic_path(path, overwrite=overwrite) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path, text: str, *, overwrite: bool = True) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"), overwrite=overwrite)
