"""Recursive least squares with a forgetting factor (on-line baseline of Section 6).

Fits the plant's own regression ``y = theta . phi1`` (see :mod:`.regression`) with
the same exact hold step as the proposed method (:mod:`.information`):

    P^-1'  = phi1 phi1^T - gamma P^-1,   gamma = -ln(lam) / T
    theta' = P phi1 (y - phi1 . theta)

With ``lam = 1`` and no filter it is batch least squares on the same regressors,
recursively (regularised by ``P0^-1``).  The paper's settings for this baseline,
``delta = 0.5, r1 = 20, r2 = 400, P0 = diag(150, 200, 50, 50)``, are read as the
state-variable filter ``r2 / (s^2 + r1 s + r2)`` (an *interpretation*, see
:mod:`.regression`); the paper's set-ups (``examples/paper-section6.toml``, the servo
benchmark) name them, and where a configuration names neither ``r1`` nor ``r2`` the filter's double
pole is placed at three times the reference's highest frequency
(``servoid.estimators.defaults.state_variable_filter``).  The
forgetting factor is not printed: the project uses the proposed method's ``lam = 0.9999`` per ``T = 0.1`` s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np


from ..errors import ConfigError
from ..models.terms import Regressor
from .base import OnlineEstimator
from .information import InformationForm
from ._validate import check_gains
from .proposed import covariance0
from .observer import check_velocity_settings, friction_observer, observer_arrays
from .record_kernels import RLS as RLS_UPDATE
from .record_kernels import GP_SIZE, discount_regression, regression_run
from .filtered import filter_settling_time
from .regression import FilterConfig, make_stage

__all__ = ["RLSConfig", "RLS", "make_stage"]

#: The gradients' parameters, unused by the RLS update of the compiled record loop.
_NO_GAIN = np.zeros(GP_SIZE)
_NO_COUNT = np.zeros(2, dtype=np.int64)


@dataclass(frozen=True)
class RLSConfig:
    """RLS settings: forgetting ``lam`` per ``T`` seconds, ``P0``, data stage.

    ``filter = "svf"`` uses the state-variable filter ``r2 / (s^2 + r1 s + r2)``;
    ``filter = "none"`` uses the derivative source (algebraic differentiator).
    ``velocity``: where the friction terms (nonlinear in the velocity) of the filtered regression read the
    velocity: ``"source"`` (the derivative source) or ``"observer"`` (:mod:`.observer`, the default of a
    configuration that names no derivative source on a model with friction terms), with
    ``observer_bandwidth`` (rad/s; when the configuration does not set it, derived from the loop:
    :func:`servoid.assembly.derived_defaults`) and ``memory_exponent`` (the regression's growing memory while
    the observer's model improves: past data weighted ``(tau / t)^memory_exponent``; 0 = off).
    """

    lam: float = 0.9999
    T: float = 0.1
    P0: object = (150.0, 200.0, 50.0, 50.0)
    filter: str = "svf"
    r1: float = 20.0
    r2: float = 400.0
    velocity: str = "source"
    observer_bandwidth: float = 0.0
    memory_exponent: float = 4.0

    #: the gains that hold one value per parameter (checked against the plant: ``_validate.check_per_parameter``)
    PER_PARAMETER: ClassVar[dict] = {"P0": "covariance"}

    def __post_init__(self):
        check_gains(self, "identifier.rls", forgetting=True, whole=())
        if self.filter not in ("svf", "none"):
            raise ConfigError("identifier.rls.filter", self.filter,
                              "use 'svf' (state-variable filter) or 'none' (differentiator signals)")
        FilterConfig(self.r1, self.r2, "identifier.rls")
        check_velocity_settings(self, "identifier.rls")


class RLS(OnlineEstimator):
    """RLS with forgetting on the plant regression ``y = theta . phi1``."""

    method = "rls"
    label = "RLS"

    def __init__(self, regressor: Regressor, sample_time: float, config: RLSConfig, theta0, *, controller=None,
                 initial_state=None, delay_samples: int = 0):
        self.config = config
        self.h = float(sample_time)
        self.stage = make_stage(regressor, self.h, config.filter, config.r1, config.r2, delay_samples)
        self.info = InformationForm(covariance0(config.P0, regressor.size, "identifier.rls.P0"), config.lam,
                                    config.T, self.h, method=self.method)
        self.observer = friction_observer(self.stage, regressor, self.h, config, "identifier.rls")
        #: set by the fault guard: the next sample is skipped (the observer, not the source, gives the velocity)
        self.skip_next = False
        if config.filter == "svf":
            self.label = "RLS (state-variable filter, interpretation)"
            self.settling_time = filter_settling_time(config.r1, config.r2)
            self.reads_derivatives = self.stage.needs_velocity and self.observer is None
            if self.observer is not None:
                self.label = "RLS (state-variable filter, interpretation; friction on a model observer's velocity)"
                self.settling_time += self.observer.settling_time
        super().__init__(theta0)

    def _reset(self) -> None:
        self.info.reset(self.theta0)
        self.stage.reset()
        self.skip_next = False
        if self.observer is not None:
            self.observer.reset()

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
        updated = not math.isnan(y)
        if updated:
            # equation error and exact hold step of (21)/(24) on the plant regressor (NaN: the step was refused)
            self.error = self.info.step(self.theta, self.phi, y)
            self.target = y
            updated = not math.isnan(self.error)
        if self.observer is not None:
            # the observer's growing memory: its earliest (worst) velocities fade
            s = self.observer.discount()
            if s != 1.0:
                discount_regression(RLS_UPDATE, self.info.X, self.info.F, self.info.ldl, s)
        return updated

    def _run_kernel(self, start, cols, outs):
        if self.skip_next:
            return None                         # the fault guard's skip is taken by update
        if type(self)._step is not RLS._step:
            return None
        args = self.stage.kernel_args()
        counters, info = args[0], self.info
        x, v, a, u = cols[:4]
        try:
            return regression_run(RLS_UPDATE, *args[:13], self.phi, *args[13:], info.X, info.F, self.theta, info.d,
                                  info.c, info.S, info.ldl, info.S, 0.0, self.phi, self.phi, _NO_COUNT, _NO_GAIN,
                                  *observer_arrays(self.observer, self.p), x, v, a, u, start, *outs)
        finally:
            self.stage.set_counters(counters)

    def _after_step(self, status, e, position) -> bool:
        # the only status handed back: the update refused sample's (phi, y = e), nothing of the sample's update
        # done; the rest of the sample as _step does it (the observer's discount)
        self.info.refuse(self.phi, e)
        if self.observer is not None:
            s = self.observer.discount()
            if s != 1.0:
                discount_regression(RLS_UPDATE, self.info.X, self.info.F, self.info.ldl, s)
        return False
