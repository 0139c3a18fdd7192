r"""How fast a model moves within one sample: the RK4 substeps a simulation of it needs.

Every simulation here integrates ``x'' = f(x, x', u) = theta . phi(x, x', u)`` over a sample with the
input held, by RK4 in ``m`` substeps (:func:`servoid.models.kernels.rk4_hold`).  For a rate ``lambda``
(1/s) RK4's local error on ``y' = -lambda y`` is about ``z^5 / 120`` per substep, ``z = lambda h / m``;
:func:`substeps_for` takes the fewest substeps with ``z <= RK4_STEP`` (``0.1^5 / 120 = 8e-8``), never
more than a ceiling (the configured count).  The rate is

.. math:: \lambda = \max\Big(\max \big|\partial f / \partial x'\big|,\;
          \sqrt{\max |\partial f / \partial x|}\Big)

(the damping rate and the natural frequency of the linearised model), from the record's range
(:func:`fastest_rate`, for a replay of a record) or from the terms' slopes alone (:func:`rate_bound`,
for an estimator before the run).  The rule is for accuracy; the friction observer's per-sample rule
(:func:`servoid.estimators.observer_kernels.observer_substeps`) bounds the same slopes at its current state to
keep each step inside RK4's stability region.
"""

from __future__ import annotations

import math

import numpy as np

from .terms import CONSTANT, FUNCTIONS, Regressor, Term

__all__ = ["RK4_STEP", "MAX_SUBSTEPS", "term_slope", "rate_bound", "fastest_rate", "substeps_for"]

#: The most RK4 steps per sample a configuration may give (``simulation.substeps``, a method's ``substeps``): a
#: finer integration is a shorter sample time's job, and ``substeps = 1e18`` ran without end.
MAX_SUBSTEPS = 1000

#: The largest RK4 substep as a fraction of ``1 / lambda``: a local error of ``0.1^5 / 120 = 8e-8`` per substep.
RK4_STEP = 0.1

_SLOPE_OF_SCALE = {"sin", "cos", "tanh", "atan", "abs"}


def term_slope(term: Term) -> float:
    """``sup |d term / d signal|`` over every value of its signal: ``|coef|`` for ``coef * signal``,
    ``|coef scale|`` for ``sin, cos, tanh, atan, abs`` of ``scale * signal``, 0 for a constant; inf where it
    is unbounded (``sign``, a power of 2 or more, a product such as ``velocity*abs(velocity)``)."""
    if term.signal == CONSTANT:
        return 0.0
    if term.func == 0 or term.power > 1:
        return abs(term.coef) if term.func == 0 and term.power == 1 else math.inf
    return abs(term.coef * term.scale) if FUNCTIONS[term.func - 1] in _SLOPE_OF_SCALE else math.inf


def rate_bound(regressor: Regressor, theta) -> float:
    """An upper bound of ``lambda`` (module docstring) over every state, from the terms' slopes:
    ``max(sum_v |theta_i| s_i, sqrt(sum_x |theta_i| s_i))`` over the velocity and the position terms
    (:func:`term_slope`); inf when a term's slope is unbounded or ``theta`` is not finite."""
    theta = np.asarray(theta, dtype=float)
    if not np.all(np.isfinite(theta)):
        return math.inf
    sums = [0.0, 0.0]
    for t, th in zip(regressor.terms, theta):
        if t.signal in (0, 1) and th != 0.0:
            sums[t.signal] += abs(th) * term_slope(t)
    return max(sums[1], math.sqrt(sums[0]))


def fastest_rate(regressor: Regressor, theta, position, velocity, *, grid: int = 1001) -> float:
    """``lambda`` (module docstring) over the range a record spans, for a model whose slopes depend on it.

    Each maximum is taken over ``grid`` points spanning the finite values of ``velocity`` (``position``)
    with a tenth of their range added at each end, and zero (where ``tanh`` and ``atan`` are steepest);
    the derivative is a central difference of a thousandth of the grid's spacing.  Every term depends on
    one signal (:mod:`servoid.models.terms`), so varying one signal with the others at zero gives its
    partial derivative exactly.  A discontinuous term (``sign(velocity)``) gives ``|theta| / delta``: as
    steep as the difference can tell.  inf when nothing finite is given.
    """
    theta = np.asarray(theta, dtype=float)
    slopes = []
    for which, signal in ((0, position), (1, velocity)):
        s = np.asarray(signal, dtype=float)
        s = s[np.isfinite(s)]
        if s.size == 0 or not np.all(np.isfinite(theta)):
            return math.inf
        lo, hi = float(s.min()), float(s.max())
        pad = 0.1 * (hi - lo) + 1e-9 * max(1.0, abs(lo), abs(hi))
        g = np.linspace(lo - pad, hi + pad, int(grid))
        if g[0] < 0.0 < g[-1]:
            g = np.sort(np.append(g, 0.0))
        delta = 1e-3 * (g[-1] - g[0]) / (int(grid) - 1)
        zero = np.zeros_like(g)

        def f(at):
            return (regressor(at, zero, zero) if which == 0 else regressor(zero, at, zero)) @ theta

        d = np.abs(f(g + delta) - f(g - delta)) / (2.0 * delta)
        slopes.append(float(np.max(d)) if np.all(np.isfinite(d)) else math.inf)
    return max(slopes[1], math.sqrt(slopes[0]))


def substeps_for(rate: float, sample_time: float, ceiling: int) -> int:
    """The fewest RK4 substeps per sample that keep ``rate * substep <= RK4_STEP``, in ``1 .. ceiling``
    (``ceiling`` for a rate that is not finite)."""
    ceiling = max(int(ceiling), 1)
    if not math.isfinite(rate):
        return ceiling
    return int(min(ceiling, max(1, math.ceil(rate * float(sample_time) / RK4_STEP))))
