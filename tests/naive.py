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
            # a product: the function times the signal's power - 1
            out.append(coef * FUNCS[func](scale * sig[s]) * sig[s] ** (power - 1))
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


def observer_substeps(theta, codes, params, x, v, wo, h, step_rho=1.0, most=64):
    """The observer's RK4 substeps for one sample: ceil(h rho / step_rho) in [1, most], rho a bound of the
    largest |eigenvalue| of the field's Jacobian [[-l1, 1], [a_x - l2, a_v]] from the terms' slope bounds."""
    slope = {0: 0.0, 1: 0.0}
    sup = {1: 1.0, 2: 1.0, 3: 1.0, 4: 1.0, 6: np.pi / 2}       # sup |f| of sin, cos, tanh, sign, atan
    for (signal, power, func), (scale, coef), th in zip(codes, params, theta):
        if signal not in (0, 1) or (func == 4 and power == 1):   # input, constant, sign: no slope counted
            continue
        z = abs(x) if signal == 0 else abs(v)
        if func == 0:
            d = power * z ** (power - 1)
        else:
            # z^k f(scale z): k z^(k-1) sup|f| + z^k |scale| sup|f'| (sign: no slope of its own)
            k = power - 1
            top = abs(scale) * z if func == 5 else sup[func]
            d = (k * z ** (k - 1) * top if k else 0.0) + z ** k * (0.0 if func == 4 else abs(scale))
        slope[signal] += abs(th * coef) * d
    l1, l2 = 2 * wo, wo * wo
    tr, det = l1 + slope[1], l2 + slope[0] + l1 * slope[1]
    rho = tr / 2 + np.sqrt(tr * tr / 4 + det)
    return int(min(max(np.ceil(h * rho / step_rho), 1), most))


def observer_step(state, y0, y1, u, theta, codes, params, h, wo, substeps=None):
    """One sample of the friction-velocity observer from sample k-1 (state (x, v), position y0, input u held)
    to sample k (position y1), the position linear in between, in equal RK4 substeps (default: the rule of
    observer_substeps): x' = v + 2 wo (y - x), v' = theta . phi(x, v, u) + wo^2 (y - x)."""

    def f(z, y):
        e = y - z[0]
        return np.array([z[1] + 2 * wo * e, theta @ regressor(codes, params, z[0], z[1], u) + wo * wo * e])

    z = np.array(state, dtype=float)
    n = substeps or observer_substeps(theta, codes, params, z[0], z[1], wo, h)
    hs = h / n
    ends = np.linspace(y0, y1, n + 1)
    for ya, yb in zip(ends[:-1], ends[1:]):
        ym = (ya + yb) / 2
        k1 = f(z, ya)
        k2 = f(z + hs / 2 * k1, ym)
        k3 = f(z + hs / 2 * k2, ym)
        k4 = f(z + hs * k3, yb)
        z = z + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z
