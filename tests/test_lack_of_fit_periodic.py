"""Check (f)'s periodic candidates: a force periodic in the position (cogging, a position-dependent friction, an
encoder's eccentricity) that the model lacks is named with its ``k``; a correct model is not warned."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from conftest import JIT_DISABLED

from servoid.api import identify, simulate
from servoid.io.config import parse_config
from servoid.lack_of_fit import (MIN_EXPLAINED, PERIODIC_CHANCE, PERIODIC_MAX, PERIODIC_MIN_PERIODS,
                                 PERIODIC_STEP_PERIODS, lack_of_fit, periodic_grid)
from servoid.models.terms import Regressor, parse_term

#: the cogging's k: 12 rad^-1 on zoo seed 41's servo-gravity-000 (8 s), about 5.5 periods over its 2.9 rad range
K_COG = 12.0


def _cogging_case(amplitude: float, phase: float = 0.0, *, in_model: bool = False):
    """Zoo seed 41's servo-gravity-000 simulated with ``amplitude sin(K_COG x + phase)`` of cogging (as its sin and
    cos terms) that the identified model lacks (``in_model``: the model has them too; ``amplitude = 0``: no
    cogging, the model right)."""
    from servoid.experiments.zoo import draw_plants

    raw = copy.deepcopy(draw_plants(1, 41)[0].raw)
    raw["simulation"]["duration"] = 8.0
    true = copy.deepcopy(raw)
    if amplitude:
        for name, func, value in (("cs", "sin", math.cos(phase)), ("cc", "cos", math.sin(phase))):
            if abs(value) > 1e-12:
                true["plant"]["parameters"].append(name)
                true["plant"]["regressor"].append(f"-{func}({K_COG}*position)")
                true["plant"]["theta"].append(amplitude * value)
                true["identifier"]["theta0"].append(0.5 * amplitude * value)
    cfg = parse_config(true)
    return simulate(cfg), (cfg if in_model else parse_config(raw))


def _largest_force(log, cfg) -> float:
    forces = cfg.plant.phi(log.true_position, log.true_velocity, log.input) * np.asarray(cfg.plant.theta)
    return float(np.max(np.percentile(np.abs(forces), 99, axis=0)))


@pytest.mark.parametrize("phase, named", [(0.0, ("sin",)), (math.pi / 4, ("sin", "cos"))])
def test_a_missing_cogging_term_is_named_with_its_k(phase, named):
    """10 % of the largest force as cogging, missing from the model: named (both of sin and cos where its phase
    needs both), ``k`` within 2 %, the text parses as a regressor term, and the message says what it is."""
    log, cfg = _cogging_case(0.0)
    amplitude = 0.10 * _largest_force(log, cfg)
    log, cfg = _cogging_case(amplitude, phase)
    lof = lack_of_fit(log, cfg, cfg.plant.theta)
    per = lof.periodic
    assert lof.missing and lof.best == per["label"] and lof.explained[lof.best] > 0.8
    assert tuple(t.split("(")[0] for t in per["terms"]) == named
    for text in per["terms"]:
        term = parse_term(text)
        assert term.signal == 0 and abs(term.scale / K_COG - 1.0) < 0.02
    msg = lof.message()
    assert "missing a term" in msg and "cogging" in msg and all(f"'{t}'" in msg for t in per["terms"])
    # the old library alone explains much less: the periodic force is what the model lacks
    assert max(v for k, v in lof.explained.items() if k != per["label"]) < 0.5 * lof.explained[lof.best]


def test_a_correct_model_with_or_without_cogging_is_not_warned():
    """The same plant and cogging with the model right (its own ``sin(12 x)`` replaces the grid point near it, where
    the pair adds only the cos, which the plant has not), and without cogging: the best periodic candidate explains
    less than half the threshold (0.044 and 0.111 on this 8 s record: chance's best of 39 pairs on about 100
    independent samples, see PERIODIC_CHANCE)."""
    log, cfg = _cogging_case(0.0)
    amplitude = 0.10 * _largest_force(log, cfg)
    for a, in_model in ((amplitude, True), (0.0, False)):
        log, cfg = _cogging_case(a, in_model=in_model)
        lof = lack_of_fit(log, cfg, cfg.plant.theta)
        assert lof.periodic is not None and not lof.missing
        assert lof.periodic["share"] < 0.5 * MIN_EXPLAINED
        assert lof.periodic["grid"][0] < K_COG < lof.periodic["grid"][1]


def test_the_periodic_grid_is_what_the_record_resolves():
    reg = Regressor.parse(["-velocity", "input"])
    # 2 periods over the range to k rms(v) / 2 pi at the cut-off, half a period over the range apart
    g = periodic_grid(2.0 * math.pi, 1.0, 5.0, reg)
    assert g[0] == pytest.approx(PERIODIC_MIN_PERIODS) and np.allclose(np.diff(g), PERIODIC_STEP_PERIODS)
    assert g[-1] <= 2.0 * math.pi * 5.0 < g[-1] + PERIODIC_STEP_PERIODS
    # the same in metres: k scales with 1 / range, nothing assumes radians
    gm = periodic_grid(0.02 * 2.0 * math.pi, 0.02, 5.0, reg)
    assert np.allclose(gm * 0.02, g)
    # a spatial period of at least 8 sensor steps
    assert periodic_grid(2.0 * math.pi, 1.0, 5.0, reg, sensor_step=2 * math.pi / 160)[-1] <= 20.0
    # the model's own sin(k0 x) replaces the grid points within a step of it
    g8 = periodic_grid(2.0 * math.pi, 1.0, 5.0, Regressor.parse(["-velocity", "-sin(8.2*position)", "input"]))
    assert 8.2 in g8 and not np.any((np.abs(g8 - 8.2) < PERIODIC_STEP_PERIODS) & (g8 != 8.2))
    # too short a range for two periods below the cut-off: none; too many: the lowest PERIODIC_MAX
    assert periodic_grid(1e-3, 1.0, 5.0, reg).size == 0
    assert periodic_grid(2.0 * math.pi, 1e-3, 5.0, reg).size == PERIODIC_MAX
    # a short record tests fewer pairs: chance's best share (2 + 2 ln M) / n at most PERIODIC_CHANCE
    for n in (60.0, 101.0, 200.0):
        m = periodic_grid(2.0 * math.pi, 1e-3, 5.0, reg, independent=n).size
        assert (2.0 + 2.0 * math.log(m)) / n <= PERIODIC_CHANCE < (2.0 + 2.0 * math.log(m + 1)) / n or m == PERIODIC_MAX
    assert periodic_grid(2.0 * math.pi, 1.0, 5.0, reg, independent=15.0).size == 0


@pytest.mark.skipif(JIT_DISABLED, reason="its twins cost a minute in pure Python; lack_of_fit itself is tested above")
def test_identify_warns_of_the_missing_cogging_for_the_batch_ls():
    log, cfg = _cogging_case(0.0)
    log, cfg = _cogging_case(0.15 * _largest_force(log, cfg))
    res = identify(log, cfg, "batch-ls")
    lof = res.settings["assessment"]["lack_of_fit"]
    assert lof["missing"] and lof["best"] == lof["periodic"]["label"]
    assert any("missing a term" in w and "cogging" in w for w in res.warnings)


@pytest.mark.parametrize("ks", [np.linspace(2.0, 300.0, 64), np.linspace(1000.0, 9000.0, 64), np.array([3.0, 4.5, 7.0]),
                                np.array([1.0, 2.0, 3.5, 8.0])])
def test_the_candidates_sin_and_cos_rows_are_the_functions_themselves(ks):
    """The angle-addition recurrence on an even grid (and the direct functions elsewhere) gives ``sin(k x)`` and
    ``cos(k x)`` to the rounding of their arguments (``|k x|`` up to 1.5e4 here)."""
    from servoid.lack_of_fit import _sin_cos_rows

    x = np.cumsum(np.random.default_rng(3).normal(size=5000)) * 2e-2
    rows = _sin_cos_rows(ks, x)
    arg = np.outer(ks, x)
    tol = 1e-15 * float(np.max(np.abs(arg))) * ks.size + 1e-15
    assert rows.shape == (2 * ks.size, x.size)
    np.testing.assert_allclose(rows[:ks.size], np.sin(arg), rtol=0, atol=tol)
    np.testing.assert_allclose(rows[ks.size:], np.cos(arg), rtol=0, atol=tol)


def test_the_periodic_blocks_shrink_on_a_long_record_with_the_same_drops(monkeypatch):
    """A long record filters fewer candidate pairs at once (four (N, 2 block) arrays lived together: 3.8 GB for a
    review's 10^6 samples at 64 pairs); what each pair explains does not depend on the block it is in."""
    import servoid.lack_of_fit as lof

    h = 1e-3
    t = np.arange(6000) * h
    x = 0.8 * np.sin(1.3 * t) + 0.3 * np.sin(3.1 * t)
    u = np.cos(2.0 * t)
    regressor = Regressor.parse(["-velocity", "input", "1"])
    reg = lof._Regression(x, u, np.gradient(x, h), regressor, h, 20.0, np.arange(100, 5900))
    ks = np.linspace(2.0, 40.0, 50)
    whole = reg.periodic_drops(ks)
    seen = []
    real = lof._sin_cos_rows
    monkeypatch.setattr(lof, "_sin_cos_rows", lambda kb, xx: seen.append(kb.size) or real(kb, xx))
    monkeypatch.setattr(lof, "PERIODIC_BLOCK_VALUES", 3 * x.size)
    np.testing.assert_allclose(reg.periodic_drops(ks), whole, rtol=1e-9, atol=1e-12 * float(np.max(whole)))
    assert max(seen) == 3 and sum(seen) == ks.size


def test_periodic_block_holds_two_block_arrays_at_its_peak(monkeypatch):
    """The projection ``z = c - q q^T c`` made a third (N, 2 block) array beside the filtered block and the product
    (about 32 MB each at the block cap, on every record longer than 16000 samples); it is now written over the
    product and the block let go, so a block's peak is two such arrays.  The drops are the same bit for bit."""
    import tracemalloc

    import servoid.lack_of_fit as lof

    h = 1e-3
    n = 20000
    t = np.arange(n) * h
    x = 0.8 * np.sin(1.3 * t) + 0.3 * np.sin(3.1 * t)
    regressor = Regressor.parse(["-velocity", "input", "1"])
    reg = lof._Regression(x, np.cos(2.0 * t), np.gradient(x, h), regressor, h, 20.0, np.arange(100, n - 100))
    ks = np.linspace(2.0, 40.0, 16)
    monkeypatch.setattr(lof, "PERIODIC_BLOCK_VALUES", ks.size * n)
    reg.periodic_drops(ks[:3])   # the filter's design and its caches, once
    array = n * 2 * ks.size * 8.0
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        reg.periodic_drops(ks)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert peak < 2.5 * array, f"{peak / array:.2f} (N, 2 block) arrays at the peak"
