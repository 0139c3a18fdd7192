"""Controllers (the PD law (28)/(29)) and reference signals (57)."""

from .pd import VELOCITY_SOURCES, PDConfig, PDController
from .reference import ConstantReference, Reference, SampledReference, SinesReference, paper_reference

__all__ = [
    "PDConfig", "PDController", "VELOCITY_SOURCES",
    "Reference", "ConstantReference", "SinesReference", "SampledReference", "paper_reference",
]
