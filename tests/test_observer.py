"""The friction-velocity observer of rls and kalman (``servoid.estimators.observer``).

(a) the kernel agrees with its numpy twin; (b) with the true model and the exact position it gives the plant's
velocity (to the integration error); (c) the growing memory weighs a sample taken at tau by (tau / t)^alpha;
(d) bad settings name the field; (e) a checkpoint mid-run resumes to the last bit; (f) on a sharp friction plant
it beats the centred velocity it replaced.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from naive import information_step as naive_information_step
from naive import observer_step as naive_observer_step
from naive import observer_substeps as naive_observer_substeps

from servoid.api import identify, simulate
from servoid.assembly import OnlineIdentifier, build_estimator, method_gains
from servoid.checkpoint import load_checkpoint, save_checkpoint
from servoid.errors import ConfigError
from servoid.estimators.observer import VelocityObserver
from servoid.estimators.record_kernels import KALMAN, RLS, discount_regression
from servoid.estimators.observer_kernels import MAX_SUBSTEPS, OS_V, OS_X, observer_substeps
from servoid.experiments.zoo import draw_plants
from servoid.io.config import parse_config
from servoid.models.terms import Regressor


def _raw(family: str, seed: int = 2, duration: float = 3.0) -> dict:
    raw = copy.deepcopy(draw_plants(1, seed, families=[family], duration=(duration, duration))[0].raw)
    raw["identifier"]["uncertainty"] = "none"
    return raw


def test_the_observer_kernel_agrees_with_its_numpy_twin(rng):
    reg = Regressor.parse(["-position", "-velocity", "-tanh(20*velocity)", "-sin(position)", "1", "input"])
    theta = np.array([30.0, 1.5, 2.0, 5.0, 0.7, 40.0])
    obs = VelocityObserver(reg, 1e-3, 25.0)
    y = np.cumsum(rng.standard_normal(300)) * 1e-3
    u = rng.standard_normal(300)
    z = None
    for k in range(300):
        v = obs(y[k], u[k], theta)
        if k == 0:
            assert v == 0.0 and obs.ostate[OS_X] == y[0]      # starts at the measured position, at rest
            z = np.array([y[0], 0.0])
            continue
        z = naive_observer_step(z, y[k - 1], y[k], u[k - 1], theta, reg.codes, reg.params, 1e-3, 25.0)
        np.testing.assert_allclose([obs.ostate[OS_X], obs.ostate[OS_V]], z, rtol=1e-12, atol=1e-15)
        assert v == obs.ostate[OS_V]
    # a non-finite position is not taken in: NaN, the state unchanged
    before = obs.ostate.copy()
    assert np.isnan(obs(np.nan, 0.0, theta))
    np.testing.assert_array_equal(obs.ostate, before)


@pytest.mark.parametrize("h", [1e-3, 5e-3])
def test_the_substepped_kernel_agrees_with_its_numpy_twin_on_stiff_friction(rng, h):
    """fc tanh(k v) with h fc k beyond RK4's stability bound (2.785) at 200 Hz: the kernel splits the sample into
    the twin's number of substeps and agrees with it; at 1 kHz with the same plant one step is taken."""
    reg = Regressor.parse(["-velocity", "-tanh(1000*velocity)", "1", "input"])
    theta = np.array([10.0, 0.65, 0.2, 500.0])
    obs = VelocityObserver(reg, h, 60.0)
    y = np.cumsum(rng.standard_normal(200)) * 1e-5
    u = 1e-3 * rng.standard_normal(200)
    obs(y[0], u[0], theta)
    z = np.array([y[0], 0.0])
    counts = set()
    for k in range(1, 200):
        n = naive_observer_substeps(theta, reg.codes, reg.params, z[0], z[1], 60.0, h)
        assert n == observer_substeps(theta, reg.codes, reg.params, z[0], z[1], 120.0, 3600.0, h)
        counts.add(n)
        z = naive_observer_step(z, y[k - 1], y[k], u[k - 1], theta, reg.codes, reg.params, h, 60.0)
        obs(y[k], u[k], theta)
        np.testing.assert_allclose([obs.ostate[OS_X], obs.ostate[OS_V]], z, rtol=1e-12, atol=1e-15)
    # rho = 875 /s here (fc k + a = 660 on the velocity, l1 = 120, l2 = 3600): h rho 0.87 at 1 kHz (one step), 4.4 at 200 Hz
    assert counts == ({1} if h == 1e-3 else {5})


def test_the_substep_count_is_bounded_and_one_on_a_soft_model():
    reg = Regressor.parse(["-position", "-velocity", "-tanh(20*velocity)", "input"])
    theta = np.array([30.0, 1.5, 2.0, 40.0])
    assert observer_substeps(theta, reg.codes, reg.params, 0.1, 1.0, 50.0, 625.0, 1e-3) == 1
    wild = np.array([30.0, 1.5, 1e9, 40.0])                     # estimates far off: bounded, not runaway
    assert observer_substeps(wild, reg.codes, reg.params, 0.1, 1.0, 50.0, 625.0, 1e-3) == MAX_SUBSTEPS


@pytest.mark.parametrize("index", [8, 20])
def test_at_200_hz_a_sharp_friction_observer_stays_stable(index):
    """Two zoo plants of seed 31 simulated at 200 Hz (joint-sharp-coulomb-008, linear-stage-020): one RK4 step per
    sample through fc tanh(k v) left RK4's stability region, and kalman ran away to 6e4 % on the first and rls and
    kalman ended 2.8 % off on the second (0.14 % and 0.32 % with the substeps)."""
    raw = copy.deepcopy(draw_plants(21, 31)[index].raw)
    raw["identifier"]["uncertainty"] = "none"
    raw["simulation"]["sample_time"] = 0.005
    cfg = parse_config(raw)
    log = simulate(cfg)
    truth = np.array(cfg.plant.theta)
    for method in ("rls", "kalman"):
        worst = np.max(np.abs(identify(log, cfg, method).theta - truth) / np.abs(truth))
        assert worst < 0.01, (method, worst)


def test_with_the_true_model_it_gives_the_plants_velocity():
    raw = _raw("joint-sharp-coulomb", duration=4.0)
    raw.pop("sensor", None)                                       # the exact position
    cfg = parse_config(raw)
    log = simulate(cfg)
    gains = method_gains(cfg, "rls", log.sample_time)
    obs = VelocityObserver(cfg.plant.phi, log.sample_time, gains.observer_bandwidth)
    theta = np.array(cfg.plant.theta)
    v = np.array([obs(x, u, theta) for x, u in zip(log.position, log.input)])
    settled = log.t > 10 * obs.settling_time
    err = np.max(np.abs(v - log.true_velocity)[settled]) / np.max(np.abs(log.true_velocity))
    assert err < 1e-4
    # with the initial estimates (off by up to 50 %) it is biased: the model is what makes it exact
    obs.reset()
    theta0 = np.array(cfg.theta0())
    v0 = np.array([obs(x, u, theta0) for x, u in zip(log.position, log.input)])
    assert np.max(np.abs(v0 - log.true_velocity)[settled]) / np.max(np.abs(log.true_velocity)) > 100 * err


def test_the_growing_memory_weighs_a_sample_by_the_power_of_its_age():
    """The discount's product from tau to t is (tau / t)^alpha (past the floor t_min), to the rate's quadrature."""
    reg = Regressor.parse(["-velocity", "-tanh(50*velocity)", "input"])
    h, alpha = 1e-3, 3.0
    obs = VelocityObserver(reg, h, 20.0, alpha, t_min=1.5)
    theta = np.array([1.0, 2.0, 50.0])
    log_weight = np.zeros(8001)
    for k in range(8001):
        obs(0.0, 0.0, theta)
        s = obs.discount()
        assert 0.0 < s < 1.0
        log_weight[k] = np.log(s)
    tail = np.cumsum(log_weight[::-1])[::-1]           # log of the product from sample k to the end
    t_end = 8001 * h
    for tau in (2.0, 4.0, 6.0):
        k = int(round(tau / h))
        assert tail[k] == pytest.approx(alpha * np.log(tau / t_end), rel=1e-3)
    # below the floor the rate is alpha / t_min
    assert log_weight[10] == pytest.approx(-alpha * h / 1.5)
    assert VelocityObserver(reg, h, 20.0, 0.0).discount() == 1.0


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_the_discount_scales_the_information_and_keeps_the_estimates(method):
    """``discount_regression``: RLS ``X s``, ``F s``, ``D s`` (the factors still ``X``'s, the next step the numpy
    twin's solve); Kalman the covariance ``/ s``; the estimates unchanged."""
    cfg = parse_config(_raw("joint-sharp-coulomb", duration=3.0))
    log = simulate(cfg)
    online = OnlineIdentifier(cfg, log.sample_time, method)
    est = online.estimator
    assert est.observer is not None
    for k in range(2500):
        online.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    s = 0.97
    theta = est.theta.copy()
    if method == "rls":
        X, F = est.info.X.copy(), est.info.F.copy()
        discount_regression(RLS, est.info.X, est.info.F, est.info.ldl, s)
        np.testing.assert_array_equal(est.info.X, X * s)
        np.testing.assert_array_equal(est.info.F, F * s)
        L = np.tril(est.info.ldl, -1) + np.eye(est.p)
        D = np.diag(1.0 / np.diag(est.info.ldl))
        np.testing.assert_allclose(L @ D @ L.T, est.info.X, rtol=1e-12, atol=1e-12 * np.max(np.abs(X)))
        phi, y = np.array(est.update_regressor, dtype=float), 1.0
        X_ref, F_ref, th_ref = naive_information_step(est.info.X.copy(), est.info.F.copy(), phi, y, est.info.d,
                                                      est.info.c)
        est.info.step(est.theta, phi, y)
        np.testing.assert_allclose(est.theta, th_ref, rtol=1e-9)
    else:
        P = est.cov.copy()
        discount_regression(KALMAN, est.cov, est._K, est._Pp, s)
        np.testing.assert_array_equal(est.cov, P / s)
        np.testing.assert_array_equal(est.theta, theta)


def test_the_fault_guards_skip_is_taken_with_the_observer():
    """The guard skips a sample by a NaN derivative and, for an estimator that makes its own velocity,
    ``skip_next``: the observer's finite velocity must not override it."""
    cfg = parse_config(_raw("joint-sharp-coulomb", duration=3.0))
    log = simulate(cfg)
    est = build_estimator(cfg, log.sample_time, "rls")
    assert est.observer is not None and est.skip_next is False
    for k in range(len(log)):
        est.skip_next = True
        est.update(log.position[k], np.nan, np.nan, log.input[k], log.reference[k], log.reference_velocity[k])
        assert np.isnan(est.error) and not est.skip_next
    np.testing.assert_array_equal(est.theta, est.theta0)


def test_a_named_delayed_source_adds_no_delay_line_to_the_observer():
    raw = _raw("joint-sharp-coulomb")
    raw["identifier"]["differentiator"] = {"kind": "jacobi", "window": 0.1, "delay": 0.05}
    raw["identifier"]["rls"] = {"velocity": "observer"}
    est = build_estimator(parse_config(raw), 1e-3, "rls")
    assert est.observer is not None and est.stage.D == 0
    raw["identifier"]["differentiator"] = {"kind": "dirty"}      # its velocity and acceleration lag differently
    assert build_estimator(parse_config(raw), 1e-3, "rls").stage.D == 0


def test_an_observer_bandwidth_of_zero_is_derived():
    raw = _raw("joint-sharp-coulomb")
    raw["identifier"]["rls"] = {"observer_bandwidth": 0.0}
    cfg = parse_config(raw)
    assert method_gains(cfg, "rls", 1e-3).observer_bandwidth == method_gains(parse_config(_raw("joint-sharp-coulomb")),
                                                                           "rls", 1e-3).observer_bandwidth > 0


@pytest.mark.parametrize("gain, value, match", [("velocity", "derivatives", "identifier.rls.velocity"),
                                                ("memory_exponent", -1.0, "identifier.rls.memory_exponent"),
                                                ("observer_bandwidth", "fast", "identifier.rls.observer_bandwidth")])
def test_bad_observer_settings_name_the_field(gain, value, match):
    raw = _raw("joint-sharp-coulomb")
    raw["identifier"]["rls"] = {gain: value}
    with pytest.raises(ConfigError, match=match):
        build_estimator(parse_config(raw), 1e-3, "rls")


def test_the_observer_needs_the_filtered_regression():
    raw = _raw("joint-sharp-coulomb")
    raw["identifier"]["rls"] = {"velocity": "observer", "filter": "none"}
    with pytest.raises(ConfigError, match="identifier.rls.velocity.*filter = 'svf'"):
        build_estimator(parse_config(raw), 1e-3, "rls")


def test_no_friction_terms_no_observer():
    cfg = parse_config(_raw("duffing"))
    assert build_estimator(cfg, 1e-3, "rls").observer is None


def test_a_checkpoint_mid_run_resumes_to_the_last_bit(tmp_path):
    cfg = parse_config(_raw("mass-spring-coulomb", duration=5.0))
    log = simulate(cfg)
    whole = OnlineIdentifier(cfg, log.sample_time, "rls")
    for k in range(len(log)):
        whole.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    first = OnlineIdentifier(cfg, log.sample_time, "rls")
    assert first.estimator.observer is not None
    half = int(0.6 * len(log))
    for k in range(half):
        first.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    save_checkpoint(tmp_path / "ck.npz", first, sample=half, config=cfg, method="rls")
    second = OnlineIdentifier(cfg, log.sample_time, "rls")
    start = load_checkpoint(tmp_path / "ck.npz", second, config=cfg, method="rls")
    for k in range(start, len(log)):
        second.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    np.testing.assert_array_equal(second.theta, whole.theta)


def test_on_a_sharp_friction_joint_the_observer_beats_the_centred_velocity():
    """Zoo seed 1's mass-spring-coulomb-009 (tanh(20 v)), 8 s of it: 0.48 % against 1.6 % on the centred velocity
    with the filter derived from the reference (the whole 20 s record: 0.076 % against 1.9 %; with the fixed
    r1 = 20, r2 = 400 it was 0.30 % against 3.6 %)."""
    raw = copy.deepcopy(draw_plants(10, 1, duration=(8.0, 8.0))[9].raw)
    raw["identifier"]["uncertainty"] = "none"
    cfg = parse_config(raw)
    log = simulate(cfg)
    truth = np.array(cfg.plant.theta)
    worst = lambda th: float(np.max(np.abs(th - truth) / np.abs(truth)))  # noqa: E731
    assert build_estimator(cfg, log.sample_time, "rls").observer is not None
    obs = identify(log, cfg, "rls")
    raw["identifier"]["rls"] = {"velocity": "source"}
    centred = identify(log, parse_config(raw), "rls")
    assert worst(obs.theta) < 0.0075 < 0.01 < worst(centred.theta)
