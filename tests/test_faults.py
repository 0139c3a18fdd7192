"""Faults in the data (dropouts, spikes, frozen encoder, saturation, a parameter change),
safeguards (bounds, divergence) and long runs: documented behaviour, counted in the result."""

import copy
import math
import re

import numpy as np
import pytest
from conftest import JIT_DISABLED, example_raw, slow_without_jit

import servoid
from servoid.experiments.metrics import time_to_band
from servoid.experiments.montecarlo import SweepSpec, run_sweep
from servoid.io.config import parse_config
from servoid.io.log import Log


def _cfg(**sections):
    raw = example_raw("servo-benchmark")
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    return parse_config(raw)


def _with_position(log, position):
    cols = dict(log.columns)
    cols["position"] = position
    return Log(**cols, nan_columns=("position",))


@pytest.fixture(scope="module")
def clean():
    cfg = _cfg()
    log = servoid.simulate(cfg)
    return cfg, log, servoid.identify(log, cfg)


def test_dropouts_are_held_skipped_and_counted(clean):
    cfg, log, ref = clean
    rng = np.random.default_rng(7)
    x = log.position.copy()
    x[rng.choice(np.arange(1000, len(x)), 200, replace=False)] = np.nan
    x[9000:9050] = np.nan                                  # a 50 ms burst
    res = servoid.identify(_with_position(log, x), cfg)
    f = res.settings["faults"]
    assert f["dropouts"] == int(np.isnan(x).sum()) and f["skipped"] > 50   # the burst's window is skipped
    assert np.all(np.isfinite(res.theta)) and np.max(np.abs(res.errors_percent)) < 3.0
    assert any("dropouts" in w for w in res.warnings)


def test_spikes_are_detected_and_treated_as_dropouts(clean):
    cfg, log, ref = clean
    x = log.position.copy()
    x[[3000, 7000, 12000, 15000]] += 0.5
    spiky = _with_position(log, x)
    naive = servoid.identify(spiky, cfg)
    guarded = servoid.identify(spiky, _cfg(faults={"spike": 0.05}))
    assert guarded.settings["faults"]["spikes"] == 4
    assert np.max(np.abs(guarded.errors_percent)) < np.max(np.abs(naive.errors_percent))
    assert np.max(np.abs(guarded.errors_percent)) < 3.0


def test_frozen_encoder_is_flagged_and_not_learnt_from(clean):
    cfg, log, ref = clean
    x = log.position.copy()
    x[8000:10000] = x[8000]
    res = servoid.identify(_with_position(log, x), _cfg(faults={"frozen_time": 0.05, "frozen_motion": 0.05}))
    assert res.settings["faults"]["frozen"] > 1500
    assert "rolled back" in res.settings["fault_events"][0]
    assert np.max(np.abs(res.errors_percent)) < 3.0
    clean_cfg = _cfg(faults={"frozen_time": 0.05, "frozen_motion": 0.05})
    assert servoid.identify(log, clean_cfg).settings["faults"]["frozen"] == 0   # no false alarm


def test_saturated_actuator_is_counted():
    cfg = _cfg(controller={"saturation": 0.3}, faults={})
    log = servoid.simulate(cfg)
    res = servoid.identify(log, cfg)
    assert res.settings["faults"]["saturated"] == int(np.sum(np.abs(log.input) >= 0.3 * (1 - 1e-12))) > 0


@slow_without_jit
def test_inertia_doubling_mid_run_reconverges_after_a_covariance_reset():
    """b halves at 20 s (the load's inertia doubles).  RLS's long memory never re-converges in 20 s
    without the reset; with the residual monitor it resets once and re-converges within a few seconds."""
    new = np.array([0.35, 43.5, 13.2, 0.5])
    sim = {"duration": 40.0, "change_time": 20.0, "change_theta": list(new)}
    log = servoid.simulate(_cfg(simulation=sim))
    plain = servoid.identify(log, _cfg(simulation=sim), "rls")
    reset = servoid.identify(log, _cfg(simulation=sim, faults={"change_ratio": 10.0}), "rls")
    k = 20000
    t_plain = time_to_band(plain.t[k:], plain.history.theta[k:], new) - 20.0
    t_reset = time_to_band(reset.t[k:], reset.history.theta[k:], new) - 20.0
    assert reset.settings["faults"]["resets"] == 1
    assert "covariance reset at t = 20." in reset.settings["fault_events"][0]
    assert np.all(np.isnan(t_plain) | (t_plain > 15.0))
    assert np.all(t_reset < 3.0), t_reset   # docs/hardening.md: inside the 2 % band 1.8-2.6 s after the change


@slow_without_jit
def test_no_false_reset_without_a_change():
    cfg = _cfg(simulation={"duration": 30.0}, faults={"change_ratio": 10.0})
    res = servoid.identify(servoid.simulate(cfg), cfg, "rls")
    assert res.settings["faults"]["resets"] == 0


def test_bounds_project_the_estimates():
    cfg = _cfg(simulation={"duration": 5.0}, faults={"bounds": {"a": [0.2, 0.5], "beta": [0.0, 1.0]}})
    res = servoid.identify(servoid.simulate(cfg), cfg)
    th = res.history.theta[400:]                    # after the differentiator's warm-up (355 samples)
    assert th[:, 0].min() >= 0.2 and th[:, 0].max() <= 0.5 and th[:, 3].min() >= 0.0
    assert res.settings["faults"]["projected"] > 0


def test_diverging_estimates_stop_with_a_reason():
    # output-error weights 1000 times too large (mu1 / mu3 1e6 times): the estimates leave 2 (1 + |theta0|)
    # (a diverge below 1 put theta0 itself beyond the limit, which is now refused)
    cfg = _cfg(simulation={"duration": 3.0}, faults={"diverge": 2.0},
               identifier={"proposed": {"mu1": 7830.0, "mu2": 0.4525, "mu3": 2e-5, "lam": 0.9999, "T": 0.1,
                                        "P0": 1e4}})
    res = servoid.identify(servoid.simulate(cfg), cfg)
    assert any(w.startswith("estimates diverged at t = ") for w in res.warnings), res.warnings


def test_on_nan_option_reads_dropouts_from_a_csv(tmp_path, clean):
    cfg, log, _ = clean
    p = tmp_path / "log.csv"
    x = log.position.copy()
    x[5000] = np.nan
    _with_position(log, x).to_csv(p)
    with pytest.raises(servoid.LogError, match="data row 5000, file line 5002"):
        servoid.io.read_log(p)
    got = servoid.io.read_log(p, servoid.io.LogOptions(on_nan="skip"))
    assert got.dropouts == 1


def _soak(duration):
    raw = copy.deepcopy(example_raw("servo-benchmark"))
    raw["simulation"]["duration"] = duration
    # a kept estimate every 10^5 samples (O(1) memory), fewer on the short record of the pure-Python run: an every at
    # or above the record's samples keeps only theta0 and is refused
    samples = int(round(duration / raw["simulation"]["sample_time"])) + 1
    spec = SweepSpec(raw, trials=1, seed=0, noise_std=(1e-4,), every=min(100000, samples // 2))
    r = run_sweep(spec, cores=1, progress=None).trials[0]
    assert r.status == 0 and np.all(np.isfinite(r.theta))
    return r


def test_soak_reduced():
    """10^6 samples of closed-loop identification (the fused kernel): no NaN, no failure.
    (2 * 10^4 samples when the JIT is disabled.)"""
    r = _soak(20.0 if JIT_DISABLED else 1000.0)
    assert np.max(np.abs(r.theta / r.theta_true - 1)) < 0.05


@pytest.mark.slow
def test_soak_ten_million_samples():
    r = _soak(10000.0)
    assert np.max(np.abs(r.theta / r.theta_true - 1)) < 0.05


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 3e6])
def test_a_non_finite_or_huge_estimate_stops_the_guard(bad):
    from servoid.streaming import guarded_identifier

    cfg = _cfg(simulation={"duration": 1.0})
    guard = guarded_identifier(cfg, 1e-3, "proposed")
    est = guard.online.estimator
    est.theta[2] = bad * max(abs(est.theta0[2]), 1.0) if math.isfinite(bad) else bad
    guard._after_update(est, 0.5)
    assert guard.stopped.startswith("estimates diverged at t = 0.500 s")
    name = cfg.plant.parameters[2]                       # named with its value and limit, no numpy array repr
    assert f"({name} = {est.theta[2]:.5g} (limit " in guard.stopped and "[faults] diverge = " in guard.stopped
    assert "[" not in guard.stopped.split("(")[1].split(";")[0]
    fine = guarded_identifier(cfg, 1e-3, "proposed")
    fine._after_update(fine.online.estimator, 0.5)
    assert fine.stopped == "" and fine.counts["projected"] == 0


def _small(n=40, h=1e-3):
    t = h * np.arange(n)
    return {"t": t, "position": np.sin(t), "reference": 2.0 * t, "reference_velocity": np.full(n, 2.0),
            "input": np.arange(n, dtype=float)}


def test_rows_missing_from_the_time_column_are_named_and_read_as_dropped_samples():
    """A gap of whole sample intervals: the error counts the missing samples and names nan_columns=("position",) (a
    Log from arrays; a file's [log] on_nan = "skip"), which inserts them (the position NaN, the reference
    interpolated, the input held) and reports them."""
    cols = _small()
    keep = np.r_[0:10, 14:40]                                # data rows 10-13 dropped by the logger
    cut = {k: v[keep] for k, v in cols.items()}
    with pytest.raises(servoid.LogError, match=r"data row 10: sample interval 0\.005 s differs from the median "
                                               r"0\.001 s: it is 5 sample intervals, 4 samples are missing between "
                                               r"data row 9 \(t = 0\.009 s\) and this row \(t = 0\.014 s\)\. Rows "
                                               r"dropped by the logger are read as dropped samples with "
                                               r"nan_columns=\(\"position\",\) in the Log"):
        Log(**cut)
    log = Log(**cut, nan_columns=("position",))
    assert len(log) == 40 and log.dropouts == 4 and log.sample_time == pytest.approx(1e-3)
    np.testing.assert_allclose(log.t, cols["t"], atol=1e-15)
    assert np.all(np.isnan(log.position[10:14])) and np.array_equal(log.position[keep], cols["position"][keep])
    np.testing.assert_allclose(log.reference, cols["reference"], atol=1e-15)        # a ramp: interpolated exactly
    np.testing.assert_array_equal(log.input[10:14], np.full(4, 9.0))               # held from data row 9
    assert log.filled == {"inserted": [{"row": 10, "t_from": pytest.approx(0.009), "t_to": pytest.approx(0.014),
                                        "missing": 4}], "samples": 4, "columns": {}}
    assert "4 samples missing from the time column 't' were inserted" in log.filled_message()
    # a gap that is not whole sample intervals is irregular sampling, as before
    odd = dict(cut, t=np.r_[cut["t"][:10], cut["t"][10:] - 0.0005])
    with pytest.raises(servoid.LogError, match="samples are missing or the clock jitters"):
        Log(**odd, nan_columns=("position",))


def test_rows_lost_whole_are_filled_where_the_position_is_nan_and_nowhere_else():
    cols = _small()
    lost = {k: (v.copy() if k == "t" else np.where((np.arange(40) >= 20) & (np.arange(40) < 23), np.nan, v))
            for k, v in cols.items()}
    with pytest.raises(servoid.LogError, match=r"column 'position', data row 20: .*on_nan = \"skip\".*in those rows "
                                               r"the other columns may be empty too"):
        Log(**lost)
    log = Log(**lost, nan_columns=("position",))
    np.testing.assert_allclose(log.reference, cols["reference"], atol=1e-15)
    np.testing.assert_array_equal(log.input[20:23], np.full(3, 19.0))
    assert log.filled["columns"] == {"reference": 3, "reference_velocity": 3, "input": 3}
    assert "NaN was filled in 'reference' (3 rows)" in log.filled_message()
    # a NaN reference where the position was logged is not a dropped sample
    bad = dict(lost, reference=np.where(np.arange(40) == 30, np.nan, cols["reference"]))
    with pytest.raises(servoid.LogError, match=r"column 'reference', data row 30: value nan .*repair those samples; "
                                               r"a row lost whole"):
        Log(**bad, nan_columns=("position",))


def test_a_row_whose_time_is_lost_too_is_named_with_deleting_it_as_the_fix(tmp_path):
    # a row of empty cells mid-file (",,,,", the time lost with the rest): "a row lost whole (every column empty or
    # NaN, the position too) is a dropped sample" was the fix offered for the very row it refused
    from servoid.io.readers import LogOptions, read_log

    cols = _small()
    names = list(cols)
    lines = [",".join(names)] + [",".join("" if 20 <= i < 22 else repr(float(cols[k][i])) for k in names)
                                 for i in range(40)]
    p = tmp_path / "lost.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(servoid.LogError, match=r"column 't', data row 20, file line 22: value nan is not finite \(2 "
                                               r"such rows\); the row's time is lost too, and the time column is not "
                                               r"filled: delete the row \(a row missing from the time column is read "
                                               r"as a dropped sample\) or write its time") as exc:
        read_log(p, LogOptions(on_nan="skip"))
    assert "a row lost whole" not in str(exc.value)
    # the fix: the rows deleted are read as dropped samples
    p.write_text("\n".join(lines[:21] + lines[23:]) + "\n")
    log = read_log(p, LogOptions(on_nan="skip"))
    assert log.filled["samples"] == 2 and np.isnan(log.position[20:22]).all()


def test_the_methods_that_need_a_complete_record_name_where_its_dropouts_are():
    # batch-ls and validate refused "the log has 21 dropped position samples ... (repair them)", not saying where
    cols = _small(400)
    x = cols["position"].copy()
    x[100:120] = np.nan
    x[300] = np.nan
    log = Log(**dict(cols, position=x), nan_columns=("position",))
    where = r"at t = 0\.1 to 0\.119 s \(20 samples\) and t = 0\.3 s \(1 sample\)"
    with pytest.raises(servoid.ServoidError, match=rf"the log has 21 dropped position samples, {where}; the off-line "
                                                   r"LS needs a complete record"):
        servoid.identify(log, _cfg(), "batch-ls")
    with pytest.raises(servoid.ServoidError, match=rf"the log has 21 dropped position samples, {where}; validation "
                                                   r"compares every sample"):
        servoid.validate(log, _cfg(), {"a": 0.35, "b": 87.0, "c": 13.2, "beta": 0.5})


def test_a_record_with_dropped_rows_is_identified_and_the_filling_reported(tmp_path, clean):
    cfg, log, _ = clean
    p = tmp_path / "gap.csv"
    log.to_csv(p)
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:9001] + lines[9051:]))       # data rows 9000-9049 (50 ms) dropped by the logger
    with pytest.raises(servoid.LogError, match="50 samples are missing between data row 8999"):
        servoid.io.read_log(p)
    got = servoid.io.read_log(p, servoid.io.LogOptions(on_nan="skip"))
    assert len(got) == len(log) and got.dropouts == 50
    res = servoid.identify(got, cfg)
    assert res.settings["faults"]["dropouts"] == 50 and res.settings["log_filled"]["samples"] == 50
    assert any("50 samples missing from the time column" in w and "data row 9000" in w for w in res.warnings)
    assert np.max(np.abs(res.errors_percent)) < 3.0
    with pytest.raises(servoid.ServoidError, match=r"50 dropped position samples \(50 of them rows missing from "
                                                   r"the time column\), at t = 9 to 9\.049 s \(50 samples\); the "
                                                   r"off-line LS needs a complete record"):
        servoid.identify(got, cfg, method="batch-ls")


def test_input_delay_applies_to_the_samples_with_the_dropped_rows_inserted(tmp_path):
    cols = _small()
    keep = np.r_[0:10, 14:40]
    p = tmp_path / "gap.csv"
    p.write_text("t,position,reference,reference_velocity,input\n" + "\n".join(
        ",".join(repr(float(cols[k][i])) for k in ("t", "position", "reference", "reference_velocity", "input"))
        for i in keep) + "\n")
    log = servoid.io.read_log(p, servoid.io.LogOptions(on_nan="skip", input_delay=1))
    # the logged input 0..9, held 9 over the four inserted samples, 14..39; then delayed by one sample
    want = np.r_[0.0, np.arange(10.0), np.full(4, 9.0), np.arange(14.0, 39.0)]
    np.testing.assert_array_equal(log.input, want)


def test_a_divergence_limit_below_theta0_is_refused():
    """[faults] diverge = 0.5 on the servo benchmark: b0 = 43.5 is beyond 0.5 (1 + 43.5) = 22.25, so every run
    'diverged' at its first update, and the report blamed the estimates."""
    from servoid.errors import ConfigError
    from servoid.streaming import guarded_identifier

    with pytest.raises(ConfigError, match=r"faults\.diverge.*b = 43\.5.*diverge >= 1"):
        guarded_identifier(_cfg(faults={"diverge": 0.5}), 1e-3, "proposed")
    guarded_identifier(_cfg(faults={"diverge": 1.0}), 1e-3, "proposed")           # 1 is always above theta0


def test_the_guard_reads_a_truncating_counter_at_its_cells_centres_as_identify_does():
    # FaultGuard fed the uncentred positions to an estimator built for the centred sensor: guarded_identifier,
    # servoid live and identify --checkpoint differed from identify on a [sensor] quantizer = "floor" record
    import copy

    import servoid
    from servoid.identification import identify_streaming
    from servoid.io.config import parse_config

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("mass-spring-coulomb")).raw)
    raw["simulation"]["duration"] = 0.5
    raw["sensor"]["quantizer"] = "floor"
    raw["sensor"]["resolution"] = 1e-3
    cfg = parse_config(raw)
    assert cfg.sensor.centre_shift
    log = servoid.simulate(cfg)
    want = servoid.identify(log, cfg).theta
    guard = servoid.guarded_identifier(cfg, log.sample_time)
    for k in range(len(log)):
        got = guard.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(identify_streaming(log, cfg).theta, want)


def test_the_derivative_free_variant_does_not_learn_from_a_held_position(clean):
    """A 0.1 s gap read with on_nan = "skip": proposed-filtered reads no derivative source, so the guard's NaN
    derivatives told it nothing and it learned from the held position (a +19 %, beta -19.8 % on the servo
    benchmark, against -0.21 % and -1.29 % on the whole log); it now skips the gap and its filter's settling."""
    cfg, log, _ = clean
    quiet = _cfg(identifier={"uncertainty": "none"})
    x = log.position.copy()
    x[6000:6099] = np.nan
    whole = servoid.identify(log, quiet, "proposed-filtered")
    gap = servoid.identify(_with_position(log, x), quiet, "proposed-filtered")
    f = gap.settings["faults"]
    assert f["dropouts"] == 99 and f["skipped"] >= 99 + 150          # the gap and the filter's 1 % settling
    assert np.max(np.abs(gap.errors_percent - whole.errors_percent)) < 0.2


@pytest.mark.parametrize("value", [2.5, 1.0 + 1e-9])
def test_a_reset_factor_above_one_is_refused(value):
    # a reset multiplies the information by it: above 1 it added information where a change was detected
    from servoid.errors import ConfigError

    raw = example_raw("servo-benchmark")
    raw["faults"] = {"change_ratio": 10.0, "reset_factor": value}
    with pytest.raises(ConfigError, match=r"faults\.reset_factor = .*in \(0, 1\]"):
        parse_config(raw)
    raw["faults"]["reset_factor"] = 1.0
    assert parse_config(raw).faults.reset_factor == 1.0


def test_a_spike_threshold_does_not_reject_the_position_after_a_held_gap(clean):
    # a 20-sample encoder dropout on a moving axis (beyond max_gap = 10, so the position is held): the first sample
    # after it was compared with the held position, "jumped" by more than [faults] spike, and so did every later one
    # until the axis came back to the held value (1480 clean samples counted as spikes and skipped)
    cfg, log, _ = clean
    x = log.position.copy()
    x[3000:3020] = np.nan
    assert abs(log.position[3020] - log.position[2999]) > 0.05      # the axis moves beyond the threshold meanwhile
    res = servoid.identify(_with_position(log, x), _cfg(faults={"spike": 0.05}))
    f = res.settings["faults"]
    assert f["dropouts"] == 20 and f["spikes"] == 0
    # the skipped samples: the gap's held part and one differentiator memory after it, not the rest of the record
    assert f["skipped"] <= 20 + 1000
    assert np.max(np.abs(res.errors_percent)) < 3.0


def test_a_spike_longer_than_max_gap_is_caught_against_the_last_measured_position(clean):
    # with max_gap = 0 a three-sample spike holds the position at its first sample; its later samples are tested
    # against the last measured position (the threshold times the samples since), not taken as the position after a
    # gap (which took the spike's second and third samples and counted the clean one after them as a spike)
    cfg, log, _ = clean
    x = log.position.copy()
    x[5000:5003] += 0.5
    res = servoid.identify(_with_position(log, x), _cfg(faults={"spike": 0.05, "max_gap": 0}))
    assert res.settings["faults"]["spikes"] == 3


def test_spikes_in_a_log_without_a_spike_threshold_are_named_with_one_that_catches_them(clean):
    # three 0.5 rad encoder glitches and no [faults] spike: beta 4.4 % off, with warnings of a controller mismatch, a
    # missing term and drifting estimates, none of them naming the glitches
    cfg, log, ref = clean
    assert not any("jumps out and back" in w for w in ref.warnings)          # a clean record: no such warning
    x = log.position.copy()
    x[[3000, 7000, 12000, 15000]] += 0.5
    spiky = _with_position(log, x)
    naive = servoid.identify(spiky, cfg)
    named = [w for w in naive.warnings if "jumps out and back" in w]
    assert len(named) == 1 and "4 times" in named[0] and "t = 3, 7, 12 and 15 s" in named[0]
    spike = float(re.search(r"set \[faults\] spike = ([0-9.e+-]+)", named[0]).group(1))
    guarded = servoid.identify(spiky, _cfg(faults={"spike": spike}))
    assert guarded.settings["faults"]["spikes"] == 4
    assert not any("jumps out and back" in w for w in guarded.warnings)
