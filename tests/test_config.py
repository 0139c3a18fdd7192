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


@pytest.mark.parametrize("gain, value", [("mu3", 0.0), ("lam", 1.5), ("lam", 0.0), ("T", -1.0), ("P0", -1.0),
                                          ("P0", [1.0, 2.0]), ("colour", 1)])
def test_bad_identifier_gains(gain, value):
    raw = example_raw("servo-benchmark")
    raw["identifier"]["proposed"][gain] = value
    cfg = parse_config(raw)
    log = servoid.simulate(parse_config({**raw, "simulation": {"duration": 0.05, "sample_time": 1e-3}}))
    with pytest.raises(ConfigError, match=f"identifier.*{gain}"):
        servoid.identify(log, cfg)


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
