"""Controllers (the PD law (28)/(29)) and reference signals (57)."""

from .pd import VELOCITY_SOURCES, PDConfig, PDController, pd_command
from .reference import ConstantReference, Reference, SampledReference, SinesReference, paper_reference

__all__ = [
    "PDConfig", "PDController", "VELOCITY_SOURCES", "pd_command",
    "Reference", "ConstantReference", "SinesReference", "SampledReference", "paper_reference",
]
