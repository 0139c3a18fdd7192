"""Sensors: encoder quantization and measurement noise."""

from .encoder import Sensor, SensorConfig, grid_mismatch, quantize

__all__ = ["Sensor", "SensorConfig", "grid_mismatch", "quantize"]
