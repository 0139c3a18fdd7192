"""Gradient and normalised-gradient estimators (cheap on-line alternatives).

Both fit the plant regression ``y = theta . phi1`` (see :mod:`.regression`):

* gradient:            ``theta' = Gamma phi1 (y - phi1 . theta)``, ``Gamma = diag(gamma)``,
  explicit step ``theta += h Gamma phi1 e``; stable only while
  ``h phi1^T Gamma phi1 < 2``, and as slow as the smallest eigenvalue of
  ``Gamma E[phi1 phi1^T]``: the user must scale ``gamma`` to the signals.
* normalised gradient: ``theta += gamma D phi1 e / (rho + phi1^T D phi1)`` with
  ``D = diag(1 / m_i)``, ``m_i`` a running mean square of ``phi1_i`` (time constant
  ``tau`` seconds, floored at ``1e-3 max_j m_j``).  Scale-free: it is NLMS in coordinates where every regressor
  component has unit power, stable for ``0 < gamma < 2``.

They keep no covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..models.terms import Regressor
from .base import OnlineEstimator
from .kernels import gradient_step
from .online_kernels import CT_GAIN
from .observer import disabled_arrays
from .record_kernels import GP_ALPHA, GP_RHO, GP_SIZE, GP_STEP, GRADIENT, NORMALIZED, regression_run
from ..validators import per_parameter
from ._validate import number as _positive
from .regression import FilterConfig
from .regression import short_warmup
from .rls import make_stage

__all__ = ["GradientConfig", "Gradient", "NormalizedGradientConfig", "NormalizedGradient"]


def _stage_fields(sec, cfg):
    if cfg.filter not in ("svf", "none"):
        raise ConfigError(f"{sec}.filter", cfg.filter, "use 'svf' (state-variable filter) or 'none' (differentiator signals)")
    FilterConfig(cfg.r1, cfg.r2, sec)


@dataclass(frozen=True)
class GradientConfig:
    """``gamma``: adaptation gain, scalar or one per parameter (1/(unit of phi_i)^2 per second)."""

    gamma: object = 1.0
    filter: str = "svf"
    r1: float = 20.0
    r2: float = 400.0

    #: the gains that hold one value per parameter (checked against the plant: ``_validate.check_per_parameter``)
    PER_PARAMETER: ClassVar[dict] = {"gamma": "vector"}

    def __post_init__(self):
        g = self.gamma
        if isinstance(g, (list, tuple, np.ndarray)):
            object.__setattr__(self, "gamma", tuple(_positive("identifier.gradient", "gamma", float(v)) for v in g))
        else:
            object.__setattr__(self, "gamma", _positive("identifier.gradient", "gamma", g))
        _stage_fields("identifier.gradient", self)


@dataclass(frozen=True)
class NormalizedGradientConfig:
    """``gamma`` in (0, 2) per sample, ``rho`` > 0 regularises the normalisation,
    ``tau`` (s) the time constant of the running mean squares."""

    gamma: float = 0.01
    rho: float = 1.0
    tau: float = 20.0
    filter: str = "svf"
    r1: float = 20.0
    r2: float = 400.0

    def __post_init__(self):
        sec = "identifier.normalized-gradient"
        g = _positive(sec, "gamma", self.gamma)
        if g >= 2:
            raise ConfigError(f"{sec}.gamma", g, "the normalised step must satisfy 0 < gamma < 2")
        object.__setattr__(self, "gamma", g)
        object.__setattr__(self, "rho", _positive(sec, "rho", self.rho))
        object.__setattr__(self, "tau", _positive(sec, "tau", self.tau))
        _stage_fields(sec, self)


class _GradientBase(OnlineEstimator):
    def __init__(self, regressor: Regressor, sample_time: float, config, theta0, *, controller=None, initial_state=None,
                 delay_samples: int = 0):
        self.config = config
        self.h = float(sample_time)
        # five time constants of warm-up: the gradients' own dynamics forget the filters' start (short_warmup)
        self.stage = make_stage(regressor, self.h, config.filter, config.r1, config.r2, delay_samples,
                                warmup=short_warmup(config.r1))
        super().__init__(theta0)

    def _reset(self) -> None:
        self.stage.reset()
        self._reset_gain()

    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        y = self.stage(position, velocity, acceleration, input, self.phi)
        if math.isnan(y):
            return False
        self._update_gain()
        self.error = gradient_step(self.theta, self.phi, y, self._gain, self._rho, self._step_size)
        self.target = y
        return True

    #: The update code of the compiled record loop.
    _record_method = GRADIENT

    def _run_kernel(self, start, cols, outs):
        if type(self)._step is not _GradientBase._step or \
                type(self)._update_gain not in (Gradient._update_gain, NormalizedGradient._update_gain):
            return None                         # a subclass with a step or gain of its own
        args = self.stage.kernel_args()
        counters, p = args[0], self.p
        gpar = np.zeros(GP_SIZE)
        gpar[GP_RHO], gpar[GP_STEP], gpar[GP_ALPHA] = self._rho, self._step_size, getattr(self, "_alpha", 0.0)
        gcount = np.zeros(2, dtype=np.int64)
        gcount[CT_GAIN] = getattr(self, "_n", 0)
        ms = getattr(self, "_ms", self._gain)
        x, v, a, u = cols[:4]
        scratch = np.zeros((p, p))
        try:
            return regression_run(self._record_method, *args[:13], self.phi, *args[13:], scratch, self.phi, self.theta,
                                  1.0, 0.0, scratch, scratch, scratch, 0.0, self._gain, ms, gcount, gpar,
                                  *disabled_arrays(p), x, v, a, u, start, *outs)
        finally:
            self.stage.set_counters(counters)
            if hasattr(self, "_n"):
                self._n = int(gcount[CT_GAIN])


class Gradient(_GradientBase):
    """Plain gradient: ``theta += h diag(gamma) phi1 e``."""

    method = "gradient"
    label = "Gradient"

    def _reset_gain(self) -> None:
        gamma = per_parameter("identifier.gradient.gamma", self.config.gamma, self.p)
        self._gain = np.broadcast_to(np.asarray(gamma, dtype=float) * self.h, (self.p,)).copy()
        self._rho = -1.0
        self._step_size = 1.0

    def _update_gain(self) -> None:
        pass


class NormalizedGradient(_GradientBase):
    """Normalised gradient: ``theta += gamma D phi1 e / (rho + phi1^T D phi1)``, ``D = diag(1/m)``."""

    method = "normalized-gradient"
    label = "Normalised gradient"
    _record_method = NORMALIZED

    def _reset_gain(self) -> None:
        self._ms = np.zeros(self.p)
        self._n = 0
        self._gain = np.zeros(self.p)
        self._rho = self.config.rho
        self._step_size = self.config.gamma
        self._alpha = -math.expm1(-self.h / self.config.tau)

    def _update_gain(self) -> None:
        # running mean square of each component (exact mean while fewer samples than tau)
        self._n += 1
        a = max(self._alpha, 1.0 / self._n)
        self._ms += a * (self.phi * self.phi - self._ms)
        # D = diag(1 / m), m floored at 1e-3 max(m) so that a component that has not been
        # excited yet cannot take a huge step: the step is gamma D phi e / (rho + phi^T D phi)
        floor = max(1e-3 * float(self._ms.max()), 1e-300)
        self._gain[:] = 1.0 / np.maximum(self._ms, floor)
