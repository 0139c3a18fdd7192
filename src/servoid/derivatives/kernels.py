"""Compiled per-sample kernels of the resetting algebraic differentiator (53)-(56).

Plain functions of arrays and scalars, compiled lazily by numba (``cache=True``).
See :mod:`servoid.derivatives.algebraic` for the derivation; the numpy twin the tests
compare against is ``tests/naive.py``.
"""

from __future__ import annotations

import math

from .._jit import njit

#: Number of samples of the causal interpolation stencil (degree 5 + 1).
STENCIL = 6
#: Number of running moments per resetting estimator (j = 0..4).
_N_MOMENTS = 5
#: Index of the sample at which the first estimator is first reset.
_FIRST_RESET = STENCIL - 1
#: Boundary coefficient of x(t) in (53).
BOUNDARY_V = 30.0
#: Boundary coefficient of x(t) in (54).
BOUNDARY_A_X = -300.0
#: Boundary coefficient of v(t) in (54).
BOUNDARY_A_V = 24.0



@njit(cache=True, inline="always")
def _push_sample(buf, x):
    """Shift the stencil buffer so that ``buf[i] = x_{k-i}`` with ``x_k = x``."""
    for i in range(STENCIL - 1, 0, -1):
        buf[i] = buf[i - 1]
    buf[0] = x


@njit(cache=True, inline="always")
def _interval_integrals(q, buf, weights):
    r"""The newest interval's integrals of the interpolant, once for both estimators.

    ``q[m] = sum_i W[m, i] (x_{k-i} - x_k)`` :math:`= \int_{0}^{1} u^m\,(p(u) - x_k)\,du` (the interval in sample
    units, :math:`p` the degree-5 causal interpolant of the six samples in ``buf``), about the newest sample
    ``x_k = buf[0]``: the differences stay as small as the motion over the stencil, so that nothing is lost to
    the position's magnitude.
    """
    c = buf[0]
    for m in range(_N_MOMENTS):
        acc = 0.0
        for i in range(1, STENCIL):
            # q_m = sum_i W[m, i] (x_{k-i} - x_k)   (exact integral of u^m (p - x_k); the i = 0 term is zero)
            acc += weights[m, i] * (buf[i] - c)
        q[m] = acc


@njit(cache=True, inline="always")
def _moments_step(moments, q, c, x_r, n, sums):
    r"""Add the newest interval to the running moments of one estimator.

    Adds :math:`\int_{n-1}^{n} s^j\,(p(s) - x_r)\,ds` to ``moments[j]`` (sample units) from the interval's
    integrals about ``c = x_k`` (:func:`_interval_integrals`): :math:`q'_m = q_m + (c - x_r)\,\sigma_m`,
    :math:`\sigma_m = \sum_i W[m, i] = \int_0^1 u^m du` (the interpolant reproduces constants), then the
    expansion of :math:`(s_{k-1} + u)^j` by the binomial theorem.

    Parameters
    ----------
    moments : ndarray, shape (5,)
        Running moments :math:`M_j`, updated in place.
    q : ndarray, shape (5,)
        The interval's integrals about ``c``.
    c, x_r : float
        The newest position, and the position at the estimator's reset instant.
    n : int
        Age of the estimator after this sample (``n >= 1``): the interval is :math:`s \in [n-1, n]`.
    sums : ndarray, shape (5,)
        :data:`INTERPOLATION_SUMS`, the row sums of the weights.
    """
    d = c - x_r
    q0 = q[0] + d * sums[0]
    q1 = q[1] + d * sums[1]
    q2 = q[2] + d * sums[2]
    q3 = q[3] + d * sums[3]
    q4 = q[4] + d * sums[4]
    s = float(n - 1)
    s2 = s * s
    s3 = s2 * s
    # Delta M_j = sum_m C(j, m) s_{k-1}^{j-m} q'_m
    moments[0] += q0
    moments[1] += q1 + s * q0
    moments[2] += q2 + 2.0 * s * q1 + s2 * q0
    moments[3] += q3 + 3.0 * s * q2 + 3.0 * s2 * q1 + s3 * q0
    moments[4] += q4 + 4.0 * s * q3 + 6.0 * s2 * q2 + 4.0 * s3 * q1 + s3 * s * q0


@njit(cache=True, inline="always")
def _estimate(moments, x_tilde, n, kernel_v, kernel_a):
    r"""Velocity and acceleration of one resetting estimator, in sample units.

    Parameters
    ----------
    moments : ndarray, shape (5,)
        Moments :math:`M_j = \int_0^n s^j (x - x_r) ds` (sample units).
    x_tilde : float
        :math:`x(t) - x_r`.
    n : int
        Age :math:`\tau` in samples (``n >= 1``).
    kernel_v, kernel_a : ndarray, shape (5,)
        :data:`KERNEL_V` and :data:`KERNEL_A`.

    Returns
    -------
    v, a : float
        Estimates per sample and per sample squared; multiply by ``1/dt`` and
        ``1/dt**2`` for physical units.
    """
    tau = float(n)
    sv = 0.0
    sa = 0.0
    scale = tau
    for j in range(_N_MOMENTS):
        # mu_j = M_j / tau^(j+1)
        mu = moments[j] / scale
        scale *= tau
        # (53) kernel part: sum_j k_j mu_j
        sv += kernel_v[j] * mu
        # (54) kernel part: sum_j l_j mu_j
        sa += kernel_a[j] * mu
    # (53): v = [sum_j k_j mu_j + 30 x(t)] / tau
    v = (sv + BOUNDARY_V * x_tilde) / tau
    # (54): a = [sum_j l_j mu_j - 300 x(t) + 24 tau v] / tau^2
    a = (sa + BOUNDARY_A_X * x_tilde + BOUNDARY_A_V * tau * v) / (tau * tau)
    return v, a


@njit(cache=True, inline="always")
def _estimator_step(moments, q, c, state_xr, age, idx, sums):
    """Advance estimator ``idx`` by one sample (``age[idx] >= 0``, no reset), from the newest interval's integrals
    ``q`` about ``c`` (:func:`_interval_integrals`)."""
    age[idx] += 1
    _moments_step(moments[idx], q, c, state_xr[idx], age[idx], sums)


@njit(cache=True, inline="always")
def _reset_estimator(moments, state_xr, age, idx, x):
    """Reset estimator ``idx`` at the newest sample ``x`` (eq. (55) reset)."""
    for j in range(_N_MOMENTS):
        moments[idx, j] = 0.0
    state_xr[idx] = x
    age[idx] = 0


@njit(cache=True, inline="always")
def _switched_step(x, k, half, buf, moments, q, state_xr, age, weights, sums, kernel_v, kernel_a):
    """One sample of the switched pair of resetting estimators, eqs. (55)-(56).

    Parameters
    ----------
    x : float
        Newest position sample (index ``k``).
    k : int
        Index of the newest sample since :meth:`reset` (0-based).
    half : int
        Half window in samples.
    buf, moments, q, state_xr, age : ndarray
        State, updated in place (``age[i] == -1``: estimator not started).

    Returns
    -------
    v, a : float
        Estimates in sample units, ``nan`` before sample ``5 + half``.
    """
    _push_sample(buf, x)
    v = math.nan
    a = math.nan
    if k < _FIRST_RESET:
        return v, a
    # the newest interval's integrals, shared by both estimators
    _interval_integrals(q, buf, weights)
    for idx in range(2):
        start = _FIRST_RESET + idx * half
        if age[idx] < 0:
            if k == start:
                _reset_estimator(moments, state_xr, age, idx, x)
        elif age[idx] + 1 == 2 * half:
            # (55): reset every window = 2 half samples
            _reset_estimator(moments, state_xr, age, idx, x)
        else:
            _estimator_step(moments, q, x, state_xr, age, idx, sums)
    for idx in range(2):
        # (56): output from the estimator whose age is in [half, 2 half)
        if age[idx] >= half:
            v, a = _estimate(moments[idx], x - state_xr[idx], age[idx], kernel_v, kernel_a)
    return v, a


@njit(cache=True)
def switched_run(x, half, buf, moments, q, state_xr, age, weights, sums, kernel_v, kernel_a, inv_dt, inv_dt2,
                 velocity, acceleration):
    """A whole record through :func:`_switched_step` from a fresh state (samples ``0 .. n - 1``, every one
    finite: the caller checks), scaled by ``inv_dt, inv_dt2`` into ``velocity, acceleration``: exactly the
    loop of ``AlgebraicDifferentiator.update``."""
    for k in range(x.shape[0]):
        # (53)-(56) on sample k
        v, a = _switched_step(x[k], k, half, buf, moments, q, state_xr, age, weights, sums, kernel_v, kernel_a)
        velocity[k] = v * inv_dt
        acceleration[k] = a * inv_dt2
