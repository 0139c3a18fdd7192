"""Checks of user-given numbers, one rule everywhere: a boolean is never a number.

``True`` is an ``int`` to Python, so ``window=True`` would pass an ``isinstance`` test as 1;
every validator here rejects booleans first.  Each raises the error its caller's messages use
(:class:`~servoid.errors.ConfigError` for configuration keys, :class:`~servoid.errors.ServoidError`
for arguments) naming the key or argument, the value and the fix.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import ConfigError, ServoidError

__all__ = ["SQUARE_LIMIT", "is_real", "is_whole", "positive", "whole", "seconds", "number", "positive_seconds",
           "readonly", "per_parameter", "parameter_count", "sample_values", "sample_floats", "cell_float"]


#: The largest magnitude of a value whose square servoid forms (a parameter's prior ``1e4 theta0^2``, a sensor's
#: variance ``step^2 / 12 + noise_std^2``): its square stays finite in double precision, and no physical value in any
#: set of units is near it.
SQUARE_LIMIT = 1e150


def cell_float(text: str) -> float:
    """A text file's cell as a number: ``float(text)`` without Python's literal underscores (``float("1_0")`` is 10,
    a digit grouping that no logger or spreadsheet writes, so a cell holding one is corrupt); ``ValueError`` as
    ``float``'s."""
    if "_" in text:
        raise ValueError(f"could not convert string to float: {text!r}")
    return float(text)


def is_real(value) -> bool:
    """A real number that is not a boolean (NaN and inf included)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_whole(value) -> bool:
    """An integer that is not a boolean."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def positive(value, name: str, fix: str) -> float:
    """A finite real > 0, else ``ServoidError("<name> = <value>: <fix>")``."""
    if not is_real(value) or not math.isfinite(value) or value <= 0:
        raise ServoidError(f"{name} = {value!r}: {fix}")
    return float(value)


def seconds(name: str, value) -> float:
    """A finite time > 0 in seconds (an argument), else a ServoidError naming ``name``."""
    return positive(value, name, "must be a positive finite number of seconds")


def whole(value, name: str, lo: int, fix: str) -> int:
    """An integer >= ``lo``, else ``ServoidError("<name> = <value>: <fix>")``."""
    if not is_whole(value) or value < lo:
        raise ServoidError(f"{name} = {value!r}: {fix}")
    return int(value)


def number(section: str, key: str, value, *, allow_zero: bool = False) -> float:
    """A finite number > 0 (or >= 0) for the configuration key ``section.key``, else a ConfigError."""
    if not is_real(value) or not math.isfinite(value):
        raise ConfigError(f"{section}.{key}", value, "give a finite number")
    if value < 0 or (value == 0 and not allow_zero):
        raise ConfigError(f"{section}.{key}", value, "must be >= 0" if allow_zero else "must be > 0")
    return float(value)


def positive_seconds(key: str, value) -> float:
    """A finite time > 0 in seconds, else a ConfigError naming ``key``."""
    if not is_real(value) or not (math.isfinite(value) and value > 0):
        raise ConfigError(key, value, "give a time in seconds (> 0)")
    return float(value)


def parameter_count(given: int, names) -> str:
    """``"3 values for 5 parameters ['a', 'b', ...]"``: a list's length against the parameters it must match
    (``names`` the parameter names, or their number when the names are unknown)."""
    p = names if is_whole(names) else len(names)
    which = "" if is_whole(names) else f" {list(names)}"
    return f"{given} value{'' if given == 1 else 's'} for {p} parameter{'' if p == 1 else 's'}{which}"


def per_parameter(key: str, value, names):
    """``value`` as one number (for every parameter) or a tuple of one per parameter, else a ConfigError naming
    ``key``, the value, the given and the needed length and the parameter names (``names``: the names, or their
    number).  Only the shape is checked here: the entries' own rules are the caller's."""
    p = names if is_whole(names) else len(names)
    if isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim > 0):
        one_row = all(not isinstance(v, (list, tuple, np.ndarray, dict)) for v in value)
        if not one_row or len(value) != p:
            got = parameter_count(len(value), names) if one_row else "a table of lists, not a list"
            raise ConfigError(key, value, f"{got}: give one number (for every parameter) or a list of {p}, one per "
                                          "parameter in the plant's order")
        return tuple(value)
    return value


def readonly(a) -> np.ndarray:
    """A read-only float64 copy of ``a`` (for module-level tables nobody may change)."""
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def sample_floats(who: str, **values) -> tuple:
    """One sample's values given to ``who``'s ``update`` as Python floats: numpy scalars of any real type (float32
    from a logger, integer encoder counts), 0-d arrays and ints read as float (the kernels were compiled once more for
    each other type they met, and a 0-d array stopped them with numba's typing error).  ``None`` is a TypeError naming
    the argument (the caller has replaced a reference velocity of None before; a None input stopped the proposed
    kernel with numba's typing error, and rls took a None reference without a word).  Anything else is
    :func:`sample_values`' error; finiteness is the caller's to check.

    Parameters
    ----------
    who : str
        The function, as messages name it (``"OnlineIdentifier.update"``).
    **values
        The sample's values by argument name.
    """
    out = []
    for name, v in values.items():
        if isinstance(v, float):
            out.append(v)
            continue
        if v is None:
            raise TypeError(f"{who}: {name} = None: give one sample's value, a real number (a dropped position: NaN, "
                            "to servoid.guarded_identifier; only reference_velocity may be None, where the controller "
                            "does not feed it forward)")
        if isinstance(v, np.ndarray) and v.ndim == 0:
            v = v[()]
        if not is_real(v):
            sample_values(who, **{name: v})
        out.append(float(v))
    return tuple(out)


def sample_values(who: str, **values) -> None:
    """One sample's values given to ``who``'s ``update`` (e.g. ``input=u, reference=r``): each a finite real number
    (``None`` allowed: a value the caller does not read), else a ServoidError naming the argument and the value, or a
    TypeError for an array (a whole record: :func:`servoid.identify`) or a string.  Called where a fast check of
    the sample failed, to say which value it was."""
    for name, v in values.items():
        if v is None:
            continue
        if isinstance(v, np.ndarray) and v.ndim == 0:
            v = v[()]
        if not is_real(v):
            many = isinstance(v, (np.ndarray, list, tuple))
            whole = " (a whole record: use servoid.identify(log, config), or call update once per sample)" if many else ""
            text = f"an array of shape {np.shape(v)}" if many else repr(v)
            raise TypeError(f"{who}: {name} = {text}: give one sample's value, a real number{whole}")
        if not math.isfinite(v):
            raise ServoidError(f"{who}: {name} = {v!r} is not finite; every sample's input, reference and reference "
                               "velocity must be finite (only the position may be NaN, a dropout, for "
                               "servoid.guarded_identifier): repair the sample or leave it out of the stream")
