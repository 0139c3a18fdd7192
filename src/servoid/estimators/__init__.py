"""On-line estimators (one interface: reset / update / run) and off-line methods."""

from .base import EstimatorHistory, OnlineEstimator
from .batch import BatchLSConfig, batch_least_squares
from .idim import emps_to_paper, idim_ls_emps, inverse_dynamics_least_squares
from .lsq import BatchResult, align_held_input, least_squares
from .information import InformationForm, forgetting_constants, information_step
from .gradient import Gradient, GradientConfig, NormalizedGradient, NormalizedGradientConfig
from .proposed import ProposedConfig, ProposedIdentifier, RMCConfig, RMCReconstruction
from .regression import DirectStage, FilterConfig, FilterStage
from .rls import RLS, RLSConfig

__all__ = [
    "OnlineEstimator", "EstimatorHistory", "forgetting_constants", "information_step", "InformationForm",
    "ProposedConfig", "ProposedIdentifier", "RMCConfig", "RMCReconstruction",
    "RLS", "RLSConfig", "Gradient", "GradientConfig", "NormalizedGradient", "NormalizedGradientConfig",
    "DirectStage", "FilterStage", "FilterConfig",
    "BatchLSConfig", "BatchResult", "least_squares", "batch_least_squares", "align_held_input", "idim_ls_emps",
    "emps_to_paper", "inverse_dynamics_least_squares",
]
