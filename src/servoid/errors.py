"""Exceptions raised by servoid.

Every error servoid raises for bad input derives from :class:`ServoidError` and
says which field was wrong, the value it had and how to fix it.
"""

from __future__ import annotations

import difflib
import re

__all__ = ["closest", "did_you_mean", "plain", "plain_text", "toml_text", "ServoidError", "ConfigError", "LogError", "TermError", "MissingExtraError"]


#: numpy scalar reprs (``np.float64(-0.001)``, ``np.int64(3)``, ``np.True_``) as they appear in a message; not a
#: quoted string's (a log's cell ``'np.float64(0.0)'``, which a message quotes as the file holds it: it read ``'0.0'
#: is not a number``)
_NUMPY_REPR = re.compile(r"(?<!['\"])\bnp\.(?:float|int|uint|complex)\d*\(([^()]*)\)|(?<!['\"])\bnp\.(True|False)_")


def plain(value):
    """``value`` with numpy scalars and arrays turned into Python numbers and lists (for messages)."""
    if hasattr(value, "tolist") and type(value).__module__ == "numpy":
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value


#: a TOML bare key (printed unquoted in an inline table)
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def toml_text(value) -> str:
    """``value`` as a configuration file writes it, for messages: ``true``/``false``, lists in brackets, tables as
    ``{kp = 9.0, kd = 0.7}``, numpy values as plain numbers; ``None`` (TOML has no null) is ``missing``.

    Parameters
    ----------
    value : object
        A configuration value (a TOML value as :mod:`tomllib` reads it, or what the Python API was given).

    Returns
    -------
    str
    """
    value = plain(value)
    if value is None:
        return "missing"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_text(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k if isinstance(k, str) and _BARE_KEY.fullmatch(k) else repr(str(k))} = "
                               f"{toml_text(v)}" for k, v in value.items()) + "}"
    return repr(value)


def closest(name, allowed) -> str | None:
    """The one of ``allowed`` a misspelt ``name`` most likely meant, or None where none is close.

    A name that differs only in case is always matched; otherwise :func:`difflib.get_close_matches` (cut-off 0.6).

    Parameters
    ----------
    name : object
        The key, section, method or column given (a non-string gives None).
    allowed : iterable of str
        The names that exist.

    Returns
    -------
    str or None
    """
    if not isinstance(name, str):
        return None
    allowed = [a for a in allowed if isinstance(a, str)]
    same_case = [a for a in allowed if a.lower() == name.lower() and a != name]
    close = same_case or difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
    return close[0] if close else None


def did_you_mean(name, allowed) -> str:
    """:func:`closest` as a message's hint, ``" (did you mean 'kp'?)"``, or ``""`` where none is close.

    Parameters
    ----------
    name : object
        The key, section, method or column given.
    allowed : iterable of str
        The names that exist.

    Returns
    -------
    str
        The hint, with a leading space, ready to follow the name in a message.
    """
    guess = closest(name, allowed)
    return f" (did you mean {guess!r}?)" if guess is not None else ""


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
    """A configuration key is unknown, missing or has a value that cannot be right.

    The message is ``config: <key> = <value>: <fix>``, the value written as in the configuration file
    (:func:`toml_text`); a key without a value (``value`` None) reads ``config: <key> is missing: <fix>``.
    """

    def __init__(self, key: str, value: object, fix: str):
        self.key, self.value, self.fix = key, value, fix
        what = "is missing" if value is None else f"= {toml_text(value)}"
        super().__init__(f"config: {key} {what}: {fix}")

    def __reduce__(self):
        # picklable, so that an error raised in a worker process reaches the caller
        return (type(self), (self.key, self.value, self.fix))


class TermError(ServoidError):
    """A regressor term does not follow the term grammar."""


class LogError(ServoidError):
    """A recorded log is malformed (missing columns, NaN, bad time axis, ...)."""


class MissingExtraError(ServoidError):
    """An optional dependency is not installed; the message gives the ``pip install "servoid[...]"`` to run."""
