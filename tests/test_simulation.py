import numpy as np
import pytest
import scipy.linalg
from conftest import config_from, example_raw
from naive import rk4_hold as naive_rk4

import servoid
from servoid.record import Log
from servoid.control import PDConfig, PDController
from servoid.models import Plant, rk4_hold
from servoid.models.kernels import acceleration, rk4_hold_from, rk4_hold_given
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


def test_rk4_variants_are_one_step_bit_for_bit(rng):
    """rk4_hold_from (first stage given) and rk4_hold_given (either) are rk4_hold's step to the last bit, for one
    substep and several; a given first stage that is not the model's is used (so the flag is honoured)."""
    plant = Plant(("a", "b", "c", "d"), ("-velocity", "input", "-sin(position)", "-velocity*abs(velocity)"))
    theta = np.array([0.35, 87.0, 13.2, 0.8])
    codes, params, work = plant.phi.codes, plant.phi.params, np.empty(4)
    for substeps in (1, 3):
        for _ in range(10):
            x, v, u = rng.normal(size=3)
            want = rk4_hold(theta, codes, params, x, v, u, 1e-3, substeps, work)
            np.testing.assert_allclose(want, naive_rk4(theta, codes, params, x, v, u, 1e-3, substeps), rtol=1e-13,
                                       atol=1e-15)
            a = acceleration(theta, codes, params, x, v, u, work)
            assert rk4_hold_from(theta, codes, params, x, v, a, u, 1e-3, substeps, work) == want
            assert rk4_hold_given(theta, codes, params, x, v, a, True, u, 1e-3, substeps, work) == want
            assert rk4_hold_given(theta, codes, params, x, v, a + 1.0, False, u, 1e-3, substeps, work) == want
            assert rk4_hold_given(theta, codes, params, x, v, a + 1.0, True, u, 1e-3, substeps, work) != want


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
    # to rounding: numpy's sin and the kernel's differ by an ulp (8.9e-16 near the zero crossings with numpy 1.24)
    np.testing.assert_allclose(log.reference, ref.value(log.t), rtol=1e-14, atol=4e-15)
    # the input is the PD law on the measured position and the true velocity (28)
    u = 1.0 * (log.reference - log.position) + 0.1 * (log.reference_velocity - log.true_velocity)
    np.testing.assert_allclose(log.input, u, rtol=1e-12, atol=1e-12)


def test_a_simulated_log_passes_the_checks_it_skips():
    """``Log.from_simulation`` (what ``simulate`` returns) skips the scans of a read log; its columns pass them
    (finite, one length, a uniform grid with the same sample time), are eight separate float arrays, and a
    column of another shape or a missing one is still refused.  A reference that is not finite is refused
    before the kernel runs (the kernel checks the plant's state only)."""
    cfg = config_from("servo-benchmark", simulation={"duration": 1.0}, sensor={"noise_std": 1e-3})
    log = servoid.simulate(cfg)
    assert Log(**log.columns).sample_time == log.sample_time
    for col in log.columns.values():
        assert col.flags.c_contiguous and col.dtype == np.float64 and col.base is None
    cols = dict(log.columns)
    with pytest.raises(servoid.LogError, match="column 'input' has shape"):
        Log.from_simulation(**{**cols, "input": cols["input"][:-1]})
    # (the reference velocity is optional in a Log, as a logger without the column has none: the input is not)
    with pytest.raises(TypeError, match="'input' is required"):
        Log.from_simulation(**{k: v for k, v in cols.items() if k != "input"})
    from servoid.control.reference import ConstantReference
    from servoid.simulation.closed_loop import simulate_closed_loop
    with pytest.raises(servoid.ConfigError, match="reference.offset or value.*must be finite"):
        simulate_closed_loop(cfg.plant, cfg.controller, ConstantReference(np.inf), cfg.sensor, cfg.simulation)


def test_a_parameter_change_continues_the_same_columns():
    """With ``change_time`` the kernel writes the two halves into the same eight columns: the first half is the
    unchanged run's, the loop continues from the state reached, and the acceleration jumps with the inertia."""
    base = config_from("servo-benchmark", simulation={"duration": 2.0})
    theta = np.array(base.plant.theta, dtype=float)
    after = theta / 2.0
    changed = config_from("servo-benchmark", simulation={"duration": 2.0, "change_time": 1.0,
                                                         "change_theta": after.tolist()})
    a, b = servoid.simulate(base), servoid.simulate(changed)
    k = int(round(1.0 / base.simulation.sample_time))
    for name in a.columns:
        np.testing.assert_array_equal(a.columns[name][:k], b.columns[name][:k])
    np.testing.assert_allclose(np.diff(b.t), base.simulation.sample_time, rtol=1e-9)
    assert b.true_acceleration[k] == pytest.approx(
        float(after @ base.plant.phi(b.true_position[k], b.true_velocity[k], b.input[k])), rel=1e-12)


@pytest.mark.parametrize("source", ["difference", "difference2"])
def test_a_change_to_the_same_parameters_leaves_a_differencing_drive_as_it_was(source):
    """The drive's controller knows nothing of a load change: its difference velocity runs on through
    ``change_time``.  A change to the parameters it had is then no change at all, to the rounding of the restarted
    time axis (the controller's memory was emptied there, its velocity read 0 for a sample or two and the command
    kicked by kd times the velocity: 0.3 on an input within +/-0.75)."""
    sections = {"controller": {"velocity_source": source}, "sensor": {"noise_std": 1e-4}}
    base = config_from("servo-benchmark", simulation={"duration": 1.0}, **sections)
    same = config_from("servo-benchmark", simulation={"duration": 1.0, "change_time": 0.5,
                                                      "change_theta": list(base.plant.theta)}, **sections)
    a, b = servoid.simulate(base), servoid.simulate(same)
    for name in ("position", "input", "true_position", "true_velocity"):
        np.testing.assert_allclose(b.columns[name], a.columns[name], rtol=0, atol=1e-9, err_msg=name)


def test_a_change_within_the_first_sample_is_refused():
    with pytest.raises(servoid.ConfigError, match="change_time.*at least one sample time"):
        config_from("servo-benchmark", simulation={"duration": 2.0, "change_time": 1e-4,
                                                   "change_theta": [0.4, 80.0, 13.0, 0.6]})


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


@pytest.mark.parametrize("change", [{"controller": {"kp": 2000.0, "saturation": 1e9}},
                                    {"simulation": {"sample_time": 0.5, "duration": 200.0}}])
def test_a_loop_that_stays_finite_but_loses_the_reference_is_refused(change):
    """A sampled-unstable loop that the saturation holds finite, and a limit cycle at a coarse sample time: the
    kernel sees finite numbers; simulate refuses both, naming the controller and the fix."""
    base = {"controller": {"saturation": 2.0}}
    for k, v in change.items():
        base.setdefault(k, {}).update(v)
    cfg = config_from("servo-benchmark", **base)
    with pytest.raises(servoid.ConfigError, match=r"controller.*does not follow the reference.*smaller sample time"):
        servoid.simulate(cfg)


def test_a_short_run_that_diverges_is_refused():
    """A user's axis sampled at 1 s (its loop's bandwidth 30 rad/s), 16 samples: the position reached 4e27 and
    ``simulate`` wrote it, the last tenth of the run being one sample, whose deviation is 0; the sweep's fused
    trials judged it the same way."""
    from servoid.simulation.kernels import lost_track_of, track_error, track_tail

    cfg = config_from("servo-benchmark", simulation={"sample_time": 1.0, "duration": 15.0})
    with pytest.raises(servoid.ConfigError, match=r"does not follow the reference .*over the run's last 10 samples"):
        servoid.simulate(cfg)
    n = 16
    x = (-60.0) ** np.arange(n)                    # a sampled loop that diverges, still finite
    acc = np.zeros(6)
    for k in range(n):
        track_error(acc, k, track_tail(n), x[k], 0.5)
    assert lost_track_of(acc, n, 0.0)
    acc = np.zeros(6)
    for k in range(n):                             # a loop that tracks, judged on the same samples
        track_error(acc, k, track_tail(n), 0.5 + 1e-3 * (-1.0) ** k, 0.5 + 0.1 * k)
    assert not lost_track_of(acc, n, 0.0)


def test_a_loop_that_tracks_from_far_away_is_not_refused():
    """A large initial error that the loop removes, and a badly damped loop, are not a lost reference."""
    from servoid.simulation.closed_loop import LOST_TRACK_RATIO, lost_track

    cfg = config_from("servo-benchmark", plant={"initial_state": [3.0, 0.0]}, controller={"kd": 0.002},
                      simulation={"duration": 5.0})
    log = servoid.simulate(cfg)
    assert lost_track(log.t, log.true_position, log.reference, 3.0) is None
    # the rule itself: an oscillation about the reference of a given size against its scale ptp(r), a steady offset
    # of any size not counted
    tt = np.linspace(0.0, 20.0, 2001)
    r = 0.5 * np.sin(tt)
    for size, lost in ((0.8 * LOST_TRACK_RATIO, False), (1.2 * LOST_TRACK_RATIO, True)):
        x = r + size * np.sqrt(2.0) * np.sin(3.0 * tt) + 100.0    # the error's deviation: size * ptp(r) = size
        assert (lost_track(tt, x, r, 0.0) is not None) == lost


def test_a_stable_loop_with_a_steady_error_is_not_refused():
    """Gravity sags a PD loop at a constant reference by c / (b kp), far beyond ten steps of a fine encoder: a loop
    that tracks (a review found it refused with an rms rule)."""
    from conftest import example_raw
    from servoid.io.config import parse_config

    raw = example_raw("servo-benchmark")
    raw["reference"] = {"kind": "constant", "value": 0.0}
    raw["sensor"] = {"encoder_ppr": 100000}
    raw["simulation"]["duration"] = 3.0
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    from servoid.simulation.closed_loop import LOST_TRACK_RATIO

    sag = abs(float(np.mean(log.true_position[-100:])))
    # beyond what the rms rule refused: twice ten sensor steps, the scale of a constant reference started on it
    assert sag > 2 * LOST_TRACK_RATIO * 10 * cfg.sensor.step


def test_replays_take_their_substeps_from_the_model_within_the_configured_ceiling(monkeypatch):
    """:func:`replay_substeps`: the fewest RK4 substeps with each substep within 0.1 / lambda, never more than
    ``[simulation] substeps``; a smooth model replays on one substep as on the configured four, to a hundredth of a
    quantum."""
    from conftest import example_raw

    from servoid.io.config import parse_config
    from servoid.models import stiffness
    from servoid.simulation import twins

    cfg = config_from("servo-benchmark", simulation={"duration": 4.0, "substeps": 4})
    log = servoid.simulate(cfg)
    theta = np.array(cfg.plant.theta)
    assert cfg.simulation.substeps == 4 and twins.replay_substeps(log, cfg, theta) == 1
    fewer = twins.model_trajectory(log, cfg, theta)
    with monkeypatch.context() as m:
        m.setattr(twins, "replay_substeps", lambda log, config, theta: config.simulation.substeps)
        configured = twins.model_trajectory(log, cfg, theta)
    assert 0 < np.max(np.abs(configured[0] - fewer[0])) < 1e-2 * cfg.sensor.step

    # smoothed Coulomb friction fc tanh(100 v): lambda = d + 100 fc = 200.8 1/s, 0.2 per 1 ms sample -> 3 substeps
    cfg = config_from("mass-spring-coulomb", simulation={"duration": 4.0, "substeps": 4})
    log = servoid.simulate(cfg)
    theta = np.array(cfg.plant.theta)
    lam = theta[0] + 100.0 * theta[2]
    assert stiffness.fastest_rate(cfg.plant.phi, theta, log.position, np.gradient(log.position, 1e-3)) == \
        pytest.approx(lam, rel=1e-6)
    assert twins.replay_substeps(log, cfg, theta) == int(np.ceil(lam * 1e-3 / stiffness.RK4_STEP)) == 3

    # a discontinuous friction keeps the ceiling, whatever it is
    raw = example_raw("mass-spring-coulomb")
    raw["plant"]["regressor"][2] = "-sign(velocity)"
    raw["simulation"]["duration"] = 2.0
    for ceiling in (4, 1):
        raw["simulation"]["substeps"] = ceiling
        cfg = parse_config(raw)
        assert twins.replay_substeps(servoid.simulate(cfg), cfg, np.array(cfg.plant.theta)) == ceiling


def test_a_record_takes_its_substeps_from_the_model_unless_configured():
    """:func:`plant_substeps`: where ``[simulation] substeps`` is not set, a record's simulation takes the fewest RK4
    substeps with each within 0.1 / lambda at the true parameters (and a change's), at most 4; a term of unbounded
    slope keeps 4; a configured count is kept.  The servo benchmark's record on its one substep is the
    four-substep record to 1e-8 of a quantum (1.5e-9 measured), every count the same."""
    from conftest import example_raw

    from servoid.io.config import parse_config
    from servoid.models import stiffness
    from servoid.simulation.closed_loop import DEFAULT_SUBSTEPS, plant_substeps

    cfg = config_from("servo-benchmark", simulation={"duration": 4.0})
    four = config_from("servo-benchmark", simulation={"duration": 4.0, "substeps": 4})
    assert cfg.simulation.substeps is None and plant_substeps(cfg.plant, cfg.simulation) == 1
    assert plant_substeps(four.plant, four.simulation) == 4
    one, ref = servoid.simulate(cfg), servoid.simulate(four)
    assert np.array_equal(one.position, ref.position)
    assert 0 < np.max(np.abs(one.true_position - ref.true_position)) < 1e-8 * cfg.sensor.step

    # mass-spring-coulomb: lambda = d + 100 fc = 200.8 1/s -> 3; a change to a tenfold friction -> the ceiling
    raw = example_raw("mass-spring-coulomb")
    msc = parse_config(raw)
    theta = np.array(msc.plant.theta)
    assert plant_substeps(msc.plant, msc.simulation) == int(np.ceil((theta[0] + 100 * theta[2]) * 1e-3
                                                                     / stiffness.RK4_STEP)) == 3
    raw["simulation"].update(change_time=1.0, change_theta=[float(v) for v in theta * [1, 1, 10, 1]])
    assert plant_substeps(msc.plant, parse_config(raw).simulation) == DEFAULT_SUBSTEPS
    # a discontinuous friction keeps 4
    raw = example_raw("mass-spring-coulomb")
    raw["plant"]["regressor"][2] = "-sign(velocity)"
    cfg = parse_config(raw)
    assert plant_substeps(cfg.plant, cfg.simulation) == DEFAULT_SUBSTEPS


def test_the_rate_bound_from_the_terms_slopes():
    """:func:`rate_bound`: the sum of |theta_i| times each term's steepest slope, per signal; unbounded for sign()
    and powers, which keep the ceiling; and never below the rate over a record's range."""
    from servoid.models import Regressor, stiffness

    reg = Regressor.parse(["-velocity", "-tanh(100*velocity)", "-2*sin(3*position)", "input", "1"])
    theta = np.array([0.8, 2.0, 5.0, 10.0, 0.3])
    assert [stiffness.term_slope(t) for t in reg.terms] == [1.0, 100.0, 6.0, 1.0, 0.0]   # input: held over a sample
    assert stiffness.rate_bound(reg, theta) == pytest.approx(max(0.8 + 200.0, np.sqrt(30.0)))
    x = np.linspace(-2.0, 2.0, 500)
    assert stiffness.fastest_rate(reg, theta, x, x) <= stiffness.rate_bound(reg, theta) * (1 + 1e-9)
    assert stiffness.substeps_for(stiffness.rate_bound(reg, theta), 1e-3, 4) == 3
    assert stiffness.substeps_for(stiffness.rate_bound(reg, theta), 1e-3, 2) == 2
    for unbounded in (["-sign(velocity)"], ["-position^3"], ["-velocity^2"]):
        assert stiffness.rate_bound(Regressor.parse(unbounded), [1.0]) == np.inf
        assert stiffness.substeps_for(np.inf, 1e-3, 4) == 4
    assert stiffness.rate_bound(reg, [np.nan] * 5) == np.inf


def test_an_estimation_system_takes_its_substeps_from_theta0():
    """The proposed family's default RK4 substeps: the rate bound at twice |theta0| (``estimation_substeps``);
    an explicit value is kept, a term with an unbounded slope keeps 4, and a run with the derived count differs
    from one with 4 by far less than the estimates' own error."""
    from servoid.assembly import method_gains

    bench = config_from("servo-benchmark", simulation={"duration": 3.0}, identifier={"uncertainty": "none"})
    spring = config_from("mass-spring-coulomb", simulation={"duration": 5.0})
    duffing = config_from("duffing")
    for m in ("proposed", "proposed-corrected", "rmc", "matched", "proposed-filtered"):
        assert method_gains(bench, m, 1e-3).substeps == 1
        # 2 theta0 = the truth: lambda = d + 100 fc = 200.8 1/s, 0.2 per sample
        assert method_gains(spring, m, 1e-3).substeps == 3
        assert method_gains(spring, m, 1e-4).substeps == 1
        assert method_gains(duffing, m, 1e-3).substeps == 4            # -position^3
    assert method_gains(config_from("servo-benchmark", **{"identifier.proposed": {"substeps": 2}}), "proposed",
                        1e-3).substeps == 2
    log = servoid.simulate(bench)
    four = config_from("servo-benchmark", simulation={"duration": 3.0}, identifier={"uncertainty": "none"},
                       **{"identifier.proposed": {"substeps": 4}})
    a = servoid.identify(log, bench, "proposed").theta
    b = servoid.identify(log, four, "proposed").theta
    truth = np.array(bench.plant.theta)
    assert not np.array_equal(a, b)
    assert np.max(np.abs(a - b) / truth) < 1e-3 * max(np.max(np.abs(b - truth) / truth), 1e-6)


@pytest.mark.parametrize("quantizer, phase", [("floor", 0.0), ("round", 0.3), ("floor", -0.2)])
def test_a_truncating_or_offset_grid_is_simulated_as_configured(quantizer, phase):
    """``[sensor] quantizer`` and ``phase``: readings ``s floor((x - p) / s) + p`` or ``s rint((x - p) / s) + p``, in
    the kernel and in :class:`Sensor` alike; the PD law acts on them."""
    cfg = config_from("servo-benchmark", simulation={"duration": 1.0}, sensor={"encoder_ppr": 2000, "quantizer": quantizer,
                                                                              "phase": phase * 2 * np.pi / 2000})
    s, p = cfg.sensor.step, cfg.sensor.phase
    log = servoid.simulate(cfg)
    z = (log.true_position - p) / s
    expected = s * (np.floor(z) if quantizer == "floor" else np.rint(z)) + p
    np.testing.assert_allclose(log.position, expected, rtol=0, atol=1e-12)
    one = Sensor(cfg.sensor)
    np.testing.assert_allclose([one.measure(x) for x in log.true_position[:200]], expected[:200], rtol=0, atol=1e-12)
    u = 1.0 * (log.reference - log.position) + 0.1 * (log.reference_velocity - log.true_velocity)
    np.testing.assert_allclose(log.input, u, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("phase", [0.0, 0.1])
@pytest.mark.parametrize("counts", [1, 2, 3, 7])
def test_a_truncating_counter_reads_a_position_on_a_count_as_that_count(counts, phase):
    """``quantizer = "floor"`` reads ``s floor((x - p) / s) + p``: a plant at rest on a count reads that count.  It was
    ``rint`` of half a count less, which at a tie rounds to the even count: a plant started on an odd count read one
    count below (0 for a start at 0.25 on a 0.25 grid), and its PD law pushed it off the set point."""
    s = 0.25
    x0 = counts * s + phase * s
    raw = example_raw("servo-benchmark")
    raw["plant"]["initial_state"] = [x0, 0.0]
    raw.update(reference={"kind": "constant", "value": x0}, simulation={"duration": 0.01},
               sensor={"resolution": s, "quantizer": "floor", "phase": phase * s})
    cfg = servoid.load_config(raw)
    log = servoid.simulate(cfg)
    assert log.true_position[0] == x0 and log.position[0] == pytest.approx(x0, abs=1e-12)
    assert Sensor(cfg.sensor).measure(x0) == pytest.approx(x0, abs=1e-12)
    # the set point read exactly: no command at the first sample (but the plant's own load, gravity, moves it on)
    assert log.input[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("key, value, match", [("quantizer", "truncate", "sensor.quantizer = 'truncate'"),
                                               ("phase", float("nan"), "sensor.phase = nan"),
                                               ("phase", True, "sensor.phase = true")])
def test_bad_quantizer_or_phase_names_the_field(key, value, match):
    with pytest.raises(servoid.ConfigError, match=match):
        SensorConfig(encoder_ppr=1000, **{key: value})


def test_a_replay_reads_the_recorded_reference_at_an_epoch_clocks_rounded_stamps():
    """A log stamped in epoch milliseconds (1.735e12 ms, read as 1.735e9 s: float64 rounds each stamp to 2.4e-7 s)
    is replayed by the twins and the model's loop at ``t0 + k h``, not at its stamps; interpolating the reference
    there gave a reference the record never had, and a stage's twins' std grew 1.7-2.3 times (a review).  At its
    own samples a recorded reference is its recorded values, so the epoch clock changes nothing."""
    from servoid.control.reference import SampledReference

    t = (1735000000000 + np.arange(200)) * 1e-3
    r = np.sin(np.arange(200) * 0.05)
    ref = SampledReference(t, r, 2.0 * r)
    grid = t[0] + np.arange(200) * 1e-3
    assert not np.array_equal(grid, t)
    assert np.array_equal(ref.value(grid), r) and np.array_equal(ref.velocity(grid), 2.0 * r)
    # between the samples it still interpolates
    assert ref.value(t[:2].mean()) == pytest.approx(r[:2].mean(), rel=1e-3)

    cfg = config_from("servo-benchmark", simulation={"duration": 4.0})
    log = servoid.simulate(cfg)
    epoch = Log(t=(1735000000000 + np.arange(len(log))) * 1e-3, position=log.position, reference=log.reference,
                reference_velocity=log.reference_velocity, input=log.input)
    a, b = servoid.identify(log, cfg, "proposed"), servoid.identify(epoch, cfg, "proposed")
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_allclose(b.std, a.std, rtol=1e-6)


def test_a_simulation_too_large_for_the_memory_is_refused_before_allocating():
    # duration = 1e9 s at 1 kHz ended in numpy's MemoryError traceback ("Unable to allocate 7.28 TiB")
    from servoid.simulation import closed_loop

    if closed_loop.machine_memory() is None:
        pytest.skip("the system does not report its memory")
    cfg = config_from("servo-benchmark", simulation={"duration": 1e9})
    with pytest.raises(servoid.ConfigError, match=r"simulation\.duration = 1000000000\.0: 1000000000001 samples at "
                                                  r"sample_time = 0\.001 s need about .* GiB for the simulated log, "
                                                  r"more than this machine's"):
        servoid.simulate(cfg)


def test_a_loop_near_the_float_limit_is_judged_without_a_numpy_warning():
    # sensor noise_std = 1e300: "RuntimeWarning: overflow encountered in square" was printed above the error
    import warnings

    from servoid.simulation.closed_loop import lost_track

    t = np.arange(200) * 1e-3
    x = np.where(np.arange(200) % 2, 1e300, -1e300)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "varies by inf" in lost_track(t, x, np.zeros(200), 0.0, 0.001)


def test_an_absurd_sample_count_is_written_as_a_number_one_can_read():
    from servoid.simulation import closed_loop

    if closed_loop.machine_memory() is None:
        pytest.skip("the system does not report its memory")
    # sample_time = 1e-300: the refusal printed the count's 302 digits
    cfg = config_from("servo-benchmark", simulation={"duration": 15.0, "sample_time": 1e-300})
    with pytest.raises(servoid.ConfigError, match=r"duration = 15\.0: 1\.5e\+301 samples at sample_time = 1e-300 s"):
        servoid.simulate(cfg)


def test_a_loop_that_diverges_at_its_first_sample_names_the_input():
    # kp = 1e308 on a user's axis: "the closed loop diverged at t = 0 s (position 0)" gave no cause; the input there
    # was inf (here, at the servo's first step, 5.2e+305)
    cfg = config_from("servo-benchmark", controller={"kp": 1e308}, simulation={"duration": 0.1})
    with pytest.raises(servoid.ConfigError, match=r"kp = 1e\+308.*diverged at t = 0\.001 s \(position 2\.287e-05, "
                                                  r"input 5\.2e\+305\)"):
        servoid.simulate(cfg)


@pytest.mark.parametrize("duration, sample_time, samples", [(5.0, 0.003, 1667), (1.9, 0.4, 5), (1.0007, 0.001, 1001),
                                                            (20.0, 0.001, 20001), (23.457, 0.001, 23458)])
def test_the_run_ends_at_its_duration_or_the_last_sample_before_it(duration, sample_time, samples):
    """A duration that is not a whole number of sample times was rounded to the nearest sample, and the run went on
    past it (5.001 s of a 5 s run at 3 ms; a reference table ending at the duration was then held at its end value)."""
    cfg = config_from("servo-benchmark", simulation={"duration": duration, "sample_time": sample_time})
    log = servoid.simulate(cfg)
    assert len(log) == cfg.simulation.samples == samples
    assert duration - sample_time < log.t[-1] <= duration * (1 + 1e-12)


@pytest.mark.parametrize("change_time, sample", [(0.5004, 501), (0.5006, 501), (0.5, 500)])
def test_a_change_between_samples_runs_from_the_first_sample_after_it(change_time, sample):
    """The changed plant runs from the first sample at or after ``change_time``, the first whose truth
    (``Config.truth_at``) is ``change_theta``: the nearest sample was taken, and a change at 0.5004 s ran from
    0.500 s, one sample before the record's truth changed."""
    after = [0.4, 80.0, 13.0, 0.6]
    cfg = config_from("servo-benchmark", simulation={"duration": 1.0, "change_time": change_time,
                                                     "change_theta": after})
    assert cfg.simulation.change_sample == sample
    log = servoid.simulate(cfg)
    phi = [cfg.plant.phi(log.true_position[k], log.true_velocity[k], log.input[k]) for k in (sample - 1, sample)]
    # the acceleration of each sample is its truth's
    for k, p in zip((sample - 1, sample), phi):
        truth = np.array(cfg.truth_at(log.t[k]))
        assert log.true_acceleration[k] == pytest.approx(float(truth @ p), rel=1e-12)
    assert cfg.truth_at(log.t[sample - 1]) == tuple(cfg.plant.theta) and cfg.truth_at(log.t[sample]) == tuple(after)


def test_a_change_after_the_last_sample_is_refused():
    # 1 s at 0.3 s has samples up to 0.9 s: a change at 0.95 s would never run
    with pytest.raises(servoid.ConfigError, match=r"simulation\.change_time = 0\.95: is after the run's last sample "
                                                  r"\(t = 0\.9 s"):
        config_from("servo-benchmark", simulation={"duration": 1.0, "sample_time": 0.3, "change_time": 0.95,
                                                   "change_theta": [0.4, 80.0, 13.0, 0.6]})
