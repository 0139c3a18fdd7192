"""Compiled per-sample kernel of ``proposed-corrected`` (the centred, shadow-corrected proposed identifier).

A plain function of arrays and scalars, compiled lazily by numba and cached; with
``NUMBA_DISABLE_JIT=1`` it runs as ordinary Python.  The maths is described in
:mod:`servoid.estimators.corrected`, whose :class:`~servoid.estimators.corrected.CorrectedProposedReference`
is the readable per-sample twin the tests compare against (``tests/test_corrected.py``).  The
kernel reuses the existing kernels: :func:`servoid.derivatives.fir_kernels.fir_contiguous_step` (the centred
Jacobi differentiator, on the plant-shadow difference), :func:`servoid.control.kernels.pd_output` (the shadow's PD copy (29)),
:func:`servoid.models.kernels.evaluate_regressor` and :func:`servoid.models.kernels.rk4_hold_from` (the
shadow's model (6), its first RK4 stage from the regressor just evaluated) and :func:`servoid.estimators.kernels.proposed_step` (the published update
(6), (29), (48)-(51) on the sample ``D`` behind).

Arrays (one definition of each layout):

``cstate`` (float64, :data:`CS_SIZE`, layout ``CS_*``)
    the samples seen, whether the estimation system has started, the shadow's ``(w1, w2)``, the
    offset ``delta`` of the measured positions against the shadow's, and the sums of
    ``cos(2 pi y / s)`` and ``sin(2 pi y / s)`` (the circular mean that places the measured grid), and
    the weight ``g`` of the rounding.
``csettings`` (float64, :data:`CC_SIZE`, layout ``CC_*``, :func:`corrected_settings`)
    ``D``, the shadow's filter gain ``alpha = h / shadow_tau``, ``1/h``, ``1/h^2``, the optional
    user initial state, the sensor's quantization step ``s`` (0: none) and the gain ``h / offset_tau``
    of the rounding's weight ``g`` and the offset ``delta``.
``buf`` (``D + 1``, 4)
    the plant's ``(x, u, r, r')`` of the last ``D + 1`` samples; ``sbuf`` (``D + 1``, 3) the shadow's
    ``(w2, w2', w1)`` of the last ``D + 1`` samples (``w1`` starts the estimation system from a user's
    initial state, carried by the shadow to the first compared sample).
``dbuf, dfir``
    doubled ring buffer (``2 (2 D + 1)``) and ``int64`` counters (see ``fir_contiguous_step``) of the
    differentiator, which reads the difference ``y - q_s`` of the measured position and the shadow's measured
    position (the differentiator is linear: ``D[y] - D[q_s] = D[y - q_s]``, one filter instead of two, and no
    cancellation of two large outputs); ``rev`` (2, ``2 D + 1``) its taps in sample units, oldest sample
    first: the velocity's in row 0, the acceleration's in row 1.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ..control.kernels import pd_output
from ..derivatives.fir_kernels import fir_contiguous_step
from ..models.kernels import evaluate_regressor, rk4_hold_from
from .kernels import (DIVERGED, INFO_FAILED, NOT_RUN, PC_H, PC_SUBSTEPS, ST_W1, ST_W2, UPDATED, proposed_step,
                      record_proposed)

__all__ = ["corrected_step", "corrected_run", "corrected_settings", "new_corrected_state", "CS_SIZE", "CC_SIZE",
           "CS_SAMPLES", "CS_STARTED", "CS_SW1", "CS_SW2", "CS_OFFSET", "CS_GRID_C", "CS_GRID_S",
           "CS_WEIGHT",
           "CC_D", "CC_ALPHA", "CC_INV_DT", "CC_INV_DT2", "CC_HAS_INITIAL", "CC_W1_0", "CC_W2_0", "CC_QUANTUM",
           "CC_OFFSET_GAIN",
           "NOT_STARTED", "SHADOW_NOT_FINITE"]

#: ``cstate`` layout: samples seen, started (0/1), the shadow's ``w1, w2``, the offset ``delta``, the grid's
#: circular sums, the rounding's weight ``g``.
CS_SAMPLES, CS_STARTED, CS_SW1, CS_SW2, CS_OFFSET, CS_GRID_C, CS_GRID_S, CS_WEIGHT = 0, 1, 2, 3, 4, 5, 6, 7
CS_SIZE = 8

#: ``csettings`` layout (:func:`corrected_settings`).
CC_D, CC_ALPHA, CC_INV_DT, CC_INV_DT2, CC_HAS_INITIAL, CC_W1_0, CC_W2_0, CC_QUANTUM, CC_OFFSET_GAIN = range(9)
CC_SIZE = 9

#: Extra status codes of :func:`corrected_step` (besides ``proposed_step``'s ``SKIPPED, UPDATED, INFO_FAILED,
#: DIVERGED``): the estimation system has not started yet; the shadow's position is not finite (the
#: caller raises, as the twin does).
NOT_STARTED, SHADOW_NOT_FINITE = -1, -2


def corrected_settings(D: int, alpha: float, sample_time: float, initial_state=None, quantum: float = 0.0,
                       offset_gain: float = 0.0) -> np.ndarray:
    """The ``csettings`` array of :func:`corrected_step` (layout ``CC_*``)."""
    out = np.zeros(CC_SIZE)
    out[CC_D] = float(D)
    out[CC_ALPHA] = alpha
    out[CC_INV_DT] = 1.0 / sample_time
    out[CC_INV_DT2] = out[CC_INV_DT] * out[CC_INV_DT]
    out[CC_QUANTUM], out[CC_OFFSET_GAIN] = float(quantum), float(offset_gain)
    if initial_state is not None:
        out[CC_HAS_INITIAL] = 1.0
        out[CC_W1_0], out[CC_W2_0] = float(initial_state[0]), float(initial_state[1])
    return out


def new_corrected_state() -> np.ndarray:
    """A fresh ``cstate`` (layout ``CS_*``): no sample seen, not started, no shadow state yet, no grid offset."""
    out = np.zeros(CS_SIZE)
    out[CS_SW1] = math.nan
    out[CS_SW2] = 0.0
    return out


@njit(cache=True, inline="always")
def corrected_step(cstate, csettings, buf, sbuf, ths, sphi, swork, smem, dbuf, dfir, rev,
                   state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings,
                   controller_settings, delay_line, position, input, reference, reference_velocity, skip=False):
    """One sample of ``proposed-corrected``; returns ``(status, e)``.

    Parameters
    ----------
    cstate, csettings, buf, sbuf, dbuf, dfir, rev
        See the module docstring.
    ths, sphi, swork, smem
        The shadow's estimates ``theta_s``, regressor, RK4 scratch and PD memory.
    state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings, controller_settings, delay_line
        :func:`servoid.estimators.kernels.proposed_step`'s arrays (``delay_line`` of one row: the
        comparison is not delayed inside the loop).
    position, input, reference, reference_velocity : float
        The newest sample ``k`` (``position`` finite: the caller checks it).
    skip : bool
        Do not update on the sample that this call compares (``k - D``): the guard of the
        streaming path marks samples whose differentiator window holds a bridged or held position.

    Returns
    -------
    status, e
        ``NOT_STARTED`` while the estimation system waits for the corrected derivatives, else
        :func:`~servoid.estimators.kernels.proposed_step`'s status and output error;
        ``SHADOW_NOT_FINITE`` when the shadow's position is not finite (nothing further is valid).
    """
    D = int(csettings[CC_D])
    n = D + 1
    k = int(cstate[CS_SAMPLES])
    slot = k % n
    h = settings[PC_H]
    p = ths.shape[0]
    # the plant's (x, u, r, r') at sample k, compared at k + D
    buf[slot, 0], buf[slot, 1], buf[slot, 2], buf[slot, 3] = position, input, reference, reference_velocity
    # --- the shadow, in real time ---
    if math.isnan(cstate[CS_SW1]):
        # the shadow starts at the first measured position at rest (or the user's initial state)
        if csettings[CC_HAS_INITIAL] != 0.0:
            cstate[CS_SW1], cstate[CS_SW2] = csettings[CC_W1_0], csettings[CC_W2_0]
        else:
            cstate[CS_SW1], cstate[CS_SW2] = position, 0.0
    w1, w2 = cstate[CS_SW1], cstate[CS_SW2]
    if not math.isfinite(w1):
        return SHADOW_NOT_FINITE, math.nan
    # (29): the shadow's own PD copy
    us = pd_output(controller_settings, smem, w1, w2, reference, reference_velocity, 0.0, h)
    # (50): the shadow's regressor phi(w1, w2, u_s)
    evaluate_regressor(codes, params, w1, w2, us, sphi)
    # (6): w_s2' = theta_s . phi_s, kept with w_s2 for the comparison D samples later
    sdot = 0.0
    for i in range(p):
        sdot += ths[i] * sphi[i]
    sbuf[slot, 0], sbuf[slot, 1], sbuf[slot, 2] = w2, sdot, w1
    # the sensor's quantization on the shadow's position, on the measured grid {k s + b}, with the weight g:
    # w_q = w1 + g (s rint((w1 + delta - b) / s) + b - w1)
    s = csettings[CC_QUANTUM]
    wq = w1
    if s > 0.0:
        # b: the circular mean of the measured positions modulo s (0 on whole multiples of s)
        turn = 2.0 * math.pi * position / s
        cstate[CS_GRID_C] += math.cos(turn)
        cstate[CS_GRID_S] += math.sin(turn)
        b = s * math.atan2(cstate[CS_GRID_S], cstate[CS_GRID_C]) / (2.0 * math.pi)
        wq = w1 + cstate[CS_WEIGHT] * (s * np.rint((w1 + cstate[CS_OFFSET] - b) / s) + b - w1)
        # g follows whether the shadow is within two steps of the plant (a shadow far from the plant would add
        # its own staircase), delta the mean of y - w_s1 over those samples (a sensor that truncates, a steady
        # plant-shadow offset)
        near = abs(position - w1) < 2.0 * s
        cstate[CS_WEIGHT] += csettings[CC_OFFSET_GAIN] * ((1.0 if near else 0.0) - cstate[CS_WEIGHT])
        if near:
            cstate[CS_OFFSET] += csettings[CC_OFFSET_GAIN] * ((position - w1) - cstate[CS_OFFSET])
    # centred Jacobi (53)-(56) on the plant-shadow difference y - q_s: D[y] - D[q_s] at t - D h (sample units,
    # then 1/h, 1/h^2)
    vd, ad = fir_contiguous_step(dbuf, dfir, position - wq, rev[0], rev[1])
    vd *= csettings[CC_INV_DT]
    ad *= csettings[CC_INV_DT2]
    # (6): advance the shadow over the sample, u_s held; its first RK4 stage is w_s2' above
    w1n, w2n = rk4_hold_from(ths, codes, params, w1, w2, sdot, us, h, int(settings[PC_SUBSTEPS]), swork)
    # a shadow that left the finite numbers stays out (inf, not NaN, which marks a shadow not yet started): the
    # next call reports it
    cstate[CS_SW1] = w1n if (math.isfinite(w1n) and math.isfinite(w2n)) else math.inf
    cstate[CS_SW2] = w2n
    # corrected derivatives at t - D h: D[y] - c with c = D[q_s] - (w_s2, w_s2') the differentiator's truncation
    # and quantization error on the shadow, i.e. D[y - q_s] + (w_s2, w_s2') = (x', x'') + trunc(x) - trunc(w_s)
    v = math.nan
    a = math.nan
    if not (k < D or math.isnan(vd) or not (math.isfinite(w1n) and math.isfinite(w2n))):
        old = (k - D) % n
        v = vd + sbuf[old, 0]
        a = ad + sbuf[old, 1]
    cstate[CS_SAMPLES] = k + 1
    if k < D:
        return NOT_STARTED, math.nan
    # --- the estimation system and the update, on sample k - D ---
    old = (k - D) % n
    xd, ud, rd, rvd = buf[old, 0], buf[old, 1], buf[old, 2], buf[old, 3]
    if skip:
        v = math.nan
        a = math.nan
    if cstate[CS_STARTED] == 0.0:
        if math.isnan(v) or math.isnan(a):
            return NOT_STARTED, math.nan
        # late start: at the plant's position and estimated velocity; or the user's initial state (for the
        # record's first sample) carried to this sample by the shadow, which started from it and has run with
        # theta0 in its own PD loop (no update has moved theta_s yet)
        if csettings[CC_HAS_INITIAL] != 0.0:
            state[ST_W1], state[ST_W2] = sbuf[old, 2], sbuf[old, 0]
        else:
            state[ST_W1], state[ST_W2] = xd, v
        cstate[CS_STARTED] = 1.0
    # (6), (29), (48)-(51) on sample k - D
    status, e = proposed_step(state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings,
                              controller_settings, delay_line, xd, v, a, ud, rd, rvd)
    if (status == UPDATED or status == DIVERGED) and not math.isnan(e):
        # theta_s' = (theta_hat - theta_s) / shadow_tau, one explicit step
        alpha = csettings[CC_ALPHA]
        for i in range(p):
            ths[i] += alpha * (theta[i] - ths[i])
    return status, e


@njit(cache=True)
def corrected_run(cstate, csettings, buf, sbuf, ths, sphi, swork, smem, dbuf, dfir, rev,
                  state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings,
                  controller_settings, delay_line, x, u, r, rv, start, theta_out, error_out, phi_out, target_out):
    """Samples ``start, start + 1, ...`` of a record through :func:`corrected_step` (not skipped), each
    recorded as ``OnlineEstimator.run`` records it: exactly its loop of ``update``.

    Returns ``(k, status, e)``: ``k = n`` when the record is done; ``NOT_RUN`` when sample ``k``'s position
    is not finite (not stepped: the caller's ``update`` raises with the sample's index); otherwise sample
    ``k`` was stepped and returned ``status`` (``SHADOW_NOT_FINITE``, ``INFO_FAILED``, ``DIVERGED``), which
    the caller handles and records before it calls again from ``k + 1``.
    """
    n = x.shape[0]
    for k in range(start, n):
        if not math.isfinite(x[k]):
            return k, NOT_RUN, math.nan
        # 30 arguments at most (skip keeps its default): a call of more compiles to CALL_FUNCTION_EX, which numba
        # does not inline
        status, e = corrected_step(cstate, csettings, buf, sbuf, ths, sphi, swork, smem, dbuf, dfir, rev, state,
                                   controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings,
                                   controller_settings, delay_line, x[k], u[k], r[k], rv[k])
        if status == SHADOW_NOT_FINITE or status == INFO_FAILED or status == DIVERGED:
            return k, status, e
        # the one-row delay line: the comparison is not delayed inside the loop
        record_proposed(k, status, e, state, delay_line, theta, phi1, settings, theta_out, error_out, phi_out,
                        target_out)
    return n, UPDATED, math.nan
