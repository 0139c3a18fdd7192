"""The wire format of the live path (``docs/live.md``): samples in datagrams and CSV lines.

A sample is ``(seq, t, position, input, reference, reference_velocity)``: a sequence number
(an unsigned integer that grows by one per sample), the machine's time in seconds and the
four signals of a log (:mod:`servoid.record`).  Three encodings:

* **binary** (compact, little-endian): the 4-byte magic ``b"SVL1"`` followed by one or more
  48-byte records ``<Q d d d d d`` (seq, t, position, input, reference, reference_velocity); a datagram whose
  records read as a machine's only byte-swapped is refused as big-endian (network byte order);
* **JSON** (UTF-8): one object ``{"seq": 7, "t": 0.007, "position": ..., "input": ...,
  "reference": ..., "reference_velocity": ...}``, a list of such objects, or
  ``{"samples": [...]}``; ``reference_velocity`` may be omitted (0); NUL bytes after it (a C string sent with its
  terminator, or its whole buffer) are ignored;
* **CSV lines** (``servoid live --listen -``): ``seq,t,position,input,reference[,reference_velocity]``, an empty
  (or ``null``) position a lost one;
  blank lines and lines starting with ``#`` are skipped; the first other line, when it does not
  start with a digit, is a header (quoted or not) that names the columns, in any order
  (:func:`csv_columns`): the lines are then read by those names, and a header with another name
  is refused.

``position`` may be NaN (the machine's own dropout, bridged or skipped by the fault guard);
every other field must be finite, and a JSON sample has exactly these keys (``reference_velocity``
may be left out; ``position`` may be null).  Anything else is malformed: :func:`decode` raises
:class:`WireError` (whatever went wrong in decoding, deeply nested JSON included), which the
receiver counts and otherwise ignores.  :func:`decode_samples` keeps the good samples of a
datagram with some bad ones and says why each bad one was rejected (the receiver counts each as
malformed).
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..atomic import json_text
from ..errors import ServoidError

__all__ = ["MAGIC", "RECORD", "RECORD_SIZE", "FIELDS", "WireError", "encode_binary", "encode_json", "encode_csv",
           "decode", "decode_samples", "decode_csv_line", "csv_columns", "max_samples_per_datagram"]

#: First four bytes of a binary datagram.
MAGIC = b"SVL1"
#: One binary record, little-endian.
RECORD = np.dtype([("seq", "<u8"), ("t", "<f8"), ("position", "<f8"), ("input", "<f8"), ("reference", "<f8"),
                   ("reference_velocity", "<f8")])
RECORD_SIZE = RECORD.itemsize
#: The fields of a sample, in record order.
FIELDS = RECORD.names
#: Largest UDP payload over IPv4.
_MAX_PAYLOAD = 65507


class WireError(ServoidError):
    """A datagram or line that is not a sample (counted as malformed by the receiver)."""


def max_samples_per_datagram() -> int:
    """How many binary records fit in one UDP datagram."""
    return (_MAX_PAYLOAD - len(MAGIC)) // RECORD_SIZE


def encode_binary(seq, t, position, input, reference, reference_velocity) -> bytes:
    """One binary datagram of the samples given as equal-length arrays."""
    rec = np.empty(np.size(seq), dtype=RECORD)
    rec["seq"], rec["t"], rec["position"] = seq, t, position
    rec["input"], rec["reference"], rec["reference_velocity"] = input, reference, reference_velocity
    return MAGIC + rec.tobytes()


def encode_json(seq, t, position, input, reference, reference_velocity) -> bytes:
    """One JSON datagram (a list of objects) of the samples given as equal-length arrays."""
    rows = [{"seq": int(s), "t": float(a), "position": float(x), "input": float(u), "reference": float(r),
             "reference_velocity": float(v)}
            for s, a, x, u, r, v in zip(np.atleast_1d(seq), np.atleast_1d(t), np.atleast_1d(position),
                                        np.atleast_1d(input), np.atleast_1d(reference),
                                        np.atleast_1d(reference_velocity))]
    return json_text(rows).encode("utf-8")        # a lost position (NaN) is null


def encode_csv(seq, t, position, input, reference, reference_velocity) -> str:
    """CSV lines (with a trailing newline) of the samples given as equal-length arrays."""
    return "".join(f"{int(s)},{float(a)!r},{float(x)!r},{float(u)!r},{float(r)!r},{float(v)!r}\n"
                   for s, a, x, u, r, v in zip(np.atleast_1d(seq), np.atleast_1d(t), np.atleast_1d(position),
                                               np.atleast_1d(input), np.atleast_1d(reference),
                                               np.atleast_1d(reference_velocity)))


def _check(rec: np.ndarray) -> np.ndarray:
    good, reasons = _screen(rec)
    if reasons:
        raise WireError(reasons[0])
    return rec


def _screen(rec: np.ndarray) -> tuple:
    """``(good, reasons)``: which records have every field but position finite (and position not infinite), and
    why each other one is rejected."""
    good = np.isfinite(rec["t"]) & np.isfinite(rec["input"]) & np.isfinite(rec["reference"]) \
        & np.isfinite(rec["reference_velocity"]) & ~np.isinf(rec["position"])
    reasons = []
    for i in np.flatnonzero(~good).tolist():
        for name in ("t", "input", "reference", "reference_velocity"):
            if not math.isfinite(rec[name][i]):
                reasons.append(f"field {name!r} of sample seq {int(rec['seq'][i])} is {float(rec[name][i])}; every "
                               "field but position must be finite")
                break
        else:
            reasons.append(f"field 'position' of sample seq {int(rec['seq'][i])} is infinite; send NaN (JSON: null) "
                           "for a missing position")
    return good, reasons


#: What a JSON sample's keys must be, for the messages.
_KEYS = f"the fields are {', '.join(FIELDS)} (reference_velocity may be left out, position may be null)"


def _from_object(row, i: int, rec: np.ndarray, k: int) -> None:
    """JSON sample ``i`` of a datagram into ``rec[k]``; :class:`WireError` naming the field, the value and the fix."""
    if not isinstance(row, dict):
        raise WireError(f"sample {i} is {type(row).__name__}, not an object")
    seq = row.get("seq")
    ok_seq = not isinstance(seq, bool) and isinstance(seq, int) and 0 <= seq < 2 ** 64
    which = f"sample seq {seq}" if ok_seq else f"sample {i} of the datagram"
    unknown = [key for key in row if key not in FIELDS]
    missing = [name for name in FIELDS[:5] if name not in row]
    if missing:
        guess = f" (unknown key {unknown[0]!r}: misspelt?)" if unknown else ""
        raise WireError(f"missing field {missing[0]!r} in {which}{guess}; {_KEYS}")
    if unknown:
        raise WireError(f"unknown key {unknown[0]!r} in {which}; {_KEYS}")
    if not ok_seq:
        raise WireError(f"field 'seq' = {seq!r} in {which}: give a whole number from 0 to 2^64 - 1")
    rec["seq"][k] = seq
    for name in FIELDS[1:]:
        v = row.get(name, 0.0)
        if v is None and name == "position":
            v = math.nan
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise WireError(f"field {name!r} = {v!r} in {which}: give a number")
        try:
            rec[name][k] = v
        except OverflowError:
            raise WireError(f"field {name!r} = {v!r} in {which}: beyond a float64") from None


def _from_objects(rows) -> tuple:
    """``(records, reasons)``: the good JSON samples of ``rows`` and why each other one was rejected."""
    rec = np.empty(len(rows), dtype=RECORD)
    reasons = []
    k = 0
    for i, row in enumerate(rows):
        try:
            _from_object(row, i, rec, k)
        except WireError as exc:
            reasons.append(str(exc))
            continue
        k += 1
    return rec[:k], reasons


#: A sequence number at least this large reads as a counter that never ran that far (2^48 samples are 9 years at 1 MHz).
_SEQ_PLAUSIBLE = 1 << 48


def _plausible(seq, t) -> np.ndarray:
    """Whether each ``(seq, t)`` reads as a machine's (a counter below 2^48, a finite t within 10^12 s)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return (seq < _SEQ_PLAUSIBLE) & np.isfinite(t) & (np.abs(t) < 1e12) & ((t == 0) | (np.abs(t) > 1e-200))


def _big_endian(rec: np.ndarray) -> bool:
    """Whether binary records were written in big-endian byte order: every sequence number is one no counter reached
    (2^48 or more), and byte-swapped every record reads as a machine's sample (before, such a sender's samples were
    "strays" and NaN fields, and nothing named the byte order)."""
    seq, t = rec["seq"], rec["t"]
    return bool((seq >= _SEQ_PLAUSIBLE).all() and _plausible(seq.byteswap(), t.byteswap()).all())


def decode(data: bytes) -> np.ndarray:
    """The samples of one datagram as a structured array of :data:`RECORD`; :class:`WireError` if malformed
    (any of its samples).

    No other exception leaves: whatever decoding a hostile datagram raises (a RecursionError of JSON nested
    thousands deep, a MemoryError, ...) is a :class:`WireError` naming it.
    """
    rec, reasons = decode_samples(data)
    if reasons:
        raise WireError(reasons[0])
    return rec


def decode_samples(data: bytes) -> tuple:
    """``(records, reasons)``: the good samples of one datagram (a :data:`RECORD` array, perhaps empty) and why
    each of its other samples was rejected; :class:`WireError` for a datagram that is not samples at all."""
    try:
        rec, reasons = _decode(data)
    except WireError:
        raise
    except Exception as exc:                    # RecursionError, MemoryError (not a BaseException) included
        raise WireError(f"datagram of {len(data)} bytes cannot be decoded ({type(exc).__name__}: {str(exc)[:120]})") from None
    good, bad = _screen(rec)
    return (rec if not bad else rec[good]), reasons + bad


def _decode(data: bytes) -> tuple:
    if data[:4] == MAGIC:
        n, rest = divmod(len(data) - len(MAGIC), RECORD_SIZE)
        if n == 0 or rest:
            raise WireError(f"binary datagram of {len(data)} bytes: expected 4 + 48 n bytes (n >= 1)")
        rec = np.frombuffer(data, dtype=RECORD, offset=len(MAGIC))
        if _big_endian(rec):
            raise WireError(f"binary records in big-endian (network) byte order: byte-swapped they read seq "
                            f"{int(rec['seq'][0].byteswap())}, t {float(rec['t'][0].byteswap())!r}; send them "
                            "little-endian, <Q d d d d d (no htobe64)")
        return rec, []
    # a C sender's string sent with its terminator (sendto(s, buf, strlen(buf) + 1, ...)) or its whole buffer: before,
    # every such datagram was malformed, "Extra data: line 1 column 72 (char 71)"
    text = data.rstrip(b"\0")
    try:
        obj = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise WireError(f"datagram of {len(data)} bytes is neither binary ({MAGIC!r}...) nor JSON: {exc}") from None
    if isinstance(obj, dict):
        obj = obj["samples"] if "samples" in obj else [obj]
    if not isinstance(obj, list) or not obj:
        raise WireError("JSON datagram: expected an object, a non-empty list of objects or {\"samples\": [...]}")
    return _from_objects(obj)


def csv_columns(header: str) -> tuple:
    """The field of each column named by a CSV header line (names quoted or not, any order, any case).

    Every field of :data:`FIELDS` must be named once, ``reference_velocity`` optional (0); a
    :class:`~servoid.errors.ServoidError` names an unknown, repeated or missing column and the names.
    """
    names = [p.strip().strip('"\'').strip().lower() for p in header.strip().lstrip("\ufeff").split(",")]
    expected = (f"the columns are named {', '.join(FIELDS[:5])}[, {FIELDS[5]}], in any order (without a header "
                "line: in that order)")
    where = f"CSV header {header.strip()[:100]!r} on standard input"
    for name in names:
        if name not in FIELDS:
            raise ServoidError(f"{where}: unknown column {name!r}; {expected}")
        if names.count(name) > 1:
            raise ServoidError(f"{where}: column {name!r} named twice; {expected}")
    missing = [f for f in FIELDS[:5] if f not in names]
    if missing:
        raise ServoidError(f"{where}: no column {missing[0]!r}; {expected}")
    return tuple(names)


def decode_csv_line(line: str, columns: tuple | None = None) -> np.ndarray | None:
    """One CSV line as a one-record array; ``None`` for a blank line or a ``#`` comment; :class:`WireError` if malformed.

    ``columns``: the fields in the line's order (from the header, :func:`csv_columns`); default the order of
    :data:`FIELDS`, ``reference_velocity`` optional.
    """
    line = line.strip()
    if not line or line.startswith("#"):
        return None
    parts = line.split(",")
    if columns is None:
        if len(parts) not in (5, 6):
            raise WireError(f"CSV line {line[:60]!r}: expected seq,t,position,input,reference[,reference_velocity]")
        columns = FIELDS[:len(parts)]
    elif len(parts) != len(columns):
        raise WireError(f"CSV line {line[:60]!r}: expected {len(columns)} values, {','.join(columns)} (the header's "
                        "columns)")
    rec = np.empty(1, dtype=RECORD)
    values = {k: v.strip() for k, v in zip(columns, parts)}
    try:
        seq = int(values["seq"])
    except ValueError:
        raise WireError(f"CSV line {line[:60]!r}: field 'seq' = {values['seq']!r}: give a whole number from 0 to "
                        "2^64 - 1") from None
    if not 0 <= seq < 2 ** 64:
        raise WireError(f"CSV line {line[:60]!r}: field 'seq' = {seq}: the sequence number must be from 0 to 2^64 - 1")
    rec["seq"] = seq
    for name in FIELDS[1:]:
        text = values.get(name, "0")
        if name == "position" and text in ("", "null", "NULL"):
            # the machine's own lost position, as a logger writes it (an empty cell, as [log] on_nan = "skip" reads
            # it): before, the whole line was malformed and its time, input and reference were lost with it
            text = "nan"
        try:
            rec[name] = float(text)
        except ValueError:
            raise WireError(f"CSV line {line[:60]!r}: field {name!r} = {text!r}: give a number"
                            + (" (an empty cell only for a lost position)" if not text else "")) from None
    return _check(rec)
