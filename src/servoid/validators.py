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

__all__ = ["is_real", "is_whole", "positive", "whole", "seconds", "number", "positive_seconds", "readonly"]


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


def readonly(a) -> np.ndarray:
    """A read-only float64 copy of ``a`` (for module-level tables nobody may change)."""
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a
