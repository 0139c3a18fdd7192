"""The top-level Python API: configuration, simulation, identification, examples."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from .errors import ConfigError, ServoidError
from .identification import Identification, identify
from .io.config import Config, load_config
from .record import Log
from .simulation.closed_loop import simulate_closed_loop

__all__ = ["load_config", "simulate", "identify", "example_path", "examples", "Identification"]


def simulate(config: Config, *, rng: np.random.Generator | None = None) -> Log:
    """Simulate the configured closed loop; noise from ``rng`` or ``[sensor] seed``."""
    if config.reference is None:
        raise ConfigError("reference", None, "simulation needs a [reference] section")
    if config.plant.theta is None:
        raise ConfigError("plant.theta", None, "simulation needs the true parameter values theta = [...]")
    return simulate_closed_loop(config.plant, config.controller, config.reference, config.sensor,
                                config.simulation, rng=rng)


def examples() -> list[str]:
    """Names of the example configurations shipped with servoid."""
    root = resources.files("servoid") / "examples"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def example_path(name: str) -> Path:
    """Path of a shipped example configuration (``name`` without ``.toml``)."""
    name = name[:-5] if name.endswith(".toml") else name
    p = resources.files("servoid") / "examples" / f"{name}.toml"
    if not p.is_file():
        raise ServoidError(f"no example named {name!r}; available: {examples()}")
    return Path(str(p))
