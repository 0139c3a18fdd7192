"""Data stages of the plant-regressor (equation-error) methods: ``y = theta . phi1``.

RLS and the gradient methods fit ``x'' = theta . phi(x, x', u)`` directly on the
plant's signals.  A stage turns one sample into a target ``y`` and a regressor
``phi1``:

* :class:`DirectStage`: ``y = x''`` and ``phi1 = phi(x, x', u)`` from the derivative
  source (algebraic differentiator or exact values).
* :class:`FilterStage`: the state-variable filter ``H(s) = r2 / (s^2 + r1 s + r2)``
  applied to both sides of the model, so that no differentiator is needed:
  ``y = s^2 H[x]``, and each term filtered, ``H[phi_i]``.  Linear terms in position or
  velocity are exact filter outputs (``H[x]``, ``s H[x]``); other terms are filtered
  from their sampled values, terms nonlinear in the velocity (friction) being evaluated at
  the derivative source's velocity.  Each channel is discretised exactly for its signal:
  first-order hold (linear between samples) for the position and its functions, zero-order
  hold for the input, which the plant sees held.  (Treating the sampled position as held
  delays it by half a sample against the input and biased the estimates by 0.2-8 % on
  the plant zoo; ``docs/zoo.md``.)

This reading of the paper's RLS settings ``delta = 0.5, r1 = 20, r2 = 400`` (a
second-order filter with natural frequency 20 rad/s and damping 0.5) is an
*interpretation*: ref. [25], where they are defined, is not available.
"""

from __future__ import annotations

import math
from dataclasses import InitVar, dataclass

import numpy as np

from ..errors import ConfigError
from ..models.terms import CONSTANT, Regressor
from .filtered import filter_decay_rate, foh_matrices
from .kernels import filter_stage_step
from .record_kernels import SS_D, SS_KIND, SS_NEEDS_VELOCITY, SS_SIZE, SS_WARMUP
from ..models.kernels import evaluate_regressor

#: The state-variable filter's start-up transient is waited out to ``exp(-WARMUP_DECAY) = 1e-6`` of its size
#: (time constants of the slowest pole) by the least-squares methods, which keep every sample for the whole record.
WARMUP_DECAY = math.log(1e6)
__all__ = ["WARMUP_DECAY", "filter_warmup", "short_warmup", "FilterConfig", "DirectStage", "FilterStage", "make_stage"]


@dataclass(frozen=True)
class FilterConfig:
    """State-variable filter ``r2 / (s^2 + r1 s + r2)`` (paper's RLS notation, an interpretation)."""

    r1: float = 20.0
    r2: float = 400.0
    #: the gains table the coefficients come from, for messages (``identifier.rls``, ...); not stored
    section: InitVar[str] = "identifier.<method>"

    def __post_init__(self, section):
        for k in ("r1", "r2"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{section}.{k}", v, "give a positive filter coefficient (a stable filter)")
            object.__setattr__(self, k, float(v))

    @property
    def damping(self) -> float:
        """``delta = r1 / (2 sqrt(r2))`` (0.5 for the paper's values)."""
        return self.r1 / (2.0 * math.sqrt(self.r2))


class DirectStage:
    """``y = x''``, ``phi1 = phi(x, x', u)`` from the derivative source.

    With a derivative source delayed by ``delay_samples``, the position and the input pass
    through a delay line so that ``phi1`` is evaluated at the instant the derivatives refer to.
    """

    def __init__(self, regressor: Regressor, sample_time: float, delay_samples: int = 0):
        self.codes, self.params = regressor.codes, regressor.params
        self.D = int(delay_samples)
        self.delay = self.D * float(sample_time)
        self.line = np.zeros((self.D + 1, 2))
        self.reset()

    def reset(self) -> None:
        self.line[:] = 0.0
        self.k = 0

    def kernel_args(self) -> tuple:
        """The stage's arrays for :func:`~servoid.estimators.record_kernels.stage_sample` (its counters a copy:
        :meth:`set_counters` writes them back); the filter's arrays are empty placeholders."""
        sset = np.zeros(SS_SIZE)
        sset[SS_KIND], sset[SS_D] = 0.0, float(self.D)
        p = self.codes.shape[0]
        return (np.array([self.k, 0], dtype=np.int64), sset, self.line, np.zeros((1, 2)), np.zeros(1),
                np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2), self.codes, self.params, np.zeros(p, dtype=np.int64),
                np.zeros(p), np.zeros(p), 0.0, 0.0)

    def set_counters(self, counters) -> None:
        self.k = int(counters[0])

    def __call__(self, position, velocity, acceleration, input, phi) -> float:
        slot = self.k % (self.D + 1)
        self.line[slot, 0], self.line[slot, 1] = position, input
        self.k += 1
        if self.k <= self.D or math.isnan(velocity) or math.isnan(acceleration):
            return math.nan
        old = (self.k - 1 - self.D) % (self.D + 1)
        evaluate_regressor(self.codes, self.params, self.line[old, 0], velocity, self.line[old, 1], phi)
        return acceleration


class FilterStage:
    """Both sides of the model through ``H(s) = r2 / (s^2 + r1 s + r2)``.

    Filter states per channel ``(z, z')``; ``z'' = r2 (in - z) - r1 z'``, discretised exactly for
    each signal's hold (:func:`~servoid.estimators.kernels.filter_stage_step`): first-order hold
    for the position and the terms of position or velocity, zero-order hold for the input and
    the constant.  The target is ``s^2 H[x] = r2 (x - z_x) - r1 z_x'`` at the sample.  Terms
    nonlinear in the velocity (friction) are evaluated at the derivative source's velocity,
    and the stage waits (NaN) until that velocity is available.  With a derivative source
    delayed by ``delay_samples`` (a centred differentiator) and friction terms, the position and
    the input pass through a delay line, so that the whole stage runs at the instant the
    velocity refers to (without friction terms the source is not read and nothing is delayed).
    """

    def __init__(self, regressor: Regressor, sample_time: float, config: FilterConfig, *, warmup: float | None = None,
                 delay_samples: int = 0):
        import scipy.linalg
        self.regressor = regressor
        self.codes, self.params = regressor.codes, regressor.params
        self.config = config
        A = np.array([[0.0, 1.0], [-config.r2, -config.r1]])
        B = np.array([[0.0], [config.r2]])
        M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * sample_time)
        self.Ad, self.Bz = M[:2, :2].copy(), M[:2, 2].copy()
        Ad, self.Bf = foh_matrices(config.r1, config.r2, sample_time)
        p = regressor.size
        # mode[i]: 0 = H[position] (linear position term), 1 = s H[position] (linear velocity term),
        #          2 = filtered term, first-order hold (position or velocity functions),
        #          3 = filtered term, zero-order hold (input terms, the constant)
        mode = np.full(p, 2, dtype=np.int64)
        for i, t in enumerate(regressor.terms):
            if t.func == 0 and t.power == 1 and t.signal == 0:
                mode[i] = 0
            elif t.func == 0 and t.power == 1 and t.signal == 1:
                mode[i] = 1
            elif t.signal in (2, CONSTANT):
                mode[i] = 3
        self.mode = mode
        #: True when a term needs the derivative source's velocity
        self.needs_velocity = bool(any(t.signal == 1 and mode[i] == 2 for i, t in enumerate(regressor.terms)))
        self.coef = np.array([t.coef for t in regressor.terms])
        #: the delay line of (position, input), D samples: the stage runs D behind with friction terms
        self.D = int(delay_samples) if self.needs_velocity else 0
        self.line = np.zeros((self.D + 1, 2))
        self.seen = 0
        self.state = np.zeros((p + 1, 2))
        self.last = np.zeros(p + 1)
        self.raw = np.empty(p)
        # filter transients: the stage outputs NaN until the filters' start from rest has decayed to 1e-6 of its
        # size (WARMUP_DECAY time constants of the slowest pole; five left 0.7 %, which least squares keeps:
        # up to 2 % off on the zoo, docs/zoo.md)
        settle = filter_warmup(config.r1, config.r2) if warmup is None else warmup
        self.warmup = int(math.ceil(settle / sample_time))
        self.reset()

    @property
    def delay(self) -> float:
        """Group delay of ``H`` at low frequency, ``r1 / r2`` seconds."""
        return self.config.r1 / self.config.r2

    def reset(self) -> None:
        self.state[:] = 0.0
        self.last[:] = 0.0
        self.k = 0
        if hasattr(self, "line"):
            self.line[:] = 0.0
            self.seen = 0

    def kernel_args(self) -> tuple:
        """The stage's arrays for :func:`~servoid.estimators.record_kernels.stage_sample` (its counters a copy:
        :meth:`set_counters` writes them back)."""
        sset = np.zeros(SS_SIZE)
        sset[SS_KIND], sset[SS_D] = 1.0, float(self.D)
        sset[SS_NEEDS_VELOCITY], sset[SS_WARMUP] = float(self.needs_velocity), float(self.warmup)
        return (np.array([self.k, self.seen], dtype=np.int64), sset, self.line, self.state, self.last, self.Ad,
                self.Bf, self.Bz, self.codes, self.params, self.mode, self.coef, self.raw, self.config.r1,
                self.config.r2)

    def set_counters(self, counters) -> None:
        self.k, self.seen = int(counters[0]), int(counters[1])

    def __call__(self, position, velocity, acceleration, input, phi) -> float:
        if self.D:
            # the newest (x, u) in; the stage runs on the pair D samples back, where the velocity refers to
            slot = self.seen % (self.D + 1)
            self.line[slot, 0], self.line[slot, 1] = position, input
            self.seen += 1
            if self.seen <= self.D:
                return math.nan
            old = (self.seen - 1 - self.D) % (self.D + 1)
            position, input = self.line[old, 0], self.line[old, 1]
        if self.needs_velocity and math.isnan(velocity):
            # the friction terms wait for the derivative source; the filters start with them
            self.k = 0
            return math.nan
        v = velocity if self.needs_velocity else 0.0
        y = filter_stage_step(self.state, self.last, self.Ad, self.Bf, self.Bz, self.codes, self.params, self.mode,
                              self.coef, position, v, input, self.raw, phi, self.config.r1, self.config.r2,
                              1 if self.k > 0 else 0)
        self.k += 1
        return y if self.k > self.warmup else math.nan


def make_stage(regressor: Regressor, sample_time: float, filter: str, r1: float, r2: float, delay_samples: int = 0,
               *, warmup: float | None = None):
    """The data stage named by ``filter``: ``"svf"`` (state-variable filter, waiting ``warmup`` seconds; None:
    :func:`filter_warmup`) or ``"none"``."""
    if filter == "svf":
        return FilterStage(regressor, sample_time, FilterConfig(r1, r2), warmup=warmup, delay_samples=delay_samples)
    if filter == "none":
        return DirectStage(regressor, sample_time, delay_samples)
    raise ConfigError("identifier.<method>.filter", filter, "use 'svf' (state-variable filter) or 'none' (differentiator signals)")


def filter_warmup(r1: float, r2: float, decay: float = WARMUP_DECAY) -> float:
    """Seconds for the filter's start from rest to decay to ``exp(-decay)`` of its size (``decay`` time constants of
    its slowest pole): 1.38 s for ``r1 = 20, r2 = 400`` with :data:`WARMUP_DECAY`."""
    return decay / filter_decay_rate(r1, r2)


def short_warmup(r1: float) -> float:
    """The stage's warm-up before it was lengthened: five time constants of the poles' real part ``r1 / 2``,
    ``10 / r1`` s (0.5 s for ``r1 = 20``).  Kept by the gradients, whose own dynamics forget the filters' start
    (waiting longer only delayed them: the servo benchmark's gradient 1.95 -> 3.39 % at 20 s), and by the change
    detector's scale probe, whose thresholds and re-seed were set with it."""
    return 10.0 / r1
