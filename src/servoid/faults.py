"""Faults in the data and safeguards of the on-line identifiers.

Every behaviour is explicit, configured in ``[faults]`` and counted in the result:

==================  ======================================================  ==============
fault               what happens                                            diagnostics
==================  ======================================================  ==============
dropout (NaN)       a gap of up to ``max_gap`` samples is bridged by linear  ``dropouts``
                    extrapolation of the last two valid positions (an error
                    of order a h^2, far below a quantization step); in a
                    longer gap the position is held and updates are skipped
                    until the differentiator's window no longer contains a
                    held sample ("skip and count")
spike               a jump ``|y_k - y_{k-1}| > spike`` (position units) is   ``spikes``
                    treated as a dropout (held, skipped); ``y_{k-1}``
                    measured or bridged; after a held gap, the jump
                    from the last measured position, ``spike`` allowed
                    per sample since
frozen encoder      the position unchanged for ``frozen_time`` s while the    ``frozen``
                    reference moved by more than ``frozen_motion``: flagged;
                    the estimates and information learnt since the position
                    last changed are rolled back, and updates are skipped
                    while frozen and for one differentiator memory after
saturated actuator  ``|u|`` at the controller's saturation: flagged          ``saturated``
                    (plant and estimation system saturate alike)
parameter change    the short-term mean square of the update's residual      ``resets``
                    exceeds ``change_ratio`` times its long-term mean (time
                    constant ``change_memory`` s, started ``change_memory``
                    s after the identifier or the last reset, held while the
                    short-term mean is above twice it) for
                    ``change_time`` s: the information matrix is scaled by
                    ``reset_factor`` with the current estimates kept
                    (covariance reset), so the identifier re-converges
==================  ======================================================  ==============

Safeguards: ``bounds`` projects the estimates into ``[lo, hi]`` per parameter after each
update (the information vector is re-aligned, ``F = X theta``); estimates beyond
``diverge`` times ``1 + |theta0|`` stop the identifier with a reason (as does an
estimation system that leaves the plant's range); an update that would lose positive definiteness is refused
(that sample unused, counted and warned, the identifier goes on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError
from .validators import is_real, sample_floats, sample_values

__all__ = ["FaultConfig", "FaultGuard"]


@dataclass(frozen=True)
class FaultConfig:
    """``[faults]``; every threshold is off (0 or empty) unless given, except dropouts."""

    spike: float = 0.0
    max_gap: int = 10
    frozen_time: float = 0.0
    frozen_motion: float = 0.0
    change_ratio: float = 0.0
    change_time: float = 0.5
    change_memory: float = 5.0
    reset_factor: float = 1e-3
    bounds: dict = field(default_factory=dict)
    diverge: float = 1e6

    def __post_init__(self):
        for k in ("spike", "frozen_time", "frozen_motion", "change_ratio"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"faults.{k}", v, "give a number >= 0 (0 = off)")
        for k in ("change_time", "change_memory", "diverge", "reset_factor"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"faults.{k}", v, "give a number > 0")
        if self.reset_factor > 1:
            # the information is multiplied by it: above 1 a reset made the estimates stiffer, not freer
            raise ConfigError("faults.reset_factor", self.reset_factor, "give the fraction of the information a reset "
                              "keeps, in (0, 1] (default 1e-3)")
        if isinstance(self.max_gap, bool) or not isinstance(self.max_gap, int) or self.max_gap < 0:
            raise ConfigError("faults.max_gap", self.max_gap, "give a whole number of samples >= 0")
        if self.change_ratio and self.change_ratio <= 1:
            raise ConfigError("faults.change_ratio", self.change_ratio, "give a ratio > 1 (e.g. 10), or 0 for off")
        if not isinstance(self.bounds, dict):
            raise ConfigError("faults.bounds", self.bounds, "give a table {parameter = [lo, hi]}")
        for name, b in self.bounds.items():
            if (not isinstance(b, (list, tuple)) or len(b) != 2 or not all(isinstance(v, (int, float)) for v in b)
                    or not b[0] < b[1]):
                raise ConfigError(f"faults.bounds.{name}", b, "give [lo, hi] with lo < hi")


class FaultGuard:
    """Differentiator plus estimator with the fault handling of :class:`FaultConfig`.

    Same ``update(position, input, reference, reference_velocity)`` as
    :class:`~servoid.identification.OnlineIdentifier`; ``position`` may be NaN (a dropout: bridged or held
    and skipped, as ``identify`` does).  Like it, ``update`` returns a copy of the estimates (a history of the
    returned arrays keeps each sample's); :attr:`theta` is the live array.  Built by
    :func:`servoid.streaming.guarded_identifier` (``servoid.guarded_identifier``).
    """

    def __init__(self, online, config: FaultConfig, *, parameters, sample_time: float, saturation=None,
                 t0: float = 0.0):
        self.online = online
        self.config = config
        self.h = float(sample_time)
        self.t0 = float(t0)
        est = online.estimator
        self.lo = np.full(est.p, -np.inf)
        self.hi = np.full(est.p, np.inf)
        for name, (lo, hi) in config.bounds.items():
            if name not in parameters:
                raise ConfigError(f"faults.bounds.{name}", [lo, hi], f"not a parameter; parameters are {list(parameters)}")
            i = list(parameters).index(name)
            self.lo[i], self.hi[i] = lo, hi
        # the samples one bad position spoils: the differentiator's memory, or the estimator's own when it
        # differentiates the position itself (proposed-corrected), which then also takes the skips itself
        self.own = not getattr(est, "needs_derivatives", True) and hasattr(est, "skip_next")
        self.window = int(est.memory if self.own else online.differentiator.memory)
        self.saturation = saturation
        self.frozen_n = int(round(config.frozen_time / self.h)) if config.frozen_time else 0
        # |theta| beyond diverge (1 + |theta0|) (or not finite) means diverged; no bounds: no projection
        self.limit = config.diverge * (1.0 + np.abs(est.theta0))
        self.names = tuple(parameters)
        start = [f"{n} = {v:g}" for n, v, lim in zip(self.names, est.theta0, self.limit) if abs(v) > lim]
        if start:
            raise ConfigError("faults.diverge", config.diverge,
                              f"theta0 itself is beyond diverge (1 + |theta0|) ({', '.join(start)}): the identifier "
                              "would stop at its first sample; give diverge >= 1")
        self.bounded = bool(np.any(np.isfinite(self.lo)) or np.any(np.isfinite(self.hi)))
        self.change_n = max(int(round(config.change_time / self.h)), 1)
        self.a_short = 1.0 / self.change_n
        self.a_long = self.h / config.change_memory
        self.reset()

    def reset(self) -> None:
        """Back to the start: the identifier's :meth:`~servoid.identification.OnlineIdentifier.reset`, the fault
        handling's state, counts and events cleared."""
        self.online.reset()
        self.last = math.nan
        self.prev = math.nan
        self.ref_at_change = math.nan
        est = self.online.estimator
        # what the estimator knew when the position last moved (for the frozen-encoder rollback)
        self.snap_theta = est.theta.copy()
        self.snap_X = np.zeros((est.p, est.p)) if est.info is None else est.info.X.copy()
        self.snap_F = np.zeros(est.p)
        self.gap = 0
        self.hold = 0
        self.held = False           # whether the last position was held (a gap beyond max_gap)
        self.measured = math.nan    # the last measured position, and the sample count at it
        self.measured_k = 0
        self.same = 0
        self.ms_short = self.ms_long = math.nan
        self.above = 0
        self.active = 0
        self.k = 0
        self.counts = {"dropouts": 0, "spikes": 0, "frozen": 0, "saturated": 0, "skipped": 0, "resets": 0,
                       "projected": 0}
        self.events = []
        self.stopped = ""

    def warm_up(self) -> None:
        """Load the compiled kernels before the machine starts (the identifier's
        :meth:`~servoid.identification.OnlineIdentifier.warm_up`), then :meth:`reset`."""
        self.online.warm_up()
        self.reset()

    @property
    def theta(self):
        """The current estimates: the estimator's live array (copy it to keep it)."""
        return self.online.estimator.theta

    def update(self, position, input, reference, reference_velocity):
        """Take one sample (``position`` NaN for a dropout; the input, the reference and its velocity finite) and
        return a copy of the estimates after it (``reference_velocity`` None: as for the identifier's ``update``)."""
        if reference_velocity is None:
            reference_velocity = self.online.no_reference_velocity()
        if not (isinstance(position, float) and isinstance(input, float) and isinstance(reference, float)
                and isinstance(reference_velocity, float)):
            position, input, reference, reference_velocity = sample_floats(
                "guarded_identifier update", position=position, input=input, reference=reference,
                reference_velocity=reference_velocity)
        try:
            ok = math.isfinite(input + reference + reference_velocity + 0.0 * position)
        except TypeError:
            ok = False
        if not ok:
            # the position's faults are the guard's to handle (a NaN is a dropout); the other values' are not
            sample_values("guarded_identifier update", position=None if is_real(position) else position,
                          input=input, reference=reference, reference_velocity=reference_velocity)
        cfg, est, diff = self.config, self.online.estimator, self.online.differentiator
        shift = getattr(self.online, "shift", 0.0)
        if shift:
            # a truncating counter's record read at its cells' centres, as OnlineIdentifier.update and identify
            # (centred_log) read it: the estimator is built for the centred sensor, and the uncentred positions it
            # was fed made guarded_identifier, servoid live and identify --checkpoint differ from identify
            position, reference = position + shift, reference + shift
        t = self.t0 + self.k * self.h
        self.k += 1
        bad = not math.isfinite(position)
        if bad:
            self.counts["dropouts"] += 1
        elif cfg.spike and math.isfinite(self.last) and (
                abs(position - self.measured) > cfg.spike * (self.k - self.measured_k) if self.held
                else abs(position - self.last) > cfg.spike):
            # a jump from the last position, measured or bridged; a held one predicts nothing (the axis moved on
            # through the gap, and every later sample "jumped" from it until the axis came back there: a 20-sample
            # dropout at 3 rad/s had 1480 clean samples skipped): after it, the jump from the last measured position,
            # allowed the threshold per sample since
            self.counts["spikes"] += 1
            bad = True
        self.held = False
        if not bad:
            self.measured, self.measured_k = position, self.k
        if bad:
            if math.isnan(self.last):
                return est.theta.copy()  # nothing measured yet
            self.gap += 1
            if self.gap <= cfg.max_gap and not math.isnan(self.prev):
                # bridge a short gap: linear extrapolation of the last two positions
                position = 2.0 * self.last - self.prev
            else:
                position = self.last
                self.hold = self.window
                self.held = True
        else:
            self.gap = 0
        was_frozen = self.frozen_n and self.same >= self.frozen_n
        if self.frozen_n:
            if position != self.last or math.isnan(self.ref_at_change):
                self.same = 0
                self.ref_at_change = reference
                # what the estimator knew when the position last moved, to roll back to
                self.snap_theta[:] = est.theta
                if est.info is not None:
                    self.snap_X[:], self.snap_F[:] = est.info.X, est.info.F
            elif abs(reference - self.ref_at_change) > cfg.frozen_motion:
                self.same += 1
            if self.same == self.frozen_n:
                est.theta[:] = self.snap_theta
                if est.info is not None:
                    est.info.X[:], est.info.F[:] = self.snap_X, self.snap_F
                    est.info.invalidate()
                self.events.append(f"frozen encoder at t = {t:.3f} s: estimates rolled back to the last movement")
            if self.same == self.frozen_n or (was_frozen and self.same == 0):
                # frozen data fill the differentiator's memory: skip it out, at the start and the end
                self.hold = self.window
        self.prev, self.last = self.last, position
        if self.saturation and abs(input) >= self.saturation * (1 - 1e-12):
            self.counts["saturated"] += 1
        v, a = diff.update(position)
        skip = self.hold > 0 or (self.frozen_n and self.same >= self.frozen_n) or bool(self.stopped)
        if self.frozen_n and self.same >= self.frozen_n:
            self.counts["frozen"] += 1
        if self.hold > 0:
            self.hold -= 1
        if skip:
            self.counts["skipped"] += 1
            v = a = math.nan
            if self.own or hasattr(est, "skip_next"):
                # an estimator that makes its own velocity (proposed-corrected's differentiators, rls's and
                # kalman's friction observer) is told to skip, as the NaN tells the others
                est.skip_next = True
        est.update(position, v, a, input, reference, reference_velocity)
        if math.isnan(est.error):
            return est.theta.copy()
        self._after_update(est, t)
        return est.theta.copy()

    def _after_update(self, est, t):
        cfg = self.config
        # projection into the bounds, information vector re-aligned
        th = est.theta
        if self.bounded and np.any((th < self.lo) | (th > self.hi)):
            np.clip(th, self.lo, self.hi, out=th)
            if est.info is not None:
                est.info.F[:] = est.info.X @ th
            self.counts["projected"] += 1
        # divergence of the estimates: |theta| > diverge (1 + |theta0|), or not finite (NaN compares false)
        if not (np.abs(th) <= self.limit).all():
            out = [f"{n} = {v:.5g} (limit {lim:.3g})" for n, v, lim in zip(self.names, th, self.limit)
                   if not abs(v) <= lim]
            self.stopped = (f"estimates diverged at t = {t:.3f} s ({', '.join(out)}; the limit is [faults] diverge = "
                            f"{self.config.diverge:g} times 1 + |theta0|); identification stopped: check theta0 "
                            "and the gains, or raise [faults] diverge")
            self.events.append(self.stopped)
            return
        # parameter change: short- against long-term mean square of the residual
        if cfg.change_ratio and est.info is not None:
            e2 = est.error * est.error
            self.active += 1
            if math.isnan(self.ms_short):
                self.ms_short = e2
            self.ms_short += self.a_short * (e2 - self.ms_short)
            if self.active * self.h < cfg.change_memory:
                return  # the start-up transient is not the reference level
            if math.isnan(self.ms_long):
                self.ms_long = self.ms_short
            if self.ms_short <= 2.0 * self.ms_long:
                # the reference level follows the residual only while nothing unusual happens
                self.ms_long += self.a_long * (e2 - self.ms_long)
            self.above = self.above + 1 if self.ms_short > cfg.change_ratio * self.ms_long else 0
            if self.above >= self.change_n:
                # covariance reset: keep the estimates, discard all but reset_factor of the information
                est.info.X *= cfg.reset_factor
                est.info.invalidate()
                est.info.F[:] = est.info.X @ th
                self.counts["resets"] += 1
                self.events.append(f"covariance reset at t = {t:.3f} s (residual {math.sqrt(self.ms_short):.3g} "
                                   f"against {math.sqrt(self.ms_long):.3g} before)")
                self.ms_long = math.nan
                self.active = 0
                self.above = 0

    def summary(self) -> list[str]:
        """What the guard did: ``"<fault>: <count>"`` for each fault seen (:attr:`counts`), then its events (a
        frozen encoder's roll-back, a covariance reset, a divergence that stopped it) with their times."""
        out = [f"{k}: {v}" for k, v in self.counts.items() if v]
        return out + self.events
