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

__all__ = ["term_value", "evaluate_regressor", "acceleration", "rk4_hold", "rk4_hold_from"]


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
    return rk4_hold_from(theta, codes, params, x, v, acceleration(theta, codes, params, x, v, u, work), u, h,
                         substeps, work)


@njit(cache=True, inline="always")
def rk4_hold_from(theta, codes, params, x, v, a, u, h, substeps, work):
    """:func:`rk4_hold` given ``a = acceleration(x, v, u)``, its first stage (a caller that records the
    acceleration at the sample evaluates the model once less)."""
    dt = h / substeps
    for s in range(substeps):
        k1x, k1v = v, (a if s == 0 else acceleration(theta, codes, params, x, v, u, work))
        x2, v2 = x + 0.5 * dt * k1x, v + 0.5 * dt * k1v
        k2x, k2v = v2, acceleration(theta, codes, params, x2, v2, u, work)
        x3, v3 = x + 0.5 * dt * k2x, v + 0.5 * dt * k2v
        k3x, k3v = v3, acceleration(theta, codes, params, x3, v3, u, work)
        x4, v4 = x + dt * k3x, v + dt * k3v
        k4x, k4v = v4, acceleration(theta, codes, params, x4, v4, u, work)
        x = x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        v = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return x, v


