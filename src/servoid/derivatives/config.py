"""``[identifier.differentiator]``: which derivative source the identifier uses, and its factory."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import ConfigError, ServoidError
import math

from ..validators import is_real, is_whole, positive_seconds
from .algebraic import STENCIL
from .registry import SOURCES, config_kinds

__all__ = ["DifferentiatorConfig", "DEFAULT_WINDOW", "nearest_window"]

#: The window (s) of a configuration that sets none, before it is fitted to the record's sample time
#: (:func:`nearest_window`).
DEFAULT_WINDOW = 0.4


def nearest_window(window: float, sample_time: float) -> float:
    """The window nearest ``window`` that every windowed source accepts at ``sample_time``: an even number of
    samples, ``2 h sample_time`` with ``h`` a whole number >= the algebraic estimators' 6 (so ``window /
    (2 sample_time)`` is whole, as the algebraic differentiator needs, and ``window / sample_time`` too, as the
    Jacobi one needs).  0.4 s stays 0.4 s at 1, 2.5 and 10 ms; at 3 ms it is 0.402 s, at 0.7 ms 0.4004 s."""
    return 2.0 * sample_time * max(STENCIL, int(round(window / (2.0 * sample_time))))


@dataclass(frozen=True)
class DifferentiatorConfig:
    """Where the identifier gets the plant's velocity and acceleration.

    ``kind``: ``"auto"`` (default: the method's own source: the proposed method runs on centred Jacobi
    derivatives corrected by a shadow estimation system, as ``proposed-corrected`` with this
    ``window``; every other method on the algebraic differentiator with this ``window``;
    ``docs/zoo.md``), ``"algebraic"`` (the paper's resetting estimators (53)-(56), ``window`` = kappa),
    ``"jacobi"`` (sliding-window Jacobi differentiator: ``window``, ``alpha``, ``beta``, ``N``,
    ``delay`` = ``"minimal"``, ``"zero"`` or seconds), ``"dirty"`` (``tau``), or ``"exact"``
    (the log's ``true_velocity`` and ``true_acceleration``, simulated logs only).  A delayed
    source is compared delay-consistently (its delay must be a whole number of samples); the dirty
    derivative, whose acceleration lags its velocity by another ``tau``, serves only the methods that read
    the velocity alone (:func:`servoid.assembly.source_use`).  ``window`` None (not given):
    :data:`DEFAULT_WINDOW` moved to the nearest window that fits the sample time (:meth:`window_for`).
    The kinds are those of :data:`servoid.derivatives.registry.SOURCES` that the identifier accepts.
    """

    kind: str = "auto"
    #: None (not given): :data:`DEFAULT_WINDOW` fitted to the sample time (:meth:`window_for`)
    window: float | None = None
    alpha: float = 2.0
    beta: float = 2.0
    N: int = 0
    delay: object = "zero"
    tau: float = 0.02

    def __post_init__(self):
        kinds = config_kinds()
        if self.kind not in kinds:
            raise ConfigError("identifier.differentiator.kind", self.kind, f"use one of {list(kinds)}")
        for k in ("window", "tau"):
            if k == "window" and self.window is None:
                continue
            object.__setattr__(self, k, positive_seconds(f"identifier.differentiator.{k}", getattr(self, k)))
        # the Jacobi keys are checked whatever the kind: a value that cannot be right was ignored under another kind
        # and, under "jacobi", refused at the run as "alpha = 'abc': ..." without the table's name
        for k in ("alpha", "beta"):
            v = getattr(self, k)
            if not is_real(v) or not (math.isfinite(v) and v > 1):
                raise ConfigError(f"identifier.differentiator.{k}", v, "give a number > 1 (the Jacobi weight's "
                                  "exponent; the acceleration kernel needs alpha, beta > 1, e.g. 2)")
            object.__setattr__(self, k, float(v))
        if not is_whole(self.N) or self.N < 0:
            raise ConfigError("identifier.differentiator.N", self.N, "give the Jacobi truncation order as a whole "
                              "number >= 0 (e.g. 0 or 1)")
        d = self.delay
        if isinstance(d, str):
            if d not in ("zero", "minimal"):
                raise ConfigError("identifier.differentiator.delay", d, "use \"zero\", \"minimal\" or a delay in "
                                  "seconds between 0 and window")
        elif not is_real(d) or not (math.isfinite(d) and d >= 0) or (self.window is not None and d > self.window):
            raise ConfigError("identifier.differentiator.delay", d, "use \"zero\", \"minimal\" or a delay in "
                              "seconds between 0 and window" + (f" = {self.window:g}" if self.window is not None else ""))

    def window_for(self, sample_time: float) -> float:
        """The window the source runs with at ``sample_time``: the given one as given (a window that does not fit
        the sample time is the source's error), or, when none is given, :data:`DEFAULT_WINDOW` moved to the
        nearest window that fits (:func:`nearest_window`)."""
        return nearest_window(DEFAULT_WINDOW, sample_time) if self.window is None else self.window

    def resolved(self, sample_time: float) -> "DifferentiatorConfig":
        """This configuration with the window it runs with at ``sample_time`` (for settings and reports)."""
        return dataclasses.replace(self, window=self.window_for(sample_time))

    def build(self, sample_time: float):
        """The on-line differentiator (None for ``exact``).

        A parameter the source refuses at this sample time (a window that is not a whole number of samples, a
        delay too long, ...) is a ConfigError naming ``identifier.differentiator.<key>``."""
        entry = SOURCES[self.kind]
        if entry.cls is None:
            return None
        fields = {f.name for f in dataclasses.fields(self)}
        params = {k: getattr(self, k) for k in entry.parameters if k in fields}
        if "window" in params:
            params["window"] = self.window_for(sample_time)
        try:
            return entry.cls(sample_time=sample_time, **params)
        except ConfigError:
            raise
        except ServoidError as exc:
            # the differentiators' messages read "<parameter> = <value>: <fix>"
            name, _, rest = str(exc).partition(" = ")
            if name not in params or ": " not in rest:
                raise
            raise ConfigError(f"identifier.differentiator.{name}", params[name], rest.partition(": ")[2]) from None
