"""Compiled kernels of the on-line estimators (numba, compiled lazily, cached).

Plain functions of arrays and scalars; see :mod:`servoid.estimators.information` for
the derivation of the exact hold step.
"""

from __future__ import annotations

import math

from numba import njit

from ..models.kernels import evaluate_regressor

__all__ = ["information_step", "filter_stage_step", "gradient_step"]


@njit(cache=True)
def information_step(X, F, theta, phi, y, d, c, S, L):
    """One exact hold step of the information form, in place; returns the residual.

    ``X`` (p, p) information matrix P^-1, ``F`` (p,) information vector, ``theta`` (p,)
    estimates ``X^-1 F``, ``phi`` (p,) regressor and ``y`` target held over the step,
    ``d, c`` from ``forgetting_constants``, ``S`` and ``L`` (p, p) scratch.
    Returns ``y - phi . theta`` before the step, or NaN with nothing changed when the
    new ``X`` would not be numerically positive definite (or the data are not finite).
    """
    p = theta.shape[0]
    resid = y
    for i in range(p):
        resid -= phi[i] * theta[i]
    if not math.isfinite(resid):
        return math.nan
    # (51)/(19): S = d X + c phi phi^T, computed on the upper triangle and mirrored
    for i in range(p):
        for j in range(i, p):
            v = d * X[i, j] + c * phi[i] * phi[j]
            S[i, j] = v
            S[j, i] = v
    # Cholesky S = L L^T
    for j in range(p):
        s = S[j, j]
        for m in range(j):
            s -= L[j, m] * L[j, m]
        if not s > 0.0:
            return math.nan
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, p):
            s = S[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            L[i, j] = s / L[j, j]
    # accept the step: X = S, and (22): F = d F + c phi y
    for i in range(p):
        F[i] = d * F[i] + c * phi[i] * y
        for j in range(p):
            X[i, j] = S[i, j]
    # (22): theta = X^-1 F, forward then back substitution
    for i in range(p):
        s = F[i]
        for m in range(i):
            s -= L[i, m] * theta[m]
        theta[i] = s / L[i, i]
    for i in range(p - 1, -1, -1):
        s = theta[i]
        for m in range(i + 1, p):
            s -= L[m, i] * theta[m]
        theta[i] = s / L[i, i]
    return resid


@njit(cache=True)
def filter_stage_step(state, last, Ad, Bd, codes, params, mode, coef, position, input, raw, phi, r1, r2):
    """One sample of the state-variable filter stage; writes ``phi`` and returns the target.

    ``state[0]`` filters the position, ``state[1 + i]`` term ``i``.  Outputs are read at
    the sample (before the states advance), then each channel advances with its
    sampled input held: ``z(k+1) = Ad z(k) + Bd in(k)``.  The target uses the mean
    of the held position's left and right values at the sample (``last[0]`` holds
    the previous sample), where ``s^2 H`` of a staircase jumps.
    """
    p = phi.shape[0]
    z0, z1 = state[0, 0], state[0, 1]
    # target y = s^2 H[x] = r2 (x - z) - r1 z', x the mean of its two held values
    y = r2 * (0.5 * (position + last[0]) - z0) - r1 * z1
    last[0] = position
    # terms that need a velocity use the filter's velocity s H[x]
    evaluate_regressor(codes, params, position, z1, input, raw)
    for i in range(p):
        if mode[i] == 0:
            # H[c x] = c z
            phi[i] = coef[i] * z0
        elif mode[i] == 1:
            # H[c x'] = c z'
            phi[i] = coef[i] * z1
        else:
            # H[phi_i] from the filtered samples of the term
            phi[i] = state[1 + i, 0]
    # advance every channel with its input held over the sample
    a0 = Ad[0, 0] * z0 + Ad[0, 1] * z1 + Bd[0] * position
    a1 = Ad[1, 0] * z0 + Ad[1, 1] * z1 + Bd[1] * position
    state[0, 0], state[0, 1] = a0, a1
    for i in range(p):
        s0, s1 = state[1 + i, 0], state[1 + i, 1]
        state[1 + i, 0] = Ad[0, 0] * s0 + Ad[0, 1] * s1 + Bd[0] * raw[i]
        state[1 + i, 1] = Ad[1, 0] * s0 + Ad[1, 1] * s1 + Bd[1] * raw[i]
    return y


@njit(cache=True)
def gradient_step(theta, phi, y, gain, rho, step):
    """Gradient step with a diagonal gain; returns the equation error ``e``.

    ``rho < 0``:  ``theta_i += step gain_i phi_i e``;
    ``rho >= 0``: ``theta_i += step gain_i phi_i e / (rho + sum_j gain_j phi_j^2)``.
    """
    e = y
    nrm = 0.0
    for i in range(theta.shape[0]):
        e -= phi[i] * theta[i]
        nrm += gain[i] * phi[i] * phi[i]
    # e = y - phi . theta; the normalised form divides by rho + phi^T diag(gain) phi
    scale = step if rho < 0.0 else step / (rho + nrm)
    for i in range(theta.shape[0]):
        theta[i] += scale * gain[i] * e * phi[i]
    return e
