"""Compiled loops that the benchmark times: each on-line update alone over a record."""

from __future__ import annotations

import numpy as np
from .._jit import njit

from ..estimators.kernels import (
    PC_DELAY,
    gradient_step,
    information_step,
    new_delay_line_jit,
    new_proposed_state_jit,
    proposed_step,
)

__all__ = ["loop_information", "loop_gradient", "loop_proposed"]


@njit(cache=True)
def loop_information(Phi, Y, X, F, theta, d, c):
    """The exact hold step (RLS, and the proposed method's update) over every row."""
    p = theta.shape[0]
    S = np.zeros((p, p))
    L = np.zeros((p, p))   # the kept L D L^T factors of X; L[0, 0] = 0: factorised at the first step
    for k in range(Y.shape[0]):
        information_step(X, F, theta, Phi[k], Y[k], d, c, S, L)
    return theta


@njit(cache=True)
def loop_gradient(Phi, Y, theta, gain, rho, step):
    for k in range(Y.shape[0]):
        gradient_step(theta, Phi[k], Y[k], gain, rho, step)
    return theta


@njit(cache=True)
def loop_proposed(x, v, a, u, r, rv, codes, params, settings, ccfg, theta, X, F):
    """The whole proposed identifier (estimation system, its PD, update) over a record."""
    p = theta.shape[0]
    state = new_proposed_state_jit()
    delay_line = new_delay_line_jit(int(settings[PC_DELAY]), p)
    controller_memory = np.full(2, np.nan)
    phi = np.zeros(p)
    phi1 = np.zeros(p)
    S = np.zeros((p, p))
    L = np.zeros((p, p))   # the kept L D L^T factors of X, factorised at the first update
    work = np.empty(p)
    for k in range(x.shape[0]):
        proposed_step(state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings, ccfg,
                      delay_line, x[k], v[k], a[k], u[k], r[k], rv[k])
    return theta
