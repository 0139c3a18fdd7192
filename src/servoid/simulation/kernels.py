"""Compiled kernels of the sampled-data closed loop, and the fused loop with identification.

:func:`closed_loop` is the simulation (plant, PD controller, sensor) sample by sample;
:func:`trial` is the same loop with the derivative source (the algebraic differentiator or the
plant's exact derivatives) and any on-line identifier running inside it (the method's own step
kernel, :mod:`servoid.estimators.online_kernels`), for Monte Carlo and benchmarks: O(1) memory
apart from the decimated estimate history it is asked to keep.  :func:`corrected_trial` is the
same for ``proposed-corrected``, which differentiates the measured position itself
(:func:`servoid.estimators.corrected_kernels.corrected_step`).  Both call the same
per-sample kernels as the Python classes, so they agree with them (bit for bit where the
arithmetic is the same; ``tests/test_fused.py``).

Reference: ``kind = 0``: ``offset + sum_j amp_j sin(freq_j t)`` computed in the loop;
``kind = 1``: the tables ``rtab``, ``rvtab`` (one value per sample, e.g. from a log).
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ..control.kernels import pd_output
from ..estimators.corrected_kernels import SHADOW_NOT_FINITE, corrected_step
from ..derivatives.kernels import _N_MOMENTS, STENCIL, _switched_step
from ..estimators.filtered_kernels import FS_DIVERGED, FS_W1, FS_W2, filtered_step
from ..estimators.kernels import (
    INFO_FAILED,
    PC_DELAY,
    ST_DIVERGED,
    ST_W1,
    ST_W2,
    new_delay_line_jit,
    new_proposed_state_jit,
    proposed_step,
)
from ..estimators.observer_kernels import OB_ON, discount_factor, observer_step
from ..estimators.record_kernels import KALMAN, RLS, discount_regression
from ..estimators.online_kernels import (
    M_FILTERED,
    M_KALMAN,
    M_MATCHED,
    M_RLS,
    V_DU,
    V_DV,
    matched_weights,
    new_filtered_state_jit,
    regression_step,
)
from ..models.kernels import acceleration, rk4_hold, rk4_hold_from, rk4_hold_given
from ..sensing.kernels import measure, measure_floor

__all__ = ["reference_at", "reference_table", "closed_loop", "trial", "corrected_trial", "LOST_TRACK_RATIO",
           "track_error", "lost_track_of", "track_tail", "TRACK_TAIL_MIN"]

#: A simulated loop has lost the reference when its tracking error varies over the last tenth of the run by more
#: than this many times the motion asked for (the reference's range, the initial error, ten sensor steps): see
#: :func:`~servoid.simulation.closed_loop.lost_track` and ``docs/configuration.md`` for the measured ratios of loops
#: that track and loops that do not.
LOST_TRACK_RATIO = 2.0

#: The fewest samples the tracking error's deviation is taken over (the last tenth of a run of fewer than 100 samples
#: is shorter): a 16-sample run at h = 1 s of a loop that diverged by 10^27 was judged on its last sample alone, whose
#: deviation is 0, and ``servoid simulate`` wrote it without a word.
TRACK_TAIL_MIN = 10


@njit(cache=True)
def track_tail(n):
    """The first sample of the tail of an ``n``-sample run that :func:`lost_track_of` judges: the last tenth, at
    least :data:`TRACK_TAIL_MIN` samples (the whole run where it is shorter)."""
    return n - max(n // 10, min(n, TRACK_TAIL_MIN))


@njit(cache=True)
def track_error(acc, k, tail, x, r):
    """Accumulate, in a fused trial, what :func:`lost_track_of` needs of sample ``k`` (true position ``x``,
    reference ``r``): ``acc`` = (sum and sum of squares of ``x - r`` from sample ``tail`` on, their count, the
    reference's min and max, ``|x0 - r0|``)."""
    if k == 0:
        acc[3], acc[4], acc[5] = r, r, abs(x - r)
    else:
        acc[3], acc[4] = min(acc[3], r), max(acc[4], r)
    if k >= tail:
        e = x - r
        acc[0] += e
        acc[1] += e * e
        acc[2] += 1.0


@njit(cache=True)
def lost_track_of(acc, n, step):
    """Whether the loop accumulated in ``acc`` by :func:`track_error` lost the reference: the rule of
    :func:`~servoid.simulation.closed_loop.lost_track` (the tracking error's standard deviation over the last
    tenth above :data:`LOST_TRACK_RATIO` times the reference's range, the initial error and ten sensor steps)."""
    scale = acc[4] - acc[3] + acc[5] + 10.0 * step
    if n < 10 or not scale > 0.0 or acc[2] == 0.0:
        return False
    if not (math.isfinite(acc[0]) and math.isfinite(acc[1])):
        return True
    m = acc[0] / acc[2]
    var = acc[1] / acc[2] - m * m
    return var > 0.0 and math.sqrt(var) > LOST_TRACK_RATIO * scale


@njit(cache=True, inline="always")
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
def reference_table(kind, amp, freq, offset, rtab, rvtab, t, r_out, rv_out):
    """``(r, r')`` of :func:`reference_at` at every sample time ``t[k]`` into ``r_out, rv_out``: the loop's own
    numbers, for a loop that reads the same reference many times (the fused trials of a sweep)."""
    for k in range(t.shape[0]):
        r_out[k], rv_out[k] = reference_at(kind, amp, freq, offset, rtab, rvtab, k, t[k])


@njit(cache=True)
def closed_loop(theta, codes, params, x0, v0, t0, h, substeps, ccfg, mem, step, cell, shift, floor, noise_std, rng,
                kind, amp, freq, offset, rtab, rvtab, extra, t_out, y_out, r_out, rv_out, u_out, x_out, v_out, a_out):
    """Simulate ``t_out.shape[0]`` samples into eight columns: sample ``k``'s time ``t``, measured position ``y``,
    reference ``r`` and its velocity ``r'``, input ``u``, and the plant's ``x``, ``v`` and ``x''``.

    ``mem`` is the controller's memory of its past measured positions (:func:`~servoid.control.kernels.pd_output`;
    NaN at the law's start), updated in place: a run continued after a parameter change passes it on, as the drive's
    controller knows nothing of the change.

    The sensor reads ``step * rint((x - cell) / step) + shift`` plus its noise, ``floor`` for ``rint`` where
    ``floor`` is true (:attr:`servoid.sensing.encoder.SensorConfig.kernel_offsets` and ``truncates``: 0, 0 and false
    round to the nearest multiple of the step).

    The columns are separate arrays, each written in order, so that a log holds them without a copy.
    Returns the index of the first non-finite state, or -1.
    """
    n = t_out.shape[0]
    p = theta.shape[0]
    work = np.empty(p)
    x, v = x0, v0
    # the times and the reference first, in a loop of their own: read back from the columns, they cost the loop
    # below a quarter less than evaluated inside it (the same numbers, 45 ns a sample on a zoo plant)
    for k in range(n):
        t_out[k] = t0 + k * h
    reference_table(kind, amp, freq, offset, rtab, rvtab, t_out, r_out, rv_out)
    for k in range(n):
        r, rv = r_out[k], rv_out[k]
        y = (measure_floor(x - cell, step, noise_std, rng) if floor else measure(x - cell, step, noise_std, rng)) + shift
        # (28): the plant's PD law on the measured position
        u = pd_output(ccfg, mem, y, v, r, rv, extra[k], h)
        y_out[k], u_out[k] = y, u
        x_out[k], v_out[k] = x, v
        a = acceleration(theta, codes, params, x, v, u, work)
        a_out[k] = a
        # (4): the plant over the sample, u held (its first RK4 stage is a)
        x, v = rk4_hold_from(theta, codes, params, x, v, a, u, h, substeps, work)
        if not (math.isfinite(x) and math.isfinite(v)):
            return k
    return -1


@njit(cache=True)
def trial(theta, theta_after, change_at, codes, params, x0, v0, h, n, substeps, ccfg, step, noise_std, rng, kind,
          amp, freq, offset, rtab, rvtab, source, half, weights, sums, kernel_v, kernel_a, inv_dt, inv_dt2,
          method, settings, aux, theta0, X0, F0, Q, vectors, mode, Ad, Bf, Bz, initial, ostate, oset, ophi, every,
          history):
    """One simulate-and-identify run with any on-line method; returns ``(theta_hat, status)``.

    The closed loop of :func:`closed_loop`, the derivative source and the identifier (the method's
    own per-sample kernel, :mod:`servoid.estimators.online_kernels`) in one pass, O(1) memory.

    Parameters
    ----------
    theta, theta_after, change_at : the true parameters, and those from sample ``change_at`` on
        (``change_at = n``: no change; the time axis restarts there as ``simulate_closed_loop``'s does).
    codes, params, x0, v0, h, n, substeps, ccfg, step, noise_std, rng : the plant, its initial state,
        the sample time, the number of samples, the RK4 substeps, the controller, the sensor and its
        noise generator.
    kind, amp, freq, offset, rtab, rvtab : the reference (:func:`reference_at`).
    source : the derivative source: 0 none (NaN), 1 the algebraic differentiator (53)-(56), 2 the exact
        velocity and acceleration of the simulated plant.
    half, weights, sums, kernel_v, kernel_a, inv_dt, inv_dt2 : the algebraic differentiator's state and kernels
        (``source = 1``), its estimates scaled by ``inv_dt, inv_dt2``.
    method, settings, aux : the method's code ``M_*``; the step kernel's settings (layout ``PC_*`` for
        proposed, RMC, matched, whose weights are written into a copy every sample, ``FC_*`` for
        proposed-filtered, unused otherwise); the other constants (layout ``AX_*``).
    theta0, X0, F0 : the initial estimates and information form (for Kalman ``X0`` is ``P0``).
    Q, vectors, mode, Ad, Bf, Bz : Kalman's process noise, the stage's, gradients' and matched
        variant's vectors (layout ``V_*``), the stage's term modes and the filter's discretisation
        (the stage's, or proposed-filtered's ``Ad, Bd``); see ``regression_step``.
    initial : (2,) the estimation system's initial ``(w1, w2)``, NaN: from the first measured position.
    ostate, oset, ophi : rls's and kalman's friction-velocity observer (:mod:`servoid.estimators.observer_kernels`;
        ``oset[OB_ON] = 0``: off): the stage reads its velocity, and its growing memory discounts the information
        after every sample, as in :func:`servoid.estimators.record_kernels.regression_run`.
    every, history : ``history[j]`` receives the estimates after sample ``j * every`` (it may have
        zero rows); the rows after a stop hold the last estimates.

    Returns
    -------
    theta_hat : (p,) the final estimates.
    status : 0 ok, 1 the plant diverged (not finite, or lost the reference: :func:`lost_track_of`), 2 the
        update was refused on some samples (the information matrix
        would have lost definiteness, or non-finite data reached it; those samples unused, the run goes on),
        3 the estimation system diverged.
    """
    p = theta.shape[0]
    work_plant = np.empty(p)
    mem = np.full(2, np.nan)
    # differentiator state
    buf = np.zeros(STENCIL)
    moments = np.zeros((2, _N_MOMENTS))
    q = np.zeros(_N_MOMENTS)
    xr = np.zeros(2)
    age = np.full(2, -1, dtype=np.int64)
    # identifier state: the estimation system (layout ST_* or FS_*)
    if method == M_FILTERED:
        state = new_filtered_state_jit()
        w1_at, w2_at, flag = FS_W1, FS_W2, FS_DIVERGED
    else:
        state = new_proposed_state_jit()
        w1_at, w2_at, flag = ST_W1, ST_W2, ST_DIVERGED
    state[w1_at], state[w2_at] = initial[0], initial[1]
    delay_line = new_delay_line_jit(int(settings[PC_DELAY]) if method <= M_MATCHED else 0, p)
    controller_memory = np.full(2, np.nan)
    fz = np.zeros((p + 2, 2))
    fin = np.zeros(2)
    ph = np.empty((2, p))
    # the information form (Kalman: the covariance), its scratch and kept L D L^T factors
    X = X0.copy()
    F = F0.copy()
    th = theta0.copy()
    S = np.zeros((p, p))
    L = np.zeros((p, p))   # L[0, 0] = 0: factorised at the first step
    phi = np.zeros(p)
    phi1 = np.zeros(p)
    work = np.empty(p)
    # the plant-regression stage and the gradients' gains
    sstate = np.zeros((p + 1, 2))
    last = np.zeros(p + 1)
    count = np.zeros(2, dtype=np.int64)
    vec = vectors.copy()
    sett = settings.copy()
    observe = oset[OB_ON] != 0.0 and (method == M_RLS or method == M_KALMAN)
    ost = ostate.copy()
    update = RLS if method == M_RLS else KALMAN
    status = 0
    done = n
    x, v = x0, v0
    th_true = theta
    rows = history.shape[0]
    nan = math.nan
    tracked, tail = np.zeros(6), track_tail(n)
    for k in range(n):
        if k == change_at:
            # the true parameters change; the controller runs on, its memory kept (it knows nothing of the change)
            th_true = theta_after
        t = k * h if k < change_at else change_at * h + (k - change_at) * h
        r, rv = reference_at(kind, amp, freq, offset, rtab, rvtab, k, t)
        track_error(tracked, k, tail, x, r)
        y = measure(x, step, noise_std, rng)
        # (28): the plant's PD law on the measured position
        u = pd_output(ccfg, mem, y, v, r, rv, 0.0, h)
        if source == 1:
            # (53)-(56): velocity and acceleration from the measured position
            vs, acs = _switched_step(y, k, half, buf, moments, q, xr, age, weights, sums, kernel_v, kernel_a)
            vel, acc = vs * inv_dt, acs * inv_dt2
        elif source == 2:
            # the plant's own x' and x'' = theta . phi(x, x', u) (the first RK4 stage of its step below)
            vel, acc = v, acceleration(th_true, codes, params, x, v, u, work_plant)
        else:
            vel, acc = nan, nan
        if method <= M_MATCHED:
            if method == M_MATCHED:
                # (V2): the weights from the estimates before this sample's update
                matched_weights(th, vec[V_DU], vec[V_DV], aux, sett)
            # (6), (29), (48)-(51)
            st, e = proposed_step(state, controller_memory, X, F, th, phi, phi1, S, L, work, codes, params, sett, ccfg,
                                  delay_line, y, vel, acc, u, r, rv)
        elif method == M_FILTERED:
            # (F1)-(F7), (51)/(22)
            st, e = filtered_step(state, controller_memory, fz, fin, X, F, th, phi, ph, S, L, work, codes, params, sett,
                                  ccfg, Ad, Bf, y, r, rv)
        else:
            if observe:
                # the friction terms' velocity: the model observer on the current estimates
                vel = observer_step(ost, y, u, th, codes, params, oset, ophi)
            # the plant regression y = theta . phi1 and its update
            st, e = regression_step(method, aux, X, F, th, phi, S, L, work, Q, sstate, last, count, vec, mode, Ad, Bf,
                                    Bz, codes, params, y, vel, acc, u)
        if st == INFO_FAILED and status == 0:
            # the update was refused (it would have lost definiteness): the sample goes unused, the run goes on
            status = 2
        if observe:
            # the observer's growing memory: its earliest (worst) velocities fade
            sd = discount_factor(ost, oset)
            if sd != 1.0:
                discount_regression(update, X, F, L, sd)
        if method <= M_FILTERED and state[flag] != 0.0:
            status = 3
        if every > 0 and k % every == 0 and k // every < rows:
            history[k // every] = th
        # (4): the plant over the sample, u held (with the exact source, its first stage is the acceleration read)
        x, v = rk4_hold_given(th_true, codes, params, x, v, acc, source == 2, u, h, substeps, work_plant)
        if not (math.isfinite(x) and math.isfinite(v)):
            status = 1
            done = k + 1
            break
    if status != 1 and lost_track_of(tracked, n, step):
        status = 1                      # a finite loop that lost the reference (bounded by saturation, or slow)
    if every > 0:
        for j in range((done + every - 1) // every, rows):
            history[j] = th
    return th, status


@njit(cache=True)
def corrected_trial(theta, theta_after, change_at, codes, params, x0, v0, h, n, substeps, ccfg, step, noise_std, rng,
                    kind, amp, freq, offset, rtab, rvtab, cstate, csettings, buf, sbuf, ths, sphi, swork, smem, dbuf,
                    dfir, rev, state, controller_memory, X, F, th, phi, phi1, S, L, work,
                    ecodes, eparams, settings, eccfg, delay_line, every, history):
    """One simulate-and-identify run of ``proposed-corrected``; returns ``(theta_hat, status)``.

    The closed loop of :func:`trial` (the plant's arguments ``theta ... rng`` and the reference
    ``kind ... rvtab`` are its own), with
    :func:`~servoid.estimators.corrected_kernels.corrected_step` on every measured sample: its arrays
    ``cstate ... delay_line`` are the ``_kernel_arrays`` of a reset
    :class:`~servoid.estimators.corrected.CorrectedProposedIdentifier`, in their order, written in place
    (``th`` holds the estimates; ``ecodes, eparams, eccfg`` are the estimator's regressor and PD copy).  ``every, history`` as for :func:`trial`.

    Returns
    -------
    theta_hat : (p,) the final estimates.
    status : 0 ok, 1 the plant diverged (not finite, or lost the reference: :func:`lost_track_of`), 2 the
        update was refused on some samples (the information matrix
        would have lost definiteness, or non-finite data reached it; those samples unused, the run goes on),
        3 the estimation system diverged (the estimates are held from then on) or
        the shadow's position is not finite (the run stops there; ``identify`` raises).
    """
    p = theta.shape[0]
    work_plant = np.empty(p)
    mem = np.full(2, np.nan)
    status = 0
    done = n
    x, v = x0, v0
    th_true = theta
    rows = history.shape[0]
    tracked, tail = np.zeros(6), track_tail(n)
    for k in range(n):
        if k == change_at:
            # the true parameters change; the controller runs on, its memory kept (it knows nothing of the change)
            th_true = theta_after
        t = k * h if k < change_at else change_at * h + (k - change_at) * h
        r, rv = reference_at(kind, amp, freq, offset, rtab, rvtab, k, t)
        track_error(tracked, k, tail, x, r)
        y = measure(x, step, noise_std, rng)
        # (28): the plant's PD law on the measured position
        u = pd_output(ccfg, mem, y, v, r, rv, 0.0, h)
        # the centred Jacobi derivatives corrected by the shadow; (6), (29), (48)-(51) on sample k - D
        # (30 arguments at most, skip by default: numba inlines the call)
        st, e = corrected_step(cstate, csettings, buf, sbuf, ths, sphi, swork, smem, dbuf, dfir, rev, state,
                               controller_memory, X, F, th, phi, phi1, S, L, work, ecodes, eparams, settings, eccfg,
                               delay_line, y, u, r, rv)
        if st == INFO_FAILED and status == 0:
            # the update was refused (it would have lost definiteness): the sample goes unused, the run goes on
            status = 2
        if st == SHADOW_NOT_FINITE:
            status = 3
            done = k
            break
        if state[ST_DIVERGED] != 0.0:
            status = 3
        if every > 0 and k % every == 0 and k // every < rows:
            history[k // every] = th
        # (4): the plant over the sample, u held
        x, v = rk4_hold(th_true, codes, params, x, v, u, h, substeps, work_plant)
        if not (math.isfinite(x) and math.isfinite(v)):
            status = 1
            done = k + 1
            break
    if status != 1 and lost_track_of(tracked, n, step):
        status = 1                      # a finite loop that lost the reference (bounded by saturation, or slow)
    if every > 0:
        for j in range((done + every - 1) // every, rows):
            history[j] = th
    return th, status
