"""Log formats and explicit unit options: .mat, Parquet, CSV; scales; a millisecond clock."""

import csv
import re

import numpy as np
import pytest
import scipy.io

from servoid.errors import ConfigError, LogError
from servoid.io.readers import LogOptions, read_log


def _data(n=50, dt=1e-3):
    t = np.arange(n) * dt
    return {"time": t, "q": np.sin(t), "qd": np.cos(t), "u": 0.1 * t}


def test_mat_log_with_mapping(tmp_path):
    d = _data()
    scipy.io.savemat(tmp_path / "log.mat", d)
    log = read_log(tmp_path / "log.mat", LogOptions({"t": "time", "position": "q", "reference": "qd", "input": "u"}))
    np.testing.assert_array_equal(log.position, d["q"])
    with pytest.raises(LogError, match=r"variable 'vir' \(for 'input'\) is missing; the file has"):
        read_log(tmp_path / "log.mat", LogOptions({"t": "time", "position": "q", "reference": "qd", "input": "vir"}))


def test_mat_matrix_columns_by_matlab_index(tmp_path):
    # a logger's (or Simulink's "To Workspace") one matrix, N x 4: the message said "variable 't' is missing; the file
    # has ['data']. Map it ..., e.g. t = "<variable>"", and mapping t = "data" could only be refused
    d = _data()
    scipy.io.savemat(tmp_path / "log.mat", {"data": np.column_stack([d["time"], d["q"], d["qd"], d["u"]])})
    with pytest.raises(LogError, match=r"variable 't' \(for 't'\) is missing; the file has \['data'\] \('data' is a "
                                       r"50 x 4 matrix\)\. Map each field to a matrix column .* t = \"data\(:,1\)\""):
        read_log(tmp_path / "log.mat")
    cols = {"t": "data(:,1)", "position": "data(:,2)", "reference": "data(:, 3)", "input": "data(:,4)"}
    log = read_log(tmp_path / "log.mat", LogOptions(cols))
    np.testing.assert_array_equal(log.position, d["q"])
    np.testing.assert_array_equal(log.input, d["u"])
    with pytest.raises(LogError, match=r"\[log\] input = \"data\(:,5\)\": the matrix 'data' has 4 columns"):
        read_log(tmp_path / "log.mat", LogOptions(dict(cols, input="data(:,5)")))
    with pytest.raises(LogError, match=r"variable 'data' \(for 'input'\) is a matrix of shape \(50, 4\); name its "
                                       r"column .* input = \"data\(:,1\)\""):
        read_log(tmp_path / "log.mat", LogOptions(dict(cols, input="data")))


def test_a_column_of_a_wide_mat_matrix_says_the_signals_are_rows(tmp_path):
    # a 4 x N matrix (MATLAB's [t; q; r; u]) mapped t = "data(:,1)" read 4 values: "time 0 repeats the previous one,
    # and 2 of 3 intervals are 0: the time column's resolution is coarser than the sample interval"
    d = _data()
    scipy.io.savemat(tmp_path / "log.mat", {"data": np.vstack([d["time"], d["q"], d["qd"], d["u"]])})
    cols = {"t": "data(:,1)", "position": "data(:,2)", "reference": "data(:,3)", "input": "data(:,4)"}
    with pytest.raises(LogError, match=r"\[log\] t = \"data\(:,1\)\": the matrix 'data' is 4 x 50, so its column 1 "
                                       r"holds 4 values: its signals look stored as rows .* save it transposed"):
        read_log(tmp_path / "log.mat", LogOptions(cols))


def test_mat_struct_fields_by_dotted_name(tmp_path):
    # a drive tool's log: every column a field of one struct (nested one level deeper for the input)
    d = _data()
    scipy.io.savemat(tmp_path / "log.mat", {"drive_log": {"time_s": d["time"], "q": d["q"], "qd": d["qd"],
                                                          "cmd": {"u": d["u"]}}})
    log = read_log(tmp_path / "log.mat", LogOptions({"t": "drive_log.time_s", "position": "drive_log.q",
                                                     "reference": "drive_log.qd", "input": "drive_log.cmd.u"}))
    np.testing.assert_array_equal(log.position, d["q"])
    np.testing.assert_array_equal(log.input, d["u"])
    # a top-level name that is not there: the struct's fields are listed, with the dotted name to map
    with pytest.raises(LogError, match=r"variable 'time_s' \(for 't'\) is missing.*'drive_log' is a struct with "
                                       r"fields \['time_s', 'q', 'qd', 'cmd'\].*t = \"drive_log.time_s\""):
        read_log(tmp_path / "log.mat", LogOptions({"t": "time_s", "position": "drive_log.q",
                                                   "reference": "drive_log.qd", "input": "drive_log.cmd.u"}))
    # the struct itself mapped to a column
    with pytest.raises(LogError, match=r"variable 'drive_log.cmd' \(for 'input'\) is a struct with fields \['u'\]; "
                                       r"name one of its fields.*input = \"drive_log.cmd.u\""):
        read_log(tmp_path / "log.mat", LogOptions({"t": "drive_log.time_s", "position": "drive_log.q",
                                                   "reference": "drive_log.qd", "input": "drive_log.cmd"}))


def test_mat_struct_array_elements_by_matlab_index(tmp_path):
    # Simulink's "To Workspace" as a structure with time, one signal per element of a struct array
    # (simout.signals(k).values): "variable 'simout.signals(1).values' is missing; the file has ['simout.signals',
    # ...]", with the example position = "simout.time"
    d = _data()
    signals = np.empty((1, 3), dtype=[("values", object), ("label", object)])
    for k, name in enumerate(("q", "qd", "u")):
        signals[0, k] = (d[name][:, None], name)
    scipy.io.savemat(tmp_path / "simout.mat", {"simout": {"time": d["time"][:, None], "signals": signals}})
    cols = {"t": "simout.time", "position": "simout.signals(1).values", "reference": "simout.signals(2).values",
            "input": "simout.signals(3).values"}
    log = read_log(tmp_path / "simout.mat", LogOptions(cols))
    np.testing.assert_array_equal(log.position, d["q"])
    np.testing.assert_array_equal(log.input, d["u"])
    with pytest.raises(LogError, match=r"variable 'simout.signals\(4\).values' \(for 'input'\) is missing; the file "
                                       r"has \[.*'simout.signals\(3\).values'.*\]"):
        read_log(tmp_path / "simout.mat", LogOptions(dict(cols, input="simout.signals(4).values")))
    # one signal of width 2: a matrix column in an element
    signals[0, 0] = (np.column_stack([d["q"], d["qd"]]), "q, qd")
    scipy.io.savemat(tmp_path / "wide.mat", {"simout": {"time": d["time"][:, None], "signals": signals}})
    log = read_log(tmp_path / "wide.mat", LogOptions(dict(cols, position="simout.signals(1).values(:,1)",
                                                          reference="simout.signals(1).values(:,2)")))
    np.testing.assert_array_equal(log.reference, d["qd"])


def test_input_delay_reads_the_input_as_the_plant_received_it(tmp_path):
    d = _data()
    scipy.io.savemat(tmp_path / "log.mat", d)
    cols = {"t": "time", "position": "q", "reference": "qd", "input": "u"}
    log = read_log(tmp_path / "log.mat", LogOptions(cols, input_delay=2))
    np.testing.assert_array_equal(log.input[2:], d["u"][:-2])
    assert log.input[0] == log.input[1] == d["u"][0] and log.input_delay == 2
    assert read_log(tmp_path / "log.mat", LogOptions(cols)).input_delay == 0
    for bad in (-1, 0.5, True):
        with pytest.raises(ConfigError, match="log.input_delay"):
            LogOptions.from_section({"input_delay": bad})


def test_mat_log_with_nan_names_the_row(tmp_path):
    d = _data()
    d["q"][17] = np.nan
    scipy.io.savemat(tmp_path / "log.mat", d)
    with pytest.raises(LogError, match=r"column 'q' \(\[log\] position\), data row 17: value nan"):
        read_log(tmp_path / "log.mat", LogOptions({"t": "time", "position": "q", "reference": "qd", "input": "u"}))


def test_parquet_log(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    d = _data()
    pq.write_table(pa.table({"t": d["time"], "position": d["q"], "reference": d["qd"], "input": d["u"]}),
                   tmp_path / "log.parquet")
    log = read_log(tmp_path / "log.parquet")
    np.testing.assert_array_equal(log.input, d["u"])


def test_a_boolean_column_is_refused_like_true_in_a_csv(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    d = _data()
    pq.write_table(pa.table({"t": d["time"], "position": d["q"], "reference": d["qd"], "input": d["u"] > 0.001}),
                   tmp_path / "log.parquet")
    with pytest.raises(LogError, match="column 'input' \\(for 'input'\\) holds booleans"):
        read_log(tmp_path / "log.parquet")


def test_millisecond_clock_is_caught_and_scaled_on_request(tmp_path):
    d = _data()
    p = tmp_path / "log.csv"
    rows = ["t,position,reference,input"] + [f"{1000 * t:.17g},{q:.17g},{r:.17g},{u:.17g}" for t, q, r, u in
                                             zip(d["time"], d["q"], d["qd"], d["u"])]
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(LogError, match="looks like milliseconds: set \\[log\\] time_scale = 0.001"):
        read_log(p, LogOptions(sample_time=1e-3))
    log = read_log(p, LogOptions(sample_time=1e-3, time_scale=1e-3))
    assert log.sample_time == pytest.approx(1e-3)


def test_the_rates_follow_the_clock_unless_their_own_time_unit_is_given(tmp_path):
    """A clock in ms with the velocity columns per ms (one system of units) or per second (rate_time_scale = 1):
    both read as the same log in seconds; the hint for a ms clock says how."""
    d = _data()
    p = tmp_path / "log.csv"

    def write(per):
        rows = ["t,position,reference,input,reference_velocity,true_acceleration"]
        rows += [f"{1000 * t:.17g},{q:.17g},{q:.17g},{u:.17g},{r / per:.17g},{-q / per ** 2:.17g}"
                 for t, q, r, u in zip(d["time"], d["q"], d["qd"], d["u"])]
        p.write_text("\n".join(rows) + "\n")

    write(1000.0)                                    # rad/ms, rad/ms^2
    one = read_log(p, LogOptions(time_scale=1e-3))
    write(1.0)                                       # rad/s, rad/s^2
    other = read_log(p, LogOptions(time_scale=1e-3, rate_time_scale=1.0))
    for log in (one, other):
        np.testing.assert_allclose(log.reference_velocity, d["qd"], rtol=1e-12)
        np.testing.assert_allclose(log.true_acceleration, -d["q"], rtol=1e-12, atol=1e-15)
    # read per clock unit by default, they would be 1000 times too fast
    assert np.allclose(read_log(p, LogOptions(time_scale=1e-3)).reference_velocity, 1000 * d["qd"])
    with pytest.raises(LogError, match="if they are per second, also set rate_time_scale = 1"):
        read_log(p)
    assert LogOptions.from_section({"rate_time_scale": 1.0}).rate_time_scale == 1.0


def test_position_scale_converts_counts(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("t,position,reference,input\n" + "\n".join(f"{k * 1e-3},{k},{k},0.0" for k in range(20)) + "\n")
    log = read_log(p, LogOptions(position_scale=5e-8))
    assert log.position[-1] == pytest.approx(19 * 5e-8)


def test_unknown_format_and_bad_options(tmp_path):
    p = tmp_path / "log.xlsx"
    p.write_text("x")
    with pytest.raises(LogError, match="unknown format"):
        read_log(p)
    with pytest.raises(ConfigError, match="log.time_scale"):
        LogOptions.from_section({"time_scale": -1.0})
    with pytest.raises(ConfigError, match="log.colour"):
        LogOptions.from_section({"colour": "red"})


def test_missing_reference_velocity_needed_by_the_controller(tmp_path):
    from conftest import config_from

    import servoid

    cfg = config_from("duffing", simulation={"duration": 0.5})
    log = servoid.simulate(cfg)
    log.reference_velocity = None
    with pytest.raises(LogError, match="reference_velocity"):
        servoid.identify(log, cfg)


def _ms_log(tmp_path, name="log.csv", sep=",", top="", under="", drop=None, n=40):
    """A log in ms with the columns named as a logger names them; ``top`` above the header, ``under`` below it."""
    p = tmp_path / name
    rows = [sep.join(f"{v:.17g}" for v in (k, 1e-3 * k, 2e-3 * k, 0.5)) for k in range(n) if k != drop]
    p.write_text(top + sep.join(["time_ms", "q", "qd", "u"]) + "\n" + under + "\n".join(rows) + "\n")
    return p


_MS = {"t": "time_ms", "position": "q", "reference": "qd", "input": "u", "time_scale": 1e-3}


def test_the_time_axis_messages_speak_of_seconds_after_time_scale(tmp_path):
    """A ms clock with a dropped row: the interval in seconds, and the file's values in its own unit."""
    with pytest.raises(LogError, match=r"column 'time_ms' \(\[log\] t\), data row 20, file line 22: sample interval "
                                       r"0\.002 s differs from the median "
                                       r"0\.001 s \(2 and 1 in the file's clock unit, \[log\] time_scale = 0\.001\)"):
        read_log(_ms_log(tmp_path, drop=20), LogOptions.from_section(_MS))


def test_comment_lines_above_the_header_are_skipped(tmp_path):
    top = "# axis-2 logger v3.1  units: time_ms [ms], q [rad], u [V]\n#\n"
    log = read_log(_ms_log(tmp_path, top=top), LogOptions.from_section(_MS))
    assert len(log) == 40 and log.sample_time == pytest.approx(1e-3)
    with pytest.raises(LogError, match=r"data row 20, file line 24: sample interval"):     # 2 comments + header
        read_log(_ms_log(tmp_path, top=top, drop=20), LogOptions.from_section(_MS))
    p = tmp_path / "hashed.csv"                           # a header written as a comment is skipped too: say so
    p.write_text("# banner\n#t,position,reference,input\n" + "\n".join(f"{k * 1e-3},0,0,0" for k in range(5)) + "\n")
    with pytest.raises(LogError, match="the 2 line.s. above it that start with '#' were skipped as comments"):
        read_log(p)


def test_a_units_row_names_skip_rows_and_is_skipped_with_it(tmp_path):
    p = _ms_log(tmp_path, under="ms,rad,rad,V\n")
    with pytest.raises(LogError, match=r"column 'time_ms', data row 0, file line 2: 'ms' is not a number; if the row "
                                       r"under the header .* skip_rows = 1"):
        read_log(p, LogOptions.from_section(_MS))
    log = read_log(p, LogOptions.from_section({**_MS, "skip_rows": 1}))
    assert len(log) == 40 and log.t[0] == 0.0
    with pytest.raises(LogError, match=r"data row 20, file line 23: sample interval"):     # header + units row
        read_log(_ms_log(tmp_path, under="ms,rad,rad,V\n", drop=20), LogOptions.from_section({**_MS, "skip_rows": 1}))
    with pytest.raises(LogError, match="'x' is not a number$"):           # a later row: no units row to skip
        read_log(_ms_log(tmp_path, under="0,0,0,0\nx,0,0,0\n"), LogOptions.from_section(_MS))
    for bad in (-1, 1.5, True, "1"):
        with pytest.raises(ConfigError, match=r"log\.skip_rows = .*: give the number of rows after the header"):
            LogOptions.from_section({"skip_rows": bad})


@pytest.mark.parametrize("sep, shown, key", [(";", "';'", '";"'), ("\t", "a tab", '"\\t"')])
def test_a_file_separated_by_another_character_names_delimiter(tmp_path, sep, shown, key):
    p = _ms_log(tmp_path, "log.txt", sep=sep)
    with pytest.raises(LogError, match=rf"the header is one field, which contains {shown}: the file looks separated "
                                       rf"by {shown}; set \[log\] delimiter = {re.escape(key)}$"):
        read_log(p, LogOptions.from_section(_MS))
    log = read_log(p, LogOptions.from_section({**_MS, "delimiter": sep}))
    np.testing.assert_array_equal(log.position, read_log(_ms_log(tmp_path), LogOptions.from_section(_MS)).position)
    for bad in ("", ";;", '"', 1):
        with pytest.raises(ConfigError, match=r"log\.delimiter = .*: give the one character between the fields"):
            LogOptions.from_section({"delimiter": bad})


def test_csv_options_are_refused_for_other_formats(tmp_path):
    d = _data()
    scipy.io.savemat(tmp_path / "log.mat", d)
    opts = {"t": "time", "position": "q", "reference": "qd", "input": "u"}
    read_log(tmp_path / "log.mat", LogOptions.from_section(opts))
    with pytest.raises(LogError, match=r"\[log\] skip_rows = 1 applies to CSV files only; remove it for this .mat"):
        read_log(tmp_path / "log.mat", LogOptions.from_section({**opts, "skip_rows": 1}))


def test_a_negative_scale_flips_the_sign_and_zero_is_refused(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("t,position,reference,reference_velocity,input\n"
                 + "\n".join(f"{k * 1e-3},{k},{2 * k},3,0.5" for k in range(20)) + "\n")
    log = read_log(p, LogOptions.from_section({"input_scale": -1, "position_scale": -2}))
    assert np.all(log.input == -0.5)
    assert log.position[-1] == -38 and log.reference[-1] == -76 and np.all(log.reference_velocity == -6)
    for key in ("input_scale", "position_scale"):
        with pytest.raises(ConfigError, match=rf"log\.{key} = 0: give a finite nonzero factor \(a negative one flips"):
            LogOptions.from_section({key: 0})
        with pytest.raises(ConfigError, match=rf"log\.{key} = inf"):
            LogOptions.from_section({key: float("inf")})
    for key in ("time_scale", "rate_time_scale", "sample_time", "time_tolerance"):      # times stay positive
        with pytest.raises(ConfigError, match=rf"log\.{key} = -1: give a positive number"):
            LogOptions.from_section({key: -1})


def test_identify_and_validate_read_a_path_with_the_configs_log_section(tmp_path):
    """``servoid.identify("log.csv", cfg)`` reads the file as ``servoid identify log.csv -c cfg`` does."""
    from conftest import config_from

    import servoid
    from servoid.io.config import parse_config
    from servoid.validation import validate

    cfg = config_from("duffing", simulation={"duration": 0.5})
    sim = servoid.simulate(cfg)
    p = tmp_path / "log.csv"
    p.write_text("time_ms,q,qd,qdd,u\n" + "\n".join(
        ",".join(repr(float(x)) for x in row)
        for row in zip(1e3 * sim.t, sim.position, sim.reference, sim.reference_velocity / 1e3, sim.input)) + "\n")
    raw = dict(cfg.raw, log={"t": "time_ms", "position": "q", "reference": "qd", "reference_velocity": "qdd",
                             "input": "u", "time_scale": 0.001})
    mapped = parse_config(raw)
    log = servoid.read_log(p, mapped)
    np.testing.assert_allclose(log.t, sim.t, rtol=1e-12)
    for given in (str(p), p):
        res = servoid.identify(given, mapped)
        np.testing.assert_array_equal(res.theta, servoid.identify(log, mapped).theta)
    params = dict(zip(cfg.plant.parameters, cfg.plant.theta))
    assert validate(str(p), mapped, params).errors_percent == validate(log, mapped, params).errors_percent
    for bad, name in ((3, "int"), ({"t": [0.0]}, "dict"), (np.zeros(3), "ndarray")):
        with pytest.raises(TypeError, match=rf"identify: log must be a servoid Log .* or the path of a log file "
                                            rf"\(str or os.PathLike\), got {name}; a table in memory"):
            servoid.identify(bad, mapped)
    with pytest.raises(TypeError, match="validate: log must be"):
        validate(b"log.csv", mapped, params)
    with pytest.raises(TypeError, match="read_log: options must be a configuration"):
        servoid.read_log(p, {"t": "time_ms"})
    assert "read_log" in servoid.__all__
    # None: the configuration's [log] path, as the command line reads it
    at = parse_config(dict(raw, log={**raw["log"], "path": str(p)}))
    np.testing.assert_array_equal(servoid.identify(None, at).theta, servoid.identify(log, mapped).theta)
    with pytest.raises(TypeError, match=r"no log given and the configuration has no \[log\] path"):
        servoid.identify(None, mapped)


def test_a_decimal_comma_is_named(tmp_path):
    p = tmp_path / "comma.csv"
    p.write_text("t;position;reference;input\n" + "\n".join(f"{k},0;0,5;0;0" for k in range(5)) + "\n")
    with pytest.raises(LogError, match=r"'0,0' is not a number; it is written with a decimal comma"):
        read_log(p, LogOptions.from_section({"delimiter": ";"}))


def test_a_decimal_comma_is_read_with_decimal(tmp_path):
    # a European spreadsheet's export (';' between the fields, ',' in the numbers): the message said "export the log
    # with [a decimal point]"; [log] decimal = "," reads it as the same file with points
    t = np.arange(200) * 1e-3
    rows = [f"{float(a)!r};{float(np.sin(a))!r};{float(np.cos(a))!r};{float(0.1 * a)!r}".replace(".", ",") for a in t]
    p = tmp_path / "euro.csv"
    p.write_text("t;position;reference;input\n" + "\n".join(rows) + "\n", encoding="utf-8")
    with pytest.raises(LogError, match=r"'0,0' is not a number; it is written with a decimal comma \(a European "
                                       r"spreadsheet's export\): set \[log\] decimal = \",\"$"):
        read_log(p, LogOptions.from_section({"delimiter": ";"}))
    log = read_log(p, LogOptions.from_section({"delimiter": ";", "decimal": ","}))
    np.testing.assert_array_equal(log.position, np.sin(t))
    np.testing.assert_array_equal(log.input, 0.1 * t)
    with pytest.raises(ConfigError, match=r"log\.decimal = ';': give the decimal mark"):
        LogOptions.from_section({"decimal": ";"})
    scipy.io.savemat(tmp_path / "log.mat", _data())
    with pytest.raises(LogError, match=r"decimal = ',' applies to CSV files only"):
        read_log(tmp_path / "log.mat", LogOptions({"t": "time", "position": "q", "reference": "qd", "input": "u"},
                                                  decimal=","))


def test_a_legacy_encoded_csv_is_named_and_read_with_encoding(tmp_path):
    # a Windows spreadsheet's "CSV" export, '°' in its header in Windows-1252: the message said "is not UTF-8 text
    # (byte 19); is it a binary file? Use .mat or .parquet"
    t = np.arange(100) * 1e-3
    text = "Zeit [s];Position [°];Soll [°];U [V]\r\n" + "".join(
        f"{float(a)!r};{float(np.sin(a))!r};0.0;0.5\r\n" for a in t)
    p = tmp_path / "excel.csv"
    p.write_bytes(text.encode("cp1252"))
    sec = {"t": "Zeit [s]", "position": "Position [°]", "reference": "Soll [°]", "input": "U [V]", "delimiter": ";"}
    with pytest.raises(LogError, match=r"is not UTF-8 text \(byte 19, line 1: 0xb0, '°' in Windows-1252\): it looks "
                                       r"like text in a legacy encoding .* set \[log\] encoding = \"cp1252\""):
        read_log(p, LogOptions.from_section(sec))
    log = read_log(p, LogOptions.from_section({**sec, "encoding": "cp1252"}))
    np.testing.assert_array_equal(log.position, np.sin(t))
    with pytest.raises(ConfigError, match=r"log\.encoding = 'latin-9000': give the CSV file's text encoding"):
        LogOptions.from_section({"encoding": "latin-9000"})
    b = tmp_path / "binary.csv"
    b.write_bytes(b"t,position\n\x00\x01\xff\xfe")
    with pytest.raises(LogError, match=r"is not UTF-8 text \(byte \d+\); is it a binary file\?"):
        read_log(b)


@pytest.mark.parametrize("encoding, named", [("utf-16", "utf-16"), ("utf-16-le", "utf-16-le"),
                                             ("utf-16-be", "utf-16-be")])
def test_a_utf16_text_file_is_named_with_its_encoding(tmp_path, encoding, named):
    # a spreadsheet's "Unicode Text" export (UTF-16 with a byte-order mark, tabs between the fields) was "not UTF-8
    # text (byte 0); is it a binary file? Use .mat or .parquet", and without the mark its header was read with a NUL
    # in every other character ("the file's column 't\x00' looks like it: map it ..., t = \"t \"")
    t = np.arange(100) * 1e-3
    text = "t\tposition\treference\tinput\r\n" + "".join(f"{float(a)!r}\t{float(np.sin(a))!r}\t0.0\t0.5\r\n" for a in t)
    p = tmp_path / "unicode.txt"
    p.write_bytes(text.encode(encoding))
    with pytest.raises(LogError, match=rf"is UTF-16 text .*set \[log\] encoding = \"{named}\"") as exc:
        read_log(p, LogOptions.from_section({"delimiter": "\t"}))
    assert "binary" not in str(exc.value) and "map it" not in str(exc.value)
    log = read_log(p, LogOptions.from_section({"delimiter": "\t", "encoding": named}))
    np.testing.assert_array_equal(log.position, np.sin(t))



@pytest.mark.parametrize("encoding", ["utf-16-le", "utf-16-be"])
def test_a_utf16_text_file_is_named_where_csv_refuses_its_nul(tmp_path, monkeypatch, encoding):
    # Python 3.10's csv (servoid supports 3.10) raises "line contains NUL" at the header of UTF-16 text without a
    # byte-order mark read as UTF-8, where 3.11's reads it: there it was "is not valid CSV: line contains NUL"
    real = csv.reader

    def reader(lines, *args, **kwargs):
        def refused():
            for line in lines:
                if "\0" in line:
                    raise csv.Error("line contains NUL")
                yield line
        return real(refused(), *args, **kwargs)

    monkeypatch.setattr(csv, "reader", reader)
    p = tmp_path / "unicode.txt"
    p.write_bytes("t\tposition\treference\tinput\r\n0.0\t0.0\t0.0\t0.5\r\n".encode(encoding))
    with pytest.raises(LogError, match=rf"is UTF-16 text .*set \[log\] encoding = \"{encoding}\""):
        read_log(p, LogOptions.from_section({"delimiter": "\t"}))
    # a NUL in a UTF-8 file is still named as csv names it
    q = tmp_path / "nul.csv"
    q.write_bytes(b"t,position,reference,input\n0.0,0.0\x00,0.0,0.5\n")
    with pytest.raises(LogError, match="is not valid CSV: line contains NUL"):
        read_log(q)

def test_a_constant_position_column_is_refused_naming_it(tmp_path):
    # an encoder not read: batch-ls said "X: its 4 columns are linearly dependent ... the parameters -velocity,
    # input, -sin(position) cannot be separated", rls returned theta0's neighbourhood with a page of warnings
    d = dict(_data(), q=np.zeros(50))
    scipy.io.savemat(tmp_path / "log.mat", d)
    with pytest.raises(LogError, match=r"column 'q' \(\[log\] position\) is constant \(0\) in all 50 rows that hold a "
                                       r"position: the encoder was not read .* map \[log\] position"):
        read_log(tmp_path / "log.mat", LogOptions({"t": "time", "position": "q", "reference": "qd", "input": "u"}))


def test_parquet_time_types_are_read_in_seconds(tmp_path):
    # a Parquet file's timestamp[ns] (pandas' DatetimeIndex) was read as integer nanoseconds since 1970: "sample
    # time 1e+06 s ... the clock check the time column's unit" (no unit named, a garbled sentence)
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    d = _data()
    ns = np.arange(50, dtype=np.int64) * 1_000_000
    stamps = (np.int64(1_700_000_000) * 1_000_000_000 + ns).astype("datetime64[ns]")
    for t in (stamps, ns.astype("timedelta64[ns]")):
        pq.write_table(pa.table({"time": pa.array(t), "q": d["q"], "qd": d["qd"], "u": d["u"]}), tmp_path / "a.parquet")
        cols = {"t": "time", "position": "q", "reference": "qd", "input": "u"}
        log = read_log(tmp_path / "a.parquet", LogOptions(cols))
        np.testing.assert_allclose(log.t, np.arange(50) * 1e-3, rtol=0, atol=1e-15)
        assert log.sample_time == pytest.approx(1e-3, rel=1e-12)
        with pytest.raises(LogError, match=r"column 'time' \(for 't'\) is of a time type .* remove \[log\] time_scale"):
            read_log(tmp_path / "a.parquet", LogOptions(cols, time_scale=1e-9))
    # an integer nanosecond clock is named as such
    pq.write_table(pa.table({"time": ns, "q": d["q"], "qd": d["qd"], "u": d["u"]}), tmp_path / "n.parquet")
    with pytest.raises(LogError, match=r"looks like nanoseconds: set time_scale = 1e-09"):
        read_log(tmp_path / "n.parquet", LogOptions(cols))
    pq.write_table(pa.table({"time": ns * 1000, "q": d["q"], "qd": d["qd"], "u": d["u"]}), tmp_path / "s.parquet")
    with pytest.raises(LogError, match=r"the clock is in another unit: check the time column's unit"):
        read_log(tmp_path / "s.parquet", LogOptions(cols))


# numpy 2.5 (Python 3.12+) deprecates NaT of the generic unit, np.timedelta64("NaT"), which this test wrote
@pytest.mark.filterwarnings("error::DeprecationWarning")
def test_a_missing_parquet_time_stamp_is_named_not_called_a_restart(tmp_path):
    # NaT was read as -2^63 ns: "the time jumps back by 7.5e+09 s ... the logger restarted"
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    d = _data()
    stamps = (np.int64(1_700_000_000) * 1_000_000_000 + np.arange(50, dtype=np.int64) * 1_000_000).astype("datetime64[ns]")
    cols = {"t": "time", "position": "q", "reference": "qd", "input": "u"}
    for t in (stamps.copy(), (stamps - stamps[0]).copy()):
        t[7] = np.datetime64("NaT", "ns") if t.dtype.kind == "M" else np.timedelta64("NaT", "ns")
        pq.write_table(pa.table({"time": pa.array(t), "q": d["q"], "qd": d["qd"], "u": d["u"]}), tmp_path / "a.parquet")
        with pytest.raises(LogError, match=r"data row 7: value nan is not finite") as err:
            read_log(tmp_path / "a.parquet", LogOptions(cols))
        assert "restarted" not in str(err.value)
    t = stamps.copy()
    t[0] = np.datetime64("NaT", "ns")         # the times count from the first stamp that is one
    pq.write_table(pa.table({"time": pa.array(t), "q": d["q"], "qd": d["qd"], "u": d["u"]}), tmp_path / "a.parquet")
    with pytest.raises(LogError, match=r"data row 0: value nan is not finite"):
        read_log(tmp_path / "a.parquet", LogOptions(cols))


def test_tsv_and_dat_files_are_read_as_text(tmp_path):
    # a .tsv was refused: "[log] delimiter = '\t' applies to CSV files only; remove it", then "unknown format"
    t = np.arange(50) * 1e-3
    text = "t\tposition\treference\tinput\n" + "".join(f"{float(a)!r}\t{float(np.sin(a))!r}\t0.0\t0.5\n" for a in t)
    (tmp_path / "a.tsv").write_text(text)
    (tmp_path / "a.dat").write_text(text)
    np.testing.assert_array_equal(read_log(tmp_path / "a.tsv").position, np.sin(t))
    np.testing.assert_array_equal(read_log(tmp_path / "a.tsv", LogOptions(delimiter="\t")).position, np.sin(t))
    np.testing.assert_array_equal(read_log(tmp_path / "a.dat", LogOptions(delimiter="\t")).position, np.sin(t))
    (tmp_path / "a.xlsx").write_bytes(b"PK\x03\x04")
    with pytest.raises(LogError, match=r"unknown format '.xlsx'; use a text file \(.csv, .tsv, .txt, .dat; gzipped: "
                                       r".csv.gz\), .parquet or .mat"):
        read_log(tmp_path / "a.xlsx", LogOptions(delimiter=";"))


def test_a_sample_counter_is_offered_the_sample_time_as_time_scale(tmp_path):
    # t = 0, 1, 2, ... (a logger that writes the sample index): named only as a millisecond clock before, which is
    # right only at 1 kHz
    d = _data()
    scipy.io.savemat(tmp_path / "log.mat", dict(d, time=np.arange(50.0)))
    cols = {"t": "time", "position": "q", "reference": "qd", "input": "u"}
    with pytest.raises(LogError, match=r"looks like milliseconds: .*; if the column counts samples \(0, 1, 2, \.\.\.\), "
                                       r"set time_scale to the sample time in s instead"):
        read_log(tmp_path / "log.mat", LogOptions(cols))
    assert read_log(tmp_path / "log.mat", LogOptions(cols, time_scale=5e-4)).sample_time == pytest.approx(5e-4)


def test_a_raised_time_tolerance_does_not_loosen_the_sample_time_check(tmp_path):
    # [log] time_tolerance = 0.09 (what the jitter hint offers) let sample_time = 0.001 pass for a 1.8 ms record:
    # the check allowed 10 times the tolerance, 90 %
    t = np.arange(100) * 1.8e-3
    q = np.sin(30 * t)
    p = tmp_path / "log.csv"
    p.write_text("t,position,reference,input\n" + "".join(f"{a},{b},{b},{b}\n" for a, b in zip(t, q)))
    for tol in (1e-3, 0.09):
        with pytest.raises(LogError, match=r"sample time 0\.0018 s, but \[log\] sample_time = 0\.001 s"):
            read_log(p, LogOptions({}, sample_time=0.001, time_tolerance=tol))
    assert read_log(p, LogOptions({}, sample_time=0.0018, time_tolerance=0.09)).sample_time == pytest.approx(1.8e-3)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_wrapping_16_bit_counter_is_refused_naming_the_row_and_the_unwrap(tmp_path, fmt):
    # an int16 encoder count past 32767: read as it was, each wrap a 65536-count jump, the estimates came out
    # thousands of times off and the controller check offered position_scale = 1.04e-05 as the fix
    n = 400
    t = np.arange(n) * 1e-3
    counts = np.round(32700 + 200 * np.sin(2 * np.pi * 5 * t)).astype(np.int64)
    wrapped = counts.astype(np.int16)
    assert np.any(np.abs(np.diff(wrapped.astype(float))) > 30000)
    first = int(np.flatnonzero(np.abs(np.diff(wrapped.astype(float))) > 30000)[0]) + 1
    if fmt == "csv":
        p = tmp_path / "log.csv"
        p.write_text("t,position,reference,input\n" + "".join(f"{float(t[k])!r},{wrapped[k]},0.0,0.0\n" for k in range(n)))
        where = rf"data row {first}, file line {first + 2}"
    else:
        pa = pytest.importorskip("pyarrow")
        import pyarrow.parquet as pq
        p = tmp_path / "log.parquet"
        pq.write_table(pa.table({"t": t, "position": wrapped, "reference": np.zeros(n), "input": np.zeros(n)}), p)
        where = rf"data row {first}"
    with pytest.raises(LogError, match=rf"column 'position', {where}: the position jumps from {wrapped[first - 1]} to "
                                       rf"{wrapped[first]} \({int(wrapped[first]) - int(wrapped[first - 1]):+d} counts "
                                       r"in one sample\).* a 16-bit encoder counter that wraps; "
                                       r"unwrap the column .*numpy\.unwrap\(position, period=65536\)"):
        read_log(p, LogOptions(position_scale=2 * np.pi / 8000))
    # the same counts unwrapped read, and the counts that never wrap read as they are
    unwrapped = np.unwrap(wrapped.astype(float), period=65536)
    np.testing.assert_array_equal(unwrapped, counts)
    p2 = tmp_path / "plain.csv"
    p2.write_text("t,position,reference,input\n" + "".join(f"{float(t[k])!r},{counts[k] - 32700},0.0,0.0\n"
                                                           for k in range(n)))
    np.testing.assert_array_equal(read_log(p2).position, counts - 32700)


def test_a_matlab_v73_file_names_saving_it_as_v7(tmp_path):
    # scipy said only "Please use HDF reader for matlab v7.3 files, e.g. h5py": no way to read it with servoid
    text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Fri Dec 25 00:00:00 2026 HDF5 schema 1.00 ."
    header = text.ljust(116, b" ") + bytes(8) + b"\x00\x02" + b"IM"
    p = tmp_path / "log.mat"
    p.write_bytes(header.ljust(512, b"\0") + b"\x89HDF\r\n\x1a\n" + bytes(64))
    with pytest.raises(LogError, match=r"is a MATLAB v7\.3 file \(HDF5\), which servoid .* does not read; save it "
                                       r"again in MATLAB as a v7 file \(save\('log\.mat', .*'-v7'\).* CSV or Parquet"):
        read_log(p)


def test_a_float32_time_column_too_coarse_for_its_step_names_the_type(tmp_path):
    # float32 seconds at t = 5000 s resolve 0.49 ms: a 1 ms step read as 0.98 or 1.46 ms, and the message told of a
    # decimated or event-triggered log
    d = _data(n=200)
    late = d["time"] + 5000.0
    scipy.io.savemat(tmp_path / "late.mat", dict(d, time=late.astype(np.float32)))
    opts = LogOptions({"t": "time", "position": "q", "reference": "qd", "input": "u"})
    resolution = float(np.spacing(np.float32(late.max())))
    with pytest.raises(LogError, match=rf"variable 'time' \(for 't'\) is stored as float32, whose resolution at "
                                       rf"t = 5000\.2 is {resolution:.3g} .*store the time as float64"):
        read_log(tmp_path / "late.mat", opts)
    # float32 stamps that resolve the step are read (here exactly: from the record's start); float64 at 5000 s too
    scipy.io.savemat(tmp_path / "start.mat", dict(d, time=(np.arange(200) * 0.5 ** 10).astype(np.float32)))
    assert read_log(tmp_path / "start.mat", opts).sample_time == 0.5 ** 10
    scipy.io.savemat(tmp_path / "double.mat", dict(d, time=late))
    assert read_log(tmp_path / "double.mat", opts).t[0] == 5000.0


def test_an_integer_clock_since_1970_is_read_from_its_first_row_exactly(tmp_path):
    # int64 microseconds since 1970 at 10 kHz, exact stamps: read as float64 (0.25 us apart at 1.8e15), the intervals
    # jittered by 0.24 % and the log was refused as a jittering clock
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    n = 300
    d = _data(n=n, dt=1e-4)
    ticks = 1_766_620_800_000_000 + np.arange(n, dtype=np.int64) * 100
    pq.write_table(pa.table({"t": ticks, "position": d["q"], "reference": d["qd"], "input": d["u"]}),
                   tmp_path / "us.parquet")
    log = read_log(tmp_path / "us.parquet", LogOptions(time_scale=1e-6))
    np.testing.assert_allclose(log.t, np.arange(n) * 1e-4, rtol=0, atol=1e-15)
    assert log.t[0] == 0.0 and log.sample_time == pytest.approx(1e-4, rel=1e-12)
    # the same clock in a CSV (whole numbers, which float64 holds exactly before time_scale)
    p = tmp_path / "us.csv"
    rows = (f"{ticks[k]},{float(d['q'][k])!r},{float(d['qd'][k])!r},{float(d['u'][k])!r}\n" for k in range(n))
    p.write_text("t,position,reference,input\n" + "".join(rows))
    np.testing.assert_array_equal(read_log(p, LogOptions(time_scale=1e-6)).t, log.t)
    # an integer clock that float64 holds is read as it is (a ms counter since the drive's boot)
    boot = 3_600_000 + np.arange(n, dtype=np.int64)
    pq.write_table(pa.table({"t": boot, "position": d["q"], "reference": d["qd"], "input": d["u"]}),
                   tmp_path / "ms.parquet")
    assert read_log(tmp_path / "ms.parquet", LogOptions(time_scale=1e-3)).t[0] == 3600.0
