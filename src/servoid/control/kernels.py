"""Compiled kernel of the sampled PD law (28)/(29), shared by the plant's controller and the
estimation system's, in Python and inside the fused closed-loop kernels.

``cfg = (kp, kd, reference_velocity (0/1), saturation (<= 0: none), velocity_source)`` with
velocity_source 0 = state, 1 = difference, 2 = difference2; ``mem = (x_{k-1}, x_{k-2})``,
NaN before the first samples.
"""

from __future__ import annotations

import math

from .._jit import njit

__all__ = ["pd_output"]


@njit(cache=True, inline="always")
def pd_output(cfg, mem, x, v, r, rv, extra, h):
    """``u = kp (r - x) + kd (r' [if fed forward] - x') + extra``, saturated; updates ``mem``."""
    src = cfg[4]
    if src == 0.0:
        vel = v
    elif src == 1.0:
        # backward difference of the measured position
        vel = 0.0 if math.isnan(mem[0]) else (x - mem[0]) / h
    else:
        # (x_k - x_{k-2}) / (2 h): backward difference of the two-sample average
        if not math.isnan(mem[1]):
            vel = (x - mem[1]) / (2.0 * h)
        elif not math.isnan(mem[0]):
            vel = (x - mem[0]) / h
        else:
            vel = 0.0
    if src != 0.0:
        mem[1] = mem[0]
        mem[0] = x
    # (28)/(29)
    u = cfg[0] * (r - x) + cfg[1] * ((rv if cfg[2] != 0.0 else 0.0) - vel) + extra
    sat = cfg[3]
    if sat > 0.0:
        if u > sat:
            u = sat
        elif u < -sat:
            u = -sat
    return u
