"""The proposed identifier with a centred, shadow-corrected derivative source (``proposed-corrected``).

A **variant** of :class:`servoid.estimators.proposed.ProposedIdentifier`: the update (48)-(51), the
estimation system (6) and the gains are the published ones; what changes is where the plant's
velocity ``xi2`` and acceleration ``xi2'`` come from, and when the estimation system starts.

1. **Centred differentiator, everything run ``D`` samples behind.**  A Jacobi differentiator
   (``alpha = beta = 2``, ``N = 4``, window ``window``) centred on ``t - D h`` (``D h = window / 2``)
   estimates the plant's derivatives; the whole identifier (estimation system, comparison, update)
   processes sample ``k - D`` at time ``k`` (a latency of ``window / 2``, no feedback delay inside
   the adaptive loop; the kernel's delay line, which compares at ``t - D h`` while the estimation system
   runs at ``t``, destabilises the loop and is not used).

2. **Shadow correction of the truncation error.**  A *shadow* copy of the estimation system (the
   model with slowly filtered estimates ``theta_s' = (theta_hat - theta_s) / shadow_tau``, its own PD
   copy, the same reference) runs ``D`` samples ahead of the estimation system, i.e. in real time.
   The differentiator's error on the shadow's exactly known velocity and acceleration,
   ``c = D[w_s] - (w_s2, w_s2')``, is what it gets wrong on the plant too, and is subtracted from the plant's
   estimates.  The differentiator is linear, so ``D[x] - c = D[x - w_s] + (w_s2, w_s2') = (x', x'') +
   (trunc(x) - trunc(w_s))``, computed as written, by one differentiator on the plant-shadow difference: the truncation
   error (the acceleration jumps at friction reversals smeared over the window, the amplitude error at
   the loop frequencies) cancels to the extent that the shadow's motion matches the plant's, and
   exactly at ``theta_s = theta_hat = theta``.  The shadow's estimates move slowly, so the correction
   does not feed ``theta_hat``'s fast changes back into its own target (applying the differentiator to
   ``x - w1`` of the estimation system itself does, and diverges).

   **The shadow is measured like the plant.**  With the sensor's quantization step ``s`` (``quantum``,
   by default the configuration's ``[sensor]`` step), the differentiator reads the shadow's position
   rounded to the measured grid ``{k s + b}``, with a weight ``g``:
   ``q_s = w_s1 + g (s rint((w_s1 + delta - b) / s) + b - w_s1)``, so ``c`` carries the quantization
   error too: where the shadow moves within a fraction of a step of the plant, the encoder's staircase
   cancels from the plant's derivatives as the truncation error does (the velocity's quantization
   noise, amplified by ``mu2 / mu3``, is what limited this source).  ``b`` is the circular mean of the
   measured positions modulo ``s`` (0 for positions on whole multiples of ``s``; a joint zero
   subtracted in software shifts it).  ``g`` follows, with the time constant ``offset_tau``, whether
   the shadow is within two steps of the plant (a shadow far from the plant would only add its own
   staircase: on a sharp-friction plant that slowed the start-up from 4.9 to 47 % off at 3 s and
   0.6 to 21 % at 6 s), and
   ``delta`` the mean of ``y - w_s1`` over those samples (a sensor that truncates, a steady
   plant-shadow offset).  Measured on the zoo in ``docs/zoo.md``.

3. **Late start.**  The estimation system starts at the first sample where the corrected derivatives
   exist, at the plant's measured position and *estimated velocity* (not at rest): starting it at
   rest at ``t = 0`` and updating only once the differentiator is valid leaves a start-up error that
   the least squares never forgets (measured with exact derivatives on the zoo: 60 % -> 90 % of the
   attainable plants).

Nothing else is changed: the target is ``y = w2' + e / mu3`` on ``phi2``, information form.

Two classes compute the same thing.  :class:`CorrectedProposedIdentifier` (the registered method)
runs one compiled kernel per sample, :func:`servoid.estimators.corrected_kernels.corrected_step`,
with all its state in arrays (the differentiator's ring buffer, the sample buffers, the
shadow, the estimation system, the information form), so it is checkpointed like every other
estimator.  :class:`CorrectedProposedReference` is its readable per-sample twin in Python (the
tests compare the two).  Both honour :attr:`skip_next`: the streaming path's fault guard sets
it for a sample whose differentiator window holds a bridged or held position, and the sample
compared at that call (``D`` behind) is not used for an update; :attr:`memory` is that window,
``2 D + 1`` samples.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..control.kernels import pd_output
from ..derivatives.fir_kernels import fir_contiguous_step
from ..derivatives.jacobi import exactness_degree, jacobi_weights
from ..errors import ConfigError, ServoidError
from ..validators import readonly
from .corrected_kernels import (
    CS_SAMPLES,
    NOT_STARTED,
    SHADOW_NOT_FINITE,
    corrected_run,
    corrected_settings,
    corrected_step,
    new_corrected_state,
)
from .kernels import DIVERGED, INFO_FAILED, PC_MU3, PC_SUBSTEPS, ST_DIVERGED, ST_W1, ST_W2, UPDATED, DL_W2DOT
from ..models.kernels import evaluate_regressor, rk4_hold
from .proposed import ProposedConfig, ProposedIdentifier

__all__ = ["CorrectedConfig", "CorrectedProposedIdentifier", "CorrectedProposedReference"]


@dataclass(frozen=True)
class CorrectedConfig(ProposedConfig):
    """Gains of ``proposed-corrected``: the proposed method's, plus the derivative source's.

    window : float
        Jacobi window in seconds (rounded to an even number of samples); the latency is half of it.
    N : int
        Jacobi truncation order (degree of exactness ``2 + N`` for the acceleration).
    shadow_tau : float
        Time constant (s) of the shadow's estimates following ``theta_hat``.
    quantum : float
        Quantization step (position units) of the plant's sensor, applied to the shadow's position
        before it is differentiated; 0 (the class default) = none.  ``servoid identify`` derives it
        from the configuration's ``[sensor]`` section (its ``resolution`` or ``encoder_ppr``).
    offset_tau : float
        Time constant (s) of the rounding's weight ``g`` (whether the shadow is within two steps of the
        plant) and of the plant-shadow offset ``delta``.
    """

    window: float = 0.4
    N: int = 4
    shadow_tau: float = 1.0
    quantum: float = 0.0
    offset_tau: float = 5.0

    def __post_init__(self):
        super().__post_init__()
        for k in ("window", "shadow_tau", "offset_tau"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"identifier.proposed-corrected.{k}", v, "give a positive number of seconds")
        if isinstance(self.N, bool) or not isinstance(self.N, int) or self.N < 0:
            raise ConfigError("identifier.proposed-corrected.N", self.N, "give a whole number >= 0")
        q = self.quantum
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not (math.isfinite(q) and q >= 0):
            raise ConfigError("identifier.proposed-corrected.quantum", q,
                              "give the sensor's quantization step (>= 0 position units; 0 = none)")


def _half_window(config: CorrectedConfig, h: float) -> int:
    """``D``: half the Jacobi window in whole samples (at least 2), the window ``2 D`` samples at least the
    interpolation stencil's degree (a ConfigError naming the window's keys where it is not: a 0.4 s window at a 2 s
    sample time, or a 4 ms one at 1 kHz, failed inside the weights with "window_samples = 4: the window must span at
    least degree = 7 sample intervals", naming no key)."""
    half = max(int(round(config.window / (2.0 * h))), 2)
    q = exactness_degree(2, config.N, 0.0, 2.0, 2.0)
    if 2 * half < q:
        need = 2 * math.ceil(q / 2)
        raise ConfigError("identifier.proposed-corrected.window", config.window,
                          f"the centred Jacobi window is {2 * half} samples at the record's sample time {h:.6g} s, "
                          f"fewer than the {q} its interpolation (N = {config.N}) needs: give a window of at least "
                          f"{need * h:.6g} s ({need} samples; for proposed on its default source, [identifier."
                          f"differentiator] window), or a smaller [identifier.proposed-corrected] N; if the record's "
                          "sample time is not the machine's, check [log] time_scale")
    return half


def _reseed_shadow(self, position: float = 0.0, velocity: float = 0.0) -> None:
    """After a change's re-seed: the shadow's estimates jump with ``theta_hat`` (following it at ``shadow_tau``
    they would correct the derivatives with the old plant's truncation error for seconds).  The estimation
    system, ``D`` samples behind, converges to the plant while the re-seeded estimates are held."""
    self.ths[:] = self.theta


class CorrectedProposedReference(ProposedIdentifier):
    """The proposed identifier on centred, shadow-corrected derivatives, per sample in Python.

    The readable twin of :class:`CorrectedProposedIdentifier` (see the module docstring); the
    tests check that the two agree.
    """

    method = "proposed-corrected"
    label = "Proposed (centred, shadow-corrected derivatives)"
    #: the estimator differentiates the measured position itself
    needs_derivatives = False

    _after_rollback = _on_reseed = _reseed_shadow

    def __init__(self, regressor, sample_time, config: CorrectedConfig, theta0, *, controller, initial_state=None,
                 delay_samples: int = 0):
        super().__init__(regressor, sample_time, config, theta0, controller=controller, initial_state=None,
                         delay_samples=0)
        h = self.h
        half = _half_window(config, h)
        self.window = 2 * half * h
        self.D = half
        self.lag = half
        self._alpha = min(h / config.shadow_tau, 1.0)
        self._offset_gain = min(h / config.offset_tau, 1.0)
        self.user_initial_state = initial_state
        self.reset()

    def _reset(self) -> None:
        super()._reset()
        if not hasattr(self, "D"):
            return
        n = self.D + 1
        # the centred Jacobi differentiator of y - q_s (the plant's and the shadow's at once): its taps in sample
        # units, oldest sample first, on a doubled ring (fir_contiguous_step)
        self._rev_v, self._rev_a = (w[::-1].copy() for w in centred_jacobi_weights(2 * self.D, self.config.N))
        self.ring, self.ring_count = np.zeros(2 * self._rev_v.shape[0]), np.zeros(2, dtype=np.int64)
        self.buf = np.full((n, 4), np.nan)                   # (x, u, r, r') of the last D + 1 samples
        self.sbuf = np.full((n, 3), np.nan)                  # the shadow's (w2, w2', w1) of the last D + 1 samples
        self.ths = np.array(self.theta0, dtype=float)
        self.sstate = np.array([np.nan, 0.0])
        self.offset = 0.0                                    # delta: the measured positions against the shadow's
        self.grid = np.zeros(2)                              # sums of cos, sin(2 pi y / s): the grid's phase b
        self.weight = 0.0                                    # g: how much of the rounding the shadow gets
        self.smem = np.full(2, np.nan)
        self._sphi = np.empty(self.p)
        self._swork = np.empty(self.p)
        self.kk = 0
        self.started = False
        self.skip_next = False

    @property
    def memory(self) -> int:
        """Samples whose derivative windows contain a given sample (``2 D + 1``): what one bad sample spoils."""
        return 2 * self.D + 1

    @property
    def settling_time(self) -> float:
        """Seconds one update's regression reaches back: its derivative windows, ``(2 D + 1) h``."""
        return self.memory * self.h

    def _shadow(self, position, reference, reference_velocity):
        """Advance the shadow one sample (real time); return the corrected derivatives ``D[y - q_s] + (w_s2,
        w_s2')`` at ``t - D h`` (NaN until they exist)."""
        if math.isnan(self.sstate[0]):
            self.sstate[0] = position if self.user_initial_state is None else float(self.user_initial_state[0])
            self.sstate[1] = 0.0 if self.user_initial_state is None else float(self.user_initial_state[1])
        w1, w2 = self.sstate
        if not math.isfinite(w1):
            raise ServoidError(f"{self.method}: the shadow estimation system's position is not finite at sample "
                               f"{self.kk} (its estimates diverged); use a smaller shadow_tau or start closer (theta0)")
        us = pd_output(self._ccfg, self.smem, w1, w2, reference, reference_velocity, 0.0, self.h)
        evaluate_regressor(self.codes, self.params, w1, w2, us, self._sphi)
        slot = self.kk % (self.D + 1)
        self.sbuf[slot, 0] = w2
        self.sbuf[slot, 2] = w1
        # w_s2' = theta_s . phi_s, summed in index order like the kernel (not by sum(), which from Python 3.12 adds
        # floats with compensation and so differs from the kernel in the last bits)
        sdot = 0.0
        for t, f in zip(self.ths, self._sphi):
            sdot += float(t) * float(f)
        self.sbuf[slot, 1] = sdot
        # the shadow measured like the plant: rounded to the sensor's grid, whose offset delta follows y - w_s1
        q = float(self.config.quantum)
        wq = w1
        if q > 0.0:
            turn = 2.0 * math.pi * position / q
            self.grid[0] += math.cos(turn)
            self.grid[1] += math.sin(turn)
            b = q * math.atan2(self.grid[1], self.grid[0]) / (2.0 * math.pi)
            wq = w1 + self.weight * (q * float(np.rint((w1 + self.offset - b) / q)) + b - w1)
            near = abs(position - w1) < 2.0 * q
            self.weight += self._offset_gain * ((1.0 if near else 0.0) - self.weight)
            if near:
                self.offset += self._offset_gain * ((position - w1) - self.offset)
        # the differentiator is linear: D[y] - D[q_s] = D[y - q_s]
        vd, ad = fir_contiguous_step(self.ring, self.ring_count, position - wq, self._rev_v, self._rev_a)
        inv_dt = 1.0 / self.h
        vd, ad = vd * inv_dt, ad * (inv_dt * inv_dt)
        w1n, w2n = rk4_hold(self.ths, self.codes, self.params, w1, w2, us, self.h, int(self._settings[PC_SUBSTEPS]), self._swork)
        # a shadow that left the finite numbers stays out (inf; NaN marks a shadow not yet started)
        self.sstate[0] = w1n if (math.isfinite(w1n) and math.isfinite(w2n)) else math.inf
        self.sstate[1] = w2n
        if self.kk < self.D or math.isnan(vd) or not (math.isfinite(w1n) and math.isfinite(w2n)):
            return math.nan, math.nan
        old = (self.kk - self.D) % (self.D + 1)
        return vd + self.sbuf[old, 0], ad + self.sbuf[old, 1]

    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        skip, self.skip_next = self.skip_next, False
        k = self.kk
        slot = k % (self.D + 1)
        self.buf[slot] = (position, input, reference, reference_velocity)
        # the corrected derivatives D[x] - c = D[x - q_s] + (w_s2, w_s2') at t - D h
        v, a = self._shadow(position, reference, reference_velocity)
        self.kk = k + 1
        if k < self.D:
            return False
        xd, ud, rd, rvd = self.buf[(k - self.D) % (self.D + 1)]
        if skip:
            v = a = math.nan
        if not self.started:
            if math.isnan(v) or math.isnan(a):
                return False
            # late start: the estimation system starts at the plant's position and estimated velocity; a user's
            # initial state (for the record's first sample) is carried to this sample by the shadow, which
            # started from it and has run with theta0 in its own PD loop
            old = (k - self.D) % (self.D + 1)
            if self.user_initial_state is None:
                self.state[ST_W1], self.state[ST_W2] = xd, v
            else:
                self.state[ST_W1], self.state[ST_W2] = float(self.sbuf[old, 2]), float(self.sbuf[old, 0])
            self.started = True
        ok = super()._step(xd, v, a, ud, rd, rvd)
        if ok:
            self.ths += self._alpha * (self.theta - self.ths)
        return ok


@functools.lru_cache(maxsize=16)
def centred_jacobi_weights(window_samples: int, N: int) -> tuple:
    """Taps ``(c1, c2)`` in sample units of the centred Jacobi differentiator (``alpha = beta = 2``, delay ``T / 2``).

    The same computation as :class:`~servoid.derivatives.JacobiDifferentiator` with
    ``delay = window / 2`` (``vartheta = 0``; interpolation degree = the acceleration's exactness
    degree), kept once per ``(M, N)``: it costs about a second for a 400-sample window.
    The arrays are read-only.
    """
    theta = 0.0
    q = exactness_degree(2, N, theta, 2.0, 2.0)
    kw = dict(window_samples=int(window_samples), alpha=2.0, beta=2.0, N=int(N), theta=theta, degree=q)
    return readonly(jacobi_weights(order=1, **kw)), readonly(jacobi_weights(order=2, **kw))


class CorrectedProposedIdentifier(ProposedIdentifier):
    """The proposed identifier on centred, shadow-corrected derivatives (see the module docstring).

    One compiled kernel per sample (:func:`~servoid.estimators.corrected_kernels.corrected_step`);
    :class:`CorrectedProposedReference` is its readable twin.  The ``velocity`` and ``acceleration``
    arguments of :meth:`update` are ignored (it differentiates the measured position itself) and
    may be NaN.

    Attributes
    ----------
    D : int
        Latency in samples: the sample compared at call ``k`` is ``k - D``.
    window : float
        The Jacobi window, ``2 D h``.
    skip_next : bool
        Set by a fault guard: the next call does not update (its compared sample's derivatives
        saw a bridged or held position); cleared by that call.
    """

    method = "proposed-corrected"
    label = "Proposed (centred, shadow-corrected derivatives)"
    #: the estimator differentiates the measured position itself
    needs_derivatives = False

    def __init__(self, regressor, sample_time, config: CorrectedConfig, theta0, *, controller, initial_state=None,
                 delay_samples: int = 0):
        super().__init__(regressor, sample_time, config, theta0, controller=controller, initial_state=None,
                         delay_samples=0)
        h = self.h
        half = _half_window(config, h)
        self.window = 2 * half * h
        self.D = half
        self.lag = half
        self.user_initial_state = initial_state
        # the centred Jacobi differentiator's taps in sample units, oldest sample first (fir_contiguous_step): the
        # velocity's in row 0, the acceleration's in row 1
        self._rev = np.array([w[::-1] for w in centred_jacobi_weights(2 * half, config.N)])
        self._csettings = corrected_settings(half, min(h / config.shadow_tau, 1.0), h, initial_state, config.quantum,
                                             min(h / config.offset_tau, 1.0))
        self.reset()

    @property
    def memory(self) -> int:
        """Samples whose derivative windows contain a given sample (``2 D + 1``): what one bad sample spoils."""
        return 2 * self.D + 1

    @property
    def settling_time(self) -> float:
        """Seconds one update's regression reaches back: its derivative windows, ``(2 D + 1) h``."""
        return self.memory * self.h

    def _reset(self) -> None:
        super()._reset()
        if not hasattr(self, "D"):
            return
        n, taps = self.D + 1, self._rev.shape[1]
        self.cstate = new_corrected_state()
        self.buf = np.full((n, 4), np.nan)              # (x, u, r, r') of the last D + 1 samples
        self.sbuf = np.full((n, 3), np.nan)             # the shadow's (w2, w2', w1) of the last D + 1 samples
        self.ths = np.array(self.theta0, dtype=float)   # the shadow's estimates theta_s
        self.smem = np.full(2, np.nan)                  # the shadow's PD memory
        self._sphi = np.empty(self.p)
        self._swork = np.empty(self.p)
        # the differentiator of y - q_s: its ring buffer and counters
        self.diff_fir, self.diff_count = np.zeros(2 * taps), np.zeros(2, dtype=np.int64)
        self.skip_next = False
        # the kernel's array arguments, in its order (every array is written in place, never replaced)
        info = self.info
        self._kernel_arrays = (self.cstate, self._csettings, self.buf, self.sbuf, self.ths, self._sphi, self._swork,
                               self.smem, self.diff_fir, self.diff_count,
                               self._rev, self.state, self.controller_memory, info.X, info.F,
                               self.theta, self.phi, self._phi1, info.S, info.ldl, self._work, self.codes,
                               self.params, self._settings, self._ccfg, self.delay_line)

    @property
    def started(self) -> bool:
        """Whether the estimation system has started (the corrected derivatives exist)."""
        return bool(self.cstate[1])

    _after_rollback = _on_reseed = _reseed_shadow

    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        skip, self.skip_next = self.skip_next, False
        x = float(position)
        k = int(self.cstate[CS_SAMPLES])
        if not math.isfinite(x):
            raise ServoidError(f"position = {position!r} at sample {k}: must be finite; remove or interpolate invalid "
                               "samples before differentiating (or stream the log with [faults], which bridges them)")
        status, e = corrected_step(*self._kernel_arrays, x, float(input), float(reference), float(reference_velocity),
                                   skip)
        return self._after_step(status, e, x)

    def _run_kernel(self, start, cols, outs):
        if type(self)._step is not CorrectedProposedIdentifier._step:
            return None
        x, _, _, u, r, rv = cols
        return corrected_run(*self._kernel_arrays, x, u, r, rv, start, *outs)

    def _after_step(self, status, e, position) -> bool:
        info = self.info
        k = int(self.cstate[CS_SAMPLES]) - 1     # the sample just stepped (the count is not advanced without a shadow)
        if status == SHADOW_NOT_FINITE:
            k += 1
            raise ServoidError(f"{self.method}: the shadow estimation system's position is not finite at sample {k} "
                               "(its estimates diverged); use a smaller shadow_tau or start closer (theta0)")
        if status == NOT_STARTED:
            return False
        if status == INFO_FAILED:
            info.refuse(self._phi1, e)
        if self.state[ST_DIVERGED] != 0.0 and not self.diverged:
            # (also where the same sample's update was refused: the status is then INFO_FAILED)
            xd = float(self.buf[(k - self.D) % (self.D + 1), 0])
            self.diverged = (f"the estimation system diverged (w1 = {self.state[ST_W1]:.3g} while the plant is at "
                             f"{xd:.3g}); the estimates were held from then on")
        self.error = e
        ok = status in (UPDATED, DIVERGED) and not math.isnan(e)
        if ok:
            # the target of the step, y = w2' + e / mu3 (one-row delay line)
            self.target = float(self.delay_line[0, DL_W2DOT] + e / self._settings[PC_MU3])
        return ok
