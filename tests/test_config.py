import re

import numpy as np
import pytest
from conftest import example_raw

import servoid
from servoid.errors import ConfigError, ServoidError
from servoid.io.config import parse_config


@pytest.mark.parametrize("name", ["paper-section6", "servo-benchmark", "paper-table1", "mass-spring-coulomb", "duffing"])
def test_examples_load(name):
    cfg = servoid.load_config(servoid.example_path(name))
    assert len(cfg.plant.parameters) == len(cfg.plant.regressor) == len(cfg.theta0())


def _mutate(path, value, base="servo-benchmark"):
    raw = example_raw(base)
    node = raw
    keys = path.split(".")
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return raw


_DELETE = object()


@pytest.mark.parametrize(
    "path, value, key_in_message",
    [
        ("plant.colour", "red", "plant.colour"),
        ("plants", {}, "plants"),
        ("plant.regressor", ["-velocity", "input", "-sin(position)", "exp(position)"], "plant.regressor"),
        ("plant.regressor", ["-velocity", "input"], "plant.regressor"),
        ("plant.parameters", ["a", "a", "c", "beta"], "plant.parameters"),
        ("plant.parameters", _DELETE, "plant.parameters"),
        # a regressor written as one string was reported as plant.parameters, with the parameters' (correct) value
        ("plant.regressor", "-velocity", "config: plant.regressor = '-velocity': parameters and regressor must be lists"),
        ("plant.parameters", "a", "config: plant.parameters = 'a': parameters and regressor must be lists"),
        ("plant.theta", [0.35, 87.0], "plant.theta"),
        ("plant.theta", [0.35, 87.0, "x", 0.5], "plant.theta"),
        ("plant.initial_state", [0.0], "plant.initial_state"),
        ("controller.kp", -1.0, "controller.kp"),
        ("controller.kp", 0.0, "controller.kp"),
        ("controller.kd", -0.1, "controller.kd"),
        ("controller.kd", _DELETE, "controller.kd"),
        ("controller.kp", "5", "controller.kp"),
        ("controller.saturation", 0.0, "controller.saturation"),
        ("controller.velocity_source", "magic", "controller.velocity_source"),
        ("reference.kind", "ramp", "reference.kind"),
        ("reference.name", "xd7", "reference.name"),
        ("sensor.encoder_ppr", -5, "sensor.encoder_ppr"),
        ("sensor.resolution", -1e-3, "sensor.resolution"),
        ("sensor.noise_std", -1.0, "sensor.noise_std"),
        ("simulation.sample_time", 0.0, "simulation.sample_time"),
        ("simulation.sample_time", -1e-3, "simulation.sample_time"),
        ("simulation.duration", float("nan"), "simulation.duration"),
        ("simulation.substeps", 0, "simulation.substeps"),
        ("identifier.method", "magic", "identifier.method"),
        ("identifier.theta0", [1.0, 2.0], "identifier.theta0"),
        ("identifier.differentiator.kind", "fourier", "identifier.differentiator.kind"),
        ("identifier.differentiator.window", -0.4, "identifier.differentiator.window"),
        ("identifier.differentiator.order", 3, "identifier.differentiator.order"),
        ("log.position", 3, "log.position"),
        ("log.speed", "v", "log.speed"),
    ],
)
def test_malformed_config_names_key_and_fix(path, value, key_in_message):
    raw = _mutate(path, value)
    with pytest.raises(ConfigError) as exc:
        parse_config(raw)
    assert key_in_message in str(exc.value)


def test_sines_reference_needs_matching_lengths():
    raw = example_raw("duffing")
    raw["reference"]["frequencies"] = [1.0]
    n = len(raw["reference"]["amplitudes"])
    with pytest.raises(ConfigError, match=rf"reference.frequencies .* give one frequency \(rad/s\) per amplitude: "
                                          rf"reference.amplitudes has {n} entries, frequencies 1"):
        parse_config(raw)


@pytest.mark.parametrize("terms, pair", [(["-velocity", "-velocity", "input"], "'-velocity' and '-velocity'"),
                                         (["input", "2*input", "1"], "'input' and '2*input'"),
                                         (["-sign(20*velocity)", "-sign(velocity)", "input"], "sign"),
                                         (["1", "-2", "input"], "'1' and '-2'")])
def test_proportional_regressor_terms_are_refused(terms, pair):
    """Two terms that are the same function of the same signal give proportional columns: no record separates them
    (the batch LS raised on its rank, the on-line methods warned of excitation); different scales inside tanh, or
    powers, stay apart."""
    raw = example_raw("duffing")
    raw["plant"].update(parameters=["a", "b", "c"], regressor=terms, theta=[1.0, 2.0, 3.0])
    raw["identifier"]["theta0"] = [1.0, 2.0, 3.0]
    import re

    with pytest.raises(ConfigError, match=rf"plant.regressor .* terms .*{re.escape(pair)}.* are the same function of "
                                          "the same signal .* keep one"):
        parse_config(raw)
    raw["plant"]["regressor"] = ["-tanh(20*velocity)", "-tanh(50*velocity)", "input"]
    assert parse_config(raw).plant.size == 3


def test_duplicate_parameter_names_show_the_list_and_the_name():
    raw = example_raw("duffing")
    raw["plant"]["parameters"][1] = raw["plant"]["parameters"][0]
    name = raw["plant"]["parameters"][0]
    with pytest.raises(ConfigError, match=rf"plant.parameters = \[.*\]: parameter names must be unique \('{name}' "
                                          r"appear more than once\)"):
        parse_config(raw)


def test_encoder_ppr_and_resolution_exclusive():
    raw = example_raw("servo-benchmark")
    raw["sensor"]["resolution"] = 1e-3
    with pytest.raises(ConfigError, match="either resolution or encoder_ppr"):
        parse_config(raw)


def test_encoder_ppr_is_named_in_counts_after_quadrature():
    # a quadrature encoder's data sheet gives 1024 ppr (lines) for its 4096 counts; the key, its error and the sweep's
    # option said "pulses per revolution", which reads as the 1024
    raw = example_raw("servo-benchmark")
    raw["sensor"]["encoder_ppr"] = 1024.5
    with pytest.raises(ConfigError, match=r"sensor\.encoder_ppr = 1024\.5: give a whole number of counts per revolution "
                                          r"after quadrature \(>= 0, 0 = ideal; 4096 for an encoder of 1024 lines\)"):
        parse_config(raw)
    from servoid.cli import build_parser

    sweep = next(a for a in build_parser()._subparsers._group_actions[0].choices["sweep"]._actions
                 if "--encoder-ppr" in a.option_strings)
    assert "counts per revolution after quadrature" in sweep.help and "pulses" not in sweep.help


@pytest.mark.parametrize("gain, value", [("mu3", 0.0), ("lam", 1.5), ("lam", 0.0), ("T", -1.0)])
def test_bad_identifier_gains(gain, value):
    raw = example_raw("servo-benchmark")
    raw["identifier"]["proposed"][gain] = value
    with pytest.raises(ConfigError, match=f"identifier.proposed.{gain}"):
        parse_config(raw)


@pytest.mark.parametrize("value, fix", [(-1.0, r"positive definite \(every value must be > 0\)"),
                                        ([1.0, 2.0], r"2 values for 4 parameters \['a', 'b', 'c', 'beta'\]")])
def test_bad_p0_is_refused_when_the_config_is_read(value, fix):
    """P0's shape and sign are checked against the plant as the file is read (``servoid validate`` and ``simulate``
    see them too), naming the table the user wrote."""
    raw = example_raw("servo-benchmark")
    raw["identifier"]["proposed"]["P0"] = value
    with pytest.raises(ConfigError, match=rf"identifier\.proposed\.P0 = .*: .*{fix}"):
        parse_config(raw)


def test_invalid_toml_and_missing_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[plant\nparameters = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        servoid.load_config(p)
    with pytest.raises(ServoidError, match="does not exist"):
        servoid.load_config(tmp_path / "nope.toml")


def test_window_must_fit_the_sample_time():
    raw = example_raw("servo-benchmark")
    raw["identifier"]["differentiator"]["window"] = 0.4005
    raw["simulation"]["duration"] = 0.1
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    with pytest.raises(ServoidError, match="window"):
        servoid.identify(log, cfg)


# -- lists of one value per parameter, full P0 matrices ---------------------------------------------------------

_FIVE = r"5 parameters \['a', 'b', 'c1', 'c2', 'beta'\]"


@pytest.mark.parametrize("section, key, value", [
    ("kalman", "Q", [1e-10, 1e-10]), ("gradient", "gamma", [0.1, 0.2]), ("proposed", "P0", [1.0, 2.0, 3.0]),
    ("matched", "P0", [1.0, 2.0, 3.0]), ("rls", "P0", [150.0, 200.0, 50.0, 50.0]), ("kalman", "P0", [1.0] * 6),
    ("proposed-filtered", "P0", [1.0, 2.0]), ("proposed-corrected", "P0", [1.0, 2.0])])
def test_per_parameter_lists_must_match_the_plant(section, key, value):
    """Every per-parameter list of every method is checked against the plant as the file is read (a wrong length
    was a numpy broadcasting traceback for Q and gamma), naming the table, both lengths and the parameters."""
    raw = example_raw("paper-table1")
    raw["identifier"][section] = {key: value}
    with pytest.raises(ConfigError, match=rf"identifier\.{re.escape(section)}\.{key} = .*: {len(value)} values for "
                                          rf"{_FIVE}: give"):
        parse_config(raw)
    raw["identifier"][section] = {key: value[0]}                 # one number for every parameter
    parse_config(raw)


def test_wrong_length_lists_are_config_errors_in_the_estimators_too():
    from servoid.estimators.gradient import Gradient, GradientConfig
    from servoid.estimators.kalman import KalmanConfig, KalmanFilter
    from servoid.models.terms import Regressor

    reg = Regressor.parse(["-velocity", "input", "-sin(position)", "-tanh(20*velocity)", "1"])
    with pytest.raises(ConfigError, match=r"identifier\.kalman\.Q = \[1e-10, 1e-10\]: 2 values for 5 parameters"):
        KalmanFilter(reg, 1e-3, KalmanConfig(Q=[1e-10, 1e-10]), [1.0] * 5)
    with pytest.raises(ConfigError, match=r"identifier\.gradient\.gamma = \[0\.1, 0\.2\]: 2 values for 5 parameters"):
        Gradient(reg, 1e-3, GradientConfig(gamma=[0.1, 0.2]), [1.0] * 5)


def test_a_full_p0_must_be_symmetric_and_positive_definite():
    from servoid.estimators.proposed import covariance0

    raw = example_raw("paper-table1")
    raw["identifier"]["proposed"]["P0"] = [[1.0 if j <= i else 0.0 for j in range(5)] for i in range(5)]
    with pytest.raises(ConfigError, match=r"identifier\.proposed\.P0 = .*: a full initial covariance must be "
                                          r"symmetric: row 1, column 2 is 0 but row 2, column 1 is 1"):
        parse_config(raw)
    indefinite = np.eye(5)
    indefinite[0, 1] = indefinite[1, 0] = 2.0
    raw["identifier"]["proposed"]["P0"] = indefinite.tolist()
    with pytest.raises(ConfigError, match=r"identifier\.proposed\.P0 = .*: the initial covariance must be positive "
                                          r"definite \(its smallest eigenvalue is -1\)"):
        parse_config(raw)
    spd = np.diag([1.0, 2.0, 3.0, 4.0, 5.0]) + 0.5
    rounded = spd.copy()
    rounded[0, 1] *= 1.0 + 1e-14                                  # rounding in the file: accepted
    raw["identifier"]["proposed"]["P0"] = rounded.tolist()
    parse_config(raw)
    np.testing.assert_allclose(covariance0(rounded, 5), spd, rtol=1e-13)
    with pytest.raises(ConfigError, match=r"identifier\.proposed\.P0 .* symmetric"):
        covariance0(np.tril(spd), 5)


# -- messages that name the field the user wrote ----------------------------------------------------------------


@pytest.mark.parametrize("method", ["rls", "kalman", "gradient", "normalized-gradient"])
def test_a_bad_filter_coefficient_names_its_method(method):
    from servoid.assembly import method_gains

    raw = example_raw("servo-benchmark")
    raw["identifier"][method] = {"r1": -20.0}
    with pytest.raises(ConfigError, match=rf"config: identifier\.{method}\.r1 = -20\.0: give a positive filter"):
        method_gains(parse_config(raw), method, 1e-3)


def test_a_window_the_sample_time_refuses_names_its_key():
    raw = example_raw("servo-benchmark")
    raw["identifier"]["differentiator"]["window"] = 0.0035
    raw["simulation"]["duration"] = 0.1
    cfg = parse_config(raw)
    with pytest.raises(ConfigError, match=r"config: identifier\.differentiator\.window = 0\.0035: too short for "
                                          r"sample_time = 0\.001 s; .* use window >= 0\.012 s"):
        servoid.identify(servoid.simulate(cfg), cfg, "matched")


def test_parameters_and_regressor_of_different_lengths_blame_neither_theta():
    raw = example_raw("paper-table1")
    raw["plant"]["parameters"] = ["a", "b", "c1", "c2"]
    with pytest.raises(ConfigError, match=r"plant\.regressor = .*: plant\.parameters and plant\.regressor disagree: "
                                          r"4 parameters \['a', 'b', 'c1', 'c2'\], 5 terms"):
        parse_config(raw)
    raw["plant"]["parameters"].append("beta")
    raw["plant"]["theta"] = raw["plant"]["theta"][:4]
    with pytest.raises(ConfigError, match=r"plant\.theta = .*: give 5 values"):
        parse_config(raw)


@pytest.mark.parametrize("section, key", [("identifier", "theta0"), ("simulation", "change_theta")])
def test_a_parameter_list_one_short_names_the_parameters(section, key):
    # a theta0 one entry short was "give 5 values" alone: not which value belongs to which parameter
    raw = example_raw("paper-table1")
    names = raw["plant"]["parameters"]
    raw[section][key] = [1.0] * (len(names) - 1)
    if key == "change_theta":
        raw["simulation"]["change_time"] = 1.0
    with pytest.raises(ConfigError, match=rf"{section}\.{key} = .*: give {len(names)} values, one per parameter "
                                          rf"{re.escape(str(names))} in \[plant\] parameters' order "
                                          rf"\(got {len(names) - 1}\)"):
        parse_config(raw)
    # none at all, and no true values (a recorded log): the same names
    if section == "identifier":
        raw[section].pop(key)
        raw["plant"].pop("theta")
        with pytest.raises(ConfigError, match=rf"identifier\.theta0 is missing: give initial estimates theta0 = "
                                              rf"\[\.\.\.\], {len(names)} values, one per parameter "
                                              rf"{re.escape(str(names))} in \[plant\] parameters' order"):
            parse_config(raw).theta0()


def test_validate_refuses_a_parameter_the_plant_does_not_have():
    from servoid.validation import validate

    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = 0.2
    cfg = parse_config(raw)
    params = dict(zip(cfg.plant.parameters, cfg.plant.theta))
    log = servoid.simulate(cfg)
    with pytest.raises(ServoidError, match=r"parameters: \['gamma'\] is not a parameter of the config's plant, "
                                           r"which has \['a', 'b', 'c', 'beta'\]"):
        validate(log, cfg, {**params, "gamma": 1.0})
    assert set(validate(log, cfg, params).parameters) == set(params)
    # another plant's result (a pendulum's beside this servo's config) was told only which names are missing
    other = {"a": 0.35, "g1": 13.0, "g2": 1.0, "b": 87.0}
    with pytest.raises(ServoidError, match=r"parameters: \['c', 'beta'\] missing; the config's plant has \['a', 'b', "
                                           r"'c', 'beta'\], and it has \['g1', 'g2'\], which the plant has not: a "
                                           r"result of another plant\?"):
        validate(log, cfg, other)


# -- sample times the default window does not divide; the dirty derivative ------------------------------------


def test_the_default_window_fits_the_sample_time():
    from servoid.derivatives.config import DifferentiatorConfig, nearest_window

    for h, w in [(1e-3, 0.4), (2.5e-3, 0.4), (1e-2, 0.4), (3e-3, 0.402), (7e-4, 0.4004)]:
        assert nearest_window(0.4, h) == pytest.approx(w, rel=1e-12)
        assert DifferentiatorConfig().build(h).window == pytest.approx(w, rel=1e-12)
        assert DifferentiatorConfig(kind="jacobi").build(h).window == pytest.approx(w, rel=1e-12)


def _at_3_ms(name, **differentiator):
    raw = example_raw(name)
    raw["identifier"].pop("differentiator", None)
    if differentiator:
        raw["identifier"]["differentiator"] = differentiator
    raw["identifier"]["uncertainty"] = "none"
    raw["simulation"] = {"duration": 4.0, "sample_time": 3e-3}
    return parse_config(raw)


@pytest.mark.parametrize("method", ["rls", "kalman", "gradient", "normalized-gradient", "matched", "rmc"])
def test_the_methods_run_on_their_defaults_at_3_ms(method):
    """0.4 s is 66.7 double samples at 3 ms: the default window is moved to 0.402 s, not refused."""
    cfg = _at_3_ms("servo-benchmark")
    res = servoid.identify(servoid.simulate(cfg), cfg, method)
    assert np.all(np.isfinite(res.theta))
    assert res.settings["differentiator"]["window"] == pytest.approx(0.402, rel=1e-12)


def test_a_given_window_is_checked_only_where_it_is_read():
    cfg = _at_3_ms("servo-benchmark", kind="algebraic", window=0.4)
    log = servoid.simulate(cfg)
    with pytest.raises(ConfigError, match=r"config: identifier\.differentiator\.window = 0\.4: window / "
                                          r"\(2 \* sample_time\) = 66\.6667 must be a whole number of samples "
                                          r"\(sample_time = 0\.003 s\); nearest valid windows are 0\.396 s and 0\.402 s"):
        servoid.identify(log, cfg, "matched")
    # no friction terms: the state-variable filter makes the regression from the position, the source is not run
    assert np.all(np.isfinite(servoid.identify(log, cfg, "rls").theta))
    # friction terms on the observer's velocity (kind = "auto"): the source is not run either
    cfg = _at_3_ms("paper-table1", window=0.4)
    log = servoid.simulate(cfg)
    for method in ("rls", "kalman"):
        assert np.all(np.isfinite(servoid.identify(log, cfg, method).theta))


def test_the_dirty_derivative_serves_the_regressions_that_read_the_velocity_alone():
    from servoid.assembly import build_estimator

    raw = example_raw("paper-table1")
    raw["identifier"]["differentiator"] = {"kind": "dirty", "tau": 0.01}
    raw["identifier"]["uncertainty"] = "none"
    raw["simulation"]["duration"] = 4.0
    cfg = parse_config(raw)
    est = build_estimator(cfg, 1e-3, "rls")
    assert est.reads_derivatives and est.stage.D == 10           # the regression runs tau behind, at the velocity
    res = servoid.identify(servoid.simulate(cfg), cfg, "rls")
    assert np.max(np.abs(res.theta / np.array(cfg.plant.theta) - 1.0)) < 0.02
    for method in ("proposed", "matched", "rmc"):
        with pytest.raises(ConfigError, match=rf"identifier\.differentiator\.kind = 'dirty': .* '{method}' reads "
                                              r"both; use kind = 'auto', 'algebraic' or 'jacobi' here, or keep 'dirty' "
                                              r"with a method that reads the velocity alone \(rls, kalman, gradient"):
            build_estimator(cfg, 1e-3, method)
    raw["identifier"]["rls"] = {"filter": "none"}
    with pytest.raises(ConfigError, match=r"identifier\.differentiator\.kind = 'dirty'"):
        build_estimator(parse_config(raw), 1e-3, "rls")


@pytest.mark.parametrize("path, value, guess", [
    # a user's typos: the allowed keys were listed, in a list of up to 19, but the one meant was not named
    ("controler", {"kp": 1.0, "kd": 0.1}, "controller"),
    ("controller.kpp", 1.0, "kp"),
    ("sensor.noise_sdt", 0.0, "noise_std"),
    ("identifier.rsl", {"lam": 0.999}, "rls"),
    ("identifier.rls.lamda", 0.999, "lam"),
    ("identifier.method", "batch_ls", "batch-ls"),
    ("identifier.differentiator.windw", 0.7, "window"),
    ("log.positon", "qm", "position"),
])
def test_unknown_key_names_the_key_meant(path, value, guess):
    raw = _mutate(path, value)
    if path == "controler":
        del raw["controller"]
    with pytest.raises(ConfigError, match=re.escape(f"(did you mean {guess!r}?)")):
        parse_config(raw)


def test_unknown_key_far_from_every_key_has_no_guess():
    with pytest.raises(ConfigError, match=r"controller\.colour = 'red': unknown key; \[controller\] allows"):
        parse_config(_mutate("controller.colour", "red"))


@pytest.mark.parametrize("path, value, guess", [
    # a value misspelt: the allowed ones were listed, the one meant not named
    ("controller.velocity_source", "diference", "difference"),
    ("controller.velocity_source", "difference_2", "difference2"),
    ("reference.kind", "sine", "sines"),
])
def test_a_misspelt_choice_names_the_one_meant(path, value, guess):
    with pytest.raises(ConfigError, match=re.escape(f"{path} = {value!r}: unknown ") + r"\w+ " +
                       re.escape(f"(did you mean {guess!r}?); use ")):
        parse_config(_mutate(path, value))


@pytest.mark.parametrize("path, value, where", [
    # the loop described section by section, a key in the section next to its own: named unknown, with this
    # section's keys only, as if servoid had no such setting
    ("simulation.initial_state", [0.1, 0.0], "[plant] or [identifier]"),
    ("simulation.seed", 3, "[sensor]"),
    ("plant.saturation", 2.0, "[controller]"),
    ("controller.sample_time", 1e-3, "[simulation] or [log]"),
])
def test_a_key_of_another_section_names_the_section_it_belongs_in(path, value, where):
    section, key = path.split(".")
    with pytest.raises(ConfigError, match=re.escape(f"{path} = ") + r".*unknown key; " +
                       re.escape(f"'{key}' belongs in {where}; [{section}] allows")):
        parse_config(_mutate(path, value))


@pytest.mark.parametrize("method", ["proposed", "kalman", "rmc", "batch-ls", "proposed-filtered"])
def test_typo_in_a_method_table_is_refused_on_reading(method):
    # [identifier.kalman] QQ = 1 beside method = "proposed" was read without a word (only a run of kalman refused it);
    # the method run (proposed) was refused only when identify ran, after the log was read
    raw = _mutate(f"identifier.{method}.not_a_gain", 1.0)
    with pytest.raises(ConfigError, match=re.escape(f"identifier.{method}.not_a_gain = 1.0: unknown gain")):
        parse_config(raw)


def test_a_named_delay_that_is_not_whole_samples_is_reported_as_written():
    # [identifier.differentiator] delay = "minimal" (documented) was refused as "delay = 0.031101776349538642", a
    # value the configuration does not hold
    from servoid.assembly import delay_samples

    raw = _mutate("identifier.differentiator", {"kind": "jacobi", "window": 0.1, "delay": "minimal", "N": 1})
    cfg = parse_config(raw)
    with pytest.raises(ConfigError, match=r"identifier\.differentiator\.delay = 'minimal': it is 0\.0311018 s here "
                                          r"\(31\.1 samples of 0\.001 s, window 0\.1 s\); the delay must be a whole "
                                          r"number of samples .* by 'rmc'; use e\.g\. delay = 0\.031 \(s\)"):
        delay_samples(cfg, 1e-3, method="rmc")


def test_a_log_given_as_the_configuration_is_named_so(tmp_path):
    # servoid identify -c log.csv read "not valid TOML: Expected '=' after a key in a key/value pair"
    p = tmp_path / "log.csv"
    p.write_text("t,position,reference,input\n0,0,0,0\n")
    with pytest.raises(ConfigError, match=r"not valid TOML: .*; this looks like a log, not a configuration: give the "
                                          r"configuration's \.toml file with -c CONFIG"):
        servoid.load_config(p)
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant\n")
    with pytest.raises(ConfigError, match=r"not valid TOML") as exc:
        servoid.load_config(bad)
    assert "looks like a log" not in str(exc.value)


def test_a_reference_sine_above_the_nyquist_frequency_is_refused():
    # frequencies of 2000 and 7000 rad/s at 1 kHz were simulated without a word (the loop saw an alias)
    raw = example_raw("servo-benchmark")
    raw["reference"] = {"kind": "sines", "amplitudes": [1.0, 0.5], "frequencies": [2000.0, 7000.0]}
    with pytest.raises(ConfigError, match=r"reference\.frequencies = \[2000\.0, 7000\.0\]: 7000 rad/s is at or above "
                                          r"the loop's Nyquist frequency pi / sample_time = 3141\.6 rad/s \(\[simulation\] "
                                          r"sample_time 0\.001 s\)"):
        parse_config(raw)
    raw["reference"]["frequencies"] = [2.0, 3000.0]          # below it: read (the loop's bandwidth is the user's)
    assert parse_config(raw).reference.frequencies == (2.0, 3000.0)


@pytest.mark.parametrize("physical, fix", [
    # names = { a = "M" } reported a's value as the inertia M; { a = "F", c = "F" } dropped a's; a name for the input
    # parameter was ignored
    ({"gain": 10.0, "names": {"a": "M", "c": "Fc"}}, r"physical\.names = .*: 'M' names the inertia and a: each "
                                                     r"physical value needs a name of its own"),
    ({"gain": 10.0, "names": {"a": "F", "c": "F"}}, r"'F' names a and c: each physical value needs a name of its own"),
    ({"gain": 10.0, "names": {"b": "Kb"}}, r"physical\.names\.b = 'Kb': b is the input term's parameter, whose "
                                           r"physical value is the inertia \(gain / b\): name it with physical\.inertia"),
])
def test_physical_names_that_would_lose_a_value_are_refused(physical, fix):
    raw = example_raw("servo-benchmark")
    raw["physical"] = physical
    with pytest.raises(ConfigError, match=fix):
        parse_config(raw)
    raw["physical"] = {"gain": 10.0, "names": {"a": "Fv", "c": "G"}}
    assert parse_config(raw).physical.physical_names(("a", "b", "c", "beta"), parse_config(raw).plant.phi) == \
        ["M", "Fv", "G", "beta*M"]


@pytest.mark.parametrize("log, key, other", [
    # reference = "position": both read the position; only the controller check's mismatch hinted at it
    ({"reference": "position"}, "reference", 'position = "position", its default'),
    ({"position": "qm", "input": "qm"}, "position", 'input = "qm"'),
])
def test_one_column_for_two_of_the_loops_signals_is_refused(log, key, other):
    raw = example_raw("servo-benchmark")
    raw["log"] = log
    with pytest.raises(ConfigError, match=rf"log\.{key} = .*: the column .* is read for .* too \({re.escape(other)}\): "
                                          r"each of the loop's signals needs its own column"):
        parse_config(raw)
    raw["log"] = {"position": "qm", "reference": "qg", "true_position": "qm"}   # a true_* column may repeat one
    assert parse_config(raw).log.columns["true_position"] == "qm"


@pytest.mark.parametrize("kind", ["algebraic", "jacobi"])
@pytest.mark.parametrize("key, value", [("alpha", "abc"), ("alpha", 0.5), ("beta", float("nan")), ("N", -1),
                                        ("N", 1.5), ("delay", []), ("delay", -0.1), ("delay", "later"),
                                        ("delay", 0.5)])
def test_a_differentiator_value_that_cannot_be_right_is_refused_naming_the_key(kind, key, value):
    # the Jacobi keys were not read under another kind (alpha = "abc" with kind = "algebraic" loaded), and under
    # "jacobi" were refused only at the run, without the table's name
    raw = _mutate("identifier.differentiator", {"kind": kind, "window": 0.2, key: value})
    with pytest.raises(ConfigError, match=rf"identifier\.differentiator\.{key} = "):
        servoid.load_config(raw)
    good = {"alpha": 3, "beta": 1.5, "N": 2, "delay": 0.1}[key]
    cfg = servoid.load_config(_mutate("identifier.differentiator", {"kind": kind, "window": 0.2, key: good}))
    assert getattr(cfg.identifier.differentiator, key) == good


@pytest.mark.parametrize("method, key, value", [("proposed", "mu1", -1.0), ("proposed", "lam", float("nan")),
                                                ("rls", "r1", "abc"), ("kalman", "R", 0.0), ("batch-ls", "iterations", 0),
                                                ("normalized-gradient", "gamma", 2.5), ("matched", "kappa1", -1.0),
                                                ("proposed-corrected", "window", []), ("rmc", "substeps", 1.5)])
@pytest.mark.parametrize("run", ["proposed", "rls"])
def test_a_method_gain_that_cannot_be_right_is_refused_as_the_file_is_read(method, key, value, run):
    # the values of every method's table, the one run or not: they loaded and were refused only when that method ran
    raw = _mutate(f"identifier.{method}.{key}", value)
    raw["identifier"]["method"] = run
    with pytest.raises(ConfigError, match=rf"identifier\.{method}\.{key} = "):
        servoid.load_config(raw)


@pytest.mark.parametrize("key, value", [("amplitudes", [2.0]), ("frequencies", [1.0, 2.0]), ("offset", 0.5),
                                        ("value", 1.0)])
def test_a_preset_reference_refuses_the_keys_it_would_ignore(key, value):
    raw = _mutate("reference", {"kind": "preset", "name": "xd2", key: value})
    with pytest.raises(ConfigError, match=rf"reference\.{key} = .*kind = 'sines'"):
        servoid.load_config(raw)
    assert servoid.load_config(_mutate("reference", {"kind": "preset", "name": "xd2"})).reference is not None


@pytest.mark.parametrize("sim, key, fix", [
    ({"duration": 20.0, "sample_time": 10.0}, "duration", r"sample_time = 10 s: give a duration >= 30 s"),
    ({"duration": 5.0, "change_time": 7.5, "change_theta": [1.0, 1.0, 1.0, 1.0]}, "change_time",
     r"between 0 and simulation\.duration = 5 s"),
    ({"duration": 5.0, "change_time": -1.0, "change_theta": [1.0, 1.0, 1.0, 1.0]}, "change_time",
     r"between 0 and simulation\.duration = 5 s")])
def test_a_simulation_time_out_of_range_names_the_range(sim, key, fix):
    # "simulation.duration = 20.0: must cover at least 3 samples" named neither the sample time nor what to give
    with pytest.raises(ConfigError, match=rf"simulation\.{key} = .*{fix}"):
        servoid.load_config(_mutate("simulation", sim))
