"""On-line baselines: RLS (with and without the state-variable filter), gradient, normalised
gradient and the RMC reconstruction share one interface and recover theta on exciting data."""

import numpy as np
import pytest
from conftest import config_from

import servoid
from servoid.identification import build_estimator, derivatives_for

IDEAL = {"encoder_ppr": 0, "resolution": 0.0}
EXACT = {"kind": "exact"}


def _run(cfg, method):
    return servoid.identify(servoid.simulate(cfg), cfg, method)


def test_rls_lambda_one_no_filter_equals_batch_least_squares_on_the_same_regressors():
    cfg = config_from("servo-benchmark", sensor=IDEAL, simulation={"duration": 5.0},
                      **{"identifier.rls": {"lam": 1.0, "P0": 1e12, "filter": "none"}})
    log = servoid.simulate(cfg)
    vel, acc = derivatives_for(log, cfg)
    res = servoid.identify(log, cfg, "rls")
    ok = np.isfinite(vel) & np.isfinite(acc)
    X = cfg.plant.phi(log.position[ok], vel[ok], log.input[ok])
    ls = np.linalg.lstsq(X, acc[ok], rcond=None)[0]
    np.testing.assert_allclose(res.theta, ls, rtol=1e-8)


def test_rls_is_regularised_least_squares_exactly():
    cfg = config_from("servo-benchmark", sensor=IDEAL, simulation={"duration": 3.0},
                      **{"identifier.rls": {"lam": 1.0, "P0": [150.0, 200.0, 50.0, 50.0], "filter": "none"}})
    log = servoid.simulate(cfg)
    vel, acc = derivatives_for(log, cfg)
    res = servoid.identify(log, cfg, "rls")
    ok = np.isfinite(vel)
    X = cfg.plant.phi(log.position[ok], vel[ok], log.input[ok])
    X0 = np.diag([1 / 150.0, 1 / 200.0, 1 / 50.0, 1 / 50.0])
    h = log.sample_time
    want = np.linalg.solve(X0 + h * X.T @ X, X0 @ np.array(cfg.theta0()) + h * X.T @ acc[ok])
    np.testing.assert_allclose(res.theta, want, rtol=1e-9)


@pytest.mark.parametrize(
    "method, gains, sections",
    [
        ("rls", {"lam": 1.0, "P0": 1e6}, {}),
        ("batch-ls", {}, {}),
        ("rls", {"filter": "none", "P0": 1e6}, {"identifier.differentiator": EXACT}),
        ("rmc", {}, {"identifier.differentiator": EXACT}),
        ("gradient", {"gamma": [0.11, 1250.0, 2.1, 1.0], "filter": "none"},
         {"identifier.differentiator": EXACT, "reference": {"name": "xd4"}}),
        ("normalized-gradient", {"gamma": 0.01, "filter": "none"},
         {"identifier.differentiator": EXACT, "reference": {"name": "xd4"}, "simulation": {"duration": 60.0}}),
    ],
)
def test_each_baseline_recovers_theta_within_one_percent_on_noise_free_exciting_data(method, gains, sections):
    cfg = config_from("servo-benchmark", sensor=IDEAL, **{f"identifier.{method}": gains}, **sections)
    res = _run(cfg, method)
    assert np.max(np.abs(res.errors_percent)) < 1.0, res.table()


@pytest.mark.parametrize("method", ["proposed", "rmc", "rls", "gradient", "normalized-gradient", "kalman"])
def test_run_is_a_loop_of_update_for_every_online_method(method):
    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    log = servoid.simulate(cfg)
    vel, acc = derivatives_for(log, cfg)
    est = build_estimator(cfg, log.sample_time, method)
    hist = est.run(log.position, vel, acc, log.input, log.reference, log.reference_velocity)
    est.reset()
    rows = np.array([est.update(log.position[k], vel[k], acc[k], log.input[k], log.reference[k],
                                log.reference_velocity[k]).copy() for k in range(len(log))])
    np.testing.assert_array_equal(hist.theta, rows)
    assert hist.active.any()


def test_labels_mark_reconstructions_and_interpretations():
    cfg = config_from("servo-benchmark", simulation={"duration": 0.5})
    assert "reconstruction" in build_estimator(cfg, 1e-3, "rmc").label
    assert "interpretation" in build_estimator(cfg, 1e-3, "rls").label


@pytest.mark.parametrize("method, gain, value", [("rls", "lam", 1.2), ("rls", "filter", "kalman"), ("rls", "r1", -1.0),
                                                  ("gradient", "gamma", -1.0), ("normalized-gradient", "gamma", 2.5),
                                                  ("rmc", "mu3", 0.0)])
def test_bad_baseline_gains(method, gain, value):
    # refused as the configuration is read (the table's values are checked there, whichever method runs)
    with pytest.raises(servoid.ConfigError, match=f"identifier.*{gain}"):
        build_estimator(config_from("servo-benchmark", simulation={"duration": 0.5},
                                    **{f"identifier.{method}": {gain: value}}), 1e-3, method)
