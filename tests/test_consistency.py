"""The record against the configuration: the controller check, the reference velocity, the sensor's grid for every
method, the batch-LS comparison's absence and the batch LS's noise floor through the input (servoid.consistency)."""

import copy
import dataclasses
import math
import re

import numpy as np
import pytest

import servoid
import servoid.assessment
from conftest import slow_without_jit
from servoid.consistency import MISMATCH_MIN, controller_consistency, log_checks, reference_velocity_check
from servoid.control.pd import PDConfig, PDController, pd_command
from servoid.io.config import parse_config
from servoid.simulation.closed_loop import simulate_closed_loop

AXIS = {
    "plant": {"parameters": ["a", "fc", "beta", "b"], "regressor": ["-velocity", "-tanh(30*velocity)", "1", "input"],
              "theta": [1.2, 4.0, 0.8, 45.0]},
    "controller": {"kp": 9.0, "kd": 0.7, "reference_velocity": True, "saturation": 10.0,
                   "velocity_source": "difference"},
    "reference": {"kind": "sines", "amplitudes": [1.5, 0.8, 0.4], "frequencies": [0.7, 1.9, 4.3]},
    "sensor": {"encoder_ppr": 4096},
    "simulation": {"duration": 3.0, "sample_time": 0.001},
    "identifier": {"theta0": [1.0, 3.0, 0.5, 40.0], "uncertainty": "sandwich"},
}


def config(**changes):
    raw = copy.deepcopy(AXIS)
    for section, values in changes.items():
        raw[section].update(values)
    return parse_config(raw)


@pytest.fixture(scope="module")
def record():
    """The axis's record as a real drive logs it: no true velocity (its drive differences the encoder)."""
    return dataclasses.replace(servoid.simulate(config()), true_velocity=None)


def check(log, cfg):
    return controller_consistency(log, cfg)


def test_pd_command_is_the_controllers_output_sample_by_sample(rng):
    x, r, rv, v, extra = (rng.standard_normal(50) for _ in range(5))
    for source in ("state", "difference", "difference2"):
        law = PDConfig(3.0, 0.4, saturation=2.0, velocity_source=source)
        ctl = PDController(law, 0.01)
        want = [ctl.output(x[k], v[k], r[k], rv[k], extra[k]) for k in range(50)]
        np.testing.assert_array_equal(pd_command(law, 0.01, x, r, rv, velocity=v, additive_input=extra), want)


def test_the_right_controller_is_consistent(record):
    c = check(record, config())
    assert c.consistent and c.warning is None
    assert c.mismatch < 1e-9 and c.threshold == MISMATCH_MIN
    assert log_checks(record, config())[0] == []


def test_a_wrong_kp_is_named_with_the_fitted_gains(record):
    c = check(record, config(controller={"kp": 10.0}))
    assert not c.consistent and c.explanation == "gains"
    assert 0.02 < c.mismatch < 0.2
    assert "fits kp = 9, kd = 0.7" in c.warning and "the configuration has kp = 10" in c.warning
    assert "kd = 0.7:" not in c.warning


def test_a_position_in_raw_counts_names_position_scale_first(record):
    """The position, reference and reference velocity logged in encoder counts, position_scale forgotten: both
    gains fit 2 pi / 4096 times the configured ones; the warning names [log] position_scale before kp and kd, and so
    does the sensor's grid check (review C, defect 2)."""
    from servoid.sensing.encoder import grid_mismatch

    step = 2 * math.pi / 4096
    counts = dataclasses.replace(record, position=np.rint(record.position / step), reference=record.reference / step,
                                 reference_velocity=record.reference_velocity / step)
    c = check(counts, config())
    assert not c.consistent and c.explanation == "units", c.warning
    fix = f"set [log] position_scale = {step!r} (2*pi/4096"
    assert "raw encoder counts" in c.warning and fix in c.warning, c.warning
    assert c.warning.index("position_scale") < c.warning.index("set [controller] kp and kd"), c.warning
    msg = grid_mismatch(counts.position, step)
    assert fix in msg and "encoder_ppr to the sensor's counts" not in msg, msg
    # gains off by one common factor without a counts record: the position or the input, both named
    c = check(dataclasses.replace(record, input=0.5 * record.input), config())
    assert c.explanation == "units" and "input_scale = 2" in c.warning and "position_scale = 0.5" in c.warning, c.warning


def test_gains_given_per_count_beside_position_scale_name_the_gains_per_position_unit(record):
    """A drive's gains per encoder count copied into [controller] beside [log] position_scale = the step per count:
    the fitted gains are 1 / position_scale times the configured ones.  The warning names the gains divided by the
    scale, and not position_scale = 1 or input_scale with "set kp and kd to the drive's only if the log's units are
    right" (a user's geared joint: the log's units were right, the gains were not)."""
    step = 2 * math.pi / 4096
    raw = copy.deepcopy(AXIS)
    raw["controller"].update(kp=9.0 * step, kd=0.7 * step)
    raw["log"] = {"position_scale": step}
    c = check(record, parse_config(raw))
    assert not c.consistent and c.explanation == "gains", c.warning
    fix = re.search(r"divide them by position_scale, kp = ([0-9.e+-]+), kd = ([0-9.e+-]+);", c.warning)
    assert fix is not None, c.warning
    assert abs(float(fix[1]) / 9.0 - 1) < 1e-3 and abs(float(fix[2]) / 0.7 - 1) < 2e-2, c.warning
    assert "input_scale" not in c.warning and "only if the log's units" not in c.warning, c.warning
    # the same factor without a position_scale is still a column read in other units (the position or the input)
    raw.pop("log")
    c = check(record, parse_config(raw))
    assert c.explanation == "units" and "input_scale" in c.warning, c.warning


def test_columns_of_different_axes_are_named_when_the_input_is_no_pd_law(record):
    """A configuration copied for axis 2 of a drive tool's two-joint log with its reference and input left at axis 1:
    the input is no PD law of the position, and the warning names the columns' axes (it named 'the input or position
    column is not the loop's' among five causes)."""
    other = dataclasses.replace(record, input=np.roll(record.input, 700))
    raw = copy.deepcopy(AXIS)
    cols = {"position": "ActPos2 [counts]", "reference": "SetPos1 [counts]", "input": "Cmd1 [A]",
            "reference_velocity": "SetVel1"}
    raw["log"] = cols
    c = check(other, parse_config(raw))
    assert not c.consistent and c.explanation == "not a PD law", c.warning
    assert ("the [log] columns look like different axes' (position 'ActPos2 [counts]', reference 'SetPos1 [counts]', "
            "reference_velocity 'SetVel1', input 'Cmd1 [A]'): map one axis's position, reference and input") in c.warning
    # one axis's columns, or names without axis numbers: no such claim
    for mapping in ({"position": "ActPos1 [counts]", "reference": "SetPos1 [counts]", "input": "Cmd1 [A]",
                     "reference_velocity": "SetVel1"}, {"position": "qm", "reference": "qd", "input": "u"}):
        raw["log"] = mapping
        c = check(other, parse_config(raw))
        assert c.explanation == "not a PD law" and "different axes'" not in c.warning, c.warning


def test_an_input_read_with_input_delay_is_checked_as_the_logged_command(record):
    """[log] input_delay delays the input column to the plant's input; the controller check compares the command
    (the column advanced back) with the law: consistent, as the same record read without the delay."""
    from servoid.record import delayed

    shifted = dataclasses.replace(record, input=delayed(record.input, 1), input_delay=1)
    c = check(shifted, config())
    assert c.consistent and c.mismatch < 1e-9, c.warning
    assert check(dataclasses.replace(shifted, input_delay=0), config()).mismatch > 0.5


def test_a_wrong_kd_is_named(record):
    c = check(record, config(controller={"kd": 0.5}))
    assert c.explanation == "gains" and "the configuration has kd = 0.5" in c.warning


def test_a_negated_input_is_named_as_the_sign(record):
    c = check(dataclasses.replace(record, input=-record.input), config())
    assert c.explanation == "sign" and "negative of the law's command" in c.warning and "'input' ([log] input)" in c.warning


def test_a_dead_input_channel_is_named(record):
    c = check(dataclasses.replace(record, input=np.zeros(len(record))), config())
    assert c.explanation == "constant input" and "is constant (0)" in c.warning and "[log] input" in c.warning


def test_the_velocity_source_that_matches_is_named(record):
    c = check(record, config(controller={"velocity_source": "state"}))
    assert c.explanation == "structure"
    assert 'set velocity_source = "difference" in [controller]' in c.warning


def test_reference_velocity_false_against_a_fed_forward_log_is_named(record):
    c = check(record, config(controller={"reference_velocity": False}))
    assert c.explanation == "structure" and "reference_velocity = true" in c.warning


def test_a_state_law_on_its_own_record_is_consistent_with_and_without_true_velocity():
    cfg = config(controller={"velocity_source": "state"})
    log = servoid.simulate(cfg)
    assert check(log, cfg).consistent and check(log, cfg).mismatch == 0.0
    # without the true velocity the law's velocity is a central difference: excused by the sensor's step
    c = check(dataclasses.replace(log, true_velocity=None), cfg)
    assert c.consistent and c.mismatch > 0.05


def test_a_state_law_without_the_logs_velocity_is_fitted_with_the_drives_gains():
    # a drive on its state velocity (a tachometer's), logged without it, at kp = 12, kd = 1.1 against the configured
    # 9, 0.7: fitted on every sample, the encoder's difference noise shrank kd to a tenth of the drive's ("kd =
    # 0.0279" for 0.3 on a user's joint) or left no PD law at all
    cfg = config(controller={"velocity_source": "state"})
    log = dataclasses.replace(servoid.simulate(config(controller={"velocity_source": "state", "kp": 12.0, "kd": 1.1})),
                              true_velocity=None)
    c = check(log, cfg)
    assert not c.consistent and c.explanation == "gains", c.warning
    kp, kd = map(float, re.search(r"fits kp = ([\d.]+), kd = ([\d.]+)", c.warning).groups())
    assert abs(kp / 12.0 - 1) < 0.01 and abs(kd / 1.1 - 1) < 0.05, c.warning
    assert "below 20 Hz, where the position's difference stands in for the state's velocity" in c.warning


def test_a_state_law_without_the_logs_velocity_is_not_told_wrong_on_short_windows_of_a_correct_record():
    # the grid's error in the central difference is slow where the motion dwells or reverses: judged against a white
    # noise's floor, a correct state law warned on 34 of 70 two-second windows of the servo benchmark (every live run
    # checks its first 2000 samples); now the floor is measured on the record's own motion re-read on the grid
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    assert cfg.controller.velocity_source == "state"
    log = dataclasses.replace(servoid.simulate(cfg), true_velocity=None)
    warned = 0
    for start in range(0, 18000, 2000):
        window = servoid.Log(t=log.t[start:start + 2000], position=log.position[start:start + 2000],
                             reference=log.reference[start:start + 2000], input=log.input[start:start + 2000],
                             reference_velocity=log.reference_velocity[start:start + 2000])
        warned += not check(window, cfg).consistent
    assert warned <= 1, warned


def test_a_state_law_without_the_logs_velocity_still_tells_gains_ten_percent_off():
    # beneath the grid's floor, but the law with its gains fitted matches the input more than twice better
    cfg = config(controller={"velocity_source": "state"})
    log = dataclasses.replace(servoid.simulate(config(controller={"velocity_source": "state", "kp": 10.0})),
                              true_velocity=None)
    c = check(log, cfg)
    assert not c.consistent and c.explanation == "gains", c.warning
    kp = float(re.search(r"fits kp = ([\d.]+)", c.warning)[1])
    assert abs(kp / 10.0 - 1) < 0.01 and "times better" in c.warning, c.warning
    assert check(dataclasses.replace(servoid.simulate(cfg), true_velocity=None), cfg).consistent


def test_an_additive_input_is_accounted_for_as_the_simulator_adds_it():
    cfg = config()
    n = cfg.simulation.samples
    t = np.arange(n) * cfg.simulation.sample_time
    ff = 0.3 * np.tanh(30 * np.cos(0.7 * t))
    log = simulate_closed_loop(cfg.plant, cfg.controller, cfg.reference, cfg.sensor, cfg.simulation,
                               additive_input=ff)
    log = dataclasses.replace(log, additive_input=ff, true_velocity=None)
    assert check(log, cfg).consistent
    # the same command without its column: no PD law reproduces it
    c = check(dataclasses.replace(log, additive_input=None), cfg)
    assert c.explanation == "not a PD law" and "additive_input" in c.warning
    # and which methods the unlogged command biases (before: "expect every method's estimates ... to be biased",
    # while the plant regressions, which read the logged input, are not: test_a_law_not_in_the_configuration_...)
    assert re.search(r"\(proposed, [^)]*\) are biased by it", c.warning), c.warning
    assert re.search(r"\(rls, [^)]*kalman\) are not", c.warning) and "batch-ls" in c.warning, c.warning


@slow_without_jit
def test_a_law_not_in_the_configuration_biases_the_estimation_system_not_the_plant_regression():
    # what the "not a PD law" warning tells the user to do, on a drive with a feed-forward the log does not hold
    cfg = config(identifier={"uncertainty": "none"})
    n = cfg.simulation.samples
    t = np.arange(n) * cfg.simulation.sample_time
    ff = 0.3 * np.tanh(30 * np.cos(0.7 * t))
    log = simulate_closed_loop(cfg.plant, cfg.controller, cfg.reference, cfg.sensor, cfg.simulation,
                               additive_input=ff)
    truth = np.array(cfg.plant.theta)
    worst = {m: float(np.max(np.abs(servoid.identify(log, cfg, m).theta / truth - 1)))
             for m in ("rls", "batch-ls", "proposed")}
    # measured: rls 0.5 %, batch-ls 5.3 % (its model runs the configured loop), proposed 215 %
    assert worst["rls"] < 0.02 and worst["batch-ls"] > 2 * worst["rls"] and worst["proposed"] > 5 * worst["batch-ls"], worst


def test_a_saturated_record_is_consistent():
    cfg = config(controller={"saturation": 0.6})
    log = dataclasses.replace(servoid.simulate(cfg), true_velocity=None)
    assert np.mean(np.abs(log.input) >= 0.6) > 0.01
    assert check(log, cfg).consistent
    c = check(log, config(controller={"saturation": 0.6, "kp": 11.0}))
    assert c.explanation == "gains" and "kp = 9" in c.warning


def test_a_state_law_clipped_often_is_consistent_without_the_logs_velocity():
    """A drive with a tachometer ("state") whose command clips often: the check rebuilds the velocity from the
    encoder, and the rebuilt command clipped kept the noise's clipped part in the slow band (a review's pendulum at a
    0.28 limit: 18 % against a 4.4 % threshold on the correct law); compared where the log is not clipped, it is
    consistent, and a wrong kp is still caught (the gains are not fitted back here: the rebuilt velocity's noise, kd
    times the encoder's step per sample, is as large as the command)."""
    cfg = config(controller={"velocity_source": "state", "saturation": 0.6})
    log = dataclasses.replace(servoid.simulate(cfg), true_velocity=None)
    assert np.mean(np.abs(log.input) >= 0.6) > 0.05
    c = check(log, cfg)
    assert c.consistent, c.warning
    c = check(log, config(controller={"velocity_source": "state", "saturation": 0.6, "kp": 11.0}))
    assert not c.consistent and "kp = 11" in c.warning, c.warning


@pytest.mark.parametrize("source", ["difference", "state"])
def test_a_saturation_the_configuration_omits_is_named(source):
    """The logged input sits flat at the drive's limit and the configuration has no saturation: the warning names
    [controller] saturation with the limit, not an integrator or a filter (a review's pendulum: 'no PD law
    reproduces it')."""
    clipped = config(controller={"velocity_source": source, "saturation": 0.6})
    log = dataclasses.replace(servoid.simulate(clipped), true_velocity=None)
    c = check(log, config(controller={"velocity_source": source, "saturation": None}))
    assert not c.consistent and c.explanation == "saturation", c.warning
    assert "set [controller] saturation = 0.6 " in c.warning and "integrator" not in c.warning, c.warning
    # a limit that is not the only error: the key is suggested beside the diagnosis of the rest
    c = check(log, config(controller={"velocity_source": source, "saturation": None, "kd": 1.4}))
    assert not c.consistent and c.explanation != "saturation" and "set [controller] saturation = 0.6 " in c.warning


@pytest.mark.parametrize("limit", [0.1, 0.3])
def test_a_log_beyond_the_configured_saturation_is_named(record, limit):
    """The samples at the limit are left out of the comparison, not those beyond it: a limit the log exceeds is
    named (a review: saturation = 0.1 on an unclipped axis, |u| up to 3.3, passed at 0 % mismatch)."""
    c = check(record, config(controller={"saturation": limit}))
    assert not c.consistent and c.explanation == "saturation", c.warning
    assert f"goes beyond the configured [controller] saturation = {limit:g}" in c.warning, c.warning


def test_a_log_flat_on_one_side_only_is_not_named_a_symmetric_saturation(record):
    """Clipped at +0.6 only, the other side reaching -1.3: a symmetric |u| <= 0.6 is contradicted by the log, and is
    not suggested (a review: 'sits at +/-0.6 ... set saturation = 0.6')."""
    from servoid.consistency import flat_top

    u = np.minimum(record.input, 0.6)
    assert flat_top(u) is None and flat_top(np.clip(record.input, -0.6, 0.6))[0] == pytest.approx(0.6)
    c = check(dataclasses.replace(record, input=u), config(controller={"saturation": None}))
    assert not c.consistent and "saturation = 0.6" not in c.warning, c.warning


def test_quantization_of_a_position_the_controller_did_not_read_is_excused(record):
    # the logged position one sensor reading off the controller's (a logger of its own): within the floor
    rng = np.random.default_rng(3)
    step = config().sensor.step
    noisy = record.position + step * rng.integers(-1, 2, len(record)) * (rng.random(len(record)) < 0.05)
    c = check(dataclasses.replace(record, position=noisy), config())
    assert c.consistent and c.mismatch > 0.05


def test_reference_velocity_with_a_forgotten_rate_time_scale_is_named(record):
    assert reference_velocity_check(record, config())[0] is None
    bad = dataclasses.replace(record, reference_velocity=1000.0 * record.reference_velocity)
    msg, det = reference_velocity_check(bad, config())
    assert abs(det["ratio"] - 1000) < 1 and "1e+03 times the derivative" in msg.replace("1000 times", "1e+03 times")
    assert "[log] reference_velocity" in msg and "rate_time_scale" in msg
    # the controller check then reads the reference's own rate: it tests the controller, not the column
    warnings, _ = log_checks(bad, config())
    assert len(warnings) == 1


def test_a_reference_velocity_in_degrees_per_second_is_named_as_such(record):
    """180/pi = 57.3 is within 5 % of 60: a column in deg/s beside a reference in rad was told 'set [log]
    rate_time_scale = 60', which reads it per minute and leaves it 4.5 % off."""
    bad = dataclasses.replace(record, reference_velocity=180 / np.pi * record.reference_velocity)
    msg, _ = reference_velocity_check(bad, config())
    assert "rate_time_scale" not in msg and "the column looks in deg/s beside a reference in rad" in msg, msg


@pytest.mark.parametrize("ratio,unit", [(0.5, None), (2.0, None), (60.0, 60.0), (1e-3, 1e-3), (1020.0, 1000.0)])
def test_rate_time_scale_is_advised_only_for_a_ratio_a_time_unit_gives(record, ratio, unit):
    """A column at half the reference's rate was told 'set [log] rate_time_scale = 0.5', which reads it in half
    seconds: no time unit makes 0.5; such a ratio is a scaled velocity (a review of point-to-point moves)."""
    bad = dataclasses.replace(record, reference_velocity=ratio * record.reference_velocity)
    msg, det = reference_velocity_check(bad, config())
    assert det["ratio"] == pytest.approx(ratio, rel=1e-2)
    assert config().log.time_scale == 1.0 and config().log.rate_time_scale is None   # the rates per second
    if unit is None:
        assert "rate_time_scale" not in msg and "is no change of time unit" in msg, msg
    else:
        assert f"rate_time_scale = {unit:g} " in msg, msg


def test_identify_reports_the_checks_for_every_method(record):
    cfg = config()
    neg = dataclasses.replace(record, input=-record.input)
    for method in ("proposed", "rls"):
        res = servoid.identify(neg, cfg, method)
        assert any("negative of the law's command" in w for w in res.warnings), method
        assert res.settings["record_checks"]["controller"]["explanation"] == "sign"
        assert not any("negative of the law's command" in w for w in servoid.identify(record, cfg, method).warnings)
    # the encoder's grid: rls too (a step four times the sensor's)
    coarse = config(sensor={"encoder_ppr": 1024})
    assert any("not whole multiples" in w for w in servoid.identify(record, coarse, "rls").warnings)
    assert not any("not whole multiples" in w for w in servoid.identify(record, cfg, "rls").warnings)


def test_a_batch_ls_comparison_that_fails_is_said(record, monkeypatch):
    cfg = config()

    def fail(*args, **kwargs):
        raise servoid.ServoidError("the batch LS broke")

    assert not any("comparison could not be made" in w for w in servoid.identify(record, cfg, "rls").warnings)
    monkeypatch.setattr(servoid.assessment, "comparison_batch", fail)
    res = servoid.identify(record, cfg, "rls")
    assert any("the batch-LS comparison could not be made: the batch LS broke" in w for w in res.warnings)


def test_the_batch_ls_noise_floor_holds_the_input_path(record):
    """kd q / h per count through b: the floor with the command's quantization is far above the position's alone,
    and without a differenced velocity (nothing but kp q) close to it."""
    cfg = config()
    n = len(record)
    rows = np.arange(100, n - 100)
    phi = cfg.plant.phi(record.position, np.gradient(record.position, 1e-3), record.input)[rows]
    theta = np.array(cfg.plant.theta)
    rms, std = servoid.assessment.input_noise_floor(record, cfg, theta, rows, phi, np.ones(rows.size), phi)
    b = 45.0
    q = cfg.sensor.step
    assert rms > 0.5 * b * 0.7 * q / math.sqrt(6) / 1e-3 and np.all(std > 0)
    rms_state, _ = servoid.assessment.input_noise_floor(record, config(controller={"velocity_source": "state"}), theta,
                                                        rows, phi, np.ones(rows.size), phi)
    assert rms_state < 0.05 * rms


def test_a_batch_ls_that_kept_its_start_is_no_comparison(record, monkeypatch):
    cfg = config()
    real = servoid.assessment.comparison_batch

    def stuck(log, config, identify):
        res = copy.deepcopy(real(log, config, identify))
        res.settings["corrected"] = {"last_step_percent": None, "warning": "the model-corrected batch LS had not "
                                     "settled after 1 iterations (last step inf %)"}
        return res

    monkeypatch.setattr(servoid.assessment, "comparison_batch", stuck)
    res = servoid.identify(record, cfg, "rls")
    assert any(w.startswith("the batch-LS comparison could not be made: the model-corrected batch LS had not settled")
               for w in res.warnings)


def test_a_missing_reference_velocity_column_is_named_not_the_law(record):
    """[controller] reference_velocity = true on a log without the column (batch-ls runs on, its low-pass fallback):
    the check names the column and the [log] mapping, not "no PD law of this form"."""
    bare = dataclasses.replace(record, reference_velocity=None)
    c = check(bare, config())
    assert not c.consistent and c.explanation == "reference velocity missing", c.warning
    assert "'reference_velocity' ([log] reference_velocity) is not in the file" in c.warning
    assert 'reference_velocity = "<column>"' in c.warning and "no PD law" not in c.warning
    assert "the configured law matches it to 0" in c.warning and "still above" not in c.warning
    # other gains as well: the column is still named first, and the gains are left for after
    c = check(bare, config(controller={"kp": 12.0}))
    assert c.explanation == "reference velocity missing" and "still above its threshold" in c.warning
    # the column there: the usual diagnosis
    assert check(record, config(controller={"kp": 12.0})).explanation == "gains"
    res = servoid.identify(bare, config(), "batch-ls")
    assert res.settings["record_checks"]["controller"]["explanation"] == "reference velocity missing"
    assert not any("no PD law" in w for w in res.warnings)


def test_a_configured_encoder_finer_than_the_record_is_named_with_its_ppr(record):
    """encoder_ppr = 4096 on a 1024-count record: every change is 4 configured steps, on the grid; the check names
    encoder_ppr = 1024 (or resolution = 4 steps), and stays quiet on the record's own encoder."""
    import math

    from servoid.sensing.encoder import grid_mismatch, step_multiple

    step = 2 * math.pi / 4096
    counts = np.rint(300 * np.sin(np.linspace(0, 20, 3000)) + 40 * np.sin(np.linspace(0, 170, 3000)))
    x = 4 * step * counts                                      # a 1024-count encoder
    assert step_multiple(x, step) == 4 and step_multiple(x, 4 * step) == 1
    msg = grid_mismatch(x, step, encoder_ppr=4096)
    assert "100 % of the position changes are whole multiples of 4 configured quantization steps" in msg, msg
    assert "set [sensor] encoder_ppr = 1024 (4096 / 4" in msg, msg
    assert "set [sensor] resolution = 0.006135923152 (4 x 0.00153398)" in grid_mismatch(x, step)
    assert grid_mismatch(x, 4 * step, encoder_ppr=1024) is None
    assert grid_mismatch(x, step, 1e-4) is None               # a noisy configured sensor is not checked
    # a change in 150 that is not a multiple is still "nearly all"; one in twenty is not
    odd = x.copy()
    odd[::300] += step                                       # two changes off in 300
    assert step_multiple(odd, step) == 4
    odd[::20] += step
    assert step_multiple(odd, step) == 1
    # through identify: the axis's own 4096-count record configured at 16384 counts
    fine = config(sensor={"encoder_ppr": 16384})
    assert any("set [sensor] encoder_ppr = 4096 (16384 / 4" in w for w in servoid.identify(record, fine, "rls").warnings)
    assert not any("times coarser" in w for w in servoid.identify(record, config(), "rls").warnings)


def test_a_configured_encoder_coarser_than_the_record_is_named_with_its_counts():
    """encoder_ppr = 1024 (a quadrature encoder's lines) on its 4096-count record: every change is a whole multiple
    of a quarter step; the check names encoder_ppr = 4096 (it said "set encoder_ppr to the sensor's counts" without
    the number: a user's geared joint), resolution = step / 4 without a ppr, and not a ratio it cannot tell."""
    from servoid.sensing.encoder import grid_mismatch

    step = 2 * math.pi / 4096
    counts = np.rint(300 * np.sin(np.linspace(0, 20, 3000)) + 40 * np.sin(np.linspace(0, 170, 3000)))
    x = step * counts
    msg = grid_mismatch(x, 4 * step, encoder_ppr=1024)
    assert "the sensor looks 4 times finer than configured; set [sensor] encoder_ppr = 4096 (4 x 1024" in msg, msg
    assert f"set [sensor] resolution = {step:.10g} ({4 * step:.6g} / 4) or encoder_ppr = 4096" in grid_mismatch(
        x, 4 * step)
    assert grid_mismatch(counts * 1e-6, 4e-6).endswith("set [sensor] resolution = 1e-06 (4e-06 / 4)")    # a linear step
    assert "encoder_ppr = 6144 (3 x 2048, the counts per revolution after quadrature)" in grid_mismatch(
        x, 3 * step, encoder_ppr=2048)
    # a sensor of 2 steps configured at 3: its changes sit on thirds of the step, but its own step is no whole
    # fraction of the configured one; the generic fix
    assert "times finer" not in grid_mismatch(2 * x, 3 * step, encoder_ppr=2048)
    assert grid_mismatch(x, step, encoder_ppr=4096) is None
    # changes that are no fraction of the step (a step of pi / 1000 on this encoder) keep the generic fix
    other = grid_mismatch(x, math.pi / 1000)
    assert "times finer" not in other and "resolution or encoder_ppr to the sensor's counts" in other, other


def test_a_state_law_record_with_dropped_positions_is_consistent():
    # a review's record with 49 rows dropped by the logger (on_nan = "skip"): the central difference of the sample
    # before the gap read the dropped position as 0, and the check named velocity_source = "difference2" for a log
    # that follows the configured "state" law ("rms mismatch 2.2e+02 % of the input")
    cfg = config(controller={"velocity_source": "state"})
    log = dataclasses.replace(servoid.simulate(cfg), true_velocity=None)
    assert check(log, cfg).consistent
    x = np.array(log.position, dtype=float)
    x[1500:1549] = np.nan
    dropped = dataclasses.replace(log, position=x, nan_columns=("position",))
    c = check(dropped, cfg)
    assert c.consistent and c.warning is None


def test_an_input_logged_in_percent_is_named_with_input_scale():
    # a review's servo with its input logged in % of a 10 V drive's range (10 times the command), a "state" law and
    # no velocity column: the fitted gains (kd shrunk by the differenced velocity's noise) were called "not a PD law"
    raw = copy.deepcopy(AXIS)
    raw["controller"] = {k: v for k, v in raw["controller"].items() if k != "saturation"}
    raw["controller"]["velocity_source"] = "state"
    cfg = parse_config(raw)
    log = dataclasses.replace(servoid.simulate(cfg), true_velocity=None)
    assert check(log, cfg).consistent
    c = check(dataclasses.replace(log, input=10.0 * np.asarray(log.input)), cfg)
    assert not c.consistent and c.explanation == "units"
    assert re.search(r"below 20 Hz it is 10(\.0\d*)? times the configured law's command .*set \[log\] input_scale = "
                     r"0\.1\d*", c.warning), c.warning


@pytest.mark.parametrize("factor", [4096 / (2 * math.pi), 2 * math.pi / 4096])
def test_a_reference_in_other_units_than_the_position_is_named(record, factor):
    """The position in encoder counts beside a reference in rad, read with position_scale (which converts both
    alike): the check said only that no PD law reproduces the input, the drive's controller not the configured one.
    Both ways round."""
    log = dataclasses.replace(record, reference=record.reference / factor,
                              reference_velocity=record.reference_velocity / factor)
    c = check(log, config())
    assert not c.consistent and c.explanation == "units", c.warning
    shown = re.search(r"the position follows the reference at ([0-9.e+-]+) times its size: the position and "
                      r"reference columns look logged in different units", c.warning)
    assert shown and float(shown.group(1)) == pytest.approx(factor, rel=0.1), c.warning   # the loop tracks to a few %
    assert "no PD law of this form" not in c.warning
    # the record as logged tracks its reference: no such factor
    assert servoid.consistency.tracking_factor(record) is None


def test_a_reference_section_that_is_not_the_logged_reference_is_named():
    # a [reference] copied from an example and left as it was: the identification reads the log's column, and the
    # defaults the reference places (rls's filter, the prior's scale) followed the section's sines without a word
    from servoid.consistency import reference_sines_check

    ten = {"duration": 10.0}
    log = servoid.simulate(config(simulation=ten))
    msg, det = reference_sines_check(log, config(simulation=ten))
    assert msg is None and det["checked"], det
    copied = config(simulation=ten, reference={"amplitudes": [0.5, 0.2], "frequencies": [1.1, 9.0]})
    msg, det = reference_sines_check(log, copied)
    assert msg is not None and "[reference] names sines" in msg and "remove the section" in msg
    assert det["logged"]["top"] == pytest.approx(4.3, rel=1e-6) and det["named"]["top"] == 9.0
    assert any("[reference] names sines" in w for w in log_checks(log, copied)[0])
    # nothing judged where the logged reference reads as no sines (a set-point step), or the section names none
    step = dataclasses.replace(log, reference=np.where(log.t > 1.0, 0.5, 0.0))
    assert reference_sines_check(step, copied)[0] is None
    assert reference_sines_check(log, dataclasses.replace(copied, reference=None))[0] is None
