"""Compiled kernels of the plant model: regressor evaluation and RK4 with held input.

Plain functions of arrays and scalars, compiled lazily by numba on first call
(``cache=True``: later processes load them from disk).  The regressor codes are those
of :class:`servoid.models.terms.Regressor`: ``codes[i] = (signal, power, func)`` with
signal -1 for the constant term, func 0 for none and ``1 + index`` into
``("sin", "cos", "tanh", "sign", "abs", "atan")``; ``params[i] = (scale, coef)``.  A term with a function is
``coef * z^(power - 1) * func(scale z)`` (power 1: the function alone; 2: ``velocity*abs(velocity)``).
Both the plant and the estimation system (6) are advanced with :func:`rk4_hold`.
"""

from __future__ import annotations

import numpy as np
from .._jit import njit

__all__ = ["term_value", "evaluate_regressor", "acceleration", "rk4_hold", "rk4_hold_from", "rk4_hold_given"]


@njit(cache=True, inline="always")
def term_value(codes, params, i, position, velocity, input):
    """Term ``i`` of ``phi(position, velocity, input)`` (see the module docstring for the codes)."""
    s = codes[i, 0]
    coef = params[i, 1]
    if s < 0:
        return coef
    # the term's signal
    if s == 0:
        z = position
    elif s == 1:
        z = velocity
    else:
        z = input
    func = codes[i, 2]
    if func == 0:
        # coef * z^power by repeated multiplication (power 1..9)
        f = z
        for _ in range(codes[i, 1] - 1):
            f *= z
        return coef * f
    # a product's power of the signal, z^(power - 1) by repeated multiplication (1 for the function alone),
    # before z is scaled: computed after the function, it made every term slower (simulate of the servo
    # benchmark 5 -> 16 ms, the term's function no longer compiled as tightly)
    m = 1.0
    for _ in range(codes[i, 1] - 1):
        m *= z
    # coef * func(scale * z) * z^(power - 1)
    z = params[i, 0] * z
    # numpy's scalar functions: NaN (not an exception) for inf, compiled or not
    if func == 1:
        f = np.sin(z)
    elif func == 2:
        f = np.cos(z)
    elif func == 3:
        f = np.tanh(z)
    elif func == 4:
        f = 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)
    elif func == 5:
        f = abs(z)
    else:
        f = np.arctan(z)
    return coef * (f * m)


@njit(cache=True)
def evaluate_regressor(codes, params, position, velocity, input, out):
    """Write ``phi(position, velocity, input)`` into ``out`` (length p).

    A plain function of arrays and scalars (see the module docstring for the codes).
    """
    for i in range(codes.shape[0]):
        out[i] = term_value(codes, params, i, position, velocity, input)
    return out


@njit(cache=True, inline="always")
def acceleration(theta, codes, params, x, v, u, work):
    """``theta . phi(x, v, u)``, term by term.

    The same products and sums as :func:`evaluate_regressor` followed by the dot product, without
    writing the terms to memory (about 40 % faster inside :func:`rk4_hold`); ``work`` (scratch of
    length p) is no longer written and is kept for the callers.
    """
    acc = 0.0
    for i in range(theta.shape[0]):
        # (4): x'' = sum_i theta_i phi_i(x, v, u)
        acc += theta[i] * term_value(codes, params, i, x, v, u)
    return acc


@njit(cache=True, inline="always")
def rk4_hold(theta, codes, params, x, v, u, h, substeps, work):
    """Advance ``(x, v)`` by ``h`` with ``u`` held, ``substeps`` RK4 steps -> ``(x, v)``."""
    return rk4_hold_given(theta, codes, params, x, v, 0.0, False, u, h, substeps, work)


@njit(cache=True, inline="always")
def rk4_hold_from(theta, codes, params, x, v, a, u, h, substeps, work):
    """:func:`rk4_hold` given ``a = acceleration(x, v, u)``, its first stage (a caller that records the
    acceleration at the sample evaluates the model once less)."""
    return rk4_hold_given(theta, codes, params, x, v, a, True, u, h, substeps, work)


@njit(cache=True, inline="always")
def rk4_hold_given(theta, codes, params, x, v, a, known, u, h, substeps, work):
    """:func:`rk4_hold` (``known`` false) or :func:`rk4_hold_from` (``known`` true: ``a`` is the first stage's
    acceleration), as one function for a caller that does either.

    The four stages are one loop around one evaluation of the model: numba inlines :func:`acceleration` once
    per call site instead of four times (a quarter of the compiled code; the same operations in the same
    order, so bit-identical results).
    """
    dt = h / substeps
    for s in range(substeps):
        x0, v0 = x, v
        xs, vs = x, v
        sx, sv = 0.0, 0.0
        for stage in range(4):
            # k_stage = (v_s, theta . phi(x_s, v_s, u)); stage 0 at the substep's start
            if stage == 0 and s == 0 and known:
                kv = a
            else:
                kv = acceleration(theta, codes, params, xs, vs, u, work)
            kx = vs
            # the RK4 sum k1 + 2 k2 + 2 k3 + k4, in that order
            if stage == 0:
                sx, sv = kx, kv
            elif stage == 3:
                sx, sv = sx + kx, sv + kv
            else:
                sx, sv = sx + 2.0 * kx, sv + 2.0 * kv
            # the next stage's point: half steps from k1 and k2, a full step from k3
            if stage < 2:
                xs, vs = x0 + 0.5 * dt * kx, v0 + 0.5 * dt * kv
            else:
                xs, vs = x0 + dt * kx, v0 + dt * kv
        x = x0 + dt / 6.0 * sx
        v = v0 + dt / 6.0 * sv
    return x, v
