r"""Kalman filter on the parameters: a random walk observed through the plant regression.

The model (MATLAB's ``recursiveLS`` with the "Kalman filter" option):

.. math::

    \theta_k = \theta_{k-1} + w_k, \quad w_k \sim N(0, Q); \qquad
    y_k = \varphi_k^\top \theta_k + v_k, \quad v_k \sim N(0, R)

with ``y = theta . phi1`` the plant's own regression from the same data stage as RLS
(:func:`servoid.estimators.regression.make_stage`: the state-variable filter, or the
derivative source).  Per sample, predict then correct:

.. math::

    P^- = P + Q, \quad s = \varphi^\top P^- \varphi + R, \quad K = P^- \varphi / s, \\
    \hat\theta \leftarrow \hat\theta + K (y - \varphi^\top \hat\theta), \quad
    P = (I - K \varphi^\top) P^- (I - K \varphi^\top)^\top + R K K^\top

The covariance update is Joseph's form, a sum of a congruence of ``P^-`` and a positive
semi-definite term, so ``P`` stays symmetric positive definite for any step (and it is
symmetrised after each step against round-off).  ``Q = 0`` is recursive least squares
without forgetting, weighted ``1 / R``; a ``Q > 0`` keeps the filter awake for parameters
that drift.  ``Q`` and ``R`` are per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..models.terms import Regressor
from ..validators import is_real, per_parameter
from ._validate import number
from .base import OnlineEstimator
from .defaults import relative_covariance
from .proposed import covariance0
from .kernels import kalman_step
from .observer import check_velocity_settings, friction_observer, observer_arrays
from .record_kernels import GP_SIZE, KALMAN, discount_regression, regression_run
from .filtered import filter_settling_time
from .regression import FilterConfig, make_stage

__all__ = ["KalmanConfig", "KalmanFilter", "kalman_step", "KAPPA_Q"]

#: The gradients' parameters, unused by the Kalman update of the compiled record loop.
_NO_GAIN = np.zeros(GP_SIZE)
_NO_COUNT = np.zeros(2, dtype=np.int64)

_SECTION = "identifier.kalman"

#: Default ``Q = KAPPA_Q diag(theta0^2)`` per sample (relative, like ``P0``): over 10^4 samples the
#: random walk allows a drift of about 0.1 % of each parameter.
KAPPA_Q = 1e-10


@dataclass(frozen=True)
class KalmanConfig:
    """Kalman-filter settings (``[identifier.kalman]``).

    Attributes
    ----------
    Q : float, list of float or None
        Process-noise covariance of the random walk per sample: a scalar (``Q I``) or the
        diagonal, each >= 0.  None: ``KAPPA_Q diag(theta0^2)`` (:func:`~servoid.estimators.defaults.relative_covariance`).
    R : float
        Measurement-noise variance of the regression target per sample (> 0).  Derived where the configuration
        does not set it: 1 divided by the prior's unit scale (:func:`~servoid.estimators.defaults.prior_scale`),
        the target's variance in its own units.
    P0 : float, list or matrix
        Initial covariance; when the configuration does not set it, ``relative_covariance(theta0)``.
    filter, r1, r2 :
        The data stage, as for RLS: ``"svf"`` (state-variable filter ``r2 / (s^2 + r1 s + r2)``)
        or ``"none"`` (the derivative source).
    velocity, observer_bandwidth, memory_exponent :
        Where the filtered friction terms read the velocity, as for RLS (:mod:`.observer`); the growing memory
        divides the covariance by the discount.
    """

    Q: object = None
    R: float = 1.0
    P0: object = 1e6
    filter: str = "svf"
    r1: float = 20.0
    r2: float = 400.0
    velocity: str = "source"
    observer_bandwidth: float = 0.0
    memory_exponent: float = 4.0

    #: the gains that hold one value per parameter (checked against the plant: ``_validate.check_per_parameter``)
    PER_PARAMETER: ClassVar[dict] = {"P0": "covariance", "Q": "vector"}

    def __post_init__(self):
        object.__setattr__(self, "R", number(_SECTION, "R", self.R))
        q = self.Q
        if q is not None:
            vals = list(q) if isinstance(q, (list, tuple, np.ndarray)) else [q]
            if not vals or not all(is_real(v) and math.isfinite(v) and v >= 0 for v in vals):
                raise ConfigError(f"{_SECTION}.Q", q, "give the process-noise variance per sample: a number >= 0 "
                                                      "or one per parameter")
            object.__setattr__(self, "Q", float(vals[0]) if not isinstance(q, (list, tuple, np.ndarray))
                               else tuple(float(v) for v in vals))
        if isinstance(self.P0, (list, np.ndarray)):
            object.__setattr__(self, "P0", tuple(np.asarray(self.P0, dtype=float).tolist()))
        if self.filter not in ("svf", "none"):
            raise ConfigError(f"{_SECTION}.filter", self.filter,
                              "use 'svf' (state-variable filter) or 'none' (differentiator signals)")
        FilterConfig(self.r1, self.r2, _SECTION)
        check_velocity_settings(self, _SECTION)




class KalmanFilter(OnlineEstimator):
    """Kalman filter on the parameters (random walk) on the plant regression ``y = theta . phi1``."""

    method = "kalman"
    label = "Kalman filter (random walk)"
    #: derived from the configuration (R divided by the prior's unit scale, Q and P0 relative to theta0): a checkpoint
    #: whose values differ was written by a servoid that derived them otherwise, and is refused (servoid.checkpoint)
    checkpoint_settings = ("R", "Q", "P0")

    def __init__(self, regressor: Regressor, sample_time: float, config: KalmanConfig, theta0, *, controller=None,
                 initial_state=None, delay_samples: int = 0):
        if not isinstance(config, KalmanConfig):
            raise ConfigError(_SECTION, config, "give a KalmanConfig")
        self.config = config
        self.h = float(sample_time)
        p = regressor.size
        self.stage = make_stage(regressor, self.h, config.filter, config.r1, config.r2, delay_samples)
        self.P0 = covariance0(config.P0, p, f"{_SECTION}.P0")
        q = relative_covariance(theta0, KAPPA_Q) if config.Q is None else per_parameter(f"{_SECTION}.Q", config.Q, p)
        self.Q = np.diag(np.broadcast_to(np.asarray(q, dtype=float), (p,)))
        self.R = float(config.R)
        self.cov = np.empty((p, p))
        self._Pp = np.empty((p, p))
        self._K = np.empty(p)
        self.observer = friction_observer(self.stage, regressor, self.h, config, _SECTION)
        #: set by the fault guard: the next sample is skipped (the observer, not the source, gives the velocity)
        self.skip_next = False
        if self.observer is not None:
            self.label = "Kalman filter (random walk; friction on a model observer's velocity)"
            self.reads_derivatives = False
            self.settling_time = filter_settling_time(config.r1, config.r2) + self.observer.settling_time
        super().__init__(theta0)

    def derived_gains(self) -> dict:
        """``Q``'s diagonal (``KAPPA_Q diag(theta0^2)`` where the configuration gives none)."""
        return {"Q": [float(v) for v in np.diag(self.Q)]}

    def _reset(self) -> None:
        self.cov[:] = self.P0
        self.stage.reset()
        self.skip_next = False
        if self.observer is not None:
            self.observer.reset()

    @property
    def P(self) -> np.ndarray:
        """The covariance of the estimates."""
        return self.cov.copy()

    def info_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``P^-1`` (ascending)."""
        return np.sort(1.0 / np.linalg.eigvalsh(self.cov))

    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        if self.observer is not None:
            # the friction terms' velocity: the model observer on the current estimates
            velocity = self.observer(position, input, self.theta)
            skip, self.skip_next = self.skip_next, False
            if skip:
                # the fault guard skips this sample (a held or frozen position): the stage waits and its filters
                # start again, as they do on a derivative source's NaN
                velocity = math.nan
        y = self.stage(position, velocity, acceleration, input, self.phi)
        updated = False
        if not math.isnan(y):
            self.error = kalman_step(self.theta, self.cov, self.phi, y, self.Q, self.R, self._Pp, self._K)
            self.target = y
            updated = not math.isnan(self.error)
        if self.observer is not None:
            # the observer's growing memory: its earliest (worst) velocities fade (the covariance grows by 1 / s)
            s = self.observer.discount()
            if s != 1.0:
                discount_regression(KALMAN, self.cov, self._K, self._Pp, s)
        return updated

    def _run_kernel(self, start, cols, outs):
        if self.skip_next:
            return None                         # the fault guard's skip is taken by update
        if type(self)._step is not KalmanFilter._step:
            return None
        args = self.stage.kernel_args()
        counters = args[0]
        x, v, a, u = cols[:4]
        try:
            # the covariance in X's place, the scratch Pp, K in S's and F's
            return regression_run(KALMAN, *args[:13], self.phi, *args[13:], self.cov, self._K, self.theta, 1.0, 0.0,
                                  self._Pp, self._Pp, self.Q, self.R, self._K, self._K, _NO_COUNT, _NO_GAIN,
                                  *observer_arrays(self.observer, self.p), x, v, a, u, start, *outs)
        finally:
            self.stage.set_counters(counters)
