"""Compiled kernels of the sampled-data closed loop, and the fused loop with identification.

:func:`closed_loop` is the simulation (plant, PD controller, sensor) sample by sample;
:func:`trial` is the same loop with the algebraic differentiator and the proposed
identifier running inside it, for Monte Carlo and benchmarks: O(1) memory apart from
the decimated estimate history it is asked to keep.  Both call the same per-sample
kernels as the Python classes, so they agree with them bit for bit.

Reference: ``kind = 0``: ``offset + sum_j amp_j sin(freq_j t)`` computed in the loop;
``kind = 1``: the tables ``rtab``, ``rvtab`` (one value per sample, e.g. from a log).
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ..control.kernels import pd_output
from ..derivatives.kernels import _N_MOMENTS, STENCIL, _switched_step
from ..estimators.kernels import INFO_FAILED, PC_DELAY, new_delay_line_jit, new_proposed_state_jit, proposed_step
from ..models.kernels import acceleration, rk4_hold
from ..sensing.kernels import measure

__all__ = ["reference_at", "closed_loop", "trial"]


@njit(cache=True)
def reference_at(kind, amp, freq, offset, rtab, rvtab, k, t):
    """``(r, r')`` at sample ``k`` (time ``t``)."""
    if kind == 1:
        return rtab[k], rvtab[k]
    r = offset
    rv = 0.0
    for j in range(amp.shape[0]):
        r += amp[j] * math.sin(freq[j] * t)
        rv += amp[j] * freq[j] * math.cos(freq[j] * t)
    return r, rv


@njit(cache=True)
def closed_loop(theta, codes, params, x0, v0, t0, h, substeps, ccfg, step, noise_std, rng,
                kind, amp, freq, offset, rtab, rvtab, extra, out):
    """Simulate ``out.shape[0]`` samples; ``out[k] = (t, y, r, r', u, x, v, x'')``.

    Returns the index of the first non-finite state, or -1.
    """
    n = out.shape[0]
    p = theta.shape[0]
    work = np.empty(p)
    mem = np.full(2, np.nan)
    x, v = x0, v0
    for k in range(n):
        t = t0 + k * h
        r, rv = reference_at(kind, amp, freq, offset, rtab, rvtab, k, t)
        y = measure(x, step, noise_std, rng)
        # (28): the plant's PD law on the measured position
        u = pd_output(ccfg, mem, y, v, r, rv, extra[k], h)
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = t, y, r, rv, u
        out[k, 5], out[k, 6] = x, v
        out[k, 7] = acceleration(theta, codes, params, x, v, u, work)
        # (4): the plant over the sample, u held
        x, v = rk4_hold(theta, codes, params, x, v, u, h, substeps, work)
        if not (math.isfinite(x) and math.isfinite(v)):
            return k
    return -1


@njit(cache=True)
def trial(theta, codes, params, x0, v0, h, n, substeps, ccfg, step, noise_std, rng, amp, freq, offset,
          half, weights, binomial, kernel_v, kernel_a, settings, theta0, X0, every, history):
    """One simulate-and-identify run with the proposed method; returns ``(theta_hat, status)``.

    ``history[j]`` receives the estimates after sample ``j * every`` (``history`` may have
    zero rows).  ``status``: 0 ok, 1 the plant diverged, 2 the information matrix lost
    definiteness, 3 the estimation system diverged.
    """
    p = theta.shape[0]
    work = np.empty(p)
    mem = np.full(2, np.nan)
    # differentiator state
    buf = np.zeros(STENCIL)
    moments = np.zeros((2, _N_MOMENTS))
    q = np.zeros(_N_MOMENTS)
    xr = np.zeros(2)
    age = np.full(2, -1, dtype=np.int64)
    inv_dt, inv_dt2 = 1.0 / h, 1.0 / (h * h)
    # identifier state
    state = new_proposed_state_jit()
    delay_line = new_delay_line_jit(int(settings[PC_DELAY]), p)
    controller_memory = np.full(2, np.nan)
    th = theta0.copy()
    X = X0.copy()
    F = X0 @ theta0
    phi = np.zeros(p)
    phi1 = np.zeros(p)
    S = np.zeros((p, p))
    L = np.zeros((p, p))   # the kept Cholesky factor of X; L[0, 0] = 0: factorised at the first step
    work_e = np.empty(p)
    empty = np.zeros(1)
    status = 0
    x, v = x0, v0
    rows = history.shape[0]
    for k in range(n):
        t = k * h
        r, rv = reference_at(0, amp, freq, offset, empty, empty, k, t)
        y = measure(x, step, noise_std, rng)
        u = pd_output(ccfg, mem, y, v, r, rv, 0.0, h)
        # (53)-(56): velocity and acceleration from the measured position
        vs, acs = _switched_step(y, k, half, buf, moments, q, xr, age, weights, binomial, kernel_v, kernel_a)
        st, e = proposed_step(state, controller_memory, X, F, th, phi, phi1, S, L, work_e, codes, params, settings,
                              ccfg, delay_line, y, vs * inv_dt, acs * inv_dt2, u, r, rv)
        if st == INFO_FAILED:
            status = 2
            break
        if st == 3:
            status = 3
        if every > 0 and k % every == 0 and k // every < rows:
            history[k // every] = th
        x, v = rk4_hold(theta, codes, params, x, v, u, h, substeps, work)
        if not (math.isfinite(x) and math.isfinite(v)):
            status = 1
            break
    return th, status
