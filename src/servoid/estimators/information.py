"""The exact zero-order-hold step of the forgetting-factor information form.

Between samples the regressor ``phi`` and the target ``y`` are held.  The
information matrix (19)/(51) and the right-hand side of (22) then obey

    d/dt P^-1 = phi phi^T - gamma P^-1,     d/dt F = phi y - gamma F,
    gamma = -ln(lambda) / T,                theta = P F,

whose exact solution over one step ``h`` is, with ``d = exp(-gamma h)`` and
``c = (1 - d) / gamma`` (``c = h`` when ``lambda = 1``)::

    X(+)     = d X + c phi phi^T           X = P^-1, (19)/(51)
    F(+)     = d F + c phi y               (22)
    theta(+) = X(+)^-1 F(+)                (22), by X = L D L^T

The factorisation ``X = L D L^T`` is kept between samples and updated by one rank-one
update per sample (O(p^2), no square root: Gill, Golub, Murray & Saunders 1974, method C1)
instead of being refactorised (O(p^3)); see :func:`servoid.estimators.kernels.information_step`.

Eliminating ``X`` and ``F`` gives the familiar recursive form
``theta(+) = theta + g (y - phi^T theta) / (d/c + phi^T g)``, ``g = P phi``, and
``P(+) = (P - g g^T / (d/c + phi^T g)) / d``: (21) and (24)/(48) integrated exactly
under the hold.  The information form is kept instead because it is a sum of
positive semidefinite terms: ``X`` stays exactly symmetric and positive definite for
every step size (explicit Euler on (21) does not), ``theta`` is re-solved from the
normal equations at every sample, so rounding does not accumulate (the covariance
form loses about ``log10(P0 lambda_min(X))`` digits per update when ``P0`` is large),
and a loss of definiteness (a condition number beyond about 1e13, from forgetting without
excitation) is detected by the factor's pivots instead of going unnoticed.

A sample whose update would lose definiteness is *refused*: ``X``, ``F`` and ``theta`` stay as they
were, the refusal is counted (:attr:`InformationForm.refused`) and the estimator goes on with the next
sample, so a record that excites again later is still used; the identification's result names the count
in a warning (``servoid.identification``).  Non-finite data reaching the update raise: they are a fault of
the record, not of its excitation.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ServoidError
from .kernels import information_step

__all__ = ["forgetting_constants", "information_step", "InformationForm"]


def forgetting_constants(lam: float, T: float, h: float) -> tuple[float, float]:
    """``(d, c)`` of the exact step for forgetting factor ``lam`` per time ``T`` and step ``h``."""
    gamma = -math.log(lam) / T
    if gamma == 0.0:
        return 1.0, h
    d = math.exp(-gamma * h)
    return d, -math.expm1(-gamma * h) / gamma



class InformationForm:
    """State ``(X, F)`` of the exact hold step, shared by the least-squares-type estimators.

    Parameters
    ----------
    P0 : (p, p) initial covariance (SPD).
    lam, T : forgetting factor per ``T`` seconds.
    h : sample time.
    method : the estimator's name, for the messages of a refused or non-finite update.
    """

    def __init__(self, P0: np.ndarray, lam: float, T: float, h: float, *, method: str):
        self.X0 = np.linalg.inv(P0)
        self.X0 = 0.5 * (self.X0 + self.X0.T)
        self.d, self.c = forgetting_constants(lam, T, h)
        self.rate = -math.log(lam) / T
        p = P0.shape[0]
        self.X, self.F = np.empty((p, p)), np.empty(p)
        # S scratch; ldl the factorisation X = L D L^T kept between samples (named apart from the scratch
        # ``L`` and the Cholesky ``factor`` of older checkpoints, whose contents are then ignored and the
        # factorisation rebuilt from X)
        self.S, self.ldl = np.zeros((p, p)), np.zeros((p, p))
        self.method = method
        #: samples whose update was refused since the last reset (it would have lost definiteness)
        self.refused = 0

    def reset(self, theta0: np.ndarray) -> None:
        self.X[:] = self.X0
        self.F[:] = self.X0 @ theta0
        self.refused = 0
        self.invalidate()

    def invalidate(self) -> None:
        """Mark the factorisation unknown after ``X`` was written from outside: the next step refactorises."""
        self.ldl[0, 0] = 0.0

    def step(self, theta: np.ndarray, phi: np.ndarray, y: float) -> float:
        """Advance one sample; returns the residual ``y - phi . theta`` before the step."""
        r = information_step(self.X, self.F, theta, phi, y, self.d, self.c, self.S, self.ldl)
        if math.isnan(r):
            self.refuse(phi, y)
        return r

    def refuse(self, phi, y: float = 0.0) -> None:
        """Handle a step that the kernel refused (``X``, ``F``, ``theta`` unchanged): non-finite data raise;
        a step that would lose definiteness is counted in :attr:`refused` and the sample goes unused."""
        if not (math.isfinite(y) and np.all(np.isfinite(phi))):
            raise ServoidError(f"{self.method}: non-finite data reached the update (y = {y}, phi = {phi}); "
                               "check the log for NaN or overflowing values")
        self.refused += 1

    def refusal_warning(self, samples: int | None = None) -> str:
        """The warning for :attr:`refused` samples ("" when none)."""
        if not self.refused:
            return ""
        of = f" of {samples}" if samples else ""
        return (f"{self.method}: the update was refused on {self.refused}{of} samples, where the information matrix "
                "P^-1 would have lost positive definiteness (condition number beyond about 1e13); those samples "
                "were not used: the data do not excite every parameter while the forgetting factor discards "
                "information, or the estimates ran away; use lam closer to 1, a richer reference, or fewer "
                "parameters")

    @property
    def P(self) -> np.ndarray:
        """The covariance ``P = X^-1``."""
        return np.linalg.inv(self.X)
