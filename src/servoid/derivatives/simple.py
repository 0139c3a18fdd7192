r"""Simple differentiators: the dirty derivative (on-line) and central differences (off-line).

Dirty derivative
----------------
The point of comparison of the paper: a first-order low-pass in series with a
differentiation, applied once for the velocity and once more for the
acceleration,

.. math::

    V(s) = \frac{s}{\tau s + 1} X(s), \qquad
    A(s) = \frac{s}{\tau s + 1} V(s) = \frac{s^2}{(\tau s + 1)^2} X(s).      \quad (1)

**Discretisation (Tustin).** With :math:`s \to \frac{2}{h}\frac{1 - z^{-1}}{1 + z^{-1}}`
(:math:`h` the sample time) each factor becomes

.. math::

    v_k = c\,v_{k-1} + g\,(x_k - x_{k-1}), \qquad
    c = \frac{2\tau - h}{2\tau + h}, \quad g = \frac{2}{2\tau + h},          \quad (2)

and the acceleration is (2) applied to :math:`v`. The bilinear map is
frequency-warped but phase-exact at low frequency: the Taylor expansions of
the discrete responses in :math:`j\omega` agree with those of (1) up to the
orders that matter below, so:

* the velocity is exact for a *quadratic* position at the delayed instant
  :math:`t - \tau`: :math:`\hat v = \dot x - \tau \ddot x = \dot x(t - \tau)`;
* the acceleration is exact for a *cubic* position at :math:`t - 2\tau`:
  :math:`\hat a = \ddot x - 2\tau \dddot x = \ddot x(t - 2\tau)`;

both in steady state, once the start transient (which decays like
:math:`c^k \approx e^{-t/\tau}`) has died out. The low-frequency group delays
are therefore exactly :math:`\tau` for :math:`\hat v` and :math:`2\tau` for
:math:`\hat a`: :attr:`DirtyDerivative.delay` is the *velocity's* delay
:math:`\tau`, :attr:`DirtyDerivative.acceleration_delay` is :math:`2\tau`.

(The ramp-invariant discretisation, exact for the piecewise-linear interpolant
of the samples, is not used: its velocity delay is
:math:`\tfrac{h}{2}\coth\tfrac{h}{2\tau} = \tau + h^2/(12\tau) + \dots` and its
acceleration has a DC gain :math:`(h/2\tau)^2/\sinh^2(h/2\tau) \ne 1`.)

The first sample only initialises the filter, at rest (:math:`x_{-1} = x_0`,
:math:`v = a = 0`); it is returned as NaN (``valid_after = 1``).

Central differences
-------------------
An off-line (non-causal) reference: optionally a zero-phase Butterworth
low-pass of the whole record (:func:`~servoid.derivatives.offline.zero_phase_lowpass`),
then :math:`\hat v_k = (x_{k+1} - x_{k-1})/(2h)` and
:math:`\hat a_k = (\hat v_{k+1} - \hat v_{k-1})/(2h) = (x_{k+2} - 2x_k + x_{k-2})/(4h^2)`
(:func:`~servoid.derivatives.offline.central_difference`, applied twice). No
delay; exact for quadratics (velocity) and cubics (acceleration) without the
low-pass. The samples that need one-sided differences (1 at each end for
:math:`\hat v`, 2 for :math:`\hat a`) are returned as NaN.
"""

from __future__ import annotations

import math

import numpy as np

from servoid.derivatives.base import Differentiator, position_record
from servoid.derivatives.fir_kernels import dirty_step
from servoid.derivatives.offline import central_difference, zero_phase_lowpass
from servoid.errors import ServoidError
from servoid.validators import is_real, seconds, whole

__all__ = ["DirtyDerivative", "CentralDifference", "dirty_coefficients", "MEMORY_FRACTION"]

#: :attr:`DirtyDerivative.memory` ends where its step responses stay below this fraction of their peak (1 %, as the
#: state-variable filter's settling time).
MEMORY_FRACTION = 0.01
#: Samples of the step responses evaluated at once by :attr:`DirtyDerivative.memory`.
_MEMORY_BLOCK = 1 << 16


def dirty_coefficients(tau_samples):
    r"""Pole :math:`c` and gain :math:`g` of (2) for :math:`\tau` in samples (``h = 1``)."""
    t2 = 2.0 * float(tau_samples)
    # (2): c = (2 tau - h) / (2 tau + h), g = 2 / (2 tau + h)
    return (t2 - 1.0) / (t2 + 1.0), 2.0 / (t2 + 1.0)


class DirtyDerivative(Differentiator):
    r"""Dirty derivative :math:`s/(\tau s + 1)`, applied once (velocity) and twice (acceleration).

    Parameters
    ----------
    tau : float
        Filter time constant in seconds, at least half the sample time (where the pole :math:`c` of (2) is 0: a
        plain backward difference). Cut-off :math:`1/(2\pi\tau)` Hz.
    sample_time : float
        Sample period in seconds.

    Notes
    -----
    Tustin discretisation, eq. (2) of the module notes. :attr:`delay` is the
    velocity's low-frequency group delay :math:`\tau`; the acceleration lags
    by :attr:`acceleration_delay` :math:`= 2\tau`. White position noise of
    standard deviation :math:`\sigma` gives estimates of standard deviation
    ``sigma * noise_gain``.

    Examples
    --------
    >>> import numpy as np
    >>> d = DirtyDerivative(tau=0.01, sample_time=1e-3)
    >>> t = np.arange(1000) * 1e-3
    >>> v, a = d.run(t**2 / 2)
    >>> bool(abs(v[-1] - (t[-1] - 0.01)) < 1e-9 and abs(a[-1] - 1.0) < 1e-9)
    True
    """

    def __init__(self, *, tau: float, sample_time: float):
        self._set_sample_time(sample_time)
        self._tau = seconds("tau", tau)
        self._pole, self._gain = dirty_coefficients(self._tau / self._sample_time)
        if self._pole < 0.0:
            half = 0.5 * self._sample_time
            raise ServoidError(
                f"tau = {tau!r}: shorter than half the sample time ({half:.6g} s), where the Tustin pole "
                f"(2 tau - h)/(2 tau + h) = {self._pole:.3g} is negative: the estimates ring at the Nyquist frequency, "
                f"with more noise than at tau = h/2 (a plain backward difference, delay h/2); use tau >= {half:.6g} s")
        self._state = np.zeros(4)
        self._k = 0
        self.reset()

    def __repr__(self):
        return f"DirtyDerivative(tau={self._tau!r}, sample_time={self._sample_time!r})"

    @property
    def tau(self) -> float:
        """Time constant (seconds)."""
        return self._tau

    @property
    def coefficients(self) -> tuple[float, float]:
        """``(c, g)`` of (2), sample units."""
        return self._pole, self._gain

    @property
    def delay(self) -> float:
        r"""Velocity delay :math:`\tau` (seconds); see :attr:`acceleration_delay`."""
        return self._tau

    @property
    def acceleration_delay(self) -> float:
        r"""Acceleration delay :math:`2\tau` (seconds)."""
        return 2.0 * self._tau

    @property
    def valid_after(self) -> int:
        """1: the first sample only initialises the filter."""
        return 1

    @property
    def memory(self) -> int:
        """Samples a corrupted position reaches: until the step responses of (2), velocity and acceleration, have
        fallen below :data:`MEMORY_FRACTION` of their largest magnitude for good (a position that jumps, a held
        value when the samples resume; an IIR filter forgets only gradually: about ``4.6 tau / h`` samples for
        the velocity, ``6.3 tau / h`` for the acceleration)."""
        c, g = self._pole, self._gain
        # step responses of (2) in closed form: s_v[k] = g c^k, s_a[k] = g^2 (c^k + (c - 1) k c^(k-1)); c^k and
        # k c^k are far below 1 % within 40 time constants.  Two passes over blocks of k (the largest magnitude,
        # then the last sample above the fraction of it): the cost grows as tau / h, the storage does not.
        n = int(math.ceil(40.0 / max(-math.log(abs(c)), 1e-12))) + 4 if c != 0.0 else 4

        def steps(lo):
            k = np.arange(lo, min(lo + _MEMORY_BLOCK, n), dtype=float)
            ck = np.power(c, k)
            ck1 = np.power(c, np.maximum(k - 1.0, 0.0))
            return k, (np.abs(g * ck), np.abs(g * g * (ck + (c - 1.0) * k * ck1)))

        peak = np.zeros(2)
        for lo in range(0, n, _MEMORY_BLOCK):
            peak = np.maximum(peak, [s.max() for s in steps(lo)[1]])
        reach = 0
        for lo in range(0, n, _MEMORY_BLOCK):
            k, both = steps(lo)
            for s, top in zip(both, peak):
                above = np.flatnonzero(s > MEMORY_FRACTION * top)
                if above.size:
                    reach = max(reach, int(k[above[-1]]) + 1)
        return reach

    @property
    def noise_gain(self) -> tuple[float, float]:
        """Standard deviation of (v, a) per unit standard deviation of white position noise."""
        c, g = self._pole, self._gain
        # impulse response of (2): h_0 = g, h_k = g (c - 1) c^(k-1): sum h^2 = 2 g^2 / (1 + c)
        gv = math.sqrt(2.0 * g * g / (1.0 + c))
        # the acceleration's, h * h: h_0 = g^2, h_k = g^2 (c - 1) (2 c^(k-1) + (k - 1)(c - 1) c^(k-2)); summed in
        # closed form, sum h^2 = g^4 (1 + (1 - c)(5 + 4 c + c^2) / (1 + c)^3)  (a truncated convolution of the two
        # responses cost O((tau/h)^2): 40 s at tau = 5 s, 1 kHz)
        ga = g * g * math.sqrt(1.0 + (1.0 - c) * (5.0 + 4.0 * c + c * c) / (1.0 + c) ** 3)
        return gv * self._inv_dt, ga * self._inv_dt2

    def reset(self) -> None:
        """Forget every sample seen so far."""
        self._state[:] = 0.0
        self._k = 0

    def update(self, position: float) -> tuple[float, float]:
        """Consume one position sample; return (velocity at ``t - tau``, acceleration at ``t - 2 tau``).

        Raises
        ------
        ServoidError
            If ``position`` is not finite (a NaN would poison the filter state forever).
        """
        x = self._finite(position)
        v, a = dirty_step(self._state, x, self._pole, self._gain)
        self._k += 1
        return v * self._inv_dt, a * self._inv_dt2


class CentralDifference(Differentiator):
    r"""Off-line central differences of the (optionally zero-phase low-passed) position.

    Parameters
    ----------
    sample_time : float
        Sample period in seconds.
    lowpass_hz : float or None, optional
        Cut-off (Hz) of a zero-phase Butterworth low-pass applied to the whole
        record first; ``None`` (default): no filtering.
    lowpass_order : int, optional
        Butterworth order (default 4; applied forward and backward).

    Notes
    -----
    Non-causal: only :meth:`run` works (it needs the whole record), and
    :meth:`update` raises. :attr:`delay` is 0. The first and last sample of
    :math:`\hat v` and the first and last two of :math:`\hat a` are NaN.
    """

    def __init__(self, *, sample_time: float, lowpass_hz: float | None = None, lowpass_order: int = 4):
        self._set_sample_time(sample_time)
        nyquist = 0.5 / self._sample_time
        if lowpass_hz is not None:
            if not is_real(lowpass_hz) or not math.isfinite(lowpass_hz) or not 0.0 < lowpass_hz < nyquist:
                raise ServoidError(f"lowpass_hz = {lowpass_hz!r}: give a cut-off in Hz between 0 and the "
                                   f"Nyquist frequency {nyquist:g} Hz, or None for no filtering")
            lowpass_hz = float(lowpass_hz)
        self._lowpass_hz = lowpass_hz
        self._order = whole(lowpass_order, "lowpass_order", 1, "give the Butterworth order as a whole number >= 1 "
                            "(e.g. 4)")

    def __repr__(self):
        return (f"CentralDifference(sample_time={self._sample_time!r}, lowpass_hz={self._lowpass_hz!r}, "
                f"lowpass_order={self._order!r})")

    @property
    def lowpass_hz(self) -> float | None:
        return self._lowpass_hz

    @property
    def delay(self) -> float:
        """0.0: zero-phase and centred."""
        return 0.0

    @property
    def valid_after(self) -> int:
        """2: the first two accelerations (one velocity) need one-sided differences and are NaN."""
        return 2

    def reset(self) -> None:
        """Nothing to forget: the differentiator has no state."""

    def update(self, position: float) -> tuple[float, float]:
        """Not available: central differences need future samples.

        Raises
        ------
        ServoidError
            Always.
        """
        raise ServoidError(
            "CentralDifference.update: central differences are off-line (non-causal, they need the "
            "next samples and, with lowpass_hz, the whole record); call run(positions) on the whole "
            "record, or use an on-line differentiator (JacobiDifferentiator, DirtyDerivative, "
            "AlgebraicDifferentiator)"
        )

    def run(self, positions) -> tuple[np.ndarray, np.ndarray]:
        """Differentiate a whole record (off-line).

        Parameters
        ----------
        positions : array_like, shape (n,), n >= 5
            Uniformly sampled positions; with ``lowpass_hz``, more than ``3 * lowpass_order`` of them (the
            zero-phase filter's padding at each end).

        Returns
        -------
        velocity, acceleration : ndarray, shape (n,)
            NaN where one-sided differences would be needed.
        """
        x = position_record(positions)
        if x.shape[0] < 5:
            raise ServoidError(f"positions: has shape {x.shape}; pass a 1-D array of at least 5 samples")
        if not np.all(np.isfinite(x)):
            i = int(np.flatnonzero(~np.isfinite(x))[0])
            raise ServoidError(f"positions: sample {i} is {x[i]!r}; remove or interpolate invalid samples "
                               "before differentiating")
        if self._lowpass_hz is not None:
            pad = 3 * self._order                  # sosfiltfilt_matlab's padding: 3 * the Butterworth order
            if x.shape[0] <= pad:
                raise ServoidError(f"positions: has {x.shape[0]} samples, but the zero-phase low-pass (lowpass_order = "
                                   f"{self._order}) pads {pad} samples at each end and needs more than {pad}; pass "
                                   "a longer record, a lower lowpass_order, or lowpass_hz=None")
            x = zero_phase_lowpass(x, self._lowpass_hz, 1.0 / self._sample_time, self._order, form="sos")
        v = central_difference(x, self._sample_time)
        a = central_difference(v, self._sample_time)
        v[[0, -1]] = np.nan
        a[[0, 1, -2, -1]] = np.nan
        return v, a
