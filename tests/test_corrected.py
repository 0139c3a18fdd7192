"""proposed-corrected: centred Jacobi derivatives with a shadow truncation correction (estimators/corrected.py)."""
import copy
import math

import numpy as np
import pytest
from conftest import JIT_DISABLED

from servoid.api import identify, simulate
from servoid.errors import ServoidError
from servoid.identification import identify_streaming
from servoid.io.log import Log
from servoid.experiments.zoo import draw_plants
from servoid.identification import build_estimator
from servoid.io.config import parse_config


def _plant(i=2, ideal=False):
    p = draw_plants(3, 1, duration=(20, 20))[i]
    raw = copy.deepcopy(p.raw)
    raw["identifier"]["uncertainty"] = "none"
    # the estimator's own behaviour at the rule's weights (the choice on twins is tests/test_weight_choice.py's)
    raw["identifier"]["weights"] = "rule"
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


def _twin(cfg, log, initial_state=None):
    from servoid.estimators.corrected import CorrectedProposedReference
    from servoid.identification import method_gains

    gains = method_gains(cfg, "proposed-corrected", log.sample_time)
    return CorrectedProposedReference(cfg.plant.phi, log.sample_time, gains, cfg.theta0(), controller=cfg.controller,
                                      initial_state=initial_state)


def _columns(log):
    nan = np.full(len(log), np.nan)
    return log.position, nan, nan, log.input, log.reference, log.reference_velocity_or_zeros(True)


def _worst(theta, truth):
    return float(np.max(np.abs(theta - truth) / np.abs(truth)))


@pytest.mark.parametrize("i", [0, 1])
def test_compiled_kernel_equals_the_python_twin(i):
    """The compiled step and the readable per-sample class agree on a record that starts and converges."""
    cfg, log = _plant(i)                                 # servo with gravity; joint with sharp Coulomb friction
    n = 6000 if JIT_DISABLED else len(log)
    log = Log(**{k: v[:n] for k, v in log.columns.items()})
    est = build_estimator(cfg, log.sample_time, "proposed-corrected")
    assert est.method == "proposed-corrected" and est.needs_derivatives is False
    twin = _twin(cfg, log)
    h1, h2 = est.run(*_columns(log)), twin.run(*_columns(log))
    np.testing.assert_array_equal(h1.active, h2.active)
    assert h1.active[-1] and not h1.active[: est.D].any()
    np.testing.assert_allclose(h1.theta, h2.theta, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(h1.error[h1.active], h2.error[h2.active], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(h1.extras["target"][h1.active], h2.extras["target"][h2.active], rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(est.info.X, twin.info.X, rtol=1e-12)
    # it converged on the way: from about 40 % off to within 2 %
    truth = np.array(cfg.plant.theta)
    assert _worst(est.theta0, truth) > 0.3 and _worst(h1.theta[-1], truth) < 0.02


def test_kernel_equals_twin_with_an_initial_state_and_skipped_samples():
    """The user's initial state and the fault guard's skips take the same path in both."""
    cfg, log = _plant(1)
    n = 3000 if JIT_DISABLED else 8000
    log = Log(**{k: v[:n] for k, v in log.columns.items()})
    x0 = (float(log.position[0]), 0.1)
    from servoid.estimators.corrected import CorrectedProposedIdentifier
    from servoid.identification import method_gains

    gains = method_gains(cfg, "proposed-corrected", log.sample_time)
    est = CorrectedProposedIdentifier(cfg.plant.phi, log.sample_time, gains, cfg.theta0(), controller=cfg.controller,
                                      initial_state=x0)
    twin = _twin(cfg, log, initial_state=x0)
    skipped = set(range(est.D - 5, est.D + 40)) | set(range(n // 2, n // 2 + est.memory))
    cols = _columns(log)
    for e in (est, twin):
        e.reset()
    for k in range(n):
        row = [c[k] for c in cols]
        for e in (est, twin):
            e.skip_next = k in skipped
            e.update(*row)
            assert not e.skip_next                       # consumed by the call
        assert (math.isnan(est.error) and math.isnan(twin.error)) or est.error == pytest.approx(twin.error, rel=1e-12)
        if k in skipped:
            assert math.isnan(est.error)
    np.testing.assert_allclose(est.theta, twin.theta, rtol=1e-12)
    np.testing.assert_allclose(est.ths, twin.ths, rtol=1e-12)



def test_a_user_initial_state_is_carried_to_the_late_start_by_the_shadow():
    """The user's ``initial_state`` is for the record's first sample; the estimation system starts a half window
    later, where the shadow (started from that state, theta0 in its own PD loop) has carried it.  Applied as it
    was at the late start, a state of [x(0), 0] left a pendulum 230 % off."""
    cfg, log = _plant(0)
    n = 4000 if JIT_DISABLED else len(log)
    log = Log(**{k: v[:n] for k, v in log.columns.items()})
    x0 = (float(log.position[0]), 0.0)
    from servoid.estimators.corrected import CorrectedProposedIdentifier
    from servoid.estimators.corrected_kernels import CS_STARTED
    from servoid.estimators.kernels import ST_W1, ST_W2
    from servoid.identification import method_gains

    gains = method_gains(cfg, "proposed-corrected", log.sample_time)
    est = CorrectedProposedIdentifier(cfg.plant.phi, log.sample_time, gains, cfg.theta0(), controller=cfg.controller,
                                      initial_state=x0)
    twin = _twin(cfg, log, initial_state=x0)
    cols = _columns(log)
    carried = None
    for k in range(n):
        row = [c[k] for c in cols]
        waiting = est.cstate[CS_STARTED] == 0.0
        # the shadow's (w2, w2', w1) at the sample this call compares
        held = est.sbuf[(k - est.D) % (est.D + 1)].copy()
        est.update(*row)
        twin.update(*row)
        if waiting and est.cstate[CS_STARTED] != 0.0:
            carried = held
            # started there and advanced one sample: within one sample's motion of the carried state
            h = log.sample_time
            assert abs(est.state[ST_W1] - carried[2]) <= 2 * h * abs(carried[0]) + 1e-9
            assert abs(est.state[ST_W2] - carried[0]) <= 2 * h * abs(carried[1]) + 1e-9
            assert est.state[ST_W1] == pytest.approx(twin.state[ST_W1], rel=1e-12)
    # the plant moved by then: the carried state is not the given one
    assert carried is not None and abs(carried[0] - x0[1]) > 1e-2
    np.testing.assert_allclose(est.theta, twin.theta, rtol=1e-12)
    if not JIT_DISABLED:
        assert _worst(est.theta, np.array(cfg.plant.theta)) < 0.02


def test_run_is_reset_and_a_loop_of_update():
    cfg, log = _plant(1)
    log = Log(**{k: v[:1500] for k, v in log.columns.items()})
    est = build_estimator(cfg, log.sample_time, "proposed-corrected")
    hist = est.run(*_columns(log))
    est.run(*_columns(log))                              # a second run starts afresh
    est.reset()
    cols = _columns(log)
    rows = np.array([est.update(*[c[k] for c in cols]).copy() for k in range(len(log))])
    np.testing.assert_array_equal(rows, hist.theta)


@pytest.mark.parametrize("broken", [math.inf, math.nan])
def test_a_shadow_that_leaves_the_finite_numbers_is_refused_by_kernel_and_twin(broken):
    """The shadow's estimates diverged (inf, or NaN, which also marks a shadow not yet started): the next sample
    raises in the kernel and in the twin, naming it, instead of restarting the shadow at the plant."""
    cfg, log = _plant(1)
    cols = _columns(log)
    for e in (build_estimator(cfg, log.sample_time, "proposed-corrected"), _twin(cfg, log)):
        e.reset()
        for k in range(600):
            e.update(*[c[k] for c in cols])
        e.ths[:] = broken
        e.update(*[c[600] for c in cols])
        with pytest.raises(ServoidError, match="shadow estimation system's position is not finite at sample 601"):
            e.update(*[c[601] for c in cols])


def test_a_non_finite_position_is_refused_naming_it():
    cfg, log = _plant(1)
    est = build_estimator(cfg, log.sample_time, "proposed-corrected")
    with pytest.raises(ServoidError, match="position = nan at sample 0"):
        est.update(math.nan, math.nan, math.nan, 0.0, 0.0, 0.0)


def test_streaming_equals_identify_and_resumes_from_a_checkpoint(tmp_path):
    cfg, log = _plant(1)
    n = 2500 if JIT_DISABLED else 6000
    log = Log(**{k: v[:n] for k, v in log.columns.items()})
    batch = identify(log, cfg, "proposed-corrected")
    ck = tmp_path / "ck.npz"
    res = identify_streaming(log, cfg, "proposed-corrected", checkpoint=ck, checkpoint_every=700)
    np.testing.assert_array_equal(res.theta, batch.theta)
    np.testing.assert_array_equal(res.history.active, batch.history.active)
    first = Log(**{k: v[: n // 2 + 13] for k, v in log.columns.items()})
    identify_streaming(first, cfg, "proposed-corrected", checkpoint=ck)
    resumed = identify_streaming(log, cfg, "proposed-corrected", resume=ck)
    np.testing.assert_array_equal(resumed.theta, batch.theta)
    assert resumed.settings["resumed_at"] == n // 2 + 13


def test_dropouts_skip_the_updates_whose_windows_hold_them():
    cfg, log = _plant(1)
    n = 3000 if JIT_DISABLED else 10000
    log = Log(**{k: v[:n] for k, v in log.columns.items()})
    x = log.position.copy()
    gap = slice(n // 2, n // 2 + 30)                     # longer than [faults] max_gap: held, not bridged
    x[gap] = np.nan
    res = identify(Log(**dict(log.columns, position=x), nan_columns=("position",)), cfg, "proposed-corrected")
    est = build_estimator(cfg, log.sample_time, "proposed-corrected")
    assert res.settings["faults"]["dropouts"] == 30
    active = res.history.active
    # the calls whose windows (2 D + 1 samples) contain a held sample compare sample k - D: none updates
    first = gap.start + 10                               # the first held (not bridged) sample, max_gap = 10
    assert not active[first: gap.stop + est.memory - 1].any()
    assert active[first - 1] and active[gap.stop + est.memory + 1:].all()
    assert np.all(np.isfinite(res.theta))


def test_a_checkpoint_inside_a_dropout_gap_resumes_bit_identically(tmp_path):
    cfg, log = _plant(1)
    n = 2500 if JIT_DISABLED else 6000
    cols = {k: v[:n] for k, v in log.columns.items()}
    x = cols["position"].copy()
    x[n // 2: n // 2 + 30] = np.nan                      # held after max_gap: the skips straddle the checkpoint
    x[n // 5] = np.nan                                   # bridged
    cols["position"] = x
    whole = identify_streaming(Log(**cols, nan_columns=("position",)), cfg, "proposed-corrected")
    ck = tmp_path / "ck.npz"
    cut = n // 2 + 15
    identify_streaming(Log(**{k: v[:cut] for k, v in cols.items()}, nan_columns=("position",)), cfg,
                       "proposed-corrected", checkpoint=ck)
    resumed = identify_streaming(Log(**cols, nan_columns=("position",)), cfg, "proposed-corrected", resume=ck)
    np.testing.assert_array_equal(resumed.theta, whole.theta)
    assert resumed.settings["faults"] == whole.settings["faults"] and whole.settings["faults"]["skipped"] > 0


def test_proposed_with_the_auto_source_runs_as_proposed_corrected_and_the_algebraic_source_as_published():
    """``[identifier.differentiator] kind = "auto"`` (the default): "proposed" is the published update on the
    centred, shadow-corrected source, bit-identical to "proposed-corrected" with [identifier.proposed]'s gains;
    every example names its source, and kind = "algebraic" runs the published method on the paper's source."""
    from servoid.assembly import resolve_method
    from servoid.estimators.corrected import CorrectedProposedIdentifier
    from servoid.estimators.proposed import ProposedIdentifier
    from servoid.experiments.fused import fused_reason

    raw = copy.deepcopy(draw_plants(1, 2, duration=(3.0, 3.0))[0].raw)
    raw["identifier"]["uncertainty"] = "none"
    raw["identifier"]["proposed"] = {"lam": 0.9995}
    cfg = parse_config(raw)
    assert cfg.identifier.differentiator.kind == "auto"
    ran, name = resolve_method(cfg, "proposed")
    assert name == "proposed-corrected" and ran.identifier.gains["proposed-corrected"]["lam"] == 0.9995
    est = build_estimator(cfg, 1e-3, "proposed")
    assert isinstance(est, CorrectedProposedIdentifier) and est.config.lam == 0.9995
    assert resolve_method(cfg, "rls") == (cfg, "rls")
    # the sweep runs it in proposed-corrected's own fused kernel
    assert fused_reason(cfg, "proposed") is None
    log = simulate(cfg)
    a, b = identify(log, cfg, "proposed"), identify(log, ran, "proposed-corrected")
    assert a.method == "proposed" and a.label == b.label and a.settings["runs_as"] == "proposed-corrected"
    assert np.array_equal(a.history.theta, b.history.theta)
    raw["identifier"]["differentiator"] = {"kind": "algebraic"}
    paper = parse_config(raw)
    assert type(build_estimator(paper, 1e-3, "proposed")) is ProposedIdentifier
    assert not np.array_equal(identify(log, paper, "proposed").theta, a.theta)


def test_the_shadow_is_quantized_with_the_configured_sensor_step_and_bad_steps_name_the_field():
    from servoid.errors import ConfigError
    from servoid.estimators.corrected import CorrectedConfig
    from servoid.identification import method_gains

    cfg, _ = _plant(1)
    assert cfg.sensor.step > 0
    assert method_gains(cfg, "proposed-corrected").quantum == cfg.sensor.step
    assert method_gains(cfg, "proposed").quantum == cfg.sensor.step       # proposed on the auto source
    raw = copy.deepcopy(draw_plants(3, 1)[1].raw)
    raw["sensor"] = {}
    assert method_gains(parse_config(raw), "proposed-corrected").quantum == 0.0
    raw["identifier"]["proposed-corrected"] = {"quantum": 0.0}
    assert method_gains(parse_config(raw), "proposed-corrected").quantum == 0.0
    for bad in (-1e-3, math.nan, True):
        with pytest.raises(ConfigError, match=r"identifier\.proposed-corrected\.quantum"):
            CorrectedConfig(quantum=bad)
    with pytest.raises(ConfigError, match=r"identifier\.proposed-corrected\.offset_tau"):
        CorrectedConfig(offset_tau=0.0)


@pytest.mark.skipif(JIT_DISABLED, reason="a full 20-30 s record through the per-sample Python kernel")
def test_a_shadow_measured_like_the_plant_removes_the_quantization_error():
    """Zoo seed 1's unbalanced joint (5 parameters, atan(30 v) friction, a coarse encoder): with the shadow
    rounded to the sensor's grid the worst error falls well below what the unrounded shadow leaves."""
    p = draw_plants(5, 1)[4]
    raw = copy.deepcopy(p.raw)
    raw["identifier"]["uncertainty"] = "none"
    raw["identifier"]["weights"] = "rule"
    cfg = parse_config(raw)
    log = simulate(cfg)
    truth = np.array(cfg.plant.theta)
    on = identify(log, cfg, "proposed")
    raw["identifier"]["proposed-corrected"] = {"quantum": 0.0}
    off = identify(log, parse_config(raw), "proposed")
    assert on.settings["gains"]["quantum"] == cfg.sensor.step and off.settings["gains"]["quantum"] == 0.0
    assert _worst(on.theta, truth) < 0.005 and _worst(on.theta, truth) < 0.25 * _worst(off.theta, truth), \
        (on.theta, off.theta, truth)


@pytest.mark.parametrize("method", ["proposed", "batch-ls"])
def test_a_sensor_step_that_does_not_match_the_record_is_warned(method):
    """A noise-free 2000-count record configured as 500 counts (the lines, not the counts after quadrature): the
    rounding uses a wrong grid and the result says so; the right step, or a grid shifted by a joint zero, does not."""
    import dataclasses

    from servoid.sensing.encoder import grid_mismatch

    raw = copy.deepcopy(draw_plants(2, 1, duration=(3.0, 3.0))[1].raw)
    raw["identifier"]["uncertainty"] = "none"
    raw["sensor"] = {"encoder_ppr": 2000}
    log = simulate(parse_config(raw))
    right = identify(log, parse_config(raw), method)
    assert not any(w.startswith("sensor:") for w in right.warnings), right.warnings
    shifted = dataclasses.replace(log, position=log.position + 0.37 * 2 * math.pi / 2000)
    assert grid_mismatch(shifted.position, 2 * math.pi / 2000) is None
    raw["sensor"] = {"encoder_ppr": 500}
    wrong = identify(log, parse_config(raw), method)
    msg = [w for w in wrong.warnings if w.startswith("sensor:")]
    assert len(msg) == 1 and "encoder_ppr" in msg[0] and "0.25 steps" in msg[0], wrong.warnings
    raw["sensor"] = {"encoder_ppr": 500, "noise_std": 1e-4}               # a noisy configured sensor: not checked
    assert grid_mismatch(log.position, 2 * math.pi / 500, 1e-4) is None


def test_the_python_twins_add_floats_in_index_order_as_the_kernels_do():
    # before: the shadow's w_s2' = theta_s . phi_s was sum(t * f ...), which Python 3.12 and later add with
    # compensation: the twin then differed from the kernel's plain loop by 1e-12 (test_compiled_kernel_equals_...
    # failed on 3.12 and 3.13 only).  No builtin sum() of products (a dot product) in the estimators' Python code
    import ast
    from pathlib import Path

    import servoid.estimators

    folder = Path(servoid.estimators.__file__).parent
    calls = [f"{path.name}:{node.lineno}" for path in sorted(folder.glob("*.py"))
             for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
             if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "sum"
             and node.args and isinstance(node.args[0], ast.GeneratorExp)
             and isinstance(node.args[0].elt, ast.BinOp) and isinstance(node.args[0].elt.op, ast.Mult)]
    assert calls == [], f"builtin sum() of products (compensated from Python 3.12 on, unlike the kernels' loops) at {calls}"


@pytest.mark.parametrize("window, ok", [(0.004, False), (0.008, True)])
def test_a_window_shorter_than_the_stencil_is_refused_naming_its_keys(window, ok):
    # a 4-sample window (4 ms at 1 kHz, or the default 0.4 s at a 2 s sample time) failed inside the weights:
    # "window_samples = 4: the window must span at least degree = 7 sample intervals", naming no key
    from conftest import example_raw

    from servoid.errors import ConfigError

    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = 0.3
    raw["identifier"]["proposed-corrected"] = {"window": window}
    cfg = parse_config(raw)
    if ok:
        est = build_estimator(cfg, cfg.simulation.sample_time, "proposed-corrected")
        assert 2 * est.D == 8
        return
    with pytest.raises(ConfigError, match=r"identifier\.proposed-corrected\.window = 0\.004: the centred Jacobi window "
                                          r"is 4 samples at the record's sample time 0\.001 s, fewer than the 7 .* at "
                                          r"least 0\.008 s \(8 samples; for proposed on its default source, "
                                          r"\[identifier\.differentiator\] window\)"):
        build_estimator(cfg, cfg.simulation.sample_time, "proposed-corrected")
