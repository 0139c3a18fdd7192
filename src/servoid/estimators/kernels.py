"""Compiled kernels of the on-line estimators (numba, compiled lazily, cached).

Plain functions of arrays and scalars; see :mod:`servoid.estimators.information` for
the derivation of the exact hold step.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import njit

from ..control.kernels import pd_output
from ..models.kernels import evaluate_regressor, rk4_hold_from

__all__ = ["information_step", "kalman_step", "filter_stage_step", "gradient_step", "proposed_step", "proposed_settings",
           "new_proposed_state", "new_delay_line", "new_proposed_state_jit", "new_delay_line_jit", "STATE_SIZE", "SETTINGS_SIZE",
           "ST_W1", "ST_W2", "ST_U_E", "ST_EPS1", "ST_EPS2", "ST_DIVERGED", "ST_SAMPLES",
           "PC_MU1", "PC_MU2", "PC_MU3", "PC_D", "PC_C", "PC_H", "PC_SUBSTEPS", "PC_PLANT_REGRESSOR",
           "PC_DIVERGE_LIMIT", "PC_DELAY", "DL_X", "DL_U", "DL_W1", "DL_W2", "DL_W2DOT", "DL_PHI",
           "proposed_record_step",
           "record_proposed", "NOT_RUN"]


#: The smallest normal double: a pivot below it is subnormal, and its reciprocal overflows.
MIN_NORMAL = 2.2250738585072014e-308


@njit(cache=True, inline="always")
def information_step(X, F, theta, phi, y, d, c, S, L):
    r"""One exact hold step of the information form, in place; returns the residual.

    Parameters
    ----------
    X : (p, p) information matrix ``P^-1``, updated in place.
    F : (p,) information vector, updated in place.
    theta : (p,) estimates ``X^-1 F``, re-solved in place.
    phi, y : regressor and target held over the step.
    d, c : from ``forgetting_constants``.
    S : (p, p) scratch (its first row; its first two where the condition bound below runs, p >= 2).
    L : (p, p) state: the factorisation ``X = L D L^T`` (``L`` unit lower triangular, ``D`` diagonal
        and positive), ``L``'s strict lower triangle in place and the reciprocals ``1 / D_kk`` on the
        diagonal (no division in the solves), the strict upper triangle unused.  ``L[0, 0] = 0``
        marks it unknown: it is then factorised from ``X`` once (O(p^3)); whoever writes ``X`` from
        outside sets ``L[0, 0] = 0``.

    Returns
    -------
    ``y - phi . theta`` before the step, or NaN with ``X``, ``F``, ``theta`` unchanged: when the
    data are not finite (``L`` untouched), or when the new ``X`` would not be numerically positive
    definite (a pivot ``D_kk <= 1e-13 X_kk``, ``X_kk = 0``, a subnormal pivot, whose reciprocal overflows, or,
    where ``det C = prod_k D_kk / X_kk`` of the scaled ``X`` does not already prove it, its smallest eigenvalue
    bounded from below by ``1 / ||C^-1||_F`` beneath 1e-13: a condition number beyond about 1e13;
    ``L`` then marked unknown, to be refactorised from the unchanged ``X``).

    Notes
    -----
    The step is, (51)/(19) and (22),

    .. math::

        X^+ = d X + c \phi \phi^T, \qquad F^+ = d F + c \phi y, \qquad \theta^+ = (X^+)^{-1} F^+,

    and the factors follow without a new factorisation (O(p^2) instead of O(p^3)) and without a
    square root: ``d X = L (d D) L^T``, then the rank-one update ``L (d D) L^T + c phi phi^T =
    L^+ D^+ L^{+T}`` column by column (Gill, Golub, Murray & Saunders 1974, method C1; Fletcher &
    Powell 1974), with ``a_0 = c`` and ``w = phi``:

    .. math::

        p_k = w_k, \quad D^+_k = d D_k + a_k p_k^2, \quad \beta_k = a_k p_k / D^+_k, \quad
        a_{k+1} = a_k d D_k / D^+_k, \\
        w_i \leftarrow w_i - p_k L_{ik}, \qquad L^+_{ik} = L_{ik} + \beta_k w_i \quad (i > k).

    For an addition (``a_k > 0``) every new pivot ``D^+_k >= d D_k > 0``: the factorisation stays
    positive definite for every step size.  Each column costs one division (``1 / D^+_k``, kept);
    the Cholesky form's rank-one update (Givens rotations, LINPACK ``dchud``) needs a square root
    and a division per column, and the square roots were a third of the step's time at p = 4
    (``docs/performance.md``).  ``theta^+`` is then ``L^{-T} D^{-1} L^{-1} F^+``: two unit
    triangular solves and a scaling.  ``w`` is eliminated in ``S[0]``; ``X`` and ``F`` are written only when every
    pivot has passed.
    """
    p = theta.shape[0]
    resid = y
    for i in range(p):
        resid -= phi[i] * theta[i]
    if not math.isfinite(resid):
        return math.nan
    if not L[0, 0] > 0.0:
        # the factors are unknown: X = L D L^T, a fresh factorisation (once), the diagonal held as 1 / D_jj
        for j in range(p):
            s = X[j, j]
            for m in range(j):
                s -= L[j, m] * L[j, m] / L[m, m]
            # a pivot that is not numerically definite, or subnormal (its reciprocal would overflow)
            if not (s > 1e-13 * X[j, j] and s >= MIN_NORMAL):
                L[0, 0] = 0.0
                return math.nan
            inv = 1.0 / s
            for i in range(j + 1, p):
                s2 = X[i, j]
                for m in range(j):
                    s2 -= L[i, m] * L[j, m] / L[m, m]
                L[i, j] = s2 * inv
            L[j, j] = inv
    # w = phi, eliminated in S's first row; a = c
    for i in range(p):
        S[0, i] = phi[i]
    a = c
    # det C = prod_k D+_k / X+_kk for the scaled X+ (C = diag^-1/2 X+ diag^-1/2, trace p)
    det = 1.0
    for k in range(p):
        pk = S[0, k]
        # d D_k, and the new pivot D+_k = d D_k + a_k p_k^2
        dk = d / L[k, k]
        dn = dk + a * pk * pk
        # (51)/(19) on the diagonal, X+_kk = d X_kk + c phi_k^2; pivot test: D+_k <= 1e-13 X+_kk means cond(X+)
        # beyond ~1e13, not numerically definite (and X+_kk = 0, underflowed, where the rounded factors alone
        # would not notice)
        xkk = d * X[k, k] + c * (phi[k] * phi[k])
        # (a subnormal pivot counts as lost: its reciprocal would overflow and the solve give inf * 0)
        if not (dn > 1e-13 * xkk and xkk > 0.0 and dn >= MIN_NORMAL):
            # columns before k are already updated: the factors become unknown (refactorised from X)
            L[0, 0] = 0.0
            return math.nan
        det *= dn / xkk
        inv = 1.0 / dn
        # beta_k = a_k p_k / D+_k,  a_{k+1} = a_k d D_k / D+_k
        b = a * pk * inv
        a = a * dk * inv
        for i in range(k + 1, p):
            # w_i = w_i - p_k L_ik,  L+_ik = L_ik + beta_k w_i
            wi = S[0, i] - pk * L[i, k]
            S[0, i] = wi
            L[i, k] += b * wi
        L[k, k] = inv
    if det < 2.8e-13 and p > 1:
        # the pivot ratios D+_k / X+_kk only bound lambda_min(C) from above (CI's fuzz accepted ratios of 1.3e-13
        # with lambda_min(C) at rounding level: 6 of 1000 hard cases no longer Cholesky-definite).  From below: the
        # other eigenvalues of C multiply to less than e (their sum is below p), so lambda_min(C) >= det C / e, and
        # det C >= 2.8e-13 proves lambda_min(C) > 1e-13 with nothing more.  Otherwise lambda_min(C) >= 1 / ||C^-1||_F,
        # ||C^-1||_F^2 = sum_ij X+_ii X+_jj [X+^-1]_ij^2: column j of X+^-1 from the new factors into S[0], the roots
        # of the new diagonal into S[1]; beneath 1e-13 (cond beyond ~1e13) the step is refused like a failed pivot
        for i in range(p):
            S[1, i] = math.sqrt(d * X[i, i] + c * (phi[i] * phi[i]))
        fro = 0.0
        for j in range(p):
            for i in range(p):
                # L z = e_j, unit forward substitution
                s = 1.0 if i == j else 0.0
                for m in range(i):
                    s -= L[i, m] * S[0, m]
                S[0, i] = s
            for i in range(p - 1, -1, -1):
                # D L^T z' = z: scaling and unit back substitution
                s = S[0, i] * L[i, i]
                for m in range(i + 1, p):
                    s -= L[m, i] * S[0, m]
                S[0, i] = s
            for i in range(p):
                v = S[0, i] * S[1, i] * S[1, j]
                fro += v * v
        if not fro < 1e26:
            L[0, 0] = 0.0
            return math.nan
    # accept the step: (51)/(19): X = d X + c phi phi^T, every entry by the one expression whose product
    # phi_i phi_j is the same number for (i, j) and (j, i), so X stays exactly symmetric (a whole row at a time,
    # which the compiler vectorises: 77 against 86 ns per step at p = 4, against mirroring the upper triangle);
    # (22): F = d F + c phi y
    for i in range(p):
        pi = phi[i]
        for j in range(p):
            X[i, j] = d * X[i, j] + c * (pi * phi[j])
        F[i] = d * F[i] + c * phi[i] * y
    # (22): theta = X^-1 F = L^-T D^-1 L^-1 F, unit forward substitution, scaling, unit back substitution
    for i in range(p):
        s = F[i]
        for m in range(i):
            s -= L[i, m] * theta[m]
        theta[i] = s
    for i in range(p - 1, -1, -1):
        s = theta[i] * L[i, i]
        for m in range(i + 1, p):
            s -= L[m, i] * theta[m]
        theta[i] = s
    return resid


@njit(cache=True, inline="always")
def kalman_step(theta, P, phi, y, Q, R, Pp, K):
    """One predict-correct step in place (Joseph form); returns the innovation ``y - phi . theta``.

    ``Q`` (p, p) process noise, ``R`` the measurement variance, ``Pp`` (p, p) and ``K`` (p,)
    scratch.  NaN with nothing changed when the data are not finite.
    """
    p = theta.shape[0]
    e = y
    for i in range(p):
        e -= phi[i] * theta[i]
    if not math.isfinite(e):
        return math.nan
    # predict: P- = P + Q
    for i in range(p):
        for j in range(p):
            Pp[i, j] = P[i, j] + Q[i, j]
    # gain: K = P- phi / (phi' P- phi + R)
    s = R
    for i in range(p):
        v = 0.0
        for j in range(p):
            v += Pp[i, j] * phi[j]
        K[i] = v
        s += phi[i] * v
    for i in range(p):
        K[i] /= s
    for i in range(p):
        theta[i] += K[i] * e
    # Joseph form: P = A P- A' + R K K', A = I - K phi'.  With g = P- phi (= s K):
    # M = A P- = P- - K g';  P = M A' + R K K' = M - (M phi) K' + R K K'
    for i in range(p):
        for j in range(p):
            Pp[i, j] -= K[i] * s * K[j]
    for i in range(p):
        mphi = 0.0
        for m in range(p):
            mphi += Pp[i, m] * phi[m]
        for j in range(p):
            P[i, j] = Pp[i, j] - mphi * K[j] + R * K[i] * K[j]
    for i in range(p):
        for j in range(i + 1, p):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v
    return e


@njit(cache=True, inline="always")
def filter_stage_step(state, last, Ad, Bf, Bz, codes, params, mode, coef, position, velocity, input, raw, phi,
                      r1, r2, started):
    """One sample of the state-variable filter stage; writes ``phi`` and returns the target.

    ``state[0]`` filters the position, ``state[1 + i]`` term ``i``; ``last[0]`` and
    ``last[1 + i]`` hold the previous sample's values.  Each channel first advances from the
    previous sample to this one, exactly for its signal's hold: a first-order hold
    (linear between samples: ``z(k) = Ad z(k-1) + B0 v(k-1) + B1 v(k)``, ``Bf = [B0 B1]``)
    for the position and every term of position or velocity, which vary continuously, and a
    zero-order hold (``z(k) = Ad z(k-1) + Bz v(k-1)``) for the input and the constant, which
    the plant sees held.  Then the outputs are read at the sample.  ``started = 0`` starts
    every channel at rest at its first value.  Terms that are nonlinear in the velocity
    are evaluated at ``velocity`` (the derivative source's), linear ones are ``s H[x]``.
    """
    p = phi.shape[0]
    evaluate_regressor(codes, params, position, velocity, input, raw)
    if started == 0:
        state[0, 0] = position
        state[0, 1] = 0.0
        for i in range(p):
            state[1 + i, 0] = raw[i]
            state[1 + i, 1] = 0.0
    else:
        # the position channel, first-order hold from x(k-1) to x(k)
        z0, z1 = state[0, 0], state[0, 1]
        state[0, 0] = Ad[0, 0] * z0 + Ad[0, 1] * z1 + Bf[0, 0] * last[0] + Bf[0, 1] * position
        state[0, 1] = Ad[1, 0] * z0 + Ad[1, 1] * z1 + Bf[1, 0] * last[0] + Bf[1, 1] * position
        for i in range(p):
            s0, s1 = state[1 + i, 0], state[1 + i, 1]
            if mode[i] == 3:
                # input or constant: held over the sample
                state[1 + i, 0] = Ad[0, 0] * s0 + Ad[0, 1] * s1 + Bz[0] * last[1 + i]
                state[1 + i, 1] = Ad[1, 0] * s0 + Ad[1, 1] * s1 + Bz[1] * last[1 + i]
            else:
                state[1 + i, 0] = Ad[0, 0] * s0 + Ad[0, 1] * s1 + Bf[0, 0] * last[1 + i] + Bf[0, 1] * raw[i]
                state[1 + i, 1] = Ad[1, 0] * s0 + Ad[1, 1] * s1 + Bf[1, 0] * last[1 + i] + Bf[1, 1] * raw[i]
    last[0] = position
    for i in range(p):
        last[1 + i] = raw[i]
    z0, z1 = state[0, 0], state[0, 1]
    # target y = s^2 H[x] = r2 (x - z) - r1 z' at the sample
    y = r2 * (position - z0) - r1 * z1
    for i in range(p):
        if mode[i] == 0:
            # H[c x] = c z
            phi[i] = coef[i] * z0
        elif mode[i] == 1:
            # H[c x'] = c z'
            phi[i] = coef[i] * z1
        else:
            # H[phi_i] from the filtered values of the term
            phi[i] = state[1 + i, 0]
    return y


@njit(cache=True, inline="always")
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


#: Status codes of :func:`proposed_step`.
SKIPPED, UPDATED, INFO_FAILED, DIVERGED = 0, 1, 2, 3

# ---------------------------------------------------------------------------
# The proposed identifier's arrays: one definition of each layout
# ---------------------------------------------------------------------------

#: ``state`` (float64, :data:`STATE_SIZE`): the estimation system and the kernel's own counters.
ST_W1, ST_W2, ST_U_E, ST_EPS1, ST_EPS2, ST_DIVERGED, ST_SAMPLES = 0, 1, 2, 3, 4, 5, 6
STATE_SIZE = 7

#: ``settings`` (float64, :data:`SETTINGS_SIZE`): the gains and constants of one run (:func:`proposed_settings`).
PC_MU1, PC_MU2, PC_MU3, PC_D, PC_C, PC_H, PC_SUBSTEPS, PC_PLANT_REGRESSOR, PC_DIVERGE_LIMIT, PC_DELAY = range(10)
SETTINGS_SIZE = 10

#: ``delay_line`` rows (``D + 1`` of them): ``(x, u, w1, w2, w2', phi2...)`` at one sample (with ``D = 0`` the one row
#: holds ``w2'`` only: the comparison reads the sample's own values).
DL_X, DL_U, DL_W1, DL_W2, DL_W2DOT, DL_PHI = 0, 1, 2, 3, 4, 5


def proposed_settings(mu1: float, mu2: float, mu3: float, d: float, c: float, sample_time: float, substeps: int,
                      plant_regressor: bool, diverge_limit: float, delay_samples: int) -> np.ndarray:
    """The ``settings`` array of :func:`proposed_step` (layout ``PC_*``)."""
    out = np.empty(SETTINGS_SIZE)
    out[PC_MU1], out[PC_MU2], out[PC_MU3] = mu1, mu2, mu3
    out[PC_D], out[PC_C], out[PC_H] = d, c, sample_time
    out[PC_SUBSTEPS] = float(substeps)
    out[PC_PLANT_REGRESSOR] = float(plant_regressor)
    out[PC_DIVERGE_LIMIT] = diverge_limit
    out[PC_DELAY] = float(delay_samples)
    return out


def new_proposed_state():
    """A fresh ``state`` (layout ``ST_*``): no estimation-system state yet, not diverged, no sample seen."""
    state = np.full(STATE_SIZE, np.nan)
    state[ST_DIVERGED] = 0.0
    state[ST_SAMPLES] = 0.0
    return state


def new_delay_line(delay_samples, p):
    """A zeroed ``delay_line`` of ``delay_samples + 1`` rows for ``p`` parameters (layout ``DL_*``)."""
    return np.zeros((delay_samples + 1, DL_PHI + p))


#: The same two, compiled, for fused kernels (the Python forms serve the estimator classes).
new_proposed_state_jit = njit(cache=True)(new_proposed_state)
new_delay_line_jit = njit(cache=True)(new_delay_line)


@njit(cache=True, inline="always")
def proposed_step(state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings,
                  controller_settings, delay_line, position, velocity, acceleration, input, reference,
                  reference_velocity):
    """One sample of the proposed identifier (6), (29), (48)-(51); returns ``(status, e)``.

    ``state`` (layout ``ST_*``: ``w1, w2, u_e, eps1, eps2, diverged, samples seen``),
    ``controller_memory`` the estimation system's controller memory, ``settings`` (layout ``PC_*``,
    :func:`proposed_settings`: ``mu1, mu2, mu3, d, c, h, substeps, plant_regressor, diverge_limit,
    D``), ``controller_settings`` the controller (see ``servoid.control.kernels``);
    ``X, F, theta, S, L`` the information form (``L`` the kept ``L D L^T`` factors of ``X``, see
    :func:`information_step`).  With
    ``plant_regressor = 1`` the update uses ``phi1 = phi(x, xi2, u)`` (the RMC reconstruction).

    Delay-consistent comparison: when the derivative source refers to ``t - D h`` (a
    delayed differentiator), the plant's position and input and the estimation system's
    ``w1, w2, w2', phi2`` pass through ``delay_line`` (``D + 1`` rows, layout ``DL_*``) and are
    compared at that same instant; ``D = 0`` is the published, undelayed comparison (the sample's own
    values, and the line's one row keeps ``w2'`` alone, for the callers that read the target back).
    """
    if state[ST_DIVERGED] != 0.0:
        return SKIPPED, math.nan
    w1, w2 = state[ST_W1], state[ST_W2]
    if math.isnan(w1):
        w1, w2 = position, 0.0
    h = settings[PC_H]
    p = theta.shape[0]
    # (29): the estimation system's own PD controller
    u_e = pd_output(controller_settings, controller_memory, w1, w2, reference, reference_velocity, 0.0, h)
    state[ST_U_E] = u_e
    # (50): phi2 from estimation-system signals only
    evaluate_regressor(codes, params, w1, w2, u_e, phi)
    # (6): w2' = theta_hat . phi2
    w2dot = 0.0
    for i in range(p):
        w2dot += theta[i] * phi[i]
    D = int(settings[PC_DELAY])
    k = int(state[ST_SAMPLES])
    state[ST_SAMPLES] = k + 1
    if D == 0:
        # the published, undelayed comparison: this sample's own values, not a round trip through the delay line
        # (about 0-25 ns per sample in the measurements of docs/performance.md); the row keeps w2' alone, which
        # the callers read back for the target (its other columns are not written and hold zeros)
        delay_line[0, DL_W2DOT] = w2dot
        xd, ud, w1d, w2d, w2dotd = position, input, w1, w2, w2dot
    else:
        # delay line: the comparison happens at t - D h
        slot = k % (D + 1)
        delay_line[slot, DL_X], delay_line[slot, DL_U] = position, input
        delay_line[slot, DL_W1], delay_line[slot, DL_W2], delay_line[slot, DL_W2DOT] = w1, w2, w2dot
        for i in range(p):
            delay_line[slot, DL_PHI + i] = phi[i]
        old = (k - D) % (D + 1)
        xd, ud = delay_line[old, DL_X], delay_line[old, DL_U]
        w1d, w2d, w2dotd = delay_line[old, DL_W1], delay_line[old, DL_W2], delay_line[old, DL_W2DOT]
    status = SKIPPED
    e = math.nan
    state[ST_EPS1] = math.nan
    state[ST_EPS2] = math.nan
    if k >= D and not (math.isnan(velocity) or math.isnan(acceleration)):
        mu1, mu2, mu3 = settings[PC_MU1], settings[PC_MU2], settings[PC_MU3]
        # (9): eps = plant - estimation system (at the derivative source's instant)
        eps1 = xd - w1d
        eps2 = velocity - w2d
        state[ST_EPS1] = eps1
        state[ST_EPS2] = eps2
        # (49): e = mu1 eps1 + mu2 eps2 + mu3 (xi2' - w2')
        e = mu1 * eps1 + mu2 * eps2 + mu3 * (acceleration - w2dotd)
        # (48)/(21): exact hold step, target y = w2' + e / mu3
        y = w2dotd + e / mu3
        if settings[PC_PLANT_REGRESSOR] != 0.0:
            evaluate_regressor(codes, params, xd, velocity, ud, phi1)
        elif D == 0:
            for i in range(p):
                phi1[i] = phi[i]
        else:
            for i in range(p):
                phi1[i] = delay_line[old, DL_PHI + i]
        r = information_step(X, F, theta, phi1, y, settings[PC_D], settings[PC_C], S, L)
        status = INFO_FAILED if math.isnan(r) else UPDATED
    # (6): advance the estimation system over the sample, u_e held, with the updated estimates; its first RK4
    # stage theta . phi2(w1, w2, u_e) from the phi2 above (the terms do not depend on theta: one evaluation less,
    # the same sum as acceleration's, bit for bit)
    a1 = 0.0
    for i in range(p):
        a1 += theta[i] * phi[i]
    w1n, w2n = rk4_hold_from(theta, codes, params, w1, w2, a1, u_e, h, int(settings[PC_SUBSTEPS]), work)
    state[ST_W1] = w1n
    state[ST_W2] = w2n
    if not (abs(w1n - position) <= settings[PC_DIVERGE_LIMIT] * (1.0 + abs(position)) and math.isfinite(w2n)):
        state[ST_DIVERGED] = 1.0
        if status != INFO_FAILED:
            status = DIVERGED
    return status, e


#: Status of a record loop that stopped *before* sample ``k`` (the caller runs that sample through ``update``).
NOT_RUN = -9


@njit(cache=True, inline="always")
def record_proposed(k, status, e, state, delay_line, theta, phi1, settings, theta_out, error_out, phi_out, target_out):
    """Write what ``OnlineEstimator.run`` records for sample ``k`` of the proposed identifier's step
    (``phi_out, target_out`` hold NaN where it did not update)."""
    # row by row in explicit loops: numba's slice assignment costs about 20 ns per row
    for i in range(theta.shape[0]):
        theta_out[k, i] = theta[i]
    if (status == UPDATED or status == DIVERGED) and not math.isnan(e):
        error_out[k] = e
        for i in range(phi1.shape[0]):
            phi_out[k, i] = phi1[i]
        D = int(settings[PC_DELAY])
        # the target y = w2'(t - D h) + e / mu3: the delay line's row of this comparison
        row = 0 if D == 0 else (int(state[ST_SAMPLES]) - 1 - D) % (D + 1)
        target_out[k] = delay_line[row, DL_W2DOT] + e / settings[PC_MU3]
    else:
        error_out[k] = math.nan


@njit(cache=True, inline="always")
def proposed_record_step(k, state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings,
                         controller_settings, delay_line, x, v, a, u, r, rv, theta_out, error_out, phi_out,
                         target_out):
    """Sample ``k`` of a record through :func:`proposed_step`, recorded by :func:`record_proposed`; returns
    ``(status, e, handed_back)``: ``handed_back`` for ``INFO_FAILED`` and ``DIVERGED`` (not recorded: the
    caller handles the status and records)."""
    # (6), (29), (48)-(51) on sample k
    status, e = proposed_step(state, controller_memory, X, F, theta, phi, phi1, S, L, work, codes, params, settings,
                              controller_settings, delay_line, x[k], v[k], a[k], u[k], r[k], rv[k])
    if status == INFO_FAILED or status == DIVERGED:
        return status, e, True
    record_proposed(k, status, e, state, delay_line, theta, phi1, settings, theta_out, error_out, phi_out, target_out)
    return status, e, False
