"""The whole configuration as data: :class:`Config` and the identifier's :class:`IdentifierConfig`.

Each section's own dataclass lives beside its concept (the plant in :mod:`servoid.models`,
the controller in :mod:`servoid.control`, the derivative source in :mod:`servoid.derivatives`,
the methods' gains in :mod:`servoid.estimators`, ...); :mod:`servoid.io.config` reads a TOML
file into them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .control.pd import PDConfig
from .control.reference import Reference
from .derivatives.config import DifferentiatorConfig
from .estimators.change import ChangeConfig
from .errors import ConfigError
from .faults import FaultConfig
from .models.physical import PhysicalMap
from .models.plant import Plant
from .sensing.encoder import SensorConfig
from .simulation.closed_loop import SimulationConfig

__all__ = ["Config", "IdentifierConfig", "UNCERTAINTY", "check_config"]


#: How ``[identifier] uncertainty`` estimates the std of the estimates.
UNCERTAINTY = ("auto", "twins", "sandwich", "none")

@dataclass(frozen=True)
class IdentifierConfig:
    """``[identifier]``: method, initial estimates, derivative source and per-method gains."""

    method: str = "proposed"
    theta0: tuple | None = None
    initial_state: tuple | None = None
    differentiator: DifferentiatorConfig = field(default_factory=DifferentiatorConfig)
    gains: dict = field(default_factory=dict)
    #: Accuracy the user needs, percent of each value: a wider 95 % interval is a warning.
    tolerance: float = 1.0
    #: How the std is estimated: "auto" (= "twins": simulated twins, plus the sandwich for the regression methods),
    #: "twins", "sandwich" or "none" (``servoid.assessment``, ``docs/uncertainty.md``).
    uncertainty: str = "auto"
    #: Simulated twins of the record for ``uncertainty = "twins"``.
    twins: int = 3
    #: ``[identifier.change]``: abrupt-change detection with directional forgetting (off by default).
    change: ChangeConfig = field(default_factory=ChangeConfig)
    #: The proposed method's weights where the configuration gives none: "auto" (chosen on simulated twins of the
    #: record, :mod:`servoid.weight_choice`) or "rule" (the rule's, as on-line use runs them).
    weights: str = "auto"


@dataclass(frozen=True)
class Config:
    """A whole configuration.  ``raw`` is the parsed TOML (for provenance in outputs).

    ``raw`` is the tables as read: :func:`dataclasses.replace` on a ``Config`` (or on one of its sections) builds
    a validated configuration but keeps ``raw`` as it was, and what reads the tables again sees the configuration
    before the change: a checkpoint's fingerprint, ``servoid tune``, a sweep's trials and the ``config`` that
    :func:`servoid.export.to_json_dict` records.  To change a configuration for those, change the tables and read
    them again: ``servoid.load_config({**cfg.raw, "controller": {**cfg.raw["controller"], "kp": 8.0}})``.
    """

    plant: Plant
    controller: PDConfig
    reference: Reference | None
    sensor: SensorConfig
    simulation: SimulationConfig
    identifier: IdentifierConfig
    #: how the log is read (:class:`servoid.io.readers.LogOptions`: reading options belong to io)
    log: "LogOptions"  # noqa: F821
    raw: dict
    source: str = "<memory>"
    physical: PhysicalMap | None = None
    faults: "FaultConfig | None" = None

    def truth_at(self, t: float) -> tuple | None:
        """The true parameters at time ``t`` of a simulated record: ``[simulation] change_theta`` from
        ``change_time`` on, ``[plant] theta`` before (None when the plant's values are unknown)."""
        sim = self.simulation
        if sim.change_theta is not None and t >= sim.change_time:
            return tuple(sim.change_theta)
        return None if self.plant.theta is None else tuple(self.plant.theta)

    def theta0(self) -> tuple:
        """Initial estimates: ``[identifier] theta0``, or 50 % of the true values."""
        if self.identifier.theta0 is not None:
            return self.identifier.theta0
        if self.plant.theta is not None:
            return tuple(0.5 * v for v in self.plant.theta)
        names = list(self.plant.parameters)
        raise ConfigError("identifier.theta0", None, f"give initial estimates theta0 = [...], {len(names)} values, one "
                          f"per parameter {names} in [plant] parameters' order (no true values to start from)")


def check_config(config, function: str) -> Config:
    """``config`` itself when it is a :class:`Config`, else a TypeError naming ``function``'s ``config`` argument,
    what was given and the fix (a path, a TOML text or a dict of tables goes through ``servoid.load_config``; a
    :class:`~servoid.record.Log` there is the arguments swapped)."""
    if isinstance(config, Config):
        return config
    kind = type(config).__name__
    if kind == "Log":
        fix = f"the arguments are {function}(log, config, ...)"
    elif isinstance(config, (str, dict)) or hasattr(config, "__fspath__"):
        fix = "read it first: config = servoid.load_config(...) (a file's path, a TOML text or a dict of tables)"
    else:
        fix = "build one with servoid.load_config(path, TOML text or dict of tables)"
    raise TypeError(f"{function}: config must be a servoid Config, got {kind}; {fix}")
