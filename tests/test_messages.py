"""What a user reads: plain numbers, millisecond clocks, optional extras, --help, result tables, file modes."""

import argparse
import os
import sys

import numpy as np
import pytest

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


def test_seconds_clock_is_not_called_milliseconds(tmp_path):
    assert read_log(_log_csv(tmp_path / "s.csv", np.arange(200) * 1e-3)).sample_time == pytest.approx(1e-3)
    assert read_log(_log_csv(tmp_path / "s5.csv", np.arange(200) * 5.0)).sample_time == 5.0   # slow, not ms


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
