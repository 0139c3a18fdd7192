"""Mutants of the shipped configurations and of a simulated log, as a systematic fuzz of the CLI found them: each
fails with a message that names the key (or the column and row), the value and the fix, or is read as it says."""

import re

import numpy as np
import pytest
from conftest import example_raw

import servoid
from servoid.io.config import parse_config


def _servo(duration: float = 2.0, **identifier):
    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = duration
    raw["identifier"].update({"uncertainty": "none", **identifier})
    return raw


@pytest.fixture(scope="module")
def servo_log():
    return servoid.simulate(parse_config(_servo()))


def test_theta0_far_off_names_the_divergence_not_the_warm_up(servo_log):
    # theta0 = [1e12, 43.5, 6.6, 0.25] for a damping of 0.35: the estimation system left the plant at its first
    # sample, and the run said the 2 s record was "shorter than the differentiator's warm-up" (a 0.7 s window)
    config = parse_config(_servo(theta0=[1e12, 43.5, 6.6, 0.25]))
    with pytest.raises(servoid.ServoidError) as exc:
        servoid.identify(servo_log, config, "proposed")
    msg = str(exc.value)
    assert "warm-up" not in msg
    assert "diverged" in msg and "before its first update" in msg and "identifier.theta0 = [1000000000000.0" in msg
    # the same start 50 % off the truth identifies
    assert servoid.identify(servo_log, parse_config(_servo()), "proposed").theta.size == 4


@pytest.mark.parametrize("section, key, value", [
    ("identifier", "theta0", [1e308, 43.5, 6.6, 0.25]),
    ("identifier", "theta0", [0.175, -1e308, 6.6, 0.25]),
    ("plant", "theta", [0.35, 87.0, 13.2, -1e308]),
    ("simulation", "change_theta", [0.35, 87.0, 1e200, 0.5]),
])
def test_parameter_beyond_double_precision_names_the_key(section, key, value):
    # theta0 = 1e308 overflowed the default prior P0 = 1e4 theta0^2 (numpy's RuntimeWarnings on stderr, then an
    # error about the differentiator's warm-up); plant.theta = -1e308 was identified with an overflow in its error %
    raw = _servo()
    raw[section][key] = value
    if key == "change_theta":
        raw["simulation"]["change_time"] = 1.0
    bad = next(v for v in value if abs(v) > 1e150)
    pattern = rf"{section}\.{key} = .*entry {re.escape(repr(bad))} is beyond \+/-1e\+150"
    with pytest.raises(servoid.ConfigError, match=pattern):
        parse_config(raw)
    # the largest value allowed is read as given
    raw[section][key] = [1e150 if abs(v) > 1e150 else v for v in value]
    assert 1e150 in parse_config(raw).raw[section][key]


@pytest.mark.parametrize("section, key, value", [
    ("controller", "kp", 10 ** 400),
    ("simulation", "duration", -10 ** 400),
    ("identifier.proposed", "mu1", 10 ** 400),
    ("identifier", "theta0", [0.175, 10 ** 400, 6.6, 0.25]),
    ("simulation", "substeps", 10 ** 400),
])
def test_integer_beyond_double_precision_names_the_key(section, key, value):
    # TOML reads any integer: kp = 1 and 400 zeros ended in "OverflowError: int too large to convert to float", a
    # traceback; substeps = 1e400 as an integer was accepted
    raw = _servo()
    node = raw
    for name in section.split("."):
        node = node[name]
    node[key] = value
    with pytest.raises(servoid.ConfigError, match=rf"{re.escape(section)}\.{key} = .*an integer of 401 digits"):
        parse_config(raw)


def test_integer_past_the_digit_limit_is_a_config_error(tmp_path):
    # tomllib's ValueError (Python's 4300-digit limit for int()) escaped load_config as a traceback
    path = tmp_path / "long.toml"
    path.write_text("[controller]\nkp = " + "9" * 5000 + "\n")
    with pytest.raises(servoid.ConfigError, match="an integer of more than 4300 digits"):
        servoid.load_config(path)
    with pytest.raises(servoid.ConfigError, match="an integer of more than 4300 digits"):
        servoid.load_config(path.read_text())


@pytest.mark.parametrize("section, value", [("simulation", 10 ** 18), ("simulation", 1001),
                                            ("identifier.proposed", 10 ** 18), ("identifier.rmc", 5000)])
def test_substeps_beyond_the_limit_names_the_key(section, value):
    # simulation.substeps = 1e18 (an integer) was accepted, and servoid simulate ran without end
    raw = _servo()
    node = raw
    for name in section.split("."):
        node = node.setdefault(name, {})
    node["substeps"] = value
    with pytest.raises(servoid.ConfigError, match=rf"{re.escape(section)}\.substeps = {value}: give a whole number "
                                                  "from 1 to 1000"):
        parse_config(raw)
    node["substeps"] = 1000
    assert parse_config(raw).raw[section.split(".")[0]]


@pytest.mark.parametrize("kind", ["algebraic", "jacobi"])
@pytest.mark.parametrize("window", [1e20, 1e308])
def test_window_beyond_any_record_names_the_key(servo_log, kind, window):
    # window = 1e308 ended in "OverflowError: cannot convert float infinity to integer", 1e20 in numba's TypingError
    raw = _servo()
    raw["identifier"]["differentiator"] = {"kind": kind, "window": window}
    with pytest.raises(servoid.ConfigError, match=rf"identifier\.differentiator\.window = {re.escape(repr(window))}: .* sample "
                                                  "intervals at sample_time = 0.001 s, longer than any record"):
        servoid.identify(servo_log, parse_config(raw), "proposed")


def _short_csv(tmp_path, rows: int = 50):
    t = [k * 0.001 for k in range(rows)]
    lines = ["t,position,reference,reference_velocity,input,true_acceleration"]
    lines += [f"{x!r},{0.001 * k!r},{0.0011 * k!r},1.1,{0.5 - 0.001 * k!r},45.7" for k, x in enumerate(t)]
    path = tmp_path / "short.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("key, value, column, becomes", [
    ("time_scale", 1e300, "true_acceleration", "0.0"),        # was Python's OverflowError (1e300 squared), a traceback
    ("time_scale", 1e-300, "true_acceleration", "inf"),       # was numpy's divide-by-zero warning, then the column's inf
    ("rate_time_scale", 1e-200, "true_acceleration", "inf"),
    ("position_scale", 1e-322, "position", "0.0"),
])
def test_log_scale_out_of_double_precision_names_the_key(tmp_path, recwarn, key, value, column, becomes):
    raw = _servo()
    raw["log"] = {key: value}
    with pytest.raises(servoid.ConfigError, match=rf"log\.{key} = {re.escape(repr(value))}: takes the column "
                                                  rf"'{column}' out of double precision \(data row \d+: .* becomes "
                                                  rf"{becomes}\)"):
        servoid.read_log(_short_csv(tmp_path), parse_config(raw))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    # units' factors read the file as before
    raw["log"] = {"position_scale": 0.017453292519943295, "input_scale": -1.0, "rate_time_scale": 0.001}
    log = servoid.read_log(_short_csv(tmp_path), parse_config(raw))
    assert log.position[1] == 0.001 * 0.017453292519943295 and log.input[0] == -0.5


def test_input_delay_not_shorter_than_the_record_names_the_key(tmp_path):
    # input_delay = 1000000 on 2001 samples made every input the first logged command: identify ran, warned only that
    # proposed does not read the key
    raw = _servo()
    raw["log"] = {"input_delay": 50}
    with pytest.raises(servoid.ConfigError, match=r"log\.input_delay = 50: is not shorter than the record \(50 "
                                                  "samples\\)"):
        servoid.read_log(_short_csv(tmp_path), parse_config(raw))
    raw["log"] = {"input_delay": 49}
    log = servoid.read_log(_short_csv(tmp_path), parse_config(raw))
    assert log.input[-1] == pytest.approx(0.5) and log.input[0] == pytest.approx(0.5)


@pytest.mark.parametrize("key, value", [("noise_std", 1e308), ("resolution", 1e200)])
def test_sensor_value_beyond_double_precision_names_the_key(servo_log, key, value):
    # [sensor] noise_std = 1e308 ended identify in "OverflowError: (34, 'Numerical result out of range')" (its variance)
    raw = _servo()
    raw["sensor"] = {key: value}
    with pytest.raises(servoid.ConfigError, match=rf"sensor\.{key} = {re.escape(repr(value))}: is beyond 1e\+150"):
        parse_config(raw)
    raw["sensor"] = {key: 1e150}
    assert getattr(parse_config(raw).sensor, key) == 1e150


def test_excitation_of_estimates_near_the_float_limit(recwarn):
    # identifier.proposed.mu3 = 1e-300 drove the servo benchmark's estimates to 1e299: the excitation test's
    # G * outer(d, d) overflowed and identify ended in numpy's "LinAlgError: Eigenvalues did not converge"
    from servoid.diagnostics import excitation

    rng = np.random.default_rng(7)
    phi = rng.normal(size=(3000, 4)) * np.array([1.0, 0.5, 2.0, 1.0])
    active = np.ones(3000, dtype=bool)
    names = ("a", "b", "c", "beta")
    theta = np.array([-1.6e299, 3.1e297, -2.6e298, 2.6e298])
    huge = excitation(phi, active, 0.001, names, theta=theta)
    # the weakest direction relative to the values does not depend on their common scale
    assert huge.record_weak == excitation(phi, active, 0.001, names, theta=theta * 1e-297).record_weak
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


@pytest.mark.parametrize("cell", ["1_0", "0.00_1", "1e1_0"])
def test_an_underscore_in_a_cell_is_not_read_as_a_digit_separator(tmp_path, cell):
    # Python's float reads "1_0" as 10: a log cell holding one was read so, silently (the file's other rows parse)
    path = _short_csv(tmp_path)
    lines = path.read_text().splitlines()
    cells = lines[7].split(",")
    cells[1] = cell
    lines[7] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(servoid.LogError, match=rf"column 'position', data row 6, file line 8: '{cell}' is not a number; "
                                               "an underscore is not a digit separator"):
        servoid.read_log(path, parse_config(_servo()))
    # the same table as a [reference] file: refused, naming the line
    ref = tmp_path / "ref.csv"
    ref.write_text("t,reference\n0,0\n0.5," + cell + "\n1,0.2\n")
    raw = _servo()
    raw["reference"] = {"kind": "table", "file": str(ref)}
    with pytest.raises(servoid.ConfigError, match=rf"line 3: '{cell}' is not a finite number"):
        parse_config(raw)


@pytest.mark.parametrize("section, key, value, name", [
    ("plant", "initial_state", [1e308, 0.0], "plant.initial_state"),
    ("identifier", "initial_state", [0.0, -1e200], "identifier.initial_state"),
    ("sensor", "phase", 1e308, "sensor.phase"),
])
def test_a_start_or_grid_offset_beyond_double_precision_names_the_key(section, key, value, name):
    # simulate said the closed loop diverged and to use gains that stabilise the plant
    raw = _servo()
    raw.setdefault(section, {})[key] = value
    with pytest.raises(servoid.ConfigError, match=rf"{re.escape(name)} = .*beyond \+/-1e\+150") as exc:
        servoid.simulate(parse_config(raw))
    assert "gains" not in str(exc.value) and "P0" not in str(exc.value)
    raw[section][key] = [0.1, 0.0] if key == "initial_state" else 0.5
    assert np.isfinite(servoid.simulate(parse_config(raw)).position).all()
