"""Result tables: one object, written as Markdown, CSV, JSON and terminal text."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

from .atomic import json_text

__all__ = ["Table", "fmt", "md_cell"]


def fmt(v, digits: int = 4) -> str:
    """Numbers with ``digits`` significant digits; NaN as a dash; strings unchanged."""
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    return f"{v:.{digits}g}"


def md_cell(text) -> str:
    """One Markdown table cell: ``|`` escaped as ``\\|`` and line breaks folded, so the cell stays one cell."""
    return str(text).replace("|", "\\|").replace("\r", " ").replace("\n", " ")


@dataclass
class Table:
    key: str
    title: str
    columns: list
    rows: list
    note: str = ""

    def __repr__(self) -> str:
        # a notebook's echo: which table, its size and how to read it, not every row's cells (the differentiator
        # benchmark's, run_benchmark(), echoed 6103 characters of nested lists)
        n, m = len(self.rows), len(self.columns)
        head = ", ".join(map(str, self.columns[:4])) + (", ..." if m > 4 else "")
        return (f"<Table {self.key}: {self.title}; {n} row{'' if n == 1 else 's'} x {m} column{'' if m == 1 else 's'} "
                f"({head}); .to_text() shows it>")

    def _cells(self):
        return [[fmt(c) for c in r] for r in self.rows]

    def to_markdown(self) -> str:
        head = "| " + " | ".join(md_cell(c) for c in self.columns) + " |"
        sep = "|" + "|".join("---" for _ in self.columns) + "|"
        body = ["| " + " | ".join(md_cell(c) for c in r) + " |" for r in self._cells()]
        text = [f"**{self.title}**", "", head, sep, *body]
        if self.note:
            text += ["", self.note]
        return "\n".join(text)

    def to_text(self) -> str:
        cells = [list(map(str, self.columns))] + self._cells()
        widths = [max(len(r[i]) for r in cells) for i in range(len(self.columns))]
        lines = [self.title, "-" * len(self.title)]
        for j, r in enumerate(cells):
            lines.append("  ".join(c.rjust(w) if j and i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))))
        return "\n".join(lines)

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([("" if (isinstance(c, float) and math.isnan(c)) else c) for c in r])
        return buf.getvalue()

    def to_json(self) -> str:
        """The table as JSON; a cell that is not finite (NaN, inf) is ``null`` (:func:`servoid.atomic.json_text`)."""
        return json_text({"title": self.title, "columns": self.columns, "note": self.note, "rows": self.rows},
                         indent=1, newline=True)
