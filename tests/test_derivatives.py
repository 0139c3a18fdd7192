"""Tests of servoid.derivatives (resetting algebraic differentiator, eqs. (53)-(56))."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from servoid.derivatives import AlgebraicDifferentiator, Differentiator
from servoid.derivatives.algebraic import (
    BOUNDARY_A_V,
    BOUNDARY_A_X,
    BOUNDARY_V,
    INTERPOLATION_WEIGHTS,
    KERNEL_A,
    KERNEL_V,
    resetting_estimate,
)
from servoid.errors import ServoidError

sp = pytest.importorskip("sympy")


# ---------------------------------------------------------------------------
# 1. Symbolic exactness of (53) and the corrected (54)
# ---------------------------------------------------------------------------

T, TR, SIG = sp.symbols("t t_r sigma", real=True)
TAU = T - TR
A_COEF = sp.symbols("a0:7")

# (coefficient, order n of the iterated integral, power m of tau) of (53)
TERMS_V = ((-720, 5, 0), (4320, 4, 1), (-5400, 3, 2), (2400, 2, 3), (-450, 1, 4))
# corrected (54): orders 4, 3, 2, 1 -- printed: 4, 3, 1, 1
TERMS_A = ((-720, 4, 0), (4320, 3, 1), (-5400, 2, 2), (2400, 1, 3))
TERMS_A_PRINTED = ((-720, 4, 0), (4320, 3, 1), (-5400, 1, 2), (2400, 1, 3))


def _iterated_integral(f, n):
    """n-fold iterated integral from t_r to t of f(sigma), by repeated integration."""
    g = sp.expand(f)
    for _ in range(n):
        prim = sp.Poly(g, SIG).integrate().as_expr()
        g = sp.expand(prim - prim.subs(SIG, TR))
    return g.subs(SIG, T)


@functools.lru_cache(maxsize=None)
def _numerator(x, terms):
    """sum c * int^(n) (sigma - t_r)^m x(sigma)."""
    return sum(c * _iterated_integral((SIG - TR) ** m * x, n) for c, n, m in terms)


def _poly(degree):
    return sum(A_COEF[i] * SIG**i for i in range(degree + 1))


def _num_v53(x):
    """tau^6 * v_hat of (53)."""
    return _numerator(x, TERMS_V) + 30 * TAU**5 * x.subs(SIG, T)


def _num_a54(x, terms=TERMS_A):
    """tau^6 * a_hat of (54) without the velocity term 24 tau^5 v."""
    return _numerator(x, terms) - 300 * TAU**4 * x.subs(SIG, T)


def _is_zero(expr):
    return sp.expand(expr) == 0


def _v53_exact(x):
    return _is_zero(_num_v53(x) - TAU**6 * sp.diff(x, SIG).subs(SIG, T))


def _a54_exact(x, velocity, terms=TERMS_A):
    """velocity: 'exact' (v = x'(t)) or 'v53' (v from (53))."""
    acc = sp.diff(x, SIG, 2).subs(SIG, T)
    if velocity == "exact":
        v = sp.diff(x, SIG).subs(SIG, T)
        return _is_zero(_num_a54(x, terms) + 24 * TAU**5 * v - TAU**6 * acc)
    # tau * (tau^6 a_hat) = tau * num_a54 + 24 * (tau^6 v_hat)
    return _is_zero(TAU * _num_a54(x, terms) + 24 * _num_v53(x) - TAU**7 * acc)


def test_symbolic_53_exact_for_degree_5_not_6():
    assert _v53_exact(_poly(5))
    assert not _v53_exact(_poly(6))


def test_symbolic_corrected_54_exact_for_degree_5_not_6():
    # with the exact velocity and with the velocity estimate (53)
    assert _a54_exact(_poly(5), "exact")
    assert _a54_exact(_poly(5), "v53")
    assert not _a54_exact(_poly(6), "exact")
    assert not _a54_exact(_poly(6), "v53")


def test_symbolic_misprinted_54_is_not_exact():
    assert not _a54_exact(_poly(5), "exact", TERMS_A_PRINTED)
    assert not _a54_exact(_poly(5), "v53", TERMS_A_PRINTED)
    # not even for a constant position (with v = 0)
    assert not _is_zero(_num_a54(sp.Integer(1) + 0 * SIG, TERMS_A_PRINTED))
    # while the corrected one annihilates constants
    assert _is_zero(_num_a54(sp.Integer(1) + 0 * SIG))


def test_symbolic_54_coefficients_are_unique():
    """With the corrected orders, exactness on 1, s, ..., s^5 fixes all six coefficients."""
    c = sp.symbols("c1:7")
    s, tau = sp.symbols("s tau", positive=True)
    eqs = []
    for i in range(6):
        x = s**i

        def cauchy(n, f):
            return sp.integrate((tau - s) ** (n - 1) * f, (s, 0, tau)) / sp.factorial(n - 1)

        num = (
            c[0] * cauchy(4, x) + c[1] * cauchy(3, s * x) + c[2] * cauchy(2, s**2 * x)
            + c[3] * cauchy(1, s**3 * x) + c[4] * tau**4 * tau**i + c[5] * tau**5 * i * tau ** (i - 1)
        )
        eqs.append(sp.expand(num / tau ** (4 + i) - i * (i - 1)))
    sol = sp.solve(eqs, c, dict=True)
    assert sol == [dict(zip(c, [-720, 4320, -5400, 2400, -300, 24]))]


def test_kernel_moment_form_matches_iterated_integrals():
    """KERNEL_V / KERNEL_A reproduce the numerators of (53) and (54) for a generic polynomial."""
    x = _poly(5)
    s = sp.symbols("s")
    x_of_s = x.subs(SIG, TR + s)
    moments = []
    for j in range(5):
        prim = sp.Poly(s**j * x_of_s, s).integrate()
        moments.append(sp.expand(prim.as_expr().subs(s, TAU)))
    kv = sum(sp.nsimplify(KERNEL_V[j]) * TAU ** (4 - j) * moments[j] for j in range(5))
    ka = sum(sp.nsimplify(KERNEL_A[j]) * TAU ** (3 - j) * moments[j] for j in range(5))
    assert sp.expand(kv - _numerator(x, TERMS_V)) == 0
    assert sp.expand(ka - _numerator(x, TERMS_A)) == 0
    assert (BOUNDARY_V, BOUNDARY_A_X, BOUNDARY_A_V) == (30.0, -300.0, 24.0)


def test_interpolation_weights_exact():
    u = sp.symbols("u")
    nodes = [0, -1, -2, -3, -4, -5]
    for i in range(6):
        basis = sp.prod([(u - nk) / (nodes[i] - nk) for k, nk in enumerate(nodes) if k != i])
        for m in range(5):
            # u' = u + 1 in [0, 1] over the newest interval u in [-1, 0]
            prim = sp.Poly((u + 1) ** m * basis, u).integrate()
            w = prim.eval(0) - prim.eval(-1)
            assert abs(float(w) - INTERPOLATION_WEIGHTS[m, i]) <= 1e-16


# ---------------------------------------------------------------------------
# 2. Discrete exactness on a degree-5 polynomial
# ---------------------------------------------------------------------------


def test_discrete_exact_on_degree_5_polynomial():
    rng = np.random.default_rng(20180316)
    dt = 1e-3
    t = np.arange(3001) * dt
    # O(1) on [0, 3] s: x = sum c_i (t / 3)^i with c_i ~ N(0, 1)
    p = np.polynomial.Polynomial(rng.standard_normal(6))(np.polynomial.Polynomial([0.0, 1.0 / 3.0]))
    x, v_true, a_true = p(t), p.deriv()(t), p.deriv(2)(t)
    d = AlgebraicDifferentiator(window=0.5, sample_time=dt)
    v, a = d.run(x)
    ok = slice(d.valid_after, None)
    ev = np.max(np.abs(v[ok] - v_true[ok])) / np.max(np.abs(v_true))
    ea = np.max(np.abs(a[ok] - a_true[ok])) / np.max(np.abs(a_true))
    assert ev < 1e-5 and ea < 1e-4  # requirement
    assert ev < 1e-10 and ea < 1e-8  # achieved (about 1e-12 and 1e-10)


# ---------------------------------------------------------------------------
# 3. Order of the discretisation error on a non-polynomial signal
# ---------------------------------------------------------------------------


def _signal(t):
    return np.sin(3.0 * t) + 0.5 * np.cos(7.0 * t + 1.0)


def _continuous_estimate(t_r, tau):
    """Continuous-time (53)/(54) with moments by 48-point Gauss-Legendre (machine precision)."""
    nodes, weights = np.polynomial.legendre.leggauss(48)
    s = 0.5 * tau * (nodes + 1.0)
    w = 0.5 * tau * weights
    x_r = _signal(t_r)
    xs = _signal(t_r + s) - x_r
    mu = np.array([np.sum(w * s**j * xs) / tau ** (j + 1) for j in range(5)])
    xt = _signal(t_r + tau) - x_r
    v = (KERNEL_V @ mu + BOUNDARY_V * xt) / tau
    a = (KERNEL_A @ mu + BOUNDARY_A_X * xt + BOUNDARY_A_V * tau * v) / tau**2
    return v, a


def test_discretisation_error_order():
    t_r = 0.4
    taus = np.array([0.2, 0.4, 0.6, 0.8])
    ref = np.array([_continuous_estimate(t_r, tau) for tau in taus])
    dts = np.array([0.04, 0.02, 0.01, 0.005])
    errs = []
    for dt in dts:
        t = np.arange(int(round((t_r + taus[-1]) / dt)) + 1) * dt
        v, a = resetting_estimate(_signal(t), sample_time=dt, reset_index=int(round(t_r / dt)))
        idx = np.round((t_r + taus) / dt).astype(int)
        errs.append([np.max(np.abs(v[idx] - ref[:, 0])), np.max(np.abs(a[idx] - ref[:, 1]))])
    errs = np.array(errs)
    slope_v = np.polyfit(np.log(dts), np.log(errs[:, 0]), 1)[0]
    slope_a = np.polyfit(np.log(dts), np.log(errs[:, 1]), 1)[0]
    assert slope_v >= 2.0 and slope_a >= 2.0  # requirement
    assert slope_v >= 5.0 and slope_a >= 5.0  # achieved: about 6 (degree-5 interpolant)


# ---------------------------------------------------------------------------
# 4. run == repeated update
# ---------------------------------------------------------------------------


def test_run_equals_repeated_update_bitwise():
    rng = np.random.default_rng(4)
    dt = 1e-3
    x = np.cumsum(rng.standard_normal(400)) * 1e-3 + np.sin(np.arange(400) * dt * 5.0)
    d = AlgebraicDifferentiator(window=0.04, sample_time=dt)
    v_run, a_run = d.run(x)
    d.reset()
    pairs = [d.update(float(xi)) for xi in x]
    v_upd = np.array([p[0] for p in pairs])
    a_upd = np.array([p[1] for p in pairs])
    assert np.array_equal(v_run, v_upd, equal_nan=True)
    assert np.array_equal(a_run, a_upd, equal_nan=True)
    assert np.array_equal(np.isnan(v_run), np.isnan(v_upd))
    # run twice gives the same (run resets)
    v2, a2 = d.run(x)
    assert np.array_equal(v_run, v2, equal_nan=True) and np.array_equal(a_run, a2, equal_nan=True)


# ---------------------------------------------------------------------------
# 5. Validity and switching
# ---------------------------------------------------------------------------


def test_nan_before_valid_after_and_switching_rule():
    rng = np.random.default_rng(5)
    dt = 1e-3
    n = 160
    x = np.sin(np.arange(n) * dt * 20.0) + 1e-4 * rng.standard_normal(n)
    d = AlgebraicDifferentiator(window=0.02, sample_time=dt)
    h = d.half_window_samples
    assert h == 10
    assert d.valid_after == 5 + h
    assert d.delay == 0.0
    assert isinstance(d, Differentiator)
    v, a = d.run(x)
    assert np.all(np.isnan(v[: d.valid_after])) and np.all(np.isnan(a[: d.valid_after]))
    assert np.all(np.isfinite(v[d.valid_after :])) and np.all(np.isfinite(a[d.valid_after :]))

    # A resets at 5, 5+2h, ...; B at 5+h, 5+3h, ...; the output at sample k
    # is the estimator whose age lies in [h, 2h).
    singles = {}
    for k in range(d.valid_after, n):
        age_a = (k - 5) % (2 * h)
        age = age_a if age_a >= h else (k - 5 - h) % (2 * h)
        assert h <= age < 2 * h
        r = k - age
        if r not in singles:
            singles[r] = resetting_estimate(x, sample_time=dt, reset_index=r)
        assert v[k] == singles[r][0][k] and a[k] == singles[r][1][k]
    # the estimator near its reset would give a different (worse) value
    k = 5 + 2 * h + 1
    assert v[k] != resetting_estimate(x, sample_time=dt, reset_index=5 + 2 * h)[0][k]


# ---------------------------------------------------------------------------
# 6. Bad arguments
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [0.0, -0.5, math.nan, math.inf, "abc", None])
def test_bad_window_or_sample_time(bad):
    with pytest.raises(ValueError, match="window"):
        AlgebraicDifferentiator(window=bad, sample_time=1e-3)
    with pytest.raises(ValueError, match="sample_time"):
        AlgebraicDifferentiator(window=0.5, sample_time=bad)


def test_window_not_integer_number_of_samples():
    with pytest.raises(ValueError, match="window") as info:
        AlgebraicDifferentiator(window=0.5005, sample_time=1e-3)
    msg = str(info.value)
    assert "0.5005" in msg and "0.5" in msg and "0.502" in msg
    # within 1e-6 relative tolerance is accepted
    assert AlgebraicDifferentiator(window=0.5 * (1 + 1e-9), sample_time=1e-3).half_window_samples == 250


def test_window_too_short():
    with pytest.raises(ValueError, match="window") as info:
        AlgebraicDifferentiator(window=0.01, sample_time=1e-3)
    assert "0.012" in str(info.value)
    assert AlgebraicDifferentiator(window=0.012, sample_time=1e-3).half_window_samples == 6


def test_keyword_only_and_bad_inputs():
    with pytest.raises(TypeError):
        AlgebraicDifferentiator(0.5, 1e-3)  # type: ignore[misc]
    d = AlgebraicDifferentiator(window=0.02, sample_time=1e-3)
    with pytest.raises(ValueError, match="position"):
        d.update(math.nan)
    with pytest.raises(ValueError, match="positions"):
        d.run(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="reset_index"):
        resetting_estimate(np.zeros(20), sample_time=1e-3, reset_index=3)


@pytest.mark.parametrize("positions, reset_index, message", [
    ([0.0, 1.0, math.nan] + [1.0] * 20, 5, "positions: sample 2 is nan"),
    (["0.1", "a"], 5, "positions: cannot be read as an array of numbers"),
    (np.zeros(20), None, "reset_index = None"),
])
def test_single_estimator_refuses_bad_input_by_name(positions, reset_index, message):
    # before: a NaN sample (even before the reset: it is in the stencil) made every estimate NaN without a word;
    # a string numpy's "could not convert string to float"; reset_index = None int()'s TypeError
    with pytest.raises(ServoidError, match=message):
        resetting_estimate(positions, sample_time=1e-3, reset_index=reset_index)


# ---------------------------------------------------------------------------
# 7. Constant offset invariance
# ---------------------------------------------------------------------------


def test_constant_offset_invariance():
    dt = 1e-3
    t = np.arange(2000) * dt
    x = _signal(t)
    d = AlgebraicDifferentiator(window=0.5, sample_time=dt)
    ok = slice(d.valid_after, None)
    v, a = d.run(x)
    v_off, a_off = d.run(x + 1e4)
    assert np.max(np.abs(v_off[ok] - v[ok])) < 1e-9 * np.max(np.abs(v[ok]))
    assert np.max(np.abs(a_off[ok] - a[ok])) < 1e-9 * np.max(np.abs(a[ok]))
    # the remaining difference is only the rounding of x + 1e4 itself: on a
    # signal that x + 1e4 represents exactly, the estimates are bitwise equal.
    xq = np.round(x * 2.0**36) / 2.0**36
    assert np.array_equal((xq + 1e4) - 1e4, xq)
    vq, aq = d.run(xq)
    vq_off, aq_off = d.run(xq + 1e4)
    assert np.array_equal(vq, vq_off, equal_nan=True) and np.array_equal(aq, aq_off, equal_nan=True)


@pytest.mark.parametrize("offset", [0.0, 1e3, 1e6])
def test_shared_interval_integrals_lose_nothing_to_a_large_position(offset):
    """Both estimators' moments come from one set of interval integrals about the newest sample plus
    ``(x_k - x_r) sigma_m``.  Against the increments in exact rationals (of the same float inputs), the error stays
    at rounding of the *differences* (``|x_{k-i} - x_r|``), whatever the position's magnitude: a form that summed
    the raw positions would be off by about ``eps |x|``, 1e-10 relative at a 1e6 offset."""
    from fractions import Fraction

    from servoid.derivatives.algebraic import INTERPOLATION_SUMS
    from servoid.derivatives.kernels import STENCIL, _interval_integrals, _moments_step

    W = [[Fraction(float(w)) for w in row] for row in INTERPOLATION_WEIGHTS]
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(200):
        x_r = offset + rng.normal()
        buf = x_r + rng.normal(scale=rng.choice([1e-3, 1.0, 30.0])) + np.cumsum(rng.normal(scale=1e-3, size=STENCIL))
        n = int(rng.integers(1, 700))
        q = np.zeros(5)
        moments = np.zeros(5)
        _interval_integrals(q, buf, INTERPOLATION_WEIGHTS)
        _moments_step(moments, q, buf[0], x_r, n, INTERPOLATION_SUMS)
        s = Fraction(n - 1)
        d = [Fraction(float(b)) - Fraction(float(x_r)) for b in buf]
        qe = [sum(W[m][i] * d[i] for i in range(STENCIL)) for m in range(5)]
        qa = [sum(abs(W[m][i] * d[i]) for i in range(STENCIL)) for m in range(5)]
        for j in range(5):
            exact = sum(math.comb(j, m) * s ** (j - m) * qe[m] for m in range(j + 1))
            scale = sum(math.comb(j, m) * s ** (j - m) * qa[m] for m in range(j + 1))
            worst = max(worst, float(abs(Fraction(float(moments[j])) - exact) / scale))
    assert worst < 1e-14, worst


def test_white_noise_reaches_the_estimates_as_sigma_over_the_window_and_its_square(rng):
    """docs/differentiator.md, "Window vs noise": at 1 kHz with sigma = 1e-3 the std of v is about 0.43, 0.21, 0.11
    and of a about 95, 23, 5.7 for windows of 0.1, 0.2, 0.4 s: sigma / window and sigma / window^2."""
    x = 1e-3 * rng.standard_normal(20_000)
    std = {}
    for window in (0.1, 0.2, 0.4):
        v, a = AlgebraicDifferentiator(window=window, sample_time=1e-3).run(x)
        std[window] = (np.nanstd(v), np.nanstd(a))
    for window, (sv, sa) in zip((0.1, 0.2, 0.4), ((0.43, 95.0), (0.21, 23.0), (0.11, 5.7))):
        assert std[window][0] == pytest.approx(sv, rel=0.1) and std[window][1] == pytest.approx(sa, rel=0.1), std
    for short, long in ((0.1, 0.2), (0.2, 0.4)):
        assert std[short][0] / std[long][0] == pytest.approx(2.0, rel=0.1)
        assert std[short][1] / std[long][1] == pytest.approx(4.0, rel=0.1)
