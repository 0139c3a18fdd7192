"""The EMPS example end to end: log reading, IDIM-LS replication, validation, export."""

import json

import numpy as np
import pytest

import servoid
from servoid.cli import main
from servoid.export import to_control, to_json_dict
from servoid.io.readers import read_log
from servoid.validation import validate
from conftest import slow_without_jit

PUBLISHED = {"M": (95.1089, 0.1085), "Fv": (203.5034, 1.1460), "Fc": (20.3935, 0.1012), "offset": (-3.1648, 0.0444)}


@pytest.fixture(scope="module")
def emps():
    cfg = servoid.load_config(servoid.example_path("emps"))
    return cfg, read_log(cfg.log.path, cfg.log)


@pytest.fixture(scope="module")
def idim(emps):
    cfg, log = emps
    return servoid.identify(log, cfg, "batch-ls")


def test_emps_log_is_read_with_its_mapping(emps):
    cfg, log = emps
    assert len(log) == 24841 and log.sample_time == pytest.approx(1e-3, rel=1e-9)
    assert log.reference_velocity is None and np.max(np.abs(log.input)) <= 10.0


def test_idim_ls_through_the_generic_pipeline_matches_every_printed_digit(idim):
    for name, (value, std) in PUBLISHED.items():
        assert round(idim.physical[name], 4) == value, name
        assert round(idim.physical_std[name], 4) == std, name
    assert round(idim.settings["relative_error_percent"], 4) == 4.0834
    assert round(idim.settings["condition_number"], 2) == 25.99


def test_model_and_physical_parameters_agree(idim, emps):
    cfg, _ = emps
    a, b, c2, beta = idim.theta
    M = cfg.physical.gain / b
    assert M == pytest.approx(idim.physical["M"], rel=1e-12)
    assert a * M == pytest.approx(idim.physical["Fv"], rel=1e-12)
    assert c2 * M == pytest.approx(idim.physical["Fc"], rel=1e-12)
    assert -beta * M == pytest.approx(idim.physical["offset"], rel=1e-12)


@slow_without_jit
def test_validation_by_resimulation_of_the_idim_parameters(emps, idim):
    """Published: about 0.014 % / 0.23 % / 8.6 % / 5.8 % (position, velocity, acceleration, force)."""
    cfg, log = emps
    v = validate(log, cfg, dict(zip(cfg.plant.parameters, idim.theta)))
    e = v.errors_percent
    assert e["position"] < 0.014 and e["velocity"] < 0.23 and e["acceleration"] < 8.6 and e["force"] < 5.8


def test_the_study_runs_rls_in_its_own_reading_which_reaches_the_reference(emps, idim):
    """RLS on EMPS is the method's own reading, the state-variable filter: the example set ``filter = "none"``
    when the filtered regression took sign() at the filter's lagging velocity; its friction terms read the
    differentiator's velocity since, and that reading comes within 1 % of IDIM-LS on M, Fv, Fc and within
    2.5 % on the offset (the differentiator's signals: offset -4.3 %)."""
    from servoid.estimators.rls import RLSConfig

    cfg, log = emps
    assert cfg.identifier.gains["rls"].get("filter", RLSConfig.filter) == RLSConfig.filter
    res = servoid.identify(log, cfg, "rls")
    dev = {n: (res.physical[n] - idim.physical[n]) / abs(idim.physical[n]) for n in PUBLISHED}
    assert all(abs(dev[n]) < 0.01 for n in ("M", "Fv", "Fc")) and abs(dev["offset"]) < 0.025, dev


def test_the_published_forms_weights_are_the_rule_from_theta0_not_fitted_on_the_record(emps):
    """docs/emps.md: the proposed method's weights are servoid's rule applied to theta0 (without the damping
    floor), mu1/mu3 = 9 b0 kp and mu2/mu3 = 5 (a0 + b0 kd), not values fitted on EMPS."""
    cfg, _ = emps
    a0, b0, _, _ = cfg.identifier.theta0
    g = cfg.identifier.gains["proposed"]
    assert g["mu1"] / g["mu3"] == pytest.approx(9 * b0 * cfg.controller.kp, rel=1e-4)
    assert g["mu2"] / g["mu3"] == pytest.approx(5 * (a0 + b0 * cfg.controller.kd), rel=1e-4)


@slow_without_jit
def test_the_resimulation_barely_separates_the_published_form_from_idim_ls(emps, idim):
    """docs/emps.md: the published form's parameters (Fv several % off IDIM-LS) re-simulate with a force error
    within 0.1 point of IDIM-LS's, so the validation table does not rank the parameter sets."""
    cfg, log = emps
    res = servoid.identify(log, cfg, "proposed")
    assert abs(res.physical["Fv"] / idim.physical["Fv"] - 1) > 0.05
    force = [validate(log, cfg, dict(zip(cfg.plant.parameters, r.theta))).errors_percent["force"] for r in (idim, res)]
    assert abs(force[1] - force[0]) < 0.1, force


@slow_without_jit
def test_on_a_twin_the_published_form_converges_within_seconds_and_matched_does_not_reach_1_percent(emps, idim):
    """docs/emps.md: on a twin of the record (the IDIM-LS model in the same loop, the encoder's quantization)
    the published form is within 1 % of a, b, c2 after about 3.5 s, while the matched variant ends with a
    more than 1 % off, so its closeness to IDIM-LS on the record is no sign that it is exact there."""
    from servoid.experiments.metrics import time_to_band
    from servoid.simulation.twins import simulate_twins

    cfg, log = emps
    theta = np.array(idim.theta)
    twin = simulate_twins(log, cfg, theta, 1, seed=1)[0]
    res = servoid.identify(twin, cfg, "proposed")
    t1 = time_to_band(res.t[::10], res.history.theta[::10], theta, 0.01)
    assert np.all(t1[:3] < 4.0), t1
    matched = servoid.identify(twin, cfg, "matched")
    assert abs(matched.theta[0] / theta[0] - 1) > 0.01, matched.theta


def test_on_a_twin_the_smallest_acceleration_error_is_at_0_03_s_not_the_examples_window(emps, idim):
    """docs/emps.md: the example's 0.02 s window was chosen on the record; on a twin the resetting estimators'
    acceleration error is smallest at 0.03 s (about 7 % rms against 12 % at 0.02 s)."""
    from servoid.derivatives.compare import compare_differentiators
    from servoid.simulation.twins import simulate_twins

    cfg, log = emps
    twin = simulate_twins(log, cfg, np.array(idim.theta), 1, seed=1)[0]
    windows = (0.012, 0.02, 0.03, 0.05)
    table = compare_differentiators(twin, [{"kind": "algebraic", "window": w} for w in windows], settle=1.0)
    a_rms = dict(zip(windows, (row[table.columns.index("a rms %")] for row in table.rows)))
    assert min(a_rms, key=a_rms.get) == 0.03 and a_rms[0.02] > 1.4 * a_rms[0.03], a_rms
    assert cfg.identifier.differentiator.window == pytest.approx(0.02)


def test_validate_rejects_bad_parameters(emps):
    cfg, log = emps
    with pytest.raises(servoid.ServoidError, match="missing"):
        validate(log, cfg, {"a": 1.0})
    with pytest.raises(servoid.ServoidError, match="finite"):
        validate(log, cfg, [np.nan, 1.0, 1.0, 1.0])


@slow_without_jit
def test_cli_identify_and_validate_the_example(tmp_path, capsys):
    out = tmp_path / "ls.json"
    assert main(["identify", "--example", "emps", "--method", "batch-ls", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert round(data["physical"]["M"], 4) == 95.1089 and data["config"]["physical"]["gain"] > 35
    assert "servoid_version" in data and round(data["physical_std"]["M"], 4) == 0.1085
    assert main(["validate", "--example", "emps", "--parameters", str(out)]) == 0
    assert "position" in capsys.readouterr().out


def test_export_to_python_control(idim, emps):
    control = pytest.importorskip("control")
    cfg, _ = emps
    sys = to_control(dict(zip(cfg.plant.parameters, idim.theta)), cfg)
    assert isinstance(sys, control.NonlinearIOSystem) and sys.nstates == 2
    dx = sys._rhs(0.0, np.array([0.0, 0.1]), np.array([1.0]))
    a, b, c2, beta = idim.theta
    assert dx[1] == pytest.approx(-a * 0.1 - c2 + beta + b, rel=1e-12)
    assert to_json_dict(idim, cfg)["model"]["regressor"][1] == "input"


def test_to_control_takes_what_validate_takes_and_refuses_what_it_refuses(idim, emps):
    """to_control read {name: value} for the plant's names and ignored the rest: another plant's result with one more
    parameter (a name the plant has not) gave a system without it, a null (a diverged estimate in identify --json)
    failed in float(None); an identification result was not taken.  It reads the parameters as validate does."""
    control = pytest.importorskip("control")
    cfg, _ = emps
    values = dict(zip(cfg.plant.parameters, idim.theta))
    with pytest.raises(servoid.ServoidError, match=r"\['k'\] is not a parameter of the config's plant"):
        to_control(dict(values, k=3.0), cfg)
    with pytest.raises(servoid.ServoidError, match=r"parameters: a = null is not finite .*diverged"):
        to_control(dict(values, a=None), cfg)
    x, u = np.array([0.0, 0.1]), np.array([1.0])
    want = to_control(values, cfg)._rhs(0.0, x, u)
    for given in (idim, list(idim.theta)):
        sys = to_control(given, cfg)
        assert isinstance(sys, control.NonlinearIOSystem)
        np.testing.assert_array_equal(sys._rhs(0.0, x, u), want)
