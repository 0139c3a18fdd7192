"""Sampled-data closed-loop simulation."""

from .closed_loop import SimulationConfig, simulate_closed_loop

__all__ = ["SimulationConfig", "simulate_closed_loop"]
