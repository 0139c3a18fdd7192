"""Differentiators: velocity and acceleration from sampled position.

On-line: :class:`Differentiator` is the common interface;
:class:`AlgebraicDifferentiator` implements the switched resetting algebraic
estimators of Miranda-Colorado (2018), eqs. (53)-(56), discretised so that they stay
exact on polynomials of degree <= 5; :class:`JacobiDifferentiator` (sliding-window
Jacobi FIR, a known delay) and :class:`DirtyDerivative` (Tustin ``s/(tau s + 1)``) are
the alternatives, :class:`CentralDifference` an off-line reference, and
:func:`compare_differentiators` measures them on one log (``docs/differentiator.md``,
``docs/differentiators.md``).  Off-line (:mod:`.offline`): zero-phase filters and
decimation that reproduce MATLAB's ``filtfilt`` and ``decimate``, and central
differences.
"""

from .algebraic import AlgebraicDifferentiator
from .base import Differentiator
from .offline import central_difference, decimate_matlab, filtfilt_matlab, sosfiltfilt_matlab, zero_phase_lowpass

__all__ = [
    "Differentiator", "AlgebraicDifferentiator",
    "filtfilt_matlab", "sosfiltfilt_matlab", "decimate_matlab", "central_difference", "zero_phase_lowpass",
]

from .compare import compare_differentiators  # noqa: E402
from .jacobi import JacobiDifferentiator  # noqa: E402
from .simple import CentralDifference, DirtyDerivative  # noqa: E402

__all__ += ["JacobiDifferentiator", "DirtyDerivative", "CentralDifference", "compare_differentiators"]
