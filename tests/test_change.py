"""Abrupt-change detection and directional forgetting along the load (``servoid.estimators.change``)."""

import copy
import math
import re

import numpy as np
import pytest
from conftest import config_from, slow_without_jit

import servoid
from servoid.checkpoint import load_checkpoint, save_checkpoint
from servoid.errors import ConfigError
from servoid.estimators.change import ChangeConfig, ChangeDetector, forget_along
from servoid.experiments.metrics import time_to_band
from servoid.identification import OnlineIdentifier

TRUE = np.array([0.35, 87.0, 13.2, 0.5])


def _random_spd(rng, p):
    A = rng.standard_normal((p, p)) * np.logspace(-3, 3, p)
    return A @ A.T + 1e-6 * np.eye(p)


@pytest.mark.parametrize("keep", [1e-12, 1e-4, 0.3, 1.0])
def test_forget_along_is_spd_keeps_theta_and_scales_only_its_direction(rng, keep):
    for p in (2, 4, 6):
        X = _random_spd(rng, p)
        theta = rng.standard_normal(p) * np.logspace(-2, 2, p)
        X1, F1 = X.copy(), np.zeros(p)
        assert forget_along(X1, F1, theta, keep)
        np.testing.assert_array_equal(X1, X1.T)
        assert np.linalg.eigvalsh(X1)[0] > 0, "X(+) must stay positive definite"
        # F(+) = X(+) theta: the estimate is theta itself
        np.testing.assert_allclose(F1, X1 @ theta, rtol=1e-12, atol=1e-14 * np.abs(X1).max() * np.abs(theta).max())
        # the information along theta is multiplied by keep ...
        q = theta @ X @ theta
        assert theta @ X1 @ theta == pytest.approx(keep * q, rel=1e-6, abs=1e-12 * q)
        # ... and every direction X-orthogonal to theta keeps its information
        v = X @ theta
        w = rng.standard_normal(p)
        w -= (w @ v) / (v @ v) * v
        np.testing.assert_allclose(X1 @ w, X @ w, rtol=1e-7, atol=1e-10 * np.linalg.norm(X, 2) * np.linalg.norm(w))


def test_forget_along_refuses_a_direction_without_information():
    X, F = np.eye(3), np.ones(3)
    assert not forget_along(X, F, np.zeros(3), 1e-4)
    np.testing.assert_array_equal(X, np.eye(3))
    np.testing.assert_array_equal(F, np.ones(3))


def _feed(det, residuals, theta, X, F):
    return [k for k, r in enumerate(residuals) if det.after_update(r, theta, X, F)]


def test_a_jump_of_the_residual_is_detected_and_rolled_back(rng):
    h = 1e-3
    det = ChangeDetector(ChangeConfig(enabled=True, settle=0.2), h, 2)
    n1, n2 = 8000, 2000
    res = np.concatenate([rng.standard_normal(n1), 10.0 * rng.standard_normal(n2)])
    theta, X, F = np.array([1.0, 2.0]), np.eye(2) * 1e3, np.zeros(2)
    rolled = []
    for k, r in enumerate(res):
        if k == n1:
            theta[:] = (5.0, -5.0)  # what the update does to the estimates between the change and its detection
        if det.after_update(r, theta, X, F):
            rolled.append(k)
    assert det.count == 1
    assert 0 <= det.first - n1 < 0.1 / h, "detected within 0.1 s"
    assert rolled == [det.first + 200], "rolled back settle = 0.2 s after the detection"
    np.testing.assert_array_equal(theta, [1.0, 2.0])  # back to the estimates from before the change
    assert theta @ X @ theta == pytest.approx(1e-4 * 5e3)


@pytest.mark.parametrize("kind", ["white", "bursty"])
def test_a_stationary_residual_raises_no_change(rng, kind):
    h = 1e-3
    det = ChangeDetector(ChangeConfig(enabled=True), h, 2)
    n = 60000
    res = rng.standard_normal(n)
    if kind == "bursty":
        # a friction reversal every 1.3 s: 30 ms bursts of 6 times the usual residual
        t = np.arange(n) * h
        res = np.where((t % 1.3) < 0.03, 6.0 * res, res)
    res[::7] = np.nan  # samples where the estimator did not update only pass time
    _feed(det, res, np.ones(2), np.eye(2), np.zeros(2))
    assert det.count == 0
    assert det.k == n


def test_the_detector_needs_the_warmup(rng):
    det = ChangeDetector(ChangeConfig(enabled=True, warmup=3.0), 1e-3, 1)
    res = np.concatenate([rng.standard_normal(1000), 50 * rng.standard_normal(1000)])
    assert _feed(det, res, np.ones(1), np.eye(1), np.zeros(1)) == []


@pytest.mark.parametrize("key,value", [("threshold", 1.0), ("margin", 0.5), ("keep", 0.0), ("keep", 1.5),
                                       ("tau_short", 0.0), ("tau_short", 5.0), ("hold", -1.0), ("settle", -0.1),
                                       ("warmup", math.nan), ("enabled", "yes")])
def test_bad_change_settings_name_the_field(key, value):
    with pytest.raises(ConfigError, match=f"identifier.change.{key}"):
        ChangeConfig(**{key: value})


def test_change_section_is_validated_in_the_config():
    with pytest.raises(ConfigError, match="identifier.change.treshold"):
        config_from("servo-benchmark", **{"identifier.change": {"treshold": 3}})
    cfg = config_from("servo-benchmark", identifier={"method": "kalman"}, **{"identifier.change": {"enabled": True}})
    log = servoid.simulate(config_from("servo-benchmark", simulation={"duration": 1.0}))
    with pytest.raises(ConfigError, match="identifier.change.enabled"):
        servoid.identify(log, cfg)


def _load_change(on: bool, duration=8.0, method="rls"):
    return config_from("servo-benchmark",
                       simulation={"duration": duration, "change_time": 5.0, "change_theta": list(TRUE / 2)},
                       identifier={"method": method, "uncertainty": "none"}, **{"identifier.change": {"enabled": on}})


def test_rls_recovers_a_doubled_inertia_within_two_seconds_only_with_change_detection():
    on, off = _load_change(True), _load_change(False)
    log = servoid.simulate(on)
    assert np.array_equal(log.position, servoid.simulate(off).position)
    k = np.searchsorted(log.t, 7.0)
    err = {}
    for name, cfg in (("on", on), ("off", off)):
        res = servoid.identify(log, cfg)
        err[name] = np.abs(res.history.theta[k:] / (TRUE / 2) - 1).max()
        if name == "on":
            assert any("the plant changed at t = 5." in w for w in res.warnings)
            k5 = np.searchsorted(log.t, 5.0)
            back = time_to_band(log.t[k5:], res.history.theta[k5:], TRUE / 2) - 5.0
            assert np.all(back < 1.0), f"README: back within 2 % in under a second ({back} s)"
    assert err["on"] < 0.02, f"every estimate within 2 % from 2 s after the change on (worst {100 * err['on']:.2f} %)"
    assert err["off"] > 0.2, "without the detector the old plant's information holds the estimates back"


def test_on_a_constant_plant_the_detector_changes_nothing():
    cfg_on = config_from("servo-benchmark", simulation={"duration": 8.0}, identifier={"method": "rls", "uncertainty": "none"},
                         **{"identifier.change": {"enabled": True}})
    cfg_off = config_from("servo-benchmark", simulation={"duration": 8.0}, identifier={"method": "rls", "uncertainty": "none"})
    log = servoid.simulate(cfg_on)
    a, b = servoid.identify(log, cfg_on), servoid.identify(log, cfg_off)
    np.testing.assert_array_equal(a.history.theta, b.history.theta)
    assert not any("plant changed" in w for w in a.warnings)


def _stream(ident, log, lo, hi):
    rv = log.reference_velocity_or_zeros(True)
    for k in range(lo, hi):
        ident.update(log.position[k], log.input[k], log.reference[k], rv[k])


def _resumed(tmp_path, cfg, log, method, cut):
    """An identifier fed up to ``cut``, checkpointed, and a fresh one resumed from it and fed to the end."""
    first = OnlineIdentifier(cfg, log.sample_time, method)
    _stream(first, log, 0, cut)
    save_checkpoint(tmp_path / "ck.npz", first, sample=cut, config=cfg, method=method)
    second = OnlineIdentifier(cfg, log.sample_time, method)
    assert load_checkpoint(tmp_path / "ck.npz", second, config=cfg, method=method) == cut
    state = first.estimator.change
    _stream(second, log, cut, len(log))
    return state, second


def test_a_checkpoint_across_the_change_resumes_bit_identically(tmp_path):
    cfg = _load_change(True, duration=7.0)
    log = servoid.simulate(cfg)
    whole = OnlineIdentifier(cfg, log.sample_time, "rls")
    _stream(whole, log, 0, len(log))
    assert whole.estimator.change.count == 1
    cut = whole.estimator.change.first + 100  # after the detection, before the roll-back
    at_cut, second = _resumed(tmp_path, cfg, log, "rls", cut)
    assert at_cut.pending > 0
    np.testing.assert_array_equal(second.theta, whole.theta)
    np.testing.assert_array_equal(second.estimator.info.X, whole.estimator.info.X)
    assert second.estimator.change.count == 1


def test_settle_time_is_the_last_exit_from_the_band():
    from servoid.experiments.load_change import settle_time

    t = np.arange(10) * 0.5
    truth = np.ones((10, 1))
    est = np.array([1.0, 1.0, 3.0, 1.5, 1.01, 1.3, 1.0, 1.0, 1.01, 1.0])[:, None]
    assert settle_time(t, est, truth, 1.0, 0.02) == pytest.approx(3.0 - 1.0)  # in the band from t = 3.0 on
    assert settle_time(t, np.ones((10, 1)), truth, 1.0, 0.02) == 0.0
    est[-1] = 2.0
    assert settle_time(t, est, truth, 1.0, 0.02) == math.inf


@pytest.mark.parametrize("argv,match", [(["--factor", "1"], "--factor 1"), (["--methods", "batch-ls"], "batch-ls"),
                                        (["--plants", "-1"], "--plants -1")])
def test_load_change_command_refuses_bad_options_before_working(argv, match, capsys):
    from servoid.cli import main

    assert main(["load-change", "--quiet", *argv]) == 2
    assert match in capsys.readouterr().err


def test_the_truth_after_a_simulated_change_is_the_changed_plant():
    cfg = _load_change(True)
    assert cfg.truth_at(4.999) == tuple(TRUE)
    assert cfg.truth_at(5.0) == tuple(TRUE / 2)
    res = servoid.identify(servoid.simulate(cfg), cfg)
    np.testing.assert_allclose(res.truth, TRUE / 2)
    assert np.abs(res.errors_percent).max() < 2.0
    assert res.settings["change"]["count"] == 1 and res.settings["change"]["times"][0] > 5.0


@pytest.mark.parametrize("method,settle", [("rls", math.log(100.0) / 10.0),  # the SVF r2/(s^2 + 20 s + 400)
                                           # the proposed family waits for its scale probe's SVF (the same filter)
                                           ("proposed", math.log(100.0) / 10.0),
                                           ("proposed-corrected", math.log(100.0) / 10.0)])
def test_the_derived_settle_is_the_regression_memory_in_seconds(method, settle):
    from servoid.assembly import build_estimator

    cfg = config_from("servo-benchmark", **{"identifier.change": {"enabled": True}})
    assert build_estimator(cfg, 1e-3, method).change.config.settle == pytest.approx(settle)


def _reseed(kind="algebraic", duration=16.0):
    extra = {"identifier.differentiator": {"kind": "exact"}} if kind == "exact" else {}
    cfg = config_from("servo-benchmark",
                      simulation={"duration": duration, "change_time": 10.0, "change_theta": list(TRUE / 2)},
                      identifier={"method": "proposed", "uncertainty": "none"},
                      **{"identifier.change": {"enabled": True}}, **extra)
    log = servoid.simulate(cfg)
    return cfg, log, servoid.identify(log, cfg)


@pytest.mark.parametrize("kind", ["algebraic", "exact"])
def test_the_proposed_method_is_reseeded_from_the_scale_fit_and_held_while_it_reconverges(kind):
    from servoid.assembly import build_estimator

    cfg, log, res = _reseed(kind)
    ch = res.settings["change"]
    assert ch["count"] == 1 and 10.0 < ch["first"] < 10.2, "detected within 0.2 s"
    # the probe's common scale is the inverse of the inertia ratio
    assert ch["scales"][0] == pytest.approx(0.5, rel=0.01)
    said = [re.search(r"inertia changed by a factor of about ([0-9.]+)", w) for w in res.warnings]
    assert [float(m.group(1)) for m in said if m] == [pytest.approx(2.0, rel=0.01)]
    th, t = res.history.theta, log.t
    k_det = int(np.searchsorted(t, ch["first"]))
    det = build_estimator(cfg, log.sample_time).change
    # the re-seed follows the filter's settling and the window; the estimator ran on meanwhile
    k_seed = k_det + det._settle + det.probe.window
    assert np.any(th[k_det:k_seed] != th[k_det])
    k_free = k_seed + np.nonzero(np.any(th[k_seed + 1:] != th[k_seed], axis=1))[0][0] + 1
    assert t[k_seed] - 10.0 < 1.2
    err = np.abs(th / (TRUE / 2) - 1).max(axis=1)
    assert err[k_seed] < 0.01, f"re-seeded within 1 % of the new plant ({100 * err[k_seed]:.2f} %)"
    # then held while the estimation system converges: ln(100) / (zeta wn) of the re-seeded loop, at most tau
    hold = det.probe.converge_time(th[k_seed])
    assert (k_free - k_seed) * log.sample_time == pytest.approx(hold, abs=2e-3)
    if kind == "exact":
        # where the method itself is accurate on the changed plant it stays close after the release (an oracle
        # re-seed, the true values at the change, measured 1.1 % worst here; this 2.9 %) and ends within 1 %
        assert err[k_seed:].max() < 0.05, f"worst {100 * err[k_seed:].max():.2f} % after the re-seed"
        assert err[-1] < 0.01


def test_a_checkpoint_while_the_probe_collects_resumes_bit_identically(tmp_path):
    cfg, log, res = _reseed(duration=12.0)
    whole = OnlineIdentifier(cfg, log.sample_time, "proposed")
    _stream(whole, log, 0, len(log))
    det = whole.estimator.change
    assert det.count == 1
    cut = det.first + det._settle + det.probe.window // 2  # while the probe's window is being collected
    at_cut, second = _resumed(tmp_path, cfg, log, "proposed", cut)
    assert at_cut.phase == 2 and 0 < at_cut.probe.collected
    np.testing.assert_array_equal(second.theta, whole.theta)
    np.testing.assert_array_equal(second.estimator.change.kappas, det.kappas)


def test_only_a_significant_well_fitted_scale_is_used():
    from servoid.estimators.rescale import KAPPA_RANGE, ScaleProbe
    from servoid.models.terms import Regressor

    probe = ScaleProbe(Regressor.parse(["-velocity", "input"]), 1e-3, [1.0, 2.0], kp=1.0, kd=0.1)
    probe.snap[0] = (1.0, 2.0, 4.0 / 0.999)     # c_pre = 2, R^2 = 0.999

    def post(c, r2):                            # sums (z^2, z y, y^2) of a fit y ~ c z with that R^2
        return (1.0, c, c * c / r2)

    for sums, ok in [(post(1.0, 0.999), True),                  # kappa = 0.5, well fitted
                     (post(1.0, 0.3), False),                   # the same scale, but the fit carries little
                     (post(1.94, 0.999), False),                # kappa = 0.97: within 3 of its own errors of 1
                     (post(-1.0, 0.999), False), ((0.0, 1.0, 1.0), False),
                     (post(2.0 * KAPPA_RANGE[1] * 1.01, 0.999), False), (post(2.0 * KAPPA_RANGE[0] * 0.99, 0.999), False)]:
        probe.post[:] = sums
        assert math.isfinite(probe.scale(0)) == ok, sums
    probe.post[:] = post(1.0, 0.999)
    assert probe.scale(0) == pytest.approx(0.5)
    assert probe.fit[1] == pytest.approx(0.999)


def test_the_replay_buffer_reruns_an_estimator_bit_identically():
    from servoid.assembly import build_estimator, inputs_for
    from servoid.estimators.replay import ReplayBuffer

    cfg = config_from("servo-benchmark", simulation={"duration": 4.0}, identifier={"method": "proposed-corrected"})
    log = servoid.simulate(cfg)
    est = build_estimator(cfg, log.sample_time)
    vel, acc, rv = inputs_for(log, cfg, est)
    rows = np.column_stack([log.position, vel, acc, log.input, log.reference, rv, np.zeros(len(log))])
    buf = ReplayBuffer(est, 500)
    est.reset()
    for k in range(3400):
        buf.record(rows[k])
        est.update(*rows[k, :6])
        if k == 2999:
            buf.snapshot(est, 1)
    theta, X, shadow = est.theta.copy(), est.info.X.copy(), est.ths.copy()
    assert buf.available(1)
    again = buf.restore(est, 1)
    assert again == range(3000, 3400)
    assert not np.array_equal(est.theta, theta)
    for j in again:
        est._step(*buf.row(j)[:6])
    np.testing.assert_array_equal(est.theta, theta)
    np.testing.assert_array_equal(est.info.X, X)
    np.testing.assert_array_equal(est.ths, shadow)
    for k in range(3400, 3901):
        buf.record(rows[k])
    assert not buf.available(1), "its later samples no longer fit in the buffer"


def test_a_reseed_replays_the_samples_since_the_onset_with_the_new_estimates():
    # the re-seeded estimator's state equals running it plainly up to the change's onset and then with the
    # re-seeded estimates held: its estimation system followed the changed plant under them from the change on
    from servoid.assembly import build_estimator, inputs_for

    cfg, log, _ = _reseed(duration=12.0)
    plain_cfg = config_from("servo-benchmark",
                            simulation={"duration": 12.0, "change_time": 10.0, "change_theta": list(TRUE / 2)},
                            identifier={"method": "proposed", "uncertainty": "none"})
    on, plain = build_estimator(cfg, log.sample_time), build_estimator(plain_cfg, log.sample_time)
    vel, acc, rv = inputs_for(log, cfg, on)
    rows = np.column_stack([log.position, vel, acc, log.input, log.reference, rv])
    on.reset()
    plain.reset()
    for k in range(len(log)):
        on.update(*rows[k])
        if on.change.reseeded:
            break
    new, X = on.theta.copy(), on.info.X.copy()
    onset = on.change.onset + on.lag
    assert 10.0 - 0.05 < onset * log.sample_time < on.change.last * log.sample_time
    for j in range(k + 1):
        if j >= onset:
            plain.theta[:], plain.info.X[:], plain.info.F[:] = new, X, X @ new
            plain.info.invalidate()
        plain.update(*rows[j])
    np.testing.assert_array_equal(on.state, plain.state)        # the estimation system
    np.testing.assert_array_equal(on.delay_line, plain.delay_line)


def test_a_checkpoint_of_the_older_detector_still_rolls_back(tmp_path):
    # the detector kept "a roll-back is waiting" as pending >= 0 before it had a phase; such a checkpoint resumes
    cfg = _load_change(True, duration=7.0)
    log = servoid.simulate(cfg)
    whole = OnlineIdentifier(cfg, log.sample_time, "rls")
    _stream(whole, log, 0, len(log))
    cut = whole.estimator.change.first + 100
    first = OnlineIdentifier(cfg, log.sample_time, "rls")
    _stream(first, log, 0, cut)
    save_checkpoint(tmp_path / "new.npz", first, sample=cut, config=cfg, method="rls")
    with np.load(tmp_path / "new.npz") as z:
        old = {k: z[k] for k in z.files if k != "s:estimator.change.phase"}
    assert int(old["s:estimator.change.pending"]) > 0
    np.savez(tmp_path / "old.npz", **old)
    second = OnlineIdentifier(cfg, log.sample_time, "rls")
    assert load_checkpoint(tmp_path / "old.npz", second, config=cfg, method="rls") == cut
    _stream(second, log, cut, len(log))
    np.testing.assert_array_equal(second.theta, whole.theta)


@pytest.mark.parametrize("method", ["proposed", "rls", "proposed-corrected"])
def test_change_detection_builds_with_exact_derivatives_and_friction(method):
    from servoid.assembly import build_estimator

    cfg = config_from("mass-spring-coulomb", identifier={"method": method},
                      **{"identifier.change": {"enabled": True}, "identifier.differentiator": {"kind": "exact"}})
    est = build_estimator(cfg, 1e-3)
    assert est.change is not None and est.change.config.settle >= 0
    # proposed-corrected runs no derivative source for its probe's friction terms: it keeps the roll-back
    assert (est.change.probe is None) == (method != "proposed")


def test_the_registry_says_exactly_which_methods_the_detector_runs_on():
    from servoid.assembly import build_estimator
    from servoid.estimators.registry import METHODS, change_methods

    cfg = config_from("servo-benchmark")
    for name, entry in METHODS.items():
        if entry.online:
            has_info = build_estimator(cfg, 1e-3, name).info is not None
            assert entry.change_detection == has_info, name
    assert set(change_methods()) == {"proposed", "matched", "rmc", "rls", "proposed-filtered", "proposed-corrected"}


@pytest.mark.parametrize("method", ["batch-ls", "kalman", "gradient", "normalized-gradient", "nonsense"])
def test_load_change_refuses_up_front_a_method_the_detector_cannot_run_on_listing_exactly_those_it_can(method):
    from servoid.errors import ServoidError
    from servoid.estimators.registry import change_methods
    from servoid.experiments.load_change import run_load_change

    with pytest.raises(ServoidError) as err:
        run_load_change(plants=0, methods=("rls", method), cores=1)
    msg = str(err.value)
    assert f"{method!r}" in msg and msg.endswith(": " + ", ".join(change_methods()))
    assert method not in msg.split(": ")[-1].split(", ")


def test_load_change_caption_says_over_which_plants_each_column_is_counted():
    from servoid.experiments.load_change import LoadChangeResult, LoadChangeRow

    def row(plant, detector, const, alarms, delay, held, settle=1.0):
        return LoadChangeRow(plant, "rls", detector, const, alarms, settle, 0.5, 1.0, delay, 0.1,
                             constant_after_percent=held)

    # plants a, b identified within 2 % on the constant record, c not; c has the false alarm and the late detection;
    # b's constant record leaves the band in its second half (3 % after mid-run + 2 s), and b never settles
    rows = [row(p, d, c, a if d == "on" else 0, dl if d == "on" else math.nan, held, settle)
            for p, c, a, dl, held, settle in (("a", 1.0, 0, 0.1, 1.0, 1.0), ("b", 1.5, 0, 0.2, 3.0, math.inf),
                                              ("c", 9.0, 1, 0.9, 9.0, 1.0)) for d in ("off", "on")]
    table = LoadChangeResult(7, 2.0, 0.02, 2.0, rows, 0.0).summary()
    on = dict(zip(table.columns, next(r for r in table.rows if r[1] == "on")))
    assert on["within 2 % for good by 2 s"] == "1/2"
    assert on["of those where the constant record holds 2 %"] == "1/1", "a only: b's constant record leaves the band"
    assert "column 4 over those of them whose constant record itself stays within 2 %" in table.note
    assert on["constant plants with a false alarm"] == 1 and on["median detection delay (s)"] == pytest.approx(0.2)
    assert "false alarm and raised are over all 3 plants" in table.note
    assert "the median detection delay" in table.note.split("are over all")[0].split(";")[-1]


def _belt_axis(duration: float, change_at: float | None = None) -> dict:
    """A user's review (2026-12-24): a belt-driven axis with sharp friction, a 1 um encoder, a differencing drive."""
    raw = {"plant": {"parameters": ["a", "fc", "beta", "b"],
                     "regressor": ["-velocity", "-tanh(200*velocity)", "1", "input"], "theta": [8.0, 0.05, -0.02, 1.5]},
           "controller": {"kp": 266.7, "kd": 13.33, "reference_velocity": True, "velocity_source": "difference"},
           "reference": {"kind": "sines", "amplitudes": [0.05, 0.02, 0.01], "frequencies": [1.3, 4.1, 9.7]},
           "sensor": {"resolution": 1e-6},
           "simulation": {"duration": duration, "sample_time": 0.001},
           "identifier": {"method": "proposed", "weights": "rule", "theta0": [4.0, 0.025, -0.01, 0.75],
                          "uncertainty": "none", "change": {"enabled": True}}}
    if change_at is not None:
        raw["simulation"].update(change_time=change_at, change_theta=[4.0, 0.025, -0.01, 0.75])
    return raw


@slow_without_jit
@pytest.mark.parametrize("velocity", ["observer", "source"])
def test_the_probe_detects_on_a_friction_observer_without_false_alarms(velocity):
    """The belt axis's constant record: with the probe's detector fit on the derivative source's velocity (the
    default), three false alarms (20.8, 25.2, 29.8 s; the review's 60 s record: seven); with ``probe_velocity =
    "observer"``, a model observer's velocity as rls reads it, none.  Its mass doubled at 18 s is detected within
    20 ms either way, the scale fitted within 0.1 % of 1/2."""
    from servoid.io.config import parse_config

    def raw(*args):
        r = _belt_axis(*args)
        r["identifier"]["change"]["probe_velocity"] = velocity
        return r

    cfg = parse_config(raw(30.0))
    constant = servoid.identify(servoid.simulate(cfg), cfg)
    assert (constant.settings["change"]["count"] == 0) is (velocity == "observer"), constant.settings["change"]
    cfg = parse_config(raw(30.0, 18.0))
    changed = servoid.identify(servoid.simulate(cfg), cfg)
    change = changed.settings["change"]
    assert 18.0 <= change["first"] <= 18.02 and abs(change["scales"][0] - 0.5) < 5e-4, change
    after = np.array(cfg.simulation.change_theta)
    assert np.max(np.abs(np.asarray(changed.theta) / after - 1)) < 1e-3


@slow_without_jit
def test_the_scale_probe_detects_and_fits_the_same_in_any_position_unit():
    """The belt axis in metres and in millimetres (positions, the reference, the step and every force coefficient times
    1000, the PD gains over 1000): the detector declares its changes at the same instants and the probe fits the same
    scale, so the probe's prior (``p0_scale``, :func:`servoid.assembly.prior_scale`) is free of the unit.  With the
    prior's scale fixed at 1 the metre record detects a fifth false change (14.017 against 14.019 s for the first)."""
    from servoid.io.config import parse_config

    def in_mm(raw, c=1000.0):
        r = copy.deepcopy(raw)
        r["plant"]["regressor"] = ["-velocity", f"-tanh({200 / c:g}*velocity)", "1", "input"]
        s = np.array([1.0, c, c, c])
        for sec, key in (("plant", "theta"), ("identifier", "theta0"), ("simulation", "change_theta")):
            r[sec][key] = list(np.array(r[sec][key]) * s)
        r["controller"]["kp"] /= c
        r["controller"]["kd"] /= c
        r["reference"]["amplitudes"] = [a * c for a in r["reference"]["amplitudes"]]
        r["sensor"]["resolution"] *= c
        return r

    raw = _belt_axis(24.0, 14.0)
    m, mm = (servoid.identify(servoid.simulate(cfg), cfg) for cfg in map(parse_config, (raw, in_mm(raw))))
    a, b = m.settings["change"], mm.settings["change"]
    assert a["count"] >= 1 and a["times"] == b["times"]
    assert a["scales"][0] == pytest.approx(0.5, rel=1e-3) and b["scales"][0] == pytest.approx(a["scales"][0], rel=1e-9)
    np.testing.assert_allclose(np.asarray(mm.theta) / np.asarray(m.theta), [1.0, 1e3, 1e3, 1e3], rtol=1e-9)


def test_a_bad_probe_velocity_names_the_key():
    with pytest.raises(ConfigError, match="identifier.change.probe_velocity"):
        ChangeConfig(enabled=True, probe_velocity="differentiator")


class _ScriptedProbe:
    """The probe interface of :meth:`ChangeDetector.attach_probe`, its residual and its scale fits scripted."""

    window, tau = 300, 2.0

    def __init__(self, residuals, scales):
        self.residuals, self.scales, self.k = residuals, list(scales), 0
        self.pre = np.zeros(3)
        self.eps = self.kappa = math.nan

    def reset(self):
        self.k = 0

    def feed(self, *signals):
        self.eps = self.residuals[self.k]
        self.k += 1

    def accumulate_pre(self, theta):
        pass

    def keep_snapshot(self, slot):
        pass

    def start(self):
        self.collected = 0

    def accumulate_post(self, theta_ref):
        self.collected += 1
        return self.collected >= self.window

    def scale(self, slot):
        return self.scales.pop(0)

    def after_reseed(self):
        pass

    def converge_time(self, theta):
        return 0.5


def test_a_false_alarm_does_not_hide_a_change_that_follows_it(rng):
    # a 0.1 s burst at 5 s that the probe's scale fit finds insignificant, then a lasting jump at 6 s: within what
    # the hold after a re-seed would be (settle + window + tau + hold = 3.5 s), so the test must be armed again as
    # soon as the probe has said "no change"
    h = 1e-3
    n = 10000
    res = rng.standard_normal(n)
    res[5000:5100] *= 10.0
    res[6000:] *= 10.0
    probe = _ScriptedProbe(res, [math.nan, 0.5])
    det = ChangeDetector(ChangeConfig(enabled=True, settle=0.2), h, 2)
    det.attach_probe(probe)
    theta, X, F = np.array([1.0, 2.0]), np.eye(2) * 1e3, np.zeros(2)
    for k in range(n):
        det.feed(0.0, 0.0, 0.0, 0.0)
        det.after_update(math.nan, theta, X, F)
    assert det.count == 2
    first, last = det.times()
    assert 5.0 <= first < 5.1 and 6.0 <= last < 6.1, (first, last)
    assert det.kappas[0] != det.kappas[0] and det.kappas[1] == 0.5, "the false alarm changed nothing, the change re-seeds"
    np.testing.assert_allclose(theta, [0.5, 1.0])


def test_detections_that_reseed_nothing_are_reported_as_suspected_not_as_changes(rng):
    h = 1e-3
    res = rng.standard_normal(8000)
    res[5000:5100] *= 10.0
    for scales, start in (([math.nan], "a change of the plant was suspected once, at t = 5.0"),
                          ([0.5], "the plant changed at t = 5.0")):
        det = ChangeDetector(ChangeConfig(enabled=True, settle=0.2), h, 2)
        det.attach_probe(_ScriptedProbe(res, scales))
        theta, X, F = np.array([1.0, 2.0]), np.eye(2) * 1e3, np.zeros(2)
        for _ in range(len(res)):
            det.feed(0.0, 0.0, 0.0, 0.0)
            det.after_update(math.nan, theta, X, F)
        assert det.count == 1
        assert det.message().startswith(start), det.message()
        assert ("ran on unchanged" in det.message()) == math.isnan(scales[0])


def test_load_change_given_a_config_says_how_to_study_ones_own_plant(capsys):
    """load-change studies the benchmark and the zoo only: a user's config was refused as 'unrecognized arguments',
    and its --help did not say so; both now name change_time, change_theta and [identifier.change]."""
    from servoid.cli import main

    assert main(["load-change", "--quiet", "my-stage.toml"]) == 2
    err = capsys.readouterr().err
    assert "load-change my-stage.toml: load-change takes no config" in err
    for key in ("change_time", "change_theta", "[identifier.change] enabled = true", "servoid sweep"):
        assert key in err, key
    with pytest.raises(SystemExit):
        main(["load-change", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "not of a config" in out and "change_theta" in out
