"""Compiled record loops of the plant-regression methods (RLS, Kalman, the gradients): the stage and update per sample.

Plain functions of arrays and scalars, compiled lazily by numba and cached; with ``NUMBA_DISABLE_JIT=1`` they
run as ordinary Python.  :func:`regression_run` is exactly the loop of ``update`` that
``OnlineEstimator.run`` would make (``tests/test_compiled_run.py``): per sample, the data stage of
:mod:`servoid.estimators.regression` (:func:`stage_sample` is the Python ``DirectStage.__call__`` /
``FilterStage.__call__``, line for line) and the method's update kernel
(:func:`~servoid.estimators.kernels.information_step` for RLS, :func:`~servoid.estimators.kernels.kalman_step`
for Kalman, :func:`~servoid.estimators.kernels.gradient_step` for the gradients, with the normalised gradient's
running mean squares), recording what ``run`` records.

Stage arrays (one layout, :func:`stage_arrays` in the stage classes):

``counters`` (int64, 2)
    ``k`` (samples the filter has run, or, for the direct stage, samples seen) and ``seen`` (samples into
    the filter stage's delay line); the caller copies them from and back to the stage.
``sset`` (float64, 5)
    ``kind`` (0 direct, 1 filter), ``D``, ``needs_velocity``, ``warmup``, unused.
``gain, ms, gcount, gpar`` (the gradients)
    the diagonal gain, the running mean squares of ``phi``, the ``count`` of
    :func:`~servoid.estimators.online_kernels.normalized_gain` and ``rho, step, alpha`` (layout ``GP_*``).
``ostate, oset, ophi`` (RLS, Kalman)
    the friction-velocity observer (:mod:`servoid.estimators.observer_kernels`; ``oset[OB_ON] = 0``: the
    derivative source's velocity).
"""

from __future__ import annotations

import math

from .._jit import njit

from ..models.kernels import evaluate_regressor
from .kernels import INFO_FAILED, UPDATED, filter_stage_step, gradient_step, information_step, kalman_step
from .observer_kernels import OB_ON, discount_factor, observer_step
from .online_kernels import normalized_gain

__all__ = ["stage_sample", "regression_run", "discount_regression", "RLS", "KALMAN", "GRADIENT", "NORMALIZED", "SS_KIND", "SS_D",
           "SS_NEEDS_VELOCITY", "SS_WARMUP", "SS_SIZE", "GP_RHO", "GP_STEP", "GP_ALPHA", "GP_SIZE"]

#: ``sset`` layout.
SS_KIND, SS_D, SS_NEEDS_VELOCITY, SS_WARMUP = 0, 1, 2, 3
SS_SIZE = 5
#: The update of :func:`regression_run`.
RLS, KALMAN, GRADIENT, NORMALIZED = 0, 1, 2, 3
#: ``gpar`` layout.
GP_RHO, GP_STEP, GP_ALPHA = 0, 1, 2
GP_SIZE = 3


@njit(cache=True, inline="always")
def stage_sample(counters, sset, line, state, last, Ad, Bf, Bz, codes, params, mode, coef, raw, phi, r1, r2,
                 position, velocity, acceleration, input):
    """One sample of the data stage; writes ``phi`` and returns the target ``y`` (NaN: no regression yet)."""
    D = int(sset[SS_D])
    if sset[SS_KIND] == 0.0:
        # DirectStage: y = x'', phi1 = phi(x, x', u) at the instant the derivatives refer to
        k = counters[0]
        slot = k % (D + 1)
        line[slot, 0], line[slot, 1] = position, input
        k += 1
        counters[0] = k
        if k <= D or math.isnan(velocity) or math.isnan(acceleration):
            return math.nan
        old = (k - 1 - D) % (D + 1)
        evaluate_regressor(codes, params, line[old, 0], velocity, line[old, 1], phi)
        return acceleration
    # FilterStage: both sides through H(s), D samples behind with friction terms
    if D:
        seen = counters[1]
        slot = seen % (D + 1)
        line[slot, 0], line[slot, 1] = position, input
        seen += 1
        counters[1] = seen
        if seen <= D:
            return math.nan
        old = (seen - 1 - D) % (D + 1)
        position, input = line[old, 0], line[old, 1]
    needs_velocity = sset[SS_NEEDS_VELOCITY] != 0.0
    if needs_velocity and math.isnan(velocity):
        # the friction terms wait for the derivative source; the filters start with them
        counters[0] = 0
        return math.nan
    v = velocity if needs_velocity else 0.0
    y = filter_stage_step(state, last, Ad, Bf, Bz, codes, params, mode, coef, position, v, input, raw, phi, r1, r2,
                          1 if counters[0] > 0 else 0)
    counters[0] += 1
    return y if counters[0] > sset[SS_WARMUP] else math.nan


@njit(cache=True, inline="always")
def discount_regression(method, X, F, L, s):
    """Discount the regression's information by ``s`` (the observer's growing memory,
    :func:`~servoid.estimators.observer_kernels.discount_factor`): RLS ``X = s X``, ``F = s F`` and the factors'
    ``D = s D`` (the diagonal of ``L`` holds ``1 / D``), Kalman the covariance ``X = X / s``."""
    p = X.shape[0]
    if method == RLS:
        for i in range(p):
            for j in range(p):
                X[i, j] *= s
            F[i] *= s
        if L[0, 0] > 0.0:
            for i in range(p):
                L[i, i] /= s
    elif method == KALMAN:
        for i in range(p):
            for j in range(p):
                X[i, j] /= s


@njit(cache=True)
def regression_run(method, counters, sset, line, state, last, Ad, Bf, Bz, codes, params, mode, coef, raw, phi, r1,
                   r2, X, F, theta, d, c, S, L, Q, R, gain, ms, gcount, gpar, ostate, oset, ophi, x, v, a, u, start,
                   theta_out, error_out, phi_out, target_out):
    """Samples ``start, start + 1, ...`` through :func:`stage_sample` and the update (``method``: ``RLS`` the
    exact hold step (21)/(24) on ``X, F`` with ``d, c, S, L``; ``KALMAN`` the random-walk Kalman step on the
    covariance ``X`` with ``Q, R``, ``S`` and ``F`` its scratch; ``GRADIENT`` and ``NORMALIZED`` the gradient
    step with ``gain, ms, gcount, gpar``), recording what ``OnlineEstimator.run`` records.  With the observer
    on (``oset``), the stage reads the observer's velocity instead of ``v`` and the information is discounted
    after every sample by the observer's growing memory (:func:`discount_regression`).

    Returns ``(k, status, y)``: ``k = n`` when done; else RLS refused sample ``k``'s update
    (``INFO_FAILED``, nothing of the update changed, the observer's discount not applied: the caller counts the
    refusal, or raises on non-finite ``phi`` and ``y``, finishes the sample and calls again from ``k + 1``).
    """
    n = x.shape[0]
    observe = oset[OB_ON] != 0.0
    for k in range(start, n):
        vk = v[k]
        if observe:
            # the friction terms' velocity: the model observer on the current estimates
            vk = observer_step(ostate, x[k], u[k], theta, codes, params, oset, ophi)
        y = stage_sample(counters, sset, line, state, last, Ad, Bf, Bz, codes, params, mode, coef, raw, phi, r1, r2,
                         x[k], vk, a[k], u[k])
        e = math.nan
        if not math.isnan(y):
            if method == RLS:
                # equation error and exact hold step of (21)/(24) on the plant regressor
                e = information_step(X, F, theta, phi, y, d, c, S, L)
                if math.isnan(e):
                    return k, INFO_FAILED, y
            elif method == KALMAN:
                # predict-correct, Joseph form
                e = kalman_step(theta, X, phi, y, Q, R, S, F)
            else:
                if method == NORMALIZED:
                    # D = diag(1 / m) from the running mean squares of phi
                    normalized_gain(ms, gain, phi, gcount, gpar[GP_ALPHA])
                # theta += step gain phi e (/ (rho + phi^T gain phi) when normalised)
                e = gradient_step(theta, phi, y, gain, gpar[GP_RHO], gpar[GP_STEP])
        if observe:
            # the observer's growing memory: its earliest (worst) velocities fade
            s = discount_factor(ostate, oset)
            if s != 1.0:
                discount_regression(method, X, F, L, s)
        for i in range(theta.shape[0]):
            theta_out[k, i] = theta[i]
        error_out[k] = e
        if not math.isnan(e):
            for i in range(phi.shape[0]):
                phi_out[k, i] = phi[i]
            target_out[k] = y
    return n, UPDATED, math.nan
