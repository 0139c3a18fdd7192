"""Reference signals ``x_d(t)`` and their derivatives.

The paper's references (57): ``x_d0 = 1`` rad and ``x_di = sum_{j<=i} m_j sin(w_j t)``
with ``m = (1.2, 2, 0.5, 0.5)`` and ``w = (1, 2, 2.5, 3)`` rad/s, available as presets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["Reference", "ConstantReference", "SinesReference", "SampledReference", "paper_reference", "PAPER_AMPLITUDES",
           "PAPER_FREQUENCIES"]

#: (57): amplitudes m_j (rad) and frequencies w_j (rad/s).
PAPER_AMPLITUDES = (1.2, 2.0, 0.5, 0.5)
PAPER_FREQUENCIES = (1.0, 2.0, 2.5, 3.0)


class Reference:
    """A reference: ``value(t)`` and ``velocity(t)`` work on scalars and arrays."""

    def value(self, t):  # pragma: no cover - interface
        raise NotImplementedError

    def velocity(self, t):  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def sines(self) -> int:
        return 0


@dataclass(frozen=True)
class ConstantReference(Reference):
    """``x_d(t) = value``."""

    value_: float

    def value(self, t):
        return self.value_ + 0.0 * np.asarray(t, dtype=float)

    def velocity(self, t):
        return 0.0 * np.asarray(t, dtype=float)


@dataclass(frozen=True)
class SinesReference(Reference):
    """``x_d(t) = offset + sum_j m_j sin(w_j t)``."""

    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]
    offset: float = 0.0

    def __post_init__(self):
        a, w = tuple(map(float, self.amplitudes)), tuple(map(float, self.frequencies))
        if len(a) != len(w) or not a:
            raise ConfigError(
                "reference.amplitudes", list(a),
                f"give as many amplitudes as frequencies (got {len(a)} and {len(w)}), at least one",
            )
        if not all(math.isfinite(v) for v in a + w + (float(self.offset),)):
            raise ConfigError("reference", {"amplitudes": a, "frequencies": w}, "all values must be finite")
        if any(f < 0 for f in w):
            raise ConfigError("reference.frequencies", list(w), "frequencies are in rad/s and must be >= 0")
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "frequencies", w)
        object.__setattr__(self, "offset", float(self.offset))

    def value(self, t):
        t = np.asarray(t, dtype=float)
        out = self.offset + 0.0 * t
        for m, w in zip(self.amplitudes, self.frequencies):
            out = out + m * np.sin(w * t)
        return out

    def velocity(self, t):
        t = np.asarray(t, dtype=float)
        out = 0.0 * t
        for m, w in zip(self.amplitudes, self.frequencies):
            out = out + m * w * np.cos(w * t)
        return out

    @property
    def sines(self) -> int:
        return sum(1 for m, w in zip(self.amplitudes, self.frequencies) if m != 0 and w > 0)


def paper_reference(i: int) -> Reference:
    """The paper's reference ``x_di`` of (57), ``i = 0..4``."""
    if i not in range(5):
        raise ConfigError("reference.preset", f"xd{i}", "use one of xd0, xd1, xd2, xd3, xd4")
    if i == 0:
        return ConstantReference(1.0)
    return SinesReference(PAPER_AMPLITUDES[:i], PAPER_FREQUENCIES[:i])


class SampledReference(Reference):
    """A recorded reference, linearly interpolated between its samples (exact at them).

    ``velocity`` is the recorded reference velocity when given, else zero (for controllers
    that do not feed it forward).
    """

    def __init__(self, t, values, velocities=None):
        self.t = np.asarray(t, dtype=float)
        self.values = np.asarray(values, dtype=float)
        self.velocities = None if velocities is None else np.asarray(velocities, dtype=float)

    def _on_knots(self, t: np.ndarray) -> bool:
        """Whether ``t`` are the recorded samples' own times, each within 1 % of a step of its knot: a replay of the
        record (``t0 + k h`` against an epoch clock's stamps, rounded to 2.4e-7 s at 1.7e9 s, interpolated a
        reference the record never had, and its twins' spread grew 1.7-2.3 times)."""
        if t.shape != self.t.shape or t.size < 2:
            return False
        step = (self.t[-1] - self.t[0]) / (t.size - 1)
        return bool(step > 0 and np.all(np.abs(t - self.t) <= 0.01 * step))

    def value(self, t):
        t = np.asarray(t, dtype=float)
        # at the record's own samples, the recorded values themselves (np.interp returns them where t is the knots
        # to the last bit)
        return self.values.copy() if self._on_knots(t) else np.interp(t, self.t, self.values)

    def velocity(self, t):
        t = np.asarray(t, dtype=float)
        if self.velocities is None:
            return 0.0 * t
        return self.velocities.copy() if self._on_knots(t) else np.interp(t, self.t, self.velocities)
