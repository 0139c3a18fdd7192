"""servoid used as a library from a notebook: a plant of the user's own (a joint with a spring and gravity, built
from a dict), logs from arrays, results and estimators used as a user would (the Python API review)."""

from __future__ import annotations

import numpy as np
import pytest

import servoid

RAW = {
    "plant": {"parameters": ["J", "k", "d", "g"], "regressor": ["-velocity", "input", "-position", "-cos(position)"],
              "theta": [2.0, 30.0, 8.0, 3.0]},
    "controller": {"kp": 4.0, "kd": 0.4},
    "reference": {"kind": "sines", "amplitudes": [0.5, 0.3], "frequencies": [1.3, 3.1]},
    "sensor": {"encoder_ppr": 4096, "seed": 3},
    "simulation": {"duration": 3.0, "sample_time": 0.001},
    "identifier": {"uncertainty": "none", "weights": "rule", "rls": {"P0": 1e4}},
}


@pytest.fixture(scope="module")
def cfg():
    return servoid.load_config(RAW)


@pytest.fixture(scope="module")
def log(cfg):
    return servoid.simulate(cfg)


def test_result_settings_are_not_the_configurations_gains(cfg, log):
    res = servoid.identify(log, cfg, method="rls")
    assert res.settings["user_gains"] == {"P0": 1e4}
    res.settings["user_gains"]["P0"] = 1.0           # a user editing the result's settings
    assert cfg.identifier.gains["rls"] == {"P0": 1e4}
    again = servoid.identify(log, cfg, method="rls")
    np.testing.assert_array_equal(again.theta, res.theta)
