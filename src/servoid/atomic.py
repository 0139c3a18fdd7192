"""Atomic output: write to a temporary file beside the target, then rename it into place.

An interrupted command therefore never leaves a truncated output behind, and a write that fails
(the target is a directory, the disk is full) leaves neither the output nor the temporary file.
The output's mode follows the umask, as for a file written with ``open`` (0644 under umask 022).

A target that exists but is not a regular file (a directory, ``/dev/null`` or another device, a
named pipe) is refused, ``--force`` or not: renaming a file over it would replace the device or
fail late.  :func:`check_output` makes the same check before a command computes anything.

JSON is written with :func:`json_text`: a number that is not finite (``inf``, ``NaN``) becomes
``null``, so that every JSON servoid writes is legal for a strict parser.
"""

from __future__ import annotations

import json
import math
import contextlib
import os
import stat
import tempfile
from pathlib import Path

from .errors import ServoidError

__all__ = ["check_outputs_spare_inputs", "atomic_write_text", "atomic_write_bytes", "atomic_write_json", "atomic_path", "atomic_paths",
           "check_distinct_outputs", "check_output", "check_output_dir", "ensure_writable_dir", "signals_deferred",
           "json_safe", "json_text"]


def _umask() -> int:
    """The process's umask (read by setting and restoring it; there is no read-only call)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _kind(mode: int) -> str:
    """What a file that is neither regular nor a directory is, for a message."""
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a special file"


#: The message for an output that is a directory.
_DIRECTORY = "output {path!r} is a directory, not a file; give a file name (a path inside it, if that is where it goes)"


def check_output(path, *, overwrite: bool = True) -> Path:
    """Refuse an output ``path`` that cannot be written atomically; return it as a :class:`~pathlib.Path`.

    Parameters
    ----------
    path : str or Path
        The file to write.
    overwrite : bool
        Whether an existing regular file may be replaced (``--force``).

    Raises
    ------
    ServoidError
        When ``path`` is an existing directory, device, pipe or socket (always), or an existing file
        and ``overwrite`` is false.  The message names the path and the fix.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return p
    except OSError:
        return p        # e.g. a parent that is a file: the write itself reports it, naming the path
    if stat.S_ISDIR(mode):
        raise ServoidError(_DIRECTORY.format(path=str(p)))
    if not stat.S_ISREG(mode):
        raise ServoidError(f"output {str(p)!r} is {_kind(mode)}, not a regular file; give a file name (servoid "
                           "writes a file beside the target and renames it into place, so it never replaces a "
                           "device or a pipe, even with --force)")
    if not overwrite:
        raise ServoidError(f"output {str(p)!r} exists; pass --force to overwrite it or choose another name")
    return p


def check_output_dir(path, *, option: str = "output folder") -> Path:
    """Refuse an output folder ``path`` that is a file (or lies under one); return it as a :class:`~pathlib.Path`.

    Parameters
    ----------
    path : str or Path
        The folder to write into; it need not exist (it is created when written).
    option : str
        How the message names it (e.g. ``"--out"``).

    Raises
    ------
    ServoidError
        When ``path``, or the nearest of its parents that exists, is not a directory.
    """
    p = Path(path)
    for q in (p, *p.parents):
        if q.exists():
            if not q.is_dir():
                where = "is a file" if q == p else f"lies under {str(q)!r}, which is a file"
                raise ServoidError(f"{option} {str(p)!r} {where}, not a folder; give a folder name (it is created "
                                   "if missing), or move the file away")
            break
    return p


def _named(exc: OSError, path: Path) -> Exception:
    """``exc`` naming the output ``path`` instead of the temporary file."""
    if isinstance(exc, IsADirectoryError):
        return ServoidError(_DIRECTORY.format(path=str(path)))
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


class atomic_path:
    """Context manager yielding a temporary path that is renamed to ``path`` on success.

    The target is checked with :func:`check_output` on entry.  On failure (an exception in the
    block, or the rename itself) the temporary file is removed, and an :class:`OSError` names
    ``path``, not the temporary file.  So does one that names no file: a write to the temporary
    file that failed (the disk full, a quota, an I/O error) raises an :class:`OSError` without a
    file name, and ``servoid simulate -o`` on a full disk said "No space left on device (output)".
    A member of :class:`atomic_paths` (``claim_unnamed=False``) leaves such an error as it is: its
    block writes several files, and one without a name may be any of them (each member's own
    writes go through :func:`atomic_write_bytes`, which names it).
    """

    def __init__(self, path, *, overwrite: bool = True, claim_unnamed: bool = True):
        self.claim_unnamed = claim_unnamed
        self.path = check_output(path, overwrite=overwrite)
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)

    def __enter__(self) -> Path:
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent or ".")
        except OSError as exc:
            raise _named(exc, self.path) from None
        os.close(fd)
        self.tmp = Path(tmp)
        try:
            # mkstemp creates the file 0600; an output gets the mode a plain open() would give it
            os.chmod(tmp, 0o666 & ~_umask())
        except OSError as exc:
            self.tmp.unlink(missing_ok=True)
            raise _named(exc, self.path) from None
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            try:
                check_output(self.path)         # it may have turned into a directory while we computed
                os.replace(self.tmp, self.path)
            except BaseException as err:
                self.tmp.unlink(missing_ok=True)
                if isinstance(err, OSError):
                    raise _named(err, self.path) from None
                raise
            return False
        self.tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and (str(exc.filename) == str(self.tmp) if exc.filename is not None
                                         else self.claim_unnamed and exc.errno is not None):
            raise _named(exc, self.path) from None
        return False


def check_distinct_outputs(paths) -> None:
    """Refuse two outputs that name one file (``--json x --plot x``): one would replace the other.

    Parameters
    ----------
    paths : iterable of str or Path or None
        The outputs; None (an option not given) is ignored.

    Raises
    ------
    ServoidError
        Naming the path given twice and the fix.
    """
    seen = {}
    for p in paths:
        if not p:
            continue
        key = os.path.normcase(os.path.abspath(Path(p).resolve()))
        if key in seen:
            raise ServoidError(f"output {str(p)!r} is given twice (also as {str(seen[key])!r}): one output would "
                               "replace the other; give each output its own file name")
        seen[key] = p


def check_outputs_spare_inputs(outputs, inputs) -> None:
    """Refuse an output that is one of the command's own inputs, before any work: with ``--force``
    ``servoid identify log.csv --json log.csv`` replaced the log with its own result.

    Parameters
    ----------
    outputs : iterable of (str, str or Path or None)
        ``(option, path)`` of each output, e.g. ``("--json", args.json)``; None is ignored.
    inputs : iterable of (str, str or Path or None)
        ``(what, path)`` of each file read, e.g. ``("log", log_path)``; None and names that are no file
        (``"<memory>"``) are ignored.

    Raises
    ------
    ServoidError
        Naming the option, the path, the input it would replace and the fix.
    """
    files = [(what, p) for what, p in inputs if p and os.path.isfile(p)]
    for option, out in outputs:
        if not out or not os.path.exists(out):
            continue
        for what, p in files:
            if os.path.samefile(out, p):
                raise ServoidError(f"{option} {str(out)!r} is the {what} this command reads ({str(p)!r}): writing "
                                   f"it would replace the {what}; give {option} another file name")


class atomic_paths:
    """Context manager for a set of outputs written together: every file or none.

    Yields one temporary path per target (as :class:`atomic_path` does for one); they are renamed into
    place only when the whole block has succeeded, one after the other, so that an interrupt (Ctrl-C)
    or an error while the slow members (a figure) are written leaves none of the set behind, rather
    than the first files of it (which a rerun without ``--force`` then refuses to overwrite).  SIGINT and
    SIGTERM are held back while the renames run (:func:`signals_deferred`): one that arrives between two
    renames is raised after the last, with the whole set in place.

    Parameters
    ----------
    paths : sequence of str or Path
        The targets, each checked with :func:`check_output` on entry.
    overwrite : bool
        Whether existing regular files may be replaced (``--force``).
    """

    def __init__(self, paths, *, overwrite: bool = True):
        paths = list(paths)
        # one target given twice got two temporary files, renamed in turn: the last, empty one replaced the written
        # one (servoid validate --json x --plot x left x empty)
        check_distinct_outputs(paths)
        self._items = [atomic_path(p, overwrite=overwrite, claim_unnamed=False) for p in paths]
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> list[Path]:
        try:
            return [self._stack.enter_context(item) for item in self._items]
        except BaseException:
            self._stack.close()
            raise

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            # every target checked before the first rename: one that turned into a folder while the block ran
            # stopped its own rename only, after the members exited before it had been renamed (a partial set)
            try:
                for item in self._items:
                    check_output(item.path)
            except BaseException as err:
                if not self._stack.__exit__(type(err), err, err.__traceback__):
                    raise
                return False
            with signals_deferred():
                return self._stack.__exit__(None, None, None)
        return self._stack.__exit__(exc_type, exc, tb)


@contextlib.contextmanager
def signals_deferred():
    """Within the block SIGINT and SIGTERM are held (in the main thread; elsewhere nothing changes): one that arrives
    while a set of outputs is renamed into place is handed to its own handler when the block ends, after the last
    rename (a Ctrl-C raises KeyboardInterrupt then).  Python-level handlers, not a thread's signal mask: a process
    with other threads (a test runner's worker) has the signal delivered to one of them, and the main thread raises
    it all the same."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    kinds = (signal.SIGINT, signal.SIGTERM)
    previous = {k: signal.signal(k, lambda signum, frame: caught.append(signum)) for k in kinds}
    try:
        yield
    finally:
        for k, handler in previous.items():
            signal.signal(k, handler)
        if caught:
            handler = previous[caught[0]]
            if callable(handler):
                handler(caught[0], None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(caught[0])


def ensure_writable_dir(path, *, option: str = "output folder") -> Path:
    """Check that the folder ``path`` (created if missing) can be written: a file can be created in it.

    Called before a long command computes anything, so that a folder it cannot write is named at once
    instead of after the run (``servoid sweep --out /proc/x`` ran every trial, then failed).

    Parameters
    ----------
    path : str or Path
        The folder.
    option : str
        How the message names it (e.g. ``"--out"``).

    Raises
    ------
    ServoidError
        When the folder cannot be created or written, naming the option, the path and the reason.
    """
    p = check_output_dir(path, option=option)
    missing = [q for q in (p, *p.parents) if not q.exists()]
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".servoid-write-check.", dir=p)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise ServoidError(f"{option} {str(p)!r} cannot be written ({exc.strerror or exc}); give a folder you can "
                           "write, or fix its permissions or the free disk space") from None
    finally:
        # the folders made for the check are removed again: the outputs' writes create them, so a run that is
        # interrupted or fails leaves no empty folder behind
        for q in missing:
            with contextlib.suppress(OSError):
                q.rmdir()
    return p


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
