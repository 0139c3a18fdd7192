"""Reading recorded logs: CSV, Parquet (with pyarrow) and MATLAB ``.mat``, one mapping.

``read_log(path, config)`` (or ``read_log(path, LogOptions(...))``) picks the reader by the file's suffix, maps
the file's column (or variable) names to the log fields, applies the explicit unit scales,
and checks the time axis: a step slower than 20 Hz read in seconds (a clock in milliseconds or
microseconds) is rejected with the fix (``time_scale = 0.001`` or ``1e-6``), and, when
``sample_time`` is given, the file's sample time must agree with it.
"""

from __future__ import annotations

import codecs
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError, LogError, did_you_mean, toml_text
from ..extras import require
from ..validators import is_real, is_whole
from .log import (DEFAULT_TIME_TOLERANCE, LOG_COLUMNS, REQUIRED_COLUMNS, Log, check_log_file, column_guess,
                  is_text_encoding,
                  named_log, read_csv_columns)
from ..record import delayed, row_label, sample_time_tolerance

__all__ = ["LogOptions", "read_log", "LOG_OPTION_KEYS", "SIGNED_SCALES", "clock_units", "SLOWEST_SAMPLE_TIME", "as_log"]

#: Keys of ``[log]`` that are options rather than column names.
LOG_OPTION_KEYS = ("path", "on_nan", "sample_time", "time_tolerance", "time_scale", "rate_time_scale", "position_scale",
                   "input_scale", "delimiter", "decimal", "encoding", "skip_rows", "input_delay")
#: The scales of measured quantities: any finite nonzero factor (a negative one flips the sign: an encoder or a DAC
#: wired the other way); the other numeric options (times, tolerances) are positive.
SIGNED_SCALES = ("position_scale", "input_scale")
#: The suffixes of the text files read as CSV (a .tsv with a tab as its default delimiter).
TEXT_SUFFIXES = (".csv", ".tsv", ".txt", ".dat", "")
#: The options that only a CSV file has.
CSV_OPTIONS = ("delimiter", "decimal", "encoding", "skip_rows")


@dataclass(frozen=True)
class LogOptions:
    """``[log]``: column mapping and explicit unit handling.

    Parameters
    ----------
    columns : {log field: column or variable name in the file}
    path : the log file itself, relative to the config file (used when no log is named).
    on_nan : ``"error"`` (default): a NaN anywhere is rejected; ``"skip"``: NaN (or an empty cell) in
        the position marks a dropped sample, handled as documented in :mod:`servoid.faults`; rows missing from the
        time column (whole sample intervals) are inserted as such, and the other columns of a dropped sample are
        filled where NaN (:meth:`servoid.record.Log._fill_dropouts`, reported in ``Log.filled``).
    sample_time : expected sample time in s (checked against the time column), or None.
    time_tolerance : allowed relative spread of the sample intervals (default 1e-3).
    time_scale, position_scale, input_scale : factors applied on reading (e.g. ``time_scale = 1e-3``
        for a clock in ms, ``position_scale`` for encoder counts to rad or m).  The file is read as one system of
        units: its velocity columns (``reference_velocity``, ``true_velocity``) are per time unit of its clock and
        per position unit, ``true_acceleration`` per time unit squared, and they are converted with both scales.
        ``time_scale`` is positive; ``position_scale`` and ``input_scale`` are any finite nonzero factor, a
        negative one flipping the sign (an encoder counting the other way, an inverted DAC).
    rate_time_scale : the time unit of the velocity and acceleration columns, as a factor to seconds, where it
        is not the clock's (default: ``time_scale``); ``1`` for rates in per second beside a clock in ms.
    delimiter : the character between a CSV file's fields (default ``","``; ``";"``, ``"\\t"``; ``" "``: aligned
        columns, a run of spaces one delimiter).
    decimal : the decimal mark of a CSV file's numbers, ``"."`` (default) or ``","`` (a European spreadsheet's
        export, with ``delimiter = ";"``).
    encoding : a CSV file's text encoding (default ``"utf-8"``, a byte-order mark accepted; ``"cp1252"`` for a
        spreadsheet's legacy "CSV" export with ``°`` or ``µ`` in its header).
    skip_rows : rows after a CSV file's header that are not data (a units row), skipped (default 0).
    input_delay : samples between the command the log holds and the input the plant receives (a drive that applies
        each command one sample after logging it: 1); the input column is read delayed by it (default 0).
    """

    columns: dict = field(default_factory=dict)
    path: str | None = None
    on_nan: str = "error"
    sample_time: float | None = None
    time_tolerance: float = DEFAULT_TIME_TOLERANCE
    time_scale: float = 1.0
    rate_time_scale: float | None = None
    position_scale: float = 1.0
    input_scale: float = 1.0
    delimiter: str = ","
    decimal: str = "."
    encoding: str = "utf-8"
    skip_rows: int = 0
    input_delay: int = 0

    @classmethod
    def from_section(cls, sec: dict, base: Path | None = None) -> "LogOptions":
        cols, opts = {}, {}
        for k, v in sec.items():
            if k == "on_nan":
                if v not in ("error", "skip"):
                    raise ConfigError("log.on_nan", v, "use 'error' (reject NaN) or 'skip' (position dropouts are "
                                                       "held and the identifier skips them, counted)")
                opts["on_nan"] = v
            elif k == "path":
                if not isinstance(v, str) or not v:
                    raise ConfigError("log.path", v, "give the log file's path (relative to the config file)")
                opts["path"] = str((base / v) if base is not None and not Path(v).is_absolute() else Path(v))
            elif k == "delimiter":
                if not isinstance(v, str) or len(v) != 1 or v in "\"\r\n":
                    raise ConfigError("log.delimiter", v, "give the one character between the fields, e.g. \",\" "
                                                          "(the default), \";\" or \"\\t\" (a tab)")
                opts["delimiter"] = v
            elif k == "decimal":
                if v not in (".", ","):
                    raise ConfigError("log.decimal", v, "give the decimal mark of the file's numbers: \".\" (the "
                                                        "default) or \",\" (a European spreadsheet's export)")
                opts["decimal"] = v
            elif k == "encoding":
                if not is_text_encoding(v):
                    raise ConfigError("log.encoding", v, "give the CSV file's text encoding, e.g. \"utf-8\" (the "
                                                         "default) or \"cp1252\" (a Windows spreadsheet's legacy "
                                                         "export)")
                opts["encoding"] = v
            elif k == "skip_rows":
                if not is_whole(v) or v < 0:
                    raise ConfigError("log.skip_rows", v, "give the number of rows after the header that are not "
                                                          "data (a whole number >= 0; 1 for a units row)")
                opts["skip_rows"] = int(v)
            elif k == "input_delay":
                if not is_whole(v) or v < 0:
                    raise ConfigError("log.input_delay", v, "give the samples between the logged command and the "
                                                            "input the plant receives (a whole number >= 0; 1 for a "
                                                            "drive that applies each command one sample later)")
                opts["input_delay"] = int(v)
            elif k in SIGNED_SCALES:
                if not is_real(v) or not math.isfinite(v) or v == 0:
                    raise ConfigError(f"log.{k}", v, "give a finite nonzero factor (a negative one flips the sign: "
                                                     "an encoder or a drive wired the other way)")
                opts[k] = float(v)
            elif k in LOG_OPTION_KEYS:
                if not is_real(v) or not (math.isfinite(v) and v > 0):
                    raise ConfigError(f"log.{k}", v, "give a positive number")
                opts[k] = float(v)
            elif k in LOG_COLUMNS:
                if not isinstance(v, str) or not v:
                    raise ConfigError(f"log.{k}", v, "give the name of the column in the log file")
                cols[k] = v
            else:
                raise ConfigError(f"log.{k}", v, f"unknown key{did_you_mean(k, (*LOG_COLUMNS, *LOG_OPTION_KEYS))}; "
                                                 f"[log] maps {list(LOG_COLUMNS)} and takes {list(LOG_OPTION_KEYS)}")
        _distinct_loop_columns(cols)
        return cls(cols, **opts)


#: the closed loop's signals: each is a column of its own
LOOP_COLUMNS = ("t", "position", "reference", "reference_velocity", "input", "additive_input")


def _distinct_loop_columns(cols: dict) -> None:
    """Refuse two of the loop's signals read from one column (``reference = "position"``: both fields read the
    position, and only the controller check's mismatch said something was wrong)."""
    mapping = {f: cols.get(f, f) for f in LOOP_COLUMNS}
    for f in LOOP_COLUMNS:
        same = [g for g in LOOP_COLUMNS if g != f and mapping[g] == mapping[f]]
        if same:
            mapped = f if f in cols else same[0]
            other = same[0] if mapped == f else f
            raise ConfigError(f"log.{mapped}", mapping[f],
                              f"the column '{mapping[f]}' is read for {other} too ({other} = \"{mapping[other]}\""
                              f"{'' if other in cols else ', its default'}): each of the loop's signals needs its own "
                              f"column; map {mapped} to the column that holds it, or rename the file's column")


def _nan_columns(opts: "LogOptions") -> tuple:
    return ("position",) if opts.on_nan == "skip" else ()


def _within_range(before: np.ndarray, after: np.ndarray, column: str, key: str, scale: float) -> np.ndarray:
    """``after``, a column scaled by ``[log] key``, where every value finite in the file stayed finite and every
    nonzero one nonzero; else a ConfigError naming the key (``time_scale = 1e300`` ended in Python's OverflowError,
    1e-300 in numpy's divide-by-zero warning and an error about the column's infinite values)."""
    was = np.isfinite(before)
    lost = (was & ~np.isfinite(after)) | (was & (before != 0) & (after == 0))
    if lost.any():
        i = int(np.argmax(lost))
        raise ConfigError(f"log.{key}", scale, f"takes the column '{column}' out of double precision (data row {i}: "
                                               f"{before[i]!r} becomes {after[i]!r}); give the factor from the "
                                               "file's unit to the configuration's (0.001 for ms, pi/180 for degrees)")
    return after


def _scaled(cols: dict, opts: LogOptions) -> dict:
    """The file's columns ({field: array}) converted to seconds and the configured units with ``opts``' scales."""
    cols = dict(cols)
    with np.errstate(over="ignore", divide="ignore", under="ignore", invalid="ignore"):
        if opts.time_scale != 1.0:
            cols["t"] = _within_range(cols["t"], cols["t"] * opts.time_scale, "t", "time_scale", opts.time_scale)
        # the rates per time unit of the clock, unless [log] rate_time_scale gives theirs
        rate = opts.time_scale if opts.rate_time_scale is None else opts.rate_time_scale
        key = "time_scale" if opts.rate_time_scale is None else "rate_time_scale"
        if rate != 1.0:
            for k, power in (("reference_velocity", 1), ("true_velocity", 1), ("true_acceleration", 2)):
                if cols.get(k) is not None:
                    # numpy's power: a Python float's (time_scale = 1e300 squared) raises OverflowError
                    cols[k] = _within_range(cols[k], cols[k] / np.float64(rate) ** power, k, key, rate)
        if opts.position_scale != 1.0:
            for k in ("position", "reference", "reference_velocity", "true_position", "true_velocity",
                      "true_acceleration"):
                if cols.get(k) is not None:
                    cols[k] = _within_range(cols[k], cols[k] * opts.position_scale, k, "position_scale",
                                            opts.position_scale)
        if opts.input_scale != 1.0:
            for k in ("input", "additive_input"):
                if cols.get(k) is not None:
                    cols[k] = _within_range(cols[k], cols[k] * opts.input_scale, k, "input_scale", opts.input_scale)
    return cols


def _from_columns(path: Path, opts: LogOptions, available, get, kind: str) -> dict:
    """Map the file's columns (``available`` names, ``get(name) -> array``) to the log's fields ({field: array})."""
    mapping = {k: k for k in LOG_COLUMNS}
    mapping.update(opts.columns)
    data = {}
    for fld in LOG_COLUMNS:
        name = mapping[fld]
        if name not in available:
            if fld in REQUIRED_COLUMNS:
                fix = column_guess(fld, name, available)
                raise LogError(f"log {str(path)!r}: {kind} '{name}' (for '{fld}') is missing; the file has "
                               f"{sorted(available)}. " + (fix[0].upper() + fix[1:] if fix else
                                                           f"Map it in the config's [log] section, e.g. {fld} = \"<{kind}>\""))
            continue
        raw = np.asarray(get(name))
        if raw.dtype.kind == "b":
            # true/false is not a measurement (the CSV reader refuses "True" alike)
            raise LogError(f"log {str(path)!r}: {kind} '{name}' (for '{fld}') holds booleans, not numbers; map "
                           f"'{fld}' to a numeric {kind} in [log], or convert it")
        if raw.dtype.kind in "mM":
            # a timestamp or duration type (a Parquet file's timestamp[ns], pandas' DatetimeIndex): its unit is in
            # the type; read as seconds, timestamps from the first row's (integer nanoseconds: exact at 1.7e9 s)
            if fld != "t":
                raise LogError(f"log {str(path)!r}: {kind} '{name}' (for '{fld}') holds times ({raw.dtype}), not "
                               f"numbers; map '{fld}' to a numeric {kind} in [log]")
            if opts.time_scale != 1.0:
                raise LogError(f"log {str(path)!r}: {kind} '{name}' (for 't') is of a time type ({raw.dtype}), "
                               f"read in seconds from its unit; remove [log] time_scale = {opts.time_scale:g}")
            ns = raw.astype("datetime64[ns]" if raw.dtype.kind == "M" else "timedelta64[ns]").astype(np.int64)
            # a missing time (NaT) is read as NaN, which the time-axis check names by its row; as an integer it was
            # -2^63 ns, a jump of 9e9 s named as a logger's restart
            nat = np.isnat(raw)
            if raw.dtype.kind == "M" and ns.size:
                first = np.flatnonzero(~nat)
                ns = ns - (ns[first[0]] if first.size else 0)
            secs = ns * 1e-9
            secs[nat] = math.nan
            data[fld] = secs
            continue
        try:
            a = _integer_clock(raw) if fld == "t" else np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise LogError(f"log {str(path)!r}: {kind} '{name}' is not numeric") from None
        if a.ndim != 1:
            raise LogError(f"log {str(path)!r}: {kind} '{name}' has shape {a.shape}; give a vector")
        if fld == "t":
            _check_time_precision(path, name, kind, raw, a)
        data[fld] = a
    return data


#: The float64 resolution of an integer clock's largest value, as a fraction of its step, from which the clock is
#: read from its first row (:func:`_integer_clock`).
INTEGER_CLOCK_RESOLUTION = 1e-6


def _integer_clock(raw) -> np.ndarray:
    """A time column as float64; an integer one (or a CSV's column of whole numbers below 2^53) whose largest values
    float64 cannot hold to a part per million of its step (microseconds or nanoseconds since 1970: 1.8e15 us, in
    seconds, resolve 0.24 us, an exact 10 kHz clock read as jittering by 0.24 % and refused) from its first row,
    subtracted in integers (exact)."""
    raw = np.asarray(raw)
    if raw.dtype.kind == "f" and raw.ndim == 1 and raw.size >= 2 and np.all(np.isfinite(raw)) and \
            float(np.max(np.abs(raw))) < 2.0 ** 53 and np.all(raw == np.round(raw)):
        raw = raw.astype(np.int64)          # whole numbers a text file held exactly
    if raw.dtype.kind not in "iu" or raw.ndim != 1 or raw.size < 2 or (
            raw.dtype.kind == "u" and int(np.max(raw)) > np.iinfo(np.int64).max):
        return np.asarray(raw, dtype=float)
    ticks = raw.astype(np.int64)
    step = float(np.median(np.abs(np.diff(ticks))))
    if step > 0 and float(np.spacing(float(np.max(np.abs(ticks))))) > INTEGER_CLOCK_RESOLUTION * step:
        return (ticks - ticks[0]).astype(float)
    return ticks.astype(float)


#: The resolution of a time column's type, as a fraction of the sample time, from which its stamps are refused.
COARSE_TIME_TYPE = 0.05


def _check_time_precision(path: Path, name: str, kind: str, raw: np.ndarray, t: np.ndarray) -> None:
    """A time column of a float type too coarse for its sample time where its times are largest (float32 seconds
    at t = 5000 s: 0.49 ms between representable times, a 1 ms step stored as 0.98 or 1.46 ms) is refused naming the
    type, the resolution and the fix; the time-axis check named a decimated or event-triggered log."""
    if raw.dtype.kind != "f" or raw.dtype.itemsize >= 8:
        return
    finite = t[np.isfinite(t)]
    if finite.size < 2:
        return
    steps = np.diff(finite)
    step = float(np.median(steps))
    top = float(np.max(np.abs(finite)))
    resolution = float(np.spacing(raw.dtype.type(top)))
    if not (step > 0 and resolution >= COARSE_TIME_TYPE * step):
        return
    raise LogError(f"log {str(path)!r}: {kind} '{name}' (for 't') is stored as {raw.dtype}, whose resolution at "
                   f"t = {top:.6g} is {resolution:.3g} ({100.0 * resolution / step:.3g} % of the median step "
                   f"{step:.3g}): the time stamps cannot hold the samples' times; store the time as float64 (double), "
                   "or as the time from the record's start")


def _mat_fields(value, prefix: str, out: dict, structs: dict) -> None:
    """Flatten a MATLAB variable into ``out`` ({dotted name: value}): a scalar struct's fields as ``name.field``
    (nested structs ``name.sub.field``), a struct array's elements as ``name(k)`` (MATLAB's linear index, from 1);
    ``structs`` gets each struct's name and its fields (for the messages)."""
    fields = getattr(value, "_fieldnames", None)
    if (fields is None and isinstance(value, np.ndarray) and value.dtype == object and value.size
            and all(hasattr(v, "_fieldnames") for v in value.flat)):
        # a struct array (Simulink's structure with time, simout.signals(k).values): each element by MATLAB's
        # linear index, from 1 in column-major order
        for k, element in enumerate(value.flatten(order="F"), 1):
            _mat_fields(element, f"{prefix}({k})", out, structs)
        return
    if fields is None:
        out[prefix] = value
        return
    structs[prefix] = list(fields)
    for f in fields:
        _mat_fields(getattr(value, f), f"{prefix}.{f}", out, structs)


def _read_mat(path: Path, opts: LogOptions) -> dict:
    import scipy.io

    try:
        # struct_as_record=False: a struct (a drive tool's ``drive_log.time_s``) comes as an object with fields
        mat = scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except NotImplementedError:
        # scipy's "Please use HDF reader for matlab v7.3 files, e.g. h5py" named no way to read it with servoid
        raise LogError(f"log {str(path)!r} is a MATLAB v7.3 file (HDF5), which servoid (scipy.io.loadmat) does not "
                       "read; save it again in MATLAB as a v7 file (save('log.mat', 'var1', 'var2', '-v7'), up to "
                       "2 GB per variable), or write the log as CSV or Parquet") from None
    except Exception as exc:  # scipy raises several types for unreadable files
        raise LogError(f"log {str(path)!r} is not a readable MATLAB file: {exc}") from None
    variables, structs = {}, {}
    for k in mat:
        if not k.startswith("__"):
            _mat_fields(mat[k], k, variables, structs)
    mapping = {k: k for k in LOG_COLUMNS}
    mapping.update(opts.columns)
    # the matrices (a logger's array, Simulink's "To Workspace" as an array): their columns are named data(:,k)
    matrices = {k: np.shape(v) for k, v in variables.items()
                if isinstance(v, np.ndarray) and v.ndim == 2 and min(v.shape) > 1 and v.dtype.kind in "iufb"}
    for fld in LOG_COLUMNS:
        name = mapping[fld]
        if fld not in REQUIRED_COLUMNS and fld not in opts.columns:
            continue
        m = _MATRIX_COLUMN.fullmatch(name)
        if m and m.group(1) in variables and name not in variables:
            base, k = m.group(1), int(m.group(2))
            if base not in matrices:
                raise LogError(f"log {str(path)!r}: variable '{base}' (for '{fld}', [log] {fld} = \"{name}\") has "
                               f"shape {np.shape(variables[base])}, not a matrix of columns; name it without "
                               "'(:,k)'")
            if not 1 <= k <= matrices[base][1]:
                raise LogError(f"log {str(path)!r}: [log] {fld} = \"{name}\": the matrix '{base}' has "
                               f"{matrices[base][1]} columns (shape {matrices[base]}); give a column from 1 to "
                               f"{matrices[base][1]} (MATLAB's numbering)")
            rows, cols = matrices[base]
            if rows < cols:
                # a column of a wide matrix holds a handful of values: the time check then spoke of a clock's
                # resolution ("2 of 3 intervals are 0") for a file whose signals are its rows
                raise LogError(f"log {str(path)!r}: [log] {fld} = \"{name}\": the matrix '{base}' is {rows} x {cols}, "
                               f"so its column {k} holds {rows} values: its signals look stored as rows (MATLAB's "
                               f"[t; q; r; u]); save it transposed ({base} = {base}.' before save) and map its "
                               "columns")
            variables[name] = np.asarray(variables[base])[:, k - 1]
            continue
        if name in matrices:
            raise LogError(f"log {str(path)!r}: variable '{name}' (for '{fld}') is a matrix of shape "
                           f"{matrices[name]}; name its column in the config's [log] section, MATLAB's way, e.g. "
                           f"{fld} = \"{name}(:,1)\"")
        if name not in variables and matrices:
            listed = ", ".join(f"'{k}' is a {a} x {b} matrix" for k, (a, b) in matrices.items())
            example = next(iter(matrices))
            raise LogError(f"log {str(path)!r}: variable '{name}' (for '{fld}') is missing; the file has "
                           f"{sorted(variables)} ({listed}). Map each field to a matrix column in the config's [log] "
                           f"section, numbered from 1 as in MATLAB, e.g. {fld} = \"{example}(:,1)\"")
        if name in structs:
            raise LogError(f"log {str(path)!r}: variable '{name}' (for '{fld}') is a struct with fields "
                           f"{structs[name]}; name one of its fields in the config's [log] section, e.g. "
                           f"{fld} = \"{name}.{structs[name][0] if structs[name] else '<field>'}\"")
        if name not in variables and structs:
            raise LogError(f"log {str(path)!r}: variable '{name}' (for '{fld}') is missing; the file has "
                           f"{sorted(variables)} (" + "; ".join(f"'{s}' is a struct with fields {f}"
                                                                 for s, f in structs.items())
                           + f"). Map it in the config's [log] section with the struct's dotted name, e.g. "
                           f"{fld} = \"{_example_field(structs, name, fld)}\"")
    return _from_columns(path, opts, list(variables), variables.__getitem__, "variable")


#: A column of a MATLAB matrix in ``[log]``: ``"data(:,2)"`` (numbered from 1; ``"simout.signals(1).values(:,2)"`` in
#: a struct array's element).
_MATRIX_COLUMN = re.compile(r"\s*([A-Za-z_](?:[\w.]|\(\d+\))*)\s*\(\s*:\s*,\s*(\d+)\s*\)\s*")


def _example_field(structs: dict, name: str, fld: str) -> str:
    """A struct field for the message's example: the field of the mapped name, else one whose name contains the log
    field's, else the first."""
    names = [f"{s}.{f}" for s, fields in structs.items() for f in fields if f"{s}.{f}" not in structs]
    last = [n.rsplit(".", 1)[-1] for n in names]
    like = ([n for n, f in zip(names, last) if f == name] or [n for n, f in zip(names, last) if fld in f])
    return (like or names or ["<struct>.<field>"])[0]


def _read_parquet(path: Path, opts: LogOptions) -> dict:
    pq = require("pyarrow.parquet", "parquet", f"log {str(path)!r} (Parquet; or convert it to CSV)")
    try:
        table = pq.read_table(str(path))
    except Exception as exc:  # pyarrow raises several types for unreadable files
        raise LogError(f"log {str(path)!r} is not a readable Parquet file: {exc}") from None
    names = table.column_names
    dups = sorted({n for n in names if names.count(n) > 1})
    if dups:
        raise LogError(f"log {str(path)!r}: column(s) {dups} appear more than once")
    return _from_columns(path, opts, names, lambda n: table.column(n).to_numpy(zero_copy_only=False), "column")


#: The slowest sample time (s) a log's clock is read in without being confirmed: 20 Hz.  A closed servo loop of a
#: few rad/s needs hundreds of samples per second; a slower step is a clock in other units (ms, us).
SLOWEST_SAMPLE_TIME = 0.05
#: The clock units offered for a step that is too slow in seconds, and the fastest sample time (s) each may give.
_CLOCK_UNITS = (("milliseconds", 1e-3), ("microseconds", 1e-6), ("nanoseconds", 1e-9))
_FASTEST_SAMPLE_TIME = 1e-5
#: A log read with a ``time_scale`` is refused as too fast at this sample time (s) or below: 1 MHz, what a scale 1000
#: times too small makes of a 1 kHz log.  Not :data:`_FASTEST_SAMPLE_TIME`: a fast loop's log (a piezo stage's
#: 200 kHz, read from a ns clock with ``time_scale = 1e-9``) is read as it is in seconds.
_FASTEST_SCALED_SAMPLE_TIME = 1e-6


def clock_units(step: float) -> list:
    """``[(unit, time_scale), ...]``: the units in which a time column's median ``step`` gives a sample time between
    10 us (100 kHz) and :data:`SLOWEST_SAMPLE_TIME`."""
    return [(name, scale) for name, scale in _CLOCK_UNITS
            if _FASTEST_SAMPLE_TIME <= step * scale <= SLOWEST_SAMPLE_TIME]


def _clock_hint(step: float) -> str:
    units = clock_units(step)
    if not units:
        return "is in another unit: check the time column's unit and set [log] time_scale to convert it to seconds"
    return (" or ".join(f"looks like {name}: set time_scale = {scale:g} in [log] (sample time {step * scale:.6g} s)"
                        for name, scale in units)
            + "; time_scale converts the velocity columns too (read per clock unit): if they are per second, also "
              "set rate_time_scale = 1")


_DEFAULTS = LogOptions()


def _options(options) -> LogOptions:
    """``[log]``'s options from a :class:`LogOptions`, a configuration (its ``log``) or None (the defaults)."""
    if options is None:
        return LogOptions()
    if isinstance(options, LogOptions):
        return options
    if isinstance(getattr(options, "log", None), LogOptions):          # a servoid.config.Config
        return options.log
    raise TypeError(f"read_log: options must be a configuration (servoid.load_config), its [log] options "
                    f"(servoid.io.LogOptions) or None, got {type(options).__name__}")


def read_log(path, options=None) -> Log:
    """Read a log (``.csv``, ``.txt``, ``.parquet``/``.pq``, ``.mat``) with the ``[log]`` options.

    Parameters
    ----------
    path : str or os.PathLike
        The log file; its suffix picks the reader.
    options : Config or LogOptions, optional
        A configuration (:func:`servoid.load_config`; its ``[log]`` section is used) or the ``[log]`` options
        themselves; None: the defaults (the columns named as ``servoid simulate`` writes them, in seconds).

    Returns
    -------
    Log
        The checked log, in seconds and the scaled units.

    Raises
    ------
    LogError
        For a file that cannot be read as a log (the message names the file, the column, the row and the fix).
    TypeError
        For ``options`` of another type.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"read_log: path must be a log file's path (str or os.PathLike), got {type(path).__name__}"
                        + ("; it is a Log already" if isinstance(path, Log) else f"; {IN_MEMORY}"))
    opts = _options(options)
    path = check_log_file(path)
    with named_log(path):                   # the checks of the Log and of the clock name the file
        suffix = path.suffix.lower()
        if suffix == ".gz" and Path(path.stem).suffix.lower() in TEXT_SUFFIXES:
            suffix = Path(path.stem).suffix.lower()         # log.csv.gz: a compressed text log
        header_lines = None
        is_csv = suffix in TEXT_SUFFIXES
        if not is_csv and suffix not in (".mat", ".parquet", ".pq"):
            raise LogError(f"log {str(path)!r}: unknown format {suffix!r}; use a text file (.csv, .tsv, .txt, .dat; "
                           "gzipped: .csv.gz), .parquet or .mat")
        if not is_csv:
            given = [f"{k} = {toml_text(getattr(opts, k))}" for k in CSV_OPTIONS if getattr(opts, k) != getattr(_DEFAULTS, k)]
            if given:
                raise LogError(f"[log] {', '.join(given)} applies to CSV files only; remove it for this "
                               f"{suffix or 'suffix-less'} file")
        if suffix == ".mat":
            cols = _read_mat(path, opts)
        elif suffix in (".parquet", ".pq"):
            cols = _read_parquet(path, opts)
        elif is_csv:
            # a .tsv is separated by tabs unless [log] delimiter says otherwise
            delimiter = "\t" if suffix == ".tsv" and opts.delimiter == _DEFAULTS.delimiter else opts.delimiter
            cols, header_lines = read_csv_columns(path, opts.columns, delimiter=delimiter,
                                                  skip_rows=opts.skip_rows, decimal=opts.decimal,
                                                  encoding=opts.encoding)
            cols["t"] = _integer_clock(cols["t"])
        else:
            raise LogError(f"log {str(path)!r}: unknown format {suffix!r}; use .csv, .parquet or .mat")
        cols.setdefault("reference_velocity", None)
        _check_counter_wrap(cols["position"], opts, header_lines)
        # scaled before the Log's checks, so that they speak of seconds (and of the file's clock where it differs)
        cols = _scaled(cols, opts)
        try:
            log = Log(**cols, time_tolerance=opts.time_tolerance, nan_columns=_nan_columns(opts),
                      header_lines=header_lines, file_time_scale=opts.time_scale, file_columns=dict(opts.columns),
                      input_delay=opts.input_delay)
        except LogError as exc:
            # a clock in another unit whose stamps also jitter (a us counter, 999-1002 per sample) was told only its
            # "1002 s" intervals and a time_tolerance, which then led to the clock's message: the clock's first
            t = np.asarray(cols["t"], dtype=float)
            step = float(np.median(np.diff(t))) if t.size > 1 and np.all(np.isfinite(t)) else math.nan
            if opts.sample_time is None and opts.time_scale == 1.0 and step > SLOWEST_SAMPLE_TIME:
                raise LogError(f"column 't': median sample time {step:.6g} s ({1.0 / step:.3g} Hz) "
                               f"is too slow for a servo log read in seconds; the clock {_clock_hint(step)} (or set "
                               f"sample_time = {step:.6g} in [log] if the clock really is in seconds); and, in the "
                               f"file's unit read as s: {exc}") from None
            raise
        _check_position_moves(log, opts)
        if opts.input_delay:
            if opts.input_delay >= len(log):
                # input_delay = 1000000 on 2001 samples made the input its first value throughout, warned of only
                # as a key the default method does not read
                raise ConfigError("log.input_delay", opts.input_delay,
                                  f"is not shorter than the record ({len(log)} samples): every input would be the "
                                  "first logged command; give the samples between the logged command and the input "
                                  "the plant receives (1 for a drive that applies the command one sample later)")
            # the plant's input: the logged command input_delay samples later (on the log's samples, dropped rows
            # inserted: the checks above name the file's rows)
            log.input = delayed(log.input, opts.input_delay)
        if opts.sample_time is None and opts.time_scale == 1.0 and log.sample_time > SLOWEST_SAMPLE_TIME:
            h = log.sample_time
            counter = ""
            if np.all(np.diff(log.t) == 1.0):
                # 0, 1, 2, ...: the sample index of a logger that writes no time, as likely as a ms clock
                counter = ("; if the column counts samples (0, 1, 2, ...), set time_scale to the sample time in s "
                           "instead (e.g. time_scale = 0.0005 at 2 kHz)")
            raise LogError(f"column 't': sample time {h:.6g} s ({1.0 / h:.3g} Hz) is too slow for a servo log read "
                           f"in seconds; the clock {_clock_hint(h)}{counter} (or set sample_time = {h:.6g} in [log] if "
                           "the clock really is in seconds)")
        if (opts.sample_time is None and opts.time_scale != 1.0
                and not _FASTEST_SCALED_SAMPLE_TIME * (1.0 + 1e-6) < log.sample_time <= SLOWEST_SAMPLE_TIME):
            # a time_scale for another unit than the clock's (1e-3 for a us clock: one sample per second), which the
            # check above skips: the methods ran on it with nonsense and no word of the clock
            h, raw = log.sample_time, log.sample_time / opts.time_scale
            units = [(name, scale) for name, scale in clock_units(raw) if scale != opts.time_scale]
            fix = (" or ".join(f"the clock looks like {name}: set time_scale = {scale:g} (sample time "
                               f"{raw * scale:.6g} s)" for name, scale in units) if units else
                   "check the time column's unit and set time_scale to convert it to seconds")
            raise LogError(f"column 't': sample time {h:.6g} s ({1.0 / h:.3g} Hz) with [log] time_scale = "
                           f"{opts.time_scale:g} (a step of {raw:.6g} in the file's clock) is outside a servo log's "
                           f"{1.0 / SLOWEST_SAMPLE_TIME:g} Hz - {1.0 / _FASTEST_SCALED_SAMPLE_TIME:g} Hz (exclusive); {fix} in [log] (or "
                           f"set sample_time = {h:.6g} in [log] if that really is the rate)")
        if opts.sample_time is not None:
            ratio = log.sample_time / opts.sample_time
            if abs(ratio - 1.0) > sample_time_tolerance(opts.time_tolerance):
                hint = (f"; set [log] sample_time = {log.sample_time:.6g} (the file's step) or remove it, or convert "
                        "the time column with [log] time_scale")
                for name, scale in _CLOCK_UNITS:
                    if abs(ratio * scale - 1.0) < 0.01:
                        hint = f"; the time column looks like {name}: set [log] time_scale = {scale:g}"
                raise LogError(f"column 't': sample time {log.sample_time:.6g} s, but [log] sample_time = "
                               f"{opts.sample_time:g} s{hint}")
        return log


#: The widths of the encoder counters whose wrap a raw position column is checked for (a drive's int16 or int32).
COUNTER_BITS = (16, 32)


def _check_counter_wrap(position, opts: LogOptions, header_lines: int | None) -> None:
    """A position column of whole counts that jumps by about ``2**bits`` in one sample, within a signed or unsigned
    ``bits``-bit range, is a counter that wraps (an int16 encoder count logged past 32767): refused, naming the row
    and the fix.  Read as it is, every wrap is a jump of thousands of counts, and the methods returned estimates
    thousands of times off, with the controller check suggesting a ``position_scale`` of 1e-5."""
    x = np.asarray(position, dtype=float)
    rows = np.flatnonzero(np.isfinite(x))
    x = x[rows]
    if x.size < 2 or not np.all(x == np.round(x)):
        return
    lo, hi = float(np.min(x)), float(np.max(x))
    d = np.diff(x)
    for bits in COUNTER_BITS:
        period = 2.0 ** bits
        if not (-period / 2 <= lo and hi < period / 2 or 0.0 <= lo and hi < period):
            continue
        jumps = np.flatnonzero(np.abs(d) > period / 2)
        if not jumps.size:
            continue
        # the step each jump leaves when a whole period is taken out of it: small for a counter's wrap
        left = float(np.max(np.abs(d[jumps] - np.round(d[jumps] / period) * period)))
        if left >= period / 16:
            continue
        k = int(jumps[0])
        name = opts.columns.get("position")
        col = f"'{name}' ([log] position)" if name else "'position'"
        scale = "; [log] position_scale then converts the unwrapped counts" if opts.position_scale != 1.0 else ""
        raise LogError(f"column {col}, {row_label(int(rows[k + 1]), header_lines)}: the position jumps from "
                       f"{x[k]:.0f} to {x[k + 1]:.0f} ({d[k]:+.0f} counts in one sample), and {jumps.size} step(s) "
                       f"in all are a whole {period:.0f} counts from a step of at most {left:.0f}: a {bits}-bit "
                       f"encoder counter that wraps; unwrap the column before reading it (numpy.unwrap(position, "
                       f"period={period:.0f})) or log the drive's multi-turn position{scale}")


def _check_position_moves(log: Log, opts: LogOptions) -> None:
    """A position column that never changes (an encoder not read, a channel not armed, the wrong column) identifies
    nothing: refused, naming the column (the batch LS said only "X: its 4 columns are linearly dependent ... the
    parameters -velocity, input, -sin(position) cannot be separated", the on-line methods returned theta0's
    neighbourhood)."""
    x = np.asarray(log.position, dtype=float)
    x = x[np.isfinite(x)]
    if x.size and float(np.max(x)) == float(np.min(x)):
        name = opts.columns.get("position")
        col = f"'{name}' ([log] position)" if name else "'position'"
        raise LogError(f"column {col} is constant ({float(x[0]):.10g}) in all {x.size} rows that hold a position: the "
                       "encoder was not read (disconnected, a logger channel not armed) or another column is mapped; "
                       "map [log] position to the measured position, a record in which the axis moves")


def _check_memory_clock(log: Log, config) -> None:
    """A Log built in memory (no file) whose step is slower than :data:`SLOWEST_SAMPLE_TIME`: the check
    :func:`read_log` makes of a file's clock, with the fix for arrays (a user's review: t in milliseconds gave rls's
    estimates with an infinite std and a wrong fix, batch-ls "cut-off above Nyquist 0.5 Hz").  Skipped where the
    configuration's ``[log] sample_time`` or ``[simulation] sample_time`` is that step."""
    if log.header_lines is not None or log.file_columns is not None or getattr(log, "simulated", False):
        return
    opts = getattr(config, "log", None)
    h = float(log.sample_time)
    logged = getattr(opts, "sample_time", None)
    if logged is not None:
        # the configuration states the record's step: the arrays must have it (read_log's check of a file's)
        tol = sample_time_tolerance(getattr(opts, "time_tolerance", None))
        if abs(h / float(logged) - 1.0) > tol:
            raise LogError(f"Log t: sample time {h:.6g} s, but the configuration's [log] sample_time is "
                           f"{float(logged):g} s; pass the time in seconds on the record's own grid, or change [log] "
                           "sample_time")
        return
    # a clock the configuration converts (read_log skips its check so), or a step the simulation section states
    if not h > SLOWEST_SAMPLE_TIME or float(getattr(opts, "time_scale", 1.0) or 1.0) != 1.0:
        return
    known = getattr(getattr(config, "simulation", None), "sample_time", None)
    if known is not None and abs(h / float(known) - 1.0) <= 1e-6:
        return
    units = clock_units(h)
    hint = (" or ".join(f"looks like {name}: pass t * {scale:g} (sample time {h * scale:.6g} s)"
                        for name, scale in units) if units else "check the time array's unit")
    raise LogError(f"Log t: sample time {h:.6g} s ({1.0 / h:.3g} Hz) is too slow for a servo log in seconds; the time "
                   f"array {hint}, and the velocity arrays per second; or set [log] sample_time = {h:.6g} in the "
                   "configuration if the clock really is in seconds")


def as_log(log, config, function: str) -> Log:
    """``log`` itself, or the log file it names read with ``config``'s ``[log]`` section (as the command line does).

    Parameters
    ----------
    log : Log or str or os.PathLike or None
        A log, or the path of a log file (:func:`read_log`); None: the configuration's ``[log] path``.
    config : Config
        The configuration whose ``[log]`` section maps and scales the file's columns.
    function : str
        The caller's name, for the message of a ``log`` of another type.

    Raises
    ------
    TypeError
        For a ``log`` that is neither.
    """
    if isinstance(log, Log):
        _check_memory_clock(log, config)
        return log
    if log is None:
        path = getattr(getattr(config, "log", None), "path", None)
        if not path:
            raise TypeError(f"{function}: no log given and the configuration has no [log] path; give a servoid Log "
                            "(from servoid.read_log or servoid.simulate), the path of a log file, or set [log] path")
        log = path
    if isinstance(log, (str, os.PathLike)):
        return read_log(log, config)
    raise TypeError(f"{function}: log must be a servoid Log (from servoid.read_log or servoid.simulate) or the path "
                    f"of a log file (str or os.PathLike), got {type(log).__name__}; {IN_MEMORY}")


#: How a table in memory becomes a log (the messages of a log or a path of another type).
IN_MEMORY = ("a table in memory (a pandas DataFrame, a dict of arrays) is a servoid.Log(t=..., position=..., "
             "reference=..., input=...) of its columns, t in seconds (reference_velocity=... where it has the column)")
