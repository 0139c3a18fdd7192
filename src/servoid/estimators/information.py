"""The exact zero-order-hold step of the forgetting-factor information form.

Between samples the regressor ``phi`` and the target ``y`` are held.  The
information matrix (19)/(51) and the right-hand side of (22) then obey

    d/dt P^-1 = phi phi^T - gamma P^-1,     d/dt F = phi y - gamma F,
    gamma = -ln(lambda) / T,                theta = P F,

whose exact solution over one step ``h`` is, with ``d = exp(-gamma h)`` and
``c = (1 - d) / gamma`` (``c = h`` when ``lambda = 1``)::

    P^-1(+) = d P^-1 + c phi phi^T
    g       = P phi
    rho     = d / c
    P(+)    = (P - g g^T / (rho + phi^T g)) / d          (21), rank one, Sherman-Morrison
    theta(+)= theta + g (y - phi^T theta) / (rho + phi^T g)   (24)/(48)

This is (21) and (24) integrated exactly under the hold, so ``P`` stays symmetric
positive definite for every step size (explicit Euler on (21) does not).  ``P`` is
updated on its upper triangle and mirrored, so it is exactly symmetric.
"""

from __future__ import annotations

import math

__all__ = ["forgetting_constants", "information_step"]

from .kernels import information_step  # noqa: E402  (re-exported)


def forgetting_constants(lam: float, T: float, h: float) -> tuple[float, float]:
    """``(d, c)`` of the exact step for forgetting factor ``lam`` per time ``T`` and step ``h``."""
    gamma = -math.log(lam) / T
    if gamma == 0.0:
        return 1.0, h
    d = math.exp(-gamma * h)
    return d, -math.expm1(-gamma * h) / gamma
