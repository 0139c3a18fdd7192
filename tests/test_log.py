import re

import numpy as np
import pytest

import servoid
from servoid.errors import LogError
from servoid.io.log import Log, read_log_csv

HEADER = "t,position,reference,reference_velocity,input"


def _csv(tmp_path, rows, header=HEADER):
    p = tmp_path / "log.csv"
    p.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return p


def _rows(n=20, dt=1e-3):
    return [[k * dt, 0.1 * k, 0.0, 0.0, 0.5] for k in range(n)]


def test_roundtrip(tmp_path):
    cfg = servoid.load_config(servoid.example_path("duffing"))
    raw = dict(cfg.raw, simulation={"duration": 0.2, "sample_time": 1e-3})
    log = servoid.simulate(servoid.io.config.parse_config(raw))
    log.to_csv(tmp_path / "a.csv")
    back = read_log_csv(tmp_path / "a.csv")
    for name, col in log.columns.items():
        np.testing.assert_array_equal(col, back.columns[name])
    assert back.sample_time == pytest.approx(1e-3, rel=1e-12)


def test_column_mapping(tmp_path):
    p = _csv(tmp_path, _rows(), header="time,qm,qg,qgd,vir")
    log = read_log_csv(p, {"t": "time", "position": "qm", "reference": "qg", "reference_velocity": "qgd", "input": "vir"})
    assert len(log) == 20


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda r: r[7].__setitem__(1, "nan"), r"column 'position', data row 7, file line 9: value nan .*on_nan = \"skip\""),
        (lambda r: r[4].__setitem__(4, "abc"), r"column 'input', data row 4, file line 6: 'abc' is not a number"),
        (lambda r: r[9].__setitem__(0, 0.0075), r"column 't', data row 9, file line 11: time 0.0075 does not increase \(previous 0.008\)"),
        (lambda r: r[9].__setitem__(0, r[8][0]), r"column 't', data row 9, file line 11: .*does not increase"),
        (lambda r: r.__delitem__(10), r"column 't', data row 10, file line 12: sample interval"),
        (lambda r: r[12].__setitem__(0, r[12][0] + 3e-4), r"column 't', data row 12, file line 14: sample interval"),
        (lambda r: r[3].pop(), r"data row 3, file line 5: 4 fields"),
        (lambda r: r[6].__setitem__(2, "inf"), r"column 'reference', data row 6, file line 8: value inf"),
    ],
)
def test_malformed_logs(tmp_path, mutate, match):
    rows = _rows()
    mutate(rows)
    with pytest.raises(LogError, match=match):
        read_log_csv(_csv(tmp_path, rows))


def test_missing_and_duplicated_columns(tmp_path):
    rows = [r[:4] for r in _rows()]
    with pytest.raises(LogError, match=r"column 'input' .*missing.*\[log\]"):
        read_log_csv(_csv(tmp_path, rows, header="t,position,reference,reference_velocity"))
    rows = [r + [0.1] for r in _rows()]
    with pytest.raises(LogError, match=r"\['position'\] appear more than once"):
        read_log_csv(_csv(tmp_path, rows, header=HEADER + ",position"))


def test_empty_and_missing_files(tmp_path):
    p = tmp_path / "empty.csv"
    p.write_text("")
    with pytest.raises(LogError, match="empty"):
        read_log_csv(p)
    p.write_text(HEADER + "\n")
    with pytest.raises(LogError, match="no data rows"):
        read_log_csv(p)
    with pytest.raises(LogError, match="does not exist"):
        read_log_csv(tmp_path / "nope.csv")


def test_wrong_lengths_and_shapes():
    t = np.arange(10) * 1e-3
    z = np.zeros(10)
    with pytest.raises(LogError, match="column 'input' has 9 samples"):
        Log(t, z, z, z, z[:9])
    with pytest.raises(LogError, match="shape"):
        Log(t, z, z, z, np.zeros((10, 2)))
    with pytest.raises(LogError, match="at least 3"):
        Log(t[:2], z[:2], z[:2], z[:2], z[:2])


def test_unknown_mapping_field(tmp_path):
    with pytest.raises(LogError, match="unknown fields"):
        read_log_csv(_csv(tmp_path, _rows()), {"speed": "v"})


@pytest.mark.parametrize("tail", ["\n", "\n\n", "\r\n", "\n  \n"])
def test_blank_lines_at_the_end_are_accepted(tmp_path, tail):
    p = _csv(tmp_path, _rows())
    p.write_bytes(p.read_bytes() + tail.encode())
    log = read_log_csv(p)
    assert len(log) == 20 and log.t[-1] == pytest.approx(0.019)


@pytest.mark.parametrize("tail, delimiter", [(",,,,\n,,,,\n", ","), (";;;;\r\n;;;;\r\n\r\n", ";"), (", , ,,\n", ",")])
def test_rows_of_empty_cells_at_the_end_are_accepted(tmp_path, tail, delimiter):
    # a spreadsheet's export writes rows of delimiters below the data; they were read as NaN rows ("value nan is not
    # finite (2 such rows) ... read as dropped samples with [log] on_nan = 'skip'")
    p = tmp_path / "log.csv"
    p.write_text(HEADER.replace(",", delimiter) + "\n"
                 + "\n".join(delimiter.join(map(str, r)) for r in _rows()) + "\n" + tail)
    log = read_log_csv(p, delimiter=delimiter)
    assert len(log) == 20 and log.t[-1] == pytest.approx(0.019)


@pytest.mark.parametrize("extra", [",,", ",,,", ";;;"])
def test_empty_columns_after_the_last_named_one_are_ignored(tmp_path, extra):
    # a spreadsheet's export ends every line with a few delimiters (cells beyond the data once formatted): two of them
    # were refused as "column(s) [''] appear more than once in the header", an unnamed column read as duplicated
    delimiter = extra[0]
    p = tmp_path / "log.csv"
    p.write_text(HEADER.replace(",", delimiter) + extra + "\n"
                 + "\n".join(delimiter.join(map(str, r)) + extra for r in _rows()) + "\n")
    log = read_log_csv(p, delimiter=delimiter)
    assert len(log) == 20 and np.array_equal(log.position, np.array(_rows(), float)[:, 1])
    # a named column given twice is still refused
    p.write_text(HEADER + ",input\n" + "\n".join(",".join(map(str, r + [0.5])) for r in _rows()) + "\n")
    with pytest.raises(LogError, match=r"column\(s\) \['input'\] appear more than once"):
        read_log_csv(p)


def test_a_blank_line_between_data_rows_is_an_error_that_says_so(tmp_path):
    rows = [",".join(map(str, r)) for r in _rows()]
    p = tmp_path / "log.csv"
    p.write_text(HEADER + "\n" + "\n".join(rows[:5]) + "\n\n" + "\n".join(rows[5:]) + "\n\n")
    with pytest.raises(LogError, match=r"data row 5, file line 7: a blank line between data rows; remove it"):
        read_log_csv(p)


def test_a_utf8_byte_order_mark_before_the_header_is_accepted(tmp_path):
    p = _csv(tmp_path, _rows())
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    log = read_log_csv(p)
    assert len(log) == 20 and log.t[0] == 0.0


def test_nan_in_an_optional_column_says_it_can_be_removed(tmp_path):
    rows = [r + [0.0] for r in _rows()]
    rows[3][5] = "nan"
    p = _csv(tmp_path, rows, header=HEADER + ",true_acceleration")
    with pytest.raises(LogError, match=r"column 'true_acceleration', data row 3, file line 5: value nan is not finite"
                                       r".*optional.*'exact' differentiator.*remove the column from the file"):
        read_log_csv(p)


def test_a_long_csv_is_read_without_holding_its_rows_as_text(tmp_path):
    # the reader held every row as a list of strings before parsing: 850 MB for a review's 10^6 rows x 8 columns
    # (64 MB of numbers); now the columns' doubles and a few buffers
    import tracemalloc

    n = 20000
    p = tmp_path / "long.csv"
    t = np.arange(n) * 1e-3
    p.write_text(HEADER + "\n" + "".join(f"{a!r},{a * 0.5!r},{a * 0.25!r},0.0,{a * 0.125!r}\n"
                                         for a in map(float, t)))
    tracemalloc.start()
    try:
        log = read_log_csv(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(log) == n
    numbers = 5 * 8 * n                                                   # the columns as doubles: 0.8 MB
    assert peak < 6 * numbers, peak


def test_a_spreadsheets_sep_line_declares_the_delimiter(tmp_path):
    # Excel's "sep=;" line above the header was read as the header: "column 't' is missing; header has ['sep=', '']"
    p = tmp_path / "log.csv"
    p.write_text("sep=;\r\n" + HEADER.replace(",", ";") + "\r\n"
                 + "".join(";".join(map(str, r)) + "\r\n" for r in _rows()))
    log = read_log_csv(p)
    assert len(log) == 20 and log.position[3] == pytest.approx(0.3)
    p.write_text("sep=;\n" + HEADER.replace(",", ";") + "\n" + "\n".join(";".join(map(str, r)) for r in _rows()[:5])
                 + "\nx;1;2;3;4\n")
    with pytest.raises(LogError, match=r"data row 5, file line 8: 'x' is not a number"):
        read_log_csv(p)


def test_a_header_repeated_mid_file_is_named_as_a_restart(tmp_path):
    # a logger that writes its header again when restarted: "'t' is not a number"
    rows = [",".join(map(str, r)) for r in _rows()]
    p = tmp_path / "log.csv"
    p.write_text(HEADER + "\n" + "\n".join(rows[:8]) + "\n" + HEADER + "\n" + "\n".join(rows[8:]) + "\n")
    with pytest.raises(LogError, match=r"data row 8, file line 10: the header again: the logger restarted, or two "
                                       r"records are joined in one file; split the file at this row"):
        read_log_csv(p)


def test_a_gzipped_csv_is_read(tmp_path):
    # loggers rotate and compress their files: log.csv.gz was "unknown format '.gz'"
    import gzip

    from servoid.io.readers import read_log

    text = HEADER + "\n" + "\n".join(",".join(map(str, r)) for r in _rows()) + "\n"
    p = tmp_path / "log.csv.gz"
    with gzip.open(p, "wt") as fh:
        fh.write(text)
    log = read_log(p)
    assert len(log) == 20 and log.position[3] == pytest.approx(0.3)
    (tmp_path / "bad.csv.gz").write_bytes(b"not gzip at all")
    with pytest.raises(LogError, match=r"is not a readable gzip file"):
        read_log(tmp_path / "bad.csv.gz")


def test_a_sep_line_declaring_a_tab_is_read(tmp_path):
    # "sep=\t" lost its tab to strip() and was read as the header: "column 't' is missing; header has ['sep=']"
    p = tmp_path / "log.csv"
    p.write_text("sep=\t\n" + HEADER.replace(",", "\t") + "\n" + "".join("\t".join(map(str, r)) + "\n" for r in _rows()))
    log = read_log_csv(p)
    assert len(log) == 20 and log.position[3] == pytest.approx(0.3)


def test_a_sep_line_is_not_called_a_comment(tmp_path):
    # the "sep=;" line was counted as a '#' comment: "the 1 line(s) above it that start with '#' were skipped"
    p = tmp_path / "log.csv"
    p.write_text("sep=;\n" + HEADER.replace(",", ";").replace("position", "pos") + "\n0;1;2;3;4\n")
    with pytest.raises(LogError, match=r"column 'position' \(for 'position'\) is missing") as err:
        read_log_csv(p)
    assert "'#'" not in str(err.value)


def test_a_decimal_comma_with_a_comma_delimiter_reads_quoted_numbers_and_names_unquoted_ones(tmp_path):
    # decimal = "," with a ',' delimiter: quoted cells ("0,5") are unambiguous and read; an unquoted decimal comma
    # splits its number in two, and the field-count message says so
    from servoid.io.log import read_csv_columns

    p = tmp_path / "log.csv"
    p.write_text('t,position,reference,input\n"0,0","1,5",2,3\n"0,1","1,25",2,3\n')
    cols, _ = read_csv_columns(p, decimal=",")
    assert cols["t"].tolist() == [0.0, 0.1] and cols["position"].tolist() == [1.5, 1.25]
    p.write_text("t,position,reference,input\n0,0,1,5,2,3\n")
    with pytest.raises(LogError, match=r"6 fields, header has 4; .* splits it in two unless the cell is quoted"):
        read_csv_columns(p, decimal=",")


@pytest.mark.parametrize("cell", ["12.345", "1.234,5"])
def test_a_thousands_separator_with_a_decimal_comma_is_named_not_misread(tmp_path, cell):
    # a spreadsheet's export with digit grouping: with [log] decimal = "," the position "12.345" (12345 counts) was
    # read as 12.345, silently, and "1.234,5" was "not a number" with no fix
    from servoid.io.log import read_csv_columns

    p = tmp_path / "log.csv"
    rows = [f"{k / 1000:g};{k};0;0,5".replace(".", ",") for k in range(20)]
    rows[7] = rows[7].replace(";7;", f";{cell};")
    p.write_text("date;t;position;reference;input\n" + "".join(f"24.12.2026;{r}\n" for r in rows))
    with pytest.raises(LogError, match=rf"column 'position', data row 7, file line 9: '{re.escape(cell)}' .*"
                                       r"thousands separator .*export the numbers without digit grouping"):
        read_csv_columns(p, delimiter=";", decimal=",")
    # a column not read may hold dots (a date)
    p.write_text("date;t;position;reference;input\n" + "".join(f"24.12.2026;{r}\n" for r in rows).replace(cell, "7"))
    cols, _ = read_csv_columns(p, delimiter=";", decimal=",")
    assert cols["position"].tolist() == list(range(20)) and cols["input"][0] == 0.5


@pytest.mark.parametrize("marker", ["#N/A", "NA", "null", "#NV", "n/a"])
def test_a_missing_value_marker_is_named_with_the_cells_servoid_reads_as_missing(tmp_path, marker):
    # a spreadsheet's #N/A (German #NV) or a database's null where an encoder sample was lost: "'#N/A' is not a
    # number", with no word of the empty cell or NaN that [log] on_nan = "skip" reads as a dropout
    rows = _rows()
    rows[7][1] = marker
    with pytest.raises(LogError, match=rf"column 'position', data row 7, file line 9: '{re.escape(marker)}' is not a "
                                       r"number; it marks a missing value: write it as an empty cell or NaN"):
        read_log_csv(_csv(tmp_path, rows))
    rows[7][1] = "NaN"
    assert np.isnan(read_log_csv(_csv(tmp_path, rows), nan_columns=("position",)).position[7])


@pytest.mark.parametrize("encoding", ["no-such-encoding", "rot13", "zlib"])
def test_an_encoding_that_is_not_a_text_encoding_is_a_log_error(tmp_path, encoding):
    # an unknown name or a non-text codec escaped as LookupError (a traceback), and the config accepted "rot13"
    from servoid.errors import ConfigError
    from servoid.io.log import read_csv_columns
    from servoid.io.readers import LogOptions

    p = _csv(tmp_path, _rows())
    with pytest.raises(LogError, match=rf"encoding '{encoding}' is not a text encoding"):
        read_csv_columns(p, encoding=encoding)
    with pytest.raises(ConfigError, match=r"log\.encoding"):
        LogOptions.from_section({"encoding": encoding})


def test_a_corrupt_gzip_stream_is_a_log_error(tmp_path):
    # a gzip file damaged inside its deflate stream escaped as zlib.error
    import gzip

    text = HEADER + "\n" + "\n".join(",".join(map(str, r)) for r in _rows(2000)) + "\n"
    raw = bytearray(gzip.compress(text.encode()))
    raw[30:40] = b"\xff" * 10
    p = tmp_path / "log.csv.gz"
    p.write_bytes(bytes(raw))
    with pytest.raises(LogError, match=r"is not a readable gzip file"):
        read_log_csv(p)


def test_blank_lines_where_the_header_belongs_are_named(tmp_path):
    # "column 't' (for 't') is missing; header has []" for a file of blank lines, or a blank line above the header
    p = tmp_path / "log.csv"
    p.write_text("\n\n\n")
    with pytest.raises(LogError, match=r"holds only blank lines; it needs a header row with \['t', 'position'"):
        read_log_csv(p)
    p.write_text("# logger v2\n\n" + HEADER + "\n0,0,0,0,0\n")
    with pytest.raises(LogError, match=r"has a blank line 2 where the header belongs; remove the blank line\(s\) "
                                       r"above the header row"):
        read_log_csv(p)


def test_a_plain_csv_is_parsed_whole_and_the_rest_row_by_row(tmp_path, monkeypatch):
    # a 10^6-row log took 4.3 s in the reader's per-row Python loop (7.7 s beside a second job); parsed whole
    # by numpy, 1.8 s (3.6 s), to the same doubles
    import servoid.io.log as io_log

    rng = np.random.default_rng(3)
    x = rng.standard_normal((300, 3)) * 10.0 ** rng.integers(-9, 9, (300, 3))
    cells = [[repr(k * 1e-3)] + [repr(float(v)) for v in row] for k, row in enumerate(x)]
    p = tmp_path / "log.csv"
    p.write_text("t;position;reference;input\r\n" + "".join(";".join(r).replace(".", ",") + "\r\n" for r in cells)
                 + "\r\n\r\n", newline="")
    kept = io_log.array.array

    def row_by_row(*args):
        raise AssertionError("read row by row")

    monkeypatch.setattr(io_log.array, "array", row_by_row)
    data, header_lines = io_log.read_csv_columns(p, delimiter=";", decimal=",")
    assert header_lines == 1
    for j, field in enumerate(("t", "position", "reference", "input")):
        np.testing.assert_array_equal(data[field], [float(r[j]) for r in cells])
        assert data[field].flags.c_contiguous
    # the columns not read are not parsed: a logger's text column, the empty field after a trailing delimiter
    p2 = tmp_path / "text.csv"
    p2.write_text("stamp,t,mode,position,reference,input,\n" + "".join(
        f"2026-12-24 10:00:{k:02d},{r[0]},RUN,{r[1]},{r[2]},{r[3]},\n" for k, r in enumerate(cells)))
    text, _ = io_log.read_csv_columns(p2)
    for field in data:
        np.testing.assert_array_equal(text[field], data[field])
    # what the whole parse does not take is read row by row as before: an empty cell (NaN), a row of empty cells at
    # the end; a blank line between data rows is still refused
    monkeypatch.setattr(io_log.array, "array", kept)
    p.write_text("t,position,reference,input\n0.0,1.5,,0\n0.001,2.5,0,0\n,,,\n")
    data, _ = io_log.read_csv_columns(p)
    np.testing.assert_array_equal(data["reference"], [np.nan, 0.0])
    p.write_text("t,position,reference,input\n0.0,1.5,0,0\n\n0.001,2.5,0,0\n")
    with pytest.raises(LogError, match=r"data row 1, file line 3: a blank line between data rows"):
        io_log.read_csv_columns(p)
    # a row with a cell too many, or too few, in a column not read is still refused
    p.write_text("t,position,reference,input,mode\n0.0,1.5,0,0,a\n0.001,2.5,0,0,a,b\n")
    with pytest.raises(LogError, match=r"data row 1, file line 3: 6 fields, header has 5"):
        io_log.read_csv_columns(p)
    p.write_text("t,position,reference,input,mode\n0.0,1.5,0,0,a\n0.001,2.5,0,0\n")
    with pytest.raises(LogError, match=r"data row 1, file line 3: 4 fields, header has 5"):
        io_log.read_csv_columns(p)


@pytest.mark.parametrize("stamp", ["2026-12-24 10:00:00.000", "2026-12-24T10:00:00Z", "24.12.2026 10:00:00",
                                   "10:00:00.000"])
def test_a_csv_time_column_of_dates_and_times_names_seconds_not_skip_rows(tmp_path, stamp):
    # a logger's ISO time stamps in the first data row were offered "skip it with [log] skip_rows = 1"
    p = tmp_path / "log.csv"
    p.write_text("t,position,reference,input\n" + f"{stamp},0.0,0.0,0.0\n" + "0.001,0.1,0.0,0.0\n")
    with pytest.raises(LogError, match=r"column 't', data row 0, file line 2: '.+' is not a number; it is a date or a "
                                       r"time of day, .*write the time in seconds from the record's start") as info:
        servoid.io.log.read_csv_columns(p)
    assert "skip_rows" not in str(info.value)
    # a units row under the header is still named as one
    p.write_text("t,position,reference,input\ns,rad,rad,V\n0.0,0.0,0.0,0.0\n")
    with pytest.raises(LogError, match=r"'s' is not a number; if the row under the header holds units .*skip_rows = 1"):
        servoid.io.log.read_csv_columns(p)


def test_to_csv_streams_its_rows_and_writes_each_number_as_its_repr(tmp_path, monkeypatch):
    # a 10^6-sample log's CSV was built as one string and then its bytes: 450 MB and 13 s (now 206 MB, 9.3 s)
    import tracemalloc

    import servoid.record as record

    rng = np.random.default_rng(11)
    n = 60_000
    t = np.arange(n) * 1e-3
    pos = rng.standard_normal(n) * 10.0 ** rng.integers(-12, 6, n)
    pos[[5, 6, 7]] = [-0.0, 1e-320, 0.1]
    log = Log(t=t, position=pos, reference=np.zeros(n), input=rng.standard_normal(n),
              reference_velocity=rng.standard_normal(n))
    monkeypatch.setattr(record, "_CSV_BLOCK", 1000, raising=False)
    tracemalloc.start()
    try:
        log.to_csv(tmp_path / "log.csv")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    text = (tmp_path / "log.csv").read_text()
    assert peak < len(text)          # the whole text, then its bytes, took more than twice the file
    rows = text.splitlines()
    assert rows[0] == ",".join(log.columns)
    assert len(rows) == n + 1 and rows[6].split(",")[1] == "-0.0" and rows[7].split(",")[1] == "1e-320"
    for k in (0, 6, 7, 8, 12345, n - 1):
        assert rows[k + 1] == ",".join(repr(float(c[k])) for c in log.columns.values())


def test_aligned_columns_separated_by_runs_of_spaces_are_read_with_a_space_delimiter(tmp_path, monkeypatch):
    # MATLAB's save -ascii or a logger's fixed-width text: the header was one field with no hint, and with
    # delimiter = " " the runs of spaces were empty columns ("column(s) [''] appear more than once")
    import servoid.io.log as io_log

    rng = np.random.default_rng(5)
    x = rng.standard_normal((50, 3))
    p = tmp_path / "log.dat"
    p.write_text("  t    position   reference   input  \n" + "".join(
        f"   {k * 1e-3:.7e}" + "".join(f"  {v:15.7e}" for v in row) + "   \n" for k, row in enumerate(x)) + "\n")
    with pytest.raises(LogError, match=r"the header is one field, which contains spaces: the file looks separated by "
                                       r"spaces; set \[log\] delimiter = \" \""):
        io_log.read_csv_columns(p)
    whole, _ = io_log.read_csv_columns(p, delimiter=" ")
    monkeypatch.setattr(io_log, "_fast_rows", lambda *a: (_ for _ in ()).throw(io_log._RowByRow()))
    by_row, _ = io_log.read_csv_columns(p, delimiter=" ")
    for data in (whole, by_row):
        np.testing.assert_array_equal(data["t"], [float(f"{k * 1e-3:.7e}") for k in range(50)])
        np.testing.assert_array_equal(data["input"], [float(f"{v:15.7e}") for v in x[:, 2]])


@pytest.mark.parametrize("header, column, fix", [
    # a user's header with units, or in another case: "column 't' is missing; header has ['t [s]', ...]; rename the
    # column or map it ..., e.g. t = \"<your column>\"" left the user to find the column meant
    ("t [s],position [mm],reference [mm],reference_velocity [mm/s],input [A]", "t", 't = "t [s]"'),
    ("t,Position,reference,reference_velocity,input", "position", 'position = "Position"'),
    ("t,position,reference,reference_velocity,inptu", "input", 'input = "inptu"'),
])
def test_missing_column_names_the_column_meant(tmp_path, header, column, fix):
    with pytest.raises(LogError, match=rf"column '{column}' \(for '{column}'\) is missing; .* looks like it: map it in "
                                       rf"the config's \[log\] section, {re.escape(fix)}"):
        read_log_csv(_csv(tmp_path, _rows(), header=header))


@pytest.mark.parametrize("mapped", ["ActPos [counts]", "ActPos", "actpos"])
def test_missing_column_of_a_multi_axis_log_names_every_axis(tmp_path, mapped):
    # a drive tool's log of two joints: the mapped name without its axis number was answered with one axis's column
    # ("the file's column 'ActPos2 [counts]' looks like it"), as if the file held no other
    header = "t,ActPos1 [counts],Cmd1 [A],SetPos1 [counts],ActPos2 [counts],Cmd2 [A],SetPos2 [counts]"
    rows = [[k * 1e-3, k, 0.5, 0, 2 * k, 0.25, 0] for k in range(20)]
    columns = {"position": mapped, "reference": "SetPos2 [counts]", "input": "Cmd2 [A]"}
    with pytest.raises(LogError, match=r"one such column per axis, \['ActPos1 \[counts\]', 'ActPos2 \[counts\]'\]: map "
                                       r"the axis to identify .*position = \"ActPos1 \[counts\]\", with its reference "
                                       r"and input columns of the same axis"):
        read_log_csv(_csv(tmp_path, rows, header=header), columns)
    # with the axis named, the file reads: that axis's columns, not the other's
    log = read_log_csv(tmp_path / "log.csv", dict(columns, position="ActPos2 [counts]"))
    np.testing.assert_array_equal(log.position, [2 * k for k in range(20)])
    np.testing.assert_array_equal(log.input, np.full(20, 0.25))


def test_missing_column_nothing_alike_keeps_the_generic_fix(tmp_path):
    with pytest.raises(LogError, match=r"rename the column or map it in the config's \[log\] section, e\.g\. "
                                       r"position = \"<your column>\""):
        read_log_csv(_csv(tmp_path, _rows(), header="t,qm,reference,reference_velocity,input"))


def test_missing_parquet_column_names_the_column_meant(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq
    rows = np.array(_rows(), float)
    names = ["t", "Position", "reference", "reference_velocity", "input"]
    pq.write_table(pa.table({n: rows[:, i] for i, n in enumerate(names)}), tmp_path / "log.parquet")
    with pytest.raises(LogError, match=r"'position' \(for 'position'\) is missing; .*The file's column 'Position' "
                                       r"looks like it: map it"):
        servoid.read_log(tmp_path / "log.parquet", servoid.load_config(servoid.example_path("duffing")))


def test_file_without_header_is_named_so(tmp_path):
    # a logger's numbers-only export read its first row as the header: "column(s) ['0.0'] appear more than once"
    p = tmp_path / "log.csv"
    p.write_text("\n".join(",".join(map(str, r)) for r in _rows()) + "\n")
    with pytest.raises(LogError, match=r"the first line holds numbers only \(0\.0, 0\.0, 0\.0, 0\.0, 0\.5\): the file "
                                       r"has no header row; add one above the data naming its columns, e\.g\. "
                                       r"t,position,reference,input"):
        read_log_csv(p)


def test_a_gzipped_log_without_its_gz_suffix_is_named_so(tmp_path):
    import gzip

    p = tmp_path / "log.csv"
    p.write_bytes(gzip.compress((HEADER + "\n" + "\n".join(",".join(map(str, r)) for r in _rows()) + "\n").encode()))
    with pytest.raises(LogError, match=r"log file '.*log\.csv' is gzip-compressed: name it 'log\.csv\.gz' \(a \.gz "
                                       r"text log is read decompressed\) or decompress it"):
        read_log_csv(p)
    p.rename(tmp_path / "log.csv.gz")
    assert read_log_csv(tmp_path / "log.csv.gz").t.size == 20


@pytest.mark.parametrize("banner, delimiter", [
    ("Device,AX5000\nSample rate,1000 Hz\n\n", ","),     # a drive's export: key, value lines and a blank line
    ("Logger v1\nExported 2026-12-24\n", ","),           # free text (was told to set delimiter = " ")
    ("Trace export;V2.1\n", ";"),
])
def test_metadata_lines_above_the_header_name_the_header_line_and_the_fix(tmp_path, banner, delimiter):
    # "column 't' (for 't') is missing; header has ['Device', 'AX5000']" (or, for free text, a space delimiter)
    # named the first metadata line as the header, with a fix that could not work
    p = tmp_path / "log.csv"
    lines = banner.count("\n")
    p.write_text(banner + HEADER.replace(",", delimiter) + "\n"
                 + "\n".join(delimiter.join(map(str, r)) for r in _rows()) + "\n")
    with pytest.raises(LogError, match=rf"line {lines + 1} holds the header \(\['t', 'position', 'reference', "
                                       rf".*'input'\]\); the {lines} line\(s\) above it, from line 1 .*"
                                       rf"start each of them with '#'"):
        read_log_csv(p, delimiter=delimiter)
    # the fix works: the same lines as comments
    p.write_text("".join("#" + line + "\n" for line in banner.splitlines()) + HEADER.replace(",", delimiter) + "\n"
                 + "\n".join(delimiter.join(map(str, r)) for r in _rows()) + "\n")
    assert len(read_log_csv(p, delimiter=delimiter).t) == 20
