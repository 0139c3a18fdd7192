"""What a user reads: plain numbers, millisecond clocks, optional extras, --help, result tables, file modes."""

import argparse
import os
import sys

import numpy as np
import pytest
from conftest import slow_without_jit

import servoid
from servoid.cli import build_parser, main
from servoid.errors import ConfigError, LogError, ServoidError
from servoid.estimators.proposed import covariance0
from servoid.io.atomic import atomic_write_text
from servoid.io.config import METHOD_DESCRIPTIONS, METHODS
from servoid.io.log import Log
from servoid.io.readers import LogOptions, read_log

# -- plain numbers ------------------------------------------------------------------------


def test_time_message_prints_plain_numbers():
    t = np.array([0.0, 0.001, -0.001, 0.003])
    z = np.zeros(4)
    with pytest.raises(LogError) as exc:
        Log(t, z, z, None, z)
    msg = str(exc.value)
    assert "time -0.001 does not increase (previous 0.001)" in msg and "np." not in msg


def test_config_error_prints_numpy_values_as_plain_numbers():
    with pytest.raises(ConfigError) as exc:
        covariance0(np.array([-1.0, 2.0]), 2)
    assert "= [-1.0, 2.0]:" in str(exc.value) and "array" not in str(exc.value)
    assert str(ConfigError("k", np.float64(0.25), "fix")) == "config: k = 0.25: fix"
    assert str(ServoidError(f"x {np.float64(-0.001)!r}, {np.int64(3)!r}, {np.True_!r}")) == "x -0.001, 3, True"


def test_config_errors_print_values_as_the_config_file_writes_them():
    assert str(ConfigError("controller.reference_velocity", True, "fix")) == "config: controller.reference_velocity = true: fix"
    assert str(ConfigError("k", [False, 1.5], "fix")) == "config: k = [false, 1.5]: fix"
    assert str(ConfigError("controller", {"kp": np.float64(9.0), "kd": 0.7}, "fix")) == \
        "config: controller = {kp = 9.0, kd = 0.7}: fix"
    assert str(ConfigError("k", (1.0, 2.0), "fix")) == "config: k = [1.0, 2.0]: fix"         # a list, as written
    raw = servoid.load_config(servoid.example_path("duffing")).raw
    raw = dict(raw, plant={k: v for k, v in raw["plant"].items() if k != "theta"},
               identifier={k: v for k, v in raw["identifier"].items() if k != "theta0"})
    with pytest.raises(ConfigError) as exc:
        servoid.io.config.parse_config(raw).theta0()
    assert str(exc.value).startswith("config: identifier.theta0 is missing: give initial estimates"), exc.value


def test_a_position_logged_in_degrees_is_named_with_its_position_scale():
    """Counts of a 4096-count encoder logged in degrees, the step configured in radians: 57.3 steps."""
    import math

    from servoid.sensing.encoder import grid_mismatch

    step = 2 * math.pi / 4096
    k = np.rint(200 * np.sin(np.linspace(0, 20, 3000)))              # encoder counts
    msg = grid_mismatch(k * 360 / 4096, step)
    assert "57.3 steps" in msg and "the position looks logged in degrees" in msg, msg
    assert "set [log] position_scale = 0.017453292519943295 (pi/180)" in msg and "encoder_ppr" not in msg
    msg = grid_mismatch(k * 360 / 4096, step, position_scale=1e-3)     # millidegrees in the file, read with 1e-3
    assert f"position_scale = {1e-3 * math.pi / 180!r} (the present 0.001 times pi/180)" in msg, msg
    msg = grid_mismatch(k * step / 4, step)                           # the lines, not the counts: no degrees
    assert "encoder_ppr" in msg and "degrees" not in msg, msg
    assert grid_mismatch(k * step, step) is None
    # counts with noise the configuration does not declare: the fix names noise_std beside the step (a review's
    # 3-count noise was told only to change the step); declared, the grid is not checked
    noisy = k * step + 3 * step * np.random.default_rng(3).standard_normal(k.size)
    msg = grid_mismatch(noisy, step)
    assert "encoder_ppr" in msg and "set [sensor] noise_std" in msg, msg
    assert grid_mismatch(noisy, step, 3 * step) is None
    from conftest import config_from

    from servoid.identification import _grid_warning

    z = np.zeros(k.size)                      # identify passes the configuration's position_scale (a file's log)
    log = Log(np.arange(k.size) * 1e-3, k * 360 / 4096, z, None, z, header_lines=1)
    msg = _grid_warning(log, config_from("duffing", log={"position_scale": 2.0}), {"quantum": step})
    assert f"position_scale = {2 * math.pi / 180!r} (the present 2 times pi/180)" in msg, msg


# -- the log's clock and NaN ----------------------------------------------------------------


def _log_csv(path, t, position=None):
    n = len(t)
    x = np.linspace(0.0, 1.0, n) if position is None else position
    lines = ["t,position,reference,input"] + [f"{a!r},{b!r},0.0,0.0" for a, b in zip(map(float, t), map(float, x))]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_millisecond_clock_is_caught_by_default(tmp_path):
    p = _log_csv(tmp_path / "ms.csv", np.arange(200))
    with pytest.raises(LogError, match=r"looks like milliseconds: set time_scale = 0\.001"):
        read_log(p)
    assert read_log(p, LogOptions(time_scale=0.001)).sample_time == pytest.approx(1e-3)
    assert read_log(p, LogOptions(sample_time=1.0)).sample_time == 1.0      # a clock in seconds, confirmed
    p2 = _log_csv(tmp_path / "ms2.csv", 2 * np.arange(200) + 5)            # 500 Hz in ms, offset start
    with pytest.raises(LogError, match="looks like milliseconds"):
        read_log(p2)


def test_seconds_clock_is_read_and_a_slow_one_must_be_confirmed(tmp_path):
    assert read_log(_log_csv(tmp_path / "s.csv", np.arange(200) * 1e-3)).sample_time == pytest.approx(1e-3)
    slow = _log_csv(tmp_path / "s5.csv", np.arange(200) * 5.0)                # 0.2 Hz in seconds, or 200 Hz in ms
    with pytest.raises(LogError, match=r"5 s \(0\.2 Hz\) is too slow .* looks like milliseconds: set time_scale = "
                                       r"0\.001 in \[log\] \(sample time 0\.005 s\)"):
        read_log(slow)
    assert read_log(slow, LogOptions(sample_time=5.0)).sample_time == 5.0     # a clock in seconds, confirmed


@pytest.mark.parametrize("step, units", [(0.2, ["milliseconds"]), (0.5, ["milliseconds"]),
                                         (200.0, ["microseconds"]), (5000.0, ["microseconds"]),
                                         (50.0, ["milliseconds", "microseconds"])])
def test_a_clock_in_ms_or_us_is_caught_at_any_rate(tmp_path, step, units):
    """ms at 5 kHz (t = 0, 0.2, ...) and 2 kHz, us at 5 kHz and 200 Hz: not whole numbers, or far from 1, yet each
    read in seconds is a record of one sample every 0.2-5000 s; the message offers the scale of each unit that gives
    a servo rate (20 Hz - 100 kHz), and the suggested scale reads the log."""
    p = _log_csv(tmp_path / "clock.csv", np.arange(300) * step)
    with pytest.raises(LogError) as info:
        read_log(p)
    msg = str(info.value)
    for name in ("milliseconds", "microseconds"):
        assert (f"looks like {name}" in msg) == (name in units)
    scale = 1e-3 if units[0] == "milliseconds" else 1e-6
    assert read_log(p, LogOptions(time_scale=scale)).sample_time == pytest.approx(step * scale)


def test_time_stamps_coarser_than_the_step_are_named_as_such(tmp_path):
    """A 5 kHz log with its times rounded to 1 ms when written: not duplicated rows, a coarse time column."""
    p = _log_csv(tmp_path / "coarse.csv", np.round(np.arange(400) * 2e-4, 3))
    with pytest.raises(LogError, match=r"intervals are 0: the time column's resolution is coarser than the sample "
                                       r"interval .* rebuild the column as t0 \+ k h"):
        read_log(p)
    t = np.arange(400) * 1e-3
    t[100] = t[99]                                                           # one duplicated stamp: a repeated row
    with pytest.raises(LogError, match="a repeated time stamp: if the row repeats the previous one, remove it"):
        read_log(_log_csv(tmp_path / "dup.csv", t))


def test_repeated_time_stamps_are_counted_with_their_rows(tmp_path):
    """A logger that writes a row twice at each buffer boundary: the message named the first repeat only, so a log
    with a few of them was repaired and read again once per repeat."""
    t = np.arange(1000) * 1e-3
    idx = np.r_[0:300, 299, 300:600, 599, 600:900, 899, 900:1000]
    with pytest.raises(LogError, match=r"data row 300, file line 302: .*a repeated time stamp, 3 in all \(data rows "
                                       r"300, 601 and 902\): if a row repeats the previous one, remove it"):
        read_log(_log_csv(tmp_path / "dups.csv", t[idx]))


def test_rows_written_twice_are_named_as_copies_with_their_file_lines(tmp_path):
    """A drive tool that writes whole rows twice: the message left the user to compare each repeat with the row above
    it, and gave the file's lines of the first only.  Repeats whose values differ keep the repair message."""
    t = np.arange(1000) * 1e-3
    x = np.sin(np.arange(1000) * 0.01)
    idx = np.r_[0:300, 299, 300:600, 599, 600:900, 899, 900:1000]
    with pytest.raises(LogError, match=r"a repeated time stamp, 3 in all \(data rows 300, 601 and 902, file lines 302, "
                                       r"603, 904\), each row an exact copy of the one above it \(a logger that wrote "
                                       r"it twice\): delete those rows"):
        read_log(_log_csv(tmp_path / "copies.csv", t[idx], x[idx]))
    with pytest.raises(LogError, match=r"data row 300, file line 302: .*a repeated time stamp, the row an exact copy of "
                                       r"the one above it .*: delete it"):
        read_log(_log_csv(tmp_path / "copy.csv", t[idx[:400]], x[idx[:400]]))
    moved = x[idx].copy()
    moved[601] += 1e-3                                   # one of the three is no copy: its time is wrong
    with pytest.raises(LogError, match=r"3 in all \(data rows 300, 601 and 902\): if a row repeats the previous one"):
        read_log(_log_csv(tmp_path / "mixed.csv", t[idx], moved))


def test_a_logger_restart_is_named_with_the_row_to_split_at(tmp_path):
    """The time reset to 0 mid-file (a logger restarted): "sort the log by time" would interleave two records."""
    t = np.arange(400) * 1e-3
    t[200:] -= t[200]
    with pytest.raises(LogError, match=r"data row 200, file line 202: time 0 does not increase \(previous 0.199\); the "
                                       r"time jumps back by 0.199 s \(199 sample intervals\) and increases from there: "
                                       r"the logger restarted.*split the file before data row 200, file line 202") as exc:
        read_log(_log_csv(tmp_path / "restart.csv", t))
    assert "sort the log" not in str(exc.value)


@pytest.mark.parametrize("bits, scale", [(32, 1e-6), (16, 1e-3)])
def test_a_clock_counter_that_wraps_is_named_with_the_unwrap_not_as_a_restart(tmp_path, bits, scale):
    """A drive's clock as a 32-bit microsecond counter (it wraps every 71.6 min) or a 16-bit millisecond one (every
    65.5 s): the wrap, a jump back by the counter's period less one step, was named a logger restart, with the fix
    of splitting one continuous record in two."""
    period = 2 ** bits
    ticks = np.arange(400) * round(1e-3 / scale) + period - 200 * round(1e-3 / scale)
    p = _log_csv(tmp_path / "wrap.csv", ticks % period)
    with pytest.raises(LogError, match=rf"data row 200, file line 202: .*a {bits}-bit counter that wraps .*"
                                       rf"numpy\.unwrap\(t, period={period}\)") as exc:
        read_log(p, LogOptions(time_scale=scale))
    assert "restarted" not in str(exc.value) and "split the file" not in str(exc.value)
    # the fix reads the record whole
    unwrapped = _log_csv(tmp_path / "unwrapped.csv", np.unwrap(ticks % period, period=period))
    assert len(read_log(unwrapped, LogOptions(time_scale=scale)).t) == 400


@pytest.mark.parametrize("first", [1.0, 1e-3])
def test_a_numeric_row_under_the_header_that_is_not_data_names_skip_rows(tmp_path, first):
    """A logger's row of channel numbers (1, 2, 3, ...) or of resolutions (0.001, ...) under the header was read as
    the first sample: the time then fell back at data row 1, named a logger restart ("split the file before data row
    1") or a stamp out of order ("sort the log by time")."""
    t = np.r_[first, np.arange(400) * 1e-3]
    p = _log_csv(tmp_path / "chan.csv", t)
    with pytest.raises(LogError, match=r"data row 1, file line 3: .*the first data row \(data row 0, file line 2\) "
                                       r"is not the record's first sample: if the row under the header is not "
                                       r"data \(channel numbers, scales, resolutions\), skip it with \[log\] "
                                       r"skip_rows") as exc:
        read_log(p)
    assert "split the file" not in str(exc.value) and "sort the log" not in str(exc.value)
    assert len(read_log(p, LogOptions(skip_rows=1)).t) == 400


def test_one_time_stamp_out_of_order_is_named_as_such(tmp_path):
    t = np.arange(400) * 1e-3
    t[100] = t[99] - 5e-4                                                    # one stamp half a step back
    with pytest.raises(LogError, match=r"data row 100, .*a time stamp out of order, 0.0005 s back \(0.5 sample "
                                       r"intervals\): if a stamp is wrong \(a clock glitch\), repair it; if the "
                                       r"logger wrote the rows out of order, sort the log by time"):
        read_log(_log_csv(tmp_path / "back.csv", t))


def test_a_jittering_clock_is_offered_the_tolerance_that_reads_it(tmp_path):
    """Times stored as float32 at 5 kHz: each step is off by up to 0.2 %; the message names [log] time_tolerance with a
    value that then reads the log on its mean step."""
    t = (np.arange(60000) * 2e-4).astype(np.float32).astype(float)          # 12 s: steps off by up to 0.2 %
    p = _log_csv(tmp_path / "f32.csv", t)
    with pytest.raises(LogError, match=r"set \[log\] time_tolerance = ([0-9.e-]+) ") as info:
        read_log(p)
    tol = float(str(info.value).split("time_tolerance = ")[1].split(" ")[0])
    assert 1e-3 < tol < 0.05
    assert read_log(p, LogOptions(time_tolerance=tol)).sample_time == pytest.approx(2e-4, rel=1e-6)


def test_stamps_that_jitter_by_a_few_percent_are_offered_the_tolerance_not_a_resampling(tmp_path):
    """+/-3 % on each stamp (up to 6 % on an interval): the message said "resample the log to a uniform grid" (which
    invents a closed-loop record's samples) and offered no time_tolerance; read on its mean step with it."""
    t = np.arange(2000) * 1e-3 + np.random.default_rng(0).uniform(-0.03, 0.03, 2000) * 1e-3
    p = _log_csv(tmp_path / "jitter.csv", t)
    with pytest.raises(LogError, match=r"set \[log\] time_tolerance = ([0-9.e-]+) ") as info:
        read_log(p)
    assert "resample the log" not in str(info.value)
    tol = float(str(info.value).split("time_tolerance = ")[1].split(" ")[0])
    assert 0.05 < tol < 0.2
    assert read_log(p, LogOptions(time_tolerance=tol)).sample_time == pytest.approx(1e-3, rel=1e-4)


def test_a_sample_time_that_disagrees_with_the_file_names_both_fixes(tmp_path):
    p = _log_csv(tmp_path / "h.csv", np.arange(200) * 5e-3)
    with pytest.raises(LogError, match=r"sample time 0\.005 s, but \[log\] sample_time = 0\.001 s; set \[log\] "
                                       r"sample_time = 0\.005 \(the file's step\) or remove it"):
        read_log(p, LogOptions(sample_time=1e-3))


def test_nan_position_names_on_nan_skip_and_the_file_line(tmp_path):
    x = np.linspace(0.0, 1.0, 50)
    x[20] = np.nan
    p = _log_csv(tmp_path / "nan.csv", np.arange(50) * 1e-3, x)
    with pytest.raises(LogError, match=r"data row 20, file line 22: value nan .*\[log\] on_nan = \"skip\""):
        read_log(p)
    assert read_log(p, LogOptions(on_nan="skip")).dropouts == 1


# -- optional extras ------------------------------------------------------------------------


def test_missing_dask_is_a_one_line_install_hint(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "dask", None)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    assert main(["sweep", "servo-benchmark", "--trials", "1", "--dask", "local", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and 'pip install "servoid[dask]"' in err and "Traceback" not in err


def test_missing_pyarrow_and_control(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    p = tmp_path / "log.parquet"
    p.write_bytes(b"PAR1")
    with pytest.raises(servoid.errors.MissingExtraError, match=r'pip install "servoid\[parquet\]"'):
        read_log(p)
    monkeypatch.setitem(sys.modules, "control", None)
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    from servoid.export import to_control

    with pytest.raises(servoid.errors.MissingExtraError, match=r'pip install "servoid\[control\]"'):
        to_control(dict(zip(cfg.plant.parameters, cfg.plant.theta)), cfg)


def test_missing_aiohttp_is_refused_before_the_live_warm_up(monkeypatch, capsys, tmp_path):
    # before: `servoid live --http` without the extra compiled and warmed up the identifier first (40 s on a
    # fresh install) and only then said that the dashboard needs aiohttp
    monkeypatch.setitem(sys.modules, "aiohttp", None)
    monkeypatch.setitem(sys.modules, "aiohttp.web", None)
    warmed = []
    monkeypatch.setattr("servoid.cli.warm_up", lambda *a, **k: warmed.append(a))
    out = tmp_path / "live"
    assert main(["live", "-c", "servo-benchmark", "--listen", "udp://127.0.0.1:0", "--http", "127.0.0.1:0",
                 "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert 'pip install "servoid[live]"' in captured.err and "Traceback" not in captured.err
    assert warmed == [] and "warming up" not in captured.out
    assert not out.exists() or list(out.iterdir()) == []


# -- --help ----------------------------------------------------------------------------------


def _parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


def test_every_option_has_help_and_no_markup():
    for parser in _parsers(build_parser()):
        for action in parser._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            assert action.help and action.help.strip(), f"{parser.prog} {action.dest}: no help text"
        text = parser.format_help()
        assert "``" not in text and ":class:" not in text and ":func:" not in text, parser.prog


def test_method_help_lists_every_method_with_a_line(capsys):
    with pytest.raises(SystemExit):
        main(["identify", "--help"])
    out = capsys.readouterr().out
    assert set(METHOD_DESCRIPTIONS) == set(METHODS)
    for m in METHODS:
        assert f"  {m:<21}{METHOD_DESCRIPTIONS[m]}" in out


# -- result table ------------------------------------------------------------------------------


def test_identification_table_keeps_huge_values_in_their_columns():
    from servoid.identification import Identification

    res = Identification("rmc", "RMC (reconstruction)", ("a", "b"), np.array([1.2345e7, -3.6261548930e7]),
                         np.zeros(2), np.array([19.62, 0.5]), np.zeros(1), None, {},
                         warnings=[])
    lines = res.table().splitlines()
    head = lines[1]
    assert head.split() == ["parameter", "estimate", "true", "error", "%"]
    for line in lines[2:]:
        cells = line.split()
        assert len(cells) == 4, line                      # never two values run together
        assert len(line) == len(head), line               # fixed widths
    assert "-3.62615e+07" in lines[3] and "19.62" in lines[2]


# -- file modes --------------------------------------------------------------------------------


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_respect_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        p = atomic_write_text(tmp_path / "out.txt", "x\n")
    finally:
        os.umask(old)
    assert p.stat().st_mode & 0o777 == mode


def test_a_record_shorter_than_the_filters_start_up_names_the_filter_and_its_fix():
    from conftest import config_from

    from servoid.io.config import parse_config

    # the servo benchmark (reference x_d2, 1 and 2 rad/s) with rls's filter derived from it: a double pole at
    # 6 rad/s, whose start-up is ln(1e6) / 6 = 2.3 s
    raw = config_from("servo-benchmark", simulation={"duration": 1.0}).raw
    raw["identifier"]["rls"] = {}
    cfg = parse_config(raw)
    with pytest.raises(ServoidError) as exc:
        servoid.identify(servoid.simulate(cfg), cfg, "rls")
    msg = str(exc.value)
    assert "state-variable filter" in msg and "identifier.rls.r1" in msg and "1 s" in msg


def _theta0_with_a_wrong_signed_input_gain(method: str):
    """Zoo seed 41's servo-gravity-000 (6 s) identified by ``method`` with theta0 as drawn, then with its input gain's
    sign flipped: ``(right, flipped)``."""
    import copy

    import servoid
    from servoid.experiments.zoo import draw_plants
    from servoid.io.config import parse_config

    raw = copy.deepcopy(draw_plants(1, 41)[0].raw)
    raw["identifier"]["uncertainty"] = "none"
    raw["simulation"]["duration"] = 6.0
    log = servoid.simulate(parse_config(raw))
    right = servoid.identify(log, parse_config(raw), method)
    raw["identifier"]["theta0"][raw["plant"]["regressor"].index("input")] *= -1
    return right, servoid.identify(log, parse_config(raw), method)


def test_an_estimation_system_that_diverges_on_a_wrong_signed_input_gain_says_so():
    """theta0 with the input gain's sign flipped: the estimation system's PD loop is positive feedback and diverges;
    the warning names identifier.theta0, the gain and kp (it said only "diverged")."""
    right, res = _theta0_with_a_wrong_signed_input_gain("proposed")
    assert not any("opposite sign" in w for w in right.warnings)
    assert any("diverged" in w and "identifier.theta0 gives the input gain -" in w and "kp = " in w
               for w in res.warnings)


def test_an_estimation_system_that_survives_a_wrong_signed_input_gain_says_so_too():
    """On the servo benchmark the flipped gain does not diverge: proposed ended at b = 380 for 87 (a = -15 for 0.35)
    without a word (uncertainty "none"); the start's fault is named whatever the end, and only where it was made."""
    from conftest import example_raw

    from servoid.io.config import parse_config

    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = 4.0
    raw["identifier"]["uncertainty"] = "none"
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    right = servoid.identify(log, cfg, "proposed")
    raw["identifier"]["theta0"][1] = -raw["identifier"]["theta0"][1]
    res = servoid.identify(log, parse_config(raw), "proposed")
    assert not res.history.diverged
    assert not any("opposite sign" in w for w in right.warnings)
    assert any(w.startswith("identifier.theta0 gives the input gain -43.5, of the opposite sign to the controller's "
                            "kp = 1:") and "may not have recovered" in w for w in res.warnings)
    # a regression method's theta0 is its prior only: no loop to speak of
    assert not any("opposite sign" in w for w in servoid.identify(log, parse_config(raw), "rls").warnings)


def test_a_batch_ls_cutoff_that_falls_back_on_a_wrong_signed_theta0_says_so():
    """The model-corrected batch LS places its cut-off by the PD loop as theta0 sees it; an input gain of the wrong
    sign gives no loop, and the cut-off fell back to 30 Hz silently (a review: 0.17 % with theta0 right, 1.02 % so)."""
    right, res = _theta0_with_a_wrong_signed_input_gain("batch-ls")
    assert not any("fell back to lowpass_hz" in w for w in right.warnings)
    assert res.settings["corrected"]["cutoff_hz"] == 30.0
    assert any(w.startswith("identifier.theta0 gives no stable PD loop (input gain -") and "fell back to lowpass_hz = 30"
               in w for w in res.warnings)


# -- what a wrong path or name says ---------------------------------------------------------------


def test_a_log_or_config_that_is_a_directory_says_so(tmp_path, capsys):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(servoid.example_path("duffing").read_text())
    assert main(["identify", str(tmp_path), "-c", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert f"log file {str(tmp_path)!r} is a directory; give the log file inside it" in err
    assert "does not exist" not in err
    assert main(["identify", str(tmp_path / "log.csv"), "-c", str(tmp_path)]) == 2
    assert f"config file {str(tmp_path)!r} is a directory" in capsys.readouterr().err


def test_an_unknown_example_name_lists_the_examples(capsys):
    assert main(["identify", "--example", "nonesuch"]) == 2
    err = capsys.readouterr().err
    assert "--example 'nonesuch' is not a shipped example" in err and "does not exist" not in err
    assert all(name in err for name in servoid.examples())
    assert main(["simulate", "nonesuch", "-o", "never.csv"]) == 2
    err = capsys.readouterr().err
    assert "config 'nonesuch' is neither a file nor a shipped example" in err and "servo-benchmark" in err


@pytest.mark.parametrize("given", ["examples/emps.toml", "emps.toml"])
def test_a_missing_example_path_outside_a_checkout_names_the_example(given, capsys, tmp_path, monkeypatch):
    # a user's own directory, not the repository: its examples/ (the docs' paths) is not there
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", given, "-o", "never.csv"]) == 2
    err = capsys.readouterr().err
    assert f"config file {given!r} does not exist" in err and str(tmp_path) in err
    assert "give its name, 'emps', in place of the path" in err and "load_config" not in err
    assert not (tmp_path / "never.csv").exists()


@pytest.mark.parametrize("command", ["reproduce", "bench"])
@pytest.mark.parametrize("readme", ["absent", "no markers"])
def test_update_readme_is_checked_before_the_run(command, readme, capsys, tmp_path, monkeypatch):
    # before: in a user's own folder (not servoid's checkout) `--update-readme README.md` ran the whole study,
    # minutes, then stopped on the missing file (an OSError) or on the markers its README does not have
    started = []
    monkeypatch.setattr("servoid.experiments.report.run_paper_study", lambda *a, **k: started.append(a) or 1 / 0)
    monkeypatch.setattr("servoid.experiments.bench.simulate", lambda *a, **k: started.append(a) or 1 / 0)
    monkeypatch.chdir(tmp_path)
    if readme == "no markers":
        (tmp_path / "README.md").write_text("# my motor rig\n")
    argv = [command, "--update-readme", "README.md", "--quiet"] + (["--quick", "--out", "r"] if command == "reproduce"
                                                                   else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert started == [] and "Traceback" not in err
    assert ("no such file" if readme == "absent" else "not found; add them where the tables belong") in err, err
    assert ("reproduce:begin" if command == "reproduce" else "bench:begin") in err, err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("argv", [["identify", "log.csv"], ["validate", "log.csv", "--parameters", "p.json"],
                                  ["tune", "log.csv"], ["live", "--listen", "-"], ["replay", "log.csv"]])
def test_a_missing_configuration_says_where_to_get_one(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "-c/--config" in err and "servoid examples lists them with their files" in err, err


def test_a_log_too_short_for_a_time_axis_names_the_file(tmp_path):
    p = _log_csv(tmp_path / "one.csv", np.array([0.0]))
    with pytest.raises(LogError, match=r"^log '.*one\.csv': column 't': need at least 3 samples, got 1$"):
        read_log(p)
    nan = _log_csv(tmp_path / "nan.csv", np.arange(5) * 1e-3, np.array([0.0, 1.0, np.nan, 2.0, 3.0]))
    with pytest.raises(LogError, match=r"^log '.*nan\.csv': column 'position', data row 2, file line 4"):
        read_log(nan)


def test_a_motion_over_few_sensor_steps_is_named():
    """A reference of 0.02 rad on a 1000-count encoder (4 steps; a review's record, every method hundreds of % off):
    the warning names the span in steps and the fix; the duffing example's motion (thousands of steps) is not."""
    import math

    from conftest import config_from

    import servoid
    from servoid.identification import MIN_SPAN_STEPS, _span_warning

    cfg = config_from("duffing", simulation={"duration": 2.0}, sensor={"resolution": 2 * math.pi / 1000},
                      reference={"kind": "sines", "amplitudes": [0.02], "frequencies": [1.0]})
    log = servoid.simulate(cfg)
    steps = float(np.ptp(log.position)) / (2 * math.pi / 1000)
    assert steps < MIN_SPAN_STEPS
    msg = _span_warning(log, cfg)
    assert msg and f"spans only {steps:.3g} steps" in msg and "larger reference amplitude" in msg, msg
    assert _span_warning(servoid.simulate(config_from("duffing", simulation={"duration": 2.0})),
                         config_from("duffing")) is None


def test_a_dead_input_channel_is_named_by_the_batch_ls_not_its_rank():
    """A log whose input column is constant (the command channel unmapped): the batch LS's regression is rank
    deficient, and its error led with "X: its 4 columns are linearly dependent" where the record check names the
    dead channel and the fix."""
    from servoid.record import Log as RecordLog

    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    sim = servoid.simulate(cfg)
    n = 6000
    log = RecordLog(t=sim.t[:n], position=sim.position[:n], reference=sim.reference[:n],
                    reference_velocity=sim.reference_velocity[:n], input=np.zeros(n))
    with pytest.raises(ServoidError, match=r"^the logged input .* is constant \(0\) over the record.*map \[log\] "
                                           r"input.*the batch LS cannot separate .*linearly dependent"):
        servoid.identify(log, cfg, "batch-ls")


AXIS = """
[plant]
parameters = ["a", "fc", "k", "off", "b"]
regressor = ["-velocity", "-tanh(0.5*velocity)", "-position", "1", "input"]
theta = [5.0, 300.0, 20.0, 50.0, 2000.0]
[controller]
kp = 0.5
kd = 0.02
velocity_source = "difference"
[reference]
kind = "sines"
amplitudes = [40.0, 15.0]
frequencies = [2.0, 7.0]
offset = 10.0
[sensor]
resolution = 0.001
[simulation]
duration = 2.0
sample_time = 0.001
[identifier]
uncertainty = "none"
weights = "rule"
"""


def test_a_shadow_that_diverges_on_a_wrong_signed_input_gain_says_so():
    """A user's belt axis (mm) with theta0's input gain negative: the default method's shadow diverged (at 13.5 s with
    b0 = -2000; at 0.4 s with -20000) and the run
    stopped with "use a smaller shadow_tau or start closer (theta0)", nothing of the sign (a divergence the run
    survives is warned with it, above); the streaming path alike."""
    import servoid

    log = servoid.simulate(servoid.load_config(AXIS))
    cfg = servoid.load_config(AXIS + "theta0 = [5.0, 300.0, 20.0, 50.0, -20000.0]\n")
    for run in (servoid.identify, servoid.identification.identify_streaming):
        with pytest.raises(servoid.ServoidError, match=r"shadow estimation system's position is not finite .*; "
                                                       r"identifier\.theta0 gives the input gain -2e\+04, of the opposite "
                                                       r"sign to the controller's kp = 0\.5"):
            run(log, cfg)


@slow_without_jit
def test_an_estimate_held_at_theta0_by_its_prior_says_so(monkeypatch):
    """The belt axis logged in km with no [reference] of sines (a recorded log's configuration): the default prior,
    weighed for 4 position units per s^2, held the default method 0.01-1 % from theta0 while the batch LS found the
    plant; it was told only that every parameter disagrees with the batch LS by -50 %."""
    import re

    import servoid
    import servoid.assessment

    # the model-corrected batch LS to compare with, as by default (the suite without the JIT sets the low-pass one)
    monkeypatch.setattr(servoid.assessment, "COMPARE_DERIVATIVES", None)
    km = (AXIS.replace("-tanh(0.5*velocity)", "-tanh(0.5e6*velocity)").replace("kp = 0.5", "kp = 0.5e6")
          .replace("kd = 0.02", "kd = 0.02e6").replace("theta = [5.0, 300.0, 20.0, 50.0, 2000.0]",
                                                       "theta = [5.0, 300e-6, 20.0, 50e-6, 2000e-6]")
          .replace("amplitudes = [40.0, 15.0]", "amplitudes = [40e-6, 15e-6]").replace("offset = 10.0", "offset = 10e-6")
          .replace("resolution = 0.001", "resolution = 1e-9").replace("duration = 2.0", "duration = 5.0")
          .replace('uncertainty = "none"', 'uncertainty = "twins"\ntwins = 2'))
    log = servoid.simulate(servoid.load_config(km))
    recorded = re.sub(r"\[reference\]\n(.*\n){4}", "", km) + "theta0 = [2.5, 150e-6, 10.0, 25e-6, 1000e-6]\n"
    # since the defaults read a logged reference's sines, this log's prior is weighed for its reference: the method
    # leaves its start, and nothing of the kind is said
    free = servoid.identify(log, servoid.load_config(recorded))
    assert free.settings["reference"]["sines"] is not None
    assert not any("tenth of the way" in w for w in free.warnings), free.warnings
    # a logged reference without sines (a trajectory, a set-point move) leaves the prior unscaled, as before
    import servoid.identification

    monkeypatch.setattr(servoid.identification, "recorded_reference", lambda config, log, samples=None: config)
    res = servoid.identify(log, servoid.load_config(recorded))
    assert any("disagrees with the batch LS" in w for w in res.warnings)
    assert any(w.startswith("a, fc, k, off and b moved from theta0 less than a tenth of the way to the batch LS's "
                            "values: the method barely left its start, so its prior (P0) held it") for w in res.warnings)
    # the same record in mm, as the file holds it: the method leaves its start, and nothing of the kind is said
    mm = servoid.identify(servoid.simulate(servoid.load_config(AXIS.replace("duration = 2.0", "duration = 5.0"))),
                          servoid.load_config(AXIS.replace("duration = 2.0", "duration = 5.0")
                                              .replace('uncertainty = "none"', 'uncertainty = "twins"\ntwins = 2')))
    assert not any("tenth of the way" in w for w in mm.warnings)


@pytest.mark.parametrize("method", ["proposed", "rls"])
def test_a_record_too_short_to_start_names_its_seconds_and_the_clock_unit(method):
    # a 20 s ms-clock log read with time_scale = 1e-6 (taken for microseconds) is 0.02 s long: the run said only
    # "the record (10001 samples) is shorter than the differentiator's warm-up; use ... a shorter window"
    from conftest import example_raw

    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = 0.3
    cfg = servoid.load_config(raw)
    log = servoid.simulate(cfg)
    fast = Log(t=log.t * 1e-3, position=log.position, reference=log.reference,
               reference_velocity=log.reference_velocity * 1e3, input=log.input)
    with pytest.raises(ServoidError, match=r"the identifier never started: the record \(301 samples, 0\.000301 s at a "
                                           r"sample time of 1e-06 s\) is shorter .*; if the machine ran longer than "
                                           r"that, the log's clock is read in another unit: check \[log\] time_scale"):
        servoid.identify(fast, cfg, method)
