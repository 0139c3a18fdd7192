"""Sensors: encoder quantization and measurement noise."""

from .encoder import Sensor, SensorConfig, quantize

__all__ = ["Sensor", "SensorConfig", "quantize"]
