r"""The common scale of ``theta`` after a load change, from a state-variable-filtered regression of the plant.

A change of inertia ``J -> c J`` moves every parameter of ``x'' = theta^T phi(x, x', u)`` to
``theta / c`` (:mod:`servoid.estimators.change`).  The estimation-model methods (the proposed
family) cannot re-learn that scale fast: their regression target ``y = w2' + e / mu3`` is the
estimation system's acceleration plus its output error, consistent only near convergence, so
with the information along ``theta`` forgotten the estimation system's transient feeds back into
the estimates and they oscillate for seconds (``docs/load-change.md``).  This probe measures the
scale from the *plant's* signals instead, with one number to fit:

    z_k = H[phi]_k^T theta,    y_k = s^2 H[x]_k,    H(s) = r2 / (s^2 + r1 s + r2)

(the state-variable filter of :class:`~servoid.estimators.regression.FilterStage`: both sides of
the model through the same filter, so no differentiator enters the target).  Before the change it
keeps exponentially weighted sums over ``tau`` seconds with the current estimate,

    c_pre = sum w z y / sum w z^2,

and after the change, once the filter's transient has passed, plain sums over ``window`` seconds
with the pre-change estimate ``theta_ref``,

    c_post = sum z y / sum z^2,    kappa = c_post / c_pre,    theta(+) = kappa theta_ref.

The change itself is detected on the same filtered regression: the probe runs recursive least squares on it
(the ``rls`` method's regression, default forgetting and default ``P0``), and the detector
watches that fit's a-priori residual, as it does for ``rls``.  (The estimation model's own residual grows only
as the estimation system drifts away from the plant, and the filtered residual with the estimation model's
estimates carries their bias, in bursts at every friction reversal, which hide the change.)  On a re-seed the
probe's fit forgets the information along its own estimates, like ``rls`` does.

The ratio cancels what the filtered regression gets wrong by a common factor on both sides of the
change (the noise the filter lets through, friction evaluated at a delayed velocity), so ``kappa``
is the change of scale even where the filtered regression alone is biased.  It is the inverse of
the inertia ratio: ``kappa = 0.5`` when the inertia doubles.
"""

from __future__ import annotations

import math

import numpy as np

from ..models.terms import Regressor
from ..errors import ServoidError
from .change import forget_along
from .defaults import KAPPA_P0, loop_frequency, relative_covariance
from .information import InformationForm
from .record_kernels import RLS as RLS_UPDATE
from .record_kernels import discount_regression
from .filtered import filter_decay_rate, filter_settling_time
from .regression import FilterConfig, FilterStage, short_warmup

__all__ = ["ScaleProbe", "KAPPA_RANGE"]

#: Scale changes outside this range are refused as implausible (the estimator then runs on unchanged).
KAPPA_RANGE = (0.05, 20.0)


class ScaleProbe:
    """``kappa`` of the module docstring, one sample at a time (arrays and scalars: a checkpoint captures it).

    Parameters
    ----------
    regressor : the plant's terms.
    sample_time : sampling period (s).
    theta0 : the initial estimates (the probe's own fit starts there, with the relative prior).
    kp, kd : the PD gains of the loop, for the time the estimation system takes to converge after a restart
        (:meth:`converge_time`).
    r1, r2 : the state-variable filter (RLS's default ``20, 400``: its 1 % settling time is 0.46 s).
    tau : seconds of the pre-change sums' exponential memory.
    window : seconds of post-change data in ``c_post``; ``None``: the filter's 1 % settling time.
    differentiator : a :class:`~servoid.derivatives.base.Differentiator` run on the position for the velocity
        of the terms nonlinear in it (friction), for a method that runs no derivative source of its own;
        ``None``: the velocity given to :meth:`feed` is used.
    observer : a :class:`~servoid.estimators.observer.VelocityObserver` for the friction terms of the probe's
        *own fit*, the one the detector watches: a second state-variable filter of the same regression with the
        friction at the observer's velocity on the probe's estimates (what ``rls`` reads by default, its growing
        memory discounting the fit as it discounts ``rls``'s), while the scale's sums keep the differentiator's (or
        the given) velocity, the model's own on both sides of the change; ``None``: one filter for both.
    p0_scale : the factor on the probe fit's relative prior that frees it from the position unit
        (:func:`~servoid.estimators.defaults.prior_scale`).
    """

    def __init__(self, regressor: Regressor, sample_time: float, theta0, *, kp: float, kd: float, r1: float = 20.0,
                 r2: float = 400.0, tau: float = 2.0, window: float | None = None, differentiator=None,
                 observer=None, p0_scale: float = 1.0):
        h = float(sample_time)
        self.regressor = regressor
        self.kp, self.kd = float(kp), float(kd)
        self.tau = float(tau)
        # the probe's filters wait five time constants, as before the least-squares methods' warm-up was lengthened
        # to 1e-6 of the start-up transient (docs/zoo.md): the change thresholds and the re-seed were set with it
        self.stage = FilterStage(regressor, h, FilterConfig(r1, r2), warmup=short_warmup(r1))
        self.stage_h = h
        self.differentiator = differentiator
        self.observer = observer
        # the detector's regression: the same filter with the friction at the observer's velocity
        self.detect_stage = (FilterStage(regressor, h, FilterConfig(r1, r2), warmup=short_warmup(r1))
                             if observer is not None else None)
        self.detect_phi = np.zeros(regressor.size)
        self.theta0 = np.array(theta0, dtype=float)
        self.theta = self.theta0.copy()
        # the probe's own fit of the filtered regression (the rls method's forgetting, the relative prior)
        self.info = InformationForm(np.diag(relative_covariance(self.theta0, KAPPA_P0 * p0_scale)), 0.9999, 0.1, h,
                                    method="change probe")
        rate = filter_decay_rate(r1, r2)
        #: the filter's 1 % settling time (s): post-change data are taken from this long after the detection
        self.settling_time = filter_settling_time(r1, r2)
        #: the filter's slowest decay rate (1/s): its inverse is the correlation time of the filtered residual
        self.decay = rate
        self.window = max(int(math.ceil((self.settling_time if window is None else window) / h)), 1)
        self._a = min(h / tau, 1.0)
        self.phi = np.zeros(regressor.size)
        self.y = math.nan
        self.eps = math.nan
        self.pre = np.zeros(3)           # exponentially weighted (sum z^2, sum z y, sum y^2) with the current estimate
        self.post = np.zeros(3)          # plain sums (z^2, z y, y^2) with theta_ref over the window
        self.snap = np.full((2, 3), np.nan)
        self.collected = 0
        self.kappa = math.nan            # the last scale applied (NaN: none yet)
        self.fit = np.full(2, np.nan)    # R^2 of the last pre- and post-change fits
        self.kappa_sd = math.nan         # the relative standard error of the last kappa

    def reset(self) -> None:
        self.theta[:] = self.theta0
        self.info.reset(self.theta0)
        self.stage.reset()
        if self.differentiator is not None:
            self.differentiator.reset()
        if self.observer is not None:
            self.observer.reset()
            self.detect_stage.reset()
        self.detect_phi[:] = 0.0
        self.phi[:] = 0.0
        self.y = math.nan
        self.eps = math.nan
        self.pre[:] = 0.0
        self.post[:] = 0.0
        self.snap[:] = np.nan
        self.collected = 0
        self.kappa = math.nan
        self.fit[:] = np.nan
        self.kappa_sd = math.nan

    def feed(self, position: float, velocity: float, acceleration: float, input: float) -> None:
        """Advance the filters and the probe's fit by one sample: ``y`` is NaN while the filters warm up or the
        velocity is missing; ``eps = y - H[phi] . theta_probe`` is the fit's a-priori residual, which the change
        detector watches."""
        if self.differentiator is not None:
            velocity, acceleration = self.differentiator.update(position)
        self.y = self.stage(position, velocity, acceleration, input, self.phi)
        phi, y = self.phi, self.y
        if self.observer is not None:
            # the fit the detector watches: friction at the model observer's velocity on the probe's estimates
            phi = self.detect_phi
            y = self.detect_stage(position, self.observer(position, input, self.theta), acceleration, input, phi)
        if math.isnan(y):
            self.eps = math.nan
            self._discount()
            return
        try:
            # the exact hold step of the information form, as rls: X(+) = d X + c phi phi^T, F(+) = d F + c phi y
            self.eps = self.info.step(self.theta, phi, y)
        except ServoidError:
            self.eps = math.nan
        if math.isnan(self.eps):
            # the probe's fit lost definiteness (no excitation for a long time; the step was refused) or met
            # non-finite data: it restarts, the estimator runs on
            self.info.reset(self.theta)
        self._discount()

    def _discount(self) -> None:
        # the observer's growing memory: its earliest (worst) velocities fade from the fit, as in rls
        if self.observer is not None:
            s = self.observer.discount()
            if s != 1.0:
                discount_regression(RLS_UPDATE, self.info.X, self.info.F, self.info.ldl, s)

    def after_reseed(self) -> None:
        """The probe's fit forgets the information along its own estimates (``keep = 1e-4``), as ``rls`` does."""
        if forget_along(self.info.X, self.info.F, self.theta, 1e-4):
            self.info.invalidate()

    def accumulate_pre(self, theta: np.ndarray) -> None:
        """Exponentially weighted sums of ``z^2`` and ``z y`` with the current estimate."""
        if math.isnan(self.y):
            return
        z = float(self.phi @ theta)
        # pre(k) = pre(k-1) + a ((z^2, z y) - pre(k-1))
        self.pre[0] += self._a * (z * z - self.pre[0])
        self.pre[1] += self._a * (z * self.y - self.pre[1])
        self.pre[2] += self._a * (self.y * self.y - self.pre[2])

    def keep_snapshot(self, slot: int) -> None:
        self.snap[slot] = self.pre

    def start(self) -> None:
        """Begin collecting the post-change sums."""
        self.post[:] = 0.0
        self.collected = 0

    def accumulate_post(self, theta_ref: np.ndarray) -> bool:
        """Add one sample with ``theta_ref``; True once ``window`` samples are in."""
        if not math.isnan(self.y):
            z = float(self.phi @ theta_ref)
            self.post[0] += z * z
            self.post[1] += z * self.y
            self.post[2] += self.y * self.y
            self.collected += 1
        return self.collected >= self.window

    def converge_time(self, theta: np.ndarray) -> float:
        """Seconds for the estimation system, restarted at the plant's state, to converge to it under ``theta``.

        The estimation system and the plant run the same PD loop, so their difference decays like that loop's
        error: to 1 % in ``ln(100) / (zeta wn)``, with ``(wn, zeta)`` of the loop linearised at rest with
        ``theta`` (:func:`~servoid.estimators.defaults.loop_frequency`).  At least the probe's window, at most
        ``tau``; the window when the model has no input term to linearise.
        """
        h = self.stage_h
        low = self.window * h
        loop = loop_frequency(self.regressor, theta, self.kp, self.kd)
        if loop is None or not loop[1] > 0:
            return low
        wn, zeta = loop
        return min(max(math.log(100.0) / (zeta * wn), low), self.tau)

    def scale(self, slot: int) -> float:
        r"""``kappa = c_post / c_pre``, or NaN when it is not a significant, well-fitted scale change.

        Each one-parameter fit ``y ~ c z`` has ``R^2 = (sum z y)^2 / (sum z^2 sum y^2)`` and a relative standard
        error ``sqrt((1 - R^2) / (R^2 n))``, ``n`` its independent samples: its length over the correlation time
        of the filtered residual, ``1 / (zeta wn)`` of the filter (0.1 s for ``r1 = 20, r2 = 400``); ``2 tau``
        for the exponentially weighted pre-change sums, ``window`` for the post-change ones.  With
        ``s^2 = s_pre^2 + s_post^2`` the scale is used when ``|ln kappa| > 3 s`` and ``kappa`` lies in
        :data:`KAPPA_RANGE`.  A false alarm (``kappa`` near 1) and a fit that the filtered regression does not
        carry (sharp friction through the filter, ``R^2`` low) both give NaN: the estimates are then kept.
        """
        zz0, zy0, yy0 = self.snap[slot]
        zz1, zy1, yy1 = self.post
        self.kappa_sd = math.nan
        if not (zz0 > 0 and zz1 > 0 and yy0 > 0 and yy1 > 0 and math.isfinite(zy0) and math.isfinite(zy1)):
            self.fit[:] = math.nan
            return math.nan
        # R^2 of each one-parameter fit y ~ c z: (sum z y)^2 / (sum z^2 sum y^2)
        self.fit[0] = r0 = zy0 * zy0 / (zz0 * yy0)
        self.fit[1] = r1 = zy1 * zy1 / (zz1 * yy1)
        c_pre, c_post = zy0 / zz0, zy1 / zz1
        if not (c_pre > 0 and c_post > 0 and r0 > 0 and r1 > 0):
            return math.nan
        kappa = c_post / c_pre
        n_pre, n_post = 2.0 * self.tau * self.decay, self.window * self.stage_h * self.decay
        # s^2 = (1 - R0^2) / (R0^2 n_pre) + (1 - R1^2) / (R1^2 n_post): the relative variance of kappa
        self.kappa_sd = math.sqrt(max(1.0 - r0, 0.0) / (r0 * n_pre) + max(1.0 - r1, 0.0) / (r1 * n_post))
        if not KAPPA_RANGE[0] <= kappa <= KAPPA_RANGE[1] or abs(math.log(kappa)) <= 3.0 * self.kappa_sd:
            return math.nan
        return kappa
