"""Tests of the model-corrected instrumental-variable batch LS (``[identifier.batch-ls] derivatives = "corrected"``).

(a) the fixed point is exact: on a noise-free record, from estimates 50 % off, the iteration returns the true
    parameters, friction included, where the plain low-pass batch LS is biased;
(b) on a quantized record it beats the plain batch LS by an order of magnitude, and its interval covers;
(c) the covariance is symmetric positive definite; the iteration stops once the estimate stops moving;
(d) a start whose loop diverges raises, names the start; the pipeline falls back to theta0, then to the plain
    batch LS, with a warning; bad settings name the field;
(e) the friction terms' own velocity: with its cut-off equal to the operator's it is the corrected velocity
    (bit-identical to leaving it out); on sharp friction with a coarse encoder the default (half the loop's
    bandwidth) beats it, and the fixed point stays exact on a noise-free record.
"""

from __future__ import annotations

import math
import dataclasses

import numpy as np
import pytest

import servoid
from servoid.errors import ConfigError, ServoidError
from servoid.estimators.batch import BatchLSConfig, batch_least_squares
from servoid.estimators.instrumental import (AVERAGED_ITERATES, derivative_operator, model_corrected_iv,
                                             refine_through_sensor)
from servoid.identification import SECOND_PASS_SETTLE, identify
from servoid.io.config import parse_config
from servoid.simulation.twins import model_trajectory

from conftest import JIT_DISABLED, config_from, slow_without_jit

DURATION = 4.0 if JIT_DISABLED else 8.0


def _coulomb_raw(duration: float, ppr: int = 0) -> dict:
    """A joint with viscous and sharp Coulomb friction and an offset, under PD (a zoo-like plant)."""
    theta = [0.8, 2.0, 0.6, 60.0]
    return {
        "plant": {"parameters": ["a", "fc", "beta", "b"], "regressor": ["-velocity", "-tanh(100*velocity)", "1", "input"],
                  "theta": theta},
        "controller": {"kp": 2.0, "kd": 0.2, "reference_velocity": True},
        "reference": {"kind": "sines", "amplitudes": [0.6, 0.4], "frequencies": [1.1, 2.9]},
        "sensor": {"encoder_ppr": ppr} if ppr else {},
        "simulation": {"duration": duration, "sample_time": 0.001},
        "identifier": {"theta0": [v * f for v, f in zip(theta, (1.5, 0.6, 1.4, 0.5))], "uncertainty": "sandwich"},
    }


def _worst(theta, truth) -> float:
    return float(np.max(np.abs(100.0 * (np.asarray(theta) - truth) / np.abs(truth))))


def test_the_fixed_point_is_exact_on_a_noise_free_record_with_sharp_friction():
    cfg = parse_config(_coulomb_raw(DURATION))
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    h = log.sample_time
    traj = lambda th: model_trajectory(log, cfg, th)  # noqa: E731
    res, info = model_corrected_iv(log.position, log.input, h, cfg.plant.phi, traj, cfg.theta0(), cutoff_hz=2.0,
                                   iterations=12, skip=500, rtol=1e-7)
    worst = _worst(res.theta, truth)
    assert worst < 1e-4
    assert info.converged and info.iterations < 12
    # the plain low-pass batch LS on the same noise-free record is biased by the filter at the friction jumps
    plain = batch_least_squares(log.position, log.input, h, cfg.plant.phi, lowpass_hz=30.0, decimate=10,
                                skip_start=50, skip_end=50)
    assert _worst(plain.theta, truth) > 0.3 and _worst(plain.theta, truth) > 1000 * worst


def test_derivative_operator_without_filter_is_the_nested_central_difference_exact_on_quadratics():
    t = np.arange(200) * 0.01
    x = 3.0 - 2.0 * t + 0.7 * t ** 2
    x0, v, a = derivative_operator(x, 0.01, None)
    assert np.array_equal(x0, x)
    assert np.allclose(v[2:-2], -2.0 + 1.4 * t[2:-2], atol=1e-11)
    assert np.allclose(a[2:-2], 1.4, atol=1e-9)


def test_on_a_quantized_record_it_beats_the_plain_batch_ls_and_its_interval_covers():
    cfg = parse_config(_coulomb_raw(DURATION, ppr=4000))
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    plain_raw = _coulomb_raw(DURATION, ppr=4000)
    plain_raw["identifier"]["batch-ls"] = {"derivatives": "lowpass"}
    plain = identify(log, parse_config(plain_raw), "batch-ls")
    res = identify(log, cfg, "batch-ls")
    assert _worst(res.theta, truth) < 0.1 * _worst(plain.theta, truth)
    assert _worst(res.theta, truth) < 1.0
    assert np.all(np.abs(res.theta - truth) <= 1.96 * res.std)
    note = res.settings["corrected"]
    assert note["start"] == "the plain batch LS" and 1 <= note["iterations"] <= 6
    assert note["cutoff_hz"] == pytest.approx(3.0 * np.sqrt(30.0 * 2.0) / (2 * np.pi))


def test_covariance_is_symmetric_positive_definite_and_the_iteration_stops_when_settled():
    cfg = parse_config(_coulomb_raw(DURATION, ppr=2000))
    log = servoid.simulate(cfg)
    traj = lambda th: model_trajectory(log, cfg, th)  # noqa: E731
    res, info = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi, traj, cfg.plant.theta,
                                   cutoff_hz=3.0, iterations=20, skip=300, rtol=1e-6)
    c = np.asarray(res.covariance)
    assert np.array_equal(c, c.T)
    assert np.all(np.linalg.eigvalsh(c) > 0)
    assert info.converged and info.iterations < 20 and info.step_percent <= 1e-4


def test_a_diverging_start_raises_and_the_pipeline_falls_back():
    cfg = parse_config(_coulomb_raw(2.0, ppr=2000))
    log = servoid.simulate(cfg)
    bad = [0.8, 2.0, 0.6, -60.0]               # input gain of the wrong sign: the PD loop diverges
    assert model_trajectory(log, cfg, bad) is None
    traj = lambda th: model_trajectory(log, cfg, th)  # noqa: E731
    with pytest.raises(ServoidError, match=r"diverges with the starting estimate \[0.8, 2.0, 0.6, -60.0\]"):
        model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi, traj, bad, cutoff_hz=3.0)
    # theta0 with the wrong sign of b: the plain batch LS still gives a stabilising start
    raw = _coulomb_raw(2.0, ppr=2000)
    raw["identifier"]["theta0"] = bad
    res = identify(log, parse_config(raw), "batch-ls")
    assert res.settings["corrected"]["start"] == "the plain batch LS"
    # a plain batch LS that diverges too: theta0 is tried, and with both diverging the plain result stands, flagged
    log2 = dataclasses.replace(log, input=-log.input)   # the log's input sign flipped: every fit says b < 0
    res2 = identify(log2, parse_config(raw), "batch-ls")
    assert res2.settings["corrected"].get("fallback") == "lowpass"
    assert any("model-corrected batch LS could not run" in w for w in res2.warnings), res2.warnings


def test_a_start_whose_first_solve_diverges_is_not_reported_as_the_estimate():
    """theta0 stabilises the model's loop but its first solve does not (the log's input negated): the iteration
    never leaves theta0, which used to be reported as the estimate with a finite std (review C, defect 5)."""
    cfg = parse_config(_coulomb_raw(2.0, ppr=2000))
    log = servoid.simulate(cfg)
    log2 = dataclasses.replace(log, input=-log.input)
    res = identify(log2, cfg, "batch-ls")
    assert not np.allclose(res.theta, cfg.theta0()), res.theta
    h = log2.sample_time
    plain = batch_least_squares(log2.position, log2.input, h, cfg.plant.phi,
                                **servoid.identification.method_gains(cfg, "batch-ls", h).kwargs())
    np.testing.assert_array_equal(res.theta, plain.theta)       # the plain batch LS stands in, and says so
    assert res.settings["corrected"].get("fallback") == "lowpass"
    assert any("model-corrected batch LS could not run" in w and "never left its start" in w
               for w in res.warnings), res.warnings


def test_a_one_sample_actuation_delay_is_detected_and_input_delay_corrects_it():
    """The plant receives each logged command one sample later (review C, defect 6): the batch LS's input-delay
    check names [log] input_delay = 1; with the input read one sample later there is no warning, and the estimates
    are back."""
    from servoid.record import delayed

    cfg = parse_config(_coulomb_raw(DURATION))
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    logged = dataclasses.replace(log, input=delayed(log.input, -1))     # the command, one sample ahead of the plant
    res = identify(logged, cfg, "batch-ls")
    check = res.settings["corrected"]["input_delay"]
    assert check["best"] == 1 and check["configured"] == 0, check
    assert any("set [log] input_delay = 1" in w for w in res.warnings), res.warnings
    read = dataclasses.replace(logged, input=delayed(logged.input, 1), input_delay=1)   # what [log] input_delay reads
    fixed = identify(read, cfg, "batch-ls")
    assert fixed.settings["corrected"]["input_delay"]["best"] == 1
    assert not any("input_delay" in w for w in fixed.warnings), fixed.warnings
    assert _worst(fixed.theta, truth) < 0.5 * _worst(res.theta, truth), (fixed.theta, res.theta)
    # the record as the plant got it: no warning
    assert not any("input_delay" in w for w in identify(log, cfg, "batch-ls").warnings)


def test_weak_evidence_of_a_delay_is_named_with_what_it_moves_and_a_regression_that_fits_nothing_names_none(monkeypatch):
    """The input-delay check's two other branches, on the delayed record above with the thresholds moved: evidence
    below INPUT_DELAY_Z (a review's 1 kHz pendulum: 3.4 standard errors, estimates 3-14 std off, no warning) names
    the delay as possible with the parameters it moves beyond their std; a best delay that still leaves more than
    INPUT_DELAY_FIT_PERCENT of the acceleration names none (a review's 4-count motion: 1440-8820 % at every delay)."""
    import servoid.identification as ident
    from servoid.record import delayed

    cfg = parse_config(_coulomb_raw(DURATION))
    log = servoid.simulate(cfg)
    logged = dataclasses.replace(log, input=delayed(log.input, -1))
    monkeypatch.setattr(ident, "INPUT_DELAY_Z", math.inf)
    monkeypatch.setattr(ident, "INPUT_DELAY_RATIO", math.inf)
    monkeypatch.setattr(ident, "INPUT_DELAY_WEAK_Z", 0.0)
    servoid.assessment.clear_memo()
    res = identify(logged, cfg, "batch-ls")
    check = res.settings["corrected"]["input_delay"]
    assert check["best"] == 1 and set(check["moved"]) == set(cfg.plant.parameters), check
    moved = [n for n, m in check["moved"].items() if abs(m["std"]) > ident.INPUT_DELAY_MOVES]
    assert moved, check
    text = next(w for w in res.warnings if "may reach the plant 1 sample(s) later" in w)
    assert all(f"{n} moves by" in text for n in moved) and "set [log] input_delay = 1" in text, text
    # the record as the plant got it fits best undelayed: nothing to name
    assert not any("input_delay" in w for w in identify(log, cfg, "batch-ls").warnings)
    # the same delayed record, with a fit limit it cannot meet: no delay is named, and the note says why
    monkeypatch.setattr(ident, "INPUT_DELAY_FIT_PERCENT", 1e-9)
    servoid.assessment.clear_memo()
    res = identify(logged, cfg, "batch-ls")
    check = res.settings["corrected"]["input_delay"]
    assert "fits no delay" in check["not_judged"] and "warning" not in check, check
    assert not any("input_delay" in w for w in res.warnings), res.warnings


def _joint_raw(duration: float) -> dict:
    """The review's robot joint (viscous and Coulomb friction, gravity with an offset angle, a 4096-count encoder, a
    PD drive on the encoder's difference with the reference velocity fed forward)."""
    return {
        "plant": {"parameters": ["a", "fc", "c1", "c2", "b"],
                  "regressor": ["-velocity", "-tanh(40*velocity)", "-sin(position)", "-cos(position)", "input"],
                  "theta": [0.8, 3.0, 11.0527, 4.6730, 30.0]},
        "controller": {"kp": 4.0, "kd": 0.4, "reference_velocity": True, "velocity_source": "difference"},
        "reference": {"kind": "sines", "amplitudes": [0.8, 0.5, 0.3], "frequencies": [1.1, 2.9, 5.3],
                      "offset": 0.3},
        "sensor": {"encoder_ppr": 4096},
        "simulation": {"duration": duration, "sample_time": 0.001},
        "identifier": {"theta0": [1.1, 2.2, 8.5, 6.2, 22.0], "uncertainty": "twins"},
    }


@slow_without_jit
def test_a_record_whose_second_pass_is_not_kept_is_compared_with_its_twins_first_pass(monkeypatch):
    """A correct model whose record's second pass (through the sensor) is not kept reports its first pass, whose
    residual holds the encoder's staircase: it was compared with the twins' second pass and raised 'the residual
    is 4.59 times what the identified model leaves on its simulated twins ... add the missing term' (review C,
    defect 3, a truncating counter's record: cov1.mat).  The record's pass is rejected here by hand."""
    import servoid.assessment
    import servoid.identification as pipeline

    real = pipeline.refine_through_sensor
    calls = []

    def record_rejected(*args, **kwargs):
        second, info, note = real(*args, **kwargs)
        calls.append(note)
        if len(calls) == 1:                     # the record's own pass; the twins' run as they do
            return None, None, {**note, "kept": False, "reason": "rejected by the test"}
        return second, info, note

    monkeypatch.setattr(pipeline, "refine_through_sensor", record_rejected)
    servoid.assessment.clear_memo()
    cfg = parse_config(_joint_raw(4.0 if JIT_DISABLED else 6.0))
    res = identify(servoid.simulate(cfg), cfg, "batch-ls")
    servoid.assessment.clear_memo()
    a = res.settings["assessment"]
    assert res.settings["corrected"]["through_sensor"]["kept"] is False
    assert not any("times what the identified model leaves" in w for w in res.warnings), res.warnings
    assert 0.5 < a["twin_residual_ratio"] < 2.0 and a["twin_residual_pass"] == "first", a
    # a correct model within the tolerance (6 s: 0.2-0.3 %; the pure-Python run's 4 s record: 0.50 %)
    assert _worst(res.theta, np.array(cfg.plant.theta)) < 1.0


@pytest.mark.parametrize("field, value, match", [
    ("cutoff_multiple", 0.0, "identifier.batch-ls.cutoff_multiple = 0.0"),
    ("cutoff_multiple", True, "identifier.batch-ls.cutoff_multiple = true"),
    ("iterations", 0, "identifier.batch-ls.iterations = 0"),
    ("friction_multiple", -0.5, "identifier.batch-ls.friction_multiple = -0.5"),
    ("friction_multiple", float("nan"), "identifier.batch-ls.friction_multiple = nan"),
    ("derivatives", "spline", "identifier.batch-ls.derivatives = 'spline'"),
    ("quantum", -1e-3, "identifier.batch-ls.quantum = -0.001"),
    ("quantum", float("inf"), "identifier.batch-ls.quantum = inf"),
    ("input", "filtered", "identifier.batch-ls.input = 'filtered'"),
])
def test_bad_settings_name_the_field(field, value, match):
    with pytest.raises(ConfigError, match=match.replace(".", r"\.").replace("(", r"\(")):
        BatchLSConfig(**{field: value})


def test_the_literal_paper_setup_keeps_the_papers_low_pass_batch_ls():
    cfg = config_from("paper-section6")
    assert cfg.identifier.gains["batch-ls"]["derivatives"] == "lowpass"
    assert BatchLSConfig().derivatives == "corrected"


def test_friction_velocity_at_the_operators_cutoff_is_the_corrected_velocity():
    cfg = parse_config(_coulomb_raw(2.0, ppr=2000))
    log = servoid.simulate(cfg)
    traj = lambda th: model_trajectory(log, cfg, th)  # noqa: E731
    args = (log.position, log.input, log.sample_time, cfg.plant.phi, traj, cfg.theta0())
    same, info = model_corrected_iv(*args, cutoff_hz=3.0, friction_cutoff_hz=3.0, iterations=3, skip=300)
    plain, _ = model_corrected_iv(*args, cutoff_hz=3.0, iterations=3, skip=300)
    assert np.array_equal(np.asarray(same.theta), np.asarray(plain.theta)) and info.friction_cutoff_hz is None
    own, info = model_corrected_iv(*args, cutoff_hz=3.0, friction_cutoff_hz=0.5, iterations=3, skip=300)
    assert info.friction_cutoff_hz == 0.5 and not np.array_equal(np.asarray(own.theta), np.asarray(plain.theta))


@pytest.mark.parametrize("friction_cutoff_hz", [0.0, 0.6])
def test_friction_velocity_keeps_the_fixed_point_exact(friction_cutoff_hz):
    cfg = parse_config(_coulomb_raw(DURATION))
    log = servoid.simulate(cfg)
    traj = lambda th: model_trajectory(log, cfg, th)  # noqa: E731
    res, info = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi, traj, cfg.theta0(),
                                   cutoff_hz=2.0, friction_cutoff_hz=friction_cutoff_hz, iterations=20, skip=500,
                                   rtol=1e-7)
    # exact to 1e-6 relative; with the slow correction the last steps shrink more slowly (no rtol convergence asked)
    assert _worst(res.theta, np.array(cfg.plant.theta)) < 1e-4 and info.step_percent < 1e-3


def test_on_sharp_friction_with_a_coarse_encoder_the_friction_velocity_removes_the_bias():
    raw = _coulomb_raw(DURATION, ppr=500)
    raw["identifier"]["batch-ls"] = {"quantum": 0.0}                # the first pass only (the loop through the sensor
    cfg = parse_config(raw)                                         # is tested below)
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    res = identify(log, cfg, "batch-ls")
    raw["identifier"]["batch-ls"] = {"friction_multiple": 3.0,      # = cutoff_multiple: the corrected velocity
                                     "quantum": 0.0}
    old = identify(log, parse_config(raw), "batch-ls")
    assert res.settings["corrected"]["friction_cutoff_hz"] == pytest.approx(0.5 * np.sqrt(60.0) / (2 * np.pi))
    assert old.settings["corrected"]["friction_cutoff_hz"] is None
    assert _worst(res.theta, truth) < 0.5 * _worst(old.theta, truth), (res.theta, old.theta)


@pytest.mark.parametrize("ppr", [500, 2000])
def test_the_model_loop_through_the_sensor_is_exact_on_a_quantized_record(ppr):
    """No added noise: the model with the true parameters, its loop closed through the same quantizer, replays the
    record to the last bit, so the second pass's fixed point is exact where the first pass keeps a bias."""
    cfg = parse_config(_coulomb_raw(DURATION, ppr=ppr))
    assert cfg.sensor.noise_std == 0 and cfg.sensor.step > 0
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    m = model_trajectory(log, cfg, truth, quantum=cfg.sensor.step)
    assert len(m) == 5 and np.array_equal(m[4], log.position)
    measured = lambda th: model_trajectory(log, cfg, th, quantum=cfg.sensor.step)  # noqa: E731
    exact, _ = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi, measured, truth,
                                  cutoff_hz=2.0, friction_cutoff_hz=0.6, iterations=3, skip=500)
    assert _worst(exact.theta, truth) < 1e-6           # percent
    first, _ = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi,
                                  lambda th: model_trajectory(log, cfg, th), truth, cutoff_hz=2.0,
                                  friction_cutoff_hz=0.6, iterations=3, skip=500)
    assert _worst(first.theta, truth) > 1e-3
    # the pipeline: the second pass is kept and lands closer than the first pass alone
    res = identify(log, cfg, "batch-ls")
    raw = _coulomb_raw(DURATION, ppr=ppr)
    raw["identifier"]["batch-ls"] = {"quantum": 0.0}
    one = identify(log, parse_config(raw), "batch-ls")
    note = res.settings["corrected"]["through_sensor"]
    assert res.settings["gains"]["quantum"] == cfg.sensor.step and note["kept"] is True, note
    assert one.settings["corrected"]["through_sensor"] is None
    assert _worst(res.theta, truth) < 0.5 * _worst(one.theta, truth), (res.theta, one.theta)


def test_no_iterations_evaluates_the_regression_at_the_start_without_a_solve():
    """``iterations = 0`` (how the averaged iterates' mean is reported): the start comes back, with the residual and
    covariance of the regression there; one iteration from the same start moves."""
    cfg = parse_config(_coulomb_raw(2.0, ppr=2000))
    log = servoid.simulate(cfg)
    traj = lambda th: model_trajectory(log, cfg, th)  # noqa: E731
    start = np.array(cfg.plant.theta) * 1.01
    at, info = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi, traj, start, cutoff_hz=3.0,
                                  iterations=0, skip=300)
    assert np.array_equal(np.asarray(at.theta), start) and info.iterations == 0 and info.step_percent == 0.0
    X, y = np.asarray(at.regressor_matrix), np.asarray(at.target)
    np.testing.assert_allclose(np.asarray(at.residual), y - X @ start, rtol=0, atol=1e-12 * np.max(np.abs(y)))
    cov = np.asarray(at.covariance)
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
    moved, _ = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi, traj, start, cutoff_hz=3.0,
                                  iterations=1, skip=300)
    assert not np.array_equal(np.asarray(moved.theta), start)


def test_the_loop_through_the_sensor_is_dropped_when_its_model_diverges():
    cfg = parse_config(_coulomb_raw(2.0, ppr=2000))
    log = servoid.simulate(cfg)
    first, _ = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi,
                                  lambda th: model_trajectory(log, cfg, th), cfg.theta0(), cutoff_hz=3.0,
                                  iterations=2, skip=300)
    res, info, note = refine_through_sensor(log.position, log.input, log.sample_time, cfg.plant.phi, lambda th: None,
                                            first, settle_percent=0.1, cutoff_hz=3.0, iterations=2, skip=300)
    assert res is None and info is None and note["kept"] is False and "diverges" in note["reason"]
    # one that does not settle in one solve is not kept either, and says so
    measured = lambda th: model_trajectory(log, cfg, th, quantum=cfg.sensor.step)  # noqa: E731
    res, _, note = refine_through_sensor(log.position, log.input, log.sample_time, cfg.plant.phi, measured, first,
                                         settle_percent=0.0, cutoff_hz=3.0, iterations=1, skip=300, average=0)
    assert res is None and note["kept"] is False and "had not settled" in note["reason"]
    assert note["averaged"] is None


@pytest.mark.skipif(JIT_DISABLED, reason="a 20 s batch LS costs most of a minute in pure Python; the rule is not a kernel")
def test_a_second_pass_whose_steps_level_off_within_the_tolerance_is_kept():
    """Zoo seed 1's unbalanced-joint-025: the second pass's fixed-point steps level off at 0.23 % (above the first
    pass's 0.1 % settle, within the 1 % tolerance) and it fits the record better, so it is kept (0.41 % off).
    (Before the replays took their substeps from the model, :func:`servoid.simulation.twins.replay_substeps`, the
    case was robot-joint-019, whose steps now settle below 0.1 %.)"""
    import copy

    from servoid.experiments.zoo import draw_plants
    from servoid.identification import FIRST_PASS_SETTLE, SECOND_PASS_SETTLE

    raw = copy.deepcopy(draw_plants(26, 1)[25].raw)
    raw["identifier"]["uncertainty"] = "none"
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    res = identify(log, cfg, "batch-ls")
    through = res.settings["corrected"]["through_sensor"]
    assert FIRST_PASS_SETTLE < through["step_percent"] <= SECOND_PASS_SETTLE
    assert through["kept"] and through["output_error"][1] <= through["output_error"][0]
    truth = np.array(cfg.plant.theta)
    assert np.max(np.abs(res.theta - truth) / np.abs(truth)) < 0.005


def _arm_raw(duration: float) -> dict:
    """A user's review (2026-12-24): an unbalanced arm whose PD law differentiates a 1024-count encoder, 500 Hz."""
    return {"plant": {"parameters": ["a", "fc", "g1", "g2", "b"],
                      "regressor": ["-velocity", "-tanh(50*velocity)", "-sin(position)", "-cos(position)", "input"],
                      "theta": [2.0, 0.8, 30.0, 4.0, 25.0], "initial_state": [0.05, 0.0]},
            "controller": {"kp": 16.0, "kd": 0.9, "reference_velocity": True, "velocity_source": "difference"},
            "reference": {"kind": "sines", "offset": 0.6, "amplitudes": [0.3, 0.8, 0.4, 0.15],
                          "frequencies": [0.25, 1.3, 3.7, 8.3]},
            "sensor": {"encoder_ppr": 1024},
            "simulation": {"duration": duration, "sample_time": 0.002},
            "identifier": {"theta0": [2.6, 0.5, 22.0, 5.2, 19.0], "uncertainty": "none"}}


@slow_without_jit
def test_a_second_pass_whose_iterates_jitter_reports_their_mean_and_says_so():
    """The review's arm over 10 s: the pass through the sensor does not settle in 6 iterations (last step 2.2 %), its
    iterates jitter about the truth; the first pass, whose model's loop reads the exact position, is 5 % and 24 %
    off on a and fc.  The mean of the last iterates is reported (0.84 % and 3.6 %) and a warning names the
    jitter; before, the first pass stood in with no word of it."""
    cfg = parse_config(_arm_raw(10.0))
    log = servoid.simulate(cfg)
    res = identify(log, cfg, "batch-ls")
    through = res.settings["corrected"]["through_sensor"]
    assert through["kept"] and through["averaged"]["iterates"] == AVERAGED_ITERATES, through
    assert through["averaged"]["last_step_percent"] > SECOND_PASS_SETTLE
    assert through["iterations"] == 6 + AVERAGED_ITERATES - 1 and through["step_percent"] > 0
    assert any("the mean of its last 6 iterates is reported" in w for w in res.warnings), res.warnings
    raw = _arm_raw(10.0)
    raw["identifier"]["batch-ls"] = {"quantum": 0.0}
    first = identify(log, parse_config(raw), "batch-ls")
    truth = np.array(cfg.plant.theta)
    assert _worst(first.theta, truth) > 10.0
    assert _worst(res.theta, truth) < 0.25 * _worst(first.theta, truth)


def _differenced_raw(duration: float, ppr: int = 0) -> dict:
    """The Coulomb joint under a PD law that reads the backward difference of the encoder, as a drive does: the
    command jumps by ``kd q / h`` at every count (``docs/batch-ls.md``)."""
    raw = _coulomb_raw(duration, ppr=ppr)
    raw["controller"].update(velocity_source="difference", kd=0.5)
    if ppr:
        raw["sensor"]["noise_std"] = 0.1 * 2.0 * np.pi / ppr
    return raw


def test_the_lowpassed_input_keeps_the_fixed_point_exact_on_a_differenced_loop():
    """Noise-free and unquantized, the model with the true parameters replays the loop (``u_m = u``), so the input
    as the operator sees it is the logged one and the fixed point stays exact."""
    cfg = parse_config(_differenced_raw(DURATION))
    log = servoid.simulate(cfg)
    traj = lambda th: model_trajectory(log, cfg, th)  # noqa: E731
    res, info = model_corrected_iv(log.position, log.input, log.sample_time, cfg.plant.phi, traj, cfg.theta0(),
                                   cutoff_hz=2.0, friction_cutoff_hz=0.6, iterations=20, skip=500, rtol=1e-7,
                                   input_lowpass=True)
    assert _worst(res.theta, np.array(cfg.plant.theta)) < 1e-4 and info.step_percent < 1e-3


def test_where_the_pd_law_differences_the_encoder_the_lowpassed_input_removes_the_jump_trains_bias():
    """The logged command jumps at the plant's counts; the low-pass removes those jumps from the acceleration, not
    from the logged input, and the model's loop has them elsewhere: the input terms read ``u_m + Z[L0[u - u_m]]``
    ("auto" on a differenced loop, "raw" on the exact velocity)."""
    raw = _differenced_raw(DURATION, ppr=1000)
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    res = identify(log, cfg, "batch-ls")
    raw["identifier"]["batch-ls"] = {"input": "raw"}
    old = identify(log, parse_config(raw), "batch-ls")
    assert res.settings["corrected"]["input"] == "lowpass" and old.settings["corrected"]["input"] == "raw"
    assert _worst(old.theta, truth) > 5.0 and _worst(res.theta, truth) < 0.1 * _worst(old.theta, truth), \
        (res.theta, old.theta)
    # on the exact velocity "auto" reads the logged input: the estimator of the idealised loop is unchanged
    state = _coulomb_raw(2.0, ppr=1000)
    assert identify(servoid.simulate(parse_config(state)), parse_config(state),
                    "batch-ls").settings["corrected"]["input"] == "raw"


def _no_delay_250hz_raw() -> dict:
    """A user's joint with strong gravity and a weak input gain (b = 0.88), on a PD law that differences a 4804-count
    encoder (kd = 23.8), at 250 Hz: the plant gets each command at once."""
    return {
        "plant": {"parameters": ["a", "c1", "c2", "b"],
                  "regressor": ["-velocity", "-sin(position)", "-cos(position)", "input"],
                  "theta": [0.476, 36.53, -7.947, 0.879]},
        "controller": {"kp": 116.8, "kd": 23.82, "reference_velocity": True, "velocity_source": "difference"},
        "reference": {"kind": "sines", "amplitudes": [0.116, 0.585, 0.068], "frequencies": [2.642, 3.430, 3.605]},
        "sensor": {"encoder_ppr": 4804, "noise_std": 3.2e-4, "seed": 1946029164},
        "simulation": {"duration": 8.0, "sample_time": 0.004},
        "identifier": {"theta0": [0.238, 54.79, -11.92, 1.319], "uncertainty": "sandwich"},
    }


@slow_without_jit
def test_a_residual_that_falls_on_beyond_the_delays_tried_names_no_delay():
    """The input-delay check named the longest delay it tries wherever the residual fell all the way to it.  On the
    joint above, without any delay, the residual falls through 0-3 samples and on to 4 (its minimum is at 5): the check
    said "set [log] input_delay = 3", and that setting takes ``a`` from 0.6 % to 62 % off.  Now a best delay at the end
    of the range is named only where the residual turns there; a command 3 samples ahead of the plant still is, one
    5 samples ahead is said to be more than 3 and no delay is named."""
    from servoid.record import delayed

    cfg = parse_config(_no_delay_250hz_raw())
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    res = identify(log, cfg, "batch-ls")
    check = res.settings["corrected"]["input_delay"]
    assert not any("input_delay = 3" in w and "do not set" not in w for w in res.warnings), res.warnings
    assert check["best"] == 3 and check["beyond"]["4"] < check["relative_residual_percent"]["3"], check
    # what the advice would have done: the input read 3 samples later, as [log] input_delay = 3 reads it
    read = dataclasses.replace(log, input=delayed(log.input, 3), input_delay=3)
    assert _worst(identify(read, cfg, "batch-ls").theta, truth) > 10 * _worst(res.theta, truth)
    # a command logged 3 samples ahead of the plant: the residual turns at 3, which is named; 5 ahead: it does not
    coulomb = parse_config(_coulomb_raw(DURATION))
    clog = servoid.simulate(coulomb)
    three = identify(dataclasses.replace(clog, input=delayed(clog.input, -3)), coulomb, "batch-ls")
    assert any("set [log] input_delay = 3" in w for w in three.warnings), three.warnings
    five = identify(dataclasses.replace(clog, input=delayed(clog.input, -5)), coulomb, "batch-ls")
    text = [w for w in five.warnings if "input_delay" in w]
    assert text and all("more than 3 samples" in w and "do not set [log] input_delay = 3" in w for w in text), text


def _tracked(trajectory):
    """``trajectory`` whose returned arrays are watched: each call first records which arrays of the calls before it
    are still alive (``alive[k]``: how many of call ``k``'s)."""
    import weakref

    refs, alive = [], []

    def run(theta):
        alive.append([sum(r() is not None for r in call) for call in refs])
        m = trajectory(theta)
        refs.append([weakref.ref(a) for a in m] if m is not None else [])
        return m

    return run, alive


def test_a_solve_and_the_second_pass_hold_no_earlier_trajectory_while_the_next_is_simulated():
    # a long record: each trajectory is five arrays of its length; held through the next simulation (the solve's
    # signals, the second pass's first trajectory), they were about 110 MB at 10^6 samples
    cfg = parse_config(_coulomb_raw(2.0, ppr=2000))
    log = servoid.simulate(cfg)
    h = log.sample_time
    kw = dict(cutoff_hz=3.0, iterations=4, skip=300, rtol=0.0)
    traj, alive = _tracked(lambda th: model_trajectory(log, cfg, th))
    first, info = model_corrected_iv(log.position, log.input, h, cfg.plant.phi, traj, cfg.theta0(), **kw)
    assert info.iterations == 4 and len(alive) == 4
    assert all(n == 0 for calls in alive for n in calls)
    measured, alive = _tracked(lambda th: model_trajectory(log, cfg, th, quantum=cfg.sensor.step))
    second, info2, note = refine_through_sensor(log.position, log.input, h, cfg.plant.phi, measured, first,
                                                settle_percent=100.0, **kw)
    assert len(alive) >= 3
    assert all(n == 0 for calls in alive for n in calls)
    # the first estimate's output error as before: from its own trajectory
    y1 = model_trajectory(log, cfg, np.asarray(first.theta), quantum=cfg.sensor.step)[4]
    assert note["output_error"][0] == float(np.sqrt(np.mean((log.position - y1) ** 2)))


@slow_without_jit
def test_a_record_whose_second_pass_is_kept_is_compared_by_first_passes_with_twins_that_did_not_keep_theirs(
        monkeypatch):
    """The converse: the record keeps its second pass (through the sensor) and its twins do not keep theirs.  Their
    residual is their first pass's, with the encoder's staircase the record's second pass removed; compared with the
    record's second pass, a correct model's ratio was well below 1 (0.51 on a hardening spring of 1293 counts), which
    left none of the sandwich in the std (``unexplained_share``).  The twins' passes are rejected here by hand."""
    import servoid.assessment
    import servoid.identification as pipeline

    real = pipeline.refine_through_sensor
    calls = []

    def twins_rejected(*args, **kwargs):
        second, info, note = real(*args, **kwargs)
        calls.append(note)
        if len(calls) == 1:                     # the record's own pass, kept as it is
            return second, info, note
        return None, None, {**note, "kept": False, "reason": "rejected by the test"}

    monkeypatch.setattr(pipeline, "refine_through_sensor", twins_rejected)
    servoid.assessment.clear_memo()
    cfg = parse_config(_joint_raw(4.0))
    res = identify(servoid.simulate(cfg), cfg, "batch-ls")
    servoid.assessment.clear_memo()
    a = res.settings["assessment"]
    through = res.settings["corrected"]["through_sensor"]
    assert through["kept"] is True
    # the same pass on both sides: a correct model leaves on its record what it leaves on its twins
    assert 0.8 < a["twin_residual_ratio"] < 1.25, a
    assert a["twin_residual_pass"] == "first", a
    assert a["compared_residual_rms"] == through["first_residual_rms"]
