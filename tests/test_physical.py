"""``[physical]``: the physical parameters' standard deviations from the model parameters' (delta method)."""

import math

import numpy as np
import pytest

from servoid.estimators.batch import BATCH_DERIVATIVES
from servoid.models.physical import PhysicalMap
from servoid.models.terms import Regressor

EMPS = Regressor.parse(["-velocity", "input", "-sign(velocity)", "1"])
NAMES = ("a", "b", "c2", "beta")
PM = PhysicalMap(gain=35.15065188248547, inertia="M", names={"a": "Fv", "c2": "Fc", "beta": "offset"})
# servoid identify --example emps (proposed), 2026-12-24
THETA = np.array([2.28325, 0.370094, 0.205855, 0.0367039])
STD = np.array([0.008318, 8.895e-05, 0.0005309, 4.689e-05])


def test_emps_physical_std_is_the_hand_delta_method():
    """M = g / b: rel std s_b / b; Fv = a M: rel sqrt((s_a/a)^2 + (s_b/b)^2), ... (independent errors)."""
    got = PM.to_physical_std(THETA, STD, NAMES, EMPS)
    rb = STD[1] / THETA[1]
    M = PM.gain / THETA[1]
    hand = {"M": M * rb}
    for i, name in ((0, "Fv"), (2, "Fc"), (3, "offset")):
        hand[name] = abs(THETA[i] * M) * math.hypot(STD[i] / THETA[i], rb)
    assert list(got) == ["M", "Fv", "Fc", "offset"]
    for k in hand:
        assert math.isclose(got[k], hand[k], rel_tol=1e-9), (k, got[k], hand[k])
    assert math.isclose(got["M"], 0.02283, rel_tol=1e-3) and math.isclose(got["Fv"], 0.7918, rel_tol=1e-3)


def test_physical_std_with_a_covariance_matches_sampling():
    """With the covariance (a and b correlated) the delta method is the spread of mapped samples."""
    rng = np.random.default_rng(3)
    corr = np.array([[1, 0.8, 0, 0], [0.8, 1, -0.5, 0], [0, -0.5, 1, 0], [0, 0, 0, 1]])
    cov = corr * np.outer(STD, STD)
    got = PM.to_physical_std(THETA, None, NAMES, EMPS, cov=cov)
    draws = rng.multivariate_normal(THETA, cov, size=40000)
    mapped = np.array([list(PM.to_physical(d, NAMES, EMPS).values()) for d in draws])
    for k, s in zip(got, mapped.std(axis=0)):
        assert math.isclose(got[k], s, rel_tol=0.03), (k, got[k], s)


def test_physical_std_is_infinite_or_nan_where_the_input_std_is():
    got = PM.to_physical_std(THETA, [np.inf, STD[1], np.nan, STD[3]], NAMES, EMPS)
    assert got["Fv"] == math.inf and math.isnan(got["Fc"]) and math.isfinite(got["M"]) and math.isfinite(got["offset"])
    got = PM.to_physical_std(THETA, [STD[0], np.inf, STD[2], STD[3]], NAMES, EMPS)
    assert all(v == math.inf for v in got.values())


def test_twin_covariance_has_the_twin_std_on_its_diagonal():
    from servoid.assessment import twin_covariance, twin_std

    d = np.random.default_rng(5).normal(size=(5, 4)) * [1.0, 2.0, 0.5, 3.0]
    d[:, 1] += 0.9 * d[:, 0]
    C = twin_covariance(d, 4)
    np.testing.assert_allclose(np.sqrt(np.diag(C)), twin_std(d, 4), rtol=1e-12)
    np.testing.assert_allclose(C, C.T)
    assert np.all(np.linalg.eigvalsh(C) > -1e-12) and C[0, 1] > 0
    d[2, 3] = np.inf
    assert np.all(np.isinf(twin_covariance(d, 4)))


def test_identify_gives_the_physical_parameters_their_std():
    """Every method with ``[physical]`` reports the physical parameters' std (only the force-form batch LS did; the
    table printed the others' values bare), by the delta method with the assessment's covariance where the twins
    give one."""
    import servoid
    from conftest import example_raw

    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = 8.0
    raw["physical"] = {"gain": 2.0, "inertia": "J", "names": {"a": "Fv", "c": "mgl", "beta": "offset"}}
    cfg = servoid.load_config(raw)
    log = servoid.simulate(cfg)
    res = servoid.identify(log, cfg, "rls")
    assert set(res.physical_std) == set(res.physical) == {"J", "Fv", "mgl", "offset"}
    # without twins (the sandwich) no covariance: independent errors
    want = cfg.physical.to_physical_std(res.theta, res.std, cfg.plant.parameters, cfg.plant.phi)
    for k, v in res.physical_std.items():
        assert math.isfinite(v) and v > 0
        if res.settings["assessment"]["uncertainty"] != "twins":
            assert math.isclose(v, want[k], rel_tol=1e-12)
    assert "(std " in res.table()


def test_the_force_form_batch_ls_gives_the_model_parameters_their_std():
    """IDIM-LS estimates the physical parameters; the model parameters it reports had no std (None, and no std key
    in --json).  b = gain / M: its std is b s_M / M; every std is the delta method through to_model."""
    import servoid

    cfg = servoid.load_config(servoid.example_path("emps"))
    res = servoid.identify(servoid.read_log(cfg.log.path, cfg), cfg, "batch-ls")
    assert res.std is not None and np.all(np.isfinite(res.std)) and np.all(res.std > 0)
    M, sM = res.physical["M"], res.physical_std["M"]
    b = list(res.parameters).index("b")
    assert math.isclose(res.std[b], res.theta[b] * sM / M, rel_tol=1e-5)
    i = list(res.parameters).index("a")
    # a = Fv / M: at least the larger of the two relative std (they are correlated, so not their root sum of squares)
    assert res.std[i] / res.theta[i] >= 0.5 * max(res.physical_std["Fv"] / res.physical["Fv"], sM / M)


@pytest.mark.parametrize("derivatives", BATCH_DERIVATIVES)
def test_every_batch_ls_source_reports_the_physical_parameters(derivatives):
    """``[identifier.batch-ls] derivatives = "source"`` reported neither ``physical`` nor ``physical_std`` (the
    other sources did): the same map of the same estimates, whichever source made them."""
    import servoid
    from conftest import example_raw

    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = 4.0
    raw["physical"] = {"gain": 2.0, "inertia": "J", "names": {"a": "Fv", "c": "mgl", "beta": "offset"}}
    raw["identifier"]["batch-ls"] = {"derivatives": derivatives}
    cfg = servoid.load_config(raw)
    res = servoid.identify(servoid.simulate(cfg), cfg, "batch-ls")
    assert res.physical == cfg.physical.to_physical(res.theta, cfg.plant.parameters, cfg.plant.phi)
    assert set(res.physical_std) == {"J", "Fv", "mgl", "offset"}
    assert all(math.isfinite(v) and v > 0 for v in res.physical_std.values())
    assert math.isclose(res.physical["J"], 2.0 / 87.0, rel_tol=0.05)


# a pendulum arm J x'' = K u - b x' - Fc tanh(50 x') - m g l sin(x) with J = 0.02, K = 0.1: theta = P / J
ARM = Regressor.parse(["-velocity", "-tanh(50*velocity)", "-sin(position)", "input"])
ARM_NAMES = ("a", "fc", "g", "k")
ARM_THETA = np.array([0.25, 2.5, 15.0, 5.0])


def test_a_known_inertia_gives_the_gain_and_the_forces():
    """``[physical] inertia_value``: a user who knows J (CAD, a datasheet) and not the drive gain had no way to the
    physical values (``gain`` was required); K = J theta_k, P_i = J theta_i, each linear in one parameter, so the
    delta method is the sampled spread exactly."""
    pm = PhysicalMap(inertia="J", names={"k": "K", "a": "b", "fc": "Fc", "g": "mgl"}, inertia_value=0.02)
    got = pm.to_physical(ARM_THETA, ARM_NAMES, ARM)
    want = {"K": 0.1, "b": 0.005, "Fc": 0.05, "mgl": 0.3}
    assert list(got) == list(want) == pm.physical_names(ARM_NAMES, ARM)
    assert all(math.isclose(got[k], want[k], rel_tol=1e-12) for k in want)
    # the gain's map gives the same values where the gain is the known one
    both = PhysicalMap(gain=0.1, inertia="J", names={"a": "b", "fc": "Fc", "g": "mgl"}).to_physical(ARM_THETA, ARM_NAMES, ARM)
    assert math.isclose(both["J"], 0.02) and all(math.isclose(both[k], want[k]) for k in ("b", "Fc", "mgl"))
    np.testing.assert_allclose(pm.to_model(np.array(list(got.values())), ARM), ARM_THETA, rtol=1e-12)
    rng = np.random.default_rng(11)
    s = np.array([0.01, 0.05, 0.2, 0.03])
    cov = np.array([[1, 0.6, 0, 0.7], [0.6, 1, 0, 0], [0, 0, 1, -0.4], [0.7, 0, -0.4, 1]]) * np.outer(s, s)
    std = pm.to_physical_std(ARM_THETA, None, ARM_NAMES, ARM, cov=cov)
    draws = rng.multivariate_normal(ARM_THETA, cov, size=20000)
    mapped = np.array([list(pm.to_physical(d, ARM_NAMES, ARM).values()) for d in draws])
    for k, v in zip(std, mapped.std(axis=0)):
        assert math.isclose(std[k], v, rel_tol=0.03), (k, std[k], v)
    assert math.isclose(std["K"], 0.02 * s[3], rel_tol=1e-12)


@pytest.mark.parametrize("section, key", [
    ({"inertia": "J"}, "physical.gain is missing"),
    ({}, "physical.gain is missing"),          # an empty [physical] gave no physical values and no word
    ({"gain": 0.1, "inertia_value": 0.02}, "exactly one of them"),
    ({"inertia_value": 0.0}, "physical.inertia_value = 0.0: give the inertia"),
    ({"inertia_value": 0.02, "inertia": "J", "names": {"b": "J"}}, "'J' names the inertia and b (the gain)"),
])
def test_physical_wants_the_gain_or_the_inertia(section, key):
    import servoid
    from conftest import example_raw

    from servoid.errors import ConfigError

    raw = example_raw("servo-benchmark")
    raw["physical"] = section
    with pytest.raises(ConfigError) as exc:
        servoid.load_config(raw)
    assert key in str(exc.value)


def test_identify_with_a_known_inertia():
    """End to end: the identified plant's gain and forces from a known inertia, with their std; the force-form
    batch LS, which needs the gain, says so and what to use."""
    import servoid
    from conftest import example_raw

    from servoid.errors import ConfigError

    raw = example_raw("servo-benchmark")          # a = 0.35, b = 87, c = 13.2, beta = 0.5 (per unit inertia)
    raw["simulation"]["duration"] = 4.0
    raw["physical"] = {"inertia_value": 0.01, "inertia": "J", "names": {"b": "K", "a": "Fv", "c": "mgl"}}
    cfg = servoid.load_config(raw)
    log = servoid.simulate(cfg)
    res = servoid.identify(log, cfg, "batch-ls")
    assert list(res.physical) == ["K", "Fv", "mgl", "beta*J"]
    assert math.isclose(res.physical["K"], 0.87, rel_tol=0.02) and math.isclose(res.physical["mgl"], 0.132, rel_tol=0.02)
    b = list(res.parameters).index("b")
    assert math.isclose(res.physical_std["K"], 0.01 * res.std[b], rel_tol=1e-9)
    raw["identifier"]["batch-ls"] = {"form": "force"}
    with pytest.raises(ConfigError, match="needs \\[physical\\] gain"):
        servoid.identify(log, servoid.load_config(raw), "batch-ls")


@pytest.mark.parametrize("regressor, has", [
    # a propeller's thrust, quadratic in the command: the map has no gain to divide by
    (["-velocity", "-velocity*abs(velocity)", "-sin(position)", "input*abs(input)"],
     "none among its input terms ['input*abs(input)']"),
    (["-velocity", "-velocity*abs(velocity)", "-sin(position)", "input", "input*abs(input)"], None),
    (["-velocity", "-velocity*abs(velocity)", "-sin(position)", "input", "input^3"], None),
])
def test_a_drive_without_one_linear_input_term_is_refused_naming_its_input_terms_and_the_fix(regressor, has):
    """A thrust stand's ``input*abs(input)`` with ``[physical]`` was refused as 'physical = 2.0: the physical map
    needs exactly one linear 'input' term' (neither the terms it found nor what to do); a model with one linear input
    term beside a nonlinear one is mapped through the linear one."""
    import servoid
    from conftest import drag_pendulum_raw

    from servoid.errors import ConfigError

    raw = drag_pendulum_raw(1.0)
    raw["plant"].update(regressor=regressor, parameters=[f"p{i}" for i in range(len(regressor))],
                        theta=[1.0] * len(regressor))
    raw["identifier"]["theta0"] = [1.0] * len(regressor)
    raw["physical"] = {"gain": 2.0}
    if has is None:
        cfg = servoid.load_config(raw)
        assert cfg.physical.input_index(cfg.plant.phi) == regressor.index("input")
        return
    with pytest.raises(ConfigError) as exc:
        servoid.load_config(raw)
    msg = str(exc.value)
    assert "physical = {gain = 2.0}" in msg and has in msg and "leave [physical] out" in msg
