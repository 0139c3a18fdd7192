"""Compiled glue of the on-line methods for fused loops: the method codes and what the classes do in Python.

A fused loop (:func:`servoid.simulation.kernels.trial`) runs the method named by its code
(``M_*``) with that method's own per-sample kernel:
:func:`~servoid.estimators.kernels.proposed_step` (proposed, RMC, matched),
:func:`~servoid.estimators.filtered_kernels.filtered_step` (proposed-filtered), or
:func:`regression_step`: a data stage of the plant regression followed by
:func:`~servoid.estimators.kernels.information_step` (RLS),
:func:`~servoid.estimators.kalman.kalman_step` (Kalman) or
:func:`~servoid.estimators.kernels.gradient_step` (gradient, normalised gradient).  The
glue the Python classes write in Python is compiled here, with the same arithmetic in the
same order, so that the fused loop gives what the classes give:

* :func:`regression_stage`: :class:`~servoid.estimators.regression.FilterStage` and the
  undelayed :class:`~servoid.estimators.regression.DirectStage`;
* :func:`normalized_gain`: ``NormalizedGradient._update_gain``;
* :func:`matched_weights`: the weights (V2) of ``MatchedWeightIdentifier._step``.

Plain functions of arrays and scalars, compiled lazily by numba and cached.  The Python
classes are their readable twins: ``tests/test_fused.py`` runs both on the same records.
"""

from __future__ import annotations

import math

from .._jit import njit

from .filtered_kernels import new_filtered_state
from .kernels import (
    INFO_FAILED,
    PC_MU1,
    PC_MU2,
    SKIPPED,
    UPDATED,
    filter_stage_step,
    gradient_step,
    information_step,
    kalman_step,
    proposed_record_step,
)
from ..models.kernels import evaluate_regressor

__all__ = ["regression_step", "regression_stage", "normalized_gain", "matched_weights", "proposed_run", "new_filtered_state_jit",
           "M_PROPOSED", "M_RMC", "M_MATCHED", "M_FILTERED", "M_RLS", "M_GRADIENT", "M_NORMALIZED", "M_KALMAN",
           "METHOD_CODES", "AUX_SIZE", "AX_FILTER", "AX_R1", "AX_R2", "AX_NEEDS_VELOCITY", "AX_WARMUP", "AX_D", "AX_C",
           "AX_R", "AX_RHO", "AX_STEP", "AX_ALPHA", "AX_KAPPA1", "AX_KAPPA2", "AX_KP", "AX_KD", "CT_STAGE", "CT_GAIN",
           "VEC_ROWS", "V_COEF", "V_GAIN", "V_MS", "V_DU", "V_DV"]

#: Method codes of the fused loop.
M_PROPOSED, M_RMC, M_MATCHED, M_FILTERED, M_RLS, M_GRADIENT, M_NORMALIZED, M_KALMAN = range(8)
#: registry name -> code, for the methods a fused loop runs
METHOD_CODES = {"proposed": M_PROPOSED, "rmc": M_RMC, "matched": M_MATCHED, "proposed-filtered": M_FILTERED,
                "rls": M_RLS, "gradient": M_GRADIENT, "normalized-gradient": M_NORMALIZED, "kalman": M_KALMAN}

#: ``aux`` (float64, :data:`AUX_SIZE`): the constants the step kernels do not hold themselves.
#: The plant-regression stage: ``filter`` (0 the derivative source, 1 the state-variable filter),
#: ``r1, r2``, ``needs_velocity`` (0/1), ``warmup`` (samples); RLS: ``d, c``; Kalman: ``R``;
#: gradients: ``rho`` (< 0: plain gradient), ``step``, ``alpha`` (the mean squares' smoothing);
#: matched: ``kappa1, kappa2, kp, kd``.
(AX_FILTER, AX_R1, AX_R2, AX_NEEDS_VELOCITY, AX_WARMUP, AX_D, AX_C, AX_R, AX_RHO, AX_STEP, AX_ALPHA, AX_KAPPA1,
 AX_KAPPA2, AX_KP, AX_KD) = range(15)
AUX_SIZE = 15

#: ``count`` (int64, 2): samples the filter stage has run since it (re)started; samples the
#: normalised gradient's mean squares have seen.
CT_STAGE, CT_GAIN = 0, 1

#: ``vectors`` rows (float64, (:data:`VEC_ROWS`, p)): the stage's term coefficients, the gradient's
#: gain (constant for the plain gradient, state of the normalised one), the normalised gradient's
#: running mean squares, and the matched variant's ``d phi / d u`` and ``d phi / d x'``.
V_COEF, V_GAIN, V_MS, V_DU, V_DV = range(5)
VEC_ROWS = 5

#: :func:`~servoid.estimators.filtered_kernels.new_filtered_state`, compiled, for fused kernels.
new_filtered_state_jit = njit(cache=True)(new_filtered_state)


@njit(cache=True, inline="always")
def regression_stage(sstate, last, count, Ad, Bf, Bz, codes, params, mode, coef, raw, aux, position, velocity,
                     acceleration, input, phi):
    """One sample of the plant-regression data stage; writes ``phi1`` into ``phi``, returns ``y`` or NaN.

    ``aux[AX_FILTER] = 0``: ``y = x''``, ``phi1 = phi(x, x', u)`` from the derivative source, NaN
    until both derivatives are available (the undelayed ``DirectStage``).  ``= 1``: the
    state-variable filter (``FilterStage``, :func:`~servoid.estimators.kernels.filter_stage_step`
    with ``sstate``, ``last``), NaN during its warm-up of ``aux[AX_WARMUP]`` samples; a stage whose
    terms need the velocity restarts while the derivative source has none.
    """
    if aux[AX_FILTER] == 0.0:
        if math.isnan(velocity) or math.isnan(acceleration):
            return math.nan
        # y = x'', phi1 = phi(x, x', u)
        evaluate_regressor(codes, params, position, velocity, input, phi)
        return acceleration
    needs_velocity = aux[AX_NEEDS_VELOCITY] != 0.0
    if needs_velocity and math.isnan(velocity):
        # the friction terms wait for the derivative source; the filters start with them
        count[CT_STAGE] = 0
        return math.nan
    v = velocity if needs_velocity else 0.0
    # y = s^2 H[x], phi1 = H[phi]
    y = filter_stage_step(sstate, last, Ad, Bf, Bz, codes, params, mode, coef, position, v, input, raw, phi,
                          aux[AX_R1], aux[AX_R2], 1 if count[CT_STAGE] > 0 else 0)
    count[CT_STAGE] += 1
    return y if count[CT_STAGE] > aux[AX_WARMUP] else math.nan


@njit(cache=True, inline="always")
def normalized_gain(ms, gain, phi, count, alpha):
    """The normalised gradient's gain ``D = diag(1 / m)`` from the running mean squares ``m``, in place.

    ``m_i += a (phi_i^2 - m_i)`` with ``a = max(alpha, 1 / n)`` (the exact mean while fewer
    samples than the time constant), ``m`` floored at ``1e-3 max_j m_j`` (and ``1e-300``).
    """
    count[CT_GAIN] += 1
    a = max(alpha, 1.0 / count[CT_GAIN])
    top = -math.inf
    for i in range(ms.shape[0]):
        # m_i <- m_i + a (phi_i^2 - m_i)
        ms[i] += a * (phi[i] * phi[i] - ms[i])
        if ms[i] > top:
            top = ms[i]
    # floor: max(1e-3 max_j m_j, 1e-300)
    floor = max(1e-3 * top, 1e-300)
    for i in range(ms.shape[0]):
        # D_ii = 1 / max(m_i, floor)
        gain[i] = 1.0 / max(ms[i], floor)


@njit(cache=True, inline="always")
def matched_weights(theta, du, dv, aux, settings):
    """The matched variant's weights (V2) from the current estimates, into ``settings[PC_MU1, PC_MU2]``.

    ``b_hat = max(theta . dphi/du, 0)``, ``d_hat = max(-theta . dphi/dx' + b_hat kd, 0)``,
    ``mu1 = kappa1 b_hat kp``, ``mu2 = kappa2 d_hat`` (``mu3 = 1``).
    """
    bu = 0.0
    bv = 0.0
    for i in range(theta.shape[0]):
        bu += theta[i] * du[i]
        bv += theta[i] * dv[i]
    # (V2): b_hat = max(theta . dphi/du, 0), d_hat = max(-theta . dphi/dx' + b_hat kd, 0)
    b_hat = max(bu, 0.0)
    d_hat = max(-bv + b_hat * aux[AX_KD], 0.0)
    # (V2): mu1 / mu3 = kappa1 b_hat kp, mu2 / mu3 = kappa2 d_hat
    settings[PC_MU1] = aux[AX_KAPPA1] * b_hat * aux[AX_KP]
    settings[PC_MU2] = aux[AX_KAPPA2] * d_hat


@njit(cache=True)
def proposed_run(matched, du, dv, aux, state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params,
                 settings, controller_settings, delay_line, x, v, a, u, r, rv, start, theta_out, error_out, phi_out,
                 target_out):
    """Samples ``start, start + 1, ...`` of a record through
    :func:`~servoid.estimators.kernels.proposed_record_step` (proposed, RMC; with ``matched`` the variant's
    weights (V2) first, from the estimates before the update, :func:`matched_weights`): exactly
    ``OnlineEstimator.run``'s loop of ``update``.

    Returns ``(k, status, e)``: ``k = n`` when the record is done; otherwise sample ``k`` was stepped and
    returned ``status`` (``INFO_FAILED`` or ``DIVERGED``), which the caller handles (it counts the refused
    update, raises on non-finite data, or writes the divergence's reason) and records before it calls again from
    ``k + 1``.
    """
    for k in range(start, x.shape[0]):
        if matched:
            # (V2): the weights from the estimates before this sample's update
            matched_weights(theta, du, dv, aux, settings)
        status, e, back = proposed_record_step(k, state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes,
                                               params, settings, controller_settings, delay_line, x, v, a, u, r, rv,
                                               theta_out, error_out, phi_out, target_out)
        if back:
            return k, status, e
    return x.shape[0], UPDATED, math.nan


@njit(cache=True, inline="always")
def regression_step(method, aux, X, F, theta, phi, S, L, work, Q, sstate, last, count, vectors, mode, Ad, Bf, Bz,
                    codes, params, position, velocity, acceleration, input):
    """One sample of a plant-regression method (``M_RLS``, ``M_KALMAN``, ``M_GRADIENT``, ``M_NORMALIZED``).

    The data stage (:func:`regression_stage`) then the method's update; returns ``(status, e)``,
    ``status`` :data:`~servoid.estimators.kernels.SKIPPED` (no data yet, or Kalman's non-finite
    data), ``UPDATED`` or ``INFO_FAILED`` (RLS: the information matrix would lose definiteness, or
    non-finite data; nothing changed).

    Parameters
    ----------
    method : int
        ``M_*``.
    aux : (AUX_SIZE,) layout ``AX_*``.
    X, F, theta, S, L : RLS's information form (``L`` its kept ``L D L^T`` factors); for Kalman ``X``
        holds the covariance ``P`` and ``S`` is scratch.
    phi, work : (p,) the regressor ``phi1``; scratch (the stage's raw terms, Kalman's gain).
    Q : (p, p) Kalman's process noise.
    sstate, last, count, vectors, mode, Ad, Bf, Bz : the stage (layouts ``CT_*``, ``V_*``; see
        :func:`regression_stage`) and the gradients' gains.
    codes, params : the regressor.
    position, velocity, acceleration, input : the sample.
    """
    # the plant regression y = theta . phi1
    y = regression_stage(sstate, last, count, Ad, Bf, Bz, codes, params, mode, vectors[V_COEF], work, aux, position,
                         velocity, acceleration, input, phi)
    if math.isnan(y):
        return SKIPPED, math.nan
    if method == M_RLS:
        # (21)/(24): the exact hold step on the plant regressor
        e = information_step(X, F, theta, phi, y, aux[AX_D], aux[AX_C], S, L)
        return (INFO_FAILED if math.isnan(e) else UPDATED), e
    if method == M_KALMAN:
        # predict-correct, Joseph form
        e = kalman_step(theta, X, phi, y, Q, aux[AX_R], S, work)
        return (SKIPPED if math.isnan(e) else UPDATED), e
    if method == M_NORMALIZED:
        # D = diag(1 / m) from the running mean squares
        normalized_gain(vectors[V_MS], vectors[V_GAIN], phi, count, aux[AX_ALPHA])
    # theta += step gain phi e (/ (rho + phi' diag(gain) phi))
    e = gradient_step(theta, phi, y, vectors[V_GAIN], aux[AX_RHO], aux[AX_STEP])
    return UPDATED, e
