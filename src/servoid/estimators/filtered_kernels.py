"""Compiled kernels of the derivative-free (filtered) variant of the proposed identifier.

Plain functions of arrays and scalars, compiled lazily by numba and cached.  The maths is
derived in ``docs/derivative-free.md`` and summarised in
:mod:`servoid.estimators.filtered`; equation numbers are those of Miranda-Colorado (2018),
``(F1)``-``(F7)`` those of the document.

Every filter channel is ``H(s) = r2 / (s^2 + r1 s + r2)`` in the state form
``z' = A z + B v``, ``z = (H[v], s H[v])``, ``A = [[0, 1], [-r2, -r1]]``, ``B = (0, r2)``,
discretised *exactly* for an input ``v`` that is linear between two samples (first-order
hold)::

    z(k+1) = Ad z(k) + B0 v(k) + B1 v(k+1)                                     (F5)

``Bd[:, 0] = B0`` and ``Bd[:, 1] = B1`` (see :func:`servoid.estimators.filtered.foh_matrices`).
A term that is held over the sample (the estimation system's input ``u_e``) has equal end
values, for which (F5) is the exact zero-order-hold step.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ..control.kernels import pd_output
from ..models.kernels import evaluate_regressor, rk4_hold
from .kernels import DIVERGED, INFO_FAILED, SKIPPED, UPDATED, information_step

__all__ = ["foh_advance", "filtered_step", "filtered_target", "filtered_run", "filtered_settings", "new_filtered_state", "SKIPPED", "UPDATED",
           "INFO_FAILED", "DIVERGED", "FORM_ERROR", "FORM_AUGMENTED", "FILTERED_STATE_SIZE", "FILTERED_SETTINGS_SIZE",
           "FS_W1", "FS_W2", "FS_U_E", "FS_EPS1", "FS_E_F", "FS_SWAP", "FS_DIVERGED", "FS_SAMPLES",
           "FC_MU1", "FC_MU2", "FC_MU3", "FC_D", "FC_C", "FC_H", "FC_SUBSTEPS", "FC_DIVERGE_LIMIT", "FC_R1", "FC_R2",
           "FC_WARMUP", "FC_FORM"]

#: ``settings[FC_FORM]``: the update's target.  ``FORM_ERROR``: ``y_f = theta_hat . phi_f + e_f / mu3``
#: (the filtered (48), with the swapping approximation); ``FORM_AUGMENTED``: ``y_f = H[y]``, the
#: filtered target of (22), i.e. (48) driven by the augmented error ``e_f / mu3 + swap``
#: (an exact linear regression in the true parameters).
FORM_ERROR, FORM_AUGMENTED = 0.0, 1.0

#: ``state`` (float64, :data:`FILTERED_STATE_SIZE`) of :func:`filtered_step`.
FS_W1, FS_W2, FS_U_E, FS_EPS1, FS_E_F, FS_SWAP, FS_DIVERGED, FS_SAMPLES = range(8)
FILTERED_STATE_SIZE = 8

#: ``settings`` (float64, :data:`FILTERED_SETTINGS_SIZE`) of :func:`filtered_step` (:func:`filtered_settings`).
(FC_MU1, FC_MU2, FC_MU3, FC_D, FC_C, FC_H, FC_SUBSTEPS, FC_DIVERGE_LIMIT, FC_R1, FC_R2, FC_WARMUP,
 FC_FORM) = range(12)
FILTERED_SETTINGS_SIZE = 12


def filtered_settings(mu1: float, mu2: float, mu3: float, d: float, c: float, sample_time: float, substeps: int,
                      diverge_limit: float, r1: float, r2: float, warmup_samples: int, form: float) -> np.ndarray:
    """The ``settings`` array of :func:`filtered_step` (layout ``FC_*``)."""
    out = np.empty(FILTERED_SETTINGS_SIZE)
    out[FC_MU1], out[FC_MU2], out[FC_MU3] = mu1, mu2, mu3
    out[FC_D], out[FC_C], out[FC_H] = d, c, sample_time
    out[FC_SUBSTEPS] = float(substeps)
    out[FC_DIVERGE_LIMIT] = diverge_limit
    out[FC_R1], out[FC_R2] = r1, r2
    out[FC_WARMUP] = float(warmup_samples)
    out[FC_FORM] = form
    return out


def new_filtered_state() -> np.ndarray:
    """A fresh ``state`` (layout ``FS_*``): no estimation-system state yet, not diverged, no sample seen."""
    state = np.full(FILTERED_STATE_SIZE, np.nan)
    state[FS_DIVERGED] = 0.0
    state[FS_SAMPLES] = 0.0
    return state


@njit(cache=True, inline="always")
def foh_advance(z, row, Ad, Bd, v0, v1):
    """Advance filter channel ``z[row] = (H[v], s H[v])`` over one sample, in place.

    ``v`` is linear from ``v0`` (start of the sample) to ``v1`` (end): the exact step (F5)
    ``z <- Ad z + B0 v0 + B1 v1``, ``B0 = Bd[:, 0]``, ``B1 = Bd[:, 1]``.
    """
    z0, z1 = z[row, 0], z[row, 1]
    # (F5): exact first-order-hold step of z' = A z + B v
    z[row, 0] = Ad[0, 0] * z0 + Ad[0, 1] * z1 + Bd[0, 0] * v0 + Bd[0, 1] * v1
    z[row, 1] = Ad[1, 0] * z0 + Ad[1, 1] * z1 + Bd[1, 0] * v0 + Bd[1, 1] * v1


@njit(cache=True, inline="always")
def filtered_step(state, controller_memory, fz, fin, X, F, theta, phi, ph, S, L, work, codes, params, settings,
                  ccfg, Ad, Bd, position, reference, reference_velocity):
    """One sample of the derivative-free identifier; returns ``(status, e_f)``.

    With ``eps1 = x - w1`` (9) and the channels ``fz[0] = (H[eps1], s H[eps1])``,
    ``fz[1] = (H[x], s H[x])``, ``fz[2 + i] = (H[phi2_i], s H[phi2_i])``, per sample ``t_k``:

        u_e   = kp (r - w1) + kd (r' - w2)                                   (29)
        phi2  = phi(w1, w2, u_e)                                             (50)
        phi_f = H[phi2]                                                      (F3)
        s^2 H[v] = r2 (v - H[v]) - r1 s H[v]        (the filter's own ODE)
        e_f   = mu1 H[eps1] + mu2 s H[eps1] + mu3 s^2 H[eps1] = H[e]          (49), (F1)
        y_f   = theta_hat . phi_f + e_f / mu3                      (form 0, "error", (F4))
        y_f   = s^2 H[x] + (mu1 H[eps1] + mu2 s H[eps1]) / mu3     (form 1, "augmented", (F6))
        X <- d X + c phi_f phi_f^T,  F <- d F + c phi_f y_f,  theta_hat = X^-1 F   (51)/(22)

    then the estimation system (6) is advanced over the sample by RK4 with ``u_e`` held and
    the new estimates, and the regressor channels with ``phi2`` linear from its value at
    ``t_k`` to its value at ``t_{k+1}`` (``u_e`` held): (F5).  The plant's velocity and
    acceleration are never used.

    Parameters
    ----------
    state : (8,) layout ``FS_*``: ``(w1, w2, u_e, eps1, e_f, swap, diverged, samples seen)``; ``swap`` is the
        swapping term ``y_f(form 1) - y_f(form 0) = H[theta_hat . phi2] - theta_hat . phi_f`` (F7).
    controller_memory : (2,) the estimation system's controller memory.
    fz : (p + 2, 2) filter channel states.
    fin : (2,) the previous ``eps1`` and ``x``.
    X, F, theta, S, L : the information form (``L`` the kept ``L D L^T`` factors of ``X``), see
        :func:`servoid.estimators.kernels.information_step`.
    phi : (p,) receives ``phi_f``.
    ph : (2, p) scratch (``phi2`` at both ends of the sample).
    work : (p,) scratch.
    codes, params : the regressor (``servoid.models.kernels``).
    settings : layout ``FC_*`` (:func:`filtered_settings`): ``(mu1, mu2, mu3, d, c, h, substeps,
        diverge_limit, r1, r2, warmup_samples, form)``.
    ccfg : the controller (``servoid.control.kernels``).
    Ad, Bd : (2, 2) the exact first-order-hold discretisation (F5).
    position, reference, reference_velocity : the sample.
    """
    if state[FS_DIVERGED] != 0.0:
        return SKIPPED, math.nan
    p = theta.shape[0]
    r1, r2 = settings[FC_R1], settings[FC_R2]
    k = state[FS_SAMPLES]
    if k == 0.0:
        # first sample: the estimation system starts at rest at the measured position; the
        # eps1 and x channels at rest at their first values, the regressor channels at zero
        # (F2): with the plant at rest at t = 0 the filtered relations hold with no transient
        if math.isnan(state[FS_W1]):
            state[FS_W1] = position
            state[FS_W2] = 0.0
        eps1 = position - state[FS_W1]
        fz[0, 0], fz[0, 1] = eps1, 0.0
        fz[1, 0], fz[1, 1] = position, 0.0
        for i in range(p):
            fz[2 + i, 0] = 0.0
            fz[2 + i, 1] = 0.0
    else:
        # (9): eps1 = x - w1 at the sample
        eps1 = position - state[FS_W1]
        # (F5): the eps1 and x channels over [t_{k-1}, t_k], inputs linear between the samples
        foh_advance(fz, 0, Ad, Bd, fin[0], eps1)
        foh_advance(fz, 1, Ad, Bd, fin[1], position)
    fin[0] = eps1
    fin[1] = position
    state[FS_SAMPLES] = k + 1.0
    state[FS_EPS1] = eps1
    w1, w2 = state[FS_W1], state[FS_W2]
    h = settings[FC_H]
    # (29): the estimation system's own PD controller
    u_e = pd_output(ccfg, controller_memory, w1, w2, reference, reference_velocity, 0.0, h)
    state[FS_U_E] = u_e
    # (50): phi2 at t_k, the start value of this sample's regressor channels
    evaluate_regressor(codes, params, w1, w2, u_e, ph[0])
    # (F3): phi_f = H[phi2] at t_k; (6) filtered: theta_hat . phi_f
    pred = 0.0
    for i in range(p):
        phi[i] = fz[2 + i, 0]
        pred += theta[i] * phi[i]
    mu1, mu2, mu3 = settings[FC_MU1], settings[FC_MU2], settings[FC_MU3]
    ze, zed = fz[0, 0], fz[0, 1]
    # (F1): e_f = H[e] = mu1 H[eps1] + mu2 s H[eps1] + mu3 s^2 H[eps1]
    e_f = mu1 * ze + mu2 * zed + mu3 * (r2 * (eps1 - ze) - r1 * zed)
    state[FS_E_F] = e_f
    # (F4): target of the filtered (48); (F6): filtered target of (22), s^2 H[x] from the x channel
    y_err = pred + e_f / mu3
    y_reg = r2 * (position - fz[1, 0]) - r1 * fz[1, 1] + (mu1 * ze + mu2 * zed) / mu3
    # (F7): the swapping term, measured
    state[FS_SWAP] = y_reg - y_err
    status = SKIPPED
    if k >= settings[FC_WARMUP]:
        y = y_reg if settings[FC_FORM] == FORM_AUGMENTED else y_err
        # (51)/(22): the exact hold step with phi_f and y_f held over the sample
        r = information_step(X, F, theta, phi, y, settings[FC_D], settings[FC_C], S, L)
        status = INFO_FAILED if math.isnan(r) else UPDATED
    # (6): advance the estimation system over the sample, u_e held, the new estimates
    w1n, w2n = rk4_hold(theta, codes, params, w1, w2, u_e, h, int(settings[FC_SUBSTEPS]), work)
    state[FS_W1] = w1n
    state[FS_W2] = w2n
    # (50) at t_{k+1}^- (u_e still held), then (F5): the regressor channels over [t_k, t_{k+1}]
    evaluate_regressor(codes, params, w1n, w2n, u_e, ph[1])
    for i in range(p):
        foh_advance(fz, 2 + i, Ad, Bd, ph[0, i], ph[1, i])
    if not (abs(w1n - position) <= settings[FC_DIVERGE_LIMIT] * (1.0 + abs(position)) and math.isfinite(w2n)):
        # the estimation system left the plant: hold the estimates from now on (state[FS_DIVERGED] tells)
        state[FS_DIVERGED] = 1.0
        if status == UPDATED:
            status = DIVERGED
    return status, e_f


@njit(cache=True, inline="always")
def filtered_target(prev, phi, e_f, mu3, swap, augmented):
    """The target of a step (``OnlineEstimator.target``): (F4) ``theta_prev . phi_f + e_f / mu3``, plus the
    swapping term for (F6) when ``augmented``."""
    y = 0.0
    for i in range(phi.shape[0]):
        y += prev[i] * phi[i]
    y += e_f / mu3
    return y + swap if augmented else y


@njit(cache=True)
def filtered_run(state, controller_memory, fz, fin, X, F, theta, prev, phi, ph, S, L, work, codes, params, settings,
                 ccfg, Ad, Bd, x, r, rv, start, theta_out, error_out, phi_out, target_out):
    """Samples ``start, start + 1, ...`` through :func:`filtered_step`, recorded as ``OnlineEstimator.run``
    records them (``prev`` receives the estimates before each step).

    Returns ``(k, status, e_f)``: ``k = n`` when done; else sample ``k`` was stepped and either refused
    (``INFO_FAILED``) or set the diverged flag, which the caller handles and records.
    """
    n = x.shape[0]
    augmented = settings[FC_FORM] == FORM_AUGMENTED
    for k in range(start, n):
        for i in range(theta.shape[0]):
            prev[i] = theta[i]
        was = state[FS_DIVERGED]
        # (F1)-(F7), (51)/(22) on sample k
        status, e = filtered_step(state, controller_memory, fz, fin, X, F, theta, phi, ph, S, L, work, codes, params,
                                  settings, ccfg, Ad, Bd, x[k], r[k], rv[k])
        if status == INFO_FAILED or (state[FS_DIVERGED] != 0.0 and was == 0.0):
            return k, status, e
        for i in range(theta.shape[0]):
            theta_out[k, i] = theta[i]
        if (status == UPDATED or status == DIVERGED) and not math.isnan(e):
            error_out[k] = e
            for i in range(phi.shape[0]):
                phi_out[k, i] = phi[i]
            target_out[k] = filtered_target(prev, phi, e, settings[FC_MU3], state[FS_SWAP], augmented)
        else:
            error_out[k] = math.nan
    return n, UPDATED, math.nan
