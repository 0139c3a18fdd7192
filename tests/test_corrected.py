"""proposed-corrected: centred Jacobi derivatives with a shadow truncation correction (estimators/corrected.py)."""
import copy

import numpy as np

from servoid.api import identify, simulate
from servoid.experiments.zoo import draw_plants
from servoid.identification import build_estimator
from servoid.io.config import parse_config


def _plant(i=2, ideal=False):
    p = draw_plants(3, 1, duration=(20, 20))[i]
    raw = copy.deepcopy(p.raw)
    raw["identifier"]["uncertainty"] = "none"
    if ideal:
        raw["sensor"] = {}
    cfg = parse_config(raw)
    return cfg, simulate(cfg)


def test_ideal_sensor_friction_plant_is_accurate():
    cfg, log = _plant(2, ideal=True)          # mass-spring-coulomb: tanh(20 v) friction
    res = identify(log, cfg, "proposed-corrected")
    truth = np.array(cfg.plant.theta)
    assert np.max(np.abs(res.theta - truth) / np.abs(truth)) < 0.01


def test_latency_and_information_matrix():
    cfg, log = _plant(1)
    est = build_estimator(cfg, log.sample_time, "proposed-corrected")
    assert est.D == round(est.window / 2 / log.sample_time)
    rv = log.reference_velocity_or_zeros(True)
    nan = np.full(len(log), np.nan)
    hist = est.run(log.position, nan, nan, log.input, log.reference, rv)
    assert not hist.active[: est.D].any() and hist.active[-1]
    X = est.info.X
    assert np.array_equal(X, X.T) and np.linalg.eigvalsh(X)[0] > 0


def test_streaming_path_is_refused_with_a_clear_message():
    import pytest

    from servoid.errors import ServoidError
    from servoid.identification import identify_streaming

    cfg, log = _plant(1)
    with pytest.raises(ServoidError, match="proposed-corrected does not run on the streaming path"):
        identify_streaming(log, cfg, "proposed-corrected")
