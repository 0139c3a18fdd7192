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

__all__ = ["observer_step", "observer_substeps", "discount_factor", "observer_field", "OS_X", "OS_V", "OS_Y", "OS_U",
           "OS_K", "OS_SIZE", "OB_ON", "OB_H", "OB_L1", "OB_L2", "OB_ALPHA", "OB_TMIN", "OB_SIZE", "STEP_RHO",
           "MAX_SUBSTEPS"]

#: ``ostate`` layout.
OS_X, OS_V, OS_Y, OS_U, OS_K = 0, 1, 2, 3, 4
OS_SIZE = 6
#: ``oset`` layout.
OB_ON, OB_H, OB_L1, OB_L2, OB_ALPHA, OB_TMIN = 0, 1, 2, 3, 4, 5
OB_SIZE = 6
#: The largest ``h rho`` of one RK4 substep, ``rho`` a bound of the observer's fastest mode (RK4 is stable on the
#: negative real axis up to 2.785; at 1 its fast mode is damped within 2 % of the exact ``e^-1``).
STEP_RHO = 1.0
#: At most this many substeps per sample (estimates far off can make the model's friction arbitrarily stiff).
MAX_SUBSTEPS = 64


@njit(cache=True, inline="always")
def observer_field(x, v, y, u, theta, codes, params, l1, l2, phi):
    """The observer's vector field ``(x' , v')`` at ``(x, v)`` for the measured position ``y`` and input ``u``:
    ``x' = v + l1 (y - x)``, ``v' = theta . phi(x, v, u) + l2 (y - x)``."""
    evaluate_regressor(codes, params, x, v, u, phi)
    a = 0.0
    for i in range(theta.shape[0]):
        a += theta[i] * phi[i]
    e = y - x
    return v + l1 * e, a + l2 * e


@njit(cache=True, inline="always")
def observer_substeps(theta, codes, params, x, v, l1, l2, h):
    r"""RK4 substeps for one sample of the observer: ``ceil(h rho / STEP_RHO)``, at least 1, at most
    :data:`MAX_SUBSTEPS`, with ``rho`` a bound of the largest eigenvalue's magnitude of the field's Jacobian at
    ``(x, v)``:

    .. math::

        J = \begin{pmatrix} -l_1 & 1 \\ a_x - l_2 & a_v \end{pmatrix}, \qquad
        \rho = |T| / 2 + \sqrt{|T|^2 / 4 + |D|}, \quad |T| \le l_1 + s_v, \quad |D| \le l_2 + s_x + l_1 s_v,

    ``s_v, s_x`` bounds of ``|d (theta . phi) / dv|`` and ``|d (theta . phi) / dx|``: ``|theta_i coef_i scale_i|`` for
    a term ``f(scale z)`` with ``|f'| <= 1`` (sin, cos, tanh, atan, abs), ``|theta_i coef_i| n |z|^(n-1)`` for
    ``z^n``, ``|theta_i coef_i| (k |z|^(k-1) sup|f| + |z|^k |scale| sup|f'|)`` for a product ``z^k f(scale z)``
    (``sup|f|`` 1, ``pi / 2`` for atan, ``|scale z|`` for abs); ``sign`` (a jump, no slope) counts 0.  A sharp friction term ``fc tanh(k v)`` makes ``s_v = fc k``:
    at a low sample rate one step of ``h`` would leave RK4's stability region (``h fc k > 2.785``; a zoo plant at
    200 Hz: ``h fc k = 3.2`` with the true parameters, 22 with early estimates).
    """
    sv = 0.0
    sx = 0.0
    for i in range(theta.shape[0]):
        s = codes[i, 0]
        if s != 0 and s != 1:
            continue
        func = codes[i, 2]
        if func == 4 and codes[i, 1] == 1:
            continue
        c = abs(theta[i] * params[i, 1])
        n = codes[i, 1]
        z = abs(x) if s == 0 else abs(v)
        if func == 0:
            slope = c * n * z ** (n - 1) if n > 1 else c
        elif n == 1:
            slope = c * abs(params[i, 0])
        else:
            # a product z^k f(scale z), k = n - 1: |d/dz| <= k |z|^(k-1) |f| + |z|^k |scale| sup|f'| at the state
            k = n - 1
            sc = abs(params[i, 0])
            top = sc * z if func == 5 else (0.5 * math.pi if func == 6 else 1.0)
            slope = c * (k * z ** (k - 1) * top + z ** k * (0.0 if func == 4 else sc))
        if s == 0:
            sx += slope
        else:
            sv += slope
    tr = l1 + sv
    det = l2 + sx + l1 * sv
    rho = 0.5 * tr + math.sqrt(0.25 * tr * tr + det)
    m = h * rho / STEP_RHO
    if not m > 1.0:
        return 1
    if not m < MAX_SUBSTEPS:
        return MAX_SUBSTEPS
    return int(math.ceil(m))


@njit(cache=True, inline="always")
def observer_step(ostate, position, input, theta, codes, params, oset, phi):
    r"""One sample of the model-based velocity observer; returns its velocity at this sample.

    .. math::

        \hat x' = \hat v + l_1 (y - \hat x), \qquad
        \hat v' = \hat\theta \cdot \phi(\hat x, \hat v, u) + l_2 (y - \hat x),
        \qquad l_1 = 2 w_o, \; l_2 = w_o^2,

    the model with the current estimates ``theta`` (the plant regression ``x'' = theta . phi``) corrected by
    the measured position: where the model is right, the estimation error decays with the double pole
    ``-w_o`` and the velocity's noise is the position's filtered by ``(2 w_o s^2 + w_o^2 s) / (s + w_o)^2``.
    RK4 from the previous sample to this one, the input held (the plant sees it held) and the position linear
    between the two samples, in :func:`observer_substeps` equal substeps (one wherever ``h rho <= 1``, as at
    1 kHz on the zoo's plants).  The first sample (or a non-finite state: estimates that made the model diverge)
    starts the observer at the measured position, at rest.  A non-finite position returns NaN and leaves the
    state as it was.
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
    n = observer_substeps(theta, codes, params, x, v, l1, l2, h)
    hs = h / n
    ya = y0
    for j in range(n):
        # the position at the substep's ends, linear from y_{k-1} to y_k (the sample's own ends exactly)
        yb = position if j == n - 1 else y0 + (position - y0) * ((j + 1) / n)
        ym = 0.5 * (ya + yb)
        # RK4 over the substep: u held
        k1x, k1v = observer_field(x, v, ya, u, theta, codes, params, l1, l2, phi)
        k2x, k2v = observer_field(x + 0.5 * hs * k1x, v + 0.5 * hs * k1v, ym, u, theta, codes, params, l1, l2, phi)
        k3x, k3v = observer_field(x + 0.5 * hs * k2x, v + 0.5 * hs * k2v, ym, u, theta, codes, params, l1, l2, phi)
        k4x, k4v = observer_field(x + hs * k3x, v + hs * k3v, yb, u, theta, codes, params, l1, l2, phi)
        x += hs / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        v += hs / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        ya = yb
    if not (math.isfinite(x) and math.isfinite(v)):
        # the estimates made the model diverge: start again at the measured position, at rest
        x, v = position, 0.0
    ostate[OS_X], ostate[OS_V] = x, v
    ostate[OS_Y], ostate[OS_U] = position, input
    return v


@njit(cache=True, inline="always")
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
