"""Defaults derived from what the identifier knows before the run.

A default fitted to one example fails on the user's plant.  The rules here use only what
every identification has before it sees data: the regressor, the initial estimates
``theta0`` and the PD gains.  They are checked on the plant zoo
(:mod:`servoid.experiments.zoo`) with a seed that was not used to choose them
(``docs/zoo.md``).

* :func:`relative_covariance` -- the initial covariance ``P0 = kappa diag(theta0_i^2)``.  In
  the information form, ``P0^-1`` is a prior that holds the estimates at ``theta0`` with a
  weight relative to each parameter's own size, so the rule is the same for a 1 um stage
  and a 100 rad/s^2 servo (a scalar ``P0 I`` weighs a small parameter far more than a large
  one).  ``kappa = 1e4``: measured on zoo seed 1, 1e4 and 1e6 give the same results, 1e2
  holds slow parameters back.
* :func:`loop_frequency` -- the closed loop's natural frequency and damping as the initial
  estimates see them, from the linear part of the model at rest and the PD gains:
  ``x'' = -k x - a x' + b u``, ``u = kp (r - x) + kd (r' - x')`` gives
  ``wn^2 = k + b kp``, ``2 zeta wn = a + b kd``.
"""

from __future__ import annotations

import math

import numpy as np

from ..models.terms import CONSTANT, Regressor

__all__ = ["relative_covariance", "loop_frequency", "KAPPA_P0"]

#: Scale of the relative initial covariance ``P0 = KAPPA_P0 diag(theta0^2)``.
KAPPA_P0 = 1.0e4


def relative_covariance(theta0, kappa: float = KAPPA_P0) -> list[float]:
    """Diagonal ``P0_i = kappa (|theta0_i| + floor)^2``.

    ``floor`` is ``1e-3 max |theta0|`` (a parameter started at 0, such as an unknown offset,
    still moves); if every ``theta0`` is 0 the prior is ``kappa I``.
    """
    th = np.abs(np.asarray(theta0, dtype=float))
    top = float(th.max()) if th.size else 0.0
    floor = 1e-3 * top if top > 0 else 1.0
    return [float(kappa * (t + floor) ** 2) for t in th]


def loop_frequency(regressor: Regressor, theta0, kp: float, kd: float) -> tuple[float, float] | None:
    """``(wn, zeta)`` of the PD loop linearised at rest with ``theta0``, or None without an input term.

    Linear position terms and functions of the position count with their slope at 0 (``sin``
    has slope ``scale``); linear velocity terms count as damping; nonlinear velocity terms
    (friction) are left out: their slope at rest says nothing about the loop in motion.
    """
    th = np.asarray(theta0, dtype=float)
    k = a = b = 0.0
    eps = 1e-6
    for t, c in zip(regressor.terms, th):
        if t.signal == CONSTANT:
            continue
        if t.signal == 2:                                   # input
            b += c * (t(0.0, 0.0, eps) - t(0.0, 0.0, -eps)) / (2 * eps)
        elif t.signal == 0:                                 # position: slope at 0
            k -= c * (t(eps, 0.0, 0.0) - t(-eps, 0.0, 0.0)) / (2 * eps)
        elif t.func == 0 and t.power == 1:                  # linear velocity
            a -= c * t.coef
    if not b > 0:
        return None
    wn2 = k + b * kp
    if not wn2 > 0:
        return None
    wn = math.sqrt(wn2)
    return wn, max(a + b * kd, 0.0) / (2.0 * wn)
