r"""Resetting algebraic differentiator (Miranda-Colorado 2018, eqs. (53)-(56)).

Velocity and acceleration are estimated from the sampled position :math:`x`
by two *resetting algebraic estimators* that are switched so that the output
never comes from an estimator close to its reset.

Continuous-time estimators
--------------------------
With :math:`\tau = t - t_r` the time since the last reset :math:`t_r`,
:math:`\int^{(j)}` the :math:`j`-fold iterated integral from :math:`t_r` to
:math:`t`, and ":math:`\tau^m x`" inside an integral meaning
:math:`(\sigma - t_r)^m x(\sigma)` at the innermost variable:

.. math::

    \hat v(t) = \frac{1}{\tau^6}\Big[-720\!\int^{(5)}\!x
        + 4320\!\int^{(4)}\!\tau x - 5400\!\int^{(3)}\!\tau^2 x
        + 2400\!\int^{(2)}\!\tau^3 x - 450\!\int^{(1)}\!\tau^4 x
        + 30\,\tau^5 x\Big]                                         \quad (53)

.. math::

    \hat a(t) = \frac{1}{\tau^6}\Big[-720\!\int^{(4)}\!x
        + 4320\!\int^{(3)}\!\tau x - 5400\!\int^{(2)}\!\tau^2 x
        + 2400\!\int^{(1)}\!\tau^3 x - 300\,\tau^4 x
        + 24\,\tau^5 \hat v\Big]                                    \quad (54)

**Correction of (54).** The paper prints the third and fourth terms of (54)
as :math:`-5400\int\tau^2 x` and :math:`2400\int\tau^3 x` (both single
integrals). That is dimensionally inconsistent and not exact even for
constants. The corrected orders are :math:`\int^{(2)}` and :math:`\int^{(1)}`
respectively; solving the six exactness conditions (for
:math:`x = 1, s, \dots, s^5`) for the six coefficients with sympy gives the
*unique* solution :math:`(-720, 4320, -5400, 2400, -300, 24)`, i.e. the printed
coefficients are right, only two integration orders were misprinted.

Degrees of exactness (checked symbolically in ``tests/test_derivatives.py``):
(53) reproduces :math:`\dot x` exactly for every polynomial of degree
:math:`\le 5` (not 6). The corrected (54) reproduces :math:`\ddot x` exactly
for every polynomial of degree :math:`\le 5` (not 6), both with the exact
velocity and with :math:`\hat v` from (53). Both annihilate constants.

Kernel / moment form
--------------------
With the Cauchy formula
:math:`\int^{(n)} h = \frac{1}{(n-1)!}\int_{t_r}^t (t-\sigma)^{n-1} h(\sigma)\,
d\sigma`, :math:`s = \sigma - t_r \in [0, \tau]` and the moments
:math:`M_j(\tau) = \int_0^\tau s^j x(t_r + s)\,ds`:

.. math::

    \hat v = \frac{1}{\tau}\Big[\sum_{j=0}^{4} k_j \mu_j + 30\,x(t)\Big],
    \qquad
    \hat a = \frac{1}{\tau^2}\Big[\sum_{j=0}^{3} l_j \mu_j - 300\,x(t)
        + 24\,\tau\,\hat v\Big],
    \qquad \mu_j = \frac{M_j}{\tau^{j+1}},

with :math:`k = (-30, 840, -5040, 10080, -6300)` (:data:`KERNEL_V`) and
:math:`l = (-120, 2520, -10080, 10080)` (:data:`KERNEL_A`). Each resetting
estimator therefore needs five running moments only.

Discretisation
--------------
Time is measured in samples inside the per-sample functions (``s`` integer at
sample instants, ``dt = 1``); the estimates are rescaled by ``1/dt`` and
``1/dt**2`` at the end. Over the newest interval :math:`[n-1, n]` the signal
is replaced by the degree-5 Lagrange polynomial :math:`p` through the six
newest samples :math:`x_k, \dots, x_{k-5}` (causal stencil, nodes
:math:`u = 0, -1, \dots, -5`) and :math:`s^j p(s)` is integrated exactly:

.. math::

    \Delta M_j = \sum_{m=0}^{j}\binom{j}{m}(n-1)^{j-m} q_m, \qquad
    q_m = \int_0^1 u'^m p\,du' = \sum_{i=0}^{5} W_{m,i}\,x_{k-i},

with the constant matrix :math:`W` (:data:`INTERPOLATION_WEIGHTS`). A
polynomial of degree :math:`\le 5` equals its interpolant, so its moments --
and hence the estimates -- are exact after sampling, up to rounding. For a
smooth signal the discretisation error is :math:`O(dt^6)`.

The position at the reset instant, :math:`x_r = x(t_r)`, is subtracted from
every sample before it enters the moments *and* the boundary terms. Because
(53) and (54) annihilate constants, :math:`\hat v[x - x_r] = \hat v[x]` and
:math:`\hat a[x - x_r] = \hat a[x]`; the boundary terms must then use
:math:`x(t) - x_r` as well (adding :math:`x_r` back into the boundary term
alone would add :math:`30 x_r/\tau` to :math:`\hat v`). This removes the
cancellation of large position offsets.

The two estimators share each interval's integrals: they are taken once about
the newest sample, :math:`q_m = \sum_{i\ge1} W_{m,i}(x_{k-i} - x_k)`, and each
estimator adds :math:`(x_k - x_r)\,\sigma_m` with :math:`\sigma_m = \sum_i
W_{m,i}` (:data:`INTERPOLATION_SUMS`; the interpolant reproduces constants).
Every difference stays as small as the motion over the stencil or since the
reset, so the offsets still cancel before any product; the estimates agree
with one set of integrals per estimator to about 1e-11 relative (half the
differentiator's cost, ``docs/performance.md``).

Switching (55)-(56)
-------------------
Two estimators A and B are reset every ``window`` seconds (:math:`\kappa` in
the paper), B offset by ``window/2``. With ``h = window / (2 sample_time)``
samples, A resets at sample indices 5, 5 + 2h, 5 + 4h, ... and B at
5 + h, 5 + 3h, ...; at every sample exactly one of them has an age (samples
since its reset) in ``[h, 2h)`` and the output is taken from it. Outputs are
NaN for the first ``5 + h`` samples.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from servoid.derivatives.base import Differentiator, check_window_span, position_record
from servoid.errors import ServoidError
from servoid.derivatives.kernels import (  # noqa: F401  (re-exported constants)
    _FIRST_RESET,
    _N_MOMENTS,
    BOUNDARY_A_V,
    BOUNDARY_A_X,
    BOUNDARY_V,
    STENCIL,
    _estimate,
    _estimator_step,
    _interval_integrals,
    _moments_step,
    _push_sample,
    _reset_estimator,
    _switched_step,
    switched_run,
)
from servoid.validators import is_real, readonly, seconds

__all__ = [
    "AlgebraicDifferentiator",
    "resetting_estimate",
    "KERNEL_V",
    "KERNEL_A",
    "BOUNDARY_V",
    "BOUNDARY_A_X",
    "BOUNDARY_A_V",
    "INTERPOLATION_WEIGHTS",
    "INTERPOLATION_SUMS",
    "STENCIL",
]


# Terms (coefficient, integration order n, power m of tau) of the iterated
# integrals  coefficient * int^(n) tau^m x  in (53) and in the corrected (54).
_TERMS_V = ((-720, 5, 0), (4320, 4, 1), (-5400, 3, 2), (2400, 2, 3), (-450, 1, 4))
_TERMS_A = ((-720, 4, 0), (4320, 3, 1), (-5400, 2, 2), (2400, 1, 3))


def _kernel_coefficients(terms, degree):
    """Coefficients ``k_j`` of the kernel ``K(tau, s) = sum_j k_j tau^(d-j) s^j``.

    Applies the Cauchy formula to every term ``c * int^(n) tau^m x`` and
    expands ``(tau - s)^(n-1)`` binomially; exact rational arithmetic.
    """
    k = [Fraction(0)] * (degree + 1)
    for c, n, m in terms:
        assert n + m - 1 == degree, "kernel must be homogeneous"
        for p in range(n):
            k[p + m] += Fraction(c, math.factorial(n - 1)) * math.comb(n - 1, p) * (-1) ** p
    return k


def _interpolation_weights():
    """Exact weights ``W[m, i] = int_0^1 u^m L_i(u - 1) du`` (5 x 6).

    ``L_i`` is the Lagrange basis polynomial of node ``-i`` on the nodes
    ``0, -1, ..., -5`` (node ``-i`` carries sample ``x_{k-i}``); ``u`` runs over
    the newest interval ``[s_{k-1}, s_k]`` in units of the sample time.
    """
    w = [[Fraction(0)] * STENCIL for _ in range(_N_MOMENTS)]
    for i in range(STENCIL):
        # coefficients (ascending powers of u) of L_i(u - 1)
        poly = [Fraction(1)]
        for kk in range(STENCIL):
            if kk == i:
                continue
            # factor (u - 1 + kk) / (kk - i)
            a0 = Fraction(kk - 1, kk - i)
            a1 = Fraction(1, kk - i)
            new = [Fraction(0)] * (len(poly) + 1)
            for p, c in enumerate(poly):
                new[p] += c * a0
                new[p + 1] += c * a1
            poly = new
        for m in range(_N_MOMENTS):
            w[m][i] = sum((c / (p + m + 1) for p, c in enumerate(poly)), Fraction(0))
    return w


#: Kernel coefficients k_j of the velocity estimator (53), j = 0..4.
KERNEL_V = readonly([float(c) for c in _kernel_coefficients(_TERMS_V, 4)])
#: Kernel coefficients l_j of the acceleration estimator (54), j = 0..4 (l_4 = 0).
KERNEL_A = readonly([float(c) for c in _kernel_coefficients(_TERMS_A, 3)] + [0.0])
#: Exact-integration weights W[m, i] (5 x 6), see :func:`_interpolation_weights`.
INTERPOLATION_WEIGHTS = readonly([[float(c) for c in row] for row in _interpolation_weights()])
#: Row sums of the weights, sigma_m = sum_i W[m, i] = int_0^1 u^m du = 1 / (m + 1) (the interpolant reproduces
#: constants), summed in exact rationals and rounded once.
INTERPOLATION_SUMS = readonly([float(sum(row)) for row in _interpolation_weights()])


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------


def _half_window_samples(window, sample_time):
    """Validate ``window`` against ``sample_time``; return ``h`` (samples)."""
    check_window_span(window, sample_time)
    h_float = window / (2.0 * sample_time)
    min_window = 2 * STENCIL * sample_time
    if h_float < STENCIL * (1.0 - 1e-6):
        raise ServoidError(
            f"window = {window!r}: too short for sample_time = {sample_time:.6g} s; half a "
            f"window must span at least {STENCIL} samples, use window >= "
            f"{min_window:.6g} s (2 * {STENCIL} * sample_time)"
        )
    h = int(round(h_float))
    if abs(h_float - h) > 1e-6 * h_float:
        lo = max(int(math.floor(h_float)), STENCIL)
        hi = max(int(math.ceil(h_float)), STENCIL)
        raise ServoidError(
            f"window = {window!r}: window / (2 * sample_time) = {h_float:.6g} must be a "
            f"whole number of samples (sample_time = {sample_time:.6g} s); nearest valid "
            f"windows are {2 * lo * sample_time:.6g} s and {2 * hi * sample_time:.6g} s"
        )
    return h


def resetting_estimate(positions, *, sample_time, reset_index=_FIRST_RESET):
    """Run ONE resetting estimator (53)-(54), reset once and never again.

    Useful to inspect a single estimator (tests, plots of the error against
    the time since reset). Uses the same per-sample functions as
    :class:`AlgebraicDifferentiator`, so its values at age ``n`` are bitwise
    equal to those of the switched estimator reset at the same sample.

    Parameters
    ----------
    positions : array_like, shape (N,)
        Uniformly sampled positions.
    sample_time : float
        Sample period in seconds (> 0).
    reset_index : int, optional
        Sample index of the reset, ``>= 5`` so that the stencil is full.

    Returns
    -------
    velocity, acceleration : ndarray, shape (N,)
        NaN up to and including ``reset_index`` (age 0 is singular).
    """
    dt = seconds("sample_time", sample_time)
    x = position_record(positions)
    if not np.all(np.isfinite(x)):
        # a NaN in the stencil poisons the moments: every later estimate would be NaN
        i = int(np.flatnonzero(~np.isfinite(x))[0])
        raise ServoidError(f"positions: sample {i} is {x[i]!r}; remove or interpolate invalid samples before "
                           "differentiating")
    if not is_real(reset_index) or int(reset_index) != reset_index or reset_index < _FIRST_RESET:
        raise ServoidError(
            f"reset_index = {reset_index!r}: must be an integer >= {_FIRST_RESET} "
            f"(the interpolation stencil needs {STENCIL} samples)"
        )
    r = int(reset_index)
    n_samples = x.shape[0]
    vel = np.full(n_samples, np.nan)
    acc = np.full(n_samples, np.nan)
    buf = np.zeros(STENCIL)
    moments = np.zeros((1, _N_MOMENTS))
    q = np.zeros(_N_MOMENTS)
    state_xr = np.zeros(1)
    age = np.full(1, -1, dtype=np.int64)
    inv_dt = 1.0 / dt
    inv_dt2 = inv_dt * inv_dt
    for k in range(n_samples):
        xk = float(x[k])
        _push_sample(buf, xk)
        if k == r:
            _reset_estimator(moments, state_xr, age, 0, xk)
        elif k > r:
            _interval_integrals(q, buf, INTERPOLATION_WEIGHTS)
            _estimator_step(moments, q, xk, state_xr, age, 0, INTERPOLATION_SUMS)
            v, a = _estimate(moments[0], xk - state_xr[0], age[0], KERNEL_V, KERNEL_A)
            vel[k] = v * inv_dt
            acc[k] = a * inv_dt2
    return vel, acc


class AlgebraicDifferentiator(Differentiator):
    """Switched resetting algebraic differentiator, eqs. (53)-(56).

    Parameters
    ----------
    window : float
        Reset period :math:`\\kappa` of each estimator, in seconds.
        ``window / (2 * sample_time)`` must be an integer ``h >= 6``.
    sample_time : float
        Sample period in seconds.

    Notes
    -----
    Estimates are exact (up to rounding) for positions that are polynomials
    of degree <= 5 over the last window; for smooth signals the sampling adds
    an :math:`O(dt^6)` error to the continuous-time estimator. White
    position noise of standard deviation :math:`\\sigma` reaches the output
    mainly through the boundary terms (``30 x(t) / tau`` in (53), net
    ``420 x(t) / tau**2`` in (54)), so the noise standard deviation scales
    like ``sigma / window`` for :math:`\\hat v` and ``sigma / window**2`` for
    :math:`\\hat a`, nearly independently of the sampling rate. A longer
    window therefore reduces noise but enlarges the model error on signals
    that are not degree-5 polynomials over the window (leading term
    ``-x^(6) tau^5 / (77 * 6!)`` for :math:`\\hat v` and
    ``-5 x^(6) tau^4 / (11 * 6!)`` for :math:`\\hat a`).
    See ``docs/differentiator.md``.

    Examples
    --------
    >>> import numpy as np
    >>> d = AlgebraicDifferentiator(window=0.5, sample_time=1e-3)
    >>> t = np.arange(2000) * 1e-3
    >>> v, a = d.run(t**2)
    >>> bool(abs(v[-1] - 2 * t[-1]) < 1e-9 and abs(a[-1] - 2) < 1e-6)
    True
    """

    def __init__(self, *, window: float, sample_time: float):
        self._set_sample_time(sample_time)
        self._window = seconds("window", window)
        self._half = _half_window_samples(self._window, self._sample_time)
        self._buf = np.zeros(STENCIL)
        self._moments = np.zeros((2, _N_MOMENTS))
        self._q = np.zeros(_N_MOMENTS)
        self._xr = np.zeros(2)
        self._age = np.full(2, -1, dtype=np.int64)
        self._k = 0
        self.reset()

    def __repr__(self):
        return f"AlgebraicDifferentiator(window={self._window!r}, sample_time={self._sample_time!r})"

    @property
    def window(self) -> float:
        """Reset period of each estimator (seconds)."""
        return self._window

    @property
    def half_window_samples(self) -> int:
        """``h = window / (2 sample_time)``: offset between the two estimators."""
        return self._half

    @property
    def delay(self) -> float:
        """0.0: the estimate refers to the newest sample."""
        return 0.0

    @property
    def valid_after(self) -> int:
        """``5 + h``: samples returned as NaN before the first valid estimate."""
        return _FIRST_RESET + self._half

    @property
    def memory(self) -> int:
        """``2 h + 5``: the output estimator integrates from its reset, up to a window back."""
        return 2 * self._half + _FIRST_RESET

    def reset(self) -> None:
        """Forget every sample seen so far."""
        self._buf[:] = 0.0
        self._moments[:] = 0.0
        self._q[:] = 0.0
        self._xr[:] = 0.0
        self._age[:] = -1
        self._k = 0

    def _run_record(self, x, velocity, acceleration) -> bool:
        if not self._update_is(AlgebraicDifferentiator):
            return False                        # a subclass with an update of its own
        switched_run(x, self._half, self._buf, self._moments, self._q, self._xr, self._age, INTERPOLATION_WEIGHTS,
                     INTERPOLATION_SUMS, KERNEL_V, KERNEL_A, self._inv_dt, self._inv_dt2, velocity, acceleration)
        self._k = x.shape[0]
        return True

    def update(self, position: float) -> tuple[float, float]:
        """Consume one position sample; return (velocity, acceleration).

        Raises
        ------
        ServoidError
            If ``position`` is not finite (a NaN would poison both estimators
            for a whole window).
        """
        x = self._finite(position)
        v, a = _switched_step(
            x, self._k, self._half, self._buf, self._moments, self._q, self._xr, self._age,
            INTERPOLATION_WEIGHTS, INTERPOLATION_SUMS, KERNEL_V, KERNEL_A,
        )
        self._k += 1
        return v * self._inv_dt, a * self._inv_dt2
