r"""Abrupt-change detection for the least-squares estimators, and directional forgetting along the load.

A machine whose load changes (a payload picked up, a tool changed) has new parameters from one
instant on, while a forgetting factor tuned for a constant plant (``lam = 0.9999`` per 0.1 s is a
memory of 1000 s) takes tens of seconds to forget the old ones.  This module watches the estimator's
*a-priori* residual and, when it jumps, forgets along the direction a load change moves the
parameters.

Detection
---------
With ``eps_k = y_k - phi_k^T theta_(k-1)`` the residual of sample ``k`` before its update (``y`` and
``phi`` the target and regressor of the update), two exponentially weighted mean squares

    s_short(k) = s_short(k-1) + (h / tau_short) (eps_k^2 - s_short(k-1))
    s_long(k)  = s_long(k-1)  + (h / tau_long)  (eps_k^2 - s_long(k-1))

are compared: a change is declared when, after ``warmup`` seconds,

    s_short > max(threshold, margin * R_max) * s_long,

``R_max`` the largest ratio ``s_short / s_long`` seen from ``warmup / 2`` on, in blocks of ``tau_long / 2``
that ended without a declared change:
the test calibrates itself on the record's own bursts (friction reversals, a model that misses a
term), so a residual that is bursty by nature does not raise false alarms.
Between the change and its detection (a few ``tau_short``) the update has already moved the estimates,
and it moves the weakest-excited ones the most, in whatever direction the residual pushes; so on a
detection the estimates are first rolled back to a snapshot ``theta_ref`` taken between ``5 tau_short``
and ``10 tau_short`` earlier (two snapshots, alternately refreshed every ``5 tau_short``).
``s_long`` is frozen from then on for ``settle + hold`` seconds (the new residual does not become the
new normal before the estimate has moved), no second change is declared within that time, and at its
end ``s_long`` restarts from ``s_short``: the level of the changed plant is its new usual level.  (With a scale
probe, a detection whose scale fit is not significant ends the hold at once, ``s_long`` still the level frozen
at the detection: a false alarm must not hide a change that follows it within seconds.)  The test
is scale-free: it compares the residual with its own recent past, whatever the plant's units, the
sensor's noise floor or the regressor's size.

Directional forgetting along the load
-------------------------------------
Every model here is ``x'' = theta^T phi(x, x', u)``, the physical coefficients divided by the
inertia, so a change of inertia ``J -> c J`` moves ``theta -> theta / c``: along ``theta`` itself.
On a detected change the information about the component of ``theta`` along ``theta_hat`` is
forgotten and everything else (the ratios between the parameters, learned over the whole record) is
kept.  
    theta_hat(+) = theta_ref,   X(+) = X - (1 - keep) v v^T / q,   F(+) = X(+) theta_ref,
    v = X theta_ref,  q = theta_ref^T X theta_ref

(a rank-one downdate of the information matrix, i.e. the covariance inflated by an arbitrarily large
variance along ``theta_hat``: Kulhavy's directional forgetting, with the direction set by the physics
of a load change instead of by the regressor).  In the metric of ``X`` this multiplies the
information along ``theta_hat`` by ``keep`` and leaves the orthogonal complement unchanged, so
``X(+)`` is symmetric positive definite for every ``0 < keep <= 1``; ``theta_hat`` is unchanged by
the step itself, and the following samples re-estimate the scale within a fraction of a second.  A
change that is not a pure scaling (a friction that changes alone) is still detected, and its other
components are learned at the rate of the configured forgetting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["ChangeConfig", "ChangeDetector", "forget_along", "NOTHING", "ROLLED_BACK", "HELD"]

#: What :meth:`ChangeDetector.after_update` did to the estimator's state.
NOTHING, ROLLED_BACK, HELD = 0, 1, 2
#: Phases of the roll-back: none pending, waiting out the transition, collecting the probe's window, holding the
#: re-seeded estimates while the estimation system converges.
IDLE, WAIT, COLLECT, CONVERGE = 0, 1, 2, 3


#: ``[identifier.change] probe_velocity``: where the change probe's detector fit evaluates friction terms.
PROBE_VELOCITIES = ("source", "observer")


@dataclass(frozen=True)
class ChangeConfig:
    """``[identifier.change]``: detect abrupt changes of the plant and forget along the load.

    enabled : bool
        Watch for changes (off by default: a constant plant gains nothing from it).
    tau_short, tau_long : float
        Time constants (s) of the recent and the usual mean square of the a-priori residual.
    threshold : float
        Smallest ratio of the two that declares a change.
    margin : float
        The ratio must also exceed ``margin`` times the largest ratio seen so far without a change.
    hold : float
        Seconds after a change during which the usual level is frozen and no new change is declared.
    warmup : float
        Seconds from the start before the first change can be declared (the start-up transient).
    keep : float
        Fraction of the information along ``theta_hat`` kept on a change, in (0, 1].
    settle : float
        Seconds after the detection before the roll-back is applied: the data of the transition (inside the
        memory of the regression's filter or differentiator, consistent with no single ``theta``) are
        discarded with it.  ``None`` (default): the estimator's memory, derived by
        :func:`servoid.assembly.build_estimator` (the state-variable filter's 1 % settling time, the
        derivative source's memory).
    rescale_keep : float
        Re-seeded methods: fraction of the information along the re-seeded estimates kept.
    probe_velocity : {"source", "observer"}
        Re-seeded methods with friction terms: the velocity of the friction terms in the probe's fit that the
        detector watches (:class:`~servoid.estimators.rescale.ScaleProbe`): the derivative source's (default) or
        a model observer's on the probe's estimates, as rls reads it; the scale's own sums read the source's
        either way (``docs/load-change.md``: "observer" removes false alarms on sharp friction, and re-converges
        worse on two study seeds).
    """

    enabled: bool = False
    tau_short: float = 0.05
    tau_long: float = 2.0
    threshold: float = 2.0
    margin: float = 2.0
    hold: float = 1.0
    warmup: float = 3.0
    keep: float = 1e-4
    settle: float | None = None
    rescale_keep: float = 1.0
    probe_velocity: str = "source"

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            raise ConfigError("identifier.change.enabled", self.enabled, "use true or false")
        if self.probe_velocity not in PROBE_VELOCITIES:
            raise ConfigError("identifier.change.probe_velocity", self.probe_velocity,
                              f"use one of {list(PROBE_VELOCITIES)}")
        for k in ("tau_short", "tau_long", "threshold", "margin", "hold", "warmup", "keep", "settle", "rescale_keep"):
            v = getattr(self, k)
            if k == "settle" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"identifier.change.{k}", v, "give a finite number")
        for k in ("tau_short", "tau_long"):
            if getattr(self, k) <= 0:
                raise ConfigError(f"identifier.change.{k}", getattr(self, k), "give a positive time constant in seconds")
        if self.tau_short >= self.tau_long:
            raise ConfigError("identifier.change.tau_short", self.tau_short,
                              f"must be shorter than tau_long = {self.tau_long} s")
        if self.threshold <= 1:
            raise ConfigError("identifier.change.threshold", self.threshold, "give a ratio > 1 (2 is the default)")
        if self.margin < 1:
            raise ConfigError("identifier.change.margin", self.margin, "give a factor >= 1 (2 is the default)")
        for k in ("hold", "warmup", "settle"):
            if getattr(self, k) is not None and getattr(self, k) < 0:
                raise ConfigError(f"identifier.change.{k}", getattr(self, k), "give a time >= 0 in seconds")
        if not 0 < self.keep <= 1:
            raise ConfigError("identifier.change.keep", self.keep, "give a fraction in (0, 1], e.g. 1e-4")
        if not 0 < self.rescale_keep <= 1:
            raise ConfigError("identifier.change.rescale_keep", self.rescale_keep, "give a fraction in (0, 1], e.g. 1")


def forget_along(X: np.ndarray, F: np.ndarray, theta: np.ndarray, keep: float) -> bool:
    """Directional forgetting along ``theta`` in place: ``X -= (1 - keep) v v^T / q``, ``F = X theta``.

    ``v = X theta``, ``q = theta^T X theta``.  Returns False (and changes nothing) when ``q`` is not
    positive and finite (``theta = 0``, or ``X`` already lost definiteness).
    """
    v = X @ theta
    q = float(theta @ v)
    if not (math.isfinite(q) and q > 0.0):
        return False
    X -= (1.0 - keep) / q * np.outer(v, v)
    X[:] = 0.5 * (X + X.T)
    F[:] = X @ theta
    return True


class ChangeDetector:
    """The residual-ratio test and the roll-back of the module docstring, one sample at a time.

    Its state is arrays and scalars only, so a checkpoint captures it and a resumed run detects the same
    changes.  Cost per sample: O(1), plus a copy of ``theta`` and ``X`` every ``5 tau_short``.

    Attributes
    ----------
    count : number of changes declared since the last reset.
    first, last : sample indices (counted from the reset) of the first and the last change, -1 if none.
    events : sample indices of the first :attr:`EVENTS` changes (-1 after the last).
    """

    #: How many change instants are kept (a fixed size, so that a checkpoint restores them in place).
    EVENTS = 16

    def __init__(self, config: ChangeConfig, sample_time: float, p: int):
        self.config = config
        h = float(sample_time)
        self.h = h
        self._a_short = min(h / config.tau_short, 1.0)
        self._a_long = min(h / config.tau_long, 1.0)
        self._warmup = int(math.ceil(config.warmup / h))
        self._learn = self._warmup // 2
        self._block = max(int(round(config.tau_long / (2.0 * h))), 1)
        self._hold = int(math.ceil(config.hold / h))
        self._settle = int(math.ceil((config.settle or 0.0) / h))
        self._hold_samples = self._settle + self._hold
        self._every = max(int(round(5.0 * config.tau_short / h)), 1)
        self.events = np.full(self.EVENTS, -1, dtype=np.int64)
        self.theta_snap = np.full((2, p), np.nan)
        self.X_snap = np.full((2, p, p), np.nan)
        self.kappas = np.full(self.EVENTS, np.nan)
        self.theta_new = np.full(p, np.nan)
        self.X_new = np.full((p, p), np.nan)
        self.reset()

    def reset(self) -> None:
        self.s_short = math.nan
        self.s_long = math.nan
        self.k = 0
        self.holding = 0
        self.ratio_max = 0.0
        self.block_max = 0.0
        self.phase = IDLE
        self.pending = 0
        self.slot = 0
        self.count = 0
        self.first = -1
        self.last = -1
        self.events[:] = -1
        self.theta_snap[:] = np.nan
        self.X_snap[:] = np.nan
        self.kappas[:] = np.nan
        self.theta_new[:] = np.nan
        self.X_new[:] = np.nan
        if self.probe is not None:
            self.probe.reset()

    def observe(self, residual: float) -> bool:
        """Take one a-priori residual (NaN: the estimator did not update; only time passes).

        Returns True when a change is declared at this sample.
        """
        k = self.k
        self.k = k + 1
        if not math.isfinite(residual):
            return False
        r2 = residual * residual
        if math.isnan(self.s_short):
            self.s_short = self.s_long = r2
            return False
        # s_short(k) = s_short(k-1) + (h / tau_short) (eps^2 - s_short(k-1))
        self.s_short += self._a_short * (r2 - self.s_short)
        if self.holding > 0:
            self.holding -= 1
            if self.holding == 0:
                # the hold ends: the residual level of the changed plant is the new usual level
                self.s_long = self.s_short
            return False
        ratio = self.s_short / self.s_long if self.s_long > 0 else (math.inf if self.s_short > 0 else 0.0)
        # declare when s_short > max(threshold, margin R_max) s_long, after the warm-up
        if k >= self._warmup and ratio > max(self.config.threshold, self.config.margin * self.ratio_max):
            if self.count < self.EVENTS:
                self.events[self.count] = k
            self.count += 1
            self.last = k
            if self.first < 0:
                self.first = k
            self.holding = self._hold_samples
            self.s_short = self.s_long
            self.block_max = 0.0
            return True
        # R_max learns from whole blocks of tau_long / 2 that ended without a declared change (a rising ratio
        # must not raise its own bar before it is tested against the bar of the blocks before it)
        if k >= self._learn:
            self.block_max = max(self.block_max, ratio)
            if (k - self._learn) % self._block == self._block - 1:
                self.ratio_max = max(self.ratio_max, self.block_max)
                self.block_max = 0.0
        # s_long(k) = s_long(k-1) + (h / tau_long) (eps^2 - s_long(k-1))
        self.s_long += self._a_long * (r2 - self.s_long)
        return False

    #: A :class:`~servoid.estimators.rescale.ScaleProbe` (the proposed family), or None.
    probe = None

    #: Set by :meth:`after_update`: the snapshot slot written at this sample (-1: none), and whether the last
    #: roll-back was a re-seed (the estimator may then replay the samples since the snapshot).
    snapped = -1
    reseeded = False

    @property
    def onset(self) -> int:
        """Sample index (from the reset) where the last change began, as estimated: its detection less
        ``tau_short``, the short mean square's time constant (-1 when none)."""
        return self.last - int(round(self.config.tau_short / self.h)) if self.count else -1

    def attach_probe(self, probe) -> None:
        """Re-seed the estimates from ``probe``'s scale fit on a change instead of forgetting along them.

        The roll-back then waits ``settle`` seconds (which must cover the probe's filter transient) and collects
        ``probe.window`` samples, the estimator running on meanwhile.  When the fitted scale is significant
        (:meth:`~servoid.estimators.rescale.ScaleProbe.scale`) it sets ``theta(+) = kappa theta_ref``, ``X(+) =
        X_ref`` with the information along ``theta_ref`` scaled by ``rescale_keep``, ``F(+) = X(+) theta(+)``, and
        holds them while the estimation system, restarted at the plant's state, converges to it
        (:meth:`~servoid.estimators.rescale.ScaleProbe.converge_time`); otherwise (a false alarm) it changes
        nothing.  The usual residual level is frozen over all of it.
        """
        self.probe = probe
        self._hold_samples = self._settle + probe.window + int(math.ceil(probe.tau / self.h)) + self._hold
        #: samples an estimator that replays must keep: from the older snapshot to the re-seed
        self.replay_length = self._settle + probe.window + 2 * self._every + 2
        self.reset()

    def feed(self, position: float, velocity: float, acceleration: float, input: float) -> None:
        """The sample's signals, for the probe (nothing without one)."""
        if self.probe is not None:
            self.probe.feed(position, velocity, acceleration, input)

    def after_update(self, residual: float, theta: np.ndarray, X: np.ndarray, F: np.ndarray) -> int:
        """One sample of the whole procedure, after the estimator's update.

        ``residual`` is the update's a-priori residual; ``theta``, ``X``, ``F`` the estimator's state, written
        in place when the roll-back is applied or the estimates are held.  Returns :data:`NOTHING`,
        :data:`ROLLED_BACK` (the state was rewritten: the caller's L D L^T factors are stale and a model-based
        method re-synchronises its estimation system) or :data:`HELD` (rewritten, no re-synchronisation).
        """
        probe = self.probe
        self.snapped = -1
        self.reseeded = False
        if probe is not None:
            # the probe's fit of the plant's filtered regression shows a change at once; the estimation-model
            # residual only as the estimation system drifts away from the plant
            residual = probe.eps
        if self.observe(residual):
            # theta_ref: the older snapshot, 5-10 tau_short before the detection (the newer if only one exists)
            older = (self.k // self._every + 1) % 2
            self.slot = older if np.all(np.isfinite(self.theta_snap[older])) else 1 - older
            if np.all(np.isfinite(self.theta_snap[self.slot])):
                self.phase, self.pending = WAIT, self._settle
        phase = self.phase
        if phase == IDLE:
            if probe is not None:
                probe.accumulate_pre(theta)
            if (self.k - 1) % self._every == 0:
                slot = ((self.k - 1) // self._every) % 2
                self.theta_snap[slot] = theta
                self.X_snap[slot] = X
                self.snapped = slot
                if probe is not None:
                    probe.keep_snapshot(slot)
            return NOTHING
        ref = self.theta_snap[self.slot]
        if phase == CONVERGE:
            # the estimation system converges to the plant under theta(+), which is held meanwhile
            self.pending -= 1
            if self.pending <= 0:
                self.phase = IDLE
            return self._hold_at(theta, X, F, self.theta_new, self.X_new)
        if phase == WAIT and self.pending > 0:
            # the estimator runs on meanwhile: a false alarm then costs nothing, and a re-seed overwrites it
            self.pending -= 1
            return NOTHING
        if probe is not None:
            if phase == WAIT:
                self.phase = COLLECT
                probe.start()
            if not probe.accumulate_post(ref):
                return NOTHING
        self.phase = IDLE
        Xr = self.X_snap[self.slot].copy()
        kappa = probe.scale(self.slot) if probe is not None else math.nan
        if math.isfinite(kappa):
            # theta(+) = kappa theta_ref, X(+) = X_ref with the information along theta_ref scaled by rescale_keep
            new = kappa * ref
            if not forget_along(Xr, F, new, self.config.rescale_keep):
                return NOTHING
            if 0 < self.count <= self.EVENTS:
                self.kappas[self.count - 1] = kappa
            probe.kappa = kappa
            probe.pre[:] = 0.0
            probe.after_reseed()
            self.theta_new[:] = new
            self.X_new[:] = Xr
            self.reseeded = True
            self.phase, self.pending = CONVERGE, int(math.ceil(probe.converge_time(new) / self.h))
        elif probe is not None:
            # no significant, well-fitted scale: a false alarm or a change the filtered regression cannot measure;
            # the estimator runs on untouched, and the test is armed again at once against the usual level frozen
            # at the detection (a hold to the end would hide a change that follows within seconds)
            self.holding = 0
            return NOTHING
        else:
            # theta(+) = theta_ref, X(+) = X_ref - (1 - keep) v v^T / q, F(+) = X(+) theta_ref
            new = ref
            if not forget_along(Xr, F, ref, self.config.keep):
                return NOTHING
        theta[:] = new
        X[:] = Xr
        return ROLLED_BACK

    def _hold_at(self, theta, X, F, theta_held, X_held) -> int:
        """Hold the re-seeded estimates while the estimation system converges to the plant."""
        theta[:] = theta_held
        X[:] = X_held
        F[:] = X_held @ theta_held
        return HELD

    def message(self, t0: float = 0.0) -> str:
        """The warning for the changes declared so far ("" when none); ``t0`` is the time of sample 0."""
        if self.count == 0:
            return ""
        first, last = self.times()
        when = (f"at t = {t0 + first:.3f} s" if self.count == 1
                else f"{self.count} times, first at t = {t0 + first:.3f} s, last at t = {t0 + last:.3f} s")
        scales = self.kappas[np.isfinite(self.kappas)]
        kept = min(self.count, self.EVENTS) - scales.size
        if self.probe is None:
            how = ("the estimates were rolled back to just before it and the information along them forgotten, so they "
                   "describe the plant after the last change")
        elif scales.size:
            how = ("the estimates were re-seeded from a fit of their common scale on the plant's filtered regression "
                   f"(x {scales[-1]:.4g}: the inertia changed by a factor of about {1.0 / scales[-1]:.3g})")
            if kept:
                how += f"; {kept} detection(s) did not re-seed (no significant scale was fitted)"
        else:
            # no detection re-seeded: the estimates are those of a run without the detector
            jumps = "once" if self.count == 1 else f"{self.count} times"
            at = (f"at t = {t0 + first:.3f} s" if self.count == 1
                  else f"first at t = {t0 + first:.3f} s, last at t = {t0 + last:.3f} s")
            return (f"a change of the plant was suspected {jumps}, {at} (the residual's mean square jumped above its "
                    "usual level), but no significant change of the parameters' common scale could be fitted, so the "
                    "estimator ran on unchanged: bursts the model does not explain (false alarms; [identifier.change] "
                    "probe_velocity = \"observer\" raises fewer on sharp friction), or a change the filtered "
                    "regression cannot measure, e.g. through sharp friction; if the plant did change, its estimates "
                    "re-converge at the method's own rate")
        return (f"the plant changed {when} (the residual's mean square jumped above its usual level): {how}; "
                "checks over the whole record (drift, batch LS) mix the plants before and after it")

    def summary(self, t0: float = 0.0) -> dict:
        """``{"count", "first", "last", "times", "scales"}``: times in seconds (``t0`` the time of sample 0; None
        when no change), ``times`` those of the first :attr:`EVENTS` changes, ``scales`` the common scale ``kappa``
        each re-seed applied (None where a detection did not re-seed; only with a probe)."""
        first, last = self.times()
        out = {"count": self.count, "first": None if self.count == 0 else t0 + first,
               "last": None if self.count == 0 else t0 + last,
               "times": [t0 + int(k) * self.h for k in self.events if k >= 0]}
        if self.probe is not None:
            out["scales"] = [float(x) if math.isfinite(x) else None for x in self.kappas[:min(self.count, self.EVENTS)]]
        return out

    def times(self) -> tuple:
        """``(first, last)`` change times in seconds from the reset (NaN when none)."""
        if self.count == 0:
            return math.nan, math.nan
        return self.first * self.h, self.last * self.h
