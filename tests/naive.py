"""Slow, obviously correct numpy twins of the compiled kernels.

Each kernel in ``servoid.*.kernels`` must agree with its twin here.
"""

from __future__ import annotations

import numpy as np

FUNCS = {1: np.sin, 2: np.cos, 3: np.tanh, 4: np.sign, 5: np.abs, 6: np.arctan}


def regressor(codes, params, x, v, u):
    """phi(x, v, u) written out term by term."""
    sig = {0: x, 1: v, 2: u}
    out = []
    for (s, power, func), (scale, coef) in zip(codes, params):
        if s < 0:
            out.append(coef)
        elif func == 0:
            out.append(coef * sig[s] ** power)
        else:
            out.append(coef * FUNCS[func](scale * sig[s]))
    return np.array(out, dtype=float)


def rk4_hold(theta, codes, params, x, v, u, h, substeps):
    """Classical RK4 on the state vector y = (x, v) with u held."""

    def f(y):
        return np.array([y[1], theta @ regressor(codes, params, y[0], y[1], u)])

    y = np.array([x, v], dtype=float)
    dt = h / substeps
    for _ in range(substeps):
        k1 = f(y)
        k2 = f(y + dt / 2 * k1)
        k3 = f(y + dt / 2 * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y[0], y[1]


def information_step(X, F, phi, y, d, c):
    """Exact hold step in information form with numpy: returns (X_new, F_new, theta_new)."""
    Xn = d * X + c * np.outer(phi, phi)
    Fn = d * F + c * phi * y
    return Xn, Fn, np.linalg.solve(Xn, Fn)


def covariance_step(P, theta, phi, y, d, c):
    """The same step in the recursive covariance form (21)/(24), Sherman-Morrison."""
    g = P @ phi
    den = d / c + phi @ g
    return (P - np.outer(g, g) / den) / d, theta + g * (y - phi @ theta) / den


def observer_step(state, y0, y1, u, theta, codes, params, h, wo):
    """One RK4 step of the friction-velocity observer from sample k-1 (state (x, v), position y0, input u held)
    to sample k (position y1), the position linear in between:
    x' = v + 2 wo (y - x), v' = theta . phi(x, v, u) + wo^2 (y - x)."""

    def f(z, y):
        e = y - z[0]
        return np.array([z[1] + 2 * wo * e, theta @ regressor(codes, params, z[0], z[1], u) + wo * wo * e])

    z = np.array(state, dtype=float)
    ym = (y0 + y1) / 2
    k1 = f(z, y0)
    k2 = f(z + h / 2 * k1, ym)
    k3 = f(z + h / 2 * k2, ym)
    k4 = f(z + h * k3, y1)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
