"""servoid: on-line closed-loop identification of second-order nonlinear systems.

The method of R. Miranda-Colorado, "A New Parameter Identification Algorithm for a
Class of Second Order Nonlinear Systems: An On-line Closed-loop Approach",
Int. J. Control, Automation and Systems 16(3), 2018, with its baselines.

Quick use::

    import servoid
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    log = servoid.simulate(cfg)
    result = servoid.identify(log, cfg)
    print(result.table())

A recorded log is read with the configuration's ``[log]`` section: ``servoid.read_log("log.csv", cfg)``, or
give ``servoid.identify`` the path itself, or build it from arrays in memory: ``servoid.Log(t=t, position=y,
reference=r, input=u)`` (seconds; ``reference_velocity=rv`` where the logger has the column,
``nan_columns=("position",)`` for dropped samples).  ``servoid.load_config`` also takes a TOML text or a dict of its
tables; ``servoid.validate(log, cfg, result)`` (or ``result.parameter_values``) re-simulates the
identified model in the log's loop and says whether it explains the log.
"""

from ._version import __version__  # noqa: E402

from .api import Validation, example_path, examples, identify, load_config, read_log, simulate, validate  # noqa: E402
from .errors import ConfigError, LogError, ServoidError, TermError  # noqa: E402
from .identification import Identification, OnlineIdentifier  # noqa: E402
from .record import Log  # noqa: E402
from .streaming import guarded_identifier  # noqa: E402

__all__ = [
    "__version__", "load_config", "read_log", "simulate", "identify", "validate", "example_path", "examples",
    "Identification", "Validation", "OnlineIdentifier", "guarded_identifier", "Log",
    "ServoidError", "ConfigError", "LogError", "TermError",
]
