"""Common interface of the on-line differentiators.

A differentiator receives the sampled position one sample at a time and
returns estimates of the velocity and the acceleration *at the newest
sample*. Subclasses implement only the per-sample mathematics
(:meth:`Differentiator.reset` and :meth:`Differentiator.update`); the batch
helper :meth:`Differentiator.run` is defined once, here, as a plain loop of
:meth:`~Differentiator.update` after :meth:`~Differentiator.reset`, so an
off-line run and an on-line run give bitwise identical results.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from servoid.errors import ServoidError
from servoid.validators import seconds

__all__ = ["Differentiator", "position_record", "MAX_WINDOW_SAMPLES", "check_window_span"]

#: The most sample intervals a window may span: more than any record that fits in memory holds (2^31 samples of
#: about 88 bytes each).  A window of 1e308 s overflowed the count (``OverflowError``), one of 1e20 s stopped the
#: kernels in numba's typing error.
MAX_WINDOW_SAMPLES = 2 ** 31


def check_window_span(window, sample_time: float) -> None:
    """Refuse a ``window`` (s) of more than :data:`MAX_WINDOW_SAMPLES` intervals of ``sample_time``."""
    span = window / sample_time
    if not span <= MAX_WINDOW_SAMPLES:
        raise ServoidError(f"window = {window!r}: {span:.3g} sample intervals at sample_time = {sample_time:.6g} s, "
                           "longer than any record that fits in memory; give a window of a few of the loop's time "
                           "constants (0.1-1 s on a servo)")


def position_record(positions) -> np.ndarray:
    """``positions`` as a 1-D float array, or a ServoidError naming ``positions`` (not numbers, not 1-D)."""
    try:
        x = np.asarray(positions, dtype=float)
    except (TypeError, ValueError):
        raise ServoidError(f"positions: cannot be read as an array of numbers (got {type(positions).__name__}); "
                           "pass a 1-D array of position samples") from None
    if x.ndim != 1:
        raise ServoidError(
            f"positions: expected a 1-D array, got shape {x.shape}; "
            "pass one position signal (use np.ravel or a column of the log)"
        )
    return x


class Differentiator(ABC):
    """Abstract on-line estimator of velocity and acceleration from position.

    Notes
    -----
    The contract of every subclass:

    * :meth:`reset` returns the object to the state it had right after
      construction (no sample seen).
    * :meth:`update` consumes one position sample and returns
      ``(velocity, acceleration)`` for that sample, or ``(nan, nan)`` while
      the estimate is not valid yet (the first :attr:`valid_after` samples).
    * :attr:`delay` is the time (seconds) by which the estimate lags the
      newest sample; ``0.0`` means the estimate refers to the newest sample.
    """

    def _set_sample_time(self, sample_time: float) -> None:
        """Validate the sample period and keep it with ``1 / dt`` and ``1 / dt^2`` (estimates in sample units
        are scaled by them)."""
        self._sample_time = seconds("sample_time", sample_time)
        self._inv_dt = 1.0 / self._sample_time
        self._inv_dt2 = self._inv_dt * self._inv_dt

    @property
    def sample_time(self) -> float:
        """Sample period (seconds)."""
        return self._sample_time

    def _finite(self, position) -> float:
        """``position`` as a float, or a ServoidError that names the sample (a NaN would poison the state)."""
        try:
            x = float(position)
        except (TypeError, ValueError):
            raise ServoidError(f"position = {position!r} at sample {self._k}: is not a number; pass the position "
                               "sample as a float") from None
        if not math.isfinite(x):
            raise ServoidError(
                f"position = {position!r} at sample {self._k}: must be finite; "
                "remove or interpolate invalid samples before differentiating"
            )
        return x

    def _update_is(self, cls) -> bool:
        """Whether this object's ``update`` is ``cls.update``: a subclass with an update of its own must not be
        run by ``cls``'s compiled record loop."""
        return type(self).update is cls.update

    @abstractmethod
    def reset(self) -> None:
        """Forget every sample seen so far."""

    @abstractmethod
    def update(self, position: float) -> tuple[float, float]:
        """Consume one position sample.

        Parameters
        ----------
        position : float
            Position at the newest sample instant.

        Returns
        -------
        velocity, acceleration : float
            Estimates at the newest sample instant (minus :attr:`delay`);
            ``nan`` while not valid yet.
        """

    @property
    @abstractmethod
    def delay(self) -> float:
        """Lag of the estimate behind the newest sample, in seconds."""

    @property
    @abstractmethod
    def valid_after(self) -> int:
        """Number of samples returned as NaN before the first valid estimate."""

    @property
    def memory(self) -> int:
        """How many past samples one estimate can depend on (a corrupted sample's reach).

        Defaults to :attr:`valid_after`; estimators with longer memory override it.
        """
        return self.valid_after

    def _run_record(self, x: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray) -> bool:
        """Differentiate the finite record ``x`` from the reset state into ``velocity, acceleration`` in one
        compiled loop, exactly as ``update`` per sample would (and leave the state ``update`` would leave);
        False when this differentiator has no such loop (``run`` then calls ``update`` per sample)."""
        return False

    def run(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Differentiate a whole record, sample by sample.

        Exactly ``reset()`` followed by ``update(p)`` for every sample ``p``,
        so the result equals an on-line run bit for bit.

        Parameters
        ----------
        positions : array_like, shape (n,)
            Uniformly sampled positions.

        Returns
        -------
        velocity, acceleration : ndarray, shape (n,)
            Estimates for every sample; NaN for the first :attr:`valid_after`.
        """
        x = position_record(positions)
        self.reset()
        n = x.shape[0]
        velocity = np.empty(n)
        acceleration = np.empty(n)
        if np.all(np.isfinite(x)) and self._run_record(x, velocity, acceleration):
            return velocity, acceleration
        for i in range(n):
            velocity[i], acceleration[i] = self.update(float(x[i]))
        return velocity, acceleration
