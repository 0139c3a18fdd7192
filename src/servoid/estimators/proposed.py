"""The paper's on-line closed-loop identifier (Sections 4-5) and its estimation system.

An estimation system (6) with the current estimates runs beside the plant under its
own copy of the plant's PD controller (29), driven by the same reference.  At each
sample, with ``eps = plant - estimation system`` (9),

    u_e       = kp (r - w1) + kd (r' - w2)                       (29)
    phi2      = phi(w1, w2, u_e)                                 (50)
    w2'       = theta_hat . phi2                                 (6)
    e         = mu1 eps1 + mu2 eps2 + mu3 (xi2' - w2')           (49)
    P^-1'     = phi2 phi2^T + (ln lambda / T) P^-1               (51)/(21)
    theta_hat'= (1/mu3) P phi2 e                                 (48)

(48) with (51) is the minimiser (22) of the forgetting cost (11); it is integrated
exactly under a zero-order hold of ``phi2`` and ``e`` by
:func:`servoid.estimators.information.information_step` with target
``y = w2' + e / mu3``.  Then the estimation system is advanced over the
sample with RK4 (input held, the new estimates).  The plant's velocity ``xi2`` and
acceleration ``xi2'`` come from the derivative source; identification starts at the
first sample where both are available.

Also here, as a documented *reconstruction* of ref. [25] of the paper (not available
to us): :class:`RMCReconstruction`, the same estimation-model error with the plant's
measured regressor ``phi1 = phi(xi1, xi2, u)`` (53)-(56) instead of ``phi2``, no
forgetting and ``P0 = lambda I`` with the paper's ``lambda = 1e7`` read as the initial
covariance scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..control.pd import PDConfig
from ..errors import ConfigError
from ..models.terms import Regressor
from ._validate import check_gains, covariance0  # noqa: F401 (covariance0: imported from here too)
from .base import OnlineEstimator
from .information import InformationForm
from .online_kernels import proposed_run
from .kernels import (
    DIVERGED,
    DL_W2DOT,
    INFO_FAILED,
    PC_MU3,
    ST_EPS1,
    ST_EPS2,
    ST_SAMPLES,
    ST_U_E,
    ST_DIVERGED,
    ST_W1,
    ST_W2,
    UPDATED,
    new_delay_line,
    new_proposed_state,
    proposed_settings,
    proposed_step,
)

#: The matched variant's arrays, unused by the proposed method's record loop.
_NO_WEIGHTS = np.zeros(1)

#: The estimation system counts as diverged when |w1 - x| exceeds this times (1 + |x|).
_DIVERGED = 1e3

__all__ = ["ProposedConfig", "ProposedIdentifier", "RMCConfig", "RMCReconstruction", "covariance0"]


@dataclass(frozen=True)
class ProposedConfig:
    """Gains of the proposed identifier (the paper's symbols).

    Parameters
    ----------
    mu1, mu2, mu3 : float
        Output-error weights of (49); ``1/mu3`` is the adaptation gain.
    lam : float
        Forgetting factor, ``0 < lam <= 1`` (the paper uses 0.9999).
    T : float
        Forgetting time unit of (11), seconds.
    P0 : float or sequence
        Initial covariance: scalar (``P0 I``), diagonal, or full matrix.
    substeps : int
        RK4 steps per sample for the estimation system.
    """

    mu1: float = 3.4
    mu2: float = 1.3
    mu3: float = 0.02
    lam: float = 0.9999
    T: float = 0.1
    P0: object = 100.0
    substeps: int = 4

    #: the gains that hold one value per parameter (checked against the plant: ``_validate.check_per_parameter``)
    PER_PARAMETER: ClassVar[dict] = {"P0": "covariance"}

    def __post_init__(self):
        check_gains(self, "identifier.proposed", nonnegative=("mu1", "mu2"), positive=("mu3",), forgetting=True)


class ProposedIdentifier(OnlineEstimator):
    """The proposed on-line identifier (Sections 4-5): (6), (29), (48)-(51).

    Parameters
    ----------
    regressor : Regressor
        The plant's terms ``phi``.
    sample_time : float
        Sampling period ``h`` in seconds.
    config : ProposedConfig
    theta0 : sequence of float
        Initial estimates.
    controller : PDConfig
        The plant's controller; the estimation system gets its own copy (29).
    delay_samples : int
        Delay of the derivative source in samples: the plant and the estimation system are
        compared at ``t - delay_samples h`` (delay lines), so a smoother, delayed
        differentiator costs latency but no bias.  0 (default) is the published form.
    initial_state : (float, float) or None
        ``(w1(0), w2(0))``; None starts at the first measured position at rest.
    """

    method = "proposed"
    label = "Proposed"
    rescale_on_change = True
    _use_plant_regressor = False
    #: fixed by the gains (weights, forgetting, substeps, delay), compared with a checkpoint's before a resume
    #: (:func:`servoid.checkpoint.load_checkpoint`): a checkpoint written while the defaults derived other weights
    #: is refused, not resumed with them
    checkpoint_settings = ("_settings",)
    diagnostic_fields = ("eps1", "eps2", "u_e")

    def __init__(self, regressor: Regressor, sample_time: float, config: ProposedConfig, theta0, *,
                 controller: PDConfig, initial_state=None, delay_samples: int = 0):
        self.regressor = regressor
        self.codes, self.params = regressor.codes, regressor.params
        self.config = config
        self.h = float(sample_time)
        if len(theta0) != regressor.size:
            raise ConfigError("identifier.theta0", list(theta0), f"give {regressor.size} initial estimates")
        self.controller = controller
        if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)) or delay_samples < 0:
            raise ConfigError("identifier.differentiator", delay_samples, "the derivative delay must be a whole number "
                                                                          "of samples >= 0")
        self.delay_samples = int(delay_samples)
        self.lag = self.delay_samples
        self._ccfg = controller.kernel_array()
        self.initial_state = initial_state
        self.info = InformationForm(covariance0(config.P0, regressor.size, f"identifier.{self.method}.P0"),
                                    config.lam, config.T, self.h, method=self.method)
        self._work = np.empty(regressor.size)
        self._phi1 = np.empty(regressor.size)
        self._settings = proposed_settings(config.mu1, config.mu2, config.mu3, self.info.d, self.info.c, self.h,
                                           config.substeps, self._use_plant_regressor, _DIVERGED, delay_samples)
        super().__init__(theta0)

    @property
    def update_regressor(self) -> np.ndarray:
        """The regressor of the last update: ``phi2`` at the compared instant (proposed, matched) or the
        plant's ``phi1 = phi(xi1, xi2, u)`` (RMC).  ``phi`` itself is always this sample's ``phi2``."""
        return self._phi1

    def _reset(self) -> None:
        self._phi1[:] = 0.0
        self.info.reset(self.theta0)
        self.controller_memory = np.full(2, np.nan)
        self.state = new_proposed_state()
        self.delay_line = new_delay_line(self.delay_samples, self.p)
        if self.initial_state is not None:
            self.state[ST_W1], self.state[ST_W2] = map(float, self.initial_state)

    def _after_rollback(self, position: float, velocity: float) -> None:
        """After a change: the estimation system restarts at the plant's measured position and velocity."""
        if math.isfinite(position) and math.isfinite(velocity):
            self.state[ST_W1], self.state[ST_W2] = position, velocity

    # the estimation system's state and signals, for inspection and diagnostics
    w1 = property(lambda self: float(self.state[ST_W1]))
    w2 = property(lambda self: float(self.state[ST_W2]))
    u_e = property(lambda self: float(self.state[ST_U_E]))
    eps1 = property(lambda self: float(self.state[ST_EPS1]))
    eps2 = property(lambda self: float(self.state[ST_EPS2]))

    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        info = self.info
        status, e = proposed_step(self.state, self.controller_memory, info.X, info.F, self.theta, self.phi, self._phi1,
                                  info.S, info.ldl, self._work, self.codes, self.params, self._settings, self._ccfg,
                                  self.delay_line, position, velocity, acceleration, input, reference,
                                  reference_velocity)
        return self._after_step(status, e, position)

    def _run_kernel(self, start, cols, outs):
        if type(self)._step is not ProposedIdentifier._step:
            return None                         # a variant with a step of its own (matched weights)
        info = self.info
        return proposed_run(False, _NO_WEIGHTS, _NO_WEIGHTS, _NO_WEIGHTS, self.state, self.controller_memory, info.X,
                            info.F, self.theta, self.phi, self._phi1, info.S, info.ldl, self._work, self.codes,
                            self.params, self._settings, self._ccfg, self.delay_line, *cols, start, *outs)

    def _after_step(self, status, e, position) -> bool:
        info = self.info
        if status == INFO_FAILED:
            info.refuse(self._phi1, e)
        if self.state[ST_DIVERGED] != 0.0 and not self.diverged:
            # (also where the same sample's update was refused: the status is then INFO_FAILED)
            self.diverged = (f"the estimation system diverged (w1 = {self.state[ST_W1]:.3g} while the plant is at "
                             f"{position:.3g}); the estimates were held from then on")
        self.error = e
        if status in (UPDATED, DIVERGED) and not math.isnan(e):
            # the target of the step, y = w2'(t - D h) + e / mu3 (the delay line's row of this comparison)
            D = self.delay_samples
            row = (int(self.state[ST_SAMPLES]) - 1 - D) % (D + 1)
            self.target = float(self.delay_line[row, DL_W2DOT] + e / self._settings[PC_MU3])
        return status in (UPDATED, DIVERGED) and not math.isnan(e)


@dataclass(frozen=True)
class RMCConfig:
    """Gains of the RMC reconstruction (ref. [25] of the paper; a reconstruction).

    ``lam`` is read as the initial covariance scale ``P0 = lam I`` (the paper prints
    ``lambda = 1e7`` for RMC, which cannot be a forgetting factor).
    """

    mu1: float = 0.35
    mu2: float = 0.5
    mu3: float = 0.06
    lam: float = 1e7
    substeps: int = 4

    def __post_init__(self):
        check_gains(self, "identifier.rmc", nonnegative=("mu1", "mu2"), positive=("mu3", "lam"), covariance=())


class RMCReconstruction(ProposedIdentifier):
    """RMC (reconstruction) of ref. [25]: estimation-model error, plant regressor, no forgetting.

    The paper describes [25] as on-line, estimation-model based and "similar" to the
    proposed method, differing in the output error and in using the plant's signals in
    the regressor.  This class implements that reading and nothing more:

        y      = (mu1 eps1 + mu2 eps2) / mu3 + xi2'
        phi1   = phi(xi1, xi2, u)                 (plant signals, (53)-(56) estimates)
        theta  = argmin int (y - phi1 . theta)^2  (no forgetting), P0 = lam I.
    """

    method = "rmc"
    label = "RMC (reconstruction)"
    _use_plant_regressor = True

    def __init__(self, regressor, sample_time, config: RMCConfig, theta0, *, controller, initial_state=None,
                 delay_samples: int = 0):
        inner = ProposedConfig(mu1=config.mu1, mu2=config.mu2, mu3=config.mu3, lam=1.0, T=1.0,
                               P0=config.lam, substeps=config.substeps)
        super().__init__(regressor, sample_time, inner, theta0, controller=controller, initial_state=initial_state,
                         delay_samples=delay_samples)
        self.rmc_config = config
