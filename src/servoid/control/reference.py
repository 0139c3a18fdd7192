"""Reference signals ``x_d(t)`` and their derivatives.

The paper's references (57): ``x_d0 = 1`` rad and ``x_di = sum_{j<=i} m_j sin(w_j t)``
with ``m = (1.2, 2, 0.5, 0.5)`` and ``w = (1, 2, 2.5, 3)`` rad/s, available as presets.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["Reference", "ConstantReference", "SinesReference", "SampledReference", "paper_reference", "PAPER_AMPLITUDES",
           "PAPER_FREQUENCIES", "spectral_lines", "LINE_POWER_SHARE", "LINE_FLOOR", "LINE_BINS_SHARE"]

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


#: The share of a recorded reference's power (its mean removed) that its spectral lines must hold for it to be read as
#: a sum of sines (:func:`spectral_lines`): a sum of sines holds all of it, a set-point move or a ramp far less.
LINE_POWER_SHARE = 0.99

#: A line's smallest amplitude relative to the largest (:func:`spectral_lines`): -60 dB, above the window's sidelobes
#: (-92 dB) and a logged reference's rounding.
LINE_FLOOR = 1e-3

#: The largest share of the spectrum's bins that the lines' main lobes may cover (:func:`spectral_lines`): a sum of
#: ``K`` sines covers ``9 K`` bins, noise all of them.
LINE_BINS_SHARE = 0.25

#: Half-width (bins) of the 4-term Blackman-Harris window's main lobe: the bins a line's power spreads over.
_LOBE = 4


#: :func:`spectral_lines` of the last records seen, by their content: a log's twins (``servoid tune``'s candidates,
#: the uncertainty's) carry its reference, and each identification of one reads its sines again.
_LINES_MEMO: dict = {}
_LINES_MEMO_SIZE = 8


def spectral_lines(t, values):
    """The sines a recorded reference is made of, or None when it is not a sum of sines (:func:`_spectral_lines`;
    remembered for the last records by their content)."""
    t, x = np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(values, dtype=float)
    key = hashlib.blake2b(t.tobytes() + b"|" + x.tobytes(), digest_size=16).digest()
    if key not in _LINES_MEMO:
        if len(_LINES_MEMO) >= _LINES_MEMO_SIZE:
            _LINES_MEMO.pop(next(iter(_LINES_MEMO)))
        _LINES_MEMO[key] = _spectral_lines(t, x)
    return _LINES_MEMO[key]


def _spectral_lines(t, values):
    """The sines a recorded reference is made of, or None when it is not a sum of sines.

    The reference (its mean removed) is windowed with a 4-term Blackman-Harris window (sidelobes below -92 dB) and
    transformed; each local maximum of the amplitude spectrum above :data:`LINE_FLOOR` times the largest is a line,
    its frequency and amplitude interpolated on the log amplitudes of the peak and its neighbours (a parabola:
    within a few hundredths of a bin and a per cent for a sine alone in its lobe).  The lines are
    the reference's sines where their lobes hold at least :data:`LINE_POWER_SHARE` of the power in at most
    :data:`LINE_BINS_SHARE` of the bins, one of them lies
    above the third bin (two periods over the record), there are at most :data:`CHECKED_LINES` of them and sines
    fitted at their frequencies leave at most ``1 - LINE_POWER_SHARE`` of the record's power; otherwise (a step, a
    ramp or a trend, a recorded trajectory without lines such as point-to-point moves or a filtered random command,
    a multisine of more lines than the record resolves, a record shorter than 16 samples) None.  A periodic
    reference that is not a sine (a clipped one, a trapezoid) is its harmonics down to the floor.

    Parameters
    ----------
    t, values : (N,) arrays
        Sample times (evenly spaced) and the reference's values.

    Returns
    -------
    (amplitudes, frequencies) : tuple of float tuples, or None
        Frequencies in rad/s, ascending.
    """
    x = np.asarray(values, dtype=float)
    t = np.asarray(t, dtype=float)
    n = x.size
    if n < 16 or t.size != n or not (np.all(np.isfinite(x)) and np.all(np.isfinite(t))):
        return None
    h = (t[-1] - t[0]) / (n - 1)
    if not h > 0:
        return None
    from scipy.signal import windows    # scipy.signal: imported where used, not at import servoid

    w = windows.blackmanharris(n, sym=False)
    # the windowed mean removed: the windowed record then has no constant part at all (the plain mean leaves the
    # offset of the sines' unfinished periods, which the window turns into a lobe at the lowest bins)
    spec = np.fft.rfft((x - float(np.sum(x * w)) / float(np.sum(w))) * w)
    power = np.abs(spec) ** 2
    power[0] = 0.0
    total = float(power.sum())
    if not total > 0:
        return None
    amp = np.sqrt(power)
    top = float(amp.max())
    inner = amp[1:-1]
    peaks = 1 + np.flatnonzero((inner >= amp[:-2]) & (inner > amp[2:]) & (inner >= LINE_FLOOR * top))
    if peaks.size == 0:
        return None
    lobe = np.zeros(power.size, dtype=bool)
    freqs, amps = [], []
    gain = 0.5 * float(np.sum(w))          # a sine A sin(w t) on a bin's centre peaks at A sum(w) / 2
    for k in peaks:
        lobe[max(k - _LOBE, 1):min(k + _LOBE + 1, power.size)] = True
        # the parabola through the log amplitudes of the peak and its neighbours: the line's frequency between the
        # bins and its amplitude at that frequency (the window's scalloping undone)
        # (not at the first bin, whose neighbour below is the removed mean's)
        a, b, c = (math.log(max(float(amp[j]), 1e-300)) for j in (k - 1, k, k + 1))
        d = a - 2.0 * b + c
        shift = float(np.clip(0.5 * (a - c) / d, -0.5, 0.5)) if d < 0 and k > 1 else 0.0
        freqs.append(2.0 * math.pi * (k + shift) / (n * h))
        amps.append(math.exp(b - 0.25 * (a - c) * shift) / gain)
    if (float(power[lobe].sum()) < LINE_POWER_SHARE * total or np.count_nonzero(lobe) > LINE_BINS_SHARE * lobe.size
            or peaks[-1] <= 2):
        # not lines (the power elsewhere; or everywhere, as noise's, whose every bump is a "line"); or no line the
        # record resolves (a ramp, a trend, a sine of less than two periods alone)
        return None
    if len(freqs) > REFINED_LINES:
        # many lines (a periodic reference's harmonics): the window's, each apart from the others
        lines = tuple(amps), tuple(freqs)
    else:
        lines = _refined_lines(t, x, np.array(freqs), amps)
    if len(lines[1]) > CHECKED_LINES:
        return None
    # the sines must be the record: a smooth trajectory (point-to-point moves, a filtered random command) has its
    # power in the lowest bins, one "line"'s lobe, and bumps above the floor that pass the window's gates; sines
    # fitted at their frequencies leave 55-60 % of such a record, under 1e-4 of a sum of sines'
    tt, xx, _ = _fit_grid(t, x, np.array(lines[1]))
    rest = float(np.sum(_sines_fit(tt, xx, np.array(lines[1]))[1] ** 2))
    if not rest <= (1.0 - LINE_POWER_SHARE) * float(np.sum((xx - xx.mean()) ** 2)):
        return None
    return lines


#: The most window lines :func:`spectral_lines` refines by fitting sines to the record (a sum of a few sines, as
#: an identification's reference is; more are a periodic reference's harmonics, kept as the window gives them), and
#: the most sines the fit separates from them (sines closer than the record's resolution share one lobe).
REFINED_LINES = 8
MAX_LINES = 16

#: The most lines :func:`spectral_lines` reads: their fit is checked against the record, and more (a filtered random
#: command's bumps, 120 on 20 s; a periodic step's harmonics) are not a reference of sines.
CHECKED_LINES = 128

#: Samples the sines are fitted on (the record taken evenly at a stride that keeps its span, so its resolution).
_FIT_SAMPLES = 2000

#: The most fits of sines (the residual's evaluations, the Jacobian's by differences included) :func:`spectral_lines`
#: spends refining the window's lines: a few sines resolved by the record take under 200, a Schroeder-phase multisine
#: of 10 lines 560; one of more lines than the record resolves (20 lines 0.29 rad/s apart over 20 s) took 2900, 3 s,
#: and stops here with the last fit that was a reference's (which the check of the fit against the record refuses).
_FIT_EVALUATIONS = 800


def _fit_grid(t, x, freqs):
    """The record the sines are fitted on: ``(t - t[0], x)`` at a stride that keeps its span (so its resolution),
    about :data:`_FIT_SAMPLES` samples where the lines ``freqs`` stay below half its Nyquist frequency;
    ``(times, values, stride)``."""
    n = x.size
    h = (t[-1] - t[0]) / (n - 1)
    stride = max(1, n // _FIT_SAMPLES)
    while stride > 1 and float(np.max(freqs)) > 0.5 * math.pi / (stride * h):
        stride //= 2
    return t[::stride] - t[0], x[::stride], stride


def _sines_fit(t, x, freqs):
    """The least-squares fit of ``c + sum_i (a_i sin w_i t + b_i cos w_i t)`` at the frequencies ``freqs``:
    ``(coefficients, residual)``."""
    cols = [np.ones_like(t)]
    for w in freqs:
        cols += [np.sin(w * t), np.cos(w * t)]
    A = np.column_stack(cols)
    coef = np.linalg.lstsq(A, x, rcond=None)[0]
    return coef, x - A @ coef


def _refined_lines(t, x, freqs, amps):
    """The window's lines refined by a least-squares fit of sines to the record itself (their frequencies by
    variable projection: the amplitudes and phases linear), and lines hidden in a shared lobe (sines closer than the
    record resolves, which the window shows as one) added one at a time where the fit's residual shows a line above
    :data:`LINE_FLOOR` of the largest: a reference is a computed signal, noise-free, and the fit recovers its sines'
    frequencies far beyond the window's resolution.  Falls back to the window's lines when the fit does not improve
    on them."""
    from scipy.optimize import least_squares

    tt, xx, stride = _fit_grid(t, x, freqs)
    h = (t[-1] - t[0]) / (x.size - 1)
    top = math.pi / (stride * h)
    span = float(tt[-1])
    base = float(np.sum(_sines_fit(tt, xx, freqs)[1] ** 2))
    w = np.clip(freqs, 1e-6, 0.99 * top)
    size = float(np.max(np.abs(xx - xx.mean())))
    best = None
    budget = _FIT_EVALUATIONS
    for _ in range(MAX_LINES):
        # each evaluation of the residual costs w.size more for the Jacobian's differences
        nfev = min(50 * (w.size + 1), budget // (w.size + 1))
        if nfev < 1:
            break
        fit = least_squares(lambda v: _sines_fit(tt, xx, v)[1], w, bounds=(1e-6, top), x_scale=1.0 / span,
                            xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=nfev)
        budget -= fit.nfev + w.size * fit.njev
        coef, res = _sines_fit(tt, xx, fit.x)
        a = np.hypot(coef[1::2], coef[2::2])
        gaps = np.diff(np.sort(fit.x))
        if not (np.all(np.isfinite(a)) and float(a.max()) <= 2.0 * size
                and (gaps.size == 0 or float(gaps.min()) > 0.05 * math.pi / span)):
            # two sines that cancel each other (a pair at one frequency with huge opposite amplitudes): the last
            # fit that was a reference's is kept
            break
        w = fit.x
        best = (a, w)
        if w.size >= MAX_LINES:
            break
        # the residual's largest line: a sine the lobe hid, or nothing left above the floor
        spec = np.abs(np.fft.rfft(res * np.hanning(res.size))) / (0.25 * res.size)
        spec[0] = 0.0
        k = int(np.argmax(spec))
        if not spec[k] > LINE_FLOOR * float(a.max()):
            break
        w = np.append(w, min(max(2.0 * math.pi * k / (res.size * stride * h), 1e-6), 0.99 * top))
    if best is None or not float(np.sum(_sines_fit(tt, xx, best[1])[1] ** 2)) <= base:
        return tuple(amps), tuple(float(f) for f in freqs)
    a, w = best
    keep = a >= LINE_FLOOR * float(a.max())
    order = np.argsort(w[keep])
    return tuple(float(v) for v in a[keep][order]), tuple(float(v) for v in w[keep][order])


class SampledReference(Reference):
    """A recorded reference, linearly interpolated between its samples (exact at them).

    ``velocity`` is the recorded reference velocity when given, else zero (for controllers
    that do not feed it forward).
    """

    def __init__(self, t, values, velocities=None):
        self.t = np.asarray(t, dtype=float)
        self.values = np.asarray(values, dtype=float)
        self.velocities = None if velocities is None else np.asarray(velocities, dtype=float)
        self._lines = False

    def lines(self):
        """The sines the recorded reference is made of (:func:`spectral_lines`), or None; computed once."""
        if self._lines is False:
            self._lines = spectral_lines(self.t, self.values)
        return self._lines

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
