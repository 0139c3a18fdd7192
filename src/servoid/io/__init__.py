"""Reading and writing logs, configurations and results."""

from .atomic import atomic_path, atomic_write_bytes, atomic_write_text
from .log import LOG_COLUMNS, REQUIRED_COLUMNS, Log, check_time, read_log_csv
from .readers import LogOptions, read_log

__all__ = [
    "Log", "LOG_COLUMNS", "REQUIRED_COLUMNS", "read_log_csv", "read_log", "LogOptions", "check_time",
    "atomic_path", "atomic_write_text", "atomic_write_bytes",
]
