"""The Python API as a notebook uses it: a configuration and a log built in memory, the on-line identifier's
returned estimates, and validate on a noisy record (a user's review, 2026-12-24)."""

import copy

import numpy as np
import pytest
from conftest import example_raw

import servoid
from servoid.errors import LogError


def _arrays(n=400, h=1e-3):
    t = np.arange(n) * h
    r = 0.5 * np.sin(2 * np.pi * t)
    return {"t": t, "position": np.round(r / 1e-4) * 1e-4, "reference": r, "reference_velocity": np.gradient(r, h),
            "input": 0.1 * np.cos(2 * np.pi * t)}


def test_load_config_takes_a_dict_and_a_toml_text_as_a_file():
    raw = example_raw("duffing")
    want = servoid.load_config(servoid.example_path("duffing"))
    keep = copy.deepcopy(raw)
    assert servoid.load_config(raw).plant == want.plant and raw == keep      # the caller's dict is not kept or changed
    text = servoid.example_path("duffing").read_text()
    assert servoid.load_config(text).plant == want.plant
    with pytest.raises(servoid.ConfigError, match="not valid TOML"):
        servoid.load_config("[plant\nparameters = 1\n")


def test_a_log_built_from_arrays_leaves_the_callers_arrays_as_given():
    """Dropped samples filled in the Log's own copies, not in the caller's arrays (they came back filled)."""
    cols = _arrays()
    for k in ("position", "reference", "input"):
        cols[k][100:103] = np.nan
    before = {k: v.copy() for k, v in cols.items()}
    log = servoid.Log(**cols, nan_columns=("position",))
    for k, v in cols.items():
        np.testing.assert_array_equal(v, before[k])
    assert np.all(np.isfinite(log.input)) and np.all(np.isfinite(log.reference))
    with pytest.raises(LogError, match=r'build the Log with nan_columns=\("position",\)'):
        servoid.Log(**{k: v.copy() for k, v in before.items()})


def test_a_log_from_arrays_with_a_millisecond_clock_is_refused_with_the_fix():
    cols = _arrays()
    cols["t"] = cols["t"] * 1e3
    log = servoid.Log(**cols)
    cfg = servoid.load_config(servoid.example_path("duffing"))
    with pytest.raises(LogError, match=r"looks like milliseconds: pass t \* 0.001"):
        servoid.identify(log, cfg, "rls")


def test_the_online_identifiers_update_returns_its_own_copy():
    cfg = servoid.load_config(servoid.example_path("duffing"))
    log = servoid.simulate(cfg)
    oi = servoid.OnlineIdentifier(cfg, log.sample_time, "rls")
    hist = [oi.update(log.position[k], log.input[k], log.reference[k], log.reference_velocity[k]) for k in range(3000)]
    assert not np.array_equal(hist[2000], hist[-1]) and hist[-1] is not oi.theta
    np.testing.assert_array_equal(hist[-1], oi.theta)


def test_the_online_identifier_refuses_a_sample_time_the_configuration_contradicts():
    """[log] sample_time states the record's step: an OnlineIdentifier built for another rate is refused by name
    (a user's review: 0.01 s given for a 1 kHz stream identified 7-86 % of the truth, silently)."""
    raw = example_raw("duffing")
    raw.setdefault("log", {})["sample_time"] = 0.001
    cfg = servoid.load_config(raw)
    with pytest.raises(servoid.ServoidError,
                       match=r"OnlineIdentifier sample_time = 0.01 s.*\[log\] sample_time is 0.001 s"):
        servoid.OnlineIdentifier(cfg, 0.01, "rls")
    servoid.OnlineIdentifier(cfg, 0.001, "rls")


def test_the_memory_clock_check_spares_the_simulator_and_checks_a_stated_sample_time():
    """A simulated record at a slow rate (its twins too) is not refused as a millisecond clock; a Log from arrays whose
    step contradicts [log] sample_time is refused, as read_log refuses a file."""
    from servoid.io.readers import as_log

    cfg = servoid.load_config(servoid.example_path("duffing"))
    slow = servoid.Log.from_simulation(**_arrays(n=200, h=0.06))
    assert as_log(slow, cfg, "identify") is slow
    raw = example_raw("duffing")
    raw.setdefault("log", {})["sample_time"] = 0.002
    with pytest.raises(LogError, match=r"sample time 0.001 s, but the configuration's \[log\] sample_time is 0.002"):
        as_log(servoid.Log(**_arrays()), servoid.load_config(raw), "identify")


def test_the_guarded_identifier_takes_dropouts_as_identify_does_and_the_bare_one_names_it():
    """A sample-by-sample run with dropouts: ``servoid.guarded_identifier`` bridges them as ``identify`` does (the same
    estimates to the last bit, each returned array its own); the bare ``OnlineIdentifier`` refuses a NaN by naming it
    (it said only "must be finite" from inside the differentiator) and warns that it leaves ``[faults]`` out."""
    cfg = servoid.load_config(servoid.example_path("duffing"))
    log = servoid.simulate(cfg)
    n = 3000
    y = log.position[:n].copy()
    y[1500:1504] = np.nan
    cols = {"t": log.t[:n], "position": y, "reference": log.reference[:n],
            "reference_velocity": log.reference_velocity[:n], "input": log.input[:n]}
    whole = servoid.identify(servoid.Log(**cols, nan_columns=("position",)), cfg, "rls")
    guard = servoid.guarded_identifier(cfg, log.sample_time, "rls")
    hist = [guard.update(y[k], cols["input"][k], cols["reference"][k], cols["reference_velocity"][k])
            for k in range(n)]
    np.testing.assert_array_equal(hist[-1], whole.theta)
    assert not np.array_equal(hist[1000], hist[-1]) and hist[-1] is not guard.theta
    assert any(s.startswith("dropouts: 4") for s in guard.summary())
    bare = servoid.OnlineIdentifier(cfg, log.sample_time, "rls")
    for k in range(1500):
        bare.update(y[k], cols["input"][k], cols["reference"][k], cols["reference_velocity"][k])
    with pytest.raises(servoid.ServoidError, match=r"position = nan: .*servoid.guarded_identifier"):
        bare.update(y[1500], cols["input"][1500], cols["reference"][1500], cols["reference_velocity"][1500])
    raw = example_raw("duffing")
    raw["faults"] = {"spike": 0.5}
    with pytest.warns(UserWarning, match=r"\[faults\] section is not applied by OnlineIdentifier"):
        servoid.OnlineIdentifier(servoid.load_config(raw), log.sample_time, "rls")
