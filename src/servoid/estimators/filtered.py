"""A derivative-free variant of the proposed identifier (not the published method).

The published identifier (:class:`~servoid.estimators.proposed.ProposedIdentifier`)
needs the plant's velocity ``xi2`` and acceleration ``xi2'`` in the output error (49),

    e = mu1 eps1 + mu2 eps2 + mu3 eps2' = (mu3 s^2 + mu2 s + mu1) eps1,      eps1 = x - w1,

and gets them from the algebraic differentiator (53)-(56).  Since ``e`` is a polynomial in
``s`` acting on the *position* error alone, a stable filter ``H(s) = r2 / (s^2 + r1 s + r2)``
makes it computable from positions (``docs/derivative-free.md`` derives all of this):

    e_f   = H[e] = mu1 H[eps1] + mu2 s H[eps1] + mu3 s^2 H[eps1]                  (F1)
    phi_f = H[phi2],   phi2 = phi(w1, w2, u_e)  (the estimation system's (50))       (F3)

where ``(H[v], s H[v])`` are the two states of a filter channel driven by ``v`` and
``s^2 H[v] = r2 (v - H[v]) - r1 s H[v]``.  By (15)/(31),
``e_f = mu3 H[theta_tilde . phi2] + H[state and model terms]``; with slowly varying
``theta_tilde`` (the swapping lemma) ``H[theta_tilde . phi2] ~ theta_tilde . phi_f``.  The
update is least squares with forgetting, the published exact hold step of (48)/(51), with
one of two targets:

    form = "error":      y_f = theta_hat . phi_f + e_f / mu3                        (F4)
                         i.e. theta_hat' = (1/mu3) P phi_f e_f   (the filtered (48))
    form = "augmented":  y_f = H[(mu1 eps1 + mu2 eps2) / mu3 + xi2']
                             = s^2 H[x] + (mu1 H[eps1] + mu2 s H[eps1]) / mu3       (F6)
                         i.e. theta_hat' = P phi_f (e_f / mu3 + swap)  (the filtered (22))

They differ by the *swapping term* ``swap = H[theta_hat . phi2] - theta_hat . phi_f`` (F7),
which "error" neglects (it is zero only while the estimates are constant) and "augmented"
adds back exactly (Monopoli's augmented error; ``H[theta_hat . phi2] = s^2 H[w1]`` is known
because ``w1'' = theta_hat . phi2`` in the estimation system).  "augmented" is an exact
linear regression ``y_f = theta . phi_f + H[state and model terms]``, the filtered form of
the published (22); it is the default because "error" is measured to fail on the shipped
examples with their gains (``docs/derivative-free.md``).  ``swap`` is recorded per sample.

The estimation system (6) with its PD copy (29) runs exactly as in the published method.
Between samples the plant's and the estimation system's positions are smooth, so ``eps1``
and ``x`` are taken linear between samples and ``phi2`` linear from its value at ``t_k`` to
its value at ``t_{k+1}`` with ``u_e`` held (exact for the held input term); each channel is
discretised *exactly* for such inputs (F5).  The velocity and acceleration arguments of
:meth:`~servoid.estimators.base.OnlineEstimator.update` are ignored (they may be NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..control.pd import PDConfig
from ..errors import ConfigError
from ..models.terms import Regressor
from ._validate import check_gains, number
from .base import OnlineEstimator
from .defaults import FILTERED_WEIGHTS, output_error_weights
from .filtered_kernels import (
    DIVERGED,
    FORM_AUGMENTED,
    FORM_ERROR,
    FS_DIVERGED,
    FS_E_F,
    FS_EPS1,
    FS_SWAP,
    FS_U_E,
    FS_W1,
    FS_W2,
    INFO_FAILED,
    UPDATED,
    FC_MU3,
    FC_WARMUP,
    filtered_run,
    filtered_settings,
    filtered_step,
    filtered_target,
    new_filtered_state,
)
from .information import InformationForm
from .proposed import covariance0

__all__ = ["FilteredConfig", "FilteredProposedIdentifier", "foh_matrices", "filter_settling_time", "filter_decay_rate",
           "scale_free_weights", "FORMS"]

#: The estimation system counts as diverged when |w1 - x| exceeds this times (1 + |x|).
_DIVERGED = 1e3
#: The update's target: "augmented" (F6), the filtered (22); "error" (F4), the filtered (48).
FORMS = {"augmented": FORM_AUGMENTED, "error": FORM_ERROR}
_SECTION = "identifier.proposed-filtered"


@dataclass(frozen=True)
class FilteredConfig:
    """Gains of :class:`FilteredProposedIdentifier`.

    Parameters
    ----------
    mu1, mu2, mu3 : float or None
        Output-error weights of (49) (``mu1, mu2 >= 0``, ``mu3 > 0``); ``1/mu3`` is the
        adaptation gain: only ``mu1/mu3`` and ``mu2/mu3`` matter.  All three None (default):
        the scale-free rule from ``theta0`` and the PD gains with this variant's multipliers,
        ``mu3 = 1``, ``mu1 = 2 b0 kp``, ``mu2 = 2 (a0 + b0 kd)`` (:func:`scale_free_weights`), or the paper's
        ``(3.4, 1.3, 0.02)`` when the regressor has no linear input term.
    lam : float
        Forgetting factor per ``T``, ``0 < lam <= 1``.
    T : float
        Forgetting time unit of (11), seconds.
    P0 : float or sequence
        Initial covariance: scalar (``P0 I``), diagonal, or full matrix.
    r1, r2 : float
        The filter ``H(s) = r2 / (s^2 + r1 s + r2)``, both > 0: natural frequency
        ``sqrt(r2)`` rad/s, damping ``r1 / (2 sqrt(r2))``; ``sqrt(r2) h <= 0.5`` is
        required.  The class's default is 80 rad/s, damping 0.7; a configuration that gives neither
        gets five times the loop's natural frequency as ``theta0`` and the PD gains place it, damping 0.7
        (:func:`servoid.estimators.defaults.filtered_filter`, ``docs/derivative-free.md``).
    substeps : int
        RK4 steps per sample for the estimation system.
    warmup : float
        Seconds during which the filters run but the estimates are held (0: identify from
        the first sample).  A few time constants ``2 / r1`` remove the filters' start-up
        transient when the plant is not at rest at the start of the record.
    form : str
        ``"augmented"`` (default): the filtered target of (22) (F6), exact, no swapping
        approximation; ``"error"``: the filtered output error (F4),
        ``theta_hat' = P phi_f e_f / mu3``, which neglects the swapping term.
    """

    mu1: float | None = None
    mu2: float | None = None
    mu3: float | None = None
    lam: float = 0.9999
    T: float = 0.1
    P0: object = 1.0e4
    r1: float = 112.0
    r2: float = 6400.0
    substeps: int = 4
    warmup: float = 0.0
    form: str = "augmented"

    #: the gains that hold one value per parameter (checked against the plant: ``_validate.check_per_parameter``)
    PER_PARAMETER: ClassVar[dict] = {"P0": "covariance"}

    def __post_init__(self):
        given = [k for k in ("mu1", "mu2", "mu3") if getattr(self, k) is not None]
        if given and len(given) < 3:
            missing = sorted({"mu1", "mu2", "mu3"} - set(given))
            raise ConfigError(f"{_SECTION}.{missing[0]}", None,
                              "give all three weights mu1, mu2, mu3, or none for the scale-free rule")
        weights = ("mu1", "mu2", "mu3") if given else ()
        check_gains(self, _SECTION, nonnegative=("warmup",) + weights[:2], positive=weights[2:] + ("r1", "r2"),
                    forgetting=True)
        if not isinstance(self.form, str) or self.form not in FORMS:
            raise ConfigError(f"{_SECTION}.form", self.form, f"use one of {list(FORMS)}")
        if np.ndim(self.P0) == 0:
            number(_SECTION, "P0", self.P0)
            object.__setattr__(self, "P0", float(self.P0))

    @property
    def natural_frequency(self) -> float:
        """``sqrt(r2)``, rad/s."""
        return math.sqrt(self.r2)

    @property
    def damping(self) -> float:
        """``r1 / (2 sqrt(r2))``."""
        return self.r1 / (2.0 * math.sqrt(self.r2))


def foh_matrices(r1: float, r2: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact first-order-hold discretisation of ``H(s) = r2 / (s^2 + r1 s + r2)``.

    With ``z = (H[v], s H[v])``, ``z' = A z + B v``, ``A = [[0, 1], [-r2, -r1]]``,
    ``B = (0, r2)``, and ``v`` linear from ``v(k)`` to ``v(k+1)`` over ``[t_k, t_k + h]``::

        z(k+1) = Ad z(k) + B0 v(k) + B1 v(k+1)                                  (F5)
        Ad = e^{A h},   G0 = int_0^h e^{A s} ds B,   G1 = int_0^h e^{A (h - s)} B s ds,
        B0 = G0 - G1 / h,   B1 = G1 / h

    from the exponential of the augmented generator of ``(z, v, v')``.

    Returns
    -------
    Ad : (2, 2)
    Bd : (2, 2), columns ``B0`` and ``B1``.
    """
    import scipy.linalg
    G = np.zeros((4, 4))
    G[:2, :2] = [[0.0, 1.0], [-r2, -r1]]
    G[1, 2] = r2
    G[2, 3] = 1.0
    M = scipy.linalg.expm(G * h)
    Ad = M[:2, :2].copy()
    g0, g1 = M[:2, 2], M[:2, 3]
    Bd = np.column_stack([g0 - g1 / h, g1 / h])
    return Ad, Bd


def filter_settling_time(r1: float, r2: float) -> float:
    """1 % settling time (s) of ``r2 / (s^2 + r1 s + r2)``: ``ln(100)`` over its slowest pole's decay rate."""
    return math.log(100.0) / filter_decay_rate(r1, r2)


def filter_decay_rate(r1: float, r2: float) -> float:
    """The slowest decay rate (1/s) of ``r2 / (s^2 + r1 s + r2)``'s poles."""
    disc = r1 * r1 - 4.0 * r2
    return r1 / 2.0 if disc < 0 else (r1 - math.sqrt(disc)) / 2.0


def scale_free_weights(regressor: Regressor, theta0, controller: PDConfig) -> tuple[float, float, float]:
    """``(mu1, mu2, mu3) = (2 b0 kp, 2 (a0 + b0 kd), 1)`` from the linear input and velocity terms.

    :func:`servoid.estimators.defaults.output_error_weights` with the multipliers
    :data:`~servoid.estimators.defaults.FILTERED_WEIGHTS`: the loop's stiffness ``b0 kp`` and damping
    ``a0 + b0 kd`` as the initial estimates see them, twice over (the published method takes ``(9, 5)``;
    ``docs/derivative-free.md``).  The paper's ``(3.4, 1.3, 0.02)`` without a linear input term or when the
    rule gives no positive stiffness.
    """
    w = output_error_weights(regressor, theta0, controller.kp, controller.kd, FILTERED_WEIGHTS, damping_floor=0.0)
    return float(w["mu1"]), float(w["mu2"]), float(w["mu3"])


class FilteredProposedIdentifier(OnlineEstimator):
    """Derivative-free variant of the proposed identifier: (6), (29), (49) filtered, (48)/(51).

    Per sample ``t_k``, with the estimation system (6) under its PD copy (29):

        eps1  = x - w1                                              (9)
        e_f   = mu1 H[eps1] + mu2 s H[eps1] + mu3 s^2 H[eps1]       (F1) = H[(49)]
        phi_f = H[phi(w1, w2, u_e)]                                 (F3)
        y_f   = s^2 H[x] + (mu1 H[eps1] + mu2 s H[eps1]) / mu3     (F6)  (form "augmented")
        y_f   = theta_hat . phi_f + e_f / mu3                       (F4)  (form "error")
        X <- d X + c phi_f phi_f^T,  F <- d F + c phi_f y_f,  theta_hat = X^-1 F   (51)/(22)

    then (6) is advanced over the sample (RK4, ``u_e`` held, the new estimates).  Only the
    measured position, the reference and the estimation system are used: the
    ``velocity`` and ``acceleration`` arguments are ignored and may be NaN.

    Parameters
    ----------
    regressor : Regressor
        The plant's terms ``phi``.
    sample_time : float
        Sampling period ``h`` in seconds.
    config : FilteredConfig
    theta0 : sequence of float
        Initial estimates.
    controller : PDConfig
        The plant's controller; the estimation system gets its own copy (29).
    initial_state : (float, float) or None
        ``(w1(0), w2(0))``; None starts at the first measured position at rest.
    delay_samples : int
        Accepted for the common constructor interface (the delay of a derivative source);
        the variant uses no derivative source, so it does not apply and is ignored.

    Raises
    ------
    ConfigError
        For a config of the wrong type, a wrong number of initial estimates, a bad ``P0``
        or a filter too fast for the sample time (``sqrt(r2) h > 0.5``).
    """

    method = "proposed-filtered"
    label = "Proposed, derivative-free (variant)"
    #: uses neither the plant's velocity nor its acceleration
    needs_derivatives = False
    config_class = FilteredConfig
    #: fixed by the gains, compared with a checkpoint's before a resume (:func:`servoid.checkpoint.load_checkpoint`):
    #: the filter's discretisation and the step's settings (weights, forgetting, filter, warm-up)
    checkpoint_settings = ("Ad", "Bd", "_settings")
    diagnostic_fields = ("eps1", "u_e", "e_f", "swap")

    def __init__(self, regressor: Regressor, sample_time: float, config: FilteredConfig, theta0, *,
                 controller: PDConfig, initial_state=None, delay_samples: int = 0):
        if not isinstance(config, FilteredConfig):
            raise ConfigError(_SECTION, config, "give a FilteredConfig")
        if isinstance(delay_samples, bool) or not isinstance(delay_samples, (int, np.integer)) or delay_samples < 0:
            raise ConfigError("identifier.differentiator", delay_samples, "the derivative delay must be a whole number "
                                                                          "of samples >= 0")
        self.regressor = regressor
        self.codes, self.params = regressor.codes, regressor.params
        self.config = config
        self.h = float(sample_time)
        if len(theta0) != regressor.size:
            raise ConfigError("identifier.theta0", list(theta0), f"give {regressor.size} initial estimates")
        if math.sqrt(config.r2) * self.h > 0.5:
            raise ConfigError(f"{_SECTION}.r2", config.r2,
                              f"the filter's natural frequency sqrt(r2) must be well below the sampling rate: "
                              f"sqrt(r2) * h <= 0.5 (h = {self.h:g} s)")
        self.controller = controller
        self._ccfg = controller.kernel_array()
        self.initial_state = initial_state
        p = regressor.size
        self.info = InformationForm(covariance0(config.P0, p, key=f"{_SECTION}.P0"), config.lam, config.T, self.h,
                                    method=self.method)
        self.Ad, self.Bd = foh_matrices(config.r1, config.r2, self.h)
        #: first sample index at which the estimates are updated
        self.warmup_samples = int(math.ceil(config.warmup / self.h - 1e-9))
        if config.mu1 is None:
            self.weights = scale_free_weights(regressor, theta0, controller)
        else:
            self.weights = (config.mu1, config.mu2, config.mu3)
        mu1, mu2, mu3 = self.weights
        self._settings = filtered_settings(mu1, mu2, mu3, self.info.d, self.info.c, self.h, config.substeps, _DIVERGED,
                                           config.r1, config.r2, self.warmup_samples, FORMS[config.form])
        # a skipped sample (the fault guard's skip_next): the same step with its warm-up never over, so the filters
        # and the estimation system run on and the information is not updated
        self._settings_skip = self._settings.copy()
        self._settings_skip[FC_WARMUP] = math.inf
        #: set by the fault guard: the next sample is not learned from (a held or frozen position; this variant reads
        #: no derivative source, whose NaN tells the others)
        self.skip_next = False
        self._work = np.empty(p)
        self._prev = np.empty(p)
        self._ph = np.empty((2, p))
        self.fz = np.zeros((p + 2, 2))
        self.fin = np.zeros(2)
        super().__init__(theta0)

    @property
    def memory(self) -> int:
        """Samples over which one bad position spoils the filtered signals: the filter's 1 % settling time
        (:func:`filter_settling_time`), what the fault guard skips after a held or
        frozen position."""
        return int(math.ceil(filter_settling_time(self.config.r1, self.config.r2) / self.h))

    def derived_gains(self) -> dict:
        """The weights ``mu1, mu2, mu3`` (derived from the loop where the configuration gives none)."""
        return dict(zip(("mu1", "mu2", "mu3"), map(float, self.weights)))

    def _reset(self) -> None:
        self.info.reset(self.theta0)
        self.skip_next = False
        self.controller_memory = np.full(2, np.nan)
        self.state = new_filtered_state()
        self.fz[:] = 0.0
        self.fin[:] = 0.0
        if self.initial_state is not None:
            self.state[FS_W1], self.state[FS_W2] = map(float, self.initial_state)

    # the estimation system's state and the filtered signals, for inspection and diagnostics
    w1 = property(lambda self: float(self.state[FS_W1]))
    w2 = property(lambda self: float(self.state[FS_W2]))
    u_e = property(lambda self: float(self.state[FS_U_E]))
    eps1 = property(lambda self: float(self.state[FS_EPS1]))
    #: the filtered output error (F1)
    e_f = property(lambda self: float(self.state[FS_E_F]))
    #: the swapping term (F7), ``H[theta_hat . phi2] - theta_hat . phi_f`` (as sampled)
    swap = property(lambda self: float(self.state[FS_SWAP]))

    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        info = self.info
        self._prev[:] = self.theta
        skip, self.skip_next = self.skip_next, False
        status, e = filtered_step(self.state, self.controller_memory, self.fz, self.fin, info.X, info.F, self.theta,
                                  self.phi, self._ph, info.S, info.ldl, self._work, self.codes, self.params,
                                  self._settings_skip if skip else self._settings, self._ccfg, self.Ad, self.Bd,
                                  position, reference, reference_velocity)
        return self._after_step(status, e, position)

    def _run_kernel(self, start, cols, outs):
        if type(self)._step is not FilteredProposedIdentifier._step:
            return None
        info = self.info
        x, _, _, _, r, rv = cols
        return filtered_run(self.state, self.controller_memory, self.fz, self.fin, info.X, info.F, self.theta,
                            self._prev, self.phi, self._ph, info.S, info.ldl, self._work, self.codes, self.params,
                            self._settings, self._ccfg, self.Ad, self.Bd, x, r, rv, start, *outs)

    def _after_step(self, status, e, position) -> bool:
        info = self.info
        if status == INFO_FAILED:
            info.refuse(self.phi, self.state[FS_E_F])
        if self.state[FS_DIVERGED] != 0.0 and not self.diverged:
            self.diverged = (f"the estimation system diverged (w1 = {self.state[FS_W1]:.3g} while the plant is at "
                             f"{position:.3g}); the estimates were held from then on")
        self.error = e
        if status in (UPDATED, DIVERGED) and not math.isnan(e):
            # the target of the step: (F4) theta_hat . phi_f + e_f / mu3, plus the swapping term for (F6)
            self.target = float(filtered_target(self._prev, self.phi, e, self._settings[FC_MU3],
                                                self.state[FS_SWAP], self.config.form == "augmented"))
        return status in (UPDATED, DIVERGED) and not math.isnan(e)
