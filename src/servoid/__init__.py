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
give ``servoid.identify`` the path itself; ``servoid.validate(log, cfg, result.parameters)`` re-simulates the
identified model in the log's loop and says whether it explains the log.
"""

from ._version import __version__  # noqa: E402

from .api import Validation, example_path, examples, identify, load_config, read_log, simulate, validate  # noqa: E402
from .errors import ConfigError, LogError, ServoidError, TermError  # noqa: E402
from .identification import Identification, OnlineIdentifier  # noqa: E402

__all__ = [
    "__version__", "load_config", "read_log", "simulate", "identify", "validate", "example_path", "examples",
    "Identification", "Validation", "OnlineIdentifier",
    "ServoidError", "ConfigError", "LogError", "TermError",
]
