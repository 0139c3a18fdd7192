"""Equality of the objects that hold arrays (a log, a result, its history): value by value, not numpy's truth value.

A dataclass's generated ``==`` compares its fields as a tuple, and a field that is an array makes it raise
``ValueError: The truth value of an array with more than one element is ambiguous`` for any two objects that are not
the same one (a result and its pickled copy, two runs with one seed).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["same", "value_eq"]


def same(a, b) -> bool:
    """Whether ``a`` and ``b`` hold the same values.

    Arrays are equal when their shapes and elements are (NaN equal to NaN: a result held after a divergence is
    equal to its copy); dicts, lists and tuples item by item; dataclass instances of one type field by field;
    floats with NaN equal to NaN; anything else by ``==``.

    Parameters
    ----------
    a, b : object
        The values to compare.

    Returns
    -------
    bool
    """
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        try:
            return bool(np.array_equal(a, b, equal_nan=True))
        except TypeError:                            # an array of objects or strings: NaN does not apply
            return bool(np.array_equal(a, b))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(v, b[k]) for k, v in a.items())
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def value_eq(self, other) -> bool:
    """``__eq__`` of a dataclass with array fields: :func:`same` for two objects of one type."""
    if other.__class__ is not self.__class__:
        return NotImplemented
    return same(self, other)
