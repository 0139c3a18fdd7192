"""Compiled kernels of the on-line estimators (numba, compiled lazily, cached).

Plain functions of arrays and scalars; see :mod:`servoid.estimators.information` for
the derivation of the exact hold step.
"""

from __future__ import annotations

from numba import njit

__all__ = ["information_step"]


@njit(cache=True)
def information_step(P, theta, phi, y, d, c, g):
    """One exact hold step of the information form, in place; returns the residual.

    Parameters
    ----------
    P : (p, p) float array, symmetric positive definite, updated in place.
    theta : (p,) float array, updated in place.
    phi : (p,) regressor held over the step.
    y : float, target held over the step (``theta . phi`` should match it).
    d, c : floats from :func:`forgetting_constants`.
    g : (p,) scratch array.
    """
    p = theta.shape[0]
    # g = P phi
    s = 0.0
    resid = y
    for i in range(p):
        acc = 0.0
        for j in range(p):
            acc += P[i, j] * phi[j]
        g[i] = acc
        s += phi[i] * acc
        resid -= phi[i] * theta[i]
    # denominator rho + phi^T P phi, rho = d / c
    den = d / c + s
    # (24)/(48): theta += g * resid / den
    for i in range(p):
        theta[i] += g[i] * (resid / den)
    # (21): P = (P - g g^T / den) / d, upper triangle then mirror
    for i in range(p):
        for j in range(i, p):
            v = (P[i, j] - g[i] * g[j] / den) / d
            P[i, j] = v
            P[j, i] = v
    return resid
