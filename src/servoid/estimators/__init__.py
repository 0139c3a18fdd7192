"""On-line estimators (one interface: reset / update / run) and off-line methods."""

from .base import EstimatorHistory, OnlineEstimator
from .information import forgetting_constants, information_step
from .proposed import ProposedConfig, ProposedIdentifier, RMCConfig, RMCReconstruction

__all__ = [
    "OnlineEstimator", "EstimatorHistory", "forgetting_constants", "information_step",
    "ProposedConfig", "ProposedIdentifier", "RMCConfig", "RMCReconstruction",
]
