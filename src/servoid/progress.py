"""Progress of long commands (``reproduce``, ``sweep``, ``tune``, ``bench``, ``identify`` of a long record) on stderr.

One implementation for every command: a `tqdm <https://tqdm.github.io/>`_ bar when the
stream is a terminal, plain lines (one per stage and one per tenth of the work, each with
the elapsed time) when it is a pipe or a file, nothing when the stream is ``None``
(``--quiet``).  The first line is written when the work starts, not when the first
step ends.
"""

from __future__ import annotations

import contextlib
import contextvars
import sys
import time

__all__ = ["Progress", "STDERR", "StageLog", "stages", "stage", "substage", "quiet_stages"]

#: The default ``stream``: the ``sys.stderr`` of the moment the work starts, not the one of the moment servoid was
#: imported (a default ``stream=sys.stderr`` was bound at import: under ``contextlib.redirect_stderr``, or a test
#: runner that replaces ``sys.stderr`` per test, the progress went to the old, possibly closed, stream:
#: "ValueError: I/O operation on closed file").
STDERR = "stderr"


class Progress:
    """Progress of ``total`` steps of work, written to ``stream``.

    Parameters
    ----------
    total : int
        Number of steps.
    desc : str
        What is being done (the bar's label, the plain lines' prefix).
    unit : str
        Name of one step (``"trials"``, ``"runs"``, ...).
    stream : text stream or None
        Where to write (default :data:`STDERR`: the current ``sys.stderr``); ``None`` writes nothing.
    """

    def __init__(self, total: int, desc: str, *, unit: str = "steps", stream=STDERR):
        if isinstance(stream, str) and stream == STDERR:
            stream = sys.stderr
        self.total = max(int(total), 1)
        self.desc = desc
        self.unit = unit
        self.stream = stream
        self.done = 0
        self.t0 = time.perf_counter()
        self._bar = None
        self._stage = ""
        if stream is None:
            return
        if getattr(stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=desc, unit=f" {unit}", file=stream, dynamic_ncols=True,
                             leave=True, mininterval=0.2)
        else:
            self._line(f"started, {self.total} {unit}")

    def _line(self, text: str) -> None:
        self.stream.write(f"{self.desc}: {text} ({time.perf_counter() - self.t0:.1f} s)\n")
        self.stream.flush()

    def stage(self, text: str) -> None:
        """Name the part of the work that starts now."""
        self._stage = text
        if self.stream is None:
            return
        if self._bar is not None:
            self._bar.set_description(f"{self.desc}: {text}")
        else:
            self._line(f"{text} [{self.done}/{self.total} {self.unit}]")

    def advance(self, n: int = 1) -> None:
        """``n`` more steps are done."""
        before = self.done
        self.done = min(self.done + n, self.total)
        if self.stream is None:
            return
        if self._bar is not None:
            self._bar.update(self.done - before)
        elif self.done == self.total or 10 * self.done // self.total != 10 * before // self.total:
            self._line(f"{self.done}/{self.total} {self.unit}" + (f" ({self._stage})" if self._stage else ""))

    def close(self) -> None:
        """Finish the bar (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


class StageLog:
    """The stages of one piece of work as plain lines on ``stream``: ``desc: text (elapsed s)``, one per stage.

    What :func:`stage` reports inside :func:`stages` (``servoid identify`` of a long record: the method's run,
    each twin of the assessment, the comparison's batch LS and its twins, the lack-of-fit test), where the number
    of steps is not known in advance.
    """

    def __init__(self, stream, desc: str, *, t0: float | None = None):
        self.stream = sys.stderr if isinstance(stream, str) and stream == STDERR else stream
        self.desc = desc
        # the elapsed time from t0 (a time.perf_counter() value: the command's start, so that the reading of the
        # record it measured first is counted), else from now
        self.t0 = time.perf_counter() if t0 is None else float(t0)

    def stage(self, text: str) -> None:
        if self.stream is not None:
            self.stream.write(f"{self.desc}: {text} ({time.perf_counter() - self.t0:.1f} s)\n")
            self.stream.flush()


#: The reporter of the work in progress and the prefix of its current part (None: nothing reports).  A context
#: variable, not an argument threaded through every call: the stages are reported from deep inside identify's
#: assessment, whose nested identifications (twins, the comparison) report under a prefix or not at all.
_REPORTER: contextvars.ContextVar = contextvars.ContextVar("servoid_stages", default=None)


@contextlib.contextmanager
def stages(reporter):
    """Report what :func:`stage` names inside the block to ``reporter`` (a :class:`StageLog` or a
    :class:`Progress`; None reports nothing)."""
    token = _REPORTER.set(None if reporter is None else (reporter, ""))
    try:
        yield reporter
    finally:
        _REPORTER.reset(token)


def stage(text: str) -> None:
    """Name the part of the work that starts now, to the reporter of :func:`stages` (nothing outside one)."""
    current = _REPORTER.get()
    if current is not None:
        current[0].stage(current[1] + text)


@contextlib.contextmanager
def substage(prefix: str):
    """Inside the block, stages are reported as ``prefix: text`` (nested work: the comparison's batch LS)."""
    current = _REPORTER.get()
    token = _REPORTER.set(None if current is None else (current[0], f"{current[1]}{prefix}: "))
    try:
        yield
    finally:
        _REPORTER.reset(token)


@contextlib.contextmanager
def quiet_stages():
    """Inside the block nothing reports (a twin's own identification, one line for it is enough)."""
    token = _REPORTER.set(None)
    try:
        yield
    finally:
        _REPORTER.reset(token)
