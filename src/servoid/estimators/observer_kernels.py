"""Compiled kernels of the friction-velocity observer of the plant-regression methods (RLS, Kalman).

Plain functions of arrays and scalars, compiled lazily by numba and cached; with ``NUMBA_DISABLE_JIT=1`` they
run as ordinary Python.  The readable twin is ``tests/naive.py: observer_step``; the Python class is
:class:`servoid.estimators.observer.VelocityObserver`.

Arrays:

``ostate`` (float64, :data:`OS_SIZE`)
    ``x_hat, v_hat`` (the observer's position and velocity), ``y_prev, u_prev`` (the previous sample's
    position and input), ``k`` (samples seen), unused.
``oset`` (float64, :data:`OB_SIZE`)
    ``on`` (1: the observer runs), ``h`` (sample time), ``l1, l2`` (the correction gains, ``2 w_o`` and
    ``w_o^2``), ``alpha`` (the regression's memory exponent: past data weighted ``(s / t)^alpha``; 0: off),
    ``t_min`` (s, the least ``t`` of the discount's rate ``alpha / t``).
"""

from __future__ import annotations

import math

from .._jit import njit

from ..models.kernels import evaluate_regressor

__all__ = ["observer_step", "discount_factor", "observer_field", "OS_X", "OS_V", "OS_Y", "OS_U", "OS_K",
           "OS_SIZE", "OB_ON", "OB_H", "OB_L1", "OB_L2", "OB_ALPHA", "OB_TMIN", "OB_SIZE"]

#: ``ostate`` layout.
OS_X, OS_V, OS_Y, OS_U, OS_K = 0, 1, 2, 3, 4
OS_SIZE = 6
#: ``oset`` layout.
OB_ON, OB_H, OB_L1, OB_L2, OB_ALPHA, OB_TMIN = 0, 1, 2, 3, 4, 5
OB_SIZE = 6


@njit(cache=True)
def observer_field(x, v, y, u, theta, codes, params, l1, l2, phi):
    """The observer's vector field ``(x' , v')`` at ``(x, v)`` for the measured position ``y`` and input ``u``:
    ``x' = v + l1 (y - x)``, ``v' = theta . phi(x, v, u) + l2 (y - x)``."""
    evaluate_regressor(codes, params, x, v, u, phi)
    a = 0.0
    for i in range(theta.shape[0]):
        a += theta[i] * phi[i]
    e = y - x
    return v + l1 * e, a + l2 * e


@njit(cache=True)
def observer_step(ostate, position, input, theta, codes, params, oset, phi):
    r"""One sample of the model-based velocity observer; returns its velocity at this sample.

    .. math::

        \hat x' = \hat v + l_1 (y - \hat x), \qquad
        \hat v' = \hat\theta \cdot \phi(\hat x, \hat v, u) + l_2 (y - \hat x),
        \qquad l_1 = 2 w_o, \; l_2 = w_o^2,

    the model with the current estimates ``theta`` (the plant regression ``x'' = theta . phi``) corrected by
    the measured position: where the model is right, the estimation error decays with the double pole
    ``-w_o`` and the velocity's noise is the position's filtered by ``(2 w_o s^2 + w_o^2 s) / (s + w_o)^2``.
    One RK4 step from the previous sample to this one, the input held (the plant sees it held) and the
    position linear between the two samples.  The first sample (or a non-finite state: estimates that made
    the model diverge) starts the observer at the measured position, at rest.  A non-finite position
    returns NaN and leaves the state as it was.
    """
    if not math.isfinite(position):
        return math.nan
    ostate[OS_K] += 1.0
    if ostate[OS_K] <= 1.0 or not (math.isfinite(ostate[OS_X]) and math.isfinite(ostate[OS_V])):
        ostate[OS_X], ostate[OS_V] = position, 0.0
        ostate[OS_Y], ostate[OS_U] = position, input
        return 0.0
    h, l1, l2 = oset[OB_H], oset[OB_L1], oset[OB_L2]
    x, v = ostate[OS_X], ostate[OS_V]
    y0, u = ostate[OS_Y], ostate[OS_U]
    ym = 0.5 * (y0 + position)
    # RK4 over [t_{k-1}, t_k]: u held, y linear from y_{k-1} to y_k
    k1x, k1v = observer_field(x, v, y0, u, theta, codes, params, l1, l2, phi)
    k2x, k2v = observer_field(x + 0.5 * h * k1x, v + 0.5 * h * k1v, ym, u, theta, codes, params, l1, l2, phi)
    k3x, k3v = observer_field(x + 0.5 * h * k2x, v + 0.5 * h * k2v, ym, u, theta, codes, params, l1, l2, phi)
    k4x, k4v = observer_field(x + h * k3x, v + h * k3v, position, u, theta, codes, params, l1, l2, phi)
    x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    if not (math.isfinite(x) and math.isfinite(v)):
        # the estimates made the model diverge: start again at the measured position, at rest
        x, v = position, 0.0
    ostate[OS_X], ostate[OS_V] = x, v
    ostate[OS_Y], ostate[OS_U] = position, input
    return v


@njit(cache=True)
def discount_factor(ostate, oset):
    r"""The factor ``s = exp(-alpha h / max(t, t_min))`` by which the regression's information is discounted after
    this sample (``t = k h``, the time the observer has run; after a change's roll-back it runs on: restarting
    it there, so that the first post-change data fade too, made rls's re-convergence worse, zoo load-change seed
    5: median worst error after 2 s 4.3 -> 8.5 %): a forgetting at the rate ``alpha / t``, which weighs
    a sample taken at time ``tau`` by ``(tau / t)^alpha`` at time ``t``.  The observer's model improves as the
    estimates do, so its earliest velocities (on estimates off by up to 50 %) are the worst; they fade instead of
    staying in the information for good.  1 when ``alpha = 0``."""
    alpha = oset[OB_ALPHA]
    if alpha == 0.0:
        return 1.0
    h = oset[OB_H]
    t = ostate[OS_K] * h
    if t < oset[OB_TMIN]:
        t = oset[OB_TMIN]
    return math.exp(-alpha * h / t)
