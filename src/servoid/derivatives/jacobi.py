r"""Sliding-window algebraic (Jacobi) differentiators.

The differentiators of Mboup, Join & Fliess (2009), "Numerical differentiation
with annihilators in noisy environment", Numer. Algorithms 50, and Kiltz &
Rudolph (2013), "Parametrizable algebraic differentiators", Proc. IFAC ALCOSP:
causal FIR filters over the last window :math:`[t - T, t]` whose kernels are
built from Jacobi polynomials.

Continuous-time estimator
-------------------------
Map the window to :math:`u \in [-1, 1]` by :math:`t - \tau`,
:math:`u = 1 - 2\tau/T` (:math:`u = 1` is the newest instant, :math:`u = -1`
the oldest) and write :math:`y(u) = x(t - \tau)`, so
:math:`y^{(n)} = (T/2)^n x^{(n)}`. With the weight
:math:`w^{\alpha,\beta}(u) = (1 - u)^\alpha (1 + u)^\beta` and the Jacobi
polynomials :math:`P_i = P_i^{(\alpha,\beta)}`, orthogonal for that weight with
:math:`h_i = \int_{-1}^{1} w P_i^2\,du`,

.. math::

    h_i = \frac{2^{\alpha+\beta+1}\,\Gamma(i+\alpha+1)\,\Gamma(i+\beta+1)}
               {i!\,(2i+\alpha+\beta+1)\,\Gamma(i+\alpha+\beta+1)},      \quad (1)

the estimate of :math:`y^{(n)}` at :math:`u = \vartheta` is the value of its
weighted least-squares projection onto the polynomials of degree :math:`\le N`:

.. math::

    \hat y^{(n)}(\vartheta) = \sum_{i=0}^{N} \frac{P_i(\vartheta)}{h_i}
        \int_{-1}^{1} w\,P_i\,y^{(n)}\,du .                                  \quad (2)

Integrating by parts :math:`n` times (the boundary terms vanish when
:math:`\alpha, \beta > n - 1`) and using the Rodrigues-type identity
:math:`\frac{d^n}{du^n}\big[w^{\alpha,\beta} P_i^{(\alpha,\beta)}\big]
= (-2)^n \frac{(i+n)!}{i!}\, w^{\alpha-n,\beta-n} P_{i+n}^{(\alpha-n,\beta-n)}`
moves every derivative onto the kernel. Going back to :math:`\tau`
(:math:`du = -2\,d\tau/T`):

.. math::

    \hat x^{(n)}(t - \delta) = \int_0^T g_n(\tau)\,x(t - \tau)\,d\tau,
    \qquad \delta = \frac{T}{2}(1 - \vartheta),                            \quad (3)

.. math::

    g_n(\tau) = \frac{2^{2n+1}}{T^{n+1}}\, w^{\alpha-n,\beta-n}(u)
        \sum_{i=0}^{N} \frac{P_i(\vartheta)}{h_i}\frac{(i+n)!}{i!}
        P_{i+n}^{(\alpha-n,\beta-n)}(u), \qquad u = 1 - \frac{2\tau}{T}.     \quad (4)

:math:`\alpha` shapes the kernel at the newest end of the window, :math:`\beta`
at the oldest. This is the kernel of Kiltz & Rudolph and of the ``AlgDiff``
package (checked in the tests when ``AlgDiff`` is installed).

Exactness and delay
-------------------
(2) reproduces :math:`y^{(n)}` whenever :math:`y^{(n)}` is a polynomial of
degree :math:`\le N`, at every :math:`\vartheta`: the estimate of the
:math:`n`-th derivative is exact for positions that are polynomials of degree
:math:`n + N`, at the delay :math:`\delta` of (3). For degree :math:`n + N + 1`
the error is :math:`c_{N+1} P_{N+1}(\vartheta)`, which vanishes when
:math:`\vartheta` is a root of :math:`P^{(\alpha,\beta)}_{N+1}`: exactness
degree :math:`n + N + 1`. ``delay`` chooses :math:`\vartheta`:

``"minimal"`` (default)
    the *largest* root of :math:`P^{(\alpha,\beta)}_{N+1}`, i.e. the smallest
    delay with the extra degree. For :math:`N = 0` this is
    :math:`\vartheta = (\beta - \alpha)/(\alpha + \beta + 2)`, the weighted
    mean of :math:`u`, and :math:`\delta = T(\alpha + 1)/(\alpha + \beta + 2)`.
``"zero"``
    :math:`\vartheta = 1`, :math:`\delta = 0`: exact to degree :math:`n + N`
    only (for :math:`N = 0` only to degree :math:`n`; it attributes the
    window average to the newest instant).
a number
    the delay in seconds, :math:`0 \le \delta \le T`; exact to degree
    :math:`n + N` (:math:`n + N + 1` if it happens to be a root).

The same :math:`\vartheta` serves velocity (:math:`n = 1`) and acceleration
(:math:`n = 2`), so both refer to the same instant :math:`t - \delta`.

Discretisation that keeps the exactness
---------------------------------------
The window must hold an integer number :math:`M = T/dt` of sample intervals;
the filter uses the :math:`M + 1` samples :math:`x_k, \dots, x_{k-M}`. Time is
counted in samples inside the weights (:math:`\tau = j` at sample
:math:`x_{k-j}`); velocities are rescaled by :math:`1/dt`, accelerations by
:math:`1/dt^2`. On each interval :math:`[m, m+1]` the signal is replaced by the
Lagrange polynomial :math:`p_m` of degree :math:`q` through :math:`q + 1`
consecutive samples of the window (centred on the interval, shifted inwards at
the two ends), and the kernel is integrated against it:

.. math::

    \hat x^{(n)}_k = \frac{1}{dt^n}\sum_{j=0}^{M} c^{(n)}_j\,x_{k-j}, \qquad
    c^{(n)}_j = \sum_{m=0}^{M-1} \int_m^{m+1} g_n(\tau)\,\ell_{m,j}(\tau)\,d\tau,
                                                                           \quad (5)

with :math:`\ell_{m,j}` the Lagrange basis polynomial of sample :math:`j` in
the stencil of interval :math:`m` (zero if :math:`j` is not in it). A
polynomial of degree :math:`\le q` *is* its interpolant, so the discrete filter
reproduces the continuous estimate (3) exactly, hence the exactness of the
previous section survives sampling when :math:`q` is at least the exactness
degree (the default: :math:`q` = the acceleration's exactness degree). For a
smooth signal the discretisation error is :math:`O(dt^{q+1})`.

The integrals in (5) are evaluated by Gauss quadrature with
:data:`QUADRATURE_NODES` nodes per interval: Gauss-Jacobi on the first and last
intervals, which carry the (possibly fractional) factors
:math:`\tau^{\alpha-n}` and :math:`(T - \tau)^{\beta-n}` as the quadrature
weight, Gauss-Legendre elsewhere, where the integrand is analytic and at least
one interval away from its singularities. This is accurate to rounding (the
tests compare with 64 nodes and with exact rational integration for integer
:math:`\alpha, \beta`).
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np

from servoid.derivatives.base import Differentiator, check_window_span
from servoid.derivatives.fir_kernels import fir_run, fir_step
from servoid.errors import ServoidError
from servoid.validators import is_real, readonly, seconds, whole

__all__ = [
    "JacobiDifferentiator",
    "jacobi_kernel",
    "jacobi_weights",
    "jacobi_norm",
    "minimal_delay_theta",
    "exactness_degree",
    "QUADRATURE_NODES",
]

#: Gauss nodes per sample interval used to integrate the kernel in (5).
QUADRATURE_NODES = 32


# ---------------------------------------------------------------------------
# Validation helpers (shared with servoid.derivatives.simple)
# ---------------------------------------------------------------------------


def _real_above(name, value, lower, why):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= lower:
        raise ServoidError(f"{name} = {value!r}: must be a finite number > {lower:g}; {why}")
    return float(value)


def _kernel_arguments(order, alpha, beta, N, theta):
    """Validate the arguments of (4) for any derivative order; return them as ``int, float, float, int, float``."""
    order = whole(order, "order", 0, "give the derivative order as a whole number >= 0 (0 the smoothed position, "
                  "1 the velocity, 2 the acceleration, 3 the jerk)")
    why = (f"the order-{order} kernel needs alpha, beta > order - 1 = {order - 1} (the boundary terms of the "
           "integration by parts must vanish)")
    alpha = _real_above("alpha", alpha, order - 1.0, why)
    beta = _real_above("beta", beta, order - 1.0, why)
    N = whole(N, "N", 0, "the truncation order must be a whole number >= 0 (e.g. 0 or 1)")
    if not is_real(theta) or not (math.isfinite(theta) and -1.0 <= theta <= 1.0):
        raise ServoidError(f"theta = {theta!r}: must be a number in [-1, 1] (1: the newest instant, -1: the "
                           "oldest of the window)")
    return order, alpha, beta, N, float(theta)


def _window_samples(window, sample_time, minimum):
    """Validate ``window`` against ``sample_time``; return ``M = window / sample_time``."""
    check_window_span(window, sample_time)
    m_float = window / sample_time
    # too short first: a window below the minimum has no valid window on its short side
    if m_float < minimum * (1.0 - 1e-6):
        raise ServoidError(
            f"window = {window!r}: spans {m_float:.6g} sample intervals, fewer than the {minimum} the "
            f"interpolation stencil needs; use window >= {minimum * sample_time:.6g} s "
            f"({minimum} * sample_time) or a lower interpolation_degree"
        )
    m = int(round(m_float))
    if abs(m_float - m) > 1e-6 * max(m_float, 1.0):
        lo, hi = int(math.floor(m_float)), int(math.ceil(m_float))
        raise ServoidError(
            f"window = {window!r}: window / sample_time = {m_float:.6g} must be a whole number of "
            f"sample intervals (sample_time = {sample_time:.6g} s); nearest valid windows are "
            f"{lo * sample_time:.6g} s and {hi * sample_time:.6g} s"
        )
    return m


# ---------------------------------------------------------------------------
# Jacobi polynomials and the continuous kernel (1)-(4)
# ---------------------------------------------------------------------------


def jacobi_norm(i, alpha, beta):
    r""":math:`h_i = \int_{-1}^1 (1-u)^\alpha (1+u)^\beta (P_i^{(\alpha,\beta)})^2 du`, eq. (1)."""
    from scipy import special
    # (1), in logarithms: Gamma(i+a+b+1) (2i+a+b+1) = Gamma(i+a+b+2) (2i+a+b+1)/(i+a+b+1)
    log_h = ((alpha + beta + 1.0) * math.log(2.0) + special.gammaln(i + alpha + 1.0)
             + special.gammaln(i + beta + 1.0) - special.gammaln(i + 1.0)
             - math.log(2.0 * i + alpha + beta + 1.0) - special.gammaln(i + alpha + beta + 1.0))
    return float(math.exp(log_h))


def minimal_delay_theta(alpha, beta, N):
    r"""Largest root of :math:`P_{N+1}^{(\alpha,\beta)}`: the minimal-delay :math:`\vartheta`.

    For ``N = 0`` it is :math:`(\beta - \alpha)/(\alpha + \beta + 2)` exactly.
    """
    from scipy import special
    if N == 0:
        # P_1^{(a,b)}(u) = (a + 1) - (a + b + 2)(1 - u)/2 = 0
        return (beta - alpha) / (alpha + beta + 2.0)
    roots, _ = special.roots_jacobi(N + 1, alpha, beta)
    r = float(np.max(roots))
    # one Newton step on P_{N+1} to polish the root to rounding
    p = special.eval_jacobi(N + 1, alpha, beta, r)
    # d/du P_n^{(a,b)} = (n + a + b + 1)/2 P_{n-1}^{(a+1,b+1)}
    dp = 0.5 * (N + alpha + beta + 2.0) * special.eval_jacobi(N, alpha + 1.0, beta + 1.0, r)
    return float(r - p / dp)


def _theta_is_root(theta, alpha, beta, N):
    from scipy import special
    roots, _ = special.roots_jacobi(N + 1, alpha, beta)
    return bool(np.min(np.abs(roots - theta)) < 1e-10)


def exactness_degree(order, N, theta, alpha, beta):
    """Highest polynomial degree for which the continuous estimate (3) is exact.

    ``order + N``, plus one if :math:`\\vartheta` is a root of :math:`P_{N+1}^{(\\alpha,\\beta)}`.
    """
    return order + N + (1 if _theta_is_root(theta, alpha, beta, N) else 0)


def _kernel_series(order, alpha, beta, N, theta):
    """Coefficients ``P_i(theta)/h_i * (i+n)!/i!`` of the sum in (4), i = 0..N."""
    from scipy import special
    return np.array([special.eval_jacobi(i, alpha, beta, theta) / jacobi_norm(i, alpha, beta)
                     * math.exp(special.gammaln(i + order + 1.0) - special.gammaln(i + 1.0))
                     for i in range(N + 1)])


def _kernel_regular(u, order, alpha, beta, coef):
    """Sum of (4) without the weight: ``sum_i coef_i P_{i+n}^{(a-n, b-n)}(u)``."""
    from scipy import special
    out = np.zeros_like(u, dtype=float)
    for i, c in enumerate(coef):
        out += c * special.eval_jacobi(i + order, alpha - order, beta - order, u)
    return out


def jacobi_kernel(tau, *, order, window, alpha, beta, N, theta):
    r"""The continuous kernel :math:`g_n(\tau)` of (4), zero outside :math:`[0, T]`.

    Parameters
    ----------
    tau : array_like
        Lags :math:`\tau` (seconds, 0 = newest instant).
    order : int
        Derivative order :math:`n` (0, 1 or 2; 0 gives the smoothed position).
    window : float
        :math:`T` (seconds).
    alpha, beta : float
        Jacobi parameters, :math:`> n - 1`.
    N : int
        Truncation order.
    theta : float
        :math:`\vartheta \in [-1, 1]`; the estimate refers to
        :math:`t - T(1 - \vartheta)/2`.

    Returns
    -------
    ndarray
        :math:`g_n(\tau)`, so that
        :math:`\hat x^{(n)} = \int_0^T g_n(\tau) x(t - \tau) d\tau`.
    """
    order, alpha, beta, N, theta = _kernel_arguments(order, alpha, beta, N, theta)
    T = seconds("window", window)
    tau = np.asarray(tau, dtype=float)
    inside = (tau > 0.0) & (tau < T)
    u = np.where(inside, 1.0 - 2.0 * tau / T, 0.0)
    coef = _kernel_series(order, alpha, beta, N, theta)
    weight = np.where(inside, (1.0 - u) ** (alpha - order) * (1.0 + u) ** (beta - order), 0.0)
    # (4): g_n = 2^(2n+1) / T^(n+1) w^(a-n, b-n)(u) sum_i coef_i P_{i+n}^(a-n, b-n)(u)
    return 2.0 ** (2 * order + 1) / T ** (order + 1) * weight * _kernel_regular(u, order, alpha, beta, coef)


def _stencil_start(m, q, M):
    """First sample of the (q+1)-point stencil of interval [m, m+1], inside [0, M]."""
    return min(max(m - (q - 1) // 2, 0), M - q)


def jacobi_weights(*, order, window_samples, alpha, beta, N, theta, degree, nodes=QUADRATURE_NODES):
    r"""Discrete weights of (5): see :func:`_jacobi_weights` (memoised: every differentiator, shadow and
    noise-gain estimate of one record asks for the same few; a fresh, writable copy each call).

    Any derivative order ``n >= 0`` is computed (3: the jerk) when :math:`\alpha, \beta > n - 1`; an argument
    outside its range is a ServoidError naming it."""
    order, alpha, beta, N, theta = _kernel_arguments(order, alpha, beta, N, theta)
    degree = whole(degree, "degree", 0, "give the interpolant's degree as a whole number >= 0")
    window_samples = whole(window_samples, "window_samples", max(degree, 1), f"the window must span at least "
                           f"degree = {degree} sample intervals (and 1) for the interpolation stencil")
    nodes = whole(nodes, "nodes", 1, "give the Gauss nodes per interval as a whole number >= 1 (e.g. 32)")
    # validated into Python numbers: every argument is a key
    return _jacobi_weights(order, window_samples, alpha, beta, N, theta, degree, nodes).copy()


@functools.lru_cache(maxsize=64, typed=True)
def _jacobi_weights(order, window_samples, alpha, beta, N, theta, degree, nodes):
    r"""Discrete weights :math:`c^{(n)}_j` of (5), in sample units.

    Parameters
    ----------
    order : int
        Derivative order :math:`n`.
    window_samples : int
        :math:`M = T/dt >= degree`.
    alpha, beta, N, theta
        As in :func:`jacobi_kernel`.
    degree : int
        Degree :math:`q` of the piecewise interpolant.
    nodes : int
        Gauss nodes per interval.

    Returns
    -------
    ndarray, shape (M + 1,)
        ``c[j]`` multiplies :math:`x_{k-j}`; the estimate is
        ``c @ x[k - j] / dt**order``.
    """
    from scipy import special
    M = int(window_samples)
    q = int(degree)
    a = alpha - order
    b = beta - order
    coef = _kernel_series(order, alpha, beta, N, theta)
    scale = 2.0 ** (2 * order + 1) / float(M) ** (order + 1)
    c = np.zeros(M + 1)
    x_gl, w_gl = special.roots_legendre(nodes)
    x_first, w_first = special.roots_jacobi(nodes, 0.0, a)   # weight (1 + v)^a on [-1, 1]
    x_last, w_last = special.roots_jacobi(nodes, b, 0.0)     # weight (1 - v)^b on [-1, 1]
    for m in range(M):
        if m == 0:
            v, wq = x_first, w_first
        elif m == M - 1:
            v, wq = x_last, w_last
        else:
            v, wq = x_gl, w_gl
        tau = m + 0.5 * (1.0 + v)
        u = 1.0 - 2.0 * tau / M
        # weight factors (1 - u)^a = (2 tau / M)^a and (1 + u)^b = (2 (M - tau) / M)^b;
        # on the end intervals the singular one is the Gauss-Jacobi weight:
        # (2 tau / M)^a = M^-a (1 + v)^a on [0, 1], (2 (M - tau)/M)^b = M^-b (1 - v)^b on [M-1, M]
        f_new = (2.0 * tau / M) ** a if m != 0 else float(M) ** (-a) * np.ones_like(v)
        f_old = (2.0 * (M - tau) / M) ** b if m != M - 1 else float(M) ** (-b) * np.ones_like(v)
        # (4) at the nodes, times d tau = dv / 2
        g = scale * f_new * f_old * _kernel_regular(u, order, alpha, beta, coef) * (0.5 * wq)
        start = _stencil_start(m, q, M)
        pts = np.arange(start, start + q + 1, dtype=float)
        for s in range(q + 1):
            # Lagrange basis of stencil point s at the nodes
            ell = np.ones_like(tau)
            for r in range(q + 1):
                if r != s:
                    ell *= (tau - pts[r]) / (pts[s] - pts[r])
            # (5): c_j += int_m^{m+1} g_n(tau) l_{m,j}(tau) d tau
            c[start + s] += float(np.dot(g, ell))
    return c


# ---------------------------------------------------------------------------
# The differentiator
# ---------------------------------------------------------------------------


class JacobiDifferentiator(Differentiator):
    r"""Sliding-window algebraic differentiator with a Jacobi kernel (causal FIR).

    Parameters
    ----------
    window : float
        Window length :math:`T` in seconds; ``window / sample_time`` must be an
        integer :math:`M >` ``interpolation_degree``.
    sample_time : float
        Sample period in seconds.
    alpha, beta : float, optional
        Jacobi parameters (default 2, 2), both :math:`> 1` (the acceleration,
        :math:`n = 2`, needs :math:`\alpha, \beta > n - 1`). :math:`\alpha`
        weights the newest end of the window, :math:`\beta` the oldest; larger
        values give a smoother kernel (stop-band roll-off
        :math:`20(\min(\alpha,\beta) + 1 - n)` dB/decade for the
        :math:`n`-th derivative) and a wider noise-equivalent bandwidth per
        window.
    N : int, optional
        Truncation order (default 0). Exactness degree :math:`n + N` (+1 at
        the minimal delay).
    delay : {"minimal", "zero"} or float, optional
        Where the estimate is placed in the window; see the module notes.
        Default ``"minimal"``.
    interpolation_degree : int, optional
        Degree :math:`q` of the piecewise interpolant used to discretise (5);
        default: the acceleration's exactness degree, so that the exactness
        survives sampling.

    Notes
    -----
    The estimates at sample :math:`k` are exact (up to rounding) derivatives at
    :math:`t_k -` :attr:`delay` for positions that are polynomials of degree
    :attr:`exactness` (velocity, acceleration) over the window. The output is
    NaN for the first :math:`M` samples. White position noise of standard
    deviation :math:`\sigma` gives estimates of standard deviation
    ``sigma * noise_gain``.

    Examples
    --------
    >>> import numpy as np
    >>> d = JacobiDifferentiator(window=0.05, sample_time=1e-3, alpha=2, beta=2, N=1)
    >>> t = np.arange(200) * 1e-3
    >>> d.exactness                 # v exact for cubics, a for quartics, at t - delay
    (3, 4)
    >>> v, a = d.run(t**3)
    >>> tk = t[-1] - d.delay
    >>> bool(abs(v[-1] - 3 * tk**2) < 1e-9 and abs(a[-1] - 6 * tk) < 1e-9)
    True
    """

    def __init__(self, *, window: float, sample_time: float, alpha: float = 2.0, beta: float = 2.0,
                 N: int = 0, delay="minimal", interpolation_degree: int | None = None):
        self._set_sample_time(sample_time)
        self._window = seconds("window", window)
        why = "the acceleration kernel needs alpha, beta > n - 1 = 1 (e.g. alpha = beta = 2)"
        self._alpha = _real_above("alpha", alpha, 1.0, why)
        self._beta = _real_above("beta", beta, 1.0, why)
        if isinstance(N, bool) or not isinstance(N, numbers.Integral) or N < 0:
            raise ServoidError(f"N = {N!r}: the truncation order must be a whole number >= 0 (e.g. 0 or 1)")
        self._N = int(N)
        if isinstance(delay, str):
            if delay == "minimal":
                theta = minimal_delay_theta(self._alpha, self._beta, self._N)
            elif delay == "zero":
                theta = 1.0
            else:
                raise ServoidError(f"delay = {delay!r}: use 'minimal', 'zero' or a delay in seconds "
                                   f"between 0 and window = {self._window!r}")
        elif isinstance(delay, numbers.Real) and not isinstance(delay, bool) and math.isfinite(delay) \
                and 0.0 <= delay <= self._window:
            theta = 1.0 - 2.0 * float(delay) / self._window
        else:
            raise ServoidError(f"delay = {delay!r}: use 'minimal', 'zero' or a delay in seconds "
                               f"between 0 and window = {self._window!r}")
        self._delay_choice = delay if isinstance(delay, str) else float(delay)
        self._theta = float(theta)
        gv = exactness_degree(1, self._N, self._theta, self._alpha, self._beta)
        ga = exactness_degree(2, self._N, self._theta, self._alpha, self._beta)
        if interpolation_degree is None:
            q = ga
        elif (isinstance(interpolation_degree, bool) or not isinstance(interpolation_degree, numbers.Integral)
              or interpolation_degree < 1):
            raise ServoidError(f"interpolation_degree = {interpolation_degree!r}: must be a whole number >= 1; "
                               f"use None for the default {ga} (keeps the exactness after sampling)")
        else:
            q = int(interpolation_degree)
        self._q = q
        self._q_given = None if interpolation_degree is None else q
        self._M = _window_samples(self._window, self._sample_time, q + 1)
        self._exactness = (min(gv, q), min(ga, q))
        self._delay = 0.5 * self._window * (1.0 - self._theta)
        kw = dict(window_samples=self._M, alpha=self._alpha, beta=self._beta, N=self._N,
                  theta=self._theta, degree=q)
        self._coef_v = readonly(jacobi_weights(order=1, **kw))
        self._coef_a = readonly(jacobi_weights(order=2, **kw))
        self._buf = np.zeros(self._M + 1)
        self._state = np.zeros(2, dtype=np.int64)
        self._k = 0
        self.reset()

    def __repr__(self):
        # interpolation_degree only when it was given: without it the repr would build another filter
        q = "" if self._q_given is None else f", interpolation_degree={self._q_given!r}"
        return (f"JacobiDifferentiator(window={self._window!r}, sample_time={self._sample_time!r}, "
                f"alpha={self._alpha!r}, beta={self._beta!r}, N={self._N!r}, delay={self._delay_choice!r}{q})")

    # -- parameters ----------------------------------------------------------
    @property
    def window(self) -> float:
        """Window length :math:`T` (seconds)."""
        return self._window

    @property
    def alpha(self) -> float:
        return self._alpha

    @property
    def beta(self) -> float:
        return self._beta

    @property
    def N(self) -> int:
        return self._N

    @property
    def theta(self) -> float:
        r""":math:`\vartheta`: the estimate refers to :math:`u = \vartheta` in the window."""
        return self._theta

    @property
    def window_samples(self) -> int:
        """:math:`M = T/dt`; the filters have ``M + 1`` taps."""
        return self._M

    @property
    def interpolation_degree(self) -> int:
        return self._q

    @property
    def exactness(self) -> tuple[int, int]:
        """Polynomial degrees (velocity, acceleration) reproduced exactly at :attr:`delay` after sampling."""
        return self._exactness

    @property
    def weights_velocity(self) -> np.ndarray:
        """Taps in physical units: ``v_k = weights_velocity @ x[k - j]`` (j = 0 newest)."""
        return self._coef_v * self._inv_dt

    @property
    def weights_acceleration(self) -> np.ndarray:
        """Taps in physical units: ``a_k = weights_acceleration @ x[k - j]``."""
        return self._coef_a * self._inv_dt2

    @property
    def noise_gain(self) -> tuple[float, float]:
        """Standard deviation of (v, a) per unit standard deviation of white position noise."""
        return (float(np.linalg.norm(self._coef_v)) * self._inv_dt,
                float(np.linalg.norm(self._coef_a)) * self._inv_dt2)

    @property
    def delay(self) -> float:
        r""":math:`\delta = T(1 - \vartheta)/2`: the estimate at sample k is for :math:`t_k - \delta`."""
        return self._delay

    @property
    def valid_after(self) -> int:
        """``M``: samples returned as NaN before the window is full."""
        return self._M

    @property
    def memory(self) -> int:
        """``M + 1``: the estimates that read a given sample (each reads the window's ``M + 1`` samples; the
        default, :attr:`valid_after`, was one short: after a held position the fault handling let one estimate
        through whose window still held it)."""
        return self._M + 1

    # -- interface -----------------------------------------------------------
    def reset(self) -> None:
        """Forget every sample seen so far."""
        self._buf[:] = 0.0
        self._state[:] = 0
        self._k = 0

    def _run_record(self, x, velocity, acceleration) -> bool:
        if not self._update_is(JacobiDifferentiator):
            return False                        # a subclass with an update of its own
        fir_run(self._buf, self._state, x, self._coef_v, self._coef_a, self._inv_dt, self._inv_dt2, velocity,
                acceleration)
        self._k = x.shape[0]
        return True

    def update(self, position: float) -> tuple[float, float]:
        """Consume one position sample; return (velocity, acceleration) at ``t_k - delay``.

        Raises
        ------
        ServoidError
            If ``position`` is not finite (a NaN would poison a whole window).
        """
        x = self._finite(position)
        v, a = fir_step(self._buf, self._state, x, self._coef_v, self._coef_a)
        self._k += 1
        return v * self._inv_dt, a * self._inv_dt2
