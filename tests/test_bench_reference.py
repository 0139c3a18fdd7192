"""The independent reference loop of the speed benchmark (``servoid.experiments.bench_reference``).

Cheap enough to run with ``NUMBA_DISABLE_JIT=1`` (a few seconds per test).
"""

import numpy as np

from servoid.experiments import bench_reference as br


def test_estimates_converge_on_a_2000_sample_record():
    # the benchmark's 20 s at 10 ms (2001 samples; the 0.7 s window is 35 samples per half)
    history = br.reference_estimates(2001, sample_time=0.01)
    truth = np.array(br.BENCHMARK["theta"])
    theta0 = np.array(br.BENCHMARK["theta0"])
    np.testing.assert_array_equal(history[0], theta0)       # no update before the first derivatives
    assert np.all(np.isfinite(history))
    start = np.abs(theta0 - truth) / truth                  # 50 % each
    final = np.abs(history[-1] - truth) / truth
    assert np.all(final < 0.05), final
    assert np.all(final < 0.1 * start), final
    # and they got there, not just passed by: the last 5 s stay within 5 %
    late = np.abs(history[-500:] - truth) / truth
    assert late.max() < 0.05, late.max(axis=0)


def test_reference_run_times_a_2000_sample_record():
    res = br.reference_run(2000, repeats=1)
    assert res.theta.shape == (4,) and np.all(np.isfinite(res.theta))
    assert res.seconds > 0 and np.isclose(res.ns_per_sample, res.seconds / 2000 * 1e9)


def test_differentiator_is_exact_on_degree_5_polynomials():
    h, half, n = 1e-3, 20, 200
    rng = np.random.default_rng(3)
    coef = rng.normal(size=6)
    t = 0.25 + np.arange(n) * h
    x = np.polynomial.polynomial.polyval(t, coef)
    v = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef))
    a = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyder(coef, 2))
    W = br.interpolation_weights()
    buf, M, xr = np.zeros(6), np.zeros((2, 5)), np.zeros(2)
    valid = []
    for k in range(n):
        buf[1:] = buf[:-1].copy()
        buf[0] = x[k]
        vs, acc, ok = br._differentiate(k, buf, W, half, M, xr)
        assert ok == (k >= 5 + half)
        if ok:
            valid.append((vs / h - v[k], acc / h**2 - a[k]))
    err = np.abs(np.array(valid))
    assert err[:, 0].max() < 1e-7 * np.abs(v).max()
    assert err[:, 1].max() < 1e-5 * np.abs(a).max()
    # a degree-6 term is not reproduced (the test can fail): the velocity error is visible
    x6 = x + 50.0 * (t - 0.3) ** 6
    buf, M, xr = np.zeros(6), np.zeros((2, 5)), np.zeros(2)
    worst = 0.0
    for k in range(n):
        buf[1:] = buf[:-1].copy()
        buf[0] = x6[k]
        vs, acc, ok = br._differentiate(k, buf, W, half, M, xr)
        if ok:
            worst = max(worst, abs(vs / h - v[k] - 300.0 * (t[k] - 0.3) ** 5))
    assert worst > 1e3 * err[:, 0].max()


def test_the_two_implementations_agree():
    """The hand-written loop and servoid's public pipeline (simulate, then identify), written apart, on the
    benchmark at 10 ms: the same estimates along the whole record, to rounding (a cross-check of both)."""
    import copy

    import servoid
    from servoid.io.config import parse_config

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("servo-benchmark")).raw)
    raw["simulation"]["sample_time"] = 0.01
    raw["identifier"]["uncertainty"] = "none"
    cfg = parse_config(raw)
    result = servoid.identify(servoid.simulate(cfg), cfg)
    history = br.reference_estimates(2001, sample_time=0.01)
    ours = result.history.theta
    assert ours.shape == history.shape == (2001, 4)
    # (relative to each parameter's own scale: an estimate crossing zero on its way is compared absolutely)
    scale = np.abs(history).max(axis=0)
    worst = np.max(np.abs(ours - history) / (np.abs(history) + scale))
    assert worst < 1e-8, worst
    # and both moved: the agreement is not that of two estimates left at theta0
    assert np.all(np.abs(history[-1] - np.array(br.BENCHMARK["theta0"])) > 0.1 * np.abs(history[-1]))
