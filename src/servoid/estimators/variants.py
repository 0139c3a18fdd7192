"""Documented variants of the proposed identifier (not the published method).

:class:`MatchedWeightIdentifier` ("matched output-error weights")
-----------------------------------------------------------------
The published method (:class:`~servoid.estimators.proposed.ProposedIdentifier`) fits,
by least squares with forgetting on the estimation system's regressor ``phi2``, the target

    y = w2' + e / mu3 = (mu1 / mu3) eps1 + (mu2 / mu3) eps2 + xi2'          (49)

Substituting the plant under the PD law ``u = kp (r - x) - kd v_m`` (the paper's (33)):

    y = theta . phi2 + (mu1/mu3 - b kp) eps1 + (mu2/mu3 - a - b kd) eps2
        - c2 (sign xi2 - sign w2) + r                                        (V1)

with ``r`` the plant's model residual.  On a real plant the model is never exact, the
estimation system drifts from the plant even at the best parameters (on EMPS,
``eps1`` is 1.6 um rms at the IDIM-LS values), and with fixed weights well above the
loop's stiffness (the project's rule ``mu1/mu3 = 9 b0 kp``) the term
``(mu1/mu3 - b kp) eps1`` is the largest error in the target and is correlated with
``phi2``: the estimates are biased (EMPS: Fv +7 %, Fc -5 %, offset -10 %).  Fixed weights
cannot be matched to the unknown ``b`` and ``a``.

The variant ties the weights to the *current* estimates of the loop's own stiffness and
damping,

    mu1/mu3 = kappa1 * b_hat kp,       mu2/mu3 = kappa2 * (a_hat + b_hat kd)     (V2)

where ``b_hat = theta_hat . d phi / d u`` and ``a_hat = -theta_hat . d phi / d x'`` are
read from the linear input and velocity terms of the regressor (``b_hat`` clipped at 0,
``a_hat + b_hat kd`` clipped at 0).  With ``kappa1 = kappa2 = 1`` the state-error terms of
(V1) vanish as the estimates converge, and the target becomes the equation error on the
estimation system's (noise-free) regressor, ``y = theta . phi2 - c2 (sign xi2 - sign w2)
+ r``.  The update is otherwise the published exact hold step of (48)/(51) with target
``y`` (``mu3`` cancels and is not a gain of the variant), and the estimation system (6),
(29) runs as published.

Everything else (estimation system, its PD copy, derivative source, forgetting, divergence
guard) is inherited unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..control.pd import PDConfig
from ..errors import ConfigError
from ..models.terms import Regressor
from ._validate import check_gains
from .kernels import PC_MU1, PC_MU2
from .online_kernels import AUX_SIZE, AX_KAPPA1, AX_KAPPA2, AX_KD, AX_KP, matched_weights, proposed_run
from .proposed import ProposedConfig, ProposedIdentifier

__all__ = ["MatchedWeightConfig", "MatchedWeightIdentifier"]


@dataclass(frozen=True)
class MatchedWeightConfig:
    """Gains of :class:`MatchedWeightIdentifier`.

    Parameters
    ----------
    kappa1, kappa2 : float
        Multipliers of the estimated stiffness ``b_hat kp`` and damping
        ``a_hat + b_hat kd`` in (V2); 1 gives the equation-error limit, >= 0.
    lam : float
        Forgetting factor per ``T``, ``0 < lam <= 1``.
    T : float
        Forgetting time unit, seconds.
    P0 : float or sequence
        Initial covariance: scalar, diagonal or full matrix.
    substeps : int
        RK4 steps per sample for the estimation system.
    """

    kappa1: float = 1.0
    kappa2: float = 1.0
    lam: float = 0.9999
    T: float = 0.1
    P0: object = 1.0e4
    substeps: int = 4

    #: the gains that hold one value per parameter (checked against the plant: ``_validate.check_per_parameter``)
    PER_PARAMETER: ClassVar[dict] = {"P0": "covariance"}

    def __post_init__(self):
        check_gains(self, "identifier.matched", nonnegative=("kappa1", "kappa2"), forgetting=True)


def _linear_term_weights(regressor: Regressor, signal: int) -> np.ndarray:
    """``d phi / d signal`` of the terms linear in ``signal`` (0 elsewhere)."""
    g = np.zeros(regressor.size)
    for i, t in enumerate(regressor.terms):
        if t.signal == signal and t.func == 0 and t.power == 1:
            g[i] = t.coef
    return g


class MatchedWeightIdentifier(ProposedIdentifier):
    """Proposed identifier with output-error weights matched to the estimated loop (V2).

    Per sample, with the published estimation system (6), (29) and ``phi2`` (50):

        b_hat = max(theta_hat . dphi/du, 0),  d_hat = max(-theta_hat . dphi/dx' + b_hat kd, 0)
        y     = kappa1 b_hat kp eps1 + kappa2 d_hat eps2 + xi2'        (49) with (V2)
        X <- d X + c phi2 phi2^T,  F <- d F + c phi2 y,  theta_hat = X^-1 F   (48)/(51)

    Parameters
    ----------
    regressor, sample_time, theta0, controller, initial_state, delay_samples
        As for :class:`~servoid.estimators.proposed.ProposedIdentifier`.
    config : MatchedWeightConfig

    Raises
    ------
    ConfigError
        If the regressor has no term linear in the input (``b_hat`` undefined).
    """

    method = "matched"
    label = "Proposed, matched weights (variant)"
    #: its weights (in ``_settings``) follow the estimates sample by sample: nothing there to compare at a resume
    checkpoint_settings = ()
    config_class = MatchedWeightConfig
    diagnostic_fields = ("eps1", "eps2", "u_e", "stiffness", "damping")

    def __init__(self, regressor: Regressor, sample_time: float, config: MatchedWeightConfig, theta0, *,
                 controller: PDConfig, initial_state=None, delay_samples: int = 0):
        if not isinstance(config, MatchedWeightConfig):
            raise ConfigError("identifier.matched", config, "give a MatchedWeightConfig")
        self._du = _linear_term_weights(regressor, 2)
        self._dv = _linear_term_weights(regressor, 1)
        if not np.any(self._du):
            raise ConfigError("plant.regressor", list(regressor.texts),
                              "the matched-weight variant needs a term linear in 'input'")
        inner = ProposedConfig(mu1=0.0, mu2=0.0, mu3=1.0, lam=config.lam, T=config.T, P0=config.P0,
                               substeps=config.substeps)
        super().__init__(regressor, sample_time, inner, theta0, controller=controller, initial_state=initial_state,
                         delay_samples=delay_samples)
        self.config = config
        self.kp, self.kd = float(controller.kp), float(controller.kd)
        # the constants of matched_weights (V2)
        self._aux = np.zeros(AUX_SIZE)
        self._aux[AX_KAPPA1], self._aux[AX_KAPPA2] = config.kappa1, config.kappa2
        self._aux[AX_KP], self._aux[AX_KD] = self.kp, self.kd

    def _reset(self) -> None:
        super()._reset()
        self.stiffness = self.damping = math.nan

    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        # (V2) from the estimates before this sample's update; then the published step (6), (29),
        # (48)-(51) with mu1 = stiffness, mu2 = damping, mu3 = 1
        matched_weights(self.theta, self._du, self._dv, self._aux, self._settings)
        self.stiffness, self.damping = float(self._settings[PC_MU1]), float(self._settings[PC_MU2])
        return super()._step(position, velocity, acceleration, input, reference, reference_velocity)

    def _run_kernel(self, start, cols, outs):
        if type(self)._step is not MatchedWeightIdentifier._step:
            return None
        info = self.info
        try:
            return proposed_run(True, self._du, self._dv, self._aux, self.state, self.controller_memory, info.X, info.F,
                               self.theta, self.phi, self._phi1, info.S, info.ldl, self._work, self.codes,
                               self.params, self._settings, self._ccfg, self.delay_line, *cols, start, *outs)
        finally:
            if len(cols[0]) > start:
                self.stiffness, self.damping = float(self._settings[PC_MU1]), float(self._settings[PC_MU2])
