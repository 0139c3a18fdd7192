r"""How far an identification result can be trusted: per-parameter standard deviations and warnings.

Every method of servoid ends with a least-squares-type regression: per active sample ``k``
a regressor ``phi_k`` and a target ``y_k`` (``EstimatorHistory.extras['phi']`` and
``['target']``; the batch LS's rows after filtering and decimation), fitted as
``y ~ phi . theta``.  :func:`assess` turns that record into standard deviations and into
warnings that name the parameters concerned.  ``docs/uncertainty.md`` explains the choices.

Standard deviations
-------------------
With forgetting ``lam`` per ``T`` (rate ``gamma = -ln(lam) / T``) the on-line estimate weighs
sample ``k`` by ``w_k = lam^((t_N - t_k) / T) = exp(-gamma (t_N - t_k))``.  With the residual
at the final estimate ``r_k = y_k - phi_k . theta_N`` and the score ``s_k = w_k phi_k r_k``:

.. math::

    M = \sum_k w_k \varphi_k \varphi_k^\top, \qquad
    \hat\theta_{\mathrm{LS}} = \theta_N + M^{-1} \textstyle\sum_k s_k,

    \operatorname{cov}\hat\theta = M^{-1} \Big[ \tfrac{B}{B - 1} \sum_{b=1}^{B} (S_b - \bar S)(S_b - \bar S)^\top
        + \big(\textstyle\sum_k s_k\big)\big(\textstyle\sum_k s_k\big)^\top \Big] M^{-1},
    \qquad S_b = \sum_{k \in b} s_k,

with ``B`` contiguous batches of ``L`` samples (batch means of the score: a sandwich, or
cluster-robust, covariance whose "meat" is the long-run covariance of the score).  Why:

* the weights appear in the score, so the effective sample count under forgetting is exact
  (with ``w = 1`` and white residuals the formula is the textbook ``sigma^2 (Phi^T Phi)^-1``;
  with forgetting it is ``X^-1 (sum w_k^2 phi phi^T sigma^2) X^-1``, an effective count
  ``(sum w)^2 / sum w^2``);
* the residuals are *coloured* (differentiator and filter outputs, the estimation system's
  slow state errors): batch sums of ``L >= 10 tau`` samples, ``tau`` the integrated
  autocorrelation time of the score (Sokal's automatic window, ``M >= 5 tau``), are nearly
  independent, so their spread is the long-run variance including every correlation,
  negative lobes of a differentiated noise as well as slow model errors; at least 20 batches
  are kept (``L <= N / 20``), and the interval uses Student's ``t`` with ``B_eff - p``
  degrees of freedom (``B_eff = (sum_b W_b)^2 / sum_b W_b^2``, ``W_b`` the batch's weight):
  ``std`` is scaled by ``t_{0.975, B_eff - p} / 1.96`` so that ``theta +/- 1.96 std`` is the
  95 % interval;
* ``sum_k s_k = M (theta_LS - theta_N)`` is the distance of the method's estimate from the
  least-squares solution of its own regression (0 for the least-squares methods up to the
  prior ``P0``; the lag of a gradient method): it is added in full, so a method that has not
  reached its own solution says so in its std.  For the gradient methods the result is the
  *LS-equivalent* sandwich on their regressor and target, not the variance of the gradient
  recursion itself.

Warnings (each names its parameters)
------------------------------------
(a) *still moving*: ``|theta_N - theta(t_N - 0.2 (t_N - t_0))| > 3 std`` and above 25 % of the tolerance;
(b) *excitation too weak*: variance inflation ``[C^-1]_ii > 1e4`` of the correlation-normalised
    information ``C = D^-1/2 M D^-1/2`` (its column is more than 99.99 % explained by the others);
(c) *residual far above the noise floor*: the (finite) std is more than ``FLOOR_RATIO`` times the std
    the sensor's noise alone would give (quantisation ``q^2 / 12`` plus ``noise_std^2``, passed
    through the method's target by running its derivative source on white noise once; for the
    model-corrected batch LS also through the controller's command into its input column,
    :func:`input_noise_floor`; not issued for the plant-regression methods, rls, kalman and the gradients, when
    their twins leave the record's residual: the excess is then the method's own signal path), or
    *residual not white where it matters*: lag-1 correlation of the score's sums over 20 long
    batches beyond ``3 / sqrt(20)``, so the std itself may be too small;
(d) *disagrees with the batch LS*: ``|theta - theta_LS| > 3 sqrt(std^2 + std_LS^2)`` and above
    half the tolerance (on-line methods; the batch LS on the same log with its defaults); for the
    batch LS itself, the same test against a batch LS with twice its low-pass cut-off (a filter bias);
    when the batch LS of the comparison fails (raises, keeps its start, has no finite std), a warning says that the
    comparison could not be made and why;
(e) *interval wider than the tolerance*: ``1.96 std > tolerance |theta|`` (``[identifier]
    tolerance``, percent, default 1);
(f) *the model may be missing a term*: a candidate term (:mod:`servoid.lack_of_fit`) added to the record's
    equation error explains at least 30 % of its residual (once per record and configuration, with the
    model's velocity from the batch LS's estimates).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
from collections import OrderedDict
from statistics import NormalDist
from dataclasses import dataclass, field

import numpy as np

from .control.pd import pd_command
from .assembly import corrected_cutoff_hz, corrected_friction_cutoff_hz, corrected_input_lowpass, method_gains, resolve_method
from .derivatives.config import DifferentiatorConfig
from .derivatives.offline import central_difference, decimate_matlab, zero_phase_lowpass
from .errors import ServoidError
from .estimators import BatchLSConfig, batch_least_squares
from .estimators.filtered import scale_free_weights
from .estimators.regression import FilterConfig, FilterStage
from .estimators.registry import METHODS
from .models.terms import Regressor
from .estimators.corrected import CorrectedConfig, centred_jacobi_weights
from .estimators.defaults import loop_bandwidth
from .estimators.instrumental import model_corrected_iv
from .faults import FaultConfig
from .lack_of_fit import lack_of_fit
from .progress import quiet_stages, stage, substage
from .simulation.twins import iter_twins, model_trajectory

__all__ = ["Assessment", "assess", "score_covariance", "correlation_time", "noise_gain", "twin_deviations", "twin_std", "twin_covariance",
           "residual_rms", "unexplained_share", "clear_memo", "TWIN_RESIDUAL_RATIO", "uncertainty_mode", "FLOOR_RATIO",
           "VIF_LIMIT", "MIN_BATCHES", "drift_warnings", "interval_warning", "joint_interval_factor", "relative_std",
           "tolerance_percent", "input_noise_floor", "svf_noise_target"]

#: At least this many batches of the score (the std's own uncertainty is about 1 / sqrt(2 B)).
MIN_BATCHES = 20
#: Batches are at least this many integrated autocorrelation times long.
BATCH_TAUS = 10.0
#: Variance inflation beyond which a parameter counts as not excited independently of the others.
VIF_LIMIT = 1e4
#: The std may exceed what the sensor's noise alone gives by this factor before a warning.
FLOOR_RATIO = 30.0
#: The residual's rms above this many times the noise floor is "far above" it (else the std's excess over the
#: floor is named as not the residual's).
FLOOR_RESIDUAL = 2.0
#: The record's residual rms may exceed its simulated twins' (the identified model replayed in the record's loop with
#: the configured sensor) by this factor before a warning: a model that misses a term leaves a residual its own
#: twins do not have, whatever the sensor (the noise-floor check (c) is off for an ideal sensor, and for the
#: estimation-model methods it reads the twins' std, which cannot see a missing term).  Per kind of method, from
#: the correct models of zoo seeds 1 and 5 (96 plants; the largest ratios there: proposed 1.16, rls 1.49, kalman
#: 2.0, batch-ls 17, each on a run more than 1 % off; of runs within 1 %: 1.07, 1.03, 1.34, 2.9; docs/uncertainty.md).
TWIN_RESIDUAL_RATIO = {"estimation-model": 1.3, "regression": 1.5, "batch-ls": 4.0}
#: Drift over the last part of the record, in std, that counts as "still moving".
DRIFT_STD = 3.0
#: Two estimates disagree when they differ by more than this many combined std (3: about 0.3 % false
#: alarms per parameter with honest std, where 2 gave one run in four a false alarm on 4-6 parameters)
DISAGREE_STD = 3.0
#: ... and above this share of the tolerance (a drift the user's tolerance cannot see is no warning)
DRIFT_TOLERANCE = 0.25
#: Share of the record at the end over which the drift is measured.
DRIFT_SHARE = 0.2


@dataclass
class Assessment:
    """Result of :func:`assess`: ``std`` (p,), ``warnings`` (plain sentences), ``details`` (JSON-able), and
    ``covariance`` (p, p), the estimates' covariance whose diagonal is ``std**2`` where the twins give it
    (:func:`twin_covariance`, plus the sandwich's variances for the regression methods), else None."""

    std: np.ndarray
    warnings: list = field(default_factory=list)
    details: dict = field(default_factory=dict)
    covariance: np.ndarray | None = None


def _num(v: float, digits: int = 3) -> str:
    """A plain number for a message (no numpy repr)."""
    v = float(v)
    if not math.isfinite(v):
        return "infinite" if v > 0 else ("-infinite" if v < 0 else "undefined")
    return f"{v:.{digits}g}"


def _percent(v: float) -> str:
    """A percentage for a message: two significant digits, never in exponent form (``-105``, not ``-1e+02``)."""
    v = float(v)
    if not math.isfinite(v):
        return _num(v)
    return f"{v:.0f}" if abs(v) >= 10 else f"{v:.2g}"


def disagreement(name: str, theta: float, reference: float, combined_std: float) -> str:
    """Comparison (d)'s message: the estimate against the batch LS's, the difference in percent *of the batch LS's
    value* (the reference the user reads it against; of the estimate's own value a 74 % low estimate read -290 %)
    and in combined std."""
    diff = float(theta) - float(reference)
    pct = f"{_percent(100 * diff / abs(reference))} % of the batch LS's value" if reference else "the batch LS gives 0"
    return (f"{name} disagrees with the batch LS on the same record: {_num(theta, 5)} against {_num(reference, 5)} "
            f"({pct}, {_num(abs(diff) / combined_std, 2)} times their combined std)")


#: an on-line estimate that moved from theta0 less than this fraction of its distance to the batch LS's value, where
#: the two disagree, was held at its start
HELD_AT_START = 0.1


def _held_at_start(theta, reference, bad, names, config) -> str | None:
    """Where every parameter that disagrees with the batch LS (indices ``bad``) moved from ``theta0`` less than
    :data:`HELD_AT_START` of the way to the batch LS's value ``reference``, the method's prior held it at its start: a
    review's axis logged in km without a [reference] of sines ended 0.006-3 % from theta0, 31-270 times nearer it than
    the batch LS's values, and was told only that it disagrees with the batch LS by -50 %."""
    th0 = np.asarray(config.theta0(), dtype=float)
    theta, reference = np.asarray(theta, dtype=float), np.asarray(reference, dtype=float)
    moved, left = np.abs(theta - th0), np.abs(theta - reference)
    if not bad or not all(moved[i] < HELD_AT_START * left[i] for i in bad):
        return None
    return (f"{_names([names[i] for i in bad])} moved from theta0 less than a tenth of the way to the batch LS's "
            "values: the method barely left its start, so its prior (P0) held it or the record did not excite it; "
            "without a [reference] of sines the default prior assumes an acceleration of 4 position units per s^2, "
            "and a log in um, nm, km or counts is far from it: read the log in base units (rad or m: [log] "
            "position_scale), give the reference's sines in [reference], or give the method's P0 "
            "(docs/configuration.md)")


def _names(names) -> str:
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def correlation_time(x: np.ndarray, c: float = 5.0) -> float:
    """Integrated autocorrelation time of ``x`` in samples (``1 + 2 sum rho``), Sokal's window ``M >= c tau``.

    Computed with |rho| so that negative lobes (differentiated noise) lengthen rather than
    cancel the time: it sizes a batch, and a batch must span the whole correlation, not its net sum.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 4:
        return 1.0
    x = x - x.mean()
    v = float(x @ x)
    if v <= 0:
        return 1.0
    m = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(x, m)
    acf = np.fft.irfft(f * np.conj(f), m)[:n] / v
    tau = 1.0 + 2.0 * np.cumsum(np.abs(acf[1:]))
    lags = np.arange(1, n)
    ok = lags >= c * tau
    M = int(np.argmax(ok)) if ok.any() else n - 2
    return float(tau[M])


def _rows_of(ok: np.ndarray):
    """The rows ``ok`` (a boolean mask) selects: a slice where they are one run, so that indexing gives views of the
    same numbers; the mask itself otherwise."""
    idx = np.flatnonzero(ok)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return ok


def _inverse_column_norms(A: np.ndarray) -> np.ndarray:
    """``1 / ||A[:, j]||`` per column (1 for a zero column): the equilibration of :func:`score_covariance`."""
    norms = np.sqrt(np.sum(A * A, axis=0))
    return 1.0 / np.where(norms > 0, norms, 1.0)


def score_covariance(phi: np.ndarray, y: np.ndarray, theta: np.ndarray, w: np.ndarray | None = None, *,
                     batch: int | None = None, instruments: np.ndarray | None = None) -> dict:
    """The batch-means sandwich covariance of the module docstring, with its ingredients.

    With ``instruments`` ``Z`` (N, p) (an instrumental-variable estimate, ``Z^T (y - phi theta) = 0``) the
    score is ``s_k = w_k z_k r_k`` and ``M = sum_k w_k z_k phi_k^T``, so ``cov = M^-1 meat M^-T``: the
    IV estimator's own sandwich (the least-squares score about an IV estimate would count the least-squares
    solution's distance from it, i.e. the bias the instruments remove, as if it were noise).

    Returns a dict: ``cov`` (p, p) (before the Student factor), ``tfactor``, ``batch`` (L),
    ``batches`` (B), ``dof``, ``M`` (information), ``Minv``, ``residual`` (N,), ``tau`` (samples),
    ``batch_rho1`` (p,) lag-1 correlation of the batch sums, ``offset`` (p,) ``theta_LS - theta``
    (``theta_IV - theta`` with instruments), ``white`` (p, p): ``M^-1 (sum_k w_k^2 z_k z_k^T) M^-T``, the
    covariance per unit variance of a white residual.
    """
    from scipy import stats

    phi = np.asarray(phi, dtype=float)
    n, p = phi.shape
    w = np.ones(n) if w is None else np.asarray(w, dtype=float)
    r = np.asarray(y, dtype=float) - phi @ theta
    z = phi if instruments is None else np.asarray(instruments, dtype=float)
    if z.shape != phi.shape:
        raise ServoidError(f"instruments: shape {z.shape}, the regressor's is {phi.shape}; give one instrument "
                           "per regressor column and row")
    M = z.T @ (phi * w[:, None])
    # the floor below acts on M equilibrated, Dz M Dphi with the columns' inverse norms, and M^-1 = Dphi (Dz M
    # Dphi)^-1 Dz: a rank-deficient M still gives huge variances, a well-posed one whose parameters differ by many
    # orders of magnitude (positions in nm) is not floored (a user's review, 2026-12-24)
    dphi = _inverse_column_norms(phi * np.sqrt(np.abs(w))[:, None])
    dz = dphi if instruments is None else _inverse_column_norms(z * np.sqrt(np.abs(w))[:, None])
    Me = dz[:, None] * M * dphi[None, :]
    if instruments is None:
        # a pseudo-inverse through the eigen-decomposition: a rank-deficient M gives huge (not NaN) variances
        ev, V = np.linalg.eigh(0.5 * (Me + Me.T))
        floor = max(float(ev[-1]), 1e-300) * 1e-14
        Minv = dphi[:, None] * ((V / np.maximum(ev, floor)) @ V.T) * dz[None, :]
    else:
        # the same floor on the singular values of the (non-symmetric) instrument-regressor matrix
        U, sv, Vt = np.linalg.svd(Me)
        floor = max(float(sv[0]), 1e-300) * 1e-14
        Minv = dphi[:, None] * ((Vt.T / np.maximum(sv, floor)) @ U.T) * dz[None, :]
    s = z * (w * r)[:, None]
    if batch is None:
        scale = np.sqrt(np.mean(s * s, axis=0))
        tau = max([correlation_time(s[:, i] / scale[i]) for i in range(p) if scale[i] > 0] or [1.0])
        batch = int(math.ceil(BATCH_TAUS * tau))
    else:
        tau = float("nan")
    batch = int(max(1, min(batch, n // MIN_BATCHES if n >= MIN_BATCHES else 1)))
    nb = max(n // batch, 1)
    edges = np.minimum(np.arange(nb + 1) * batch, n)
    edges[-1] = n  # the last batch takes the remainder
    cs = np.vstack([np.zeros(p), np.cumsum(s, axis=0)])
    S = cs[edges[1:]] - cs[edges[:-1]]
    cw = np.concatenate([[0.0], np.cumsum(w)])
    W = cw[edges[1:]] - cw[edges[:-1]]
    total = cs[-1]
    Sc = S - S.mean(axis=0)
    meat = (Sc.T @ Sc) * (nb / max(nb - 1, 1)) + np.outer(total, total)
    cov = Minv @ meat @ Minv.T
    cov = 0.5 * (cov + cov.T)
    beff = float(W.sum() ** 2 / max(float(W @ W), 1e-300))
    dof = max(beff - p, 1.0)
    tfactor = float(stats.t.ppf(0.975, dof) / stats.norm.ppf(0.975))
    rho1 = np.zeros(p)
    if nb >= 4:
        den = np.sum(Sc * Sc, axis=0)
        num = np.sum(Sc[1:] * Sc[:-1], axis=0)
        rho1 = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    white = Minv @ (z.T @ (z * (w * w)[:, None])) @ Minv.T
    return {"cov": cov, "tfactor": tfactor, "batch": batch, "batches": nb, "dof": dof, "M": M, "Minv": Minv,
            "residual": r, "tau": tau, "batch_rho1": rho1, "offset": Minv @ total, "white": white}


def _sensor_sigma(config) -> float:
    """Standard deviation of the position measurement: quantisation step^2 / 12 plus the noise."""
    s = config.sensor
    step = s.resolution if s.resolution else (2.0 * math.pi / s.encoder_ppr if s.encoder_ppr else 0.0)
    return math.sqrt(step * step / 12.0 + s.noise_std ** 2)


def noise_gain(config, method: str, sample_time: float, *, samples: int = 4000, seed: int = 0) -> float:
    """Standard deviation of the method's regression target per unit of white position noise.

    Measured once by passing white noise through the same derivative source, filter or
    preprocessing the method uses for its target (a numerical noise gain; NaN when unknown).
    """
    rng = np.random.default_rng(seed)
    n = rng.standard_normal(samples)
    gains = _method_gains(config, method, sample_time)
    # the derivative source the method actually reads
    config = resolve_method(config, method, sample_time)[0] if method != "batch-ls" else config
    h = sample_time

    def svf(r1, r2, mu=None):
        return float(np.std(svf_noise_target(n, h, r1, r2, mu)[samples // 4:]))

    if method == "batch-ls":
        cfg = gains if isinstance(gains, BatchLSConfig) else BatchLSConfig()
        corrected = cfg.derivatives == "corrected" and cfg.form == "acceleration"
        cutoff = corrected_cutoff_hz(config, cfg, h) if corrected else cfg.lowpass_hz
        x = zero_phase_lowpass(n, cutoff, 1.0 / h, cfg.order) if cutoff else n
        a = central_difference(central_difference(x, h), h)
        if cfg.decimate not in (None, 1) and not corrected:
            a = decimate_matlab(a, cfg.decimate)
        return float(np.std(a[len(a) // 10: -len(a) // 10 or None]))
    if method == "proposed-filtered":
        return svf(gains.r1, gains.r2, getattr(gains, "weights", None))
    filt = getattr(gains, "filter", None)
    if filt == "svf":
        return svf(gains.r1, gains.r2)
    if isinstance(gains, CorrectedConfig):
        # the centred Jacobi the estimator runs itself (its shadow's correction carries no sensor noise)
        half = max(int(round(gains.window / (2.0 * h))), 2)
        cv, ca = centred_jacobi_weights(2 * half, gains.N)
        v = np.full(samples, np.nan)
        a = np.full(samples, np.nan)
        v[half:samples - half] = np.convolve(n, cv, mode="valid") / h
        a[half:samples - half] = np.convolve(n, ca, mode="valid") / (h * h)
    elif config.identifier.differentiator.kind == "exact":
        return 0.0
    else:
        diff = config.identifier.differentiator.build(h)
        v, a = diff.run(n)
    ok = np.isfinite(v) & np.isfinite(a)
    if not ok.any():
        return float("nan")
    z = a.copy()
    if method in ("proposed", "rmc", "proposed-corrected"):
        mu1, mu2, mu3 = gains.mu1, gains.mu2, gains.mu3
        z = a + (mu2 * v + mu1 * n) / mu3
    return float(np.std(z[ok]))


def svf_noise_target(n: np.ndarray, h: float, r1: float, r2: float, mu=None) -> np.ndarray:
    r"""The target ``s^2 H[x]`` of a state-variable filter stage (:class:`~servoid.estimators.regression.FilterStage`,
    its position channel) fed ``x = n``, sample by sample as the stage computes it, and with ``mu = (mu1, mu2, mu3)``
    the proposed-filtered target's correction ``(mu1 z + mu2 z') / mu3`` of the state before the step:

    .. math::

        z_k = A_d z_{k-1} + B_0 x_{k-1} + B_1 x_k \ (z_0 = (x_0, 0)), \qquad y_k = r_2 (x_k - z_k) - r_1 z'_k

    In Python floats, the stage's kernel's arithmetic in its order (the same numbers; ``tests/test_assessment.py``
    compares it with the stage run sample by sample), without a compiled call per sample."""
    stage = FilterStage(Regressor.parse(["1"]), h, FilterConfig(r1, r2), warmup=0.0)
    (a00, a01), (a10, a11) = stage.Ad.tolist()
    (b00, b01), (b10, b11) = stage.Bf.tolist()
    xs = np.asarray(n, dtype=float).tolist()
    out = np.empty(len(xs))
    z0, z1, last = (xs[0], 0.0, xs[0]) if xs else (0.0, 0.0, 0.0)
    for k, x in enumerate(xs):
        p0, p1 = z0, z1
        if k:
            # the position channel, first-order hold from x(k-1) to x(k)
            z0 = a00 * p0 + a01 * p1 + b00 * last + b01 * x
            z1 = a10 * p0 + a11 * p1 + b10 * last + b11 * x
        last = x
        y = r2 * (x - z0) - r1 * z1
        if mu is not None and k:
            y += (mu[0] * p0 + mu[1] * p1) / mu[2]
        out[k] = y
    return out


def input_noise_floor(log, config, theta, rows, phi, w, instruments, *, seed: int = 0):
    """The model-corrected batch LS's noise floor through the input: ``(rms, std)`` of the residual the sensor's noise
    leaves through the controller's command, or None.

    The plant's PD law reads the measured position, so the sensor's noise ``n`` (``q^2 / 12 + noise_std^2``) is in
    the command too, ``u_n`` = the configured law on ``-n`` (:func:`servoid.control.pd.pd_command`: ``kp n`` and,
    with a differenced velocity, ``kd`` times its difference over ``h``, a jump of ``kd q / h`` per count).  The
    plant's acceleration holds ``b u_n``, the batch LS's target only its low-passed part (the derivative operator
    acts on the position), while its regressor reads the input as it is: the residual holds
    ``-b (u_n - LP[u_n])`` beside the position's own path, ``b`` the estimate's input gain.  That residual, on seeded
    white noise of the record's length, through the estimate's own sandwich (the same rows, weights and instruments)
    gives the std it alone would give; :func:`assess` adds it in quadrature to the position's floor.  None when the batch LS is not the model-corrected one or the model has no input term.
    """
    h = float(log.sample_time)
    g = _method_gains(config, "batch-ls", h)
    if not (g.derivatives == "corrected" and g.form == "acceleration"):
        return None
    phi_u = config.plant.phi(np.zeros(1), np.zeros(1), np.ones(1)) - config.plant.phi(np.zeros(1), np.zeros(1),
                                                                                       np.zeros(1))
    b = float(np.asarray(phi_u, dtype=float).reshape(-1) @ np.asarray(theta, dtype=float))
    if b == 0.0:
        return None
    n = len(log)
    noise = _sensor_sigma(config) * np.random.default_rng(seed).standard_normal(n)
    cutoff = corrected_cutoff_hz(config, g, h)
    c = dataclasses.replace(config.controller, saturation=None)
    zero = np.zeros(n)
    u_n = pd_command(c, h, -noise, zero, zero, velocity=zero)
    u_slow = zero_phase_lowpass(u_n, cutoff, 1.0 / h, g.order) if cutoff else u_n
    r = (-b * (u_n - u_slow))[rows]
    sc = score_covariance(phi, r, np.zeros(phi.shape[1]), w, instruments=instruments)
    std = np.sqrt(np.maximum(np.diag(sc["cov"]), 0.0)) * sc["tfactor"]
    return float(np.sqrt(np.mean(r * r))), std


def _method_gains(config, method, sample_time=None):
    """The method's gains as it runs (with ``sample_time``, the defaults that depend on it: proposed-filtered's
    filter capped at ``0.5 / h``, the substeps)."""
    if method == "batch-ls":
        return method_gains(config, "batch-ls", sample_time)
    g = method_gains(config, method, sample_time)
    if method == "proposed-filtered" and g.mu1 is None:
        object.__setattr__(g, "weights", scale_free_weights(config.plant.phi, config.theta0(), config.controller))
    elif method == "proposed-filtered":
        object.__setattr__(g, "weights", (g.mu1, g.mu2, g.mu3))
    return g


#: Methods that fit the plant's own regression (their sandwich std is the spread of that fit).
REGRESSION_METHODS = tuple(n for n, m in METHODS.items() if m.regression)


#: What ``[identifier] uncertainty = "auto"`` means (the test suite's pure-Python run, where every
#: twin costs seconds, sets it to "sandwich" outside the tests of the twins themselves).
AUTO_UNCERTAINTY = "twins"


def uncertainty_mode(config, method: str) -> str:
    """``[identifier] uncertainty``: "auto" is "twins" (with the sandwich for the regression methods)."""
    mode = getattr(config.identifier, "uncertainty", "auto")
    return AUTO_UNCERTAINTY if mode == "auto" else mode


def twin_deviations(log, config, method: str, theta, identify, *, residuals: list | None = None,
                    first_pass: bool = False, passes: list | None = None) -> np.ndarray:
    """``(n + m, p)``: what ``method`` makes of simulated twins of ``log`` whose truth is known, in two rounds.

    Each twin (:func:`servoid.simulation.twins.simulate_twins`) replays the record's loop with known
    parameters, new sensor noise and its own start within the logged start's quantum; the row is the twin's
    estimate minus its truth.  The first ``n`` twins (``[identifier] twins``) have the identified ``theta``
    as their truth.  They measure the method's bias at ``theta``; where that bias changes fast with the
    parameters it is not the bias at the true values.  So ``m`` more twins (:func:`second_round`, 2 for the
    default ``n = 3``) have the bias-corrected
    ``theta - mean_j d_j`` as their truth, an estimate of the true values (one step of the iterated
    bootstrap); on the servo benchmark the first round deviates 0.06 % on ``beta``, the second 0.34-0.51 %,
    as the record does (0.375 %).  Where the second round cannot be simulated (an unstable loop at the
    corrected values) only the first is returned.  A twin that cannot be identified (diverged, raised)
    gives a row of inf.  ``identify`` is the pipeline's :func:`servoid.identification.identify` (passed in:
    the pipeline calls this module, so this module does not import it).  ``residuals``, when given,
    receives each identified first-round twin's residual rms (:func:`residual_rms` of its regression at its
    own estimate); with ``first_pass`` (a batch LS whose second pass through the sensor the record did not keep),
    each twin's first pass's (``through_sensor["first_residual_rms"]``), so that the record is compared with what
    the same pass leaves on its twins.  ``passes``, when given with ``residuals``, receives each of those twins'
    ``(kept, first_residual_rms)`` of its batch LS's pass through the sensor (``(False, nan)`` without one).
    """
    n = int(getattr(config.identifier, "twins", 3))
    theta = np.asarray(theta, dtype=float)
    stage(f"the assessment's twins: {n} at the estimates, then {second_round(n)} at the bias-corrected ones")
    total = n + second_round(n)
    first = _twin_round(log, config, method, theta, identify, n, 0, residuals, first_pass, total=total, passes=passes)
    if first is None:
        return np.full((n, theta.size), np.inf)
    if not np.all(np.isfinite(first)):
        return first
    second = _twin_round(log, config, method, theta - first.mean(axis=0), identify, second_round(n), n, None,
                         total=total)
    return first if second is None else np.vstack([first, second])


def second_round(n: int) -> int:
    """Twins of the bias-corrected round for ``n`` of the first: about half as many (2 for the default 3)."""
    return max(1, (n + 1) // 2)


def _twin_round(log, config, method, truth, identify, n: int, start: int, residuals, first_pass: bool = False, *,
                total: int | None = None, passes: list | None = None):
    """The deviations of ``n`` twins (numbered from ``start``, of ``total`` in both rounds as the stages name them)
    whose truth is ``truth``; None when they cannot be simulated (an unstable loop)."""
    quiet = dataclasses.replace(config, identifier=dataclasses.replace(config.identifier, uncertainty="none"),
                                plant=dataclasses.replace(config.plant, theta=tuple(float(v) for v in truth)))
    # one twin at a time, simulated, identified and dropped (all n at once held n logs while each was identified); a
    # loop that cannot be simulated still gives no row at all, and no residual, whichever twin it fails on
    twins = iter_twins(log, config, truth, n, first=start)
    limit = (config.faults or FaultConfig()).diverge * (1.0 + np.abs(truth))
    rows, rms_of = [], []
    while True:
        try:
            tw = next(twins, None)
        except Exception:  # noqa: BLE001 - an unstable loop: no twin, no trust
            return None
        if tw is None:
            break
        stage(f"twin {start + len(rows) + 1} of {start + n if total is None else total}")
        try:
            with quiet_stages():
                res = identify(tw, quiet, method)
            dev = res.theta - truth
            # an estimate beyond [faults] diverge times 1 + |truth| has diverged, finite or not: a heavy joint's twin
            # ended at fc = -1.3e44 for 1.53, and its deviation made a std of 1.5e44 ("fc +/- 1.9e+46 %") that the
            # noise-floor check blamed on a missing term, where the twins' own warning says what happened
            good = (np.all(np.isfinite(dev)) and not res.history.diverged
                    and bool(np.all(np.abs(res.theta) <= limit)))
            rows.append(dev if good else np.full(truth.size, np.inf))
            if residuals is not None and good:
                through = (res.settings.get("corrected") or {}).get("through_sensor") or {}
                rms = through.get("first_residual_rms") if first_pass else None
                rms_of.append(float(rms) if rms is not None else residual_rms(res.history, res.theta))
                if passes is not None:
                    first_rms = through.get("first_residual_rms")
                    passes.append((bool(through.get("kept")), float(first_rms) if first_rms is not None else math.nan))
        except Exception:  # noqa: BLE001
            rows.append(np.full(truth.size, np.inf))
        tw = res = None   # dropped before the next twin is simulated
    if residuals is not None:
        residuals.extend(rms_of)
    return np.array(rows)


def unexplained_share(ratio) -> float:
    r"""The share of the record's residual variance that its twins do not leave, :math:`\max(0, 1 - 1/\rho^2)` for the
    residual ratio :math:`\rho` (the record's residual rms over its twins' median, ``twin_residual_ratio``); 1 where
    there is no ratio (no twin residual to compare with).

    A regression method's twins replay the record with new noise, so their deviations already spread as the noise
    moves the estimate; the batch-means sandwich of the record's residual measures that noise again, and counted in
    full beside them it made every regression method's std 2-5 times its errors (on the zoo's test seed, rls's
    median ``|error| / std`` was 0.13 on its successes, against 0.67 for a calibrated one).  What the sandwich
    alone can see is residual the twins lack (a term the model misses, a loop unlike the configuration's): the
    variance the ratio says is beyond the twins'."""
    if ratio is None or not math.isfinite(float(ratio)) or not float(ratio) > 0:
        return 1.0
    return float(max(0.0, 1.0 - 1.0 / float(ratio) ** 2))


def residual_rms(history, theta) -> float:
    """rms of ``y - phi . theta`` over the samples where the method updated (its recorded regression), NaN without
    any."""
    phi = np.asarray(history.extras.get("phi"), dtype=float)
    y = np.asarray(history.extras.get("target"), dtype=float)
    ok = np.isfinite(y) & np.all(np.isfinite(phi), axis=1)
    if not ok.any():
        return math.nan
    r = y[ok] - phi[ok] @ np.asarray(theta, dtype=float)
    return float(np.sqrt(np.mean(r * r)))


def twin_covariance(deviations: np.ndarray, p: int) -> np.ndarray:
    r"""The twins' deviations as a covariance, :math:`C_{ik} = (t_{0.975,\,n} / 1.96)^2 \tfrac1n \sum_j d_{ji} d_{jk}`:
    the diagonal is :func:`twin_std` squared, and the off-diagonal terms carry how the estimates err together (the
    input gain and a force's coefficient move as one under a scale error; a physical parameter that is their ratio
    is known better than either).  ``inf`` everywhere where a deviation is not finite."""
    from scipy.stats import t as student

    d = np.asarray(deviations, dtype=float)
    if d.ndim != 2 or d.shape[0] == 0 or not np.all(np.isfinite(d)):
        return np.full((p, p), np.inf)
    n = d.shape[0]
    return (d.T @ d) / n * (float(student.ppf(0.975, n)) / 1.96) ** 2


def twin_std(deviations: np.ndarray, p: int) -> np.ndarray:
    r"""Std from the twins' deviations from their known truth, bias included:

    .. math:: \sigma_i = \frac{t_{0.975,\,n}}{1.96} \sqrt{\tfrac1n \textstyle\sum_j d_{ji}^2}

    (``n`` twins; the root mean square of the deviations has ``n`` degrees of freedom, and the
    Student factor makes ``theta +/- 1.96 std`` a 95 % interval for so few twins).
    """
    from scipy.stats import t as student

    d = np.asarray(deviations, dtype=float)
    if d.ndim != 2 or d.shape[0] == 0 or not np.all(np.isfinite(d)):
        return np.full(p, np.inf)
    n = d.shape[0]
    return np.sqrt(np.mean(d * d, axis=0)) * float(student.ppf(0.975, n)) / 1.96


#: Where the batch LS that on-line results are compared with takes its derivatives (None: as configured).  The
#: test suite's pure-Python run, where the model-corrected batch LS's closed-loop simulations cost seconds, sets
#: "lowpass" outside the tests of the comparison itself.
COMPARE_DERIVATIVES = None


#: Batch LS results by the record's content and the configuration: a zoo or a study identifies one record with
#: every method, and the batch LS with its twins (the comparison (d) of every on-line method, and the batch-ls
#: method itself, :func:`servoid.identification.identify`) runs once, not once per method.
_COMPARISON_MEMO: "OrderedDict[tuple, object]" = OrderedDict()
#: Two: a study identifies one record at a time with every method (each entry holds a whole history: on a long
#: record tens of MB).
_COMPARISON_MEMO_SIZE = 2

#: The record's arrays that can enter a batch LS (the ``true_*`` columns feed a batch LS on exact derivatives).
_DIGEST_FIELDS = ("t", "position", "input", "reference", "reference_velocity", "additive_input", "true_position",
                  "true_velocity", "true_acceleration")


def _record_digest(log) -> str:
    h = hashlib.blake2b(digest_size=16)
    for name in _DIGEST_FIELDS:
        a = getattr(log, name, None)
        h.update(name.encode())
        if a is not None:
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    h.update(repr(getattr(log, "dropouts", 0)).encode())
    return h.hexdigest()


def batch_memo_key(log, config) -> tuple:
    """The memo's key of ``identify(log, config, "batch-ls")``: the record's content, the whole configuration
    but what the batch LS does not read (its provenance table ``raw``, the other methods' gains, the configured
    method and the proposed method's weight mode: an on-line method's chosen weights must not make its comparison
    a second batch LS) and the uncertainty mode it resolves to."""
    ident = config.identifier
    own = {k: v for k, v in ident.gains.items() if k == "batch-ls"}
    read = dataclasses.replace(config, raw={}, identifier=dataclasses.replace(ident, gains=own, method="batch-ls",
                                                                              weights="auto"))
    return (_record_digest(log), hashlib.blake2b(repr(read).encode(), digest_size=16).hexdigest(),
            uncertainty_mode(config, "batch-ls"))


def memo_get(key):
    """The memoised batch LS result under ``key`` (see :func:`batch_memo_key`), or None."""
    if key in _COMPARISON_MEMO:
        _COMPARISON_MEMO.move_to_end(key)
        return _COMPARISON_MEMO[key]
    return None


def memo_put(key, result) -> None:
    _COMPARISON_MEMO[key] = result
    _COMPARISON_MEMO.move_to_end(key)
    while len(_COMPARISON_MEMO) > _COMPARISON_MEMO_SIZE:
        _COMPARISON_MEMO.popitem(last=False)


def clear_memo() -> None:
    """Forget every memoised batch LS, lack-of-fit test and record check (the next identification of any record
    runs its own)."""
    _COMPARISON_MEMO.clear()
    _LACK_OF_FIT_MEMO.clear()
    _CHECKS_MEMO.clear()


#: :func:`servoid.lack_of_fit.lack_of_fit` per record, configuration and batch LS estimate (check (f)).
_LACK_OF_FIT_MEMO: "OrderedDict[tuple, object]" = OrderedDict()


def _lack_of_fit_memo(log, config, theta):
    # what the test reads of the configuration: the model, its loop and start (the cut-off), the batch LS's gains
    # (not the method's: every method on a record shares one test)
    h = float(log.sample_time)
    parts = (config.plant, config.controller, config.theta0(), method_gains(config, "batch-ls", h),
             config.simulation.substeps)
    key = (_record_digest(log), hashlib.blake2b(repr(parts).encode(), digest_size=16).hexdigest(),
           tuple(float(v) for v in theta))
    if key not in _LACK_OF_FIT_MEMO:
        stage("the lack-of-fit test")
        _LACK_OF_FIT_MEMO[key] = lack_of_fit(log, config, theta)
        while len(_LACK_OF_FIT_MEMO) > _COMPARISON_MEMO_SIZE:
            _LACK_OF_FIT_MEMO.popitem(last=False)
    _LACK_OF_FIT_MEMO.move_to_end(key)
    return _LACK_OF_FIT_MEMO[key]


#: The record's checks against the configuration (:func:`servoid.consistency.log_checks`) per record and the
#: configuration's controller, sensor and log sections: the same for every method of a zoo plant or a study.
_CHECKS_MEMO: "OrderedDict[tuple, object]" = OrderedDict()


def checks_memo(log, config, compute):
    """``compute(log, config)`` once per record and the configuration's ``[controller]``, ``[sensor]`` and
    ``[log]`` sections (all that :func:`servoid.consistency.log_checks` reads); a copy, so a caller's change to the
    returned details cannot reach the next method's."""
    parts = (config.controller, config.sensor, getattr(config, "log", None))
    key = (_record_digest(log), hashlib.blake2b(repr(parts).encode(), digest_size=16).hexdigest())
    if key not in _CHECKS_MEMO:
        stage("the record's checks against the configuration")
        _CHECKS_MEMO[key] = compute(log, config)
        while len(_CHECKS_MEMO) > _COMPARISON_MEMO_SIZE:
            _CHECKS_MEMO.popitem(last=False)
    _CHECKS_MEMO.move_to_end(key)
    return copy.deepcopy(_CHECKS_MEMO[key])


def comparison_batch(log, config, identify):
    """``identify(log, config, "batch-ls")`` for the comparison (d), memoised on the record's content and the
    whole configuration but its provenance table (a change to either runs it again; a derivative source the batch
    LS does not read is left out, :func:`_comparison_config`)."""
    cfg = _comparison_config(config)
    key = batch_memo_key(log, cfg)
    res = memo_get(key)
    if res is None:
        with substage("comparison"):
            res = identify(log, cfg, "batch-ls")
        memo_put(key, res)
    return res


def _comparison_config(config):
    """The configuration of the comparison's batch LS: :data:`COMPARE_DERIVATIVES` applied, and the derivative
    source set to its default when the batch LS does not read it (``derivatives`` other than "source"), so that
    methods and oracles that differ only in their source share one memoised batch LS."""
    if COMPARE_DERIVATIVES is not None:
        gains = dict(config.identifier.gains)
        gains["batch-ls"] = {**gains.get("batch-ls", {}), "derivatives": COMPARE_DERIVATIVES}
        config = dataclasses.replace(config, identifier=dataclasses.replace(config.identifier, gains=gains))
    if _method_gains(config, "batch-ls").derivatives != "source":
        config = dataclasses.replace(config, identifier=dataclasses.replace(config.identifier,
                                                                            differentiator=DifferentiatorConfig()))
    return config


def drift_warnings(theta, then, std, names, tol: float, *, span: str = "record",
                   change_hint: bool = False) -> tuple[list, list]:
    """Warning (a), *still moving*: ``(warnings, drift_percent)`` for the estimates ``theta`` against ``then``,
    theirs at ``DRIFT_SHARE`` of the ``span`` (the record, a live stream) before its end, with std ``std`` and the
    tolerance ``tol`` (%); ``change_hint`` (change detection off) also names ``[identifier.change]``, for a machine
    whose load changed during the ``span``."""
    theta = np.asarray(theta, dtype=float)
    drift = theta - np.asarray(then, dtype=float)
    out = []
    for i in range(theta.size):
        if abs(drift[i]) > DRIFT_STD * std[i] and abs(drift[i]) > DRIFT_TOLERANCE * tol / 100.0 * abs(theta[i]):
            # an estimate at 0 (a bound's projection) drifts by its value, a zero std by infinitely many of it
            rel = f"{_num(100 * drift[i] / abs(theta[i]), 2)} %" if theta[i] else f"{_num(drift[i], 3)} (ending at 0)"
            stds = _num(abs(drift[i]) / std[i], 2) if std[i] > 0 else "infinite"
            out.append(f"{names[i]} is still moving: drift {rel} over "
                       f"the last {int(100 * DRIFT_SHARE)} % of the {span} ({stds} "
                       f"std); a longer {span} or a faster adaptation would settle it"
                       + (f"; if the machine changed during the {span} (a load picked up or put down), "
                          "[identifier.change] enabled = true detects the change and follows it" if change_hint else ""))
    percent = [float(100.0 * drift[i] / abs(theta[i])) if theta[i] else float("nan") for i in range(theta.size)]
    return out, percent


def joint_interval_factor(p: int) -> float:
    """The std multiple of a 95 % interval that holds for ``p`` parameters at once (Bonferroni:
    ``z_{1 - 0.025 / p}``; 1.96 for one, 2.50 for four, 2.64 for six)."""
    return float(NormalDist().inv_cdf(1.0 - 0.025 / max(int(p), 1)))


def interval_warning(rel, names, tol: float):
    """Warning (e), *interval wider than the tolerance*: the message for the parameters whose relative std
    ``rel`` (%) gives a joint 95 % interval beyond ``tol`` (%), or None.

    A result is within the tolerance when its worst parameter is, so the check is on intervals that hold for all
    ``p`` parameters together (:func:`joint_interval_factor`), not each on its own: with 1.96 std each, four
    parameters' intervals all hold only about 80 % of the time, and a calibrated std left a worst error of 1.15 %
    with every interval inside 1 % (a zoo plant of the tuning seed 5, batch LS), where the check is to warn."""
    k = joint_interval_factor(len(rel))
    wide = [i for i in range(len(rel)) if not (k * rel[i] <= tol)]
    if not wide:
        return None
    joint = "" if len(rel) == 1 else f" (each parameter +/- {_num(k, 3)} std, all {len(rel)} together)"
    return (f"the 95 % interval{joint} is wider than the tolerance of " + _num(tol) + " %: "
            + ", ".join(f"{names[i]} +/- {_num(k * rel[i], 2)} %" for i in wide)
            # what narrows it: the std falls as one over the root of the informative samples, and with the
            # excitation of the parameter's own term and the sensor's resolution
            + "; a longer record, a reference that drives " + ("this parameter's term" if len(wide) == 1 else
                                                               "these parameters' terms")
            + " harder (larger or more varied sines) or a finer sensor narrows it; [identifier] tolerance "
            "sets the bound this check uses")


def relative_std(theta, std) -> np.ndarray:
    """``100 std / |theta|`` (%), infinite where ``theta = 0``."""
    theta = np.asarray(theta, dtype=float)
    return np.where(theta != 0, 100.0 * np.asarray(std, dtype=float) / np.where(theta != 0, np.abs(theta), 1.0),
                    np.inf)


def tolerance_percent(config) -> float:
    return float(getattr(config.identifier, "tolerance", 1.0))


def assess(history, log, config, method: str, *, theta=None, rate: float = 0.0, compare: bool = True,
           t=None, identify=None, through_sensor: bool = False, batch_settled: bool = True,
           first_residual: float | None = None) -> Assessment:
    """Standard deviations and warnings for one identification (see the module docstring).

    Parameters
    ----------
    history : EstimatorHistory
        With ``extras['phi']`` and ``extras['target']`` (NaN where the method did not update).
    log : Log
        The record (time axis, sensor).
    config : Config
    method : str
        The method's name (gains, derivative source, whether to compare with the batch LS).
    theta : (p,) final estimate (default: the last row of ``history.theta``).
    rate : float
        Forgetting rate ``-ln(lam) / T`` of the estimate (0: no forgetting).
    compare : bool
        Run the batch LS on the same log and warn where it disagrees (on-line methods).
    t : (N,) time of each history row (default ``log.t``).
    identify : callable, optional
        ``identify(log, config, method) -> Identification`` (:func:`servoid.identification.identify`,
        which passes itself): re-identifies the simulated twins and runs the batch LS for the
        comparison.  Without it the comparison is skipped, and ``uncertainty = "twins"`` raises.
    through_sensor : bool
        The model-corrected batch LS kept its second pass, the model's loop closed through the sensor
        (:func:`servoid.estimators.instrumental.refine_through_sensor`): its double-cut-off check reruns
        that pass.
    batch_settled : bool
        The batch LS (``method == "batch-ls"``) settled: its model-corrected iteration ended within its limit
        and did not fall back; the lack-of-fit check (f) leans on its estimates and is skipped otherwise.
    first_residual : float, optional
        The batch LS's first-pass residual rms (``through_sensor["first_residual_rms"]``): where the record kept its
        second pass and a twin did not keep its own, the residual ratio compares the first passes.
    """
    if uncertainty_mode(config, method) == "none":
        return Assessment(None, [], {"uncertainty": "none"})
    names = tuple(config.plant.parameters)
    theta = np.asarray(history.theta[-1] if theta is None else theta, dtype=float)
    p = theta.size
    tol = tolerance_percent(config)
    t = np.asarray(log.t if t is None else t, dtype=float)
    phi = np.asarray(history.extras.get("phi"), dtype=float)
    y = np.asarray(history.extras.get("target"), dtype=float)
    ok = np.isfinite(y) & np.all(np.isfinite(phi), axis=1)
    # an instrumental-variable estimate (the model-corrected batch LS) records its instruments beside its rows
    z = history.extras.get("instrument")
    z = None if z is None else np.asarray(z, dtype=float)
    if z is not None:
        ok &= np.all(np.isfinite(z), axis=1)
    warnings: list[str] = []
    details: dict = {"tolerance_percent": tol}
    if ok.sum() <= p + 1 or not np.all(np.isfinite(theta)):
        std = np.full(p, np.inf)
        warnings.append(f"too few samples to assess the result ({int(ok.sum())} updates for {p} parameters): "
                        f"no uncertainty for {_names(names)}")
        return Assessment(std, warnings, details)
    # the updated rows as views where they are one run (the usual case): copies of phi, y and the instruments were
    # held through the twins and made again for every statistic below, (2p + 1) x 8 B a sample
    ok = _rows_of(ok)
    tk = t[ok]
    w = np.exp(-rate * (tk[-1] - tk)) if rate > 0 else np.ones(tk.size)
    zk = None if z is None else z[ok]
    sc = score_covariance(phi[ok], y[ok], theta, w, instruments=zk)
    var = np.maximum(np.diag(sc["cov"]), 0.0)
    std = np.sqrt(var) * sc["tfactor"]
    std = np.where(np.isfinite(std), std, np.inf)
    r = sc["residual"]
    details.update(batch_samples=int(sc["batch"]), batches=int(sc["batches"]), dof=float(sc["dof"]),
                   correlation_samples=float(sc["tau"]), residual_rms=float(np.sqrt(np.mean(r * r))),
                   t_factor=float(sc["tfactor"]))
    mode = uncertainty_mode(config, method)
    details["uncertainty"] = mode
    covariance = None
    if mode == "twins":
        if identify is None:
            raise ServoidError("uncertainty = 'twins' re-identifies simulated twins: pass identify= "
                               "(servoid.identification.identify), or use uncertainty = 'sandwich'")
        twin_rms: list = []
        # a batch LS whose record did not keep its second pass (the model's loop through the sensor) reports its first
        # pass, whose residual holds the staircase the pass removes (0.25 % against 0.04 % on the review's joint): it
        # is compared with its twins' first pass, not with the second pass most of them keep
        g_batch = _method_gains(config, "batch-ls") if method == "batch-ls" else None
        first_pass = (method == "batch-ls" and not through_sensor and g_batch.derivatives == "corrected"
                      and g_batch.form == "acceleration")
        details["twin_residual_pass"] = "first" if first_pass else "reported"
        passes: list = []
        tw = twin_deviations(log, config, method, theta, identify, residuals=twin_rms, first_pass=first_pass,
                             passes=passes)
        compared = details["residual_rms"]
        if (method == "batch-ls" and through_sensor and first_residual is not None and math.isfinite(first_residual)
                and not all(kept for kept, _ in passes)):
            # the record kept its second pass and a twin did not: that twin's residual is its first pass's, with the
            # staircase the second pass removes (twice the record's second pass on a plant of 1293 counts, whose
            # ratio 0.51 then dropped the whole sandwich); the first passes are compared, as each twin has one
            twin_rms = [v for _, v in passes]
            compared = float(first_residual)
            details["twin_residual_pass"] = "first"
            details["compared_residual_rms"] = compared
        details["twin_residual_rms"] = [float(v) for v in twin_rms]
        finite = [v for v in twin_rms if math.isfinite(v) and v > 0]
        if finite:
            details["twin_residual_median"] = float(np.median(finite))
            details["twin_residual_ratio"] = float(compared / details["twin_residual_median"])
        details["twin_deviation_percent"] = [[float(100.0 * d / abs(theta[i])) if theta[i] else float("nan")
                                              for i, d in enumerate(row)] for row in tw]
        details["sandwich_std"] = [float(v) for v in std]
        covariance = twin_covariance(tw, p)
        if METHODS[method].regression:
            # the twins' deviations hold what their noise and the method's signals (filters, derivatives) do; the
            # sandwich adds the spread of the part of the record's residual that the twins do not leave (a missing
            # term, a machine unlike the model): counted whole, it counted the noise twice (below)
            share = unexplained_share(details.get("twin_residual_ratio"))
            details["sandwich_share"] = share
            std = np.sqrt(share * std * std + twin_std(tw, p) ** 2)
            covariance = covariance + np.diag(share * np.asarray(details["sandwich_std"]) ** 2)
        else:
            # the estimation-model methods' residual holds the estimation system's state errors, which react
            # to the estimates: its sandwich overstates their spread about 30 times (docs/uncertainty.md)
            std = twin_std(tw, p)
        if not np.all(np.isfinite(std)):
            warnings.append(f"the identified model could not be re-identified on its simulated twins (a twin "
                            f"diverged or failed): no trustworthy uncertainty for {_names(names)}")
    rel = relative_std(theta, std)

    # (e) the residual against the identified model's own twins: what a correct model leaves on such a record
    ratio = details.get("twin_residual_ratio")
    kind = "batch-ls" if method == "batch-ls" else ("regression" if METHODS[method].regression else "estimation-model")
    if ratio is not None and ratio > TWIN_RESIDUAL_RATIO[kind]:
        warnings.append(f"the residual is {_num(ratio, 3)} times what the identified model leaves on its simulated "
                        f"twins (rms {_num(details.get('compared_residual_rms', details['residual_rms']))} against "
                        f"{_num(details['twin_residual_median'])}): "
                        "the model misses a term, the machine's loop or sensor differs from the configuration's, the "
                        "machine changed during the record (a load picked up: [identifier.change] follows it), or "
                        "the method has not converged on this record; every estimate may be biased beyond its std "
                        "(the twins that give it have exactly the configured terms): add the missing term (friction, "
                        "gravity, an offset) and identify again")

    # (a) still moving at the end
    if method != "batch-ls":
        act = np.arange(ok.start, ok.stop) if isinstance(ok, slice) else np.flatnonzero(ok)
        t0, t1 = tk[0], tk[-1]
        cut = t1 - DRIFT_SHARE * (t1 - t0)
        k0 = act[np.searchsorted(tk, cut, side="right") - 1]
        moving, details["drift_percent"] = drift_warnings(theta, history.theta[k0], std, names, tol,
                                                          change_hint=not config.identifier.change.enabled)
        warnings += moving

    # (b) excitation too weak for a parameter: variance inflation of the normalised information
    M = phi[ok].T @ (phi[ok] * w[:, None])  # the regressor's own information (symmetric, also for IV)
    dg = np.sqrt(np.maximum(np.diag(M), 1e-300))
    C = M / np.outer(dg, dg)
    try:
        vif = np.diag(np.linalg.inv(C))
    except np.linalg.LinAlgError:
        vif = np.full(p, np.inf)
    details["variance_inflation"] = [float(v) for v in vif]
    weak = [i for i in range(p) if not (vif[i] <= VIF_LIMIT)]
    if weak:
        warnings.append(f"excitation too weak for {_names(names[i] for i in weak)}: "
                        + "; ".join(f"{names[i]}'s regressor is {_num(100 * (1 - 1 / max(vif[i], 1)), 6)} % "
                                    f"explained by the others (variance inflation {_num(vif[i], 2)})" for i in weak)
                        + "; use a richer reference or fix those parameters")

    # (c) residual against the sensor's noise floor, and correlation beyond the batch length
    sigma_x = _sensor_sigma(config)
    try:
        gain = noise_gain(config, method, log.sample_time) if sigma_x > 0 else 0.0
    except Exception:  # noqa: BLE001 - the floor is advisory; never fail an identification on it
        gain = float("nan")
    floor = sigma_x * gain
    through_input = None
    if floor > 0 and math.isfinite(floor) and method == "batch-ls":
        try:
            through_input = input_noise_floor(log, config, theta, np.arange(len(t))[ok], phi[ok], w, zk)
        except Exception:  # noqa: BLE001 - the floor is advisory
            through_input = None
    details["noise_floor"] = float(floor)
    if floor > 0 and math.isfinite(floor):
        # the std the sensor's noise alone would give (white, through the target's noise gain)
        iid = floor * np.sqrt(np.maximum(np.diag(sc["white"]), 0.0))
        if through_input is not None:
            # the batch LS: plus the same noise through the controller's command into the input column
            details["noise_floor_position"] = float(floor)
            details["noise_floor_input"] = float(through_input[0])
            floor = math.hypot(floor, through_input[0])
            iid = np.sqrt(iid * iid + through_input[1] ** 2)
            details["noise_floor"] = float(floor)
        # an infinite std (a twin diverged: warned above) or an infinite floor: no ratio (NaN), no warning
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(np.isfinite(std), std / np.where(iid > 0, iid, np.inf), np.nan)
        details["floor_ratio"] = [float(v) for v in ratio]
        high = [i for i in range(p) if ratio[i] > FLOOR_RATIO]
        twins_agree = details.get("twin_residual_ratio", math.inf) <= TWIN_RESIDUAL_RATIO[kind]
        if high and kind == "regression" and twins_agree:
            # rls, kalman, the gradients: their twins replay the record's loop, sensor and the method's own signal
            # path, and leave the record's residual (check (e) above): what is above the white floor is the
            # method's own (a sharp friction term read at an observer's velocity), not a missing term; on the
            # review's stage, exact model 0.009 % off, ratios 47-350 with the twins' residual ratio 1.00
            details["floor_warning"] = "not issued: the twins leave the record's residual"
            high = []
        if high:
            stds = ", ".join(f"{names[i]} is {_num(ratio[i], 2)} times" for i in high)
            rms = details["residual_rms"]
            if rms > FLOOR_RESIDUAL * floor:
                warnings.append(f"the residual is far above the sensor's noise floor (rms {_num(rms)} against "
                                f"{_num(floor)} from the sensor): the std of {stds} what the noise allows; the "
                                "model misses a term, the derivatives are distorted or the estimates have not "
                                "converged")
            else:
                # the residual is at the floor, the spread is not: it comes from the residual's correlation with
                # the regressor or from the simulated twins (the method's own spread on such a record)
                level = "near" if rms >= floor / FLOOR_RESIDUAL else "below"
                warnings.append(f"the std of {stds} what the sensor's noise allows, while the residual is {level} the "
                                f"noise floor (rms {_num(rms)} against {_num(floor)} from the sensor): the spread does "
                                "not come from the noise but from a residual correlated over time or from the "
                                "method's spread on its simulated twins; the derivatives may be distorted or the "
                                "record too short for the method")
    # whiteness where it matters to the std: the score summed over MIN_BATCHES long batches must not be
    # correlated from one batch to the next (a slow residual correlated with the regressor: model error)
    long = score_covariance(phi[ok], y[ok], theta, w, batch=max(tk.size // MIN_BATCHES, 1), instruments=zk)
    nb = long["batches"]
    bound = 3.0 / math.sqrt(nb) if nb >= 4 else math.inf
    corr = [i for i in range(p) if long["batch_rho1"][i] > bound]
    details["batch_rho1"] = [float(v) for v in long["batch_rho1"]]
    if corr:
        warnings.append(f"the residual is not white on the scale of {_num(long['batch'] * log.sample_time)} s "
                        f"(lag-1 correlation of the score's batch sums "
                        + ", ".join(f"{_num(long['batch_rho1'][i], 2)} for {names[i]}" for i in corr)
                        + f", bound {_num(bound, 2)}): the std of {_names(names[i] for i in corr)} may be too small")

    if getattr(log, "input_delay", 0) and method != "batch-ls" and not METHODS[method].regression:
        warnings.append(f"[log] input_delay = {log.input_delay} delays the input column, which {method} never reads: "
                        "its estimation system runs the configured loop without the delay, so its estimates keep the "
                        "delay's bias; use rls, kalman or batch-ls, which read the input as the plant's")
    # (d) the batch LS on the same record disagrees
    b = None
    if compare and identify is not None and method != "batch-ls" and not getattr(log, "dropouts", 0):
        try:
            b = comparison_batch(log, config, identify)
        except Exception as exc:  # noqa: BLE001 - the comparison is advisory, but its absence is said
            b = None
            details["batch_ls_failed"] = str(exc)
            warnings.append(f"the batch-LS comparison could not be made: {exc}; no cross-check of "
                            f"{_names(names)} against the batch LS on this record (fix what the message names, "
                            "or check the record and the configuration: the batch LS fails where they disagree)")
        note = {} if b is None else (b.settings.get("corrected") or {})
        # fell back to its last stable estimate after a failed solve (an infinite last step; on a negated input, its
        # start): nothing to compare with
        failed = note.get("warning") if note and "last_step_percent" in note and note["last_step_percent"] is None \
            else None
        if failed is None and b is not None and b.std is not None and not np.all(np.isfinite(b.std)):
            failed = "its std is not finite"
        if failed:
            details["batch_ls_failed"] = failed
            warnings.append(f"the batch-LS comparison could not be made: {failed}; no cross-check of "
                            f"{_names(names)} against the batch LS on this record")
        # the batch LS's residual far above its own twins' (check (e) there): the record is not what the configured
        # loop and model give (an unmodelled lag or filter in the drive, a missing term), whatever the method; an
        # on-line method's own check (e) may pass where its twins replay its own bias (a user's review: a 2 ms
        # actuator lag, the default method 9 std off on b, warned only by its interval's width)
        b_ratio = None if b is None else ((b.settings or {}).get("assessment") or {}).get("twin_residual_ratio")
        own_ratio = details.get("twin_residual_ratio")
        if (b_ratio is not None and b_ratio > TWIN_RESIDUAL_RATIO["batch-ls"]
                and not (own_ratio is not None and own_ratio > TWIN_RESIDUAL_RATIO[kind])):
            details["batch_ls_twin_residual_ratio"] = float(b_ratio)
            warnings.append(f"the batch LS on the same record leaves {_num(b_ratio, 3)} times the residual of its "
                            "simulated twins: the record is not what the configured loop and model give (a lag or a "
                            "filter in the drive, a missing term, a sensor unlike the configured one), and the "
                            f"estimates of {_names(names)} may be biased beyond their std; servoid identify --method "
                            "batch-ls shows its warnings")
        delay = (note.get("input_delay") or {}).get("warning")
        if delay:
            # the batch LS's input-delay check (servoid.identification._input_delay_check) holds for the record
            warnings.append(delay + ("" if METHODS[method].regression else
                                     f"; {method} never reads the logged input (its estimation system runs the "
                                     "configured loop without a delay): the key corrects rls, kalman, the gradients "
                                     "and batch-ls, not it"))
        if b is not None and b.std is not None:
            diff = theta - b.theta
            comb = np.sqrt(std ** 2 + b.std ** 2)
            details["batch_ls"] = [float(v) for v in b.theta]
            bad = [i for i in range(p) if abs(diff[i]) > DISAGREE_STD * comb[i]
                   and abs(diff[i]) > 0.5 * tol / 100.0 * abs(theta[i])]
            # which of the two is off the comparison cannot say; the batch LS's own warnings may
            own = len(b.warnings or [])
            which = "; either may be the one that is off" + (
                f" (the batch LS has {own} warning{'s' if own > 1 else ''} of its own: servoid identify --method "
                "batch-ls shows them)" if own else "")
            for i in bad:
                warnings.append(disagreement(names[i], theta[i], b.theta[i], comb[i]) + which)
            stuck = _held_at_start(theta, b.theta, bad, names, config)
            if stuck is not None:
                warnings.append(stuck)

    # (d') the batch LS itself: does its answer depend on its own low-pass cut-off (a filter bias)?
    if compare and method == "batch-ls":
        try:
            g = _method_gains(config, "batch-ls")
            if g.form == "acceleration" and g.derivatives == "corrected":
                # the same iteration at twice the cut-off, started from this estimate
                here = corrected_cutoff_hz(config, g, log.sample_time)
                there = min(2.0 * here, 0.4 / log.sample_time)
                alt_theta = None
                if there > here:
                    skip = max(g.skip_start, g.skip_end, int(math.ceil(1.0 / (here * log.sample_time))))
                    # both cut-offs doubled (the friction terms' velocity correction's too)
                    fric = corrected_friction_cutoff_hz(config, g, log.sample_time)
                    kw = dict(cutoff_hz=there, friction_cutoff_hz=min(2.0 * fric, 0.4 / log.sample_time)
                              if fric != here else there, order=g.order, iterations=2, skip=skip,
                              input_lowpass=corrected_input_lowpass(config, g))
                    # the pass that produced theta: the model's loop through the sensor when the estimator kept it
                    q = g.quantum if through_sensor else 0.0
                    # its estimate only: the fit's per-sample matrices were held through the lack-of-fit test below
                    alt_theta = np.asarray(model_corrected_iv(
                        log.position, log.input, log.sample_time, config.plant.phi,
                        lambda th: model_trajectory(log, config, th, quantum=q), theta, **kw)[0].theta)
                alt_std = std  # the same estimator on the same record: its spread is this one's
                key = "cutoff_multiple" if loop_bandwidth(config.plant.phi, config.theta0(), config.controller.kp,
                                                          config.controller.kd) is not None else "lowpass_hz"
            elif g.lowpass_hz and g.form == "acceleration" and g.derivatives == "lowpass":
                kw = g.kwargs()
                here, there = g.lowpass_hz, min(2.0 * g.lowpass_hz, 0.4 / log.sample_time)
                kw["lowpass_hz"] = there
                alt = batch_least_squares(log.position, log.input, log.sample_time, config.plant.phi, **kw)
                alt_theta, alt_std, alt = np.asarray(alt.theta), np.asarray(alt.std), None
                key = "lowpass_hz"
            else:
                alt_theta = None
            if alt_theta is not None:
                diff = theta - alt_theta
                comb = np.sqrt(std ** 2 + alt_std ** 2)
                details["batch_ls_double_cutoff"] = [float(v) for v in alt_theta]
                for i in range(p):
                    if abs(diff[i]) > DISAGREE_STD * comb[i] and abs(diff[i]) > 0.5 * tol / 100.0 * abs(theta[i]):
                        warnings.append(f"{names[i]} depends on the batch LS's low-pass cut-off: {_num(theta[i], 5)} at "
                                        f"{_num(here)} Hz against {_num(alt_theta[i], 5)} at "
                                        f"{_num(there)} Hz ({_num(100 * diff[i] / abs(theta[i]), 2)} %): "
                                        f"the filter or the noise biases it; set identifier.batch-ls.{key}")
        except Exception:  # noqa: BLE001 - advisory
            pass

    # (f) the model misses a term: the record's equation error against a library of candidate terms, with the
    # model's velocity from the batch LS's estimates (the same for every method on this record: memoised)
    # (not where the regressor's columns are nearly collinear, (b): a record that identifies little lets any
    # candidate explain its residual, as a constant does for a plant held at rest)
    # (nor where the batch LS whose estimates give the model's velocity did not settle: a batch LS that failed on a
    # correct model leaves a residual that a candidate explains)
    fit = theta if method == "batch-ls" else (None if b is None else np.asarray(b.theta, dtype=float))
    settled = batch_settled if method == "batch-ls" else \
        (b is not None and not (b.settings.get("corrected") or {}).get("warning"))
    if weak:
        details["lack_of_fit"] = {"skipped": "excitation too weak (variance inflation)"}
    elif fit is not None and not settled:
        details["lack_of_fit"] = {"skipped": "the batch LS it leans on did not settle"}
    elif compare and fit is not None and np.all(np.isfinite(fit)) and not getattr(log, "dropouts", 0):
        try:
            lof = _lack_of_fit_memo(log, config, fit)
        except Exception:  # noqa: BLE001 - advisory
            lof = None
        if lof is not None:
            details["lack_of_fit"] = lof.details()
            if lof.missing:
                warnings.append(lof.message())

    # (e) the 95 % interval is wider than the user's tolerance
    wide = interval_warning(rel, names, tol)
    if wide:
        warnings.append(wide)
    details["relative_std_percent"] = [float(v) for v in rel]
    return Assessment(std, warnings, details, covariance)
