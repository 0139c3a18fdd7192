"""A user's machine that runs point-to-point moves, not sines: steps, trapezoids, dwells (a review)."""

import copy
import dataclasses

import numpy as np
import pytest

import servoid
import servoid.consistency as consistency
from servoid.consistency import log_checks, reference_velocity_check
from servoid.control.reference import SampledReference
from servoid.io.config import parse_config

STAGE = {
    "plant": {"parameters": ["a", "k", "b"], "regressor": ["-velocity", "-position", "input"],
              "theta": [5.0, 100.0, 50.0]},
    "controller": {"kp": 20.0, "kd": 0.5},
    "sensor": {"resolution": 1e-6, "seed": 1},
    "simulation": {"duration": 3.0, "sample_time": 0.001},
    "identifier": {"uncertainty": "sandwich"},
}


def stage(**changes):
    raw = copy.deepcopy(STAGE)
    for section, values in changes.items():
        raw[section].update(values)
    return parse_config(raw)


def trapezoid(t, start, dist, vmax, amax):
    """A trapezoidal move of ``dist`` from ``start`` s on: position and velocity."""
    ta = vmax / amax
    tc = dist / vmax - ta
    tau = np.clip(t - start, 0.0, 2 * ta + tc)
    v = np.where(tau < ta, amax * tau, np.where(tau < ta + tc, vmax, vmax - amax * (tau - ta - tc)))
    v = np.where((t - start > 0) & (t - start < 2 * ta + tc), v, 0.0)
    p = np.cumsum(v) * (t[1] - t[0])
    return p, v


def simulate_with(cfg, t, r, rv):
    return servoid.simulate(dataclasses.replace(cfg, reference=SampledReference(t, r, rv)))


@pytest.fixture(scope="module")
def steps():
    """Set-point steps in dwells, the set-point generator logging their velocity as 0 (the drive fed 0 forward)."""
    cfg = stage()
    t = np.arange(3001) * 1e-3
    r = np.where(t < 0.5, 0.0, 0.01) - np.where(t < 1.5, 0.0, 0.02)
    return cfg, simulate_with(cfg, t, r, np.zeros_like(t))


def test_a_step_reference_with_its_zero_velocity_column_is_not_warned(steps):
    # before: "the reference velocity ... is 0 times the derivative of the reference ... it is not the reference's
    # velocity", and the controller check then fed the derivative's spike forward: "the logged input does not follow
    # the configured [controller] ... rms mismatch 3.6e+02 %", on the configuration the record was simulated with
    cfg, log = steps
    warnings, details = log_checks(log, cfg)
    assert warnings == [] and details["controller"]["consistent"]
    msg, det = reference_velocity_check(log, cfg)
    assert msg is None and det["jumps"] == 2
    assert np.count_nonzero(consistency.reference_jumps(log.reference)) == 4


def test_a_dead_velocity_column_under_moves_and_steps_is_still_named(steps):
    cfg = stage()
    t = np.arange(3001) * 1e-3
    p, v = trapezoid(t, 0.2, 0.02, 0.05, 1.0)
    r = p + np.where(t < 2.0, 0.0, 0.005)               # a move, then a step in the dwell
    log = simulate_with(cfg, t, r, v)
    assert reference_velocity_check(log, cfg)[0] is None
    msg, det = reference_velocity_check(dataclasses.replace(log, reference_velocity=0.0 * log.reference_velocity), cfg)
    assert msg is not None and "0 times the derivative" in msg and det["jumps"] == 1
    # a trapezoid's changes grow gradually: no jump in it
    assert not consistency.reference_jumps(p).any()


TABLE_CONFIG = """
[plant]
parameters = ["a", "k", "b"]
regressor = ["-velocity", "-position", "input"]
theta = [5.0, 100.0, 50.0]
[controller]
kp = 20.0
kd = 0.5
[reference]
kind = "table"
file = "moves.csv"
{extra}
[sensor]
resolution = 1e-6
[simulation]
sample_time = 0.001
{sim}
"""


def write_table(tmp_path, extra="", sim="", rows=None):
    t = np.arange(1001) * 1e-3
    p, v = trapezoid(t, 0.1, 0.01, 0.05, 1.0)
    lines = ["# the job's moves", "t,reference,reference_velocity"]
    lines += rows if rows is not None else [f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(t, p, v)]
    (tmp_path / "moves.csv").write_text("\n".join(lines) + "\n")
    cfg = tmp_path / "stage.toml"
    cfg.write_text(TABLE_CONFIG.format(extra=extra, sim=sim))
    return cfg, t, p, v


def test_a_table_reference_drives_the_simulation(tmp_path):
    # before: [reference] knew only constant, sines and preset: a user's moves could not be simulated from a config
    path, t, p, v = write_table(tmp_path)
    cfg = servoid.load_config(path)
    assert cfg.simulation.duration == pytest.approx(1.0)     # the table's span where no duration is given
    log = servoid.simulate(cfg)
    want = simulate_with(cfg, t, p, v)
    assert len(log) == 1001
    np.testing.assert_array_equal(log.reference, p)
    np.testing.assert_array_equal(log.reference_velocity, v)
    np.testing.assert_array_equal(log.position, want.position)


@pytest.mark.parametrize("extra, sim, rows, key, words", [
    ('velocity = "speed"', "", None, "reference.velocity", "its columns are"),
    ("", "duration = 2.0", None, "simulation.duration", "ends at 1 s"),
    ("", "", ["0.0,0,0", "0.002,0,0", "0.001,0,0"], "reference.time", "line 5: the time 0.001 does not follow"),
    ("", "", ["0.0,0,0", "0.001,nan,0", "0.002,0,0"], "reference.position", "line 4: 'nan' is not a finite number"),
    ("", "", ["0.0,0", "0.001,0", "0.002,0"], "reference.velocity", "feeds the reference velocity forward"),
])
def test_a_bad_table_reference_names_its_key(tmp_path, extra, sim, rows, key, words):
    path, *_ = write_table(tmp_path, extra, sim, rows)
    if key == "reference.velocity" and rows is not None:
        (tmp_path / "moves.csv").write_text("t,reference\n" + "\n".join(rows) + "\n")
    with pytest.raises(servoid.errors.ConfigError) as exc:
        servoid.load_config(path)
    assert exc.value.key == key and words in str(exc.value)



@pytest.mark.parametrize("content", [
    "t,reference\n0.0,0\n0.001,0\n0.002,0\n".encode("utf-16"),      # a spreadsheet's "Unicode Text" export
    b"PK\x03\x04\x14\x00\x06\x00\x08\x00\x00\x00!\x00\xa3\xbf\xc1",   # a workbook given as the table
])
def test_a_table_that_is_not_utf8_csv_text_names_its_key(tmp_path, content):
    # it ended in Python's traceback, "UnicodeDecodeError: 'utf-8' codec can't decode byte 0xff in position 0"
    path, *_ = write_table(tmp_path)
    (tmp_path / "moves.csv").write_bytes(content)
    with pytest.raises(servoid.errors.ConfigError) as exc:
        servoid.load_config(path)
    assert exc.value.key == "reference.file" and "is not UTF-8 CSV text" in str(exc.value)
    assert 'save the table as "CSV UTF-8"' in str(exc.value)

def test_an_infinite_velocity_at_a_step_says_what_to_write(steps):
    # a logger that writes a step's velocity as the derivative it is: before, only "repair those samples"
    _, log = steps
    rv = np.array(log.reference_velocity)
    jumps = np.flatnonzero(np.diff(log.reference)) + 1
    rv[jumps] = np.sign(np.diff(log.reference)[jumps - 1]) * np.inf
    with pytest.raises(servoid.errors.LogError) as exc:
        servoid.Log(t=log.t, position=log.position, reference=log.reference, reference_velocity=rv, input=log.input)
    assert "the reference jumps at those rows (a step)" in str(exc.value) and "0 at a step" in str(exc.value)
    # a non-finite velocity elsewhere keeps the plain message
    rv = np.array(log.reference_velocity)
    rv[7] = np.inf
    with pytest.raises(servoid.errors.LogError) as exc:
        servoid.Log(t=log.t, position=log.position, reference=log.reference, reference_velocity=rv, input=log.input)
    assert "jumps" not in str(exc.value) and "repair those samples" in str(exc.value)


def test_a_step_in_a_table_is_two_rows_at_one_time(tmp_path):
    rows = ["0.0,0.0,0.0", "0.5,0.0,0.0", "0.5,0.01,0.0", "1.0,0.01,0.0"]
    path, *_ = write_table(tmp_path, rows=rows)
    log = servoid.simulate(servoid.load_config(path))
    assert np.all(log.reference[:500] == 0.0) and np.all(log.reference[500:] == 0.01)
    (tmp_path / "moves.csv").write_text("t,reference,reference_velocity\n" + "\n".join(rows[:3] + ["0.5,0.02,0"] + rows[3:]) + "\n")
    with pytest.raises(servoid.errors.ConfigError, match="line 5: the time 0.5 does not follow 0.5"):
        servoid.load_config(path)


def test_a_set_point_on_the_encoder_grid_with_its_profile_velocity_is_not_warned():
    # a drive's set point in counts: a staircase whose difference is spikes; before, "0.13 times the derivative of the
    # reference ... not the reference's velocity" and a controller warning proposing kd = 0.004
    cfg = parse_config({
        "plant": {"parameters": ["a", "g", "c", "b"], "regressor": ["-velocity", "-sin(position)", "1", "input"],
                  "theta": [1.0, 20.0, 2.0, 8.0]},
        "controller": {"kp": 30.0, "kd": 2.0}, "sensor": {"encoder_ppr": 4096},
        "simulation": {"duration": 3.0, "sample_time": 0.001}, "identifier": {"uncertainty": "sandwich"}})
    t = np.arange(3001) * 1e-3
    p, v = trapezoid(t, 0.2, 0.2, 0.1, 1.0)
    q = 2 * np.pi / 4096
    log = simulate_with(cfg, t, q * np.round(p / q), v)
    warnings, details = log_checks(log, cfg)
    assert warnings == [] and details["reference_velocity"]["grid"] == pytest.approx(q)
    assert details["controller"]["consistent"]
    # a column at half the profile's (or a forgotten rate_time_scale) is still named, with its true ratio
    for f, words in ((0.5, "is 0.50"), (1000.0, "is 100")):
        msg, det = reference_velocity_check(dataclasses.replace(log, reference_velocity=f * v), cfg)
        assert msg is not None and words in msg and det["ratio"] == pytest.approx(f, rel=1e-2)


@pytest.mark.parametrize("scale, words", [(180 / np.pi, "57.3 times the rate of its position (its integral between "
                                                        "rows against the position's change); it looks in deg/s"),
                                          (-1.0, "-1 times the rate of its position (its integral between rows "
                                                 "against the position's change); it looks of the opposite sign"),
                                          (10.0, "10 times the rate of its position")])
def test_a_table_velocity_in_another_unit_is_refused(tmp_path, scale, words):
    # the profile's velocity in deg/s beside its position in rad: the law fed it forward 57.3 times too large, and
    # simulate wrote the loop without a word
    t = np.arange(1001) * 1e-3
    p, v = trapezoid(t, 0.1, 0.01, 0.05, 1.0)
    rows = [f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(t, p, scale * v)]
    path, *_ = write_table(tmp_path, rows=rows)
    with pytest.raises(servoid.errors.ConfigError) as exc:
        servoid.load_config(path)
    assert exc.value.key == "reference.velocity" and words in str(exc.value), str(exc.value)
    # the same table's velocity in rad/s, and a sparse table of the profile's corners (and a step), load
    write_table(tmp_path, rows=[f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(t, p, v)])
    servoid.load_config(path)
    corners = ["0.0,0.0,0.0", "0.2,0.0,0.0", "0.4,0.05,0.5", "0.6,0.15,0.5", "0.8,0.2,0.0", "0.8,0.25,0.0", "1.0,0.25,0.0"]
    write_table(tmp_path, rows=corners)
    servoid.load_config(path)
