"""Reading a closed-loop log from CSV.

The :class:`~servoid.record.Log` itself, its columns and the time-axis checks live in
:mod:`servoid.record` (the simulation writes logs too); they are re-exported here, so
``servoid.io.log.Log`` keeps working.
"""

from __future__ import annotations

import array
import codecs
import csv
import gzip
import itertools
import math
import re
import warnings
import zlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import LogError, closest
from ..validators import cell_float
from ..record import (
    DEFAULT_TIME_TOLERANCE,
    LOG_COLUMNS,
    OPTIONAL_COLUMNS,
    REQUIRED_COLUMNS,
    Log,
    check_time,
    row_label,
)

__all__ = ["Log", "LOG_COLUMNS", "REQUIRED_COLUMNS", "OPTIONAL_COLUMNS", "read_log_csv", "check_time", "DEFAULT_TIME_TOLERANCE",
           "row_label", "check_log_file", "named_log", "read_csv_columns", "column_guess", "mixed_axes"]


def check_log_file(path) -> Path:
    """``path`` as a :class:`~pathlib.Path`; :class:`LogError` when it is a directory or does not exist."""
    path = Path(path)
    if path.is_dir():
        raise LogError(f"log file {str(path)!r} is a directory; give the log file inside it (.csv, .parquet or .mat)")
    if not path.is_file():
        raise LogError(f"log file {str(path)!r} does not exist")
    return path


@contextmanager
def named_log(path):
    """Prefix ``log 'path': `` to a :class:`LogError` raised inside that does not name the file already.

    The checks of :class:`Log` (the time axis, NaN, lengths) know no file; a log read from one names it.
    """
    try:
        yield
    except LogError as exc:
        if repr(str(path)) in str(exc):
            raise
        raise LogError(f"log {str(path)!r}: {exc}") from None


def _blank(row: list) -> bool:
    """Whether a CSV row is a blank line (no cell, or one cell of white space)."""
    return len(row) == 0 or (len(row) == 1 and not row[0].strip())


def _empty(row: list) -> bool:
    """Whether a CSV row holds no value: a blank line, or only delimiters and white space (``;;;;``, the rows a
    spreadsheet writes below its data)."""
    return all(not cell.strip() for cell in row)


#: The line a spreadsheet writes above the header to declare the delimiter (``sep=;``).
_SEP_LINE = re.compile(r'"?sep=(.)"?')

#: A cell that holds a date (2026-12-24, 24.12.2026, 12/24/2026) or a time of day (10:00:00.001).
_CLOCK_TEXT = re.compile(r"\d{4}-\d{1,2}-\d{1,2}|\d{1,2}[./]\d{1,2}[./]\d{2,4}\s|\d{1,2}:\d{2}:\d{2}")

#: Cells that mark a missing value in a spreadsheet's or a database's export (lower case): named, not read.
_MISSING_MARKERS = ("#n/a", "n/a", "na", "#nv", "null", "none", "nil", "missing", "-", "--")

#: Separators a one-field header is checked for: a file separated by one of them read with another delimiter.
_SEPARATORS = {",": '","', ";": '";"', "\t": '"\\t"', "|": '"|"', " ": '" "'}


def _leading_comments(fh) -> tuple:
    """Skip the lines at the top of ``fh`` that start with ``#`` (a logger's banner); return their count and the
    first line that does not."""
    count = 0
    line = fh.readline()
    while line.lstrip().startswith("#"):
        count += 1
        line = fh.readline()
    return count, line


def read_csv_columns(path, columns: dict | None = None, *, delimiter: str = ",", skip_rows: int = 0,
                     decimal: str = ".", encoding: str = "utf-8") -> tuple:
    """The raw columns of a CSV log, mapped with ``columns`` ({log field: csv name}), unchecked and unscaled.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    columns : dict, optional
        {log field: column name in the file}; a field not named is read from the column of its own name.
    delimiter : str
        The one character between the fields (``[log] delimiter``); ``" "``: aligned columns, a run of spaces one
        delimiter (and the spaces before the first field and after the last none).
    skip_rows : int
        Rows after the header that are not data (a units row), skipped (``[log] skip_rows``).
    decimal : str
        The numbers' decimal mark, ``"."`` or ``","`` (``[log] decimal``).
    encoding : str
        The text encoding (``[log] encoding``); UTF-8 is read with or without a byte-order mark.

    Returns
    -------
    data : dict
        {log field: array} of the columns the file has (the required ones always).
    header_lines : int
        The lines before the first data row (comments, the header, the skipped rows), for
        :func:`~servoid.record.row_label`.

    Raises
    ------
    LogError
        For a missing file, a missing or duplicated column, a non-numeric cell, a row of the wrong length.
    """
    try:
        return _read_csv_columns(path, columns, delimiter, skip_rows, decimal, encoding, fast=True)
    except _RowByRow:
        # a file numpy's reader does not take whole (an empty cell, a blank line, a units row, a bad cell): read row
        # by row, which accepts what the format allows and names the row of what it does not
        return _read_csv_columns(path, columns, delimiter, skip_rows, decimal, encoding, fast=False)


class _RowByRow(Exception):
    """The fast reader's signal that the data rows need the row-by-row reader."""


def _fast_rows(fh, skip_rows: int, delimiter: str, comma: bool, width: int, usecols: list):
    """The ``usecols`` columns of the data rows of ``fh`` (after the header) parsed at once by numpy's C reader, a
    ``(rows, len(usecols))`` array.

    A 10^6-row, 8-column log took 4.3 s row by row in Python, 1.8 s so.  The other columns are not parsed (a
    logger's text column, a date, the empty field after a trailing delimiter), but every row must have ``width``
    fields.  Raises :class:`_RowByRow` for anything but plain rows (an empty cell or a bad one in a column read, a
    blank line before more data, a row of another length, a quoted delimiter, no row at all), which the row-by-row
    reader then accepts or names; blank lines at the end are skipped as there.
    """
    blank = False
    separators = width - 1
    spaced = delimiter == " "

    def lines():
        nonlocal blank
        for line in itertools.islice(fh, skip_rows, None):
            if not line.strip():
                blank = True
                continue
            if blank or (len(line.split()) != width if spaced else line.count(delimiter) != separators):
                raise _RowByRow
            if comma and "." in line:
                # a thousands separator, or a column not read that holds dots (a date): the row-by-row reader tells
                raise _RowByRow
            yield line.replace(",", ".") if comma else line

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # "input contained no data": the row-by-row reader names it
            rows = np.loadtxt(lines(), dtype=float, delimiter=None if spaced else delimiter, comments=None,
                              quotechar='"', ndmin=2, usecols=usecols, encoding=None)
    except ValueError:
        raise _RowByRow from None
    if rows.shape[0] == 0 or rows.shape[1] != len(usecols):
        raise _RowByRow
    return rows


def _read_csv_columns(path, columns, delimiter, skip_rows, decimal, encoding, fast):
    """:func:`read_csv_columns`; ``fast``: the data rows parsed by :func:`_fast_rows` (raising :class:`_RowByRow`
    where they need the row-by-row reader)."""
    path = check_log_file(path)
    mapping = {k: k for k in LOG_COLUMNS}
    if columns:
        unknown = sorted(set(columns) - set(LOG_COLUMNS))
        if unknown:
            raise LogError(f"[log] names unknown fields {unknown}; allowed: {list(LOG_COLUMNS)}")
        mapping.update(columns)
    if decimal not in (".", ","):
        raise LogError(f"log {str(path)!r}: decimal mark {decimal!r}; use '.' or ','")
    comma = decimal == ","
    if not is_text_encoding(encoding):
        raise LogError(f"log {str(path)!r}: encoding {encoding!r} is not a text encoding Python knows; give the file's "
                       "encoding with [log] encoding, e.g. \"utf-8\" (the default) or \"cp1252\"")
    sep_line = 0
    try:
        utf8 = codecs.lookup(encoding).name == "utf-8"
        with _open_text(path, "utf-8-sig" if utf8 else encoding) as fh:
            comments, first = _leading_comments(fh)
            # the line is matched without its line break only: "sep=\t" declares a tab, which strip() would remove
            declared = _SEP_LINE.fullmatch(first.rstrip("\r\n").strip(" ")) if first else None
            if declared:
                # a spreadsheet's "sep=;" line above the header declares the file's delimiter: read with it
                delimiter = declared.group(1)
                sep_line = 1
                first = fh.readline()
            lines = itertools.chain([first], fh) if first else iter(())
            if delimiter == " ":
                # aligned columns (MATLAB's save -ascii, a logger's fixed-width text): runs of spaces, and the spaces
                # before the first field and after the last, are one delimiter or none
                lines = (line.strip(" \r\n") for line in lines)
            reader = csv.reader(lines, delimiter=delimiter, skipinitialspace=delimiter == " ")
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                after = f" after {comments} comment line(s) starting with '#'" if comments else ""
                raise LogError(f"log file {str(path)!r} is empty{after}; it needs a header row with "
                               f"{list(REQUIRED_COLUMNS)}") from None
            if utf8 and any("\0" in h for h in header):
                # UTF-16 without a byte-order mark decodes as UTF-8, a NUL beside each character ("t\x00")
                utf16 = _utf16(_head_bytes(path))
                if utf16:
                    raise LogError(_utf16_message(path, utf16))
            if _empty(header):
                # a blank line where the header belongs: "column 't' is missing; header has []" named no cause
                line = comments + sep_line + 1
                rest = any(not _empty(row) for row in reader)
                what = ("holds only blank lines" + (f" after {comments} comment line(s) starting with '#'"
                                                    if comments else "")) if not rest else \
                    f"has a blank line {line} where the header belongs"
                fix = ("it needs a header row with " if not rest else "remove the blank line(s) above the header row "
                       "with ")
                raise LogError(f"log file {str(path)!r} {what}; {fix}{list(REQUIRED_COLUMNS)}")
            if all(_is_number(h) for h in header):
                # a file of numbers only: its first data row was read as the header ("column(s) ['0.0'] appear more
                # than once in the header" named no cause)
                raise LogError(f"log {str(path)!r}: the first line{' after the comments' if comments else ''} holds "
                               f"numbers only ({', '.join(header[:5])}{', ...' if len(header) > 5 else ''}): the file "
                               f"has no header row; {_comment_note(comments)}add one above the data naming its columns, e.g. "
                               f"{delimiter.join(REQUIRED_COLUMNS)} (or the names your [log] section maps)")
            # unnamed columns (a spreadsheet's trailing ";;;" on every line) are not read, and never the same column
            dups = sorted({h for h in header if h and header.count(h) > 1})
            if dups:
                raise LogError(f"log {str(path)!r}: column(s) {dups} appear more than once in the header; "
                               f"{_comment_note(comments)}rename or remove the copies")
            for field in REQUIRED_COLUMNS:
                if mapping[field] not in header:
                    _header_below(path, reader, header, [mapping[f] for f in REQUIRED_COLUMNS], comments + sep_line,
                                  delimiter)
                    fix = _separator_fix(header, delimiter) or column_guess(field, mapping[field], header) or (
                        f"{_comment_note(comments)}rename the column or map it in the config's [log] section, e.g. "
                        f"{field} = \"<your column>\"")
                    raise LogError(f"log {str(path)!r}: column '{mapping[field]}' (for '{field}') is missing; header "
                                   f"has {header}; {fix}")
            header_lines = comments + sep_line + 1 + skip_rows
            # the rows are parsed as they are read, into one array of doubles per column (a list of the rows' strings
            # took 13 times the columns' memory: 850 MB for a review's 10^6 rows)
            wanted = [(field, mapping[field], header.index(mapping[field])) for field in LOG_COLUMNS
                      if mapping[field] in header]
            width = len(header)
            if fast and not (comma and delimiter == ","):
                # (a decimal comma in a ','-separated file splits unquoted numbers: only the row-by-row reader
                # names that)
                rows = _fast_rows(fh, skip_rows, delimiter, comma, width, [j for _, _, j in wanted])
                return {field: rows[:, i].copy() for i, (field, _, _) in enumerate(wanted)}, header_lines
            values = {field: array.array("d") for field, _, _ in wanted}
            count = 0
            pending = []        # rows of empty cells, data rows only if a row with values follows (else the file's end)

            def take(row, i):
                if len(row) != width:
                    if _blank(row):
                        raise LogError(f"log {str(path)!r}, {row_label(i, header_lines)}: a blank line between data "
                                       "rows; remove it (blank lines are accepted only at the end of the file)")
                    both = ("; with [log] decimal = \",\" and a ',' delimiter, a number's decimal comma splits it "
                            "in two unless the cell is quoted (\"0,5\"): quote the numbers, or export the file with "
                            "a ';' delimiter ([log] delimiter = \";\")") if comma and delimiter == "," else ""
                    raise LogError(f"log {str(path)!r}, {row_label(i, header_lines)}: {len(row)} fields, header has "
                                   f"{width}; the row is truncated or has extra cells{both}")
                for field, name, j in wanted:
                    text = row[j]
                    if comma and "." in text:
                        # "12.345" (12345 with digit grouping) was read as 12.345, silently
                        raise LogError(f"log {str(path)!r}, column '{name}', {row_label(i, header_lines)}: {text!r} "
                                       "holds a '.', but [log] decimal = \",\" makes ',' the decimal mark: the '.' "
                                       "is a thousands separator (digit grouping), which servoid does not read; "
                                       "export the numbers without digit grouping, or, if '.' is the file's "
                                       "decimal mark, remove [log] decimal")
                    cell = text.replace(",", ".") if comma else text
                    try:
                        values[field].append(cell_float(cell) if cell.strip() else math.nan)
                    except ValueError:
                        if [h.strip() for h in row] == header:
                            raise LogError(f"log {str(path)!r}, {row_label(i, header_lines)}: the header again: the "
                                           "logger restarted, or two records are joined in one file; split the file "
                                           "at this row and identify each part") from None
                        units = (f"; if the row under the header holds units or descriptions, not data, skip it with "
                                 f"[log] skip_rows = {skip_rows + 1}") if i == 0 else ""
                        if _CLOCK_TEXT.search(text):
                            # a logger's date and time (2026-12-24 10:00:00.001) was offered skip_rows = 1 as the fix
                            units = ("; it is a date or a time of day, and a CSV's columns are read as numbers: write "
                                     "the time in seconds from the record's start (or in a unit [log] time_scale "
                                     "converts), or save the log as Parquet with a timestamp column, which is read "
                                     "in seconds")
                        if re.match(r"\s*np\.\w+\(", text):
                            units = ("; it is a numpy number's repr() (numpy 2 writes repr(x) so): write the log's "
                                     "numbers with str(x) or float(x)")
                        if text.strip().lower() in _MISSING_MARKERS:
                            # a spreadsheet's #N/A or a database's null: the cells servoid reads as missing were
                            # not named
                            units = ("; it marks a missing value: write it as an empty cell or NaN, which are read "
                                     "as missing (in the position, a dropout with [log] on_nan = \"skip\")" + units)
                        if "_" in text and re.fullmatch(r"\s*[-+]?[\d_.,]+([eE][-+]?[\d_]+)?\s*", text):
                            units = ("; an underscore is not a digit separator in a log (Python reads 1_0 as 10): "
                                     "write the number without it, or check the cell for a corrupted write")
                        if not comma and re.fullmatch(r"\s*[-+]?\d+,\d*([eE][-+]?\d+)?\s*", text):
                            units = ("; it is written with a decimal comma (a European spreadsheet's export): set "
                                     "[log] decimal = \",\"")
                        raise LogError(f"log {str(path)!r}, column '{name}', {row_label(i, header_lines)}: {text!r} is "
                                       f"not a number{units}") from None

            for row in itertools.islice(reader, skip_rows, None):
                if _empty(row):
                    pending.append(row)
                    continue
                for held in pending:
                    take(held, count)
                    count += 1
                pending.clear()
                take(row, count)
                count += 1
        # blank lines at the end, and rows of empty cells only (a spreadsheet's export writes ",,,," below its data),
        # are left in pending
    except UnicodeDecodeError as exc:
        raise LogError(_not_text(path, exc, encoding)) from None
    except csv.Error as exc:
        # Python 3.10's csv refuses a NUL ("line contains NUL") before the header is seen, where 3.11's reads it:
        # UTF-16 text without a byte-order mark is named there too
        utf16 = _utf16(_head_bytes(path)) if "NUL" in str(exc) else None
        if utf16:
            raise LogError(_utf16_message(path, utf16)) from None
        raise LogError(f"log file {str(path)!r} is not valid CSV: {exc}") from None
    except (gzip.BadGzipFile, EOFError, zlib.error) as exc:
        raise LogError(f"log file {str(path)!r} is not a readable gzip file ({exc}); decompress it, or check the "
                       "download") from None
    if not count:
        raise LogError(f"log {str(path)!r} has a header but no data rows" +
                       (f" after the {skip_rows} skipped by [log] skip_rows" if skip_rows else ""))
    data = {field: np.frombuffer(values[field], dtype=float).copy() for field in values}
    return data, header_lines


def is_text_encoding(encoding) -> bool:
    """Whether ``encoding`` names a text encoding :func:`open` reads (``"utf-8"``, ``"cp1252"``; not an unknown name
    nor a bytes-to-bytes or text-to-text codec such as ``"zlib"`` or ``"rot13"``)."""
    if not isinstance(encoding, str) or not encoding:
        return False
    try:
        info = codecs.lookup(encoding)
    except LookupError:
        return False
    return getattr(info, "_is_text_encoding", True)


def _gzipped(path) -> bool:
    """Whether ``path`` is a gzip-compressed text log (``log.csv.gz``)."""
    return Path(path).suffix.lower() == ".gz"


def _open_text(path, encoding: str):
    """``path`` opened as text for :mod:`csv` (``newline=""``), decompressed where it ends in ``.gz``."""
    if _gzipped(path):
        return gzip.open(path, "rt", newline="", encoding=encoding)
    return Path(path).open(newline="", encoding=encoding)


def _head_bytes(path) -> bytes:
    """The first MB of ``path``'s bytes (decompressed where it ends in ``.gz``)."""
    with (gzip.open(path, "rb") if _gzipped(path) else open(path, "rb")) as fh:
        return fh.read(1 << 20)


def _utf16(head: bytes) -> str | None:
    """The UTF-16 encoding of a text file's first bytes ``head`` (a spreadsheet's "Unicode Text" export): ``"utf-16"``
    after a byte-order mark, ``"utf-16-le"`` or ``"utf-16-be"`` for ASCII text with a NUL after or before each
    character; None for other bytes."""
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):
        return "utf-16"
    head = head[: len(head) // 2 * 2]
    if len(head) < 4:
        return None
    even, odd = head[0::2], head[1::2]
    for zeros, chars, name in ((odd, even, "utf-16-le"), (even, odd, "utf-16-be")):
        if zeros.count(0) >= 0.9 * len(zeros) and chars.count(0) <= 0.1 * len(chars):
            return name
    return None


def _utf16_message(path, encoding: str) -> str:
    return (f"log file {str(path)!r} is UTF-16 text (a spreadsheet's \"Unicode Text\" export, tabs between its "
            f"fields): set [log] encoding = \"{encoding}\" (and delimiter = \"\\t\" for tabs), or save it as "
            "\"CSV UTF-8\"")


def _not_text(path, exc: UnicodeDecodeError, encoding: str) -> str:
    """The message for a CSV file that does not decode: a text file in a legacy encoding (a spreadsheet's "CSV"
    export with a degree sign in its header) named with ``[log] encoding``, or a binary file."""
    head = _head_bytes(path)
    if head[:2] == b"\x1f\x8b":
        # a rotated log renamed without its .gz: it read "not UTF-8 text (byte 1); is it a binary file?"
        p = Path(path)
        return (f"log file {str(path)!r} is gzip-compressed: name it {p.name + '.gz'!r} (a .gz text log is read "
                "decompressed) or decompress it")
    utf16 = _utf16(head)
    if utf16:
        return _utf16_message(path, utf16)
    where, start = "beyond the file's first MB", None
    try:
        head.decode(encoding)       # exc.start counts in the decoder's chunk: found again in the file's bytes
    except UnicodeDecodeError as again:
        if again.start < len(head) - 4 or len(head) < (1 << 20):    # not a character cut at the MB
            start = again.start
            where = f"byte {start}"
    encoding = "UTF-8" if codecs.lookup(encoding).name == "utf-8" else encoding
    if b"\0" not in head and start is not None:
        line = head[:start].count(b"\n") + 1
        byte = head[start:start + 1]
        try:
            shown = byte.decode("cp1252")
        except UnicodeDecodeError:
            shown = None
        if shown is not None:
            return (f"log file {str(path)!r} is not {encoding} text ({where}, line {line}: 0x{byte.hex()}, "
                    f"{shown!r} in Windows-1252): it looks like text in a legacy encoding (a spreadsheet's \"CSV\" "
                    "export); set [log] encoding = \"cp1252\" (or the file's encoding), or save it as \"CSV UTF-8\"")
    return (f"log file {str(path)!r} is not {encoding} text ({where}); is it a binary file? Use .mat or .parquet for "
            "binary logs")


#: The lines below a first line that lacks the log's columns searched for the header (a logger's metadata above it).
HEADER_SEARCH_LINES = 200


def _header_below(path, reader, first: list, names: list, above: int, delimiter: str) -> None:
    """Raise :class:`LogError` where a line below the first one (read as the header, it lacks the log's columns)
    holds all the required column ``names``: a logger's metadata lines above the header (``Device,AX5000``), which
    were named as the header with the fix of a missing column or of a space delimiter.  ``above``: the file's lines
    before ``first`` (comments, a ``sep=`` line); ``delimiter`` joins ``first`` again for the message."""
    for row in itertools.islice(reader, HEADER_SEARCH_LINES):
        if all(name in [cell.strip() for cell in row] for name in names):
            line = above + reader.line_num
            count = reader.line_num - 1
            raise LogError(f"log {str(path)!r}: line {line} holds the header ({[c.strip() for c in row]}); the "
                           f"{count} line(s) above it, from line {above + 1} ({delimiter.join(first)!r}), are neither "
                           "the header nor comments (a logger's metadata): start each of them with '#' (lines "
                           "starting with '#' above the header are skipped as comments) or delete them")


def _separator_fix(header: list, delimiter: str) -> str | None:
    """The fix for a header read as one field that holds another separator: a file separated by it."""
    if len(header) == 1:
        for sep, toml in _SEPARATORS.items():
            if sep != delimiter and sep in header[0]:
                name = {"\t": "a tab", " ": "spaces"}.get(sep, f"'{sep}'")
                return (f"the header is one field, which contains {name}: the file looks separated by {name}; set "
                        f"[log] delimiter = {toml}")
    return None


def _is_number(cell: str) -> bool:
    """Whether a header cell reads as a number (``0.0``, ``-1e-3``, ``1,5``): a data row where a header belongs."""
    try:
        float(cell.replace(",", "."))
    except ValueError:
        return False
    return bool(cell)


def column_guess(field: str, name: str, available) -> str | None:
    """The fix for a column ``name`` (for the log field ``field``) missing from a file with the columns
    ``available``: the one that looks meant, in case (``Position``), with a unit after it (``position [mm]``,
    ``t (s)``) or misspelt, named with the ``[log]`` key that maps it; None where none is close."""
    available = [a for a in available if isinstance(a, str)]
    # a drive tool's multi-axis log (ActPos1, ActPos2, ...): the column is one per axis, and the one guess named one
    # axis's without a word of the others (axis 2's position beside axis 1's command was the likely result)
    stem = _axis_stem(name)
    axes = [a for a in available if stem and re.search(r"\d", a) and _axis_stem(a) == stem]
    if len(axes) >= 2:
        return (f"the file holds one such column per axis, {axes}: map the axis to identify in the config's [log] "
                f"section, e.g. {field} = {_toml_string(axes[0])}, with its reference and input columns of the same "
                "axis (one configuration identifies one axis: for another, a copy of it mapping that axis's columns)")
    unit = [a for a in available if re.split(r"[\s\[\(/]", a.strip(), maxsplit=1)[0].lower() == name.lower()]
    hint = unit[0] if len(unit) == 1 else None
    if hint is None:
        hint = closest(name, available)
    if hint is None:
        return None
    return (f"the file's column {hint!r} looks like it: map it in the config's [log] section, {field} = "
            f"{_toml_string(hint)}, or rename the column")


def _axis_stem(name: str) -> str:
    """A column's name without its unit and its numbers, in lower case: ``ActPos2 [counts]`` and ``ActPos`` are both
    ``actpos`` (the columns of one signal of several axes)."""
    return re.sub(r"[\d_\s.:-]+", "", re.split(r"[\s\[\(/]", name.strip(), maxsplit=1)[0]).lower()


def mixed_axes(columns: dict) -> str | None:
    """Where the loop's mapped columns (``position``, ``reference``, ``input``, ``reference_velocity``) each carry one
    number in their name and the numbers differ (``ActPos2`` beside ``Cmd1``: a configuration copied for another axis
    with one column left), a message naming them; else None."""
    named = {f: columns[f] for f in ("position", "reference", "reference_velocity", "input")
             if isinstance(columns.get(f), str)}
    numbers = {f: re.findall(r"\d+", re.split(r"[\s\[\(/]", name.strip(), maxsplit=1)[0]) for f, name in named.items()}
    if len(named) < 2 or any(len(n) != 1 for n in numbers.values()) or len({n[0] for n in numbers.values()}) < 2:
        return None
    listed = ", ".join(f"{f} {name!r}" for f, name in named.items())
    return (f"the [log] columns look like different axes' ({listed}): map one axis's position, reference and input "
            "(a drive tool's log of several joints)")


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string (for a fix to paste into a configuration)."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _comment_note(comments: int) -> str:
    """What was skipped before the header, where it was (a header that starts with '#' is skipped too)."""
    if not comments:
        return ""
    return (f"the {comments} line(s) above it that start with '#' were skipped as comments (a header must not "
            "start with '#'); ")


def read_log_csv(path, columns: dict | None = None, *, time_tolerance: float = DEFAULT_TIME_TOLERANCE,
                 nan_columns: tuple = (), delimiter: str = ",", skip_rows: int = 0) -> Log:
    """Read a CSV log, mapping its column names with ``columns`` ({log field: csv name}).

    Lines at the top that start with ``#`` (a logger's banner) are skipped, then the header row is read;
    ``skip_rows`` rows after it (a units row) are skipped too.  A UTF-8 byte-order mark before the first line and
    blank lines at the end of the file (as editors and spreadsheets write them), and rows of empty cells only there
    (``,,,,``), are accepted; a blank line
    between data rows is an error.  The columns are read unscaled (:func:`servoid.io.readers.read_log` applies
    ``[log]``'s scales).

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    columns : dict, optional
        {log field: column name in the file}.
    time_tolerance : float
        Allowed relative spread of the sample intervals.
    nan_columns : tuple
        Columns in which NaN marks a dropped sample.
    delimiter : str
        The character between the fields (default ``","``).
    skip_rows : int
        Rows after the header that are not data.

    Raises
    ------
    LogError
        For a missing file, a missing or duplicated column, a non-numeric cell, a row of the wrong length, NaN,
        or a bad time axis.
    """
    path = check_log_file(path)
    data, header_lines = read_csv_columns(path, columns, delimiter=delimiter, skip_rows=skip_rows)
    data.setdefault("reference_velocity", None)
    with named_log(path):
        return Log(**data, time_tolerance=time_tolerance, nan_columns=nan_columns, header_lines=header_lines)
