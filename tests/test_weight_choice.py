"""The proposed method's weights chosen on twins of the record (:mod:`servoid.weight_choice`): where it chooses,
that the choice is the twins' best and the run is the one with those weights given, that a resumed run keeps
the weights its start chose, and that a configuration that gives its weights (or ``weights = "rule"``) runs
them."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from conftest import JIT_DISABLED

from servoid import identify, simulate
from servoid.errors import ConfigError
from servoid.experiments.zoo import draw_plants
from servoid.identification import identify_streaming
from servoid.io.config import parse_config
from servoid.record import Log
from servoid.weight_choice import BANDWIDTH_FACTORS, applies, with_weights


def _raw(i: int = 2, duration: float = 10.0) -> dict:
    """Zoo seed 1's plant ``i`` over ``duration`` s, no uncertainty (the choice is part of the estimate, not of
    its std).  Plant 2, a mass-spring with Coulomb friction, ends 4.3 % off with the rule's weights."""
    raw = copy.deepcopy(draw_plants(i + 1, 1, duration=(duration, duration))[i].raw)
    raw["identifier"]["uncertainty"] = "none"
    return raw


def _worst(theta, truth) -> float:
    return float(np.max(np.abs(100.0 * (np.asarray(theta) - truth) / np.abs(truth))))


@pytest.fixture(autouse=True)
def _choose(monkeypatch):
    """The choice as the library makes it (the pure-Python run otherwise keeps the rule: tests/conftest.py)."""
    import servoid.weight_choice

    monkeypatch.setattr(servoid.weight_choice, "AUTO_WEIGHTS", "choose")


def test_it_chooses_only_for_the_proposed_method_without_weights():
    cfg = parse_config(_raw())
    assert applies(cfg, "proposed") and applies(cfg, "proposed-corrected")
    assert not any(applies(cfg, m) for m in ("rls", "kalman", "batch-ls", "matched", "proposed-filtered", "rmc"))
    for weights in ({"mu1": 10.0}, {"mu3": 1.0}):
        for section in ("proposed", "proposed-corrected"):
            raw = _raw()
            raw["identifier"][section] = dict(weights)
            assert not applies(parse_config(raw), "proposed")
    raw = _raw()
    raw["identifier"]["weights"] = "rule"
    assert not applies(parse_config(raw), "proposed")
    raw["identifier"]["weights"] = "best"
    with pytest.raises(ConfigError, match=r"identifier\.weights.*'best'.*\"rule\""):
        parse_config(raw)


@pytest.mark.skipif(JIT_DISABLED, reason="nine runs of the corrected source's per-sample Python kernel")
def test_the_twins_best_weights_identify_the_record():
    raw = _raw()
    cfg = parse_config(raw)
    log = simulate(cfg)
    truth = np.array(cfg.plant.theta)
    res = identify(log, cfg, "proposed")
    choice = res.settings["weight_choice"]
    scores = choice["scores_percent"]
    assert choice["factors"] == list(BANDWIDTH_FACTORS) and len(scores) == len(BANDWIDTH_FACTORS)
    best = int(np.argmin(scores))
    assert choice["chosen_factor"] == BANDWIDTH_FACTORS[best] and choice["reason"] == ""
    # the candidates are the rule's polynomial with its bandwidth scaled: mu1 by g^2, mu2 by g, mu3 kept
    rule = choice["weights"][0]
    for g, w in zip(BANDWIDTH_FACTORS, choice["weights"]):
        assert w == pytest.approx({"mu1": g * g * rule["mu1"], "mu2": g * rule["mu2"], "mu3": rule["mu3"]}, rel=1e-15)
    # the run is the one with the chosen weights given, and the rule's is the one with weights = "rule"
    given = identify(log, with_weights(cfg, "proposed", choice["weights"][best]), "proposed")
    np.testing.assert_array_equal(res.theta, given.theta)
    assert "weight_choice" not in given.settings and res.settings["user_gains"] == {}
    raw["identifier"]["weights"] = "rule"
    by_rule = identify(log, parse_config(raw), "proposed")
    np.testing.assert_array_equal(by_rule.theta, identify(log, with_weights(cfg, "proposed", rule), "proposed").theta)
    # on this plant the twins prefer half the bandwidth, and so does the record: 4.3 % -> 1.3 %
    assert choice["chosen_factor"] == 0.5
    assert _worst(res.theta, truth) < 0.5 * _worst(by_rule.theta, truth), (res.theta, by_rule.theta, truth)
    # the chosen candidate's twins predict the record's error (they are its twins, at the batch LS's estimate)
    assert scores[best] == pytest.approx(_worst(res.theta, truth), rel=0.5)


@pytest.mark.skipif(JIT_DISABLED, reason="nine runs of the corrected source's per-sample Python kernel")
def test_a_resumed_run_keeps_the_weights_its_start_chose(tmp_path):
    """The choice reads the whole record; a run resumed on a longer record keeps what its start chose, and equals
    the run given those weights from the start."""
    cfg = parse_config(_raw(2, 8.0))
    log = simulate(cfg)
    ck = tmp_path / "ck.npz"
    first = Log(**{k: v[:3000] for k, v in log.columns.items()})
    start = identify_streaming(first, cfg, "proposed", checkpoint=ck)
    kept = start.settings["weight_choice"]
    resumed = identify_streaming(log, cfg, "proposed", resume=ck)
    chosen = kept["weights"][kept["factors"].index(kept["chosen_factor"])]
    assert resumed.settings["weight_choice"] == {"from_checkpoint": str(ck), "weights": chosen,
                                                 "chosen_on_samples": 3000}
    assert any("weights chosen on the first 3000 samples" in w for w in resumed.warnings)
    whole = identify(log, with_weights(cfg, "proposed", chosen), "proposed")
    np.testing.assert_array_equal(resumed.theta, whole.theta)


def test_without_a_batch_ls_the_rule_is_kept(monkeypatch):
    """No truth for the twins (the batch LS raised): the rule's weights, and the reason in the settings."""
    import servoid.weight_choice as wc

    def broken(*a, **k):
        raise RuntimeError("no batch LS here")

    monkeypatch.setattr(wc, "comparison_batch", broken)
    cfg = parse_config(_raw(2, 3.0))
    log = simulate(cfg)
    res = identify(log, cfg, "proposed")
    choice = res.settings["weight_choice"]
    assert choice["chosen_factor"] == 1.0 and "the batch LS failed (RuntimeError: no batch LS here)" in choice["reason"]
    rule = dataclasses.replace(cfg, identifier=dataclasses.replace(cfg.identifier, weights="rule"))
    np.testing.assert_array_equal(res.theta, identify(log, rule, "proposed").theta)


@pytest.mark.skipif(JIT_DISABLED, reason="the corrected source's per-sample Python kernel")
def test_the_chosen_weights_share_the_records_batch_ls(monkeypatch):
    """The choice, the chosen run's comparison (d) and the batch-ls method read one batch LS of the record: the
    chosen weights in the proposed method's gains are not part of the batch LS's memo key."""
    import servoid.assessment
    import servoid.identification as ident

    monkeypatch.setattr(servoid.assessment, "COMPARE_DERIVATIVES", None)
    servoid.assessment.clear_memo()
    calls = []
    real = ident._identify_batch
    monkeypatch.setattr(ident, "_identify_batch", lambda *a: calls.append(a[1].identifier.uncertainty) or real(*a))
    raw = _raw(2, 4.0)
    raw["identifier"]["uncertainty"] = "auto"
    raw["identifier"]["twins"] = 2
    cfg = parse_config(raw)
    log = simulate(cfg)
    res = identify(log, cfg, "proposed")
    assert res.settings["weight_choice"]["reason"] == ""
    identify(log, cfg, "batch-ls")
    # one batch LS of the record; the rest are its own twins' quiet runs
    assert [c for c in calls if c != "none"] == ["auto"], calls
