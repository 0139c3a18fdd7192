"""Result tables; kept here for compatibility (they live in :mod:`servoid.tables`)."""

from ..tables import Table, fmt, md_cell

__all__ = ["Table", "fmt", "md_cell"]
