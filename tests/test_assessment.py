"""Per-parameter standard deviations and warnings that name the parameter (servoid.assessment)."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pytest

from conftest import JIT_DISABLED, slow_without_jit

from servoid.api import identify, simulate
from servoid.assessment import assess, correlation_time, score_covariance
from servoid.derivatives.config import DifferentiatorConfig
from servoid.estimators import EstimatorHistory
from servoid.identification import build_estimator, derivatives_for
from servoid.io.config import parse_config

# a small servo with gravity, 8 s at 1 kHz (fast enough without JIT)
RAW = {
    "plant": {"parameters": ["a", "b", "c", "beta"], "regressor": ["-velocity", "input", "-sin(position)", "1"],
              "theta": [1.0, 40.0, 10.0, 0.8]},
    "controller": {"kp": 2.0, "kd": 0.3, "reference_velocity": True},
    "reference": {"kind": "sines", "amplitudes": [0.6, 0.4], "frequencies": [1.3, 4.1]},
    "sensor": {"encoder_ppr": 4000, "noise_std": 2e-4, "seed": 3},
    "simulation": {"duration": 8.0, "sample_time": 0.001},
    "identifier": {"theta0": [0.7, 50.0, 8.0, 1.0]},
}


def _cfg(**changes):
    """The test config; constructed regressions (no record to replay) use the sandwich std."""
    raw = copy.deepcopy(RAW)
    raw.setdefault("identifier", {}).setdefault("uncertainty", "sandwich")
    for sec, kv in changes.items():
        raw.setdefault(sec, {}).update(kv)
    return parse_config(raw)


def _kinds(warnings):
    return " | ".join(warnings)


def _linear_case(seed, n=4000, noise=0.05, coloured=False):
    """y = phi . theta + noise on a two-parameter linear regression (optionally coloured noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    phi = np.column_stack([np.sin(2 * np.pi * 0.7 * t) + 0.3 * rng.standard_normal(n), np.ones(n)])
    e = rng.standard_normal(n) * noise
    if coloured:
        e = np.convolve(e, np.ones(25) / 5.0, mode="same")
    return phi, phi @ np.array([2.0, -0.5]) + e


def test_score_covariance_white_matches_textbook():
    phi, y = _linear_case(0)
    theta = np.linalg.lstsq(phi, y, rcond=None)[0]
    sc = score_covariance(phi, y, theta)
    r = y - phi @ theta
    textbook = np.sqrt(np.diag(np.linalg.inv(phi.T @ phi)) * (r @ r) / (len(y) - 2))
    got = np.sqrt(np.diag(sc["cov"])) * sc["tfactor"]
    assert np.allclose(got, textbook, rtol=0.35)


def test_correlated_residual_widens_the_std():
    phi, y = _linear_case(1, coloured=True)
    theta = np.linalg.lstsq(phi, y, rcond=None)[0]
    sc = score_covariance(phi, y, theta)
    r = y - phi @ theta
    white = np.sqrt(np.diag(np.linalg.inv(phi.T @ phi)) * (r @ r) / (len(y) - 2))
    assert correlation_time(r) > 5
    assert np.all(np.sqrt(np.diag(sc["cov"])) > 2.0 * white)


def test_std_covers_the_truth_across_seeds():
    """Statistical: the 95 % interval holds the truth on >= 80 % of 20 seeds (coloured noise)."""
    hits = []
    for seed in range(20):
        phi, y = _linear_case(100 + seed, coloured=True)
        theta = np.linalg.lstsq(phi, y, rcond=None)[0]
        sc = score_covariance(phi, y, theta)
        std = np.sqrt(np.diag(sc["cov"])) * sc["tfactor"]
        hits += list(np.abs(theta - [2.0, -0.5]) <= 1.96 * std)
    assert np.mean(hits) >= 0.8


def test_std_noise_free_vs_noisy():
    phi, y0 = _linear_case(2, noise=0.0)
    _, y1 = _linear_case(2, noise=0.1)
    s0 = score_covariance(phi, y0, np.linalg.lstsq(phi, y0, rcond=None)[0])
    s1 = score_covariance(phi, y1, np.linalg.lstsq(phi, y1, rcond=None)[0])
    assert np.all(np.sqrt(np.diag(s0["cov"])) < 1e-9)
    assert np.all(np.sqrt(np.diag(s1["cov"])) > 1e-4)


def _errors_in_variables(seed, n=4000):
    """y = 2 x + 0.5 + e with x measured as x + n (least squares biased towards zero); the noise-free x is the
    instrument."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    x = np.sin(2 * np.pi * 0.7 * t) + 0.5 * np.sin(2 * np.pi * 2.3 * t)
    phi = np.column_stack([x + 0.4 * rng.standard_normal(n), np.ones(n)])
    z = np.column_stack([x, np.ones(n)])
    return phi, z, 2.0 * x + 0.5 + 0.05 * rng.standard_normal(n)


def test_instrumental_sandwich_is_the_iv_estimators_own_spread():
    """With instruments Z the score is z r and M = Z^T phi: the std follows the IV estimate's spread over noise
    seeds (the least-squares score about an IV estimate counts the LS solution's bias as noise), and with Z = phi
    it is the least-squares sandwich."""
    est, std_iv, std_ls = [], [], []
    for seed in range(40):
        phi, z, y = _errors_in_variables(seed)
        theta = np.linalg.solve(z.T @ phi, z.T @ y)
        sc = score_covariance(phi, y, theta, instruments=z)
        assert abs(sc["offset"]).max() < 1e-9 * abs(theta).max()     # theta solves the IV normal equations
        est.append(theta)
        std_iv.append(np.sqrt(np.diag(sc["cov"])) * sc["tfactor"])
        ls = score_covariance(phi, y, theta)
        std_ls.append(np.sqrt(np.diag(ls["cov"])) * ls["tfactor"])
    spread = np.std(est, axis=0)
    # the IV std is the spread's size (40 seeds: the spread itself is known to about 11 %)
    assert np.all(np.median(std_iv, axis=0) < 1.6 * spread) and np.all(np.median(std_iv, axis=0) > 0.6 * spread)
    # the LS score about the IV estimate: the slope's std is the LS bias (2 * 0.16 / 0.785 = 0.4), far beyond
    assert np.median(std_ls, axis=0)[0] > 20 * spread[0]
    phi, _, y = _errors_in_variables(0)
    theta = np.linalg.lstsq(phi, y, rcond=None)[0]
    a, b = score_covariance(phi, y, theta), score_covariance(phi, y, theta, instruments=phi)
    np.testing.assert_allclose(b["cov"], a["cov"], rtol=1e-8)
    np.testing.assert_allclose(b["white"], a["white"], rtol=1e-8)
    with pytest.raises(Exception, match="instruments"):
        score_covariance(phi, y, theta, instruments=phi[:, :1])


def test_forgetting_shrinks_the_effective_sample():
    phi, y = _linear_case(3)
    theta = np.linalg.lstsq(phi, y, rcond=None)[0]
    t = np.arange(len(y)) * 1e-3
    plain = np.diag(score_covariance(phi, y, theta)["cov"])
    w = np.exp(-2.0 * (t[-1] - t))  # memory 0.5 s of a 4 s record
    thw = np.linalg.solve(phi.T @ (phi * w[:, None]), phi.T @ (w * y))
    forgot = np.diag(score_covariance(phi, y, thw, w)["cov"])
    assert np.all(forgot > 2.0 * plain)


# --------------------------------------------------------------------------- the recorded regression
@pytest.mark.parametrize("method", ["proposed", "rls", "proposed-filtered", "gradient", "matched", "rmc"])
def test_target_and_regressor_are_what_the_update_used(method):
    cfg = _cfg()
    log = simulate(cfg)
    est = build_estimator(cfg, log.sample_time, method)
    vel, acc = derivatives_for(log, cfg) if getattr(est, "needs_derivatives", True) else (log.position * np.nan,) * 2
    rv = log.reference_velocity_or_zeros(cfg.controller.reference_velocity)
    est.reset()
    checked = 0
    for k in range(1500):
        prev = est.theta.copy()
        F0 = None if est.info is None else est.info.F.copy()
        est.update(log.position[k], vel[k], acc[k], log.input[k], log.reference[k], rv[k])
        if math.isnan(est.error):
            continue
        phi, y = est.update_regressor, est.target
        if est.info is not None:
            lhs = est.info.F - est.info.d * F0
            assert np.allclose(lhs, est.info.c * phi * y, rtol=1e-6, atol=1e-9 * np.max(np.abs(est.info.F)))
        else:
            assert y - phi @ prev == pytest.approx(est.error, rel=1e-9, abs=1e-12)
        checked += 1
    assert checked > 20


@slow_without_jit
def test_every_method_reports_a_finite_std_and_streaming_agrees():
    cfg = _cfg()
    log = simulate(cfg)
    for method in ("proposed", "rls", "batch-ls", "proposed-filtered", "normalized-gradient"):
        res = identify(log, cfg, method)
        assert res.std is not None and res.std.shape == (4,) and np.all(np.isfinite(res.std)), method
        d = res.to_dict()
        assert set(d["std"]) == {"a", "b", "c", "beta"} and isinstance(d["warnings"], list)
        json.dumps(d)
        assert "std" in res.table()
    from servoid.identification import identify_streaming

    a, b = identify(log, cfg, "proposed"), identify_streaming(log, cfg, "proposed")
    assert np.allclose(a.std, b.std, rtol=1e-9)
    assert a.warnings == b.warnings


# --------------------------------------------------------------------------- warnings: must and must not
def _hist(phi, y, theta_path):
    n = len(y)
    nan = np.full(n, np.nan)
    return EstimatorHistory(theta_path, nan, np.ones(n, dtype=bool), nan, nan, nan, "", {"phi": phi, "target": y})


class _Log:
    def __init__(self, n, h=1e-3):
        self.t = np.arange(n) * h
        self.sample_time = h
        self.dropouts = 0

    def _from(self, k):
        """The same clock from sample ``k`` on."""
        out = _Log(0, self.sample_time)
        out.t = self.t[k:]
        return out


def _ls_path(phi, y, start=200):
    """Recursive LS estimates per sample (cumulative normal equations)."""
    p = phi.shape[1]
    A = np.cumsum(phi[:, :, None] * phi[:, None, :], axis=0) + 1e-9 * np.eye(p)
    b = np.cumsum(phi * y[:, None], axis=0)
    path = np.linalg.solve(A, b[:, :, None])[:, :, 0]
    path[:start] = path[start]
    return path


def test_still_moving_fires_on_a_drifting_estimate_only():
    cfg = _cfg(identifier={"tolerance": 50.0})
    phi, y = _linear_case(4)
    path = _ls_path(phi, y)
    quiet = assess(_hist(phi, y, path), _Log(len(y)), cfg, "rls", compare=False)
    assert not any("still moving" in w for w in quiet.warnings), quiet.warnings
    moving = path.copy()
    moving[:, 0] += np.linspace(0.0, 1.0, len(y))  # a slow creep of the first parameter
    a = assess(_hist(phi, y, moving), _Log(len(y)), cfg, "rls", theta=path[-1], compare=False)
    msgs = [w for w in a.warnings if "still moving" in w]
    assert msgs and msgs[0].startswith("a is still moving")


def test_unexcited_parameter_is_named():
    cfg = _cfg(identifier={"tolerance": 50.0})
    rng = np.random.default_rng(5)
    n = 3000
    x = rng.standard_normal(n)
    phi = np.column_stack([x, np.ones(n), 1.0 + 1e-4 * rng.standard_normal(n), rng.standard_normal(n)])
    y = phi @ np.array([1.0, 2.0, 3.0, 4.0]) + 0.01 * rng.standard_normal(n)
    th = np.linalg.lstsq(phi, y, rcond=None)[0]
    a = assess(_hist(phi, y, np.tile(th, (n, 1))), _Log(n), cfg, "batch-ls")
    weak = [w for w in a.warnings if "excitation too weak" in w]
    assert weak and "b" in weak[0] and "c" in weak[0] and "excitation too weak for b and c" in weak[0]
    good = np.column_stack([x, np.ones(n), rng.standard_normal(n), rng.standard_normal(n)])
    y = good @ np.array([1.0, 2.0, 3.0, 4.0]) + 0.01 * rng.standard_normal(n)
    th = np.linalg.lstsq(good, y, rcond=None)[0]
    a = assess(_hist(good, y, np.tile(th, (n, 1))), _Log(n), cfg, "batch-ls")
    assert not any("excitation too weak" in w for w in a.warnings)


def test_wide_interval_against_the_tolerance():
    phi, y = _linear_case(6, noise=0.5)
    th = np.linalg.lstsq(phi, y, rcond=None)[0]
    h = _hist(phi, y, np.tile(th, (len(y), 1)))
    tight = assess(h, _Log(len(y)), _cfg(identifier={"tolerance": 1.0}), "batch-ls")
    loose = assess(h, _Log(len(y)), _cfg(identifier={"tolerance": 80.0}), "batch-ls")
    wide = [w for w in tight.warnings if "wider than the tolerance of 1 %" in w]
    assert wide and "a +/-" in wide[0]
    # and what to do about it (before: the numbers alone)
    assert "a longer record" in wide[0] and "finer sensor" in wide[0] and "[identifier] tolerance" in wide[0]
    assert not any("wider than the tolerance" in w for w in loose.warnings)


def test_slow_residual_is_not_white_and_white_residual_is():
    cfg = _cfg(identifier={"tolerance": 80.0})
    rng = np.random.default_rng(7)
    n = 20000
    t = np.arange(n) * 1e-3
    phi = np.column_stack([np.sin(2 * np.pi * 0.3 * t), np.ones(n)])
    # a model error drifting slowly, correlated with the regressor over seconds
    slow = 0.3 * np.sin(2 * np.pi * 0.05 * t + 0.4)
    y = phi @ np.array([2.0, -0.5]) + slow * phi[:, 0] + 0.01 * rng.standard_normal(n)
    th = np.linalg.lstsq(phi, y, rcond=None)[0]
    a = assess(_hist(phi, y, np.tile(th, (n, 1))), _Log(n), cfg, "batch-ls")
    assert any("not white" in w and " a" in w for w in a.warnings), a.warnings
    y = phi @ np.array([2.0, -0.5]) + 0.01 * rng.standard_normal(n)
    th = np.linalg.lstsq(phi, y, rcond=None)[0]
    a = assess(_hist(phi, y, np.tile(th, (n, 1))), _Log(n), cfg, "batch-ls")
    assert not any("not white" in w for w in a.warnings)


def test_residual_far_above_the_noise_floor():
    """A log with extra coloured noise on the position: the residual is far above the sensor's floor."""
    cfg = _cfg(identifier={"tolerance": 80.0})
    log = simulate(cfg)
    clean = identify(log, cfg, "batch-ls")
    assert not any("noise floor" in w for w in clean.warnings), clean.warnings
    rng = np.random.default_rng(8)
    extra = np.convolve(rng.standard_normal(len(log)), np.ones(40) / 40, mode="same") * 0.5
    noisy = dataclasses.replace(log, position=log.position + extra)
    res = identify(noisy, cfg, "batch-ls")
    assert any("noise floor" in w for w in res.warnings), res.warnings


def test_no_noise_floor_warning_on_an_infinite_std(monkeypatch):
    """Every twin failed (std inf): the twins' warning says so; the noise-floor check does not claim a residual "far
    above" a floor it equals ("rms 0.178 against 0.178 ... infinite times", review C)."""
    import servoid.assessment as assessment

    cfg = _cfg(identifier={"uncertainty": "twins", "twins": 2})
    log = simulate(cfg)

    def failed(log, config, method, theta, identify, *, residuals=None, **_):
        if residuals is not None:
            residuals.extend([math.inf, math.inf])
        return np.full((2, len(theta)), np.inf)

    monkeypatch.setattr(assessment, "twin_deviations", failed)
    assessment.clear_memo()
    res = identify(log, cfg, "rls")
    assessment.clear_memo()
    assert not np.any(np.isfinite(res.std)), res.std
    assert any("could not be re-identified on its simulated twins" in w for w in res.warnings), res.warnings
    assert not any("noise floor" in w for w in res.warnings), res.warnings
    assert all(math.isnan(v) for v in res.settings["assessment"]["floor_ratio"])


def test_online_disagrees_with_batch_ls_when_the_differentiator_is_wrong():
    good = _cfg(identifier={"tolerance": 80.0, "differentiator": {"kind": "exact"}})
    log = simulate(good)
    ok = identify(log, good, "rls")
    assert not any("disagrees with the batch LS" in w for w in ok.warnings), ok.warnings
    # a far too long differentiator window: the on-line regression is biased, the batch LS is not
    bad = _cfg(identifier={"tolerance": 80.0, "differentiator": {"kind": "algebraic", "window": 2.0},
                           "rls": {"filter": "none"}})
    res = identify(log, bad, "rls")
    assert any("disagrees with the batch LS" in w for w in res.warnings), res.warnings


def test_tolerance_key_is_validated():
    from servoid.errors import ConfigError

    with pytest.raises(ConfigError):
        _cfg(identifier={"tolerance": -1.0})
    assert _cfg(identifier={"tolerance": 2.5}).identifier.tolerance == 2.5


def test_twin_std_covers_a_biased_method_and_shrinks_for_an_exact_one():
    """Twins (the default) measure the method's error where the truth is known: with the paper's
    long algebraic window on a fast loop the estimate is biased, and the twins' std says so; with
    exact derivatives the std is small and still covers the truth."""
    import servoid

    raw = copy.deepcopy(RAW)
    raw.setdefault("simulation", {})["duration"] = 6.0
    raw["identifier"]["uncertainty"] = "twins"
    raw["identifier"]["twins"] = 3
    raw["identifier"]["differentiator"] = {"kind": "algebraic"}
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    res = servoid.identify(log, cfg, "proposed")
    assert res.settings["assessment"]["uncertainty"] == "twins"
    from servoid.assessment import second_round

    # the first round at the estimate, the second at the bias-corrected values
    assert len(res.settings["assessment"]["twin_deviation_percent"]) == 3 + second_round(3) == 5
    # a std from 5 twin deviations: each parameter inside Student's 95 % bound for 4 degrees of freedom, 2.78 std
    # (one record and four parameters; beta is at 2.07 std here with the prior's unit scale of 2026-12-24)
    assert np.all(np.abs(res.theta - truth) <= 2.78 * res.std)
    raw_exact = copy.deepcopy(raw)
    raw_exact["identifier"]["differentiator"] = {"kind": "exact"}
    exact = servoid.identify(log, parse_config(raw_exact), "proposed")
    assert np.all(exact.std < res.std)
    assert np.all(np.abs(exact.theta - truth) <= 1.96 * exact.std)


def test_twins_of_a_noise_free_encoder_start_apart_within_one_quantum():
    """With a quantizing sensor and no noise the twins differed by nothing: the same record three times, and the
    std one deterministic deviation times a Student factor.  Each twin now starts somewhere in the logged start's
    quantization cell, so the twins' records differ; a noisy sensor's noise draws are kept."""
    import servoid
    from servoid.simulation.twins import simulate_twins, twin_starts

    raw = copy.deepcopy(RAW)
    raw["sensor"] = {"encoder_ppr": 4000, "noise_std": 0.0, "seed": 3}
    raw["simulation"]["duration"] = 2.0
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    step = 2 * np.pi / 4000
    starts = twin_starts(float(log.position[0]), step, 3, 3)
    assert all(abs(s - float(log.position[0])) <= step / 2 for s in starts)
    assert len(set(starts)) == 3
    assert twin_starts(0.25, 0.0, 2, 3) == [0.25, 0.25]
    twins = simulate_twins(log, cfg, np.array(cfg.plant.theta), 3)
    assert not np.array_equal(twins[0].position, twins[1].position)
    assert not np.array_equal(twins[1].position, twins[2].position)
    noisy = parse_config(RAW)
    a = simulate_twins(log, noisy, np.array(noisy.plant.theta), 1)[0]
    from servoid.simulation.twins import twin_rng

    noise = twin_rng(3, 0).standard_normal(3) * RAW["sensor"]["noise_std"]
    np.testing.assert_allclose(a.position[:3] - np.rint(a.true_position[:3] / step) * step, noise, atol=1e-15)


def test_no_twin_replays_the_noise_of_the_record_simulated_with_the_same_seed():
    """numpy pads a seed's words with zeros: ``default_rng([s, 0])`` is ``default_rng(s)``, so twin 0 drew exactly
    the noise of a record simulated with ``[sensor] seed = s`` (a user's review: ``validate`` with the true
    parameters said they "do not explain" such a record).  Each twin's stream is a child of the seed now."""
    from servoid.simulation.twins import twin_rng

    record = np.random.default_rng(5).standard_normal(8)
    for i in (0, 1, 2, 1000):
        assert not np.allclose(twin_rng(5, i).standard_normal(8), record)
    assert not np.allclose(twin_rng(5, 0).standard_normal(8), twin_rng(5, 1).standard_normal(8))
    assert np.array_equal(twin_rng(5, 3).standard_normal(8), twin_rng(5, 3).standard_normal(8))


def test_the_second_round_of_twins_measures_the_bias_at_the_bias_corrected_values():
    """A method whose bias moves with the parameters: the first round sees it at the estimate, the second at the
    estimate less the first round's mean deviation, each row from its own twin's truth."""
    import types

    import servoid
    from servoid.assessment import second_round, twin_deviations

    raw = copy.deepcopy(RAW)
    raw["simulation"]["duration"] = 1.0
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)

    def bias(theta):
        return np.array([0.1 * theta[0] ** 2, 0.0, 0.0, 0.5 * (theta[0] - 1.0)])

    def fake_identify(twin, config, method):
        truth = np.array(config.plant.theta)
        return types.SimpleNamespace(theta=truth + bias(truth), history=types.SimpleNamespace(diverged=False))

    theta = np.array([1.2, 40.0, 10.0, 0.8])
    d = twin_deviations(log, cfg, "proposed", theta, fake_identify)
    assert d.shape == (3 + second_round(3), 4)
    np.testing.assert_allclose(d[:3], np.tile(bias(theta), (3, 1)))
    np.testing.assert_allclose(d[3:], np.tile(bias(theta - bias(theta)), (second_round(3), 1)))
    assert [second_round(n) for n in (2, 3, 4, 100)] == [1, 2, 2, 50]


def test_a_twin_whose_estimate_went_beyond_the_divergence_limit_counts_as_diverged():
    """A heavy joint's proposed run: one twin of the second round ended at fc = -1.3e44 (truth 1.53), finite, and
    its deviation made the std 1.5e44 ("fc +/- 1.9e+46 %"), which the noise-floor check then blamed on a missing term.
    An estimate beyond ``[faults] diverge`` (default 1e6) times ``1 + |truth|`` is a diverged twin: its row is inf,
    the std infinite, and the twins' own warning says why.  A twin that is merely far off keeps its deviation."""
    import types

    import servoid
    from servoid.assessment import twin_deviations, twin_std

    raw = copy.deepcopy(RAW)
    raw["simulation"]["duration"] = 1.0
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    theta = np.array([1.2, 40.0, 10.0, 0.8])

    def twin_at(k_bad, value):
        calls = []

        def fake_identify(twin, config, method):
            truth = np.array(config.plant.theta)
            est = truth.copy()
            if len(calls) == k_bad:
                est[3] = value
            calls.append(1)
            return types.SimpleNamespace(theta=est, history=types.SimpleNamespace(diverged=False), settings={})
        return fake_identify

    # the fourth twin (the second round's first) far beyond the limit, and one just within it
    beyond = twin_deviations(log, cfg, "proposed", theta, twin_at(3, -1.3e44))
    assert np.all(np.isinf(beyond[3])) and np.all(np.isfinite(np.delete(beyond, 3, axis=0))), beyond
    assert np.all(np.isinf(twin_std(beyond, 4)))
    far = twin_deviations(log, cfg, "proposed", theta, twin_at(3, -0.9e6 * (1.0 + 0.8)))
    assert np.all(np.isfinite(far)) and far[3, 3] < -1e6, far
    # a first-round twin beyond it: no second round (its mean would be inf), every row it gives is inf
    first = twin_deviations(log, cfg, "proposed", theta, twin_at(0, 3e7))
    assert first.shape[0] == 3 and np.all(np.isinf(first[0])), first
    # the limit is the configuration's [faults] diverge
    raw["faults"] = {"diverge": 1e50}
    wide = twin_deviations(log, parse_config(raw), "proposed", theta, twin_at(3, -1.3e44))
    assert np.all(np.isfinite(wide)), wide


def test_a_second_round_whose_loop_is_unstable_but_finite_is_left_out_without_a_numpy_warning():
    """The paper's Table 1 study (a one-sine reference): the batch LS's first round deviated so far that the
    bias-corrected values made an unstable loop that stayed finite (a twin at [88, -709, 1372, -8.4, 1143] reached
    1e160), its identification overflowed, and ``servoid reproduce`` printed numpy's RuntimeWarnings.  A twin whose
    position leaves ten times the record's range is an unstable loop, as the model-corrected batch LS's own model
    trajectory counts it: no twin of it, so its round is left out, and nothing is identified on it."""
    import types
    import warnings

    import servoid
    from servoid.assessment import twin_deviations
    from servoid.simulation.twins import iter_twins

    raw = copy.deepcopy(RAW)
    raw["simulation"]["duration"] = 3.0
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    theta = np.array(cfg.plant.theta, dtype=float)
    unstable = theta.copy()
    unstable[0] = -theta[1] * cfg.controller.kd - 6.0               # the loop's net damping -6: it grows, finite
    with pytest.raises(servoid.ServoidError, match="unstable"):
        next(iter_twins(log, cfg, unstable, 1))
    seen = []

    def fake_identify(twin, config, method):
        seen.append(np.array(config.plant.theta))
        return types.SimpleNamespace(theta=np.array(config.plant.theta) + (theta - unstable) * (len(seen) <= 3),
                                     history=types.SimpleNamespace(diverged=False), settings={})

    # the first round deviates by theta - unstable, so the second round's truth is the unstable loop's
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = twin_deviations(log, cfg, "proposed", theta, fake_identify)
    assert d.shape[0] == 3 and len(seen) == 3 and np.all(np.isfinite(d)), d


@slow_without_jit
def test_on_the_servo_benchmark_the_second_round_brings_the_truth_inside_the_interval():
    """docs/uncertainty.md: twins at the estimate see almost none of the benchmark's bias on ``beta`` (the record
    ends 0.375 % off, they deviate 0.06 %); the second round, at the bias-corrected values, sees it, and with it the
    95 % interval holds the truth on every parameter."""
    import servoid

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("servo-benchmark")).raw)
    raw["identifier"]["uncertainty"] = "twins"                      # the default, named: the suite's pure-Python run
    cfg = parse_config(raw)                                         # sets the default to the sandwich
    res = identify(simulate(cfg), cfg)
    truth = np.array(cfg.plant.theta)
    d = np.abs(np.array(res.settings["assessment"]["twin_deviation_percent"]))
    err = np.abs(res.errors_percent)
    assert d.shape[0] == 5
    assert np.all(d[:3, 3] < err[3] / 3), "the first round misses most of beta's bias"
    assert np.all(d[3:, 3] > err[3]), "the second round sees it"
    assert np.all(np.abs(res.theta - truth) <= 1.96 * res.std), res.table()


def test_the_tolerance_check_reads_intervals_that_hold_for_every_parameter_together():
    """Success is the worst parameter within the tolerance, so the check reads joint intervals (Bonferroni): four
    parameters each at 0.45 % std have 1.96-std intervals of 0.88 % inside 1 %, but all four hold together only at
    2.50 std, 1.12 %: warned.  One parameter keeps 1.96."""
    from servoid.assessment import interval_warning, joint_interval_factor

    assert joint_interval_factor(1) == pytest.approx(1.959964, abs=1e-6)
    assert joint_interval_factor(4) == pytest.approx(2.497705, abs=1e-6)
    w = interval_warning([0.45, 0.45, 0.1, 0.1], ["a", "b", "c", "d"], 1.0)
    assert w is not None and "a +/- 1.1 %" in w and "b +/- 1.1 %" in w and "c +/-" not in w and "all 4 together" in w
    assert interval_warning([0.35, 0.35, 0.1, 0.1], ["a", "b", "c", "d"], 1.0) is None
    assert interval_warning([0.45], ["a"], 1.0) is None and interval_warning([0.52], ["a"], 1.0) is not None


def test_a_regression_methods_sandwich_counts_only_the_residual_its_twins_do_not_leave():
    """The twins replay the record with new noise, so their deviations already spread as the noise moves the estimate;
    the sandwich of the record's residual measured it again (rls's std was 2-5 times its errors on the zoo).  Only
    the share of the residual variance beyond the twins', 1 - 1/ratio^2, is the sandwich's to add."""
    from servoid.assessment import twin_std, unexplained_share

    assert unexplained_share(None) == 1.0 and unexplained_share(math.nan) == 1.0
    assert unexplained_share(0.8) == 0.0 and unexplained_share(1.0) == 0.0
    assert unexplained_share(2.0) == pytest.approx(0.75)
    raw = copy.deepcopy(RAW)
    raw["simulation"]["duration"] = 3.0
    raw["identifier"]["uncertainty"] = "twins"
    cfg = parse_config(raw)
    res = identify(simulate(cfg), cfg, "rls")
    a = res.settings["assessment"]
    share = a["sandwich_share"]
    assert share == unexplained_share(a["twin_residual_ratio"])
    dev = np.array(a["twin_deviation_percent"]) / 100.0 * np.abs(res.theta)
    expected = np.sqrt(share * np.array(a["sandwich_std"]) ** 2 + twin_std(dev, res.theta.size) ** 2)
    np.testing.assert_allclose(res.std, expected, rtol=1e-9)
    assert np.all(res.std < np.array(a["sandwich_std"])) or share > 0.5, (res.std, a["sandwich_std"], share)


def test_twin_std_formula():
    from servoid.assessment import twin_std

    d = np.array([[0.1, -2.0], [-0.1, 2.0], [0.1, 2.0]])
    from scipy.stats import t

    want = np.sqrt(np.mean(d * d, axis=0)) * t.ppf(0.975, 3) / 1.96
    np.testing.assert_allclose(twin_std(d, 2), want)
    assert np.all(np.isinf(twin_std(np.array([[np.inf, 0.0]]), 2)))


class _Record:
    """The arrays a memo's key reads of a record (five samples, position ``x``)."""

    def __init__(self, x):
        self.t = np.arange(5.0)
        self.position = np.asarray(x, dtype=float)
        self.input = self.reference = np.zeros(5)
        self.reference_velocity = self.additive_input = None


def test_the_comparison_batch_ls_is_memoised_on_the_record_and_the_whole_configuration(monkeypatch):
    import servoid.assessment
    from servoid.assessment import comparison_batch

    # the batch LS as configured (the pure-Python run sets the comparison's derivatives to "lowpass")
    monkeypatch.setattr(servoid.assessment, "COMPARE_DERIVATIVES", None)
    # room for the four entries below (the default keeps two)
    monkeypatch.setattr(servoid.assessment, "_COMPARISON_MEMO_SIZE", 8)
    servoid.assessment._COMPARISON_MEMO.clear()

    calls = []

    def fake_identify(log, config, method):
        calls.append(method)
        return object()

    cfg = parse_config(copy.deepcopy(RAW))
    a = comparison_batch(_Record([0, 1, 2, 3, 4]), cfg, fake_identify)
    assert comparison_batch(_Record([0, 1, 2, 3, 4]), cfg, fake_identify) is a and calls == ["batch-ls"]
    comparison_batch(_Record([0, 1, 2, 3, 5]), cfg, fake_identify)                    # another record
    other = dataclasses.replace(cfg, plant=dataclasses.replace(cfg.plant, theta=tuple(2 * v for v in cfg.plant.theta)))
    comparison_batch(_Record([0, 1, 2, 3, 4]), other, fake_identify)                  # the same raw, another config
    assert len(calls) == 3
    # another derivative source, which the batch LS does not read: the same batch LS (an oracle shares it)
    raw = copy.deepcopy(RAW)
    raw.setdefault("identifier", {})["differentiator"] = {"kind": "exact"}     # as the zoo's oracle is written
    exact = parse_config(raw)
    assert exact.identifier.differentiator == DifferentiatorConfig(kind="exact") and exact.raw != cfg.raw
    assert comparison_batch(_Record([0, 1, 2, 3, 4]), exact, fake_identify) is a and len(calls) == 3
    # a batch LS on the configured source does read it
    gains = {**cfg.identifier.gains, "batch-ls": {"derivatives": "source"}}
    on_source = dataclasses.replace(exact, identifier=dataclasses.replace(exact.identifier, gains=gains))
    comparison_batch(_Record([0, 1, 2, 3, 4]), on_source, fake_identify)
    assert len(calls) == 4


def test_a_batch_ls_is_memoised_and_the_online_comparison_shares_it(monkeypatch):
    """``identify(..., "batch-ls")`` runs once per record and configuration; each call gets its own copy, and an
    on-line method's comparison (d) on the same record reads that result instead of running it again."""
    import servoid.assessment
    import servoid.identification as ident

    monkeypatch.setattr(servoid.assessment, "COMPARE_DERIVATIVES", None)
    servoid.assessment._COMPARISON_MEMO.clear()
    calls = []
    real = ident._identify_batch
    monkeypatch.setattr(ident, "_identify_batch", lambda *a: calls.append(1) or real(*a))
    cfg = _cfg(simulation={"duration": 3.0}, identifier={"batch-ls": {"derivatives": "lowpass"}})
    log = simulate(cfg)
    a = identify(log, cfg, "batch-ls")
    b = identify(log, cfg, "batch-ls")
    assert len(calls) == 1 and a is not b
    assert np.array_equal(a.theta, b.theta) and np.array_equal(a.std, b.std) and a.warnings == b.warnings
    b.theta[0] = 99.0
    b.settings["gains"]["lowpass_hz"] = -1.0
    c = identify(log, cfg, "batch-ls")
    assert c.theta[0] == a.theta[0] and c.settings["gains"] == a.settings["gains"] and len(calls) == 1
    r = identify(log, cfg, "rls")
    assert len(calls) == 1 and r.settings["assessment"]["batch_ls"] == [float(v) for v in a.theta]
    # another record runs it again; a twin's quiet identification (uncertainty "none") is not kept
    identify(simulate(_cfg(simulation={"duration": 3.0}, sensor={"seed": 4})), cfg, "batch-ls")
    quiet = _cfg(simulation={"duration": 3.0}, identifier={"uncertainty": "none", "batch-ls": {"derivatives": "lowpass"}})
    identify(log, quiet, "batch-ls")
    identify(log, quiet, "batch-ls")
    assert len(calls) == 4


def _missing_friction_case(extra: float, duration: float = 8.0):
    """Zoo seed 41's servo-gravity-000 simulated with ``extra * tanh(50 v)`` of Coulomb friction that the identified
    model lacks (``extra = 0``: the same plant, the model right)."""
    import copy

    from servoid.experiments.zoo import draw_plants

    raw = copy.deepcopy(draw_plants(1, 41)[0].raw)
    raw["simulation"]["duration"] = duration
    raw["identifier"]["uncertainty"] = "twins"              # also in the pure-Python run, where "auto" is the sandwich
    true = copy.deepcopy(raw)
    true["plant"]["parameters"].append("fc")
    true["plant"]["regressor"].append("-tanh(50*velocity)")
    true["plant"]["theta"].append(extra)
    true["identifier"]["theta0"].append(extra or 0.1)
    return simulate(parse_config(true)), parse_config(raw)


_SLOW_IN_PYTHON = pytest.mark.skipif(JIT_DISABLED, reason="its twins cost a minute in pure Python; rls covers the check")


@pytest.mark.parametrize("method", [pytest.param("proposed", marks=_SLOW_IN_PYTHON), "rls",
                                    pytest.param("batch-ls", marks=_SLOW_IN_PYTHON)])
def test_a_missing_term_is_named_by_the_residual_against_the_twins(method):
    """The record's residual against what the identified model leaves on its own twins: with 2 tanh(50 v) of friction
    missing from the model (estimates 100-140 % off) every kind of method warns; with the model right, none does."""
    from servoid.assessment import TWIN_RESIDUAL_RATIO

    log, cfg = _missing_friction_case(2.0)
    res = identify(log, cfg, method)
    ratio = res.settings["assessment"]["twin_residual_ratio"]
    assert ratio > 4.0
    assert any("times what the identified model leaves on its simulated twins" in w for w in res.warnings)
    log, cfg = _missing_friction_case(0.0)
    res = identify(log, cfg, method)
    kind = "batch-ls" if method == "batch-ls" else ("estimation-model" if method == "proposed" else "regression")
    assert res.settings["assessment"]["twin_residual_ratio"] < TWIN_RESIDUAL_RATIO[kind]
    assert not any("simulated twins (rms" in w for w in res.warnings)


@slow_without_jit
def test_the_batch_ls_finding_a_record_unlike_its_twins_is_passed_on_to_an_online_method(monkeypatch):
    """Where the batch LS's residual is far above its twins' and the on-line method's own check (e) passes (a user's
    review: a 2 ms actuator lag, the default method 9 std off, warned only by its interval), the on-line method says
    so; where both pass, nothing.  The thresholds are moved here so that one short record shows both branches."""
    import servoid.assessment as sa

    log, cfg = _missing_friction_case(0.0)
    sa.clear_memo()
    res = identify(log, cfg, "rls")
    assert not any("the batch LS on the same record leaves" in w for w in res.warnings), res.warnings
    monkeypatch.setitem(sa.TWIN_RESIDUAL_RATIO, "batch-ls", 0.0)
    monkeypatch.setitem(sa.TWIN_RESIDUAL_RATIO, "regression", math.inf)
    sa.clear_memo()
    res = identify(log, cfg, "rls")
    text = next(w for w in res.warnings if "the batch LS on the same record leaves" in w)
    assert "times the residual of its simulated twins" in text and "a lag or a filter in the drive" in text, text
    assert res.settings["assessment"]["batch_ls_twin_residual_ratio"] > 0


def test_lack_of_fit_names_a_missing_friction_term_and_is_quiet_on_the_right_model():
    """Check (f): 0.2 tanh(50 v) of friction missing from the model (review 2's case where the batch LS was 14 % off
    without a warning) is named; the same record with the model right is not."""
    from servoid.lack_of_fit import MIN_EXPLAINED, lack_of_fit

    log, cfg = _missing_friction_case(0.2)
    lof = lack_of_fit(log, cfg, cfg.plant.theta)
    assert lof.missing and lof.best.startswith("tanh(") and lof.explained[lof.best] > 0.6
    assert "missing a term" in lof.message() and lof.best in lof.message()
    log, cfg = _missing_friction_case(0.0)
    lof = lack_of_fit(log, cfg, cfg.plant.theta)
    # the single candidates explain nothing; the best of the position's periodic pairs 0.111, chance's best of 39
    # pairs on this 8 s record's ~100 independent samples (servoid.lack_of_fit.PERIODIC_CHANCE)
    single = [v for k, v in lof.explained.items() if k != lof.periodic["label"]]
    assert not lof.missing and max(single) < 0.1 * MIN_EXPLAINED
    assert lof.periodic["share"] < 0.5 * MIN_EXPLAINED


def test_lack_of_fit_leaves_out_what_the_model_has():
    from servoid.lack_of_fit import candidates
    from servoid.models.terms import Regressor

    # a sharp friction (100 x 2 = 200 / rms velocity) leaves the middle and the soft friction candidates
    c = candidates(Regressor.parse(["-velocity", "-tanh(100*velocity)", "1", "input", "-sin(2*position)"]), 2.0)
    assert "tanh(3.5*velocity)" in c and "tanh(0.75*velocity)" in c and "tanh(17.5*velocity)" in c
    assert not any(t.startswith("sin(") for t in c) and "1" not in c and "input" not in c and "velocity" not in c
    assert {"position", "position^3", "cos(position)", "velocity^3"} <= set(c)
    # a friction of sharpness 10 x 2 = 20 leaves out the candidate within a factor 2.2 of it (35; 7 is 2.9 away)
    c = candidates(Regressor.parse(["-velocity", "-atan(10*velocity)", "input"]), 2.0)
    assert [t for t in c if t.startswith("tanh(")] == ["tanh(3.5*velocity)", "tanh(0.75*velocity)"]
    # abs is even, not a Coulomb friction: every friction candidate stays; the scale from the velocity's rms
    c = candidates(Regressor.parse(["-position", "-abs(velocity)", "input"]), 2.0)
    assert {"tanh(17.5*velocity)", "tanh(3.5*velocity)", "tanh(0.75*velocity)", "velocity"} <= set(c)
    assert "position" not in c


def test_a_missing_quadratic_drag_is_named_as_such():
    """A pendulum in a fluid (``-d v |v|``) identified with a model of viscous friction only: the test named a soft
    friction, 'tanh(1.23*velocity)', as what the model lacked (the library had no drag); it now names
    'velocity*abs(velocity)', which the model can have (a product of a signal and a function of it), and leaves the
    candidate out where the model has it, in either of its two spellings."""
    from servoid.lack_of_fit import candidates, lack_of_fit
    from servoid.models.terms import Regressor

    from conftest import drag_pendulum_raw

    raw = drag_pendulum_raw(10.0)
    log = simulate(parse_config(copy.deepcopy(raw)))
    lacking = copy.deepcopy(raw)
    lacking["plant"] = {"parameters": ["a", "c", "b"], "regressor": ["-velocity", "-sin(position)", "input"],
                        "theta": [0.4, 6.0, 40.0]}
    lacking["identifier"]["theta0"] = [0.6, 8.0, 30.0]
    cfg = parse_config(lacking)
    fit = identify(log, parse_config({**lacking, "identifier": {**lacking["identifier"], "uncertainty": "none"}}),
                   "batch-ls").theta
    lof = lack_of_fit(log, cfg, fit)
    assert lof.missing and lof.best == "velocity*abs(velocity)", lof.best
    assert "a quadratic drag" in lof.message()
    for drag in ("-velocity*abs(velocity)", "-velocity^2*sign(velocity)"):
        assert "velocity*abs(velocity)" not in candidates(Regressor.parse(["-velocity", drag, "input"]), 1.0)
    assert "velocity*abs(velocity)" in candidates(Regressor.parse(["-velocity", "-abs(velocity)", "input"]), 1.0)


def test_lack_of_fit_subtracts_what_the_models_own_replay_shows():
    """A sharp friction switching inside a sample at 200 Hz leaves the regression an error that the position's
    candidates explain (review: 0.775 on a correct linear-stage model); the model's own replay shows the same
    error and it is subtracted."""
    from servoid.experiments.zoo import draw_plants
    from servoid.lack_of_fit import lack_of_fit

    raw = copy.deepcopy(draw_plants(5, 9, families=["linear-stage"])[4].raw)
    raw["simulation"].update(sample_time=0.005, duration=8.0)
    cfg = parse_config(raw)
    lof = lack_of_fit(simulate(cfg), cfg, cfg.plant.theta)
    assert not lof.missing and max(lof.explained.values()) < 0.1


@_SLOW_IN_PYTHON
def test_a_small_missing_friction_is_no_longer_silent_for_the_batch_ls():
    log, cfg = _missing_friction_case(0.2)
    res = identify(log, cfg, "batch-ls")
    assert abs(res.theta[0] / cfg.plant.theta[0] - 1.0) > 0.05     # 'a' absorbs the friction
    assert any("missing a term" in w and "tanh(" in w for w in res.warnings)
    assert res.settings["assessment"]["lack_of_fit"]["missing"]


def test_the_record_checks_run_once_per_record_and_controller_sensor_and_log_sections(monkeypatch):
    """Every method of a study reads the same record checks (:func:`servoid.consistency.log_checks`): they run once
    per record and configured controller, sensor and log; another record or controller runs them again, and a
    caller's change to the returned details does not reach the next caller."""
    import servoid.assessment
    from servoid.assessment import checks_memo

    servoid.assessment._CHECKS_MEMO.clear()
    calls = []

    def compute(log, config):
        calls.append(1)
        return ["a warning"], {"controller": {"mismatch": 0.5}}

    cfg = parse_config(copy.deepcopy(RAW))
    warnings, details = checks_memo(_Record([0, 1, 2, 3, 4]), cfg, compute)
    details["controller"]["mismatch"] = 99.0
    warnings.append("the caller's own")
    again = checks_memo(_Record([0, 1, 2, 3, 4]), cfg, compute)
    assert again == (["a warning"], {"controller": {"mismatch": 0.5}}) and len(calls) == 1
    # another identifier section (another method's gains, theta0): the same checks
    ident = dataclasses.replace(cfg.identifier, theta0=tuple(2 * v for v in cfg.theta0()))
    checks_memo(_Record([0, 1, 2, 3, 4]), dataclasses.replace(cfg, identifier=ident), compute)
    assert len(calls) == 1
    checks_memo(_Record([0, 1, 2, 3, 5]), cfg, compute)                                    # another record
    ctl = dataclasses.replace(cfg.controller, kp=2.0 * cfg.controller.kp)
    checks_memo(_Record([0, 1, 2, 3, 4]), dataclasses.replace(cfg, controller=ctl), compute)  # another controller
    assert len(calls) == 3


@slow_without_jit
@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_an_exact_model_whose_twins_leave_its_residual_gets_no_noise_floor_warning(method):
    # a review's linear stage (sharp friction tanh(2000 v), 1 um scale, noise-free): rls and kalman 0.009 % off
    # warned "far above the sensor's noise floor ... the model misses a term" at ratios 47-350, while their
    # twins leave the record's residual (ratio 1.00)
    from servoid.io.config import parse_config

    cfg = parse_config({
        "plant": {"parameters": ["a", "fc", "beta", "b"], "regressor": ["-velocity", "-tanh(2000*velocity)", "1",
                                                                         "input"], "theta": [12.0, 0.3, -0.15, 600.0]},
        "controller": {"kp": 0.375, "kd": 0.015},
        "reference": {"kind": "sines", "amplitudes": [0.03, 0.02, 0.01], "frequencies": [1.0, 3.0, 7.0]},
        "sensor": {"resolution": 1e-6, "seed": 1}, "simulation": {"duration": 8.0, "sample_time": 0.001}})
    res = identify(simulate(cfg), cfg, method)
    assert np.max(np.abs(res.theta / np.array(cfg.plant.theta) - 1)) < 1e-3
    details = res.settings["assessment"] if "assessment" in res.settings else res.details
    assert max(details["floor_ratio"]) > 30 and details["twin_residual_ratio"] < 1.5     # the check would fire
    assert not any("noise floor" in w or "misses a term" in w for w in res.warnings), res.warnings


def test_the_drift_warning_names_change_detection_where_it_is_off():
    """A machine whose load changed during the record shows as estimates still moving at the end: the warning says
    so and names [identifier.change] where it is off, and not where it is on."""
    from servoid.assessment import drift_warnings

    args = (np.array([1.0, 2.0]), np.array([1.2, 2.0]), np.array([0.01, 0.01]), ("a", "b"), 1.0)
    hinted, _ = drift_warnings(*args, change_hint=True)
    plain, _ = drift_warnings(*args)
    assert len(hinted) == len(plain) == 1 and hinted[0].startswith("a is still moving")
    assert "[identifier.change] enabled = true" in hinted[0] and "[identifier.change]" not in plain[0]


@pytest.mark.parametrize("r1, r2, mu", [(20.0, 400.0, None), (45.4, 515.0, None), (112.0, 6400.0, (839.8, 69.6, 1.0)),
                                        (3.0, 1e4, (5.0, 2.0, 0.5))])
def test_the_noise_gains_svf_target_equals_the_filter_stage_run_sample_by_sample(r1, r2, mu):
    """``svf_noise_target`` is the stage's position channel and target in Python floats: the same numbers as the
    stage itself (its compiled step called per sample, the proposed-filtered correction from the state before it)."""
    from servoid.assessment import svf_noise_target
    from servoid.estimators.regression import FilterConfig, FilterStage
    from servoid.models.terms import Regressor

    h = 1e-3
    n = np.random.default_rng(7).standard_normal(600)
    stage = FilterStage(Regressor.parse(["1"]), h, FilterConfig(r1, r2), warmup=0.0)
    stage.reset()
    ref = np.empty(n.size)
    phi = np.empty(1)
    for k in range(n.size):
        z0, z1 = stage.state[0, 0], stage.state[0, 1]
        ref[k] = stage(n[k], 0.0, 0.0, 0.0, phi)
        if mu is not None and k:
            ref[k] += (mu[0] * z0 + mu[1] * z1) / mu[2]
    got = svf_noise_target(n, h, r1, r2, mu)
    assert np.array_equal(got, ref)


def test_the_batch_ls_disagreement_reads_in_percent_of_the_batch_ls_value_without_exponents():
    """matched on the servo benchmark: a = 0.089764 against 0.35 read '-2.9e+02 %' (of the estimate's own value),
    b = 42.522 against 87.001 '-1e+02 %'; the user reads the difference against the reference."""
    from servoid.assessment import disagreement

    msg = disagreement("a", 0.089764, 0.35, 0.0427)
    assert "0.089764 against 0.35 (-74 % of the batch LS's value, 6.1 times their combined std)" in msg, msg
    assert "(-51 % of the batch LS's value" in disagreement("b", 42.522, 87.001, 1.35)
    assert "(2.5 % of the batch LS's value" in disagreement("c", 1.025, 1.0, 0.001)
    assert "the batch LS gives 0" in disagreement("beta", 0.1, 0.0, 0.01)


def test_a_drift_to_zero_or_at_zero_std_is_said_in_numbers_without_a_numpy_warning():
    # an estimate projected onto a bound of 0 (test_faults' bounds) divided by |theta| = 0: "drift infinite %" and a
    # RuntimeWarning; a std of 0 the same for the drift in std
    import warnings

    from servoid.assessment import drift_warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out, percent = drift_warnings(np.array([0.0, 2.0]), np.array([0.3, 1.0]), np.array([0.01, 0.0]),
                                      ("beta", "a"), 1.0)
    assert out[0].startswith("beta is still moving: drift -0.3 (ending at 0) over the last")
    assert out[1].startswith("a is still moving: drift 50 % over") and "(infinite std)" in out[1]
    assert np.isnan(percent[0]) and percent[1] == 50.0


@slow_without_jit
def test_twin_rounds_hold_one_twin_and_one_result_at_a_time(monkeypatch):
    """The twins of a round were all simulated before the first was identified, and each twin's result lived on while
    the next was identified: n logs and two results per sample at the peak (10^6 samples: about 64 MB a twin's log,
    100 MB a result).  Each twin is now simulated when its turn comes and dropped, with its result, before the next;
    the deviations and residuals are the same bit for bit."""
    import weakref

    import servoid.simulation.twins as twins_mod
    from servoid.assessment import twin_deviations

    raw = copy.deepcopy(RAW)
    raw["simulation"]["duration"] = 2.0
    cfg = parse_config(raw)
    log = simulate(cfg)
    theta = np.array(cfg.plant.theta)
    ref_rms: list = []
    ref = twin_deviations(log, cfg, "batch-ls", theta, identify, residuals=ref_rms)
    simulated = []
    real = twins_mod.simulate_closed_loop

    def counting(*a, **k):
        out = real(*a, **k)
        simulated.append(weakref.ref(out))
        return out

    monkeypatch.setattr(twins_mod, "simulate_closed_loop", counting)
    results, alive = [], []

    def watched(tw, c, method):
        # (an assertion here would be caught by the round as a twin that raised)
        alive.append((sum(r() is not None for r in simulated), sum(r() is not None for r in results)))
        res = identify(tw, c, method)
        results.append(weakref.ref(res))
        return res

    rms: list = []
    out = twin_deviations(log, cfg, "batch-ls", theta, watched, residuals=rms)
    assert alive == [(1, 0)] * 5, "(twin logs, earlier results) alive while each twin is identified"
    np.testing.assert_array_equal(out, ref)
    assert rms == ref_rms


def test_batch_fit_matrices_are_let_go_before_its_assessment(monkeypatch):
    """The batch LS's fits (regressor matrix, instruments, target, residual: (2p + 3) x 8 B a sample) were held while
    its assessment simulated and re-identified the twins and ran the lack-of-fit test, though the history already
    had them, and so was the cut-off check's refit, of which the assessment reads only the estimate; they are let
    go first.  The result is the same bit for bit."""
    import gc

    import servoid.identification as ident
    from servoid.assessment import clear_memo
    from servoid.estimators.lsq import BatchResult

    raw = copy.deepcopy(RAW)
    raw["simulation"]["duration"] = 2.0
    cfg = parse_config(raw)
    log = simulate(cfg)
    clear_memo()
    ref = identify(log, cfg, "batch-ls")
    clear_memo()
    real = ident.assess
    alive = []

    def counting(history, log_, config, method, **kw):
        if method == "batch-ls":
            gc.collect()
            alive.append(sum(isinstance(o, BatchResult) for o in gc.get_objects()))
        return real(history, log_, config, method, **kw)

    import servoid.assessment as assessment

    real_lof, at_lof = assessment._lack_of_fit_memo, []

    def lof_counting(*a):
        gc.collect()
        at_lof.append(sum(isinstance(o, BatchResult) for o in gc.get_objects()))
        return real_lof(*a)

    monkeypatch.setattr(ident, "assess", counting)
    monkeypatch.setattr(assessment, "_lack_of_fit_memo", lof_counting)
    res = identify(log, cfg, "batch-ls")
    clear_memo()
    assert alive and max(alive) == 0, f"BatchResults alive at the batch LS's assessments: {alive}"
    # the cut-off check's refit too, at the lack-of-fit test
    assert at_lof and max(at_lof) == 0, f"BatchResults alive at the lack-of-fit test: {at_lof}"
    np.testing.assert_array_equal(res.theta, ref.theta)
    np.testing.assert_array_equal(res.std, ref.std)
    assert res.warnings == ref.warnings


def test_the_updated_rows_are_read_in_place_and_a_gap_gives_the_same_as_its_copy(monkeypatch):
    # a method updates on one run of samples (after its warm-up): its statistics read the history's own rows, not
    # copies held through the twins ((2p + 1) x 8 B a sample); rows with a gap are selected as before
    import servoid.assessment as am

    cfg = _cfg(identifier={"tolerance": 50.0})
    phi, y = _linear_case(4)
    phi, y = phi.copy(), y.copy()
    phi[:300] = np.nan
    y[:300] = np.nan
    path = _ls_path(np.nan_to_num(phi), np.nan_to_num(y))
    seen = []
    real = am.score_covariance

    def spy(p, yy, *args, **kw):
        seen.append((np.shares_memory(p, phi), np.shares_memory(yy, y)))
        return real(p, yy, *args, **kw)

    monkeypatch.setattr(am, "score_covariance", spy)
    a = assess(_hist(phi, y, path), _Log(len(y)), cfg, "rls", compare=False)
    assert seen and all(v == (True, True) for v in seen)
    # the same rows with a gap: a mask (copies), and the numbers of copying the one run by hand
    gap = phi.copy()
    gap[2000] = np.nan
    ref = assess(_hist(gap, y, path), _Log(len(y)), cfg, "rls", compare=False)
    by_hand = assess(_hist(phi[300:].copy(), y[300:].copy(), path[300:]), _Log(len(y))._from(300), cfg, "rls",
                     compare=False)
    assert np.array_equal(a.std, by_hand.std)
    assert a.details == by_hand.details
    keep = np.isfinite(gap[:, 0])
    clock = _Log(len(y))
    clock.t = clock.t[keep]
    gap_by_hand = assess(_hist(gap[keep], y[keep], path[keep]), clock, cfg, "rls", compare=False)
    assert np.array_equal(ref.std, gap_by_hand.std) and ref.details == gap_by_hand.details
