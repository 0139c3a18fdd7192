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

from .errors import ConfigError

__all__ = ["is_real", "is_whole", "positive_seconds", "readonly"]


def is_real(value) -> bool:
    """A real number that is not a boolean (NaN and inf included)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_whole(value) -> bool:
    """An integer that is not a boolean."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def positive_seconds(key: str, value) -> float:
    """A finite time > 0 in seconds, else a ConfigError naming ``key``."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not (math.isfinite(value) and value > 0):
        raise ConfigError(key, value, "give a time in seconds (> 0)")
    return float(value)


def readonly(a) -> np.ndarray:
    """A read-only float64 copy of ``a`` (for module-level tables nobody may change)."""
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a
