"""Compiled loops that the benchmark times: each on-line update alone over a record."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..estimators.kernels import gradient_step, information_step, proposed_step

__all__ = ["loop_information", "loop_gradient", "loop_proposed"]


@njit(cache=True)
def loop_information(Phi, Y, X, F, theta, d, c):
    """The exact hold step (RLS, and the proposed method's update) over every row."""
    p = theta.shape[0]
    S = np.zeros((p, p))
    L = np.zeros((p, p))
    for k in range(Y.shape[0]):
        information_step(X, F, theta, Phi[k], Y[k], d, c, S, L)
    return theta


@njit(cache=True)
def loop_gradient(Phi, Y, theta, gain, rho, step):
    for k in range(Y.shape[0]):
        gradient_step(theta, Phi[k], Y[k], gain, rho, step)
    return theta


@njit(cache=True)
def loop_proposed(x, v, a, u, r, rv, codes, params, pcfg, ccfg, theta, X, F):
    """The whole proposed identifier (estimation system, its PD, update) over a record."""
    p = theta.shape[0]
    ws = np.array([np.nan, np.nan, np.nan, np.nan, np.nan, 0.0, 0.0])
    dbuf = np.zeros((int(pcfg[9]) + 1, 5 + p))
    cmem = np.full(2, np.nan)
    phi = np.zeros(p)
    phi1 = np.zeros(p)
    S = np.zeros((p, p))
    L = np.zeros((p, p))
    work = np.empty(p)
    for k in range(x.shape[0]):
        proposed_step(ws, cmem, X, F, theta, phi, phi1, S, L, work, codes, params, pcfg, ccfg, dbuf,
                      x[k], v[k], a[k], u[k], r[k], rv[k])
    return theta
