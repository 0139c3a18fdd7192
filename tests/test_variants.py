"""The matched-weight variant of the proposed identifier (servoid.estimators.variants)."""

import numpy as np
import pytest
from conftest import config_from, example_raw

import servoid
from servoid.errors import ConfigError
from servoid.estimators.variants import MatchedWeightConfig, MatchedWeightIdentifier
from servoid.identification import derivatives_for
from servoid.io.config import parse_config
from servoid.io.readers import read_log

EXACT = {"kind": "exact"}
IDEAL = {"encoder_ppr": 0, "resolution": 0.0}


def _estimator(cfg, h, **gains):
    return MatchedWeightIdentifier(cfg.plant.phi, h, MatchedWeightConfig(**gains), cfg.theta0(),
                                   controller=cfg.controller, initial_state=cfg.identifier.initial_state)


def _run(est, log, cfg):
    vel, acc = derivatives_for(log, cfg)
    rv = log.reference_velocity_or_zeros(cfg.controller.reference_velocity)
    return est.run(log.position, vel, acc, log.input, log.reference, rv), (vel, acc, rv)


def test_run_is_exactly_a_loop_of_update():
    cfg = config_from("servo-benchmark", simulation={"duration": 2.0})
    log = servoid.simulate(cfg)
    est = _estimator(cfg, log.sample_time)
    hist, (vel, acc, rv) = _run(est, log, cfg)
    est.reset()
    rows = [est.update(log.position[k], vel[k], acc[k], log.input[k], log.reference[k], rv[k]).copy()
            for k in range(len(log))]
    np.testing.assert_array_equal(hist.theta, np.array(rows))


def test_noise_free_recovery_within_one_percent():
    cfg = config_from("servo-benchmark", sensor=IDEAL, **{"identifier.differentiator": EXACT})
    log = servoid.simulate(cfg)
    hist, _ = _run(_estimator(cfg, log.sample_time), log, cfg)
    truth = np.array(cfg.plant.theta)
    err = 100 * (hist.theta[-1] - truth) / truth
    assert not hist.diverged
    assert np.max(np.abs(err)) < 1.0, err


def test_emps_within_one_percent_of_idim_ls():
    """Real EMPS record, start 50 % off, window 0.02 s: M, Fv, Fc within 1 % of the IDIM-LS values."""
    raw = example_raw("emps")
    raw["identifier"]["differentiator"]["window"] = 0.02
    cfg = parse_config(raw, source=servoid.load_config(servoid.example_path("emps")).source)
    log = read_log(cfg.log.path, cfg.log)
    hist, _ = _run(_estimator(cfg, log.sample_time, kappa1=1.0, kappa2=1.0, lam=0.9999, T=0.1, P0=1e4), log, cfg)
    a, b, c2, beta = hist.theta[-1]
    gtau = 35.15065188248547
    M = gtau / b
    got = np.array([M, a * M, c2 * M])
    ref = np.array([95.1089, 203.5034, 20.3935])
    assert np.max(np.abs(100 * (got - ref) / ref)) < 1.0, got


@pytest.mark.parametrize("bad", [{"kappa1": -1.0}, {"lam": 1.5}, {"T": 0.0}, {"substeps": 0}, {"kappa2": "x"}])
def test_config_is_validated(bad):
    with pytest.raises(ConfigError):
        MatchedWeightConfig(**bad)


def test_needs_an_input_term():
    cfg = config_from("servo-benchmark")
    from servoid.models import Regressor
    reg = Regressor.parse(["-velocity", "1"])
    with pytest.raises(ConfigError):
        MatchedWeightIdentifier(reg, 1e-3, MatchedWeightConfig(), [1.0, 1.0], controller=cfg.controller)
