"""``[identifier.differentiator]``: which derivative source the identifier uses, and its factory."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import ConfigError
from ..validators import positive_seconds
from .registry import SOURCES, config_kinds

__all__ = ["DifferentiatorConfig"]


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
    source is compared delay-consistently (its delay must be a whole number of samples).
    The kinds are those of :data:`servoid.derivatives.registry.SOURCES` that the identifier accepts.
    """

    kind: str = "auto"
    window: float = 0.4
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
            object.__setattr__(self, k, positive_seconds(f"identifier.differentiator.{k}", getattr(self, k)))

    def build(self, sample_time: float):
        """The on-line differentiator (None for ``exact``)."""
        entry = SOURCES[self.kind]
        if entry.cls is None:
            return None
        fields = {f.name for f in dataclasses.fields(self)}
        params = {k: getattr(self, k) for k in entry.parameters if k in fields}
        return entry.cls(sample_time=sample_time, **params)
