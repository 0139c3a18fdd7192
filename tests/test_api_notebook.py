"""servoid from a notebook, with a plant of the user's own (a pendulum joint with gravity, viscous and Coulomb
friction, five parameters, built from a dict) and a logger's arrays: building the Log, comparing results, the
docstrings' parameters against the signatures."""

from __future__ import annotations

import numpy as np
import pytest

import servoid

RAW = {
    "plant": {"parameters": ["J", "b", "mgl", "fc", "fv"],
              "regressor": ["input", "-velocity", "-sin(position)", "-tanh(50*velocity)", "-velocity^3"],
              "theta": [40.0, 2.0, 15.0, 1.5, 0.3]},
    "controller": {"kp": 5.0, "kd": 0.5, "reference_velocity": False},
    "reference": {"kind": "sines", "amplitudes": [0.6, 0.3], "frequencies": [0.7, 2.3]},
    "sensor": {"encoder_ppr": 4096, "seed": 7},
    "simulation": {"duration": 2.0, "sample_time": 0.001},
    "identifier": {"uncertainty": "none"},
}


@pytest.fixture(scope="module")
def cfg():
    return servoid.load_config(RAW)


@pytest.fixture(scope="module")
def log(cfg):
    return servoid.simulate(cfg)


def test_a_log_from_a_logger_without_the_reference_velocity(cfg, log):
    # before: Log.__init__() missing 1 required positional argument: 'reference_velocity'
    lg = servoid.Log(t=log.t, position=log.position, reference=log.reference, input=log.input)
    assert lg.reference_velocity is None
    explicit = servoid.Log(t=log.t, position=log.position, reference=log.reference, reference_velocity=None,
                           input=log.input)
    np.testing.assert_array_equal(servoid.identify(lg, cfg, "batch-ls").theta,
                                  servoid.identify(explicit, cfg, "batch-ls").theta)
    # a controller that feeds it forward still names the missing column
    fed = servoid.load_config({**RAW, "controller": {**RAW["controller"], "reference_velocity": True}})
    with pytest.raises(servoid.LogError, match="column 'reference_velocity' is missing"):
        servoid.identify(lg, fed, "proposed")


def test_a_log_without_its_input_is_named_with_the_positional_order(log):
    # Log(t, y, r, u) by position: the input lands in the reference velocity's place
    with pytest.raises(servoid.LogError, match=r"column 'input' is missing.*Log\(t, position, reference, "
                                               r"reference_velocity, input\): give it by name, input=u"):
        servoid.Log(log.t, log.position, log.reference, log.input)
    with pytest.raises(servoid.LogError, match="column 'input' is missing"):
        servoid.Log(t=log.t, position=log.position, reference=log.reference)


def test_results_and_logs_compare_by_value(cfg, log):
    # before: any two that were not one object raised numpy's "truth value of an array ... is ambiguous"
    import dataclasses
    import pickle

    res = servoid.identify(log, cfg, "proposed")
    again = servoid.identify(log, cfg, "proposed")
    assert res is not again and res == again and res == pickle.loads(pickle.dumps(res))
    assert res.history == again.history
    assert res != servoid.identify(log, cfg, "batch-ls")
    moved = res.theta.copy()
    moved[-1] = np.nextafter(moved[-1], np.inf)
    assert res != dataclasses.replace(res, theta=moved)
    assert log == pickle.loads(pickle.dumps(log))
    x = log.position.copy()
    x[5] = np.nan                                   # a dropout in both: equal; in one: not
    lg = servoid.Log(**dict(log.columns, position=x), nan_columns=("position",))
    assert lg == servoid.Log(**dict(log.columns, position=x.copy()), nan_columns=("position",))
    assert lg != log and res != "proposed"
    val = servoid.validate(log, cfg, res)
    assert val == pickle.loads(pickle.dumps(val))
