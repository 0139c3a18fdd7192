"""The defaults are free of the position unit: the same axis in m, mm, um and nm gives the same physical answer.

A user's review (2026-12-24): with the prior ``P0 = 1e4 diag(theta0^2)`` weighed against data in the target's
units, rls was 3.7 % off in m and 0.004 % in mm on the same small-motion axis, and refused every update in nm.
"""

import numpy as np
import pytest

import servoid
from servoid.assembly import method_gains, prior_scale
from servoid.io.config import parse_config


def _axis(s: float) -> dict:
    """x'' = -a x' + beta + b u, a linear axis in metres times ``s`` (s = 1e3: mm, 1e9: nm)."""
    return {"plant": {"parameters": ["a", "beta", "b"], "regressor": ["-velocity", "1", "input"],
                      "theta": [5.0, -0.1 * s, 2.0 * s]},
            "controller": {"kp": 400.0 / s, "kd": 40.0 / s, "reference_velocity": True},
            "reference": {"kind": "sines", "amplitudes": [0.02 * s, 0.01 * s], "frequencies": [0.7, 2.3]},
            "sensor": {"resolution": 1e-6 * s},
            "simulation": {"duration": 6.0, "sample_time": 0.001},
            "identifier": {"theta0": [3.5, -0.07 * s, 1.4 * s], "uncertainty": "none"}}


def test_the_prior_scale_follows_the_square_of_the_position_unit():
    m, um = parse_config(_axis(1.0)), parse_config(_axis(1e6))
    assert prior_scale(um) == pytest.approx(prior_scale(m) * 1e-12, rel=1e-9)
    # without known sines (a recorded reference, none) the prior is as written
    from servoid.estimators.defaults import prior_scale as scale_of

    assert scale_of(m.plant.phi, m.theta0(), m.controller.kp, m.controller.kd, None) == 1.0
    # rls's P0 transforms as theta^2 / unit^2 (a and b: [1, 1e12] / 1e12 here), kalman's R as the target's square
    p_m, p_um = np.array(method_gains(m, "rls").P0), np.array(method_gains(um, "rls").P0)
    np.testing.assert_allclose(p_um, p_m * np.array([1.0, 1e12, 1e12]) * 1e-12, rtol=1e-9)
    assert method_gains(um, "kalman").R == pytest.approx(method_gains(m, "kalman").R * 1e12, rel=1e-9)


@pytest.mark.parametrize("method", ["rls", "kalman", "proposed", "batch-ls"])
def test_the_same_axis_in_m_mm_and_nm_gives_the_same_relative_errors(method):
    errs = {}
    for s in (1.0, 1e3, 1e9):
        cfg = parse_config(_axis(s))
        res = servoid.identify(servoid.simulate(cfg), cfg, method)
        errs[s] = 100.0 * (res.theta / np.array(cfg.plant.theta) - 1.0)
        assert res.settings.get("refused_updates", 0) == 0
        assert not any("could not run" in w for w in res.warnings), res.warnings
    for s in (1e3, 1e9):
        # the same to a thousandth of a percent (rounding in the quantizer's grid), where the prior alone moved
        # rls by 3.7 % between m and mm
        np.testing.assert_allclose(errs[s], errs[1.0], atol=0.001, err_msg=f"{method}: {errs}")
    assert np.abs(errs[1.0]).max() < 0.1, f"{method} in m: {errs[1.0]}"


def test_a_record_whose_every_update_is_refused_says_so_and_names_the_units():
    from servoid.errors import ServoidError
    from servoid.estimators.defaults import relative_covariance

    raw = _axis(1e9)
    # the prior before its unit scale: in nm the data outweigh it by ~1e18 and every update is refused
    raw["identifier"]["rls"] = {"P0": relative_covariance(raw["identifier"]["theta0"], 1e4)}
    cfg = parse_config(raw)
    with pytest.raises(ServoidError) as err:
        servoid.identify(servoid.simulate(cfg), cfg, "rls")
    msg = str(err.value)
    assert "updates were refused" in msg and "identifier.rls.P0 is the configuration's" in msg
    assert "warm-up" not in msg
    # the default prior without known sines: the message says what it assumes and how to give the units
    raw = _axis(1e9)
    raw["reference"] = {"kind": "constant", "value": 0.0}
    cfg = parse_config(raw)
    est = type("Refused", (), {"info": type("Info", (), {"refused": 7})()})()
    from servoid.identification import _never_started

    msg = _never_started(est, servoid.simulate(cfg), "rls", cfg)
    assert "all 7 of its updates were refused" in msg and "without a [reference] of sines" in msg
    assert "position_scale" in msg


def test_the_sandwich_std_does_not_depend_on_the_parameters_scales(rng):
    from servoid.assessment import score_covariance

    n = 4000
    phi = rng.standard_normal((n, 3)) + np.array([0.0, 1.0, 0.0])
    theta = np.array([2.0, -0.5, 3.0])
    y = phi @ theta + 0.01 * rng.standard_normal(n)
    # the same regression with its columns in units 1e9 and 1e-9 times theirs (theta the other way)
    d = np.array([1e9, 1.0, 1e-9])
    a = score_covariance(phi, y, theta)
    b = score_covariance(phi * d, y, theta / d)
    np.testing.assert_allclose(np.sqrt(np.diag(b["cov"])) * d, np.sqrt(np.diag(a["cov"])), rtol=1e-6)


def test_plain_least_squares_separates_columns_of_very_different_sizes(rng):
    from servoid.estimators.lsq import least_squares

    n = 2000
    X = rng.standard_normal((n, 3)) + np.array([0.0, 1.0, 0.0])
    theta = np.array([2.0, -0.5, 3.0])
    y = X @ theta + 0.01 * rng.standard_normal(n)
    a = least_squares(X, y)
    d = np.array([1e9, 1.0, 1e-9])               # the same regression in other units
    b = least_squares(X * d, y)
    np.testing.assert_allclose(np.asarray(b.theta) * d, a.theta, rtol=1e-9)
    np.testing.assert_allclose(np.asarray(b.std) * d, a.std, rtol=1e-6)
    with pytest.raises(Exception, match="linearly dependent"):
        least_squares(np.column_stack([X, X[:, 0] * 1e9]), y)
