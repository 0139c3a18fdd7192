"""On-line differentiators: velocity and acceleration from sampled position.

:class:`Differentiator` is the common interface; :class:`AlgebraicDifferentiator`
implements the switched resetting algebraic estimators of Miranda-Colorado
(2018), eqs. (53)-(56), discretised so that they stay exact on polynomials of
degree <= 5.
"""

from servoid.derivatives.algebraic import AlgebraicDifferentiator
from servoid.derivatives.base import Differentiator

__all__ = ["Differentiator", "AlgebraicDifferentiator"]
