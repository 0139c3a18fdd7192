"""Validation by re-simulation: the verdict against what an exact model shows."""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest

import servoid
from servoid.io.config import parse_config
from servoid.validation import validate

# a servo with gravity, 6 s at 1 kHz; the drive differentiates a 4096-count encoder, so the command jumps at
# every count and the input's plain relative error is large even for the true parameters.  The plant starts a
# third of a count off the grid: the re-simulation, which starts at the logged position, counts at other instants
RAW = {
    "plant": {"parameters": ["a", "b", "c", "beta"], "regressor": ["-velocity", "input", "-sin(position)", "1"],
              "theta": [1.0, 40.0, 10.0, 0.8], "initial_state": [0.33 * 2 * np.pi / 4096, 0.0]},
    "controller": {"kp": 2.0, "kd": 0.3, "reference_velocity": True, "velocity_source": "difference"},
    "reference": {"kind": "sines", "amplitudes": [0.6, 0.4], "frequencies": [1.3, 4.1]},
    "sensor": {"encoder_ppr": 4096, "seed": 3},
    "simulation": {"duration": 6.0, "sample_time": 0.001},
    "identifier": {"theta0": [0.7, 50.0, 8.0, 1.0]},
}


@pytest.fixture(scope="module")
def record():
    cfg = parse_config(copy.deepcopy(RAW))
    return cfg, servoid.simulate(cfg)


def test_the_true_parameters_pass_although_the_inputs_plain_error_is_large(record):
    cfg, log = record
    v = validate(log, cfg, dict(zip(cfg.plant.parameters, cfg.plant.theta)))
    assert v.errors_percent["input"] > 10.0            # the command's jumps at each count
    assert v.warnings == []
    assert v.filtered_percent["input"] < 2.0 + 2.0 * v.twin_percent["input"]
    assert "within what an exact model shows" in v.table()
    d = v.to_dict()
    assert set(d["filtered_percent"]) == set(d["twin_percent"]) == set(d["errors_percent"])


@pytest.mark.parametrize("seed", [0, 3, 9])
def test_the_true_parameters_pass_on_a_noisy_record_whatever_its_noise_stream(seed):
    """A noisy sensor, the record drawn from default_rng(seed): the true parameters explain it.  Twin 0's noise was
    default_rng([3, 0]), the stream default_rng(3) itself: on the record drawn with the configuration's seed the twins'
    reference measured only the start offset, and the true parameters "did not explain" it (a user's review)."""
    raw = copy.deepcopy(RAW)
    raw["sensor"]["noise_std"] = 2 * np.pi / 4096
    cfg = parse_config(raw)
    log = servoid.simulate(cfg, rng=np.random.default_rng(seed))
    v = validate(log, cfg, dict(zip(cfg.plant.parameters, cfg.plant.theta)))
    assert v.warnings == [], v.warnings


def test_a_gain_ten_percent_off_is_named_on_the_input(record):
    cfg, log = record
    theta = np.array(cfg.plant.theta) * np.array([1.0, 1.1, 1.0, 1.0])
    v = validate(log, cfg, theta)
    assert any(w.startswith("the log's input is") for w in v.warnings), v.warnings
    assert not any("acceleration" in w for w in v.warnings)      # not a verdict signal


def test_an_input_logged_with_the_wrong_sign_is_named(record):
    cfg, log = record
    flipped = dataclasses.replace(log, input=-np.asarray(log.input))
    v = validate(flipped, cfg, dict(zip(cfg.plant.parameters, cfg.plant.theta)))
    assert any(w.startswith("the log's input is") for w in v.warnings), v.warnings
    assert v.filtered_percent["input"] == pytest.approx(200.0, rel=0.02)


def test_a_log_of_other_gains_is_named_with_the_gains_it_fits():
    """A log recorded with other PD gains than the configuration's: the warnings said "the model, the parameters or
    the configured loop do not explain the log" without telling which; the record's check of the controller (as
    identify runs it) names the gains the log fits, first, and no missing term is made up for the wrong loop."""
    raw = copy.deepcopy(RAW)
    raw["controller"].update(kp=3.0, kd=0.5)
    log = servoid.simulate(parse_config(raw))
    cfg = parse_config(copy.deepcopy(RAW))
    v = validate(log, cfg, dict(zip(cfg.plant.parameters, cfg.plant.theta)))
    assert "kp = 3, kd = 0.5" in v.warnings[0], v.warnings
    assert any(w.startswith("the log's") for w in v.warnings[1:]), v.warnings
    assert not any("missing a term" in w for w in v.warnings)


def _coulomb_raw():
    raw = copy.deepcopy(RAW)
    raw["plant"]["regressor"] = RAW["plant"]["regressor"] + ["-tanh(40*velocity)"]
    raw["plant"]["parameters"] = RAW["plant"]["parameters"] + ["fc"]
    raw["plant"]["theta"] = RAW["plant"]["theta"] + [3.0]
    raw["identifier"]["theta0"] = RAW["identifier"]["theta0"] + [1.0]
    return raw


@pytest.mark.parametrize("factors", [[1.0, 1.25, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0, 1e-4], [2.0, 0.8, 1.2, 1.0, 0.5]])
def test_parameters_that_are_off_are_not_told_a_missing_term(factors):
    """The model has every term of the plant, the parameters are off (b 25 %, fc near 0, another plant's): the signals
    are warned, and no term is named as missing.  The lack-of-fit test ran at the parameters under validation, whose
    model velocity and replay are another plant's: it named a cogging term ("sin(145*position)") for a correct model."""
    cfg = parse_config(_coulomb_raw())
    log = servoid.simulate(cfg)
    v = validate(log, cfg, np.array(cfg.plant.theta) * np.array(factors))
    assert v.unexplained, v.warnings
    assert not any("missing a term" in w for w in v.warnings), v.warnings


def test_a_model_without_the_plants_coulomb_friction_is_told_the_term_it_lacks():
    """The plant has Coulomb friction, the model has not: validate said the log is not explained, not why; the
    lack-of-fit test at the parameters under validation names a friction term."""
    raw = _coulomb_raw()
    log = servoid.simulate(parse_config(raw))
    cfg = parse_config(copy.deepcopy(RAW))
    v = validate(log, cfg, dict(zip(cfg.plant.parameters, cfg.plant.theta)))
    assert any(w.startswith("the log's") for w in v.warnings), v.warnings
    missing = [w for w in v.warnings if "missing a term" in w]
    assert len(missing) == 1 and "tanh(" in missing[0] and "velocity)" in missing[0], v.warnings
    # the model that has the term passes on the same log
    full = parse_config(raw)
    assert validate(log, full, dict(zip(full.plant.parameters, full.plant.theta))).warnings == []


def test_a_diverged_estimate_written_as_null_is_told_as_a_divergence(record, tmp_path):
    """identify --json writes a NaN or inf estimate as null (strict JSON); validate read it back as "a = None is not a
    number", and its message for a diverged identification was never reached from a file."""
    from servoid.atomic import atomic_write_json

    cfg, log = record
    values = dict(zip(cfg.plant.parameters, cfg.plant.theta), a=float("nan"))
    path = tmp_path / "r.json"
    atomic_write_json(path, {"parameters": values})             # how identify --json writes it
    assert '"a": null' in path.read_text()
    with pytest.raises(servoid.ServoidError, match=r"parameters: a = null is not finite .*diverged"):
        validate(log, cfg, json.loads(path.read_text())["parameters"])
    with pytest.raises(servoid.ServoidError, match=r"parameters: a = nan is not finite"):
        validate(log, cfg, values)


def test_the_verdict_is_in_the_json_and_on_the_figure_not_only_in_the_table(record):
    """validate --json held the errors and the warnings, not whether the model is good (a script had to know that no
    warning means explained); the figure held neither.  Both carry the table's verdict now."""
    cfg, log = record
    good = validate(log, cfg, dict(zip(cfg.plant.parameters, cfg.plant.theta)))
    bad = validate(log, cfg, np.array(cfg.plant.theta) * np.array([1.0, 1.1, 1.0, 1.0]))
    assert good.to_dict()["explained"] is True and good.to_dict()["unexplained"] == []
    d = bad.to_dict()
    assert d["explained"] is False and "input" in d["unexplained"] and "position" not in d["unexplained"]
    assert d["verdict"].startswith("not explained: the log's input")
    assert f"verdict: {d['verdict']}" in bad.table() and good.verdict() in good.table()
    assert json.loads(json.dumps(d)) == d                  # plain values
    for v in (good, bad):
        title = v.plot()._suptitle.get_text().replace("\n", " ")
        assert v.verdict() in title, title


def test_validate_help_says_what_its_json_holds(record, capsys):
    """``--json`` was "write the validation errors as JSON": the file holds the verdict and the warnings too."""
    from servoid.cli import main

    cfg, log = record
    keys = validate(log, cfg, dict(zip(cfg.plant.parameters, cfg.plant.theta))).to_dict()
    with pytest.raises(SystemExit):
        main(["validate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    line = text.rsplit("--json JSON", 1)[1].split("--plot", 1)[0]          # the option's line, not the usage
    for key in ("explained", "verdict", "unexplained"):
        assert key in keys and key in line, line
    assert "warnings" in line and "errors" in line
