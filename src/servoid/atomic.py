"""Atomic output: write to a temporary file beside the target, then rename it into place.

An interrupted command therefore never leaves a truncated output behind.  The output's
mode follows the umask, as for a file written with ``open`` (0644 under umask 022).

JSON is written with :func:`json_text`: a number that is not finite (``inf``, ``NaN``) becomes
``null``, so that every JSON servoid writes is legal for a strict parser.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

from .errors import ServoidError

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_write_json", "atomic_path", "json_safe", "json_text"]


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


def json_safe(obj):
    """``obj`` with every number that is not finite replaced by None (JSON ``null``).

    Parameters
    ----------
    obj : dict, list, tuple, float, numpy scalar or array, or anything :func:`json.dumps` takes
        Containers are copied recursively (tuples become lists); numpy scalars and arrays become
        Python numbers and lists.

    Returns
    -------
    The cleaned copy; finite numbers are unchanged, so their JSON text is the same.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist") and type(obj).__module__ == "numpy":
        return json_safe(obj.tolist())
    return obj


def json_text(obj, *, indent: int | None = None, newline: bool = False, **kwargs) -> str:
    """``obj`` as legal JSON: :func:`json_safe`, then :func:`json.dumps` with ``allow_nan=False``.

    Parameters
    ----------
    obj : the value to write
    indent : as for :func:`json.dumps`
    newline : end the text with a line break
    **kwargs : passed to :func:`json.dumps` (``default``, ``sort_keys``, ...)

    Raises
    ------
    ValueError
        When a non-finite number gets through (e.g. made by ``default``): a bug to fix here, never
        an ``Infinity`` in a file.
    """
    text = json.dumps(json_safe(obj), indent=indent, allow_nan=False, **kwargs)
    return text + "\n" if newline else text


def atomic_write_json(path, obj, *, indent: int | None = 2, newline: bool = True, overwrite: bool = True,
                      **kwargs) -> Path:
    """Write ``obj`` as legal JSON (:func:`json_text`) to ``path`` atomically."""
    return atomic_write_text(path, json_text(obj, indent=indent, newline=newline, **kwargs), overwrite=overwrite)
