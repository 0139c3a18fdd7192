"""Position sensing: encoder quantization and additive Gaussian noise.

``y = q(x) + n`` with ``q(x) = step * round((x - phase) / step) + phase`` (``step = 0`` is ideal; ``phase`` the
grid's offset, 0 by default), or, for a counter that truncates (``quantizer = "floor"``),
``q(x) = step * floor((x - phase) / step) + phase``, and ``n ~ N(0, noise_std^2)`` drawn from an explicit
:class:`numpy.random.Generator`.

A truncating counter reads the lower edge of the cell the position is in, half a step below a rounding
sensor's reading on average.  :func:`servoid.identify` reads such a record at its cells' centres
(:meth:`SensorConfig.centred`): the position and the reference moved up by half a step, so that the PD law
the plant ran, ``kp (r - y)``, is unchanged, and the sensor is then a rounding one whose grid is offset by
half a step.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..validators import SQUARE_LIMIT
from .kernels import measure, measure_floor

__all__ = ["grid_mismatch", "position_scale_fix", "position_unit", "step_multiple", "DEGREES_TOLERANCE", "SensorConfig",
           "Sensor", "quantize", "QUANTIZERS"]

#: ``[sensor] quantizer``: "round" (to the nearest count) or "floor" (a counter that truncates).
QUANTIZERS = ("round", "floor")


def quantize(x, step: float, *, cell: float = 0.0, shift: float = 0.0):
    """``step * rint((x - cell) / step) + shift`` (half to even; identity for ``step == 0``): the kernel's
    quantizer (``cell = shift = 0``: the nearest multiple of ``step``; :attr:`SensorConfig.kernel_offsets`)."""
    if step == 0.0:
        return x
    return step * np.rint((np.asarray(x, dtype=float) - cell) / step) + shift


@dataclass(frozen=True)
class SensorConfig:
    """Encoder and noise settings.

    Parameters
    ----------
    resolution : float
        Quantization step in position units; 0 = ideal.
    encoder_ppr : int
        Pulses per revolution, a step of ``2 pi / ppr`` rad; 0 = not given.
        Give at most one of ``resolution`` and ``encoder_ppr``.
    noise_std : float
        Standard deviation of additive Gaussian noise (position units).
    seed : int
        Seed of the noise generator.
    quantizer : {"round", "floor"}
        How a count is read: rounded to the nearest (default) or truncated, as an incremental counter does.
    phase : float
        The grid's offset: the readings are ``k step + phase`` (a zero that is not a count boundary).  Default 0.
    """

    resolution: float = 0.0
    encoder_ppr: int = 0
    noise_std: float = 0.0
    seed: int = 0
    quantizer: str = "round"
    phase: float = 0.0

    def __post_init__(self):
        r, ppr, s = self.resolution, self.encoder_ppr, self.noise_std
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (math.isfinite(r) and r >= 0):
            raise ConfigError("sensor.resolution", r, "give the quantization step (>= 0, 0 = ideal)")
        if isinstance(ppr, bool) or not isinstance(ppr, int) or ppr < 0:
            raise ConfigError("sensor.encoder_ppr", ppr, "give a whole number of counts per revolution after "
                                                     "quadrature (>= 0, 0 = ideal; 4096 for an encoder of 1024 lines)")
        if r > 0 and ppr > 0:
            raise ConfigError("sensor", {"resolution": r, "encoder_ppr": ppr}, "give either resolution or encoder_ppr, not both")
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s >= 0):
            raise ConfigError("sensor.noise_std", s, "give a standard deviation >= 0")
        for key, v in (("resolution", r), ("noise_std", s)):
            # noise_std = 1e308 ended identify in OverflowError: (34, 'Numerical result out of range'), a traceback
            if v > SQUARE_LIMIT:
                raise ConfigError(f"sensor.{key}", v, f"is beyond {SQUARE_LIMIT:g}, where its square (the sensor's "
                                                      "variance) overflows double precision; give it in position units")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("sensor.seed", self.seed, "give a non-negative integer seed")
        if self.quantizer not in QUANTIZERS:
            raise ConfigError("sensor.quantizer", self.quantizer,
                              f"use one of {list(QUANTIZERS)} ('floor' for a counter that truncates)")
        ph = self.phase
        if isinstance(ph, bool) or not isinstance(ph, (int, float)) or not math.isfinite(ph):
            raise ConfigError("sensor.phase", ph, "give the grid's offset as a finite number (position units)")
        if abs(ph) > SQUARE_LIMIT:
            # 1e308 made simulate say the loop diverged and to choose stabilising gains
            raise ConfigError("sensor.phase", ph, f"is beyond +/-{SQUARE_LIMIT:g}, where the readings k step + phase "
                                                  "leave double precision; give the grid's offset in position units "
                                                  "(only its remainder modulo the step matters)")
        object.__setattr__(self, "resolution", float(r))
        object.__setattr__(self, "noise_std", float(s))
        object.__setattr__(self, "phase", float(ph))

    @property
    def step(self) -> float:
        """Quantization step actually applied."""
        if self.encoder_ppr:
            return 2.0 * math.pi / self.encoder_ppr
        return self.resolution

    @property
    def kernel_offsets(self) -> tuple[float, float]:
        """``(cell, shift)`` of the simulation kernel's quantizer ``step * q((x - cell) / step) + shift``, ``q`` the
        rounding (``rint``) or, where :attr:`truncates`, ``floor``: ``(phase, phase)``; ``(0, 0)`` for an ideal
        sensor."""
        if not self.step > 0:
            return 0.0, 0.0
        return self.phase, self.phase

    @property
    def truncates(self) -> bool:
        """Whether the readings truncate (``quantizer = "floor"`` on a sensor with a step): the kernel's ``floor``."""
        return self.quantizer == "floor" and self.step > 0

    @property
    def centre_shift(self) -> float:
        """What :meth:`centred` adds to a record's position and reference: half a step for a truncating counter,
        else 0."""
        return 0.5 * self.step if self.quantizer == "floor" and self.step > 0 else 0.0

    def centred(self) -> "SensorConfig":
        """The rounding sensor that reads a truncating counter's record moved up by :attr:`centre_shift`
        (each reading at its cell's centre): its grid's offset is ``phase + step / 2``.  Itself for a rounding
        sensor."""
        if self.centre_shift == 0.0:
            return self
        return dataclasses.replace(self, quantizer="round", phase=self.phase + self.centre_shift)


class Sensor:
    """Measures one sample at a time: ``measure(x) -> q(x) + n``."""

    def __init__(self, config: SensorConfig, rng: np.random.Generator | None = None):
        self.config = config
        self.step = config.step
        self.rng = rng if rng is not None else np.random.default_rng(config.seed)

    def measure(self, x: float) -> float:
        cell, shift = self.config.kernel_offsets
        read = measure_floor if self.config.truncates else measure
        return float(read(x - cell, self.step, self.config.noise_std, self.rng) + shift)


#: Position changes within this relative distance of 180/pi configured steps are a position logged in degrees.
DEGREES_TOLERANCE = 0.005


def _steps(position, step: float, noise_std: float):
    """The record's nonzero position changes (absolute), or None where the grid cannot be checked (no step, a
    noisy configured sensor, fewer than ten changes)."""
    if not step > 0 or noise_std > 0:
        return None
    d = np.abs(np.diff(np.asarray(position, dtype=float)))
    d = d[np.isfinite(d) & (d > 0)]
    return d if d.size >= 10 else None


def _whole_share(r) -> float:
    """The share of ``r`` that is not within 1e-3 of a whole number."""
    return float(np.mean(np.abs(r - np.rint(r)) > 1e-3))


def position_unit(position, step: float, noise_std: float = 0.0, *, position_scale: float = 1.0):
    """``(scale, why, how)``: the ``[log] position_scale`` that puts a record read in other units on the configured
    sensor's grid, or None.

    Two cases are recognised, where the changes are not whole multiples of ``step``: a position logged in
    degrees against a step in radians (the smallest change within :data:`DEGREES_TOLERANCE` of 180/pi steps, or
    every change a whole multiple of 180/pi steps: the scale is the present one times pi/180), and raw encoder
    counts (every change a whole multiple of the present ``position_scale`` while one such count is more than two
    configured steps: the scale is ``step`` itself, ``2 pi / encoder_ppr``, one step per count).

    Parameters
    ----------
    position : array_like
        The measured position, as read (after ``position_scale``).
    step, noise_std : float
        The configured sensor's quantization step and noise (a noisy sensor is not checked).
    position_scale : float
        The ``[log] position_scale`` the position was read with.
    """
    d = _steps(position, step, noise_std)
    if d is None:
        return None
    r = d / step
    if _whole_share(r) <= 0.01:
        return None
    degree = 180.0 / math.pi
    if abs(float(d.min()) / step / degree - 1.0) <= DEGREES_TOLERANCE or _whole_share(r / degree) <= 0.01:
        of = "pi/180" if position_scale == 1.0 else f"the present {position_scale:.17g} times pi/180"
        return (position_scale * math.pi / 180.0,
                "the position looks logged in degrees (its changes are whole multiples of 180/pi steps)", of)
    ps = abs(float(position_scale))
    if step < 0.5 * ps and float(d.min()) > 0.5 * ps and _whole_share(d / ps) <= 0.01:
        unit = "whole numbers" if ps == 1.0 else f"whole multiples of the present position_scale {ps:.6g}"
        ppr = 2.0 * math.pi / step
        per = f"2*pi/{round(ppr)}" if abs(ppr - round(ppr)) < 1e-6 * ppr else f"{step:.6g}"
        return (math.copysign(step, position_scale),
                f"the position looks logged in raw encoder counts, not radians (its changes are {unit}, each "
                f"{ps / step:.4g} configured steps)", f"{per}: the configured sensor step per count")
    return None


#: The share of a record's position changes that must be whole multiples of ``k`` configured steps for the sensor to
#: look ``k`` times coarser than configured (:func:`step_multiple`), and the fewest changes that are checked.
COARSE_SHARE = 0.99
COARSE_MIN_CHANGES = 30
#: The largest multiple :func:`step_multiple` looks for.
COARSE_MAX_MULTIPLE = 1024


def step_multiple(position, step: float, noise_std: float = 0.0) -> int:
    """``k``: the largest whole number ``k > 1`` such that (nearly) every position change of a record that sits on
    the configured grid is a whole multiple of ``k`` steps (the sensor is ``k`` times coarser than configured:
    ``encoder_ppr`` four times the encoder's counts), or 1.

    At least :data:`COARSE_SHARE` of at least :data:`COARSE_MIN_CHANGES` changes must be multiples of ``k``; a
    noisy configured sensor, or changes not on the grid (:func:`grid_mismatch`'s other case), give 1.

    Parameters
    ----------
    position : array_like
        The measured position, as read.
    step, noise_std : float
        The configured sensor's quantization step and noise.
    """
    d = _steps(position, step, noise_std)
    if d is None or d.size < COARSE_MIN_CHANGES or _whole_share(d / step) > 0.01:
        return 1
    n = np.rint(d / step).astype(np.int64)
    n = n[n > 0]
    if n.size < COARSE_MIN_CHANGES:
        return 1
    # a multiple of most changes divides the smaller ones; only k up to the 1 % quantile's change can hold
    top = int(min(np.quantile(n, 1.0 - COARSE_SHARE), COARSE_MAX_MULTIPLE))
    for k in range(top, 1, -1):
        if np.mean(n % k == 0) >= COARSE_SHARE:
            return k
    return 1


def position_scale_fix(scale: float, why: str, in_memory: bool) -> str:
    """The fix of a position read in other units: ``[log] position_scale`` for a file, the Log's columns scaled for a
    Log built from arrays (``[log]`` reads files only: set there, it changed nothing and the warning came back)."""
    if in_memory:
        return (f"multiply the Log's position by {scale!r} ({why}), and its reference and reference velocity "
                "likewise where they are in the position's unit (a Log built from arrays is not scaled by [log])")
    return f"set [log] position_scale = {scale!r} ({why}), which converts the reference and the velocity columns too"


#: The largest ratio of a configured step to a finer sensor's that :func:`grid_mismatch` names (a step given per
#: line of a quadrature encoder is 4 counts; a ratio beyond this is more likely a position in other units).
FINER_LIMIT = 16


def grid_mismatch(position, step: float, noise_std: float = 0.0, *, position_scale: float = 1.0,
                  encoder_ppr: int = 0, in_memory: bool = False) -> str | None:
    """A warning when a record's positions do not sit on the configured sensor's grid, or None.

    With a noise-free quantizing sensor every change of the measured position is a whole multiple of the
    step (whatever the grid's offset).  An estimator that rounds its model to that grid (the proposed
    method's shadow, the batch LS's second pass) is only right when the step is the sensor's: a step
    given as the encoder's lines instead of its counts after quadrature is four times too coarse.
    Nothing is checked when the configured sensor adds noise (a simulated record) or there are fewer than
    ten changes.  A position logged in degrees against a step in radians, or in raw encoder counts against a
    step in radians (:func:`position_unit`), is named as such, with the ``[log] position_scale`` that
    converts it.

    Parameters
    ----------
    position : array_like
        The measured position, as read (after ``[log] position_scale``).
    step : float
        The configured quantization step (0: nothing to check).
    noise_std : float
        The configured sensor's noise.
    position_scale : float
        The ``[log] position_scale`` the position was read with.
    encoder_ppr : int
        The configured ``[sensor] encoder_ppr`` where ``step`` is its ``2 pi / encoder_ppr`` (0: a ``resolution``),
        for the fix of a sensor that is coarser than configured.
    in_memory : bool
        The record is a Log built from arrays, which ``[log]`` does not scale: the fix scales its columns.

    Notes
    -----
    A configured step finer than the sensor's (``encoder_ppr = 4096`` on a 1024-count encoder) puts every change on
    the grid: it is recognised by the changes being (nearly) all whole multiples of ``k > 1`` steps
    (:func:`step_multiple`), and the warning names ``encoder_ppr = ppr / k`` (or ``resolution = k step``).  A
    configured step ``k`` (2 to :data:`FINER_LIMIT`) times coarser than the sensor's (``encoder_ppr = 1024``, a
    quadrature encoder's lines, for its 4096 counts) is recognised by every change being a whole multiple of
    ``step / k``, and named ``encoder_ppr = k ppr`` (or ``resolution = step / k``).
    """
    d = _steps(position, step, noise_std)
    if d is None:
        return None
    off = _whole_share(d / step)
    if off <= 0.01:
        k = step_multiple(position, step, noise_std)
        if k == 1:
            return None
        n = np.rint(d / step)
        share = float(np.mean(n % k == 0))
        if encoder_ppr and encoder_ppr % k == 0:
            fix = f"set [sensor] encoder_ppr = {encoder_ppr // k} ({encoder_ppr} / {k}, the counts after quadrature)"
        elif encoder_ppr:
            fix = f"set [sensor] encoder_ppr to the sensor's counts (about {encoder_ppr / k:.6g} = {encoder_ppr} / {k})"
        else:
            fix = f"set [sensor] resolution = {k * step:.10g} ({k} x {step:.6g})"
        return (f"sensor: {100 * share:.0f} % of the position changes are whole multiples of {k} configured "
                f"quantization steps {step:.6g} (the smallest change is {float(d.min()):.6g}, "
                f"{float(d.min()) / step:.3g} steps): the sensor looks {k} times coarser than configured, so the "
                f"model's rounding to the configured grid (the proposed method's shadow, the batch LS's second pass, "
                f"the twins' sensor) is too fine and the estimates are biased; {fix}")
    small = float(d.min())
    message = (f"sensor: {100 * off:.0f} % of the position changes are not whole multiples of the configured "
               f"quantization step {step:.6g} (the smallest change is {small:.6g}, {small / step:.3g} steps), so "
               "the model's rounding to that grid is wrong; ")
    unit = position_unit(position, step, noise_std, position_scale=position_scale)
    if unit is not None:
        return message + f"{unit[1]}: " + position_scale_fix(unit[0], unit[2], in_memory)
    # the step k times coarser than the sensor's: every change a whole multiple of step / k (a quadrature encoder's
    # lines given as encoder_ppr, 1024 for its 4096 counts, k = 4); it was told to set encoder_ppr "to the sensor's
    # counts" without the number
    k = next((k for k in range(2, FINER_LIMIT + 1) if _whole_share(d * k / step) <= 0.01), None)
    # ... and the sensor's step is step / k itself, not a multiple of it (changes of 2 steps on a configured 3 are on
    # a 3/3 grid, but the sensor's is 2 steps: not a whole fraction of the configured one, so not named)
    if k is not None and int(np.gcd.reduce(np.rint(d * k / step).astype(np.int64))) == 1:
        if encoder_ppr:
            fix = (f"set [sensor] encoder_ppr = {encoder_ppr * k} ({k} x {encoder_ppr}, the counts per revolution "
                   "after quadrature" + (", four times a quadrature encoder's lines)" if k == 4 else ")"))
        else:
            ppr = 2 * math.pi * k / step        # a resolution of 2 pi / N: its encoder_ppr too
            fix = (f"set [sensor] resolution = {step / k:.10g} ({step:.6g} / {k})"
                   + (f" or encoder_ppr = {round(ppr)}" if abs(ppr - round(ppr)) < 1e-6 else ""))
        return message + (f"every change is a whole multiple of 1/{k} of it: the sensor looks {k} times finer than "
                          f"configured; {fix}")
    return message + ("set [sensor] resolution or encoder_ppr to the sensor's counts (after quadrature); if the "
                      "sensor adds noise to its counts (an interpolated or analogue encoder, a filtered position), set "
                      "[sensor] noise_std to that noise's standard deviation instead (the grid is then not checked, "
                      "and the twins add the noise); or quantum = 0 in [identifier.proposed-corrected] / "
                      "[identifier.batch-ls]")
