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
end ``s_long`` restarts from ``s_short``: the level of the changed plant is its new usual level.  The test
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

__all__ = ["ChangeConfig", "ChangeDetector", "forget_along"]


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

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            raise ConfigError("identifier.change.enabled", self.enabled, "use true or false")
        for k in ("tau_short", "tau_long", "threshold", "margin", "hold", "warmup", "keep", "settle"):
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
        self._every = max(int(round(5.0 * config.tau_short / h)), 1)
        self.events = np.full(self.EVENTS, -1, dtype=np.int64)
        self.theta_snap = np.full((2, p), np.nan)
        self.X_snap = np.full((2, p, p), np.nan)
        self.reset()

    def reset(self) -> None:
        self.s_short = math.nan
        self.s_long = math.nan
        self.k = 0
        self.holding = 0
        self.ratio_max = 0.0
        self.block_max = 0.0
        self.pending = -1
        self.slot = 0
        self.count = 0
        self.first = -1
        self.last = -1
        self.events[:] = -1
        self.theta_snap[:] = np.nan
        self.X_snap[:] = np.nan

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
            self.holding = self._settle + self._hold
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

    def after_update(self, residual: float, theta: np.ndarray, X: np.ndarray, F: np.ndarray) -> bool:
        """One sample of the whole procedure, after the estimator's update.

        ``residual`` is the update's a-priori residual; ``theta``, ``X``, ``F`` the estimator's state, written
        in place when the roll-back is applied (then returns True: the caller's Cholesky factor is stale).
        """
        if self.observe(residual):
            # theta_ref: the older snapshot, 5-10 tau_short before the detection (the newer if only one exists)
            older = (self.k // self._every + 1) % 2
            self.slot = older if np.all(np.isfinite(self.theta_snap[older])) else 1 - older
            if not np.all(np.isfinite(self.theta_snap[self.slot])):
                return False
            self.pending = self._settle
        if self.pending < 0:
            if (self.k - 1) % self._every == 0:
                slot = ((self.k - 1) // self._every) % 2
                self.theta_snap[slot] = theta
                self.X_snap[slot] = X
            return False
        if self.pending > 0:
            self.pending -= 1
            return False
        self.pending = -1
        # theta(+) = theta_ref, X(+) = X_ref - (1 - keep) v v^T / q, F(+) = X(+) theta_ref
        ref = self.theta_snap[self.slot]
        Xr = self.X_snap[self.slot].copy()
        if not forget_along(Xr, F, ref, self.config.keep):
            return False
        theta[:] = ref
        X[:] = Xr
        return True

    def message(self, t0: float = 0.0) -> str:
        """The warning for the changes declared so far ("" when none); ``t0`` is the time of sample 0."""
        if self.count == 0:
            return ""
        first, last = self.times()
        when = (f"at t = {t0 + first:.3f} s" if self.count == 1
                else f"{self.count} times, first at t = {t0 + first:.3f} s, last at t = {t0 + last:.3f} s")
        return (f"the plant changed {when} (the residual's mean square jumped above its usual level): "
                "the estimates were rolled back to just before it and the information along them forgotten, so they "
                "describe the plant after the last change; checks over the whole record (drift, batch LS) mix the "
                "plants before and after it")

    def summary(self, t0: float = 0.0) -> dict:
        """``{"count", "first", "last", "times"}``: times in seconds (``t0`` the time of sample 0; None when no
        change), ``times`` those of the first :attr:`EVENTS` changes."""
        first, last = self.times()
        return {"count": self.count, "first": None if self.count == 0 else t0 + first,
                "last": None if self.count == 0 else t0 + last,
                "times": [t0 + int(k) * self.h for k in self.events if k >= 0]}

    def times(self) -> tuple:
        """``(first, last)`` change times in seconds from the reset (NaN when none)."""
        if self.count == 0:
            return math.nan, math.nan
        return self.first * self.h, self.last * self.h
