"""Atomic file writes; kept here for compatibility (the functions live in :mod:`servoid.atomic`)."""

from ..atomic import atomic_path, atomic_write_bytes, atomic_write_json, atomic_write_text, check_output, check_output_dir

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_bytes", "atomic_write_json", "check_output",
           "check_output_dir"]
