"""Exceptions raised by servoid.

Every error servoid raises for bad input derives from :class:`ServoidError` and
says which field was wrong, the value it had and how to fix it.
"""

from __future__ import annotations

import re

__all__ = ["plain", "plain_text", "ServoidError", "ConfigError", "LogError", "TermError", "MissingExtraError"]


#: numpy scalar reprs (``np.float64(-0.001)``, ``np.int64(3)``, ``np.True_``) as they appear in a message
_NUMPY_REPR = re.compile(r"\bnp\.(?:float|int|uint|complex)\d*\(([^()]*)\)|\bnp\.(True|False)_")


def plain(value):
    """``value`` with numpy scalars and arrays turned into Python numbers and lists (for messages)."""
    if hasattr(value, "tolist") and type(value).__module__ == "numpy":
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


def plain_text(message: str) -> str:
    """``message`` with numpy scalar reprs replaced by the plain number (``np.float64(-0.001)`` -> ``-0.001``)."""
    return _NUMPY_REPR.sub(lambda m: m.group(1) if m.group(1) is not None else m.group(2), message)


class ServoidError(ValueError):
    """Base class of all input errors raised by servoid.

    Messages print plain numbers: a numpy scalar formatted with ``!r`` into the message is
    shown as the number alone.
    """

    def __init__(self, *args):
        if args and isinstance(args[0], str):
            args = (plain_text(args[0]),) + args[1:]
        super().__init__(*args)


class ConfigError(ServoidError):
    """A configuration key is unknown, missing or has a value that cannot be right."""

    def __init__(self, key: str, value: object, fix: str):
        self.key, self.value, self.fix = key, value, fix
        super().__init__(f"config: {key} = {plain(value)!r}: {fix}")

    def __reduce__(self):
        # picklable, so that an error raised in a worker process reaches the caller
        return (type(self), (self.key, self.value, self.fix))


class TermError(ServoidError):
    """A regressor term does not follow the term grammar."""


class LogError(ServoidError):
    """A recorded log is malformed (missing columns, NaN, bad time axis, ...)."""


class MissingExtraError(ServoidError):
    """An optional dependency is not installed; the message gives the ``pip install "servoid[...]"`` to run."""
