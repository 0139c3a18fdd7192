"""The closed-loop log: what a simulation writes and what identification reads.

Rows are named in every message both ways: ``data row i`` counts data rows from 0 (the
header excluded), ``file line n`` is the line an editor shows (``n = i + header lines + 1``,
so ``i + 2`` for a CSV with its one header line).  Arrays and ``.mat``/Parquet columns have
no file lines; their messages name the data row only.

Columns: ``t`` (s), ``position`` (measured), ``reference``, ``input``, optionally
``reference_velocity`` (needed only when the controller feeds it forward),
``additive_input`` (a recorded command added to the controller output, e.g. a dither;
used when the log is re-simulated), and, from a simulation, ``true_position``,
``true_velocity``, ``true_acceleration``.  Reading checks every column for what a real log gets wrong
(missing or duplicated columns, non-numeric or NaN values, time not increasing,
irregular sampling) and names the column, the first bad row and the fix.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .equality import value_eq
from .errors import LogError

__all__ = ["Log", "delayed", "LOG_COLUMNS", "REQUIRED_COLUMNS", "OPTIONAL_COLUMNS", "check_time", "DEFAULT_TIME_TOLERANCE",
           "row_label"]

REQUIRED_COLUMNS = ("t", "position", "reference", "input")
OPTIONAL_COLUMNS = ("reference_velocity", "true_position", "true_velocity", "true_acceleration", "additive_input")
LOG_COLUMNS = ("t", "position", "reference", "reference_velocity", "input") + OPTIONAL_COLUMNS[1:]

#: What reads each optional column (for the message of a column that is not finite: a column no run reads can go).
def _at_jumps(reference, velocity, rows) -> bool:
    """Whether the reference velocity's non-finite ``rows`` are infinities where the reference changes (a step)."""
    r = np.asarray(reference, dtype=float)
    if r.shape != velocity.shape or rows.size == 0 or not np.all(np.isinf(velocity[rows])):
        return False
    k = rows[rows > 0]
    return k.size == rows.size and bool(np.all(r[k] != r[k - 1]))


OPTIONAL_USES = {
    "reference_velocity": ("the controller's feed-forward (controller.reference_velocity = true), re-simulation "
                           "(servoid validate, tune's twins) and servoid replay"),
    "true_position": "the 'exact' differentiator and the comparisons with the truth (simulated logs)",
    "true_velocity": "the 'exact' differentiator and the comparisons with the truth (simulated logs)",
    "true_acceleration": "the 'exact' differentiator and the comparisons with the truth (simulated logs)",
    "additive_input": "re-simulation (servoid validate, tune's twins)",
}

#: Relative tolerance on the spread of sample intervals before a log is called irregular.
DEFAULT_TIME_TOLERANCE = 1e-3


#: Fields of :class:`Log` that are reading options, not columns.
_OPTION_FIELDS = ("time_tolerance", "nan_columns", "header_lines", "file_time_scale", "file_columns", "input_delay",
                  "filled")

#: In a dropped sample (the position NaN, ``nan_columns = ("position",)``), how the other columns are filled where
#: they are NaN too (or where the row itself is missing from the time column): the reference-like ones linearly
#: interpolated between the neighbouring logged values, the commands held from the last logged value.
INTERPOLATED_COLUMNS = ("reference", "reference_velocity", "true_position", "true_velocity", "true_acceleration")
HELD_COLUMNS = ("input", "additive_input")


def row_label(i: int, header_lines: int | None = None) -> str:
    """``"data row i, file line n"`` (``n = i + header_lines + 1``), or ``"data row i"`` without a text file."""
    i = int(i)
    if header_lines is None:
        return f"data row {i}"
    return f"data row {i}, file line {i + int(header_lines) + 1}"


def _round_up(x: float) -> float:
    """``x`` rounded up to one significant digit (a tolerance to suggest)."""
    e = math.floor(math.log10(x))
    return math.ceil(x / 10.0 ** e) * 10.0 ** e


def whole_gaps(t, tolerance: float = DEFAULT_TIME_TOLERANCE, h: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, k)``: the intervals of a time axis that span a whole number ``k >= 2`` of sample intervals (dropped
    rows), as the data row after each (``t[rows] - t[rows - 1]`` within ``tolerance h`` of ``k h``).

    Parameters
    ----------
    t : array_like
        The time axis in seconds (strictly increasing).
    tolerance : float
        The relative spread of the sample intervals allowed (``[log] time_tolerance``).
    h : float, optional
        The sample interval; default the median interval.
    """
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    h = float(np.median(dt)) if h is None else float(h)
    k = np.rint(dt / h)
    # beyond the tolerance of one interval, and within it of k intervals
    gap = (k >= 2) & (np.abs(dt - k * h) <= tolerance * h) & (np.abs(dt - h) > tolerance * h)
    rows = np.flatnonzero(gap)
    return rows + 1, k[rows].astype(int)


def sample_time_tolerance(time_tolerance: float | None) -> float:
    """The relative mismatch allowed between a record's step and ``[log] sample_time``: ten times
    ``[log] time_tolerance``, at most 1 %.

    The record's step is its mean interval (or the median one), accurate far beyond the spread of single intervals;
    ``time_tolerance`` raised for jittering stamps (up to 0.4, as :func:`check_time` offers) made the check accept a
    ``sample_time`` of 1 ms for a 1.8 ms record.
    """
    tol = float(time_tolerance or DEFAULT_TIME_TOLERANCE)
    return min(10.0 * tol, 10.0 * DEFAULT_TIME_TOLERANCE)


#: The largest relative deviation of a sample interval from the median for which a time axis is offered the
#: ``[log] time_tolerance`` that reads it on its mean step (stamps that jitter by a few %, +/-3 % on each stamp being up
#: to 6 % on an interval); beyond it the sampling itself is irregular.
JITTER_HINT = 0.25


#: The widths of the clock counters whose wrap a time axis that jumps back is checked for (a drive's 16-bit ms or
#: 32-bit us counter, which wraps every 65.5 s or 71.6 min).
CLOCK_COUNTER_BITS = (16, 32)


def _backwards_fix(t: np.ndarray, i: int, header_lines: int | None, file_time_scale: float = 1.0,
                   copies=None) -> str:
    """What a time axis that does not increase at row ``i`` looks like, and its fix: a repeated stamp, a file's first
    data row that is not a sample (a row of channel numbers under the header), a clock counter that wraps (the time jumps back by a 16- or 32-bit counter's period, in the file's clock unit, less one
    step), a restart of the logger (the time jumps back by many steps and increases from there: two records in one
    file), or a stamp out of order."""
    dt = np.diff(t)
    pos = dt[dt > 0]
    h = float(np.median(pos)) if pos.size else math.nan
    back = float(t[i - 1] - t[i])
    after = dt[i:i + 10]
    if back == 0.0:
        same = np.flatnonzero(dt == 0) + 1
        if same.size > 1:
            # the rows of all of them (a logger writing a row twice at each buffer boundary): the message named the
            # first only, and the log was repaired and read again once per repeat
            shown = [str(int(k)) for k in same[:5]]
            rows = (", ".join(shown[:-1]) + " and " + shown[-1]) if same.size <= 5 else ", ".join(shown) + ", ..."
            if copies is not None and bool(np.all(copies()[same])):
                # every repeat a whole row written twice (a drive tool's buffer boundary): it was left to the user to
                # compare them, and the file's lines to delete were not given
                lines = ("" if header_lines is None else
                         ", file lines " + ", ".join(str(int(k) + int(header_lines) + 1) for k in same[:5])
                         + (", ..." if same.size > 5 else ""))
                return (f"a repeated time stamp, {same.size} in all (data rows {rows}{lines}), each row an exact copy "
                        "of the one above it (a logger that wrote it twice): delete those rows (no [log] key drops "
                        "them)")
            return (f"a repeated time stamp, {same.size} in all (data rows {rows}): if a row repeats the previous one, "
                    "remove it; if its values differ, its time is wrong: repair it (do not sort: the rows' order is "
                    "the record's)")
        if copies is not None and bool(np.all(copies()[same])):
            return ("a repeated time stamp, the row an exact copy of the one above it (a logger that wrote it twice): "
                    "delete it (no [log] key drops it)")
        return ("a repeated time stamp: if the row repeats the previous one, remove it; if its values differ, its time "
                "is wrong: repair it (do not sort: the rows' order is the record's)")
    increases = after.size and np.all(after > 0)
    if i == 1 and header_lines is not None and increases:
        # a logger's row of channel numbers or resolutions under the header, read as a sample: it was named a restart
        # ("split the file before data row 1") or a stamp out of order
        return (f"the first data row ({row_label(0, header_lines)}) is not the record's first sample: if the row "
                "under the header is not data (channel numbers, scales, resolutions), skip it with [log] skip_rows "
                "(1 for that row, or one more than it is); if it is, repair its time")
    for bits in CLOCK_COUNTER_BITS:
        period = 2.0 ** bits
        if math.isfinite(h) and increases and abs((back + h) / file_time_scale - period) <= 0.5 * h / file_time_scale:
            # a wrap read as a restart was offered the split of one continuous record in two
            return (f"the time jumps back by {back:.6g} s, a {bits}-bit counter's period ({period:.0f} in the file's "
                    f"clock unit) less one step, and increases from there: the clock is a {bits}-bit counter that wraps "
                    f"(every {period * file_time_scale:.6g} s), not a restart; unwrap the time column before reading "
                    f"it, in the file's unit (numpy.unwrap(t, period={period:.0f})), or log a wider clock")
    if math.isfinite(h) and back > 10.0 * h and increases:
        return (f"the time jumps back by {back:.6g} s ({back / h:.4g} sample intervals) and increases from there: the "
                "logger restarted, or two records are joined in one file; split the file before "
                f"{row_label(i, header_lines)} and identify each part (sorting would interleave the two records)")
    steps = f" ({back / h:.3g} sample intervals)" if math.isfinite(h) else ""
    return (f"a time stamp out of order, {back:.6g} s back{steps}: if a stamp is wrong (a clock glitch), repair it; "
            "if the logger wrote the rows out of order, sort the log by time")


def check_time(t: np.ndarray, *, column: str = "'t'", tolerance: float = DEFAULT_TIME_TOLERANCE,
               header_lines: int | None = None, file_time_scale: float = 1.0, gaps: bool = False,
               in_memory: bool = False, copies=None) -> float:
    """Check a time axis and return its sample time.

    Raises :class:`LogError` naming the first bad row (:func:`row_label`) when ``t`` is not
    finite, not strictly increasing, or sampled irregularly beyond ``tolerance`` (relative).  An interval of a
    whole number ``k >= 2`` of sample intervals (:func:`whole_gaps`: rows dropped by the logger) is named as
    ``k - 1`` missing samples between two rows, with the fix (``[log] on_nan = "skip"``); with ``gaps`` it is
    accepted (the caller inserts the missing rows, :class:`Log`), and the sample time returned is the median
    interval's.

    Parameters
    ----------
    t : array_like
        The time axis in seconds.
    column, tolerance, header_lines
        The column as messages name it (quoted, e.g. ``'time_ms' ([log] t)``), the relative spread of the sample intervals allowed, the header
        lines of the text file it was read from (:func:`row_label`).
    file_time_scale : float
        The factor the file's clock was read with (``[log] time_scale``, seconds per clock unit); where it
        is not 1, the messages give the times in the file's unit too (the file was written in it).
    gaps : bool
        Accept whole-number gaps (dropped rows, read as dropped samples with ``[log] on_nan = "skip"``).
    in_memory : bool
        The axis of a :class:`Log` built from arrays: the fixes name its arguments (``time_tolerance=``,
        ``nan_columns=``), not the ``[log]`` keys that read a file.
    copies : callable, optional
        ``copies()``: per row, whether it equals the row above in every column (a row written twice), asked for only
        where stamps repeat: repeated stamps that are all copies are named so, with the file's lines to delete.
    """
    t = np.asarray(t, dtype=float)

    def raw(*x) -> str:
        # the times as the file holds them, for a clock read in another unit
        if file_time_scale == 1.0:
            return ""
        return " (" + " and ".join(f"{v / file_time_scale:.10g}" for v in x) + \
            f" in the file's clock unit, [log] time_scale = {file_time_scale:g})"

    if t.ndim != 1 or t.size < 3:
        raise LogError(f"column {column}: need at least 3 samples, got {t.size}")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogError(f"column {column}, {row_label(bad[0], header_lines)}: value {float(t[bad[0]])} is not finite; "
                       "remove or repair the row")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = bad[0] + 1
        repeats = int(np.count_nonzero(dt == 0))
        if repeats > max(1, dt.size // 100) and np.all(dt >= 0):
            # many equal stamps in order: the times were written with fewer digits than the sample interval needs
            raise LogError(
                f"column {column}, {row_label(i, header_lines)}: time {float(t[i]):.10g}{raw(float(t[i]))} repeats "
                f"the previous one, and {repeats} of {dt.size} intervals are 0: the time column's resolution is coarser "
                "than the sample interval (times rounded when written); write them with more digits, or rebuild the "
                "column as t0 + k h"
            )
        raise LogError(
            f"column {column}, {row_label(i, header_lines)}: time {float(t[i]):.10g} does not increase "
            f"(previous {float(t[i - 1]):.10g}){raw(float(t[i]), float(t[i - 1]))}; "
            + _backwards_fix(t, i, header_lines, file_time_scale, copies)
        )
    h = float(np.median(dt))
    dev = np.abs(dt - h) / h
    rows, ks = whole_gaps(t, tolerance, h)
    if gaps:
        dev[rows - 1] = 0.0
    bad = np.flatnonzero(dev > tolerance)
    if bad.size and bad[0] + 1 in set(rows.tolist()):
        i = bad[0] + 1
        skip = 'nan_columns=("position",) in the Log' if in_memory else '[log] on_nan = "skip"'
        k = int(ks[np.searchsorted(rows, i)])
        more = (f"; the log has {rows.size} such gaps, {int(np.sum(ks - 1))} missing samples in all"
                if rows.size > 1 else "")
        raise LogError(
            f"column {column}, {row_label(i, header_lines)}: sample interval {dt[i - 1]:.6g} s differs from the median "
            f"{h:.6g} s{raw(float(dt[i - 1]), h)}: it is {k} sample intervals, {k - 1} samples are missing between "
            f"{row_label(i - 1, header_lines)} (t = {float(t[i - 1]):.10g} s) and this row (t = {float(t[i]):.10g} s)"
            f"{more}. Rows dropped by the logger are read as dropped samples with {skip} (rows "
            "inserted at the missing times with the position NaN, bridged or skipped by the on-line methods and "
            "counted; docs/hardening.md); do not resample the log (interpolating a closed-loop record invents the "
            "samples)"
        )
    if bad.size:
        i = bad[0] + 1
        worst = float(dev.max())
        if worst < JITTER_HINT:
            key = "build the Log with time_tolerance=" if in_memory else "set [log] time_tolerance = "
            fix = (f"if the samples are uniform and only the stamps jitter (a clock read late, times stored as "
                   f"float32, a logger's time stamps), {key}{_round_up(1.5 * worst):g} (the "
                   f"largest deviation is {100 * worst:.3g} %), and the log is read on its mean step")
        else:
            fix = (f"the largest deviation is {100 * worst:.3g} %: check the logger (a decimated or event-triggered "
                   "log, a changed sample rate); servoid's methods read one sample time, and resampling a closed-loop "
                   "record invents its samples")
        raise LogError(
            f"column {column}, {row_label(i, header_lines)}: sample interval {dt[bad[0]]:.6g} s differs from the median "
            f"{h:.6g} s{raw(float(dt[bad[0]]), h)} by {100 * dev[bad[0]]:.3g} % (tolerance {100 * tolerance:g} %); "
            f"samples are missing or the clock jitters: {fix}"
        )
    if gaps and rows.size:
        return h
    return float((t[-1] - t[0]) / (t.size - 1))


def delayed(a, samples: int) -> np.ndarray:
    """``a`` delayed by ``samples`` (``out[k] = a[k - samples]``, the first value held before the start); a negative
    ``samples`` advances it (the last value held after the end)."""
    a = np.asarray(a, dtype=float)
    s = int(samples)
    if s == 0 or a.size == 0:
        return a.copy()
    if s > 0:
        return np.concatenate([np.full(min(s, a.size), a[0]), a[:max(a.size - s, 0)]])
    return np.concatenate([a[min(-s, a.size):], np.full(min(-s, a.size), a[-1])])


def _numbers(values, column: str) -> np.ndarray:
    """A column as float, else a LogError naming it: dates and durations (datetime64/timedelta64, e.g. a pandas
    DatetimeIndex, read as nanoseconds), complex numbers and booleans are not a log's numbers."""
    kind = getattr(getattr(values, "dtype", None), "kind", None) or np.asarray(values).dtype.kind
    if kind in "Mm":
        what = "dates and times (datetime64)" if kind == "M" else "durations (timedelta64)"
        fix = ("(t - t[0]) / np.timedelta64(1, 's'), or for a pandas DatetimeIndex (index - index[0]).total_seconds()"
               if kind == "M" else "t / np.timedelta64(1, 's'), or for pandas .total_seconds()")
        raise LogError(f"column {column} holds {what}, which would be read as nanoseconds; give the time in seconds: "
                       f"{fix}")
    if kind in "cb":
        raise LogError(f"column {column} holds {'complex numbers' if kind == 'c' else 'booleans'}; give real numbers")
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LogError(f"column {column} cannot be read as numbers ({exc}); give an array of numbers") from None


#: Rows of a log written to a CSV file at a time (:meth:`Log.to_csv`).
_CSV_BLOCK = 65536


@dataclass
class Log:
    """A sampled closed-loop record (all arrays of equal length N).

    Built from arrays in memory: ``Log(t=t, position=y, reference=r, input=u)``, ``t`` in seconds (uniformly
    sampled), each column one-dimensional and of real numbers (lists, ints and float32 are read as float64; dates,
    durations, complex numbers and booleans are refused); ``reference_velocity=rv`` where the logger has the
    column (a controller that feeds it forward needs it, ``controller.reference_velocity = true``).  Given by
    position, the columns are ``Log(t, position, reference, reference_velocity, input)``.  The columns are taken in
    the configuration's units as given: ``[log]``'s mapping and scales (``position_scale``, ``input_scale``,
    ``time_scale``) read files only, so encoder counts are multiplied by the step per count here.  Every column
    must be finite; ``nan_columns=("position",)`` reads NaN positions as dropped samples
    (what ``[log] on_nan = "skip"`` gives a file), and ``time_tolerance`` is the relative spread of the sample
    intervals allowed (``[log] time_tolerance``).  ``true_*`` columns are present only for simulated logs.  The
    checked columns are in :attr:`columns`, the sample time in ``sample_time``.
    """

    t: np.ndarray
    position: np.ndarray
    reference: np.ndarray
    reference_velocity: np.ndarray | None = None
    #: required: its default is only there for ``reference_velocity``'s (a log without it), and a Log without it
    #: is refused naming the column
    input: np.ndarray = None
    true_position: np.ndarray | None = None
    true_velocity: np.ndarray | None = None
    true_acceleration: np.ndarray | None = None
    additive_input: np.ndarray | None = None

    time_tolerance: float = DEFAULT_TIME_TOLERANCE
    #: columns in which NaN marks a dropped sample (``[log] on_nan = "skip"``); others must be finite
    nan_columns: tuple = ()
    #: header lines of the text file the log was read from (for "file line" in messages); None: no file
    header_lines: int | None = None
    #: the factor the file's clock was read with (``[log] time_scale``): ``t`` is in seconds, and the time axis's
    #: messages give the file's values too; 1: no file, or a clock in seconds
    file_time_scale: float = 1.0
    #: {field: the file's column} where ``[log]`` maps a field to a column of another name, for messages
    file_columns: dict | None = None
    #: samples by which ``input`` was delayed on reading (``[log] input_delay``): ``input`` is the plant's applied
    #: input, and the logged command (what the controller computed) is ``input`` advanced by it; 0: as logged
    input_delay: int = 0
    #: what reading filled in for dropped samples (:meth:`_fill_dropouts`), or None: nothing
    filled: dict | None = None
    #: (not a field) True for a log the simulator wrote (:meth:`from_simulation`): its clock is the simulation's
    simulated = False

    #: value by value (the columns element by element, NaN equal to NaN: a dropout in both), the options included
    __eq__ = value_eq

    def __post_init__(self):
        cols = self.nan_columns
        if isinstance(cols, str):
            # "position" in "position" held by accident, and "pos" or "x" read no dropout at all
            raise LogError(f"nan_columns = {cols!r}: give a tuple of column names, nan_columns=({cols!r},)")
        bad = [c for c in cols if c not in LOG_COLUMNS]
        if bad:
            raise LogError(f"nan_columns: {bad[0]!r} is not a column; the columns are {list(LOG_COLUMNS)} (dropped "
                           "encoder samples, NaN positions: nan_columns=(\"position\",))")
        self.nan_columns = tuple(cols)
        skip = "position" in self.nan_columns
        self._check_columns()
        self.sample_time = check_time(self.t, tolerance=self.time_tolerance, header_lines=self.header_lines,
                                      file_time_scale=self.file_time_scale, column=self._label("t"), gaps=skip,
                                      in_memory=self.in_memory, copies=self._copies)
        if skip:
            self._fill_dropouts()

    def _copies(self) -> np.ndarray:
        """Per row, whether every column equals the row above's (row 0: False)."""
        same = np.ones(len(self.t), dtype=bool)
        same[:1] = False
        for name in LOG_COLUMNS:
            col = getattr(self, name)
            if col is not None:
                col = np.asarray(col)
                same[1:] &= col[1:] == col[:-1]
        return same

    @property
    def in_memory(self) -> bool:
        """Built from arrays (no file read it, so ``[log]``'s mapping and scales were not applied): its messages
        name the Log's arguments and the columns' scaling, not ``[log]``'s keys."""
        return self.header_lines is None and self.file_columns is None

    def _fill_dropouts(self) -> None:
        """Dropped samples made whole, where NaN in ``position`` marks a dropout (``nan_columns``).

        A gap of a whole number ``k`` of sample intervals in the time column (:func:`whole_gaps`) gets ``k - 1``
        rows at the missing times, evenly spread, with the position NaN; in every row whose position is NaN
        (inserted or logged so), a NaN in the other columns is filled: the :data:`INTERPOLATED_COLUMNS` linearly
        between the neighbouring logged values, the :data:`HELD_COLUMNS` held from the last logged value (the
        first one before it).  What was done is in :attr:`filled` (``inserted``: the gaps, each ``{"row": the data
        row after it, "t_from", "t_to", "missing"}``; ``samples``: the rows inserted; ``columns``: {column: logged
        rows filled}), for the result's settings and warning; nothing done leaves it as it was.
        """
        rows, ks = whole_gaps(self.t, self.time_tolerance, self.sample_time)
        cols = {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in _OPTION_FIELDS and getattr(self, f.name) is not None}
        logged_nan = {k: int(np.count_nonzero(np.isnan(v) & np.isnan(self.position)))
                      for k, v in cols.items() if k != "position" and k != "t"}
        logged_nan = {k: v for k, v in logged_nan.items() if v}
        if not rows.size and not logged_nan:
            return
        t = self.t
        gaps = [{"row": int(i), "t_from": float(t[i - 1]), "t_to": float(t[i]), "missing": int(k - 1)}
                for i, k in zip(rows, ks)]
        if rows.size:
            # the old rows' places in the filled log, and the inserted times
            shift = np.zeros(t.size, dtype=int)
            shift[rows] = ks - 1
            place = np.arange(t.size) + np.cumsum(shift)
            n = int(place[-1]) + 1
            new_t = np.empty(n)
            new_t[place] = t
            fill = np.ones(n, dtype=bool)
            fill[place] = False
            for i, k in zip(rows, ks):
                step = (t[i] - t[i - 1]) / k
                new_t[place[i - 1] + 1:place[i]] = t[i - 1] + step * np.arange(1, k)
            for name, a in cols.items():
                if name == "t":
                    continue
                b = np.full(n, np.nan)
                b[place] = a
                cols[name] = b
            cols["t"] = new_t
        nan = np.isnan(cols["position"])
        for name, a in cols.items():
            miss = nan & np.isnan(a)
            if name in ("t", "position") or not miss.any():
                continue
            ok = np.flatnonzero(~np.isnan(a))
            if not ok.size:
                raise LogError(f"column {self._label(name)}: every value is NaN; give the column's values, or remove "
                               "it where it is optional")
            # filled in a copy: the column may be the caller's own array (a Log built in memory), left as given
            a = cols[name] = np.array(a, dtype=float)
            if name in HELD_COLUMNS:
                # the last logged value (the first one before it)
                last = np.maximum.accumulate(np.where(np.isnan(a), -1, np.arange(a.size)))
                a[miss] = a[np.where(last < 0, ok[0], last)][miss]
            else:
                a[miss] = np.interp(cols["t"][miss], cols["t"][ok], a[ok])
        for name, a in cols.items():
            setattr(self, name, a)
        self.filled = {"inserted": gaps, "samples": int(np.sum(ks - 1)) if rows.size else 0, "columns": logged_nan}
        if rows.size:
            self.sample_time = float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    def _label(self, name: str) -> str:
        """A field as messages name it: ``'t'``, or the file's column and the ``[log]`` key that maps it where
        they differ (``'time_ms' ([log] t)``)."""
        col = (self.file_columns or {}).get(name)
        return f"'{col}' ([log] {name})" if col and col != name else f"'{name}'"

    @classmethod
    def from_simulation(cls, **columns) -> "Log":
        """A log of columns that the simulator wrote, without the scans of a log read from outside.

        Its kernel writes every column on the grid ``t0 + k h`` and stops at the first non-finite state
        (:func:`servoid.simulation.kernels.closed_loop`), so the columns are finite, of one length and
        uniformly sampled by construction: only their shapes are checked.  Skipping the scans of
        :meth:`__post_init__` (finiteness of every column, the time axis's median step) saves about 15 ns per
        sample of ``simulate``.
        """
        log = cls.__new__(cls)
        for f in fields(cls):
            if f.name in REQUIRED_COLUMNS and f.name not in columns:
                raise TypeError(f"Log.from_simulation: column '{f.name}' is required")
            setattr(log, f.name, columns.pop(f.name, f.default))
        if columns:
            raise TypeError(f"Log.from_simulation: unknown columns {sorted(columns)}")
        n = log.t.shape[0]
        for f in fields(cls):
            v = getattr(log, f.name)
            if f.name not in _OPTION_FIELDS and v is not None and v.shape != (n,):
                raise LogError(f"column '{f.name}' has shape {v.shape}; the simulator's columns are ({n},)")
        if n < 3:
            raise LogError(f"column 't': need at least 3 samples, got {n}")
        log.sample_time = float((log.t[-1] - log.t[0]) / (n - 1))
        log.simulated = True
        return log

    def _check_columns(self) -> None:
        """Every column one-dimensional, of one length, and finite (NaN allowed in ``nan_columns``)."""
        n = None
        for f in fields(self):
            if f.name in _OPTION_FIELDS:
                continue
            v = getattr(self, f.name)
            if v is None:
                if f.name in REQUIRED_COLUMNS:
                    # given by position, Log(t, y, r, u) puts the input in the reference velocity's place
                    order = ("; given by position, the columns are Log(t, position, reference, reference_velocity, "
                             "input): give it by name, input=u" if f.name == "input" and self.in_memory
                             else "")
                    raise LogError(f"column {self._label(f.name)} is missing; the log needs {list(REQUIRED_COLUMNS)}"
                                   f"{order}")
                continue
            a = _numbers(v, self._label(f.name))
            if a.ndim != 1:
                raise LogError(f"column {self._label(f.name)} has shape {a.shape}; give a one-dimensional array")
            if n is None:
                n = a.size
            elif a.size != n:
                raise LogError(f"column {self._label(f.name)} has {a.size} samples but {self._label('t')} has {n}; all columns need the same length")
            allowed = np.zeros(a.shape, dtype=bool)
            if f.name in self.nan_columns:
                allowed = np.isnan(a)
            elif "position" in self.nan_columns and f.name != "t" and a.size == np.size(self.position):
                # a dropped sample: the row's other columns may be lost with it (filled by _fill_dropouts)
                allowed = np.isnan(a) & np.isnan(np.asarray(self.position, dtype=float))
            bad = np.flatnonzero(~np.isfinite(a) & ~allowed)
            if bad.size:
                if "position" in self.nan_columns:
                    fix = ("repair those samples; a row lost whole (every column but the time empty or NaN, the "
                           "position too) is a dropped sample, filled and counted (docs/hardening.md)")
                else:
                    skip = "nan_columns=(\"position\",) in the Log" if self.in_memory else "[log] on_nan = \"skip\""
                    fix = ("repair those samples; rows lost whole (NaN in every column but the time, or missing from "
                           f"the time column) are read as dropped samples with {skip} (docs/hardening.md)")
                if f.name == "t":
                    # a row of empty cells, its time lost too: the fix above offered the very row it refused
                    fix = ("the row's time is lost too, and the time column is not filled: delete the row (a row "
                           "missing from the time column is read as a dropped sample" +
                           ("" if "position" in self.nan_columns else f" with {skip}") + ") or write its time")
                if f.name == "position" and math.isnan(a[bad[0]]):
                    # a Log built in memory (no file) takes the setting as its argument
                    how = ("set [log] on_nan = \"skip\"" if not self.in_memory else
                           "build the Log with nan_columns=(\"position\",) (what [log] on_nan = \"skip\" gives a "
                           "file)")
                    fix = (f"for dropped encoder samples {how} (they are bridged or held and "
                           "skipped, counted; in those rows the other columns may be empty too, and rows missing from "
                           "the time column are read as such; docs/hardening.md), or repair those samples")
                elif f.name in OPTIONAL_USES:
                    fix = (f"the column is optional, read only by {OPTIONAL_USES[f.name]}: if the run does not need "
                           f"it, remove the column from the file; otherwise " + fix)
                    if f.name == "reference_velocity" and _at_jumps(self.reference, a, bad):
                        # a logger writes a step's velocity as the derivative it is: infinite
                        fix = ("the reference jumps at those rows (a step): its derivative is infinite there, but the "
                               "drive fed a finite velocity forward (a set-point generator's is 0 at a step): write "
                               "that value there; " + fix)
                raise LogError(
                    f"column {self._label(f.name)}, {row_label(bad[0], self.header_lines)}: value {float(a[bad[0]])} is not "
                    f"finite ({bad.size} such rows); {fix}"
                )
            setattr(self, f.name, a)

    def __len__(self) -> int:
        return self.t.size

    def __repr__(self) -> str:
        # a notebook's echo: the record's length, rate and columns, not eight columns of array text
        n = len(self)
        h = getattr(self, "sample_time", math.nan)
        drop = f", {self.dropouts} dropped" if "position" in self.nan_columns and self.dropouts else ""
        return (f"<Log: {n} samples{drop}, sample time {h:.6g} s ({1.0 / h:.6g} Hz), t = {float(self.t[0]):.6g} to "
                f"{float(self.t[-1]):.6g} s; columns {', '.join(self.columns)}; .columns holds the arrays>")

    @property
    def has_truth(self) -> bool:
        """True for a log with the true position and velocity (a simulation's)."""
        return self.true_position is not None and self.true_velocity is not None

    @property
    def columns(self) -> dict:
        """``{name: array}`` of the columns present (the options excluded), in :data:`LOG_COLUMNS`' order."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in _OPTION_FIELDS and getattr(self, f.name) is not None}

    @property
    def dropouts(self) -> int:
        """Number of NaN (dropped) position samples."""
        return int(np.count_nonzero(np.isnan(self.position)))

    def dropout_times(self, shown: int = 3) -> str:
        """Where the dropped (NaN) position samples are, for the messages of what needs a complete record: the first
        ``shown`` runs by their times, ``"at t = 0.1 to 0.119 s (20 samples) and t = 0.3 s (1 sample)"``; ``""``
        without dropouts."""
        nan = np.isnan(np.asarray(self.position, dtype=float))
        if not nan.any():
            return ""
        edges = np.flatnonzero(np.diff(np.r_[0, nan.astype(np.int8), 0]))
        runs = list(zip(edges[0::2], edges[1::2]))
        parts = [f"t = {self.t[a]:.6g}" + (f" to {self.t[b - 1]:.6g}" if b - a > 1 else "") +
                 f" s ({b - a} sample{'s' if b - a > 1 else ''})" for a, b in runs[:shown]]
        more = f", and {len(runs) - shown} more runs" if len(runs) > shown else ""
        return "at " + (", ".join(parts[:-1]) + " and " + parts[-1] if len(parts) > 1 else parts[0]) + more

    def filled_message(self) -> str | None:
        """What reading filled in for dropped samples (:attr:`filled`), for the result's warnings; None: nothing."""
        f = self.filled
        if not f:
            return None
        parts = []
        gaps = f.get("inserted") or []
        if gaps:
            where = "; ".join(f"{g['missing']} before {row_label(g['row'], self.header_lines)} (t = {g['t_from']:.6g} "
                              f"to {g['t_to']:.6g} s)" for g in gaps[:3])
            more = f"; and {len(gaps) - 3} more gaps" if len(gaps) > 3 else ""
            parts.append(f"{f['samples']} samples missing from the time column {self._label('t')} were inserted as "
                         f"dropped samples (the position NaN) in {len(gaps)} gap(s): {where}{more}")
        if f.get("columns"):
            parts.append("in the logged rows whose position is NaN, NaN was filled in " +
                         ", ".join(f"{self._label(k)} ({v} rows)" for k, v in f["columns"].items()))
        return ("log: " + "; ".join(parts) + ". In those samples the reference and reference velocity are "
                "interpolated linearly between the neighbouring logged values and the input held from the last logged "
                "one: the proposed family's estimation system runs its PD loop on the reference through the gap, rls "
                "and kalman's friction observer and filters read the input, the simulated twins replay the loop on "
                "the reference; the parameter updates read them only in the bridged samples (the first [faults] "
                "max_gap of a gap; the rest are skipped), and the controller check leaves those rows out "
                "(docs/hardening.md)")

    def reference_velocity_or_zeros(self, needed: bool) -> np.ndarray:
        """The ``reference_velocity`` column; zeros when it is absent and not ``needed``."""
        if self.reference_velocity is not None:
            return self.reference_velocity
        if needed:
            raise LogError(
                "column 'reference_velocity' is missing but the controller feeds the reference velocity forward "
                "(controller.reference_velocity = true): add the column, map it in [log], or set "
                "controller.reference_velocity = false if the machine's controller does not use it"
            )
        return np.zeros_like(self.t)

    def to_csv(self, path, *, overwrite: bool = True) -> Path:
        """Write the log as CSV (atomically: a temporary file renamed into place).

        The numbers are written with ``repr`` (the shortest text that reads back to the same double), in blocks of
        rows straight to the file: a 10^6-sample log took 13 s and 450 MB (one string of the whole file, then its
        bytes) when each number was converted on its own.
        """
        cols = self.columns
        data = np.column_stack(list(cols.values()))
        with atomic_path(path, overwrite=overwrite) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            csv.writer(fh, lineterminator="\n").writerow(cols.keys())
            for start in range(0, len(data), _CSV_BLOCK):
                fh.write("".join(",".join(map(repr, row)) + "\n" for row in data[start:start + _CSV_BLOCK].tolist()))
        return Path(path)
