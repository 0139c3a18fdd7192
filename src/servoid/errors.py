"""Exceptions raised by servoid.

Every error servoid raises for bad input derives from :class:`ServoidError` and
says which field was wrong, the value it had and how to fix it.
"""

from __future__ import annotations

__all__ = ["ServoidError", "ConfigError", "LogError", "TermError"]


class ServoidError(ValueError):
    """Base class of all input errors raised by servoid."""


class ConfigError(ServoidError):
    """A configuration key is unknown, missing or has a value that cannot be right."""

    def __init__(self, key: str, value: object, fix: str):
        self.key, self.value, self.fix = key, value, fix
        super().__init__(f"config: {key} = {value!r}: {fix}")

    def __reduce__(self):
        # picklable, so that an error raised in a worker process reaches the caller
        return (type(self), (self.key, self.value, self.fix))


class TermError(ServoidError):
    """A regressor term does not follow the term grammar."""


class LogError(ServoidError):
    """A recorded log is malformed (missing columns, NaN, bad time axis, ...)."""
