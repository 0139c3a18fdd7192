"""The interface every on-line estimator shares.

An on-line estimator consumes one sample at a time with :meth:`OnlineEstimator.update`
and keeps O(1) state; :meth:`OnlineEstimator.run` processes a whole record and is
exactly ``reset()`` followed by a loop of ``update``.  Subclasses write only their maths:
``_reset`` and ``_step``.

An estimator with an information form may watch for abrupt changes of the plant
(:meth:`OnlineEstimator.watch_changes`, :mod:`servoid.estimators.change`): ``update`` then
feeds each sample's a-priori residual ``y - phi . theta(k-1)`` to the detector and, on a
declared change, rolls the estimates back to just before it and forgets the information
along them (the direction of a load change).

A sample is ``(position, velocity, acceleration, input, reference, reference_velocity)``.
``velocity`` and ``acceleration`` come from a derivative source (an algebraic
differentiator, or exact values in a simulation); NaN means "not available yet", in
which case the estimator holds its estimates.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ..equality import value_eq
from .change import ROLLED_BACK, ChangeDetector
from .kernels import NOT_RUN
from .replay import ReplayBuffer

__all__ = ["OnlineEstimator", "EstimatorHistory"]


@dataclass
class EstimatorHistory:
    """What :meth:`OnlineEstimator.run` records, one row per sample.

    Attributes
    ----------
    theta : (N, p) estimates after each sample's update.
    error : (N,) the estimator's output error at each sample (NaN when inactive).
    active : (N,) True where the estimator updated.
    info_min : (N,) smallest eigenvalue of the information matrix P^-1 (NaN if not recorded).
    info_cond : (N,) condition number of P^-1 (NaN if not recorded).
    R_min : (N,) smallest eigenvalue of R = phi phi^T - (2 ln lambda / T) P^-1 (46) (NaN if not recorded).
        Recorded with ``run(..., diagnostics=True)``; otherwise each is a read-only NaN view (no memory).
    diverged : the reason the estimator stopped, or "".
    extras : dict of further per-sample arrays: ``phi`` (the regressor of the update;
        NaN where inactive), ``target`` (the target ``y`` the update regressed on ``phi``:
        least squares fits ``y ~ phi . theta``; NaN where inactive) and, with
        ``diagnostics=True``, the method's ``diagnostic_fields``.
    """

    theta: np.ndarray
    error: np.ndarray
    active: np.ndarray
    info_min: np.ndarray
    info_cond: np.ndarray
    R_min: np.ndarray
    diverged: str = ""
    extras: dict = field(default_factory=dict)

    #: value by value (arrays element by element, NaN equal to NaN)
    __eq__ = value_eq

    def __repr__(self) -> str:
        # a notebook's echo: the shape and what is recorded, not six per-sample arrays
        n, p = self.theta.shape if self.theta.ndim == 2 else (len(self.theta), 0)
        active = int(np.count_nonzero(self.active))
        extras = f"; extras {', '.join(self.extras)}" if self.extras else ""
        stop = f"; diverged: {self.diverged}" if self.diverged else ""
        return (f"<EstimatorHistory: {n} samples x {p} parameters (.theta), {active} updated (.active){stop}"
                f"{extras}>")


class OnlineEstimator(ABC):
    """Base of every on-line estimator.

    Attributes
    ----------
    theta : (p,) current estimates (a live view: copy it to keep it).
    info : :class:`~servoid.estimators.information.InformationForm` of the
        least-squares-type methods (``None`` for gradient methods); ``info.X`` is the
        information matrix ``P^-1`` (19)/(51).
    error : output error of the last update (NaN when it did not update).
    target : the regression target ``y`` of the last update (NaN when it did not update):
        every method fits ``y ~ update_regressor . theta`` (``servoid.assessment`` uses it).
    """

    #: Name used on the command line and in tables.
    method: str = ""
    #: Label used in tables and plots.
    label: str = ""

    def __init__(self, theta0):
        self.theta0 = np.array(theta0, dtype=float)
        if self.theta0.ndim != 1 or not np.all(np.isfinite(self.theta0)):
            raise ValueError(f"theta0 = {theta0!r}: give one finite initial estimate per parameter")
        self.p = self.theta0.size
        self.theta = self.theta0.copy()
        self.info = getattr(self, "info", None)
        self.error = math.nan
        self.target = math.nan
        self.phi = np.zeros(self.p)
        self.reset()

    #: Non-empty when the estimator stopped because it diverged (the reason).
    diverged: str = ""
    #: The change detector (:class:`servoid.estimators.change.ChangeDetector`), or None.
    change = None
    #: Samples between the sample a call receives and the sample its update compares (a delayed comparison).
    lag: int = 0
    #: Seconds of past data one update's regression mixes, besides the derivative source (a filter's settling).
    settling_time: float = 0.0
    #: True for the estimation-model methods: their regression cannot re-learn a load's scale fast, so a change
    #: re-seeds them from a scale fit on the plant's filtered regression (:mod:`servoid.estimators.rescale`).
    rescale_on_change: bool = False
    #: Whether the update reads the velocity and acceleration it is given (a filtered regression may not).
    reads_derivatives: bool = True
    #: Scalar attributes recorded per sample by ``run(..., diagnostics=True)`` (into ``extras``).
    diagnostic_fields: tuple = ()

    def reset(self) -> None:
        """Return to the initial state."""
        self.theta[:] = self.theta0
        self.error = math.nan
        self.target = math.nan
        self.phi[:] = 0.0
        self.diverged = ""
        if self.change is not None:
            self.change.reset()
        if self.replay is not None:
            self.replay.reset()
        self._reset()

    def watch_changes(self, config, sample_time: float) -> None:
        """Watch for abrupt plant changes (``config``: :class:`~servoid.estimators.change.ChangeConfig`).

        Only for estimators with an information form (``info``); a disabled config removes the detector.
        """
        if not config.enabled:
            self.change = None
            return
        if self.info is None:
            raise ValueError(f"{self.method}: change detection needs an information-form estimator "
                             "(proposed, matched, rmc, rls, proposed-filtered, proposed-corrected)")
        self.change = ChangeDetector(config, sample_time, self.p)
        self._theta_prev = self.theta.copy()

    def reseed_with(self, probe) -> None:
        """On a change, re-seed from ``probe``'s scale fit and replay the samples since the snapshot it rolls back
        to (:mod:`servoid.estimators.rescale`, :mod:`servoid.estimators.replay`); after :meth:`watch_changes`."""
        change = self.change
        change.attach_probe(probe)
        self.replay = ReplayBuffer(self, change.replay_length)

    #: The :class:`~servoid.estimators.replay.ReplayBuffer` of a re-seeded method, or None.
    replay = None

    @abstractmethod
    def _reset(self) -> None:
        """Reset the method's own state."""

    def _on_reseed(self) -> None:
        """Called when the re-seeded estimates are set, before the samples since the snapshot are run again."""

    def _replay_reseeded(self) -> None:
        """Restore the state of the detector's snapshot, set the re-seeded estimates, run the samples since it."""
        replay, change = self.replay, self.change
        new, X_new = self.theta.copy(), self.info.X.copy()
        F_new = X_new @ new
        # the samples before the change (its detection less tau_short, plus the comparison's lag) run as they did
        onset = change.onset + self.lag
        for j in replay.restore(self, change.slot):
            if j < onset:
                row = replay.row(j)
                if hasattr(self, "skip_next"):
                    self.skip_next = bool(row[6])
                if not self._step(*row[:6]):
                    self.error = self.target = math.nan
                continue
            self.theta[:] = new
            self.info.X[:] = X_new
            self.info.F[:] = F_new
            self.info.invalidate()
            self._on_reseed()
            row = replay.row(j)
            if hasattr(self, "skip_next"):
                self.skip_next = bool(row[6])
            if not self._step(*row[:6]):
                self.error = self.target = math.nan
        self.theta[:] = new
        self.info.X[:] = X_new
        self.info.F[:] = F_new
        self.info.invalidate()
        self._on_reseed()

    def _after_rollback(self, position: float, velocity: float) -> None:
        """Called after a change's roll-back rewrote ``theta`` and ``info`` (a model-based method re-synchronises)."""

    @abstractmethod
    def _step(self, position, velocity, acceleration, input, reference, reference_velocity) -> bool:
        """Consume one sample; update ``self.theta`` (and ``self.info``); return True if it updated."""

    def update(self, position, velocity, acceleration, input, reference, reference_velocity) -> np.ndarray:
        """Consume one sample and return the current estimates (a live view)."""
        change, replay = self.change, self.replay
        if change is not None:
            self._theta_prev[:] = self.theta
            if replay is not None:
                replay.record((position, velocity, acceleration, input, reference, reference_velocity,
                               float(getattr(self, "skip_next", False))))
        if not self._step(position, velocity, acceleration, input, reference, reference_velocity):
            self.error = math.nan
            self.target = math.nan
        if change is not None:
            change.feed(position, velocity, acceleration, input)
            # a-priori residual eps = y - phi . theta(k-1) (NaN when the estimator did not update)
            eps = self.target - float(self.update_regressor @ self._theta_prev)
            act = change.after_update(eps, self.theta, self.info.X, self.info.F)
            if replay is not None and change.snapped >= 0:
                replay.snapshot(self, change.snapped)
            if act:
                self.info.invalidate()
                if act == ROLLED_BACK:
                    if replay is not None and change.reseeded and replay.available(change.slot):
                        self._replay_reseeded()
                    else:
                        self._after_rollback(position, velocity)
        return self.theta

    # -- diagnostics --------------------------------------------------------------
    def derived_gains(self) -> dict:
        """The gains this estimator derived where its configuration left them to it (``None`` there), as plain
        numbers and lists for a result's ``settings.gains``; ``{}`` when it derives none."""
        return {}

    def refusal_warning(self, samples: int | None = None) -> str:
        """The warning for the samples whose update the information form refused since the last reset (it would
        have lost definiteness; :meth:`InformationForm.refuse`), "" when none or without an information form."""
        return "" if self.info is None else self.info.refusal_warning(samples)

    @property
    def P(self) -> np.ndarray | None:
        """Covariance ``P = (P^-1)^-1`` (``None`` for methods without one)."""
        return None if self.info is None else self.info.P

    def info_eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the information matrix ``P^-1`` (ascending)."""
        if self.info is None:
            return np.full(self.p, np.nan)
        return np.linalg.eigvalsh(self.info.X)

    @property
    def update_regressor(self) -> np.ndarray:
        """The regressor the last update used (``phi``; methods that update on another one override this)."""
        return self.phi

    def R_min(self) -> float:
        """``lambda_min(R)``, ``R = phi phi^T - (2 ln lambda / T) P^-1`` (46), ``phi`` the update's regressor."""
        if self.info is None:
            return math.nan
        phi = self.update_regressor
        R = np.outer(phi, phi) + 2.0 * self.info.rate * self.info.X
        return float(np.linalg.eigvalsh(R)[0])

    def run(self, position, velocity, acceleration, input, reference, reference_velocity,
            *, diagnostics: bool = False) -> EstimatorHistory:
        """Process a whole record: exactly ``reset()`` then ``update`` per sample."""
        cols = [np.asarray(a, dtype=float) for a in
                (position, velocity, acceleration, input, reference, reference_velocity)]
        n = cols[0].shape[0]
        for name, c in zip(("position", "velocity", "acceleration", "input", "reference", "reference_velocity"), cols):
            if c.shape != (n,):
                raise ValueError(f"run: {name} has shape {c.shape}, expected ({n},) like position")
        self.reset()
        theta = np.empty((n, self.p))
        error = np.empty(n)
        active = np.zeros(n, dtype=bool)
        if diagnostics:
            nan = np.full(n, np.nan)
            info_min, info_cond, r_min = nan.copy(), nan.copy(), nan.copy()
        else:
            # not recorded: read-only NaN views of one number, no memory written (a write raises; a copy or a
            # pickle of the history makes each an array of its own)
            info_min, info_cond, r_min = (np.broadcast_to(np.nan, (n,)) for _ in range(3))
        extras = {"phi": np.full((n, self.p), np.nan), "target": np.full(n, np.nan)}
        if diagnostics:
            extras.update({name: nan.copy() for name in self.diagnostic_fields})
        x, v, a, u, r, rv = cols
        # the compiled loop of the method's step, where it has one and nothing per sample runs in Python (no change
        # detector, no diagnostics); it hands back the samples whose status Python handles
        compiled = self.change is None and not diagnostics and type(self).update is OnlineEstimator.update
        outs = (theta, error, extras["phi"], extras["target"])
        k = 0
        while k < n:
            stepped = None
            if compiled:
                res = self._run_kernel(k, cols, outs)
                if res is None:
                    compiled = False
                else:
                    k, status, e = res
                    if k >= n:
                        break
                    if status != NOT_RUN:
                        stepped = (status, e)
            if stepped is None:
                theta[k] = self.update(x[k], v[k], a[k], u[k], r[k], rv[k])
            else:
                # update()'s tail for the sample the kernel stepped
                if not self._after_step(stepped[0], stepped[1], x[k]):
                    self.error = self.target = math.nan
                theta[k] = self.theta
            error[k] = self.error
            if not math.isnan(self.error):
                extras["phi"][k] = self.update_regressor
                extras["target"][k] = self.target
            if diagnostics:
                for name in self.diagnostic_fields:
                    extras[name][k] = getattr(self, name)
                if self.info is not None:
                    ev = self.info_eigenvalues()
                    info_min[k], info_cond[k] = ev[0], ev[-1] / ev[0]
                    r_min[k] = self.R_min()
            k += 1
        active[:] = ~np.isnan(error)
        if n:
            # the last sample's error and target, as update() leaves them
            self.error, self.target = float(error[-1]), float(extras["target"][-1])
            if not self.diverged and not np.all(np.isfinite(theta[-1])):
                # a method without a divergence test of its own (rls, kalman, the gradients): its estimates went to
                # inf or NaN and the record's result said nothing of it (a user's kalman run ended NaN)
                first = int(np.flatnonzero(~np.all(np.isfinite(theta), axis=1))[0])
                self.diverged = (f"the estimates left the finite numbers at sample {first} of {n} (they are "
                                 f"{theta[first].tolist()} there): the result is no estimate; a theta0 nearer the "
                                 f"plant, {self._smaller_gain()}another method (batch-ls) may identify this record")
        return EstimatorHistory(theta, error, active, info_min, info_cond, r_min, self.diverged, extras)

    def _smaller_gain(self) -> str:
        """The divergence message's setting to lower: the method's ``P0`` (rls, kalman, proposed) or its adaptation
        gain ``gamma`` (the gradients, which have no ``P0``: "identifier.gradient.P0" named a key the configuration
        refuses), or nothing for a method with neither."""
        cfg = getattr(self, "config", None)
        method = getattr(self, "method", None)
        for key in ("P0", "gamma"):
            if method and hasattr(cfg, key):
                return f"a smaller identifier.{method}.{key} or "
        return ""

    def _run_kernel(self, start: int, cols: tuple, outs: tuple):
        """Run samples ``start, start + 1, ...`` of ``cols`` (position, velocity, acceleration, input, reference,
        reference velocity) in one compiled loop of the method's step, recording into ``outs`` (theta, error,
        phi, target) what :meth:`run` records; None when the method has no such loop.  Returns ``(k, status, e)``:
        ``k = n`` when done; ``status = NOT_RUN`` when sample ``k`` was not stepped (it goes through
        :meth:`update`); otherwise sample ``k`` was stepped and :meth:`_after_step` handles its status."""
        return None

    def _after_step(self, status: int, e: float, position: float) -> bool:
        """The Python side of a step whose status the compiled loop hands back (it raises, or records a reason);
        returns whether the sample updated.  Methods with :meth:`_run_kernel` define it."""
        raise NotImplementedError
