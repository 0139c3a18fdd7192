"""Compiled kernels of the position sensor: ``y = step * rint(x / step) + noise_std * n`` (:func:`measure`), or
``step * floor(x / step)`` for a counter that truncates (:func:`measure_floor`)."""

from __future__ import annotations

import numpy as np
from .._jit import njit

__all__ = ["measure", "measure_floor"]


@njit(cache=True, inline="always")
def measure(x, step, noise_std, rng):
    """Quantize (round half to even) and add Gaussian noise drawn from ``rng`` (a numpy Generator)."""
    y = x if step == 0.0 else step * np.rint(x / step)
    if noise_std > 0.0:
        y += noise_std * rng.standard_normal()
    return y


@njit(cache=True, inline="always")
def measure_floor(x, step, noise_std, rng):
    """Truncate to the count below (``step * floor(x / step)``: a position on a count reads that count) and add
    Gaussian noise drawn from ``rng`` (a numpy Generator)."""
    y = x if step == 0.0 else step * np.floor(x / step)
    if noise_std > 0.0:
        y += noise_std * rng.standard_normal()
    return y
