"""The differentiator study of ``docs/differentiators.md``: every spec of
:data:`~servoid.derivatives.compare.BENCHMARK_SPECS` on the servo benchmark."""

from __future__ import annotations

from ..api import example_path, load_config, simulate
from ..derivatives.compare import BENCHMARK_SPECS, compare_differentiators

__all__ = ["run_benchmark", "differentiators_seconds"]


def differentiators_seconds() -> float:
    """The length (s) of the record the study runs on: the servo benchmark's, whatever ``--quick`` says."""
    return load_config(example_path("servo-benchmark")).simulation.duration


def run_benchmark(specs=BENCHMARK_SPECS, *, settle: float = 1.0, end_margin: float = 0.5):
    """The study of ``docs/differentiators.md`` on the ``servo-benchmark`` example (20 s, 1 kHz, 2000 ppr)."""
    cfg = load_config(example_path("servo-benchmark"))
    log = simulate(cfg)
    return compare_differentiators(
        log, specs, settle=settle, end_margin=end_margin, key="differentiators-servo-benchmark",
        title="Differentiators on the servo benchmark (1 kHz, 2000-pulse encoder)", unit="rad")
