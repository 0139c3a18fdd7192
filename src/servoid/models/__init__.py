"""Plants linear in their parameters and the regressor-term grammar."""

from .plant import Plant
from .terms import FUNCTIONS, SIGNALS, Regressor, Term, parse_term

__all__ = ["Plant", "Regressor", "Term", "parse_term", "SIGNALS", "FUNCTIONS"]
from .kernels import acceleration, evaluate_regressor, rk4_hold

__all__ += ["acceleration", "evaluate_regressor", "rk4_hold"]
