"""The default derivative source, ``[identifier.differentiator] kind = "auto"``, for the plant-regression methods.

(a) rls and kalman on a model with friction terms evaluate them at a model observer's velocity
    (``velocity = "observer"``, ``servoid.estimators.observer``); with ``velocity = "source"`` they read a centred
    Jacobi velocity, their state-variable filter run half a window behind; without friction terms, for the
    gradient methods and with a named source nothing changes;
(b) the delayed filter stage is the undelayed one on the delayed record, to the last bit;
(c) a checkpoint written before the source was resolved is refused with the fix;
(d) rls's and kalman's state-variable filter is derived from the reference (a double pole at three times its
    highest frequency) where the configuration names neither ``r1`` nor ``r2``, whatever the source.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from servoid.api import identify, simulate
from servoid.assembly import build_estimator, method_gains, resolve_method
from servoid.checkpoint import load_checkpoint, save_checkpoint
from servoid.errors import ServoidError
from servoid.estimators.defaults import loop_bandwidth
from servoid.estimators.regression import FilterConfig, FilterStage
from servoid.experiments.fused import fused_reason
from servoid.experiments.zoo import draw_plants
from servoid.io.config import parse_config
from servoid.models.terms import Regressor
from conftest import slow_without_jit


def _raw(family: str, duration: float = 3.0) -> dict:
    raw = copy.deepcopy(draw_plants(1, 2, families=[family], duration=(duration, duration))[0].raw)
    raw["identifier"]["uncertainty"] = "none"
    return raw


def test_least_squares_regressions_on_friction_models_use_the_observer_or_a_centred_velocity():
    cfg = parse_config(_raw("joint-sharp-coulomb"))
    w = loop_bandwidth(cfg.plant.phi, cfg.theta0(), cfg.controller.kp, cfg.controller.kd)
    for method in ("rls", "kalman"):
        ran, name = resolve_method(cfg, method, 1e-3)
        assert name == method and ran.identifier.differentiator == cfg.identifier.differentiator
        gains = method_gains(cfg, method, 1e-3)
        assert gains.velocity == "observer"
        # derived from the loop: poles at twice its bandwidth; the growing memory's exponent
        assert gains.observer_bandwidth == pytest.approx(2.0 * w) and gains.memory_exponent == 4.0
        est = build_estimator(cfg, 1e-3, method)
        assert est.stage.D == 0 and est.observer is not None and not est.reads_derivatives
        # the sweep runs the observer in the fused kernel too
        assert fused_reason(cfg, method) is None
        # velocity = "source": the centred Jacobi velocity, the filter half a window behind
        raw = _raw("joint-sharp-coulomb")
        raw["identifier"][method] = {"velocity": "source"}
        src = parse_config(raw)
        d = resolve_method(src, method, 1e-3)[0].identifier.differentiator
        assert (d.kind, d.N, d.alpha, d.beta) == ("jacobi", 2, 2.0, 2.0)
        assert d.window == pytest.approx(0.1) and d.delay == pytest.approx(0.05)
        est = build_estimator(src, 1e-3, method)
        assert est.stage.D == 50 and est.source_config == d and est.observer is None
        assert "jacobi" in fused_reason(src, method)
        # filter = "none" cannot feed the observer: the centred velocity, as with "source"
        raw["identifier"][method] = {"filter": "none"}
        assert resolve_method(parse_config(raw), method, 1e-3)[0].identifier.differentiator.kind == "jacobi"
    for method in ("gradient", "normalized-gradient", "batch-ls"):
        assert resolve_method(cfg, method, 1e-3) == (cfg, method)
    # no friction: the filter reads no velocity, nothing changes; a named source is kept
    plain = parse_config(_raw("duffing"))
    assert resolve_method(plain, "rls", 1e-3) == (plain, "rls")
    named = _raw("joint-sharp-coulomb")
    named["identifier"]["differentiator"] = {"kind": "algebraic"}
    named = parse_config(named)
    assert resolve_method(named, "rls", 1e-3) == (named, "rls")
    assert build_estimator(named, 1e-3, "rls").stage.D == 0


def test_the_state_variable_filter_has_a_double_pole_at_three_times_the_highest_reference_frequency():
    for family in ("duffing", "joint-sharp-coulomb"):
        raw = _raw(family)
        wf = 3.0 * max(f for a, f in zip(raw["reference"]["amplitudes"], raw["reference"]["frequencies"]) if a)
        cfg = parse_config(raw)
        for method in ("rls", "kalman"):
            g = method_gains(cfg, method, 1e-3)
            assert (g.r1, g.r2) == pytest.approx((2.0 * wf, wf * wf))
            est = build_estimator(cfg, 1e-3, method)
            assert (est.stage.config.r1, est.stage.config.r2) == pytest.approx((2.0 * wf, wf * wf))
            # one of them given: the other keeps its documented default, nothing is derived
            raw = _raw(family)
            raw["identifier"][method] = {"r1": 30.0}
            g = method_gains(parse_config(raw), method, 1e-3)
            assert (g.r1, g.r2) == (30.0, FilterConfig.r2)
        # the gradients keep the fixed filter
        assert method_gains(cfg, "gradient", 1e-3).r1 == FilterConfig.r1
    # a sine of zero amplitude does not count; a constant reference has no frequency: the fixed filter
    raw = _raw("duffing")
    raw["reference"] = {"kind": "sines", "amplitudes": [0.0, 0.5], "frequencies": [9.0, 2.0]}
    assert method_gains(parse_config(raw), "rls", 1e-3).r2 == pytest.approx(36.0)
    raw["reference"] = {"kind": "constant", "value": 0.3}
    assert method_gains(parse_config(raw), "rls", 1e-3).r2 == FilterConfig.r2


def test_the_delayed_filter_stage_is_the_stage_on_the_delayed_record():
    reg = Regressor.parse(["-velocity", "-tanh(100*velocity)", "1", "input"])
    rng = np.random.default_rng(3)
    n, D = 400, 7
    x, u, v = (np.cumsum(rng.standard_normal(n)) * 1e-2 for _ in range(3))
    late = FilterStage(reg, 1e-3, FilterConfig(20.0, 400.0), delay_samples=D)
    now = FilterStage(reg, 1e-3, FilterConfig(20.0, 400.0))
    phi_late, phi_now = np.empty(4), np.empty(4)
    for k in range(n):
        y_late = late(x[k], v[k], 0.0, u[k], phi_late)
        if k < D:
            assert np.isnan(y_late)
            continue
        y_now = now(x[k - D], v[k], 0.0, u[k - D], phi_now)
        assert (np.isnan(y_late) and np.isnan(y_now)) or (y_late == y_now and np.array_equal(phi_late, phi_now))
    # without friction terms the velocity is not read and nothing is delayed
    assert FilterStage(Regressor.parse(["-velocity", "input"]), 1e-3, FilterConfig(20.0, 400.0), delay_samples=D).D == 0


@slow_without_jit
def test_rls_on_the_observer_identifies_a_stage_with_sharp_friction():
    raw = copy.deepcopy(draw_plants(7, 2)[6].raw)          # zoo seed 2's linear-stage-006: tanh(1000 v)
    raw["identifier"]["uncertainty"] = "none"
    cfg = parse_config(raw)
    log = simulate(cfg)
    truth = np.array(cfg.plant.theta)
    auto = identify(log, cfg, "rls")
    raw["identifier"]["differentiator"] = {"kind": "algebraic"}
    paper = identify(log, parse_config(raw), "rls")
    worst = lambda th: float(np.max(np.abs(th - truth) / np.abs(truth)))  # noqa: E731
    assert worst(auto.theta) < 0.01 and worst(paper.theta) > 0.1       # the centred velocity: test_observer.py
    assert auto.settings["gains"]["velocity"] == "observer"


def test_a_checkpoint_from_before_the_resolved_source_is_refused(tmp_path):
    cfg = parse_config(_raw("joint-sharp-coulomb"))
    est = build_estimator(cfg, 1e-3, "rls")
    path = tmp_path / "ck.npz"
    save_checkpoint(path, est, sample=0, config=cfg, method="rls")
    assert load_checkpoint(path, build_estimator(cfg, 1e-3, "rls"), config=cfg, method="rls") == 0
    # a checkpoint of the same configuration written before runs_as was recorded: rls on the algebraic source
    import io
    import json

    with np.load(path) as z:
        parts = {k: z[k] for k in z.files}
    meta = json.loads(str(parts["__meta__"]))
    del meta["runs_as"]
    parts["__meta__"] = np.asarray(json.dumps(meta))
    buf = io.BytesIO()
    np.savez(buf, **parts)
    path.write_bytes(buf.getvalue())
    with pytest.raises(ServoidError, match=r"written by the estimator 'rls', but this configuration runs 'rls/observer'"):
        load_checkpoint(path, build_estimator(cfg, 1e-3, "rls"), config=cfg, method="rls")


def test_a_loop_much_faster_than_its_reference_keeps_the_filter_on_the_reference():
    """The servo benchmark with kp = 100, kd = 0.5 (a 66 rad/s loop driven at 1 and 2 rad/s), 4 s: the filter placed
    by the reference (6 rad/s) gives 0.31 %; one placed at the loop's bandwidth gave 3.6 %."""
    from conftest import config_from

    raw = config_from("servo-benchmark", simulation={"duration": 4.0}, controller={"kp": 100.0, "kd": 0.5},
                      identifier={"uncertainty": "none"}).raw
    raw["identifier"]["rls"] = {}
    cfg = parse_config(raw)
    assert method_gains(cfg, "rls", 1e-3).r2 == pytest.approx(36.0)
    res = identify(simulate(cfg), cfg, "rls")
    assert np.max(np.abs(res.errors_percent)) < 1.0
    raw["identifier"]["rls"] = {"r1": 132.0, "r2": 66.0 ** 2}
    fast = parse_config(raw)
    assert np.max(np.abs(identify(simulate(fast), fast, "rls").errors_percent)) > 2.0


def test_spectral_lines_are_the_sines_of_a_recorded_reference_and_nothing_else():
    from servoid.control.reference import spectral_lines

    t = np.arange(20000) * 1e-3
    amps, freqs = (0.8, 0.3, 0.05), (1.7, 4.1, 9.3)
    r = 0.4 + sum(a * np.sin(w * t + 0.7 * i) for i, (a, w) in enumerate(zip(amps, freqs)))
    for logged in (r, 2 * np.pi / 4096 * np.round(r / (2 * np.pi / 4096)), r.astype(np.float32)):
        got = spectral_lines(t, logged)
        assert got is not None and len(got[0]) == 3
        np.testing.assert_allclose(got[1], freqs, rtol=3e-3)
        np.testing.assert_allclose(got[0], amps, rtol=0.02)
    # no lines: a set-point step, a ramp, noise, a record of a few samples
    assert spectral_lines(t, np.where(t > 5, 1.0, 0.0)) is None
    assert spectral_lines(t, np.minimum(t, 12.0)) is None
    assert spectral_lines(t, np.random.default_rng(3).standard_normal(t.size)) is None
    assert spectral_lines(t[:10], r[:10]) is None


def test_a_configuration_without_a_reference_takes_its_filter_and_prior_from_the_logged_sines():
    # before: a log identified with no [reference] (every real log: the reference is a column) kept rls's fixed
    # 20 rad/s filter and the prior's unit scale 1, while the same record with its sines named got both from them
    # (zoo seed 1: rls 33 against 39 of 48 plants within 1 %)
    from servoid.assembly import prior_scale
    from servoid.identification import recorded_reference

    raw = _raw("duffing", duration=20.0)
    named = parse_config(raw)
    log = simulate(named)
    bare = {k: v for k, v in raw.items() if k != "reference"}
    derived = recorded_reference(parse_config(bare), log)
    for method in ("rls", "kalman"):
        want, got = method_gains(named, method, 1e-3), method_gains(derived, method, 1e-3)
        # the top sine's frequency to a few per cent (two sines a bin apart, 0.3 rad/s at 20 s, are one lobe)
        assert (got.r1, got.r2) == pytest.approx((want.r1, want.r2), rel=0.05)
        assert got.r1 != FilterConfig.r1
    assert prior_scale(derived) == pytest.approx(prior_scale(named), rel=0.05)
    # identify does it itself, and its result is the named configuration's within the filter's small difference
    a, b = identify(log, named, "rls"), identify(log, parse_config(bare), "rls")
    np.testing.assert_allclose(b.theta, a.theta, rtol=2e-3)
    # and says where its defaults came from
    sines = b.settings["reference"]["sines"]
    assert b.settings["reference"]["from"] == "log" and "reference" not in a.settings
    assert max(sines["frequencies"]) == pytest.approx(max(raw["reference"]["frequencies"]), rel=0.05)
    # a configuration that names its reference keeps it; a log whose reference is a step keeps the fixed filter
    assert recorded_reference(named, log) is named
    step = dataclasses.replace(log, reference=np.where(log.t > 2.0, 0.5, 0.0))
    assert method_gains(recorded_reference(parse_config(bare), step), "rls", 1e-3).r1 == FilterConfig.r1


def test_spectral_lines_read_a_smooth_trajectory_or_an_unresolved_multisine_as_no_sines(monkeypatch):
    # before: point-to-point moves with dwells and a filtered random command passed the window's gates (their power in
    # the lowest lobe, a few bumps above the floor) as 10-14 "lines" up to 20 rad/s, which placed rls's filter and
    # the prior; and a Schroeder multisine of 20 lines closer than the record resolves spent 2900 fits of sines, 3 s
    import servoid.control.reference as reference

    t = np.arange(20000) * 1e-3
    u = np.clip(t % 4.0 / 1.5, 0.0, 1.0)
    moves = np.array([0.0, 1.5, -1.0, 0.5, 2.0])[(t // 4.0).astype(int)] + np.array(
        [1.5, -2.5, 1.5, 1.5, 0.0])[(t // 4.0).astype(int)] * (3 * u ** 2 - 2 * u ** 3)
    rng = np.random.default_rng(3)
    steps = np.sign(rng.standard_normal(t.size // 200)).repeat(200)
    filtered = np.convolve(steps, np.exp(-np.arange(400) * 1e-3 * 4.0) * 4e-3, mode="same")
    k = np.arange(20)
    schroeder = sum(np.sin(w * t - np.pi * i * (i + 1) / 20) for i, w in zip(k, np.linspace(0.5, 6.0, 20)))
    fits = []
    fit = reference._sines_fit
    monkeypatch.setattr(reference, "_sines_fit", lambda *a: fits.append(1) or fit(*a))
    for x in (moves, filtered, schroeder):
        assert reference.spectral_lines(t, x) is None
    assert len(fits) <= reference._FIT_EVALUATIONS + 2 * reference.MAX_LINES
    # a periodic trapezoid is still its harmonics (its fundamental the lowest), as a sum of sines is
    lines = reference.spectral_lines(t, np.clip(1.5 * np.sin(0.5 * np.pi * t), -1, 1))
    assert lines is not None and lines[1][0] == pytest.approx(0.5 * np.pi, rel=1e-3)
