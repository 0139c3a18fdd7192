import numpy as np
import pytest
import scipy.linalg
from conftest import config_from
from naive import rk4_hold as naive_rk4

import servoid
from servoid.control import PDConfig, PDController
from servoid.models import Plant, rk4_hold
from servoid.sensing import Sensor, SensorConfig


def test_rk4_kernel_matches_numpy_twin(rng):
    plant = Plant(("a", "b", "c", "c2", "beta"), ("-velocity", "input", "-sin(position)", "-tanh(20*velocity)", "1"))
    theta = np.array([0.35, 87.0, 13.2, 1.5, 0.5])
    work = np.empty(5)
    for _ in range(20):
        x, v, u = rng.normal(size=3)
        got = rk4_hold(theta, plant.phi.codes, plant.phi.params, x, v, u, 1e-3, 4, work)
        want = naive_rk4(theta, plant.phi.codes, plant.phi.params, x, v, u, 1e-3, 4)
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)


def _linear_loop_exact(kp, kd, a, k, b, h, n, x0):
    """Exact sampled-data closed loop of x'' = -a x' - k x + b u, u = -kp x - kd x' held."""
    A = np.array([[0.0, 1.0], [-k, -a]])
    B = np.array([[0.0], [b]])
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * h)
    Ad, Bd = M[:2, :2], M[:2, 2:]
    s = np.array(x0, dtype=float)
    xs = []
    for _ in range(n):
        xs.append(s[0])
        u = -kp * s[0] - kd * s[1]
        s = Ad @ s + (Bd * u).ravel()
    return np.array(xs)


def test_sampled_loop_matches_exact_discretisation_and_converges_at_fourth_order():
    plant = Plant(("a", "k", "b"), ("-velocity", "-position", "input"), (0.8, 25.0, 10.0), (1.0, 0.0))
    ctrl = PDConfig(kp=20.0, kd=1.0)
    ref = servoid.control.ConstantReference(0.0)
    exact = _linear_loop_exact(20.0, 1.0, 0.8, 25.0, 10.0, 1e-2, 301, (1.0, 0.0))
    errs = []
    for sub in (1, 2, 4):
        sim = servoid.simulation.SimulationConfig(duration=3.0, sample_time=1e-2, substeps=sub)
        log = servoid.simulation.simulate_closed_loop(plant, ctrl, ref, SensorConfig(), sim)
        errs.append(np.max(np.abs(log.true_position - exact)))
    assert errs[-1] < 1e-7
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.7), orders


def test_simulation_is_deterministic_and_seeded():
    cfg = config_from("servo-benchmark", simulation={"duration": 1.0}, sensor={"noise_std": 1e-3})
    a, b = servoid.simulate(cfg), servoid.simulate(cfg)
    for name in a.columns:
        np.testing.assert_array_equal(a.columns[name], b.columns[name])
    c = servoid.simulate(cfg, rng=np.random.default_rng(99))
    assert not np.array_equal(a.position, c.position)
    np.testing.assert_array_equal(a.true_position[:1], c.true_position[:1])


def test_log_columns_and_quantization():
    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    log = servoid.simulate(cfg)
    step = 2 * np.pi / 2000
    assert set(log.columns) == {"t", "position", "reference", "reference_velocity", "input",
                                "true_position", "true_velocity", "true_acceleration"}
    np.testing.assert_allclose(log.position / step, np.round(log.position / step), atol=1e-9)
    assert np.max(np.abs(log.position - log.true_position)) <= step / 2 + 1e-12
    ref = servoid.control.paper_reference(2)
    np.testing.assert_allclose(log.reference, ref.value(log.t), rtol=1e-14)
    # the input is the PD law on the measured position and the true velocity (28)
    u = 1.0 * (log.reference - log.position) + 0.1 * (log.reference_velocity - log.true_velocity)
    np.testing.assert_allclose(log.input, u, rtol=1e-12, atol=1e-12)


def test_noise_statistics():
    s = Sensor(SensorConfig(noise_std=0.01, seed=3))
    y = np.array([s.measure(0.0) for _ in range(20000)])
    assert abs(y.mean()) < 3e-4 and y.std() == pytest.approx(0.01, rel=0.03)


def test_saturation_and_pd_forms():
    sat = PDController(PDConfig(kp=100.0, kd=0.0, saturation=2.0), 1e-3)
    assert sat.output(0.0, 0.0, 1.0, 0.0) == 2.0 and sat.output(0.0, 0.0, -1.0, 0.0) == -2.0
    no_ref_vel = PDController(PDConfig(kp=1.0, kd=0.5, reference_velocity=False), 1e-3)
    assert no_ref_vel.output(0.2, 0.4, 1.0, 3.0) == pytest.approx(0.8 - 0.2)
    diff = PDController(PDConfig(kp=1.0, kd=1.0, velocity_source="difference"), 0.1)
    diff.output(0.0, 99.0, 0.0, 0.0)
    assert diff.output(0.1, 99.0, 0.0, 0.0) == pytest.approx(-0.1 - 1.0)
    diff2 = PDController(PDConfig(kp=1.0, kd=1.0, velocity_source="difference2"), 0.1)
    for x in (0.0, 0.1):
        diff2.output(x, 0.0, 0.0, 0.0)
    assert diff2.output(0.2, 0.0, 0.0, 0.0) == pytest.approx(-0.2 - 1.0)


def test_diverging_loop_is_reported():
    cfg = config_from("servo-benchmark", controller={"kp": -0.0 + 1e4, "kd": 50.0}, simulation={"duration": 1.0})
    with pytest.raises(servoid.ConfigError, match="diverged"):
        servoid.simulate(cfg)
