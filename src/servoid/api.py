"""The top-level Python API: configuration, reading logs, simulation, identification, examples."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from .config import check_config
from .errors import ConfigError, ServoidError
from .identification import Identification, identify
from .io.config import Config, load_config
from .io.readers import read_log
from .record import Log
from .simulation.closed_loop import lost_track, simulate_closed_loop, uncontrolled
from .validation import Validation, validate

__all__ = ["load_config", "read_log", "simulate", "identify", "validate", "example_path", "examples",
           "Identification", "Validation"]


def simulate(config: Config, *, rng: np.random.Generator | None = None) -> Log:
    """Simulate the configured closed loop; noise from ``rng`` (a :class:`numpy.random.Generator`) or
    ``[sensor] seed``."""
    config = check_config(config, "simulate")
    if rng is not None and not isinstance(rng, np.random.Generator):
        # the compiled sensor's typing error named standard_normal and an int64
        raise TypeError(f"simulate: rng must be a numpy.random.Generator or None, got {type(rng).__name__}; e.g. "
                        "rng=numpy.random.default_rng(1), or set [sensor] seed")
    if config.reference is None:
        raise ConfigError("reference", None, "simulation needs a [reference] section")
    if config.plant.theta is None:
        raise ConfigError("plant.theta", None, "simulation needs the true parameter values theta = [...]")
    log = simulate_closed_loop(config.plant, config.controller, config.reference, config.sensor, config.simulation,
                               rng=rng)
    # the kernel stops at a non-finite state; a loop that the input's saturation holds finite, or a limit cycle,
    # is refused here (the twins and validate simulate identified models, and judge their loops themselves)
    lost = lost_track(log.t, log.true_position, log.reference, float(log.true_position[0]), config.sensor.step)
    if lost is not None:
        sim = config.simulation
        why = (uncontrolled(config.plant, config.plant.theta_array()) if sim.change_theta is None else
               uncontrolled(config.plant, sim.change_theta, "simulation.change_theta"))
        if why is not None:
            raise ConfigError(why[0], why[1], f"the closed loop does not follow the reference: {lost}; {why[2]}")
        c, h = config.controller, config.simulation.sample_time
        raise ConfigError("controller", {"kp": c.kp, "kd": c.kd},
                          f"the closed loop does not follow the reference (diverged, or a limit cycle): {lost}; use "
                          f"gains that stabilise this plant, in discrete time too (at h = {h:g} s a high kp or kd "
                          "destabilises a loop that is stable in continuous time), or a smaller sample time")
    return log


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
