"""Tests of the Jacobi (sliding-window algebraic), dirty-derivative and central-difference differentiators."""

from __future__ import annotations

import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import integrate, signal, special

from servoid.derivatives.algebraic import AlgebraicDifferentiator
from servoid.derivatives.base import Differentiator
from servoid.derivatives.compare import (
    BENCHMARK_SPECS,
    compare_differentiators,
    make_differentiator,
    spec_label,
)
from servoid.derivatives.fir_kernels import dirty_step, fir_contiguous_step, fir_step
from servoid.derivatives.jacobi import (
    JacobiDifferentiator,
    exactness_degree,
    jacobi_kernel,
    jacobi_norm,
    jacobi_weights,
    minimal_delay_theta,
)
from servoid.derivatives.simple import CentralDifference, DirtyDerivative, dirty_coefficients
from servoid.errors import ServoidError

DT = 1e-3


# ---------------------------------------------------------------------------
# numpy twins of the compiled kernels
# ---------------------------------------------------------------------------


def fir_twin(x, coef_v, coef_a):
    """v_k = sum_j c_j x_{k-j}, a likewise; NaN before the window is full."""
    L = coef_v.shape[0]
    win = np.lib.stride_tricks.sliding_window_view(x, L)[:, ::-1]   # win[i, j] = x[i + L - 1 - j]
    v = np.full(x.shape[0], np.nan)
    a = np.full(x.shape[0], np.nan)
    v[L - 1:] = win @ coef_v
    a[L - 1:] = win @ coef_a
    return v, a


def dirty_twin(x, c, g):
    """Tustin dirty derivative applied twice, from rest, with scipy.signal.lfilter."""
    b, a = [g, -g], [1.0, -c]
    d = np.diff(x, prepend=x[0])
    zi = np.zeros(1)
    v = signal.lfilter([g], a, d, zi=zi)[0]          # v_k = c v_{k-1} + g (x_k - x_{k-1})
    acc = signal.lfilter(b, a, np.concatenate([[0.0], v]))[1:]   # v_{-1} = 0
    v[0] = acc[0] = np.nan
    return v, acc


def _rel_close(a, b, tol):
    m = np.isfinite(b)
    assert np.array_equal(np.isfinite(a), m)
    scale = np.max(np.abs(b[m]))
    assert np.max(np.abs(a[m] - b[m])) <= tol * scale


def test_fir_kernel_matches_numpy_twin(rng):
    L = 37
    cv, ca = rng.standard_normal(L), rng.standard_normal(L)
    cv -= cv.mean()
    ca -= ca.mean()                      # differentiator weights annihilate constants
    x = np.cumsum(rng.standard_normal(500)) + 3.0
    buf, state = np.zeros(L), np.zeros(2, dtype=np.int64)
    out = np.array([fir_step(buf, state, float(xi), cv, ca) for xi in x])
    tv, ta = fir_twin(x, cv, ca)
    _rel_close(out[:, 0], tv, 1e-12)
    _rel_close(out[:, 1], ta, 1e-12)


@pytest.mark.parametrize("L", [37, 38, 1, 2])
def test_contiguous_fir_kernel_matches_numpy_twin_and_annihilates_constants(rng, L):
    """The doubled-ring FIR with reversed taps is the same FIR (odd and even lengths, every ring position), and
    gives exactly 0 on a constant: each difference x_{k-j} - x_k is 0."""
    cv, ca = rng.standard_normal(L), rng.standard_normal(L)
    cv -= cv.mean()
    ca -= ca.mean()
    x = np.cumsum(rng.standard_normal(300)) + 3.0
    ring, state = np.zeros(2 * L), np.zeros(2, dtype=np.int64)
    out = np.array([fir_contiguous_step(ring, state, float(xi), cv[::-1].copy(), ca[::-1].copy()) for xi in x])
    tv, ta = fir_twin(x, cv, ca)
    _rel_close(out[:, 0], tv, 1e-12)
    _rel_close(out[:, 1], ta, 1e-12)
    ring, state = np.zeros(2 * L), np.zeros(2, dtype=np.int64)
    const = [fir_contiguous_step(ring, state, 7.25, cv[::-1].copy(), ca[::-1].copy()) for _ in range(3 * L)]
    assert all(v == 0.0 and a == 0.0 for v, a in const[L - 1:])


def test_dirty_kernel_matches_numpy_twin(rng):
    c, g = dirty_coefficients(7.3)
    x = np.cumsum(rng.standard_normal(800))
    state = np.zeros(4)
    out = np.array([dirty_step(state, float(xi), c, g) for xi in x])
    tv, ta = dirty_twin(x, c, g)
    _rel_close(out[:, 0], tv, 1e-12)
    _rel_close(out[:, 1], ta, 1e-12)


def test_jacobi_class_is_the_fir_of_its_weights(rng):
    d = JacobiDifferentiator(window=0.04, sample_time=DT, alpha=2.5, beta=3.0, N=1)
    x = np.sin(np.arange(400) * 0.01) + 0.01 * rng.standard_normal(400)
    v, a = d.run(x)
    tv, ta = fir_twin(x, d.weights_velocity, d.weights_acceleration)
    _rel_close(v, tv, 1e-12)
    _rel_close(a, ta, 1e-12)


# ---------------------------------------------------------------------------
# The continuous kernel: definition (sympy), AlgDiff, norms, roots
# ---------------------------------------------------------------------------


def _sympy_kernel(order, alpha, beta, N, theta_expr):
    """Coefficients (ascending in tau) of g_n(tau) on T = 1, straight from the definition (2):
    projection onto P_0..P_N, then n integrations by parts done by sympy.diff."""
    sp = pytest.importorskip("sympy")
    u = sp.symbols("u", real=True)
    w = (1 - u) ** alpha * (1 + u) ** beta
    K = 0
    for i in range(N + 1):
        P = sp.jacobi(i, alpha, beta, u)
        prim = sp.Poly(sp.expand(w * P * P), u).integrate()
        h = prim.eval(1) - prim.eval(-1)
        K += P.subs(u, theta_expr) / h * sp.diff(sp.expand(w * P), u, order)
    # x^(n) = (2/T)^n int_{-1}^{1} (-1)^n K y du = (2/T)^(n+1) int_0^T (-1)^n K(1 - 2 tau/T) x(t - tau) d tau
    tau = sp.symbols("tau", real=True)
    g = sp.Poly(sp.expand((-1) ** order * 2 ** (order + 1) * K.subs(u, 1 - 2 * tau)), tau)
    return sp, [sp.expand(c) for c in reversed(g.all_coeffs())]


@pytest.mark.parametrize("alpha,beta,N", [(2, 2, 0), (2, 3, 1), (3, 2, 1)])
@pytest.mark.parametrize("order", [1, 2])
def test_kernel_matches_definition_and_is_exact_symbolically(alpha, beta, N, order):
    sp = pytest.importorskip("sympy")
    u = sp.symbols("u", real=True)
    roots = sp.Poly(sp.jacobi(N + 1, alpha, beta, u), u).all_roots()
    theta = max(roots, key=lambda r: float(r))
    sp, g = _sympy_kernel(order, alpha, beta, N, theta)
    taus = np.linspace(0.01, 0.99, 13)
    ours = jacobi_kernel(taus, order=order, window=1.0, alpha=alpha, beta=beta, N=N, theta=float(theta))
    ref = np.array([sum(float(c) * tt**p for p, c in enumerate(g)) for tt in taus])
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    # exact for every polynomial of degree n + N + 1 at t - delta, delta = (1 - theta)/2, not for degree n + N + 2:
    # check each monomial s^i (the estimate is linear), with t = 0: x(t - tau) = (-tau)^i
    gamma = order + N + 1
    assert exactness_degree(order, N, float(theta), alpha, beta) == gamma
    delta = (1 - theta) / 2
    for i in range(gamma + 2):
        est = (-1) ** i * sum(c / (p + i + 1) for p, c in enumerate(g))      # int_0^1 g (-tau)^i d tau
        ref_i = math.prod(range(i - order + 1, i + 1)) * (-delta) ** (i - order) if i >= order else 0
        assert (sp.expand(est - ref_i) == 0) is (i <= gamma), i


def test_kernel_matches_algdiff():
    AlgDiff = pytest.importorskip("AlgDiff")
    T = 0.1
    taus = np.linspace(0.001, 0.099, 41)
    for alpha, beta, N in [(2.0, 2.0, 0), (2.0, 3.0, 1), (1.5, 3.2, 2), (4.0, 4.0, 1)]:
        ad = AlgDiff.AlgebraicDifferentiator(ts=DT, alpha=alpha, beta=beta, N=N, T=T, display=False)
        d = JacobiDifferentiator(window=T, sample_time=DT, alpha=alpha, beta=beta, N=N)
        assert d.delay == pytest.approx(ad.get_delay(), rel=1e-12)
        for n in (1, 2):
            ref = ad.evalKernelDer(taus.copy(), n)
            ours = jacobi_kernel(taus, order=n, window=T, alpha=alpha, beta=beta, N=N, theta=d.theta)
            np.testing.assert_allclose(ours, ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(ref)))


def test_norm_and_minimal_theta():
    for i, a, b in [(0, 2.0, 2.0), (1, 1.5, 3.2), (3, 2.5, 4.0)]:
        val, _ = integrate.quad(lambda u: (1 - u) ** a * (1 + u) ** b * special.eval_jacobi(i, a, b, u) ** 2, -1, 1,
                                epsabs=0, epsrel=1e-13)
        assert jacobi_norm(i, a, b) == pytest.approx(val, rel=1e-11)
    # N = 0: the weighted mean of u
    a, b = 1.5, 3.2
    mean, _ = integrate.quad(lambda u: u * (1 - u) ** a * (1 + u) ** b, -1, 1)
    assert minimal_delay_theta(a, b, 0) == pytest.approx(mean / jacobi_norm(0, a, b), rel=1e-9)
    for N in (1, 2, 3):
        th = minimal_delay_theta(a, b, N)
        assert abs(special.eval_jacobi(N + 1, a, b, th)) < 1e-12
        assert th == pytest.approx(np.max(special.roots_jacobi(N + 1, a, b)[0]), abs=1e-12)


@pytest.mark.parametrize("kw, name", [
    (dict(order=3, alpha=2, beta=2), "alpha = 2: must be a finite number > 2; the order-3 kernel"),
    (dict(order=2, alpha=3, beta=0.5), "beta = 0.5: must be a finite number > 1; the order-2 kernel"),
    (dict(order=-1), "order = -1"),
    (dict(order=1.5), "order = 1.5"),
    (dict(N=-1), "N = -1"),
    (dict(theta=1.5), "theta = 1.5"),
    (dict(theta=float("nan")), "theta = nan"),
])
def test_kernel_and_weights_refuse_arguments_outside_their_range(kw, name):
    # before: order 3 with alpha = beta = 2 gave NaN kernels and scipy's "alpha and beta must be greater than -1"
    # for the weights; order -1 NaN weights; order 1.5 and beta = 0.5 at order 2 numbers with no meaning
    args = {**dict(order=1, alpha=2.0, beta=2.0, N=0, theta=0.0), **kw}
    with pytest.raises(ServoidError, match=re.escape(name)):
        jacobi_kernel(np.linspace(0.0, 1.0, 5), window=1.0, **args)
    with pytest.raises(ServoidError, match=re.escape(name)):
        jacobi_weights(window_samples=20, degree=4, **args)


def test_weights_of_a_higher_order_are_exact():
    # the jerk (order 3, alpha = beta = 3 > 2): exact for quartics at the minimal delay
    th = minimal_delay_theta(3.0, 3.0, 0)
    c = jacobi_weights(order=3, window_samples=60, alpha=3.0, beta=3.0, N=0, theta=th, degree=4)
    k = np.arange(200.0)
    p = np.polynomial.Polynomial([0.3, -1.0, 0.7, 2.0, -1.5])
    x = p(k / 50)
    est = np.convolve(x, c, mode="valid")
    true = p.deriv(3)((k[60:] - 60 * (1 - th) / 2) / 50) / 50**3
    np.testing.assert_allclose(est, true, rtol=0, atol=1e-11 * np.max(np.abs(true)))


def test_quadrature_is_converged():
    th = minimal_delay_theta(1.5, 3.2, 1)
    for n in (1, 2):
        kw = dict(order=n, window_samples=40, alpha=1.5, beta=3.2, N=1, theta=th, degree=4)
        c32 = jacobi_weights(**kw)
        c64 = jacobi_weights(nodes=64, **kw)
        assert np.max(np.abs(c32 - c64)) <= 1e-12 * np.max(np.abs(c64))


# ---------------------------------------------------------------------------
# Exactness after sampling, delays
# ---------------------------------------------------------------------------

CASES = [
    dict(alpha=2, beta=2, N=0),
    dict(alpha=2, beta=2, N=1),
    dict(alpha=1.5, beta=3.2, N=1),
    dict(alpha=3, beta=1.5, N=2),
    dict(alpha=2, beta=2, N=1, delay="zero"),
    dict(alpha=2.5, beta=2.5, N=2, delay=0.01),
    dict(alpha=2, beta=2, N=0, delay="zero"),
]


def _derivative_of_power(deg, n, s):
    return math.prod(range(deg - n + 1, deg + 1)) * s ** (deg - n)


@pytest.mark.parametrize("case", CASES)
def test_exact_on_polynomials_at_the_stated_delay(case):
    T = 0.05
    d = JacobiDifferentiator(window=T, sample_time=DT, **case)
    gv, ga = d.exactness
    t = 0.2 + np.arange(120) * DT
    c = t[-1] - 0.4 * T                      # the window spans s = (t - c)/T in [-0.6, 0.4]
    sk = (t[-1] - d.delay - c) / T
    for n, gamma in ((1, gv), (2, ga)):
        for deg in range(gamma + 2):
            v, a = d.run(((t - c) / T) ** deg)
            est = (v if n == 1 else a)[-1] * T**n
            err = abs(est - _derivative_of_power(deg, n, sk))
            if deg <= gamma:
                assert err <= 1e-10, (n, deg, err)
            else:
                assert err > 1e-5, (n, deg, err)


def test_exactness_degrees_and_delays():
    d = JacobiDifferentiator(window=0.1, sample_time=DT, alpha=2.0, beta=3.0, N=0)
    assert d.delay == pytest.approx(0.1 * 3 / 7, rel=1e-14)        # T (alpha+1)/(alpha+beta+2)
    assert d.exactness == (2, 3)
    d = JacobiDifferentiator(window=0.1, sample_time=DT, alpha=2.0, beta=2.0, N=1)
    assert d.theta == pytest.approx(1 / math.sqrt(7), rel=1e-14)   # root of P_2^(2,2)
    assert d.delay == pytest.approx(0.05 * (1 - 1 / math.sqrt(7)), rel=1e-14)
    assert d.exactness == (3, 4)
    d = JacobiDifferentiator(window=0.1, sample_time=DT, N=1, delay="zero")
    assert (d.delay, d.exactness) == (0.0, (2, 3))
    d = JacobiDifferentiator(window=0.1, sample_time=DT, N=2, delay=0.02)
    assert d.delay == pytest.approx(0.02, rel=1e-14) and d.exactness == (3, 4)
    assert d.valid_after == d.window_samples == 100
    # a lower interpolation degree caps the exactness after sampling
    d = JacobiDifferentiator(window=0.1, sample_time=DT, N=1, interpolation_degree=2)
    assert d.exactness == (2, 2)


def test_constant_gives_exactly_zero():
    d = JacobiDifferentiator(window=0.03, sample_time=DT, N=1)
    v, a = d.run(np.full(100, 1234.5678))
    assert np.all(v[30:] == 0.0) and np.all(a[30:] == 0.0)


# ---------------------------------------------------------------------------
# Convergence and noise
# ---------------------------------------------------------------------------


def _error_on_sine(d, omega=2 * np.pi * 1.5):
    t = np.arange(d.window_samples + 200) * DT
    v, a = d.run(np.sin(omega * t))
    m = np.isfinite(v)
    td = t[m] - d.delay
    ev = np.max(np.abs(v[m] - omega * np.cos(omega * td)))
    ea = np.max(np.abs(a[m] + omega**2 * np.sin(omega * td)))
    return ev, ea


@pytest.mark.parametrize("case,slopes", [(dict(N=0), (2, 2)), (dict(N=1), (3, 3)), (dict(N=1, delay="zero"), (2, 2))])
def test_model_error_shrinks_with_the_window(case, slopes):
    """Error on a sine ~ T^(gamma + 1 - n): gamma the exactness degree."""
    e1 = _error_on_sine(JacobiDifferentiator(window=0.08, sample_time=DT, **case))
    e2 = _error_on_sine(JacobiDifferentiator(window=0.04, sample_time=DT, **case))
    for k in range(2):
        assert math.log2(e1[k] / e2[k]) == pytest.approx(slopes[k], abs=0.3)


def test_noise_gain_and_its_window_scaling(rng):
    noise = rng.standard_normal(200_000)
    d1 = JacobiDifferentiator(window=0.05, sample_time=DT, N=1)
    d2 = JacobiDifferentiator(window=0.1, sample_time=DT, N=1)
    v, a = fir_twin(noise, d1.weights_velocity, d1.weights_acceleration)   # == d1.run (tested above)
    assert np.nanstd(v) == pytest.approx(d1.noise_gain[0], rel=0.02)
    assert np.nanstd(a) == pytest.approx(d1.noise_gain[1], rel=0.02)
    # std ~ T^-(n + 1/2) at a fixed sample time
    assert d1.noise_gain[0] / d2.noise_gain[0] == pytest.approx(2**1.5, rel=0.03)
    assert d1.noise_gain[1] / d2.noise_gain[1] == pytest.approx(2**2.5, rel=0.03)


# ---------------------------------------------------------------------------
# Interface: run == loop of update, reset, NaN until valid
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("make", [
    lambda: JacobiDifferentiator(window=0.03, sample_time=DT, alpha=2.5, beta=2.0, N=1),
    lambda: DirtyDerivative(tau=0.01, sample_time=DT),
])
def test_run_is_a_loop_of_update(make, rng):
    d = make()
    assert isinstance(d, Differentiator)
    x = np.cumsum(rng.standard_normal(300)) * 1e-3
    v, a = d.run(x)
    d2 = make()
    d2.update(5.0)               # garbage that reset must forget
    d2.reset()
    loop = np.array([d2.update(float(xi)) for xi in x])
    assert np.array_equal(v, loop[:, 0], equal_nan=True) and np.array_equal(a, loop[:, 1], equal_nan=True)
    assert np.all(np.isnan(v[:d.valid_after])) and np.all(np.isfinite(v[d.valid_after:]))
    assert np.all(np.isnan(a[:d.valid_after])) and np.all(np.isfinite(a[d.valid_after:]))


def test_update_rejects_nan():
    for d in (JacobiDifferentiator(window=0.02, sample_time=DT), DirtyDerivative(tau=0.01, sample_time=DT)):
        with pytest.raises(ServoidError, match="position"):
            d.update(float("nan"))


# ---------------------------------------------------------------------------
# Dirty derivative and central differences
# ---------------------------------------------------------------------------


def test_dirty_derivative_delays_are_exact():
    tau = 0.01
    d = DirtyDerivative(tau=tau, sample_time=DT)
    assert (d.delay, d.acceleration_delay, d.valid_after) == (tau, 2 * tau, 1)
    t = np.arange(1000) * DT
    v, a = d.run(0.5 * t**2)                       # steady state after ~40 tau
    assert abs(v[-1] - (t[-1] - tau)) < 1e-9 and abs(a[-1] - 1.0) < 1e-9
    v, a = d.run(t**3 / 6)
    assert abs(a[-1] - (t[-1] - 2 * tau)) < 1e-9  # acceleration exact for cubics at t - 2 tau
    # the velocity is not exact for a cubic: error (tau^2 - h^2/12) x''' = (tau^2 - h^2/12)
    assert v[-1] - 0.5 * (t[-1] - tau) ** 2 == pytest.approx(0.5 * tau**2 - DT**2 / 12, rel=1e-6)


def test_dirty_noise_gain(rng):
    d = DirtyDerivative(tau=0.005, sample_time=DT)
    v, a = d.run(rng.standard_normal(20000))
    assert np.nanstd(v[100:]) == pytest.approx(d.noise_gain[0], rel=0.05)
    assert np.nanstd(a[100:]) == pytest.approx(d.noise_gain[1], rel=0.05)


@pytest.mark.parametrize("tau", [5e-4, 6e-4, 3e-3, 0.05])
def test_dirty_noise_gain_is_the_norm_of_its_impulse_responses(tau):
    # tau = h/2 too (the pole is 0: a plain backward difference)
    d = DirtyDerivative(tau=tau, sample_time=DT)
    x = np.zeros(20000)
    x[1] = 1.0                                     # the first sample only starts the filter, at rest
    v, a = d.run(x)
    assert d.noise_gain == pytest.approx((np.linalg.norm(v[1:]), np.linalg.norm(a[1:])), rel=1e-12)


def test_dirty_noise_gain_of_a_long_time_constant_is_immediate():
    # before: the acceleration's gain convolved two impulse responses truncated at 40 time constants, a cost
    # that grows as (tau / h)^2: 40 s for tau = 5 s at 1 kHz (and hours at 10 kHz)
    import time

    d = DirtyDerivative(tau=5.0, sample_time=DT)
    start = time.perf_counter()
    gv, ga = d.noise_gain
    assert time.perf_counter() - start < 1.0
    # tau >> h: white noise passes at the filters' high-frequency gains, 1/tau and 1/tau^2
    assert (gv, ga) == pytest.approx((1 / 5.0, 1 / 5.0**2), rel=1e-3)


@pytest.mark.parametrize("tau", [5e-4, 1e-3, 0.01, 0.05])
def test_dirty_memory_is_the_reach_of_a_position_jump(tau):
    # before: memory was valid_after = 1 sample, so a held position that resumed with a jump (docs/hardening.md)
    # was skipped for one sample while the filter's velocity and acceleration carried it for ~5 tau
    d = DirtyDerivative(tau=tau, sample_time=DT)
    t = np.arange(4000) * DT
    x = np.sin(3.0 * t)
    j = 500
    jumped = x.copy()
    jumped[j:] += 0.1
    m = d.memory
    last = []
    for clean, hit in zip(d.run(x), d.run(jumped)):
        e = np.abs(hit - clean)[j:] / np.abs(hit - clean)[j:].max()
        assert np.all(e[m:] <= 0.01 * (1 + 1e-9))               # forgotten from `memory` samples on ...
        last.append(e[m - 1])
    assert max(last) > 0.01                                      # ... and not before, in v or a


def test_dirty_memory_of_a_long_time_constant_is_its_continuous_limit_in_bounded_storage():
    # before: four arrays of 40 tau / h samples each (80 MB at tau = 30 s, 1 kHz; 2.5 GB at tau = 100 s)
    import tracemalloc

    from scipy.optimize import brentq

    d = DirtyDerivative(tau=30.0, sample_time=DT)
    tracemalloc.start()
    try:
        m = d.memory
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6
    # tau >> h: the acceleration's step response (1 - t/tau) e^(-t/tau) / tau^2 stays below 1 % from t = u tau on
    u = brentq(lambda u: (u - 1.0) * math.exp(-u) - 0.01, 2.0, 20.0)
    assert m * DT / 30.0 == pytest.approx(u, rel=1e-3)


@pytest.mark.parametrize("tau", [1e-9, 2e-4, 4.99e-4])
def test_dirty_time_constant_below_half_the_sample_time_is_refused(tau):
    # before: accepted; the Tustin pole (2 tau - h)/(2 tau + h) < 0 rang at the Nyquist frequency (tau = 1e-9 s at
    # 1 kHz: a pole of -0.999996, a velocity noise gain 1000 times that of tau = h/2)
    with pytest.raises(ServoidError, match=rf"tau = {tau!r}: shorter than half the sample time .* use tau >= 0.0005 s"):
        DirtyDerivative(tau=tau, sample_time=DT)
    d = DirtyDerivative(tau=DT / 2, sample_time=DT)              # the plain backward difference, delay h/2
    t = np.arange(50) * DT
    v, _ = d.run(t**2)
    np.testing.assert_allclose(v[1:], 2 * (t[1:] - DT / 2), rtol=1e-12)


def test_central_difference():
    t = np.arange(500) * DT
    d = CentralDifference(sample_time=DT)
    v, a = d.run(t**3 / 6 - t)
    assert np.isnan(v[[0, -1]]).all() and np.isnan(a[[0, 1, -2, -1]]).all()
    np.testing.assert_allclose(a[2:-2], t[2:-2], atol=1e-9)       # exact for cubics
    np.testing.assert_allclose(v[1:-1], t[1:-1] ** 2 / 2 - 1, atol=DT**2)  # error h^2/6 x'''
    assert d.delay == 0.0
    with pytest.raises(ServoidError, match="off-line"):
        d.update(1.0)
    f = CentralDifference(sample_time=DT, lowpass_hz=20.0)
    t = np.arange(3000) * DT
    v, a = f.run(np.sin(2 * np.pi * t))
    mid = slice(500, -500)
    np.testing.assert_allclose(v[mid], 2 * np.pi * np.cos(2 * np.pi * t[mid]), atol=1e-3)


# ---------------------------------------------------------------------------
# Bad arguments
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kwargs,name", [
    (dict(window=0.05, sample_time=0.0), "sample_time"),
    (dict(window=-1.0, sample_time=DT), "window"),
    (dict(window=0.0505, sample_time=DT), "window"),
    (dict(window=0.003, sample_time=DT), "window"),
    (dict(window=0.05, sample_time=DT, alpha=1.0), "alpha"),
    (dict(window=0.05, sample_time=DT, beta=float("nan")), "beta"),
    (dict(window=0.05, sample_time=DT, alpha="2"), "alpha"),
    (dict(window=0.05, sample_time=DT, N=-1), "N"),
    (dict(window=0.05, sample_time=DT, N=1.5), "N"),
    (dict(window=0.05, sample_time=DT, delay="small"), "delay"),
    (dict(window=0.05, sample_time=DT, delay=0.06), "delay"),
    (dict(window=0.05, sample_time=DT, delay=True), "delay"),
    (dict(window=0.05, sample_time=DT, interpolation_degree=0), "interpolation_degree"),
])
def test_jacobi_bad_arguments(kwargs, name):
    with pytest.raises(ServoidError, match=name):
        JacobiDifferentiator(**kwargs)


def test_window_message_names_the_fix():
    with pytest.raises(ServoidError, match=r"0\.05 s and 0\.051 s"):
        JacobiDifferentiator(window=0.0505, sample_time=DT)


@pytest.mark.parametrize("window, samples", [(0.0025, "2.5"), (0.0031, "3.1"), (0.002, "2")])
def test_a_window_too_short_for_the_stencil_says_so(window, samples):
    # before: 0.0025 s (2.5 samples, the stencil needs 4) read "must be a whole number of sample intervals; nearest
    # valid windows are 0.004 s and 0.004 s"
    with pytest.raises(ServoidError) as err:
        JacobiDifferentiator(window=window, sample_time=DT)
    msg = str(err.value)
    assert msg.startswith(f"window = {window!r}: spans {samples} sample intervals, fewer than the 4") \
        and "use window >= 0.004 s" in msg and "0.004 s and 0.004 s" not in msg
    JacobiDifferentiator(window=0.004, sample_time=DT)           # the window it names is accepted


@pytest.mark.parametrize("make,name", [
    (lambda: DirtyDerivative(tau=0.0, sample_time=DT), "tau"),
    (lambda: DirtyDerivative(tau=0.01, sample_time=-1), "sample_time"),
    (lambda: CentralDifference(sample_time=DT, lowpass_hz=600.0), "lowpass_hz"),
    (lambda: CentralDifference(sample_time=DT, lowpass_order=0), "lowpass_order"),
    (lambda: CentralDifference(sample_time=DT).run(np.ones((3, 3))), "positions"),
    (lambda: CentralDifference(sample_time=DT).run([0.0, 1.0, np.nan, 2.0, 3.0]), "positions"),
    # before: "x: has 10 samples but sosfiltfilt pads 12 samples ...", naming neither positions nor lowpass_order
    (lambda: CentralDifference(sample_time=DT, lowpass_hz=10.0).run(np.zeros(12)), "positions: has 12 samples.*"
                                                                                  "lowpass_order = 4"),
    (lambda: make_differentiator({"kind": "magic"}, DT), "kind"),
    (lambda: make_differentiator({"kind": "dirty", "window": 0.1}, DT), "window"),
    (lambda: make_differentiator("dirty", DT), "spec"),
])
def test_other_bad_arguments(make, name):
    with pytest.raises(ServoidError, match=name):
        make()


# ---------------------------------------------------------------------------
# compare_differentiators
# ---------------------------------------------------------------------------


def _log(n=2500, quantum=0.0):
    t = np.arange(n) * DT
    w = 2 * np.pi * 0.7
    x = np.sin(w * t) + 0.3 * np.sin(2.3 * w * t)
    pos = quantum * np.rint(x / quantum) if quantum else x
    return SimpleNamespace(t=t, sample_time=DT, position=pos,
                           true_velocity=w * np.cos(w * t) + 0.69 * w * np.cos(2.3 * w * t),
                           true_acceleration=-(w**2) * np.sin(w * t) - 0.3 * (2.3 * w) ** 2 * np.sin(2.3 * w * t))


def test_compare_rows_and_delayed_errors():
    specs = [{"kind": "jacobi", "window": 0.05, "N": 1},
             {"kind": "dirty", "tau": 0.01},
             {"kind": "algebraic", "window": 0.2},
             {"kind": "central", "label": "cd"}]
    tab = compare_differentiators(_log(), specs, settle=0.5, end_margin=0.1)
    assert [r[0] for r in tab.rows] == [spec_label(s) for s in specs[:3]] + ["cd"]
    assert len(tab.columns) == len(tab.rows[0]) == 11
    jac, dirty, alg, cd = tab.rows
    assert jac[1] == jac[2] == pytest.approx(25 * (1 - 1 / math.sqrt(7)))
    assert (dirty[1], dirty[2]) == (10.0, 20.0)
    # a noise-free smooth signal: the Jacobi estimate is nearly exact at its delay, not at the same instant
    assert jac[5] < 0.05 and jac[9] < 0.5 and jac[3] > 1.0
    assert dirty[5] < dirty[3]
    assert alg[3] < 0.05 and cd[3] < 0.05
    assert "percent" in tab.note and tab.to_markdown().startswith("**")


def test_compare_takes_numpy_numbers_and_any_sequence_of_specs():
    # before: settle = np.float32(1.0) was refused as "settle = 1.0: give the seconds to skip at the start (>= 0)",
    # end_margin = np.int64(0) likewise, and a generator of specs raised "object of type 'generator' has no len()"
    specs = [{"kind": "jacobi", "window": 0.05, "N": 1}, {"kind": "dirty", "tau": 0.01}]
    want = compare_differentiators(_log(), specs, settle=1.0, end_margin=0.0)
    got = compare_differentiators(_log(), (s for s in specs), settle=np.float32(1.0), end_margin=np.int64(0))
    assert got.rows == want.rows
    for one in (specs[1], None):                 # one spec, not a list of them (its keys read as specs before)
        with pytest.raises(ServoidError, match="specs = .*: give a list of differentiator specs"):
            compare_differentiators(_log(), one)


def test_compare_bad_input():
    with pytest.raises(ServoidError, match="true_velocity"):
        compare_differentiators(SimpleNamespace(position=np.zeros(10), sample_time=DT), [{"kind": "dirty", "tau": 1}])
    with pytest.raises(ServoidError, match="settle"):
        compare_differentiators(_log(300), [{"kind": "dirty", "tau": 0.01}], settle=1.0)


def test_benchmark_specs_build():
    for spec in BENCHMARK_SPECS:
        d = make_differentiator(spec, DT)
        assert d.delay >= 0.0 and spec_label(spec)


@pytest.mark.slow
def test_benchmark_runs():
    from servoid.experiments.differentiators import run_benchmark

    tab = run_benchmark()
    assert len(tab.rows) == len(BENCHMARK_SPECS)


@pytest.mark.parametrize("d", [
    pytest.param(lambda: AlgebraicDifferentiator(window=0.2, sample_time=DT), id="algebraic"),
    pytest.param(lambda: JacobiDifferentiator(window=0.05, sample_time=DT, N=1, delay=np.float64(0.01),
                                              interpolation_degree=2), id="jacobi-degree-given"),
    pytest.param(lambda: JacobiDifferentiator(window=0.05, sample_time=DT, alpha=1.5, beta=3), id="jacobi"),
    pytest.param(lambda: DirtyDerivative(tau=0.01, sample_time=DT), id="dirty"),
    pytest.param(lambda: CentralDifference(sample_time=DT, lowpass_hz=30.0), id="central"),
])
def test_repr_rebuilds_the_same_differentiator(d):
    # before: AlgebraicDifferentiator printed as <... object at 0x...>, and a Jacobi filter built with
    # interpolation_degree printed without it (its repr built a filter of other taps)
    import servoid.derivatives as sd

    d = d()
    again = eval(repr(d), vars(sd))
    assert type(again) is type(d) and repr(again) == repr(d)
    x = np.sin(np.arange(400) * 0.02) + 0.3 * np.arange(400) * DT
    for a, b in zip(d.run(x), again.run(x)):
        np.testing.assert_array_equal(a, b)


def test_central_difference_takes_numpy_numbers():
    # before: lowpass_order = np.int64(4) (a value read from an array or a config) was refused as
    # "lowpass_order = 4: give the Butterworth order as a whole number >= 1", and lowpass_hz = np.float32(10)
    # as outside 0 - 500 Hz
    x = np.sin(np.arange(2000) * 0.01)
    want = CentralDifference(sample_time=DT, lowpass_hz=10.0, lowpass_order=4).run(x)
    got = CentralDifference(sample_time=DT, lowpass_hz=np.float32(10.0), lowpass_order=np.int64(4)).run(x)
    for a, b in zip(want, got):
        np.testing.assert_array_equal(a, b)
    for bad in (np.True_, 2.0, np.int64(0)):
        with pytest.raises(ServoidError, match="lowpass_order"):
            CentralDifference(sample_time=DT, lowpass_order=bad)


@pytest.mark.parametrize("feed, name", [
    (lambda d: d.run(["0.1", "x"]), "positions"),
    (lambda d: d.run([[0.0, 1.0], [2.0, 3.0]]), "positions"),
    (lambda d: d.run(None), "positions"),
    (lambda d: d.update("x"), "position = 'x' at sample 0"),
    (lambda d: d.update(None), "position = None at sample 0"),
])
@pytest.mark.parametrize("make", [
    lambda: AlgebraicDifferentiator(window=0.02, sample_time=DT),
    lambda: JacobiDifferentiator(window=0.02, sample_time=DT),
    lambda: DirtyDerivative(tau=0.01, sample_time=DT),
], ids=["algebraic", "jacobi", "dirty"])
def test_input_that_is_not_numbers_is_named(make, feed, name):
    # before: numpy's "could not convert string to float: 'x'" or float()'s TypeError, naming neither the
    # argument nor the sample, and a 2-D record a plain ValueError
    with pytest.raises(ServoidError, match=name):
        feed(make())


@pytest.mark.parametrize("make", [
    lambda: JacobiDifferentiator(window=0.05, sample_time=1e-3),
    lambda: JacobiDifferentiator(window=0.05, sample_time=1e-3, delay="zero"),
    lambda: JacobiDifferentiator(window=0.03, sample_time=1e-3, alpha=2.5, beta=3.0, N=1),
    lambda: AlgebraicDifferentiator(window=0.05, sample_time=1e-3),
    lambda: AlgebraicDifferentiator(window=0.2, sample_time=1e-3),
])
def test_memory_covers_every_estimate_a_corrupted_sample_reaches(make):
    """``memory`` is how many estimates, from a sample on, can read it (the fault handling skips that many after a
    held position).  A Jacobi filter reads ``M + 1`` samples and its memory said ``M``: one estimate whose window
    still held the bad sample got through.  A spike placed anywhere changes no estimate from ``memory`` samples
    after it on."""
    d = make()
    x = np.sin(np.linspace(0.0, 3.0, 1500))
    d.reset()
    base = d.run(x)
    for j in (400, 611, 777):
        y = x.copy()
        y[j] += 1.0
        d.reset()
        out = d.run(y)
        moved = [~((a == b) | (np.isnan(a) & np.isnan(b))) for a, b in zip(out, base)]
        hit = np.flatnonzero(moved[0] | moved[1])
        assert hit.min() >= j and hit.max() < j + d.memory, (j, hit.max() - j, d.memory)
