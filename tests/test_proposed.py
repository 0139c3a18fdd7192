"""The proposed identifier: streaming == batch, recovery on noise-free data, SPD covariance."""

import numpy as np
import pytest
from conftest import JIT_DISABLED, config_from, slow_without_jit

import servoid
from servoid.control import PDConfig
from servoid.estimators import ProposedConfig, ProposedIdentifier
from servoid.identification import OnlineIdentifier, build_estimator, derivatives_for
from servoid.models import Regressor

EXACT = {"kind": "exact"}
IDEAL = {"encoder_ppr": 0, "resolution": 0.0}


def _short(name, duration=2.0):
    return config_from(name, simulation={"duration": duration})


def test_run_is_exactly_a_loop_of_update():
    cfg = _short("servo-benchmark")
    log = servoid.simulate(cfg)
    vel, acc = derivatives_for(log, cfg)
    est = build_estimator(cfg, log.sample_time)
    hist = est.run(log.position, vel, acc, log.input, log.reference, log.reference_velocity)
    est.reset()
    rows = [est.update(log.position[k], vel[k], acc[k], log.input[k], log.reference[k],
                       log.reference_velocity[k]).copy() for k in range(len(log))]
    np.testing.assert_array_equal(hist.theta, np.array(rows))


def test_streaming_identifier_equals_identify():
    cfg = _short("servo-benchmark")
    log = servoid.simulate(cfg)
    batch = servoid.identify(log, cfg)
    online = OnlineIdentifier(cfg, log.sample_time)
    for k in range(len(log)):
        online.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    np.testing.assert_array_equal(online.theta, batch.theta)


def test_identification_starts_when_the_differentiator_is_valid():
    cfg = _short("servo-benchmark")
    log = servoid.simulate(cfg)
    res = servoid.identify(log, cfg)
    h = int(round(cfg.identifier.differentiator.window / (2 * log.sample_time)))
    first = int(np.argmax(res.history.active))
    assert first == 5 + h
    np.testing.assert_array_equal(res.history.theta[:first], np.tile(res.theta0, (first, 1)))


@pytest.mark.parametrize("name", ["servo-benchmark", "mass-spring-coulomb", "duffing"])
def test_recovery_within_one_percent_with_exact_derivatives(name):
    """Issue 2: exact measurements, estimates starting 50 % off, every parameter within 1 % in 20 s."""
    cfg = config_from(name, sensor=IDEAL, **{"identifier.differentiator": EXACT})
    res = servoid.identify(servoid.simulate(cfg), cfg)
    assert np.all(np.abs(res.theta0 / res.truth - 0.5) < 1e-12)
    assert np.max(np.abs(res.errors_percent)) < 1.0, res.table()


@pytest.mark.parametrize("name, bound", [("servo-benchmark", 1.0), ("duffing", 1.0), ("mass-spring-coulomb", 2.0)])
def test_recovery_with_the_algebraic_differentiator_on_unquantized_data(name, bound):
    """The differentiator is exact on polynomials only: Coulomb friction makes the acceleration
    jump at every velocity reversal, which costs the mass-spring example about 1.3 %."""
    cfg = config_from(name, sensor=IDEAL)
    res = servoid.identify(servoid.simulate(cfg), cfg)
    assert np.max(np.abs(res.errors_percent)) < bound, res.table()


def test_servo_benchmark_with_a_2000_pulse_encoder_is_within_3_percent():
    """Issue 2's target for the documented benchmark configuration (window 0.7 s)."""
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    res = servoid.identify(servoid.simulate(cfg), cfg)
    assert np.max(np.abs(res.errors_percent)) < 3.0, res.table()


@slow_without_jit
def test_the_benchmark_window_is_where_truncation_meets_the_encoders_noise():
    """docs/tuning.md's window table: with the 2000-pulse encoder 0.7 s beats 0.5 s (quantization noise) and 0.9 s
    (truncation); without the encoder's noise the shorter 0.5 s is the better one."""
    def worst(window, sensor=None):
        extra = {"sensor": sensor} if sensor else {}
        cfg = config_from("servo-benchmark", identifier={"uncertainty": "none"},
                          **{"identifier.differentiator": {"kind": "algebraic", "window": window}}, **extra)
        return np.max(np.abs(servoid.identify(servoid.simulate(cfg), cfg).errors_percent))

    encoder = {w: worst(w) for w in (0.5, 0.7, 0.9)}
    assert encoder[0.7] < 1.0 < min(encoder[0.5], encoder[0.9]), encoder
    ideal = {w: worst(w, IDEAL) for w in (0.5, 0.7)}
    assert ideal[0.5] < ideal[0.7] < 1.0, ideal


def _synthetic_stream(n, rng):
    t = np.arange(n) * 1e-3
    x = 1.2 * np.sin(t) + 2 * np.sin(2 * t)
    v = 1.2 * np.cos(t) + 4 * np.cos(2 * t)
    a = -1.2 * np.sin(t) - 8 * np.sin(2 * t) + 0.1 * rng.standard_normal(n)
    return x, v, a


def _covariance_soak(n, rng):
    reg = Regressor.parse(["-velocity", "input", "-sin(position)", "1"])
    est = ProposedIdentifier(reg, 1e-3, ProposedConfig(P0=1e4), [0.175, 43.5, 6.6, 0.25], controller=PDConfig(kp=5.0, kd=0.2))
    x, v, a = _synthetic_stream(n, rng)
    u = 5.0 * (x - x) + 0.0 * v
    for k in range(n):
        est.update(x[k], v[k], a[k], u[k], x[k], v[k])
        if k % 10000 == 0:
            assert np.array_equal(est.info.X, est.info.X.T)
    assert np.array_equal(est.info.X, est.info.X.T)
    assert np.linalg.eigvalsh(est.info.X)[0] > 0 and np.linalg.eigvalsh(est.P)[0] > 0
    assert np.all(np.isfinite(est.theta)) and np.all(np.isfinite(est.P))


def test_covariance_spd_soak_reduced(rng):
    _covariance_soak(100_000, rng)


@pytest.mark.slow
def test_covariance_spd_soak_one_million_samples(rng):
    """Issue 2: P symmetric positive definite, no NaN, over 10^6 samples from P0 = 1e4 I."""
    _covariance_soak(1_000_000, rng)


def test_json_result_is_keyed_by_parameter_names():
    cfg = _short("duffing")
    d = servoid.identify(servoid.simulate(cfg), cfg).to_dict()
    assert d["method"] == "proposed" and list(d["parameters"]) == ["d", "k", "k3", "g"]
    assert set(d["true"]) == set(d["parameters"])


def test_parameter_values_is_the_jsons_parameters_and_parameters_the_names():
    cfg = _short("duffing")
    res = servoid.identify(servoid.simulate(cfg), cfg)
    assert res.parameters == ("d", "k", "k3", "g")
    assert res.parameter_values == res.to_dict()["parameters"] == dict(zip(res.parameters, map(float, res.theta)))


def test_delay_consistent_comparison_removes_the_bias_of_a_delayed_derivative_source():
    """Feed derivatives that refer to t - D h: comparing at that instant (delay lines) recovers
    theta as well as the undelayed source; comparing at t (the published form) is biased.
    (Measured: D = 1, 5, 20, 50 ms give 0.00, 0.02, 0.93, 98 % with the delay lines against 0.98, 4.7,
    17, 35 % without: beyond about 20 ms the adaptation loop itself, closed through the
    estimation system's state errors, is delayed too much.)"""
    cfg = config_from("servo-benchmark", sensor=IDEAL, **{"identifier.differentiator": EXACT})
    log = servoid.simulate(cfg)
    D = 5                                                     # 5 ms
    v = np.r_[np.full(D, np.nan), log.true_velocity[:-D]]
    a = np.r_[np.full(D, np.nan), log.true_acceleration[:-D]]
    errs = {}
    for delay in (0, D):
        est = ProposedIdentifier(cfg.plant.phi, log.sample_time, ProposedConfig(**cfg.identifier.gains["proposed"]),
                                 cfg.theta0(), controller=cfg.controller, delay_samples=delay)
        hist = est.run(log.position, v, a, log.input, log.reference, log.reference_velocity)
        errs[delay] = np.max(np.abs(100 * (hist.theta[-1] / np.array(cfg.plant.theta) - 1)))
    assert errs[D] < 0.1 and errs[0] > 2.0, errs


def test_rmc_diagnoses_the_regressor_its_update_used():
    """RMC updates on the plant's phi1 = phi(x, xi2, u); its excitation check and R_min must see phi1, not phi2."""
    from conftest import config_from
    from servoid.identification import build_estimator, derivatives_for

    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    log = servoid.simulate(cfg)
    vel, acc = derivatives_for(log, cfg)
    est = build_estimator(cfg, log.sample_time, "rmc")
    hist = est.run(log.position, vel, acc, log.input, log.reference, log.reference_velocity, diagnostics=True)
    act = hist.active
    phi1 = cfg.plant.phi(log.position, vel, log.input)
    np.testing.assert_allclose(hist.extras["phi"][act], phi1[act], rtol=1e-12, atol=1e-12)
    # phi2 (the estimation system's regressor) differs: the diagnostics would otherwise have used it
    assert not np.allclose(est.phi, est.update_regressor)
    R = np.outer(est.update_regressor, est.update_regressor) + 2.0 * est.info.rate * est.info.X
    assert hist.R_min[-1] == pytest.approx(float(np.linalg.eigvalsh(R)[0]), rel=1e-9, abs=1e-12)
    res = servoid.identify(log, cfg, "rmc")
    np.testing.assert_allclose(res.history.extras["phi"][act], phi1[act], rtol=1e-12, atol=1e-12)


def test_proposed_diagnoses_phi2():
    from conftest import config_from

    cfg = config_from("servo-benchmark", simulation={"duration": 1.0})
    log = servoid.simulate(cfg)
    from servoid.identification import build_estimator, derivatives_for

    vel, acc = derivatives_for(log, cfg)
    est = build_estimator(cfg, log.sample_time, "proposed")
    est.run(log.position, vel, acc, log.input, log.reference, log.reference_velocity)
    np.testing.assert_array_equal(est.phi, est.update_regressor)       # undelayed: phi2 of this sample


def _pendulum(kd, duration=20.0):
    """A pendulum with viscous and smooth Coulomb friction, gravity and an offset, under PD with the given kd and
    no weights in the configuration (the defaults apply); theta0 40-100 % off."""
    from servoid.io.config import parse_config

    return parse_config({
        "plant": {"parameters": ["a", "fc", "g", "b", "d"],
                  "regressor": ["-velocity", "-tanh(50*velocity)", "-sin(position)", "input", "1"],
                  "theta": [1.2, 3.0, 19.6, 40.0, -0.8]},
        "controller": {"kp": 5.0, "kd": kd, "saturation": 2.0},
        "reference": {"kind": "sines", "amplitudes": [0.8, 0.4, 0.3], "frequencies": [0.7, 2.3, 5.1]},
        "sensor": {"encoder_ppr": 4096, "seed": 3},
        "simulation": {"duration": duration, "sample_time": 0.001},
        "identifier": {"theta0": [0.6, 1.5, 12.0, 25.0, 0.0], "uncertainty": "none"}})


def test_the_default_weights_hold_their_polynomial_at_the_damping_floor():
    """mu2 >= 2 zeta_w sqrt(mu1 mu3): the rule's own mu2 = 5 (a0 + b0 kd) where the loop is damped enough, the
    floor where it is not (kd = 0 leaves only the plant's a0)."""
    from servoid.assembly import method_gains
    from servoid.estimators.defaults import WEIGHT_DAMPING_FLOOR, loop_scales

    for kd, floored in ((0.0, True), (0.3, True), (1.0, False)):
        cfg = _pendulum(kd)
        g = method_gains(cfg, "proposed", 1e-3)
        b0, a0 = loop_scales(cfg.plant.phi, cfg.theta0())
        assert g.mu1 == pytest.approx(9 * b0 * 5.0) and g.mu3 == 1.0
        rule = 5 * (a0 + b0 * kd)
        assert g.mu2 == pytest.approx(2 * WEIGHT_DAMPING_FLOOR * g.mu1 ** 0.5 if floored else rule)
        assert (rule < g.mu2) == floored


@pytest.mark.skipif(JIT_DISABLED, reason="a 20 s record through the pure-Python kernels")
def test_a_loop_without_derivative_gain_is_identified_by_the_default_method():
    """kd = 0: the loop's damping is the plant's friction alone (zeta 0.03 as theta0 places it).  Before the floor
    the default proposed ended 158 % off (warned); now within 2.5 %, as batch LS is within 0.1 %."""
    cfg = _pendulum(0.0)
    log = servoid.simulate(cfg)
    res = servoid.identify(log, cfg)
    truth = np.array(cfg.plant.theta)
    assert np.max(np.abs(res.theta / truth - 1)) < 0.025


def _floor_arm(quantizer: str, duration: float = 10.0):
    """A user's arm (review 2026-12-24): sin and cos gravity, a 1024-count counter that truncates, 500 Hz."""
    from servoid.io.config import parse_config

    return parse_config({
        "plant": {"parameters": ["a", "fc", "g1", "g2", "b"],
                  "regressor": ["-velocity", "-tanh(50*velocity)", "-sin(position)", "-cos(position)", "input"],
                  "theta": [2.0, 0.8, 30.0, 4.0, 25.0]},
        "controller": {"kp": 16.0, "kd": 0.9, "reference_velocity": True},
        "reference": {"kind": "sines", "offset": 0.6, "amplitudes": [0.3, 0.8, 0.4, 0.15],
                      "frequencies": [0.25, 1.3, 3.7, 8.3]},
        "sensor": {"encoder_ppr": 1024, "quantizer": quantizer},
        "simulation": {"duration": duration, "sample_time": 0.002},
        "identifier": {"theta0": [2.6, 0.5, 22.0, 5.2, 19.0], "uncertainty": "none"}})


def test_a_truncating_counter_is_read_at_its_cells_centres():
    """Read as a rounding sensor's, a truncating counter's record gives the plant half a step further on: the
    gravity's phase turned by s / 2, g2 = 4 off by g1 sin(s / 2) = 0.092 (2.3 %).  With quantizer = "floor" the
    record is read at its cells' centres and g2 is within 0.5 %; OnlineIdentifier does the same, to the last bit."""
    cfg = _floor_arm("floor")
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    floor = servoid.identify(log, cfg, "proposed")
    rounding = servoid.identify(log, _floor_arm("round"), "proposed")
    assert floor.settings["sensor"] == {"quantizer": "floor", "centre_shift": cfg.sensor.step / 2}
    assert "sensor" not in rounding.settings
    g2 = cfg.plant.parameters.index("g2")
    assert abs(rounding.theta[g2] - truth[g2]) / truth[g2] > 0.015
    assert abs(floor.theta[g2] - truth[g2]) / truth[g2] < 0.005
    online = OnlineIdentifier(cfg, log.sample_time, "rls")
    for k in range(len(log)):
        online.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    np.testing.assert_array_equal(online.theta, servoid.identify(log, cfg, "rls").theta)
