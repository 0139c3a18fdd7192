"""The fused simulate-and-identify kernel of every on-line method equals its readable twin,
``servoid.simulate`` followed by ``servoid.identify`` (the Python classes, sample by sample),
and the sweep takes the fused path where it covers the cell and the Python path elsewhere."""

import copy

import numpy as np
import pytest
from conftest import JIT_DISABLED, example_raw

import servoid
from servoid.estimators.online_kernels import METHOD_CODES
from servoid.experiments import montecarlo
from servoid.experiments.fused import fused_reason, prepare_trial
from servoid.experiments.montecarlo import SweepSpec, run_sweep
from servoid.io.config import parse_config

#: seconds simulated: the pure-Python kernels (NUMBA_DISABLE_JIT=1) run a shorter record
DURATION = 0.9 if JIT_DISABLED else 2.0
EVERY = 7


def _raw(name="servo-benchmark", duration=DURATION, **sections):
    raw = example_raw(name)
    raw["simulation"]["duration"] = duration
    raw["identifier"]["uncertainty"] = "none"
    if JIT_DISABLED:
        # the short record: a faster state-variable filter, whose start-up (waited out to 1e-6 by rls and kalman,
        # 1.38 s at 20 rad/s) ends inside it
        for m in ("rls", "kalman"):
            raw["identifier"].setdefault(m, {}).update({"r1": 56.0, "r2": 1600.0})
    for sec, values in sections.items():
        head, _, sub = sec.partition(".")
        target = raw.setdefault(head, {})
        if sub:
            target = target.setdefault(sub, {})
        target.update(values)
    n = len(raw["plant"]["parameters"])
    for sub, gains in raw["identifier"].items():
        if isinstance(gains, dict) and f"identifier.{sub}" not in sections:
            # a plant of another size: the example's per-parameter lists (gamma, P0 diagonals) no longer fit it
            for key in [k for k, v in gains.items() if isinstance(v, list) and len(v) != n]:
                gains.pop(key)
    return raw


def _both(raw, method, seed=7):
    """The fused trial's history and status, and the Python pipeline's result, on the same noise."""
    cfg = parse_config(copy.deepcopy(raw))
    truth = np.array(cfg.plant.theta, dtype=float)
    kernel = prepare_trial(cfg, method)
    hist = np.full(((kernel.samples + EVERY - 1) // EVERY, cfg.plant.size), np.nan)
    theta, status = kernel.run(truth, np.random.default_rng(seed), EVERY, hist)
    res = servoid.identify(servoid.simulate(cfg, rng=np.random.default_rng(seed)), cfg, method)
    return theta, status, hist, res


@pytest.mark.parametrize("method", list(METHOD_CODES) + ["proposed-corrected"])
def test_fused_trial_equals_simulate_then_identify(method):
    theta, status, hist, res = _both(_raw(sensor={"noise_std": 1e-4}), method)
    # the same per-sample kernels in the same order: equal bit for bit
    np.testing.assert_array_equal(hist, res.history.theta[::EVERY])
    np.testing.assert_array_equal(theta, res.theta)
    assert status == 0 and not res.history.diverged
    assert res.history.active.any() and not np.array_equal(theta, res.theta0)    # it did identify


@pytest.mark.parametrize("name, method, sections", [
    # the derivative source's stage instead of the state-variable filter
    ("servo-benchmark", "rls", {"identifier.rls": {"filter": "none"}}),
    ("servo-benchmark", "kalman", {"identifier.kalman": {"filter": "none"}}),
    ("servo-benchmark", "normalized-gradient", {"identifier.normalized-gradient": {"filter": "none"}}),
    # friction: the filter stage evaluates tanh(100 v) at the differentiator's velocity and waits for it
    ("mass-spring-coulomb", "gradient", {}),
    ("mass-spring-coulomb", "rmc", {}),
    ("mass-spring-coulomb", "kalman", {}),
    # the plant's exact derivatives
    ("servo-benchmark", "proposed", {"identifier.differentiator": {"kind": "exact"}}),
    ("servo-benchmark", "rls", {"identifier.differentiator": {"kind": "exact"}, "identifier.rls": {"filter": "none"}}),
    # a parameter change (the drive's difference velocity runs on through it)
    ("servo-benchmark", "matched", {"simulation": {"change_time": 0.5, "change_theta": [0.4, 80.0, 13.0, 0.6]},
                                    "controller": {"velocity_source": "difference"}}),
    # the estimation system from a given state
    ("servo-benchmark", "proposed-filtered", {"identifier": {"initial_state": [0.01, 0.0]}}),
    # proposed-corrected: its own centred differentiator and shadow on a friction plant, from a given state, and
    # through a parameter change
    ("mass-spring-coulomb", "proposed-corrected", {}),
    ("servo-benchmark", "proposed-corrected", {"identifier": {"initial_state": [0.01, 0.0]}}),
    ("servo-benchmark", "proposed-corrected", {"simulation": {"change_time": 0.5,
                                                              "change_theta": [0.4, 80.0, 13.0, 0.6]}}),
])
def test_fused_trial_equals_the_pipeline_on_every_stage_and_source(name, method, sections):
    theta, status, hist, res = _both(_raw(name, **sections), method)
    np.testing.assert_array_equal(hist, res.history.theta[::EVERY])
    np.testing.assert_array_equal(theta, res.theta)


@pytest.mark.parametrize("name, method, trials", [("servo-benchmark", "kalman", 2), ("mass-spring-coulomb", "rls", 4)])
def test_sweep_takes_the_fused_path_and_it_equals_the_python_path(monkeypatch, name, method, trials):
    """Perturbed true parameters: each trial's record takes its RK4 substeps at its own truth on both paths
    (mass-spring-coulomb sits at the edge of 2 and 3 substeps, so its trials differ)."""
    from servoid.simulation.closed_loop import plant_substeps

    spec = SweepSpec(_raw(name, duration=2.0), trials=trials, seed=4, perturb=0.05, method=method, every=50,
                     keep_history=True)
    fused = run_sweep(spec, cores=1, progress=None)
    calls = []
    monkeypatch.setattr(montecarlo, "fused_reason", lambda cfg, method: calls.append(method) or "forced")
    python = run_sweep(spec, cores=1, progress=None)
    assert set(calls) == {method}
    if name == "mass-spring-coulomb":
        cfg = parse_config(_raw(name, duration=2.0))
        assert len({plant_substeps(cfg.plant, cfg.simulation, t.theta_true) for t in fused.trials}) > 1
    assert "fused kernel" in fused.backend and "Python pipeline" in python.backend
    for a, b in zip(fused.trials, python.trials):
        np.testing.assert_array_equal(a.theta_true, b.theta_true)
        np.testing.assert_array_equal(a.theta, b.theta)
        np.testing.assert_array_equal(a.history, b.history)
        np.testing.assert_array_equal(a.time_to_band, b.time_to_band)
        assert a.status == b.status == 0


def test_what_the_fused_kernel_does_not_cover_is_named():
    cfg = parse_config(_raw())
    assert fused_reason(cfg, "proposed") is None
    assert fused_reason(cfg, "proposed-corrected") is None
    assert "batch-ls" in fused_reason(cfg, "batch-ls")
    jacobi = parse_config(_raw(**{"identifier.differentiator": {"kind": "jacobi"}}))
    assert "jacobi" in fused_reason(jacobi, "rls")
    change = parse_config(_raw(**{"identifier.change": {"enabled": True}}))
    assert "identifier.change" in fused_reason(change, "rls")
    assert "identifier.change" in fused_reason(change, "proposed-corrected")
    with pytest.raises(ValueError, match="batch-ls"):
        prepare_trial(cfg, "batch-ls")


@pytest.mark.parametrize("method", ["rls", "kalman"])
def test_rls_and_kalman_with_their_friction_observer_take_the_fused_kernel(method):
    # a friction model on the auto source: the friction terms read a model observer's velocity, and its growing
    # memory discounts the information after every sample, in the fused kernel as in the record loop
    raw = _raw("mass-spring-coulomb")
    raw["identifier"].pop("differentiator", None)
    cfg = parse_config(raw)
    assert fused_reason(cfg, method) is None
    theta, status, hist, res = _both(raw, method)
    assert "observer" in res.label
    np.testing.assert_array_equal(hist, res.history.theta[::EVERY])
    np.testing.assert_array_equal(theta, res.theta)
    assert status == 0 and not np.array_equal(theta, res.theta0)
    # the observer with the derivative stage instead of the state-variable filter cannot run: refused as the file
    # is read (it reached fused_reason, and the run, before every method table was checked on reading)
    raw["identifier"][method] = {"filter": "none", "velocity": "observer"}
    raw["identifier"]["differentiator"] = {"kind": "algebraic"}
    with pytest.raises(servoid.ConfigError, match="the observer feeds the state-variable filter's friction terms"):
        parse_config(raw)


def test_the_default_method_on_the_auto_source_takes_the_fused_kernel_of_proposed_corrected():
    # a configuration that names no derivative source: proposed runs as proposed-corrected, fused too
    raw = _raw("mass-spring-coulomb")
    raw["identifier"].pop("differentiator", None)
    cfg = parse_config(raw)
    assert fused_reason(cfg, "proposed") is None and prepare_trial(cfg, "proposed").corrected
    theta, status, hist, res = _both(raw, "proposed")
    assert res.settings["runs_as"] == "proposed-corrected"
    np.testing.assert_array_equal(hist, res.history.theta[::EVERY])
    np.testing.assert_array_equal(theta, res.theta)
    assert status == 0 and not np.array_equal(theta, res.theta0)


def test_a_refused_update_flags_the_trial_with_status_2_and_identify_warns():
    # near rest, sin(x) and x are the same column to 1e-7 while lam = 1e-3 per 0.1 s forgets fast: the
    # information matrix's condition number passes 1e13; both paths refuse those steps and go on
    raw = _raw(duration=1.0, reference={"kind": "constant", "value": 1e-3},
               plant={"parameters": ["a", "b", "c", "beta", "k"], "theta": [0.35, 87.0, 13.2, 0.5, 0.0],
                      "regressor": ["-velocity", "input", "-sin(position)", "1", "position"]},
               identifier={"theta0": [0.175, 43.5, 6.6, 0.25, 0.0]},
               **{"identifier.rls": {"lam": 1e-3, "filter": "none"}})
    raw["reference"].pop("name")
    cfg = parse_config(raw)
    kernel = prepare_trial(cfg, "rls")
    hist = np.full(((kernel.samples + 99) // 100, 5), np.nan)
    theta, status = kernel.run(np.array(cfg.plant.theta), np.random.default_rng(0), 100, hist)
    assert status == 2
    assert np.isfinite(hist).all() and np.array_equal(hist[-1], theta)
    res = servoid.identify(servoid.simulate(cfg, rng=np.random.default_rng(0)), cfg, "rls")
    refused = res.settings["refused_updates"]
    assert 0 < refused < len(res.t)
    assert any(f"refused on {refused} of {len(res.t)} samples" in w for w in res.warnings)
    # the same samples refused on both paths: the same estimates
    np.testing.assert_allclose(res.theta, theta, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("method", ["proposed", "rls", "proposed-corrected"])
def test_a_worker_calls_the_kernel_with_the_argument_types_the_parent_compiled(method):
    """Local sweep workers receive the trial's arrays pickled, and unpickled arrays are writable: a read-only
    array in the parent is another numba type, for which every worker compiled the whole kernel again (a cold
    2-core sweep took 38.6 s instead of 21.0 s)."""
    import pickle

    import numba

    kernel = prepare_trial(parse_config(_raw()), method)
    for part in ("plant", "reference", "source", "method"):
        for a in getattr(kernel, part):
            if isinstance(a, np.ndarray):
                assert numba.typeof(a) == numba.typeof(pickle.loads(pickle.dumps(a))), (part, a.shape)


@pytest.mark.parametrize("method", ["proposed", "proposed-corrected", "proposed-filtered", "rls"])
def test_refused_updates_are_counted_alike_by_the_compiled_run_and_the_per_sample_path(method):
    """A record that loses the information matrix's definiteness (near rest, sin(x) and x one column; lam = 1e-3
    per 0.1 s): no method raises; the compiled run (the kernel hands the refused sample back) and the per-sample
    streaming path refuse the same samples and end with the same estimates, and the result warns."""
    from servoid.identification import identify_streaming

    raw = _raw(duration=1.0, reference={"kind": "constant", "value": 1e-3},
               plant={"parameters": ["a", "b", "c", "beta", "k"], "theta": [0.35, 87.0, 13.2, 0.5, 0.0],
                      "regressor": ["-velocity", "input", "-sin(position)", "1", "position"]},
               identifier={"theta0": [0.175, 43.5, 6.6, 0.25, 0.0]},
               **{f"identifier.{method}": {"lam": 1e-3, **({"filter": "none"} if method == "rls" else {})}})
    raw["reference"].pop("name")
    if method != "proposed":
        raw["identifier"].pop("differentiator", None)
    cfg = parse_config(raw)
    log = servoid.simulate(cfg, rng=np.random.default_rng(0))
    res = servoid.identify(log, cfg, method)
    refused = res.settings["refused_updates"]
    assert 0 < refused < len(log)
    assert any(f"refused on {refused} of {len(log)} samples" in w for w in res.warnings)
    streamed = identify_streaming(log, cfg, method)
    assert streamed.settings["refused_updates"] == refused
    np.testing.assert_array_equal(streamed.theta, res.theta)


def test_a_divergence_on_the_sample_whose_update_was_refused_is_reported():
    """Zoo seed 41's duffing-024 (matched): the estimates run away and, on one sample, the estimation system
    diverges while that sample's update is refused (status INFO_FAILED): the divergence is still named, and
    the compiled run and the per-sample path agree."""
    from servoid.experiments.zoo import draw_plants
    from servoid.identification import identify_streaming

    raw = copy.deepcopy(draw_plants(25, 41)[24].raw)
    raw["identifier"]["uncertainty"] = "none"
    raw["simulation"]["duration"] = 1.0
    # the prior of the run that found it, 1e4 (|theta0| + 1e-3 max |theta0|)^2, before the unit scale and the
    # zero-only floor of 2026-12-24 (with them this plant no longer runs away)
    th0 = np.abs(np.array(raw["identifier"]["theta0"], dtype=float))
    raw["identifier"]["matched"] = {"P0": (1e4 * (th0 + 1e-3 * th0.max()) ** 2).tolist()}
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    res = servoid.identify(log, cfg, "matched")
    assert res.settings["refused_updates"] >= 1
    assert res.history.diverged.startswith("the estimation system diverged")
    assert res.warnings[0].startswith("the estimation system diverged")
    streamed = identify_streaming(log, cfg, "matched")
    assert streamed.warnings[0].startswith("the estimation system diverged")
    np.testing.assert_array_equal(streamed.theta, res.theta)
