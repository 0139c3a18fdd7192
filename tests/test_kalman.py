"""The Kalman filter on the parameters (random walk; ``servoid.estimators.kalman``), tested like the
other on-line methods: noise-free recovery, ``run`` equals a loop of ``update``, ``P`` stays SPD."""

import numpy as np
import pytest
from conftest import config_from

import servoid
from servoid.estimators.defaults import relative_covariance
from servoid.estimators.kalman import KalmanConfig, KalmanFilter, kalman_step
from servoid.estimators.registry import METHODS
from servoid.identification import build_estimator

IDEAL = {"encoder_ppr": 0, "resolution": 0.0}


@pytest.mark.parametrize("gains, sections", [
    ({}, {}),
    ({"filter": "none", "Q": 0.0}, {"identifier.differentiator": {"kind": "exact"}}),
])
def test_recovers_theta_within_one_percent_on_noise_free_exciting_data(gains, sections):
    cfg = config_from("servo-benchmark", sensor=IDEAL, **{"identifier.kalman": gains}, **sections)
    res = servoid.identify(servoid.simulate(cfg), cfg, "kalman")
    assert np.max(np.abs(res.errors_percent)) < 1.0, res.table()


def test_covariance_stays_symmetric_positive_definite_for_any_step():
    rng = np.random.default_rng(3)
    p = 4
    theta, P = np.zeros(p), np.diag([1e8, 1e-6, 1.0, 1e4])
    Q, Pp, K = np.diag([0.0, 1e-12, 1e-3, 0.0]), np.empty((p, p)), np.empty(p)
    for k in range(3000):
        phi = rng.standard_normal(p) * 10.0 ** rng.uniform(-3, 3, p)
        kalman_step(theta, P, phi, float(rng.standard_normal()), Q, 1e-6 if k % 2 else 1e3, Pp, K)
        np.testing.assert_array_equal(P, P.T)
        assert np.linalg.eigvalsh(P)[0] > 0, k


def test_one_step_is_the_textbook_update():
    rng = np.random.default_rng(0)
    p = 3
    theta, A = rng.standard_normal(p), rng.standard_normal((p, p))
    P = A @ A.T + np.eye(p)
    Q, R, phi, y = np.diag([0.1, 0.0, 0.2]), 0.5, rng.standard_normal(p), 0.7
    Pm = P + Q
    K = Pm @ phi / (phi @ Pm @ phi + R)
    want_theta = theta + K * (y - phi @ theta)
    want_P = Pm - np.outer(K, phi @ Pm)
    kalman_step(theta, P, phi, y, Q, R, np.empty((p, p)), np.empty(p))
    np.testing.assert_allclose(theta, want_theta, rtol=1e-12)
    np.testing.assert_allclose(P, want_P, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("gain, value", [("R", 0.0), ("R", True), ("Q", -1.0), ("Q", [1.0, True]),
                                         ("filter", "kalman"), ("r1", -1.0)])
def test_bad_gains(gain, value):
    with pytest.raises(servoid.ConfigError, match=f"identifier.*{gain}"):
        KalmanConfig(**{gain: value})


def test_registered_and_in_the_zoo_and_the_cli():
    from servoid.cli import METHODS_EPILOG
    from servoid.experiments.zoo import DEFAULT_METHODS

    assert METHODS["kalman"].estimator is KalmanFilter and METHODS["kalman"].relative_p0
    assert "kalman" in DEFAULT_METHODS and "  kalman " in METHODS_EPILOG
    cfg = config_from("servo-benchmark", simulation={"duration": 0.5})
    est = build_estimator(cfg, 1e-3, "kalman")
    np.testing.assert_allclose(np.diag(est.P), relative_covariance(cfg.theta0()))


def test_the_result_reports_the_gains_it_derived():
    """``settings.gains`` carries the values the run used where the configuration leaves them to the estimator:
    Kalman's ``Q`` and ``proposed-filtered``'s weights, not null."""
    cfg = config_from("servo-benchmark", simulation={"duration": 2.0}, identifier={"uncertainty": "none"})
    log = servoid.simulate(cfg)
    for method, keys in (("kalman", ("Q",)), ("proposed-filtered", ("mu1", "mu2", "mu3"))):
        est = build_estimator(cfg, log.sample_time, method)
        gains = servoid.identify(log, cfg, method).settings["gains"]
        assert all(gains[k] is not None for k in keys)
        if method == "kalman":
            np.testing.assert_array_equal(gains["Q"], np.diag(est.Q))
            np.testing.assert_allclose(gains["Q"], relative_covariance(cfg.theta0(), 1e-10))
        else:
            assert tuple(gains[k] for k in keys) == tuple(est.weights)
