"""Defaults derived from what the identifier knows before the run.

A default fitted to one example fails on the user's plant.  The rules here use only what
every identification has before it sees data: the regressor, the initial estimates
``theta0`` and the PD gains.  They are checked on the plant zoo
(:mod:`servoid.experiments.zoo`) with a seed that was not used to choose them
(``docs/zoo.md``).

* :func:`relative_covariance` -- the initial covariance ``P0 = kappa diag(theta0_i^2)``.  In
  the information form, ``P0^-1`` is a prior that holds the estimates at ``theta0`` with a
  weight relative to each parameter's own size (a scalar ``P0 I`` weighs a small parameter far
  more than a large one).  ``kappa = 1e4``: measured on zoo seed 1, 1e4 and 1e6 give the same
  results, 1e2 holds slow parameters back.
* :func:`prior_scale` -- the prior is weighed against data in the regression target's units
  (position per s^2): the information of the data grows as the square of the position unit, so
  ``theta0``-relative alone is not free of units (a user's review, 2026-12-24: the same axis in m
  and in km, um or nm, 0.0005 % against 23 % off or refused).  The default ``P0`` is therefore
  multiplied by ``(Y_NORM / y_ref)^2``, ``y_ref`` the acceleration the loop is driven at
  (:func:`reference_acceleration`, from the reference's sines and the loop as ``theta0`` sees it),
  so that the prior's weight relative to the data is the same in any units; Kalman's
  measurement variance ``R`` is divided by it instead (its ``P0`` and ``Q`` stay relative).
  Without known reference sines (a constant reference, or a logged one that is not a sum of sines:
  :func:`reference_lines`) the scale is 1: the prior then assumes a reference acceleration of ``Y_NORM`` position
  units per s^2.
* :func:`loop_scales`, :func:`output_error_weights` -- the proposed method's default weights
  ``mu3 = 1``, ``mu1 = 9 b0 kp``, ``mu2 = 5 (a0 + b0 kd)`` (``docs/tuning.md``); ``proposed-filtered``
  takes ``(2, 2)`` for the multipliers, its filter from :func:`filtered_filter` (five times the loop's
  natural frequency) and ``kappa = 1e2`` (``docs/derivative-free.md``).
* :func:`loop_frequency` -- the closed loop's natural frequency and damping as the initial
  estimates see them, from the linear part of the model at rest and the PD gains:
  ``x'' = -k x - a x' + b u``, ``u = kp (r - x) + kd (r' - x')`` gives
  ``wn^2 = k + b kp``, ``2 zeta wn = a + b kd``; :func:`loop_bandwidth` is the magnitude of its
  fastest pole (the batch LS's model-corrected cut-off is a multiple of it).
* :func:`state_variable_filter` -- RLS's and Kalman's state-variable filter
  ``H(s) = r2 / (s^2 + r1 s + r2)`` with a double pole ``w_f`` at :data:`REFERENCE_MULTIPLE` times the
  reference's highest frequency: ``r1 = 2 w_f``, ``r2 = w_f^2``, ``H = (w_f / (s + w_f))^2`` (the classical
  state-variable filter of continuous-time identification, its pole just above the signal's band).  The
  information is at the frequencies the loop is driven at; a filter placed by the loop's bandwidth instead
  was as good on the zoo and far worse on loops much faster than their reference (``docs/zoo.md``).  Without
  known reference frequencies (a constant reference, or a logged one that is not a sum of sines) it is ``{}``: the
  fixed ``r1 = 20, r2 = 400`` (the paper's printed settings) stays.
* :func:`reference_lines` -- the reference's sines: a ``[reference]``'s own, or a recorded reference's spectral
  lines (:func:`servoid.control.reference.spectral_lines`); a configuration without a ``[reference]`` identifies
  with its log's reference recorded (:func:`servoid.identification.recorded_reference`), so a real log, whose
  reference is a column, gets the defaults of a configuration that names its sines.
* :func:`estimation_substeps` -- the RK4 substeps per sample of an estimation system (the proposed family):
  the fewest that keep each substep within ``0.1 / lambda`` (:mod:`servoid.models.stiffness`), ``lambda``
  the terms' rate bound at twice ``|theta0|`` (the estimates move from ``theta0``), at most the gains' default
  4.  A model whose slopes depend on the state's range (``x^3``, ``sign(x')``) keeps 4.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.reference import SampledReference
from ..models.stiffness import rate_bound, substeps_for
from ..models.terms import CONSTANT, Regressor

__all__ = ["relative_covariance", "loop_frequency", "loop_bandwidth", "loop_scales", "output_error_weights",
           "state_variable_filter", "filtered_filter", "WEIGHT_DAMPING_FLOOR", "reference_frequency", "estimation_substeps", "KAPPA_P0",
           "PAPER_WEIGHTS", "REFERENCE_MULTIPLE", "reference_lines", "THETA0_MARGIN", "FILTERED_WEIGHTS", "FILTERED_LOOP_MULTIPLE",
           "FILTERED_DAMPING", "FILTERED_KAPPA_P0", "Y_NORM", "reference_acceleration", "prior_scale"]

#: The paper's output-error weights ``(mu1, mu2, mu3)``, for a model without a linear input term.
PAPER_WEIGHTS = {"mu1": 3.4, "mu2": 1.3, "mu3": 0.02}

#: Scale of the relative initial covariance ``P0 = KAPPA_P0 diag(theta0^2)``.
KAPPA_P0 = 1.0e4

#: The reference acceleration (position units per s^2) at which the default prior is ``KAPPA_P0 diag(theta0^2)``
#: (:func:`prior_scale`): the zoo's tuning seeds' median, the prior unchanged for their typical plant.
Y_NORM = 4.0

#: ``proposed-filtered``'s defaults (``docs/derivative-free.md``, chosen on zoo seeds 1 and 5): the weight
#: multipliers ``(m1, m2)`` of :func:`output_error_weights`, the filter's natural frequency over the loop's
#: natural frequency (:func:`filtered_filter`, damping :data:`FILTERED_DAMPING`) and the relative ``P0``'s scale.
FILTERED_WEIGHTS = (2.0, 2.0)
FILTERED_LOOP_MULTIPLE = 5.0
FILTERED_DAMPING = 0.7
FILTERED_KAPPA_P0 = 1.0e2

#: The smallest damping ratio of the default weights' polynomial ``s^2 + mu2 s + mu1`` (:func:`output_error_weights`,
#: the published method's multipliers; ``proposed-filtered`` keeps its own rule, 0).  Measured 2026-12-24 (``docs/zoo.md``):
#: on loops whose damping the rule leaves below it (zoo seeds 11 and 13 with ``kd`` scaled by 0.1 and 0.3, loop damping
#: median 0.13 and 0.26) success 13 -> 25 and 26 -> 34 of 48 (median worst error 44 -> 0.91 % and 0.77 -> 0.42 %); on
#: the zoo's own loops (damping 0.4-1, seeds 1, 5, 2, 13, 41) 166 -> 168 of 204 attainable plants.
WEIGHT_DAMPING_FLOOR = 1.2

#: The state-variable filter's double pole over the reference's highest frequency (:func:`state_variable_filter`;
#: chosen on zoo seeds 1 and 5 among 2, 3 and 4, with loops as drawn and four times faster).
REFERENCE_MULTIPLE = 3.0

#: How far the estimates may move from ``theta0`` (a factor on ``|theta0|``) when :func:`estimation_substeps`
#: bounds the estimation system's rate: the zoo draws ``theta0`` up to 50 % off, i.e. the truth up to twice it.
THETA0_MARGIN = 2.0


def relative_covariance(theta0, kappa: float = KAPPA_P0) -> list[float]:
    """Diagonal ``P0_i = kappa theta0_i^2``, and ``kappa floor^2`` for a parameter started at 0.

    ``floor`` is ``1e-3 max |theta0|`` (a parameter started at 0, such as an unknown offset,
    still moves); if every ``theta0`` is 0 the prior is ``kappa I``.  The floor is the one place
    where the parameters' units mix, so it applies to a zero start only (until 2026-12-24 it was
    added to every parameter: a user's review found it moved a kalman estimate by 0.04 % between
    the same axis in m and in nm; on zoo seeds 1 and 5 the change is +1 plant for proposed and for
    proposed-filtered, -1 for kalman).
    """
    th = np.abs(np.asarray(theta0, dtype=float))
    top = float(th.max()) if th.size else 0.0
    floor = 1e-3 * top if top > 0 else 1.0
    return [float(kappa * (t if t > 0 else floor) ** 2) for t in th]


def reference_acceleration(regressor: Regressor, theta0, kp: float, kd: float, reference) -> float | None:
    """The rms acceleration (position units per s^2) the loop is driven at: ``sqrt(sum_i A_i^2 w_i'^4 / 2)`` over
    the reference's sines ``A_i sin(w_i t + ...)``, ``w_i' = min(w_i, wn)`` with ``wn`` the loop's natural
    frequency as ``theta0`` sees it (:func:`loop_frequency`; above it the plant's response rolls off as
    ``(wn / w)^2``), at least ``w_i / 10``; None without known sines (:func:`reference_lines`: a constant, no
    reference, a recorded one that is not a sum of sines)."""
    lines = reference_lines(reference)
    if lines is None:
        return None
    amps, freqs = lines
    loop = loop_frequency(regressor, theta0, kp, kd)
    wn = loop[0] if loop is not None else math.inf
    # each sine's acceleration A w'^2, w' = min(w, wn) but at least w / 10 (a loop that barely closes, wn near 0,
    # must not make the prior unbounded); summed as a norm, free of overflow
    acc = [abs(float(a)) * max(min(abs(float(w)), wn), abs(float(w)) / 10.0) ** 2 for a, w in zip(amps, freqs)
           if math.isfinite(float(a)) and math.isfinite(float(w))]
    y = float(np.linalg.norm(acc)) / math.sqrt(2.0) if acc else 0.0
    return y if y > 0 and math.isfinite(y) else None


def prior_scale(regressor: Regressor, theta0, kp: float, kd: float, reference) -> float:
    """``(Y_NORM / y_ref)^2`` with ``y_ref`` = :func:`reference_acceleration` (1 when it is unknown): the factor on a
    relative ``P0`` that makes its weight against the data free of the position unit (module docstring)."""
    y = reference_acceleration(regressor, theta0, kp, kd, reference)
    scale = 1.0 if y is None else (Y_NORM / y) ** 2
    return scale if math.isfinite(scale) and scale > 0 else 1.0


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


def loop_scales(regressor: Regressor, theta0):
    """``(b0, a0)``: the input gain and the velocity damping as the initial estimates see them
    (from the regressor's linear ``input`` and ``velocity`` terms), or None without an input term."""
    th0 = np.array(theta0, dtype=float)
    terms = regressor.terms
    ib = next((i for i, t in enumerate(terms) if t.signal == 2 and t.func == 0 and t.power == 1), None)
    ia = next((i for i, t in enumerate(terms) if t.signal == 1 and t.func == 0 and t.power == 1), None)
    if ib is None:
        return None
    return th0[ib] * terms[ib].coef, (-th0[ia] * terms[ia].coef if ia is not None else 0.0)


def output_error_weights(regressor: Regressor, theta0, kp: float, kd: float,
                         multipliers: tuple = (9.0, 5.0), *, damping_floor: float = WEIGHT_DAMPING_FLOOR) -> dict:
    """Default output-error weights from ``theta0`` and the PD gains (``docs/tuning.md``).

    ``mu3 = 1``, ``mu1 = m1 b0 kp``, ``mu2 = max(m2 (a0 + b0 kd), 2 zeta_w sqrt(mu1 mu3))`` with
    ``(m1, m2) = multipliers``: dimensionless multipliers of the loop's own stiffness and damping as the
    initial estimates see them (:func:`loop_scales`), so the same rule serves plants of any scale; ``(9, 5)``
    for the published method, :data:`FILTERED_WEIGHTS` for ``proposed-filtered``.  ``zeta_w =
    damping_floor`` bounds the damping of the weights' polynomial ``mu3 s^2 + mu2 s + mu1`` from below: the
    rule alone gives it about ``5/3`` of the loop's, and a lightly damped loop (``kd`` small or zero) left it
    ringing (:data:`WEIGHT_DAMPING_FLOOR`).  Without a linear input term the paper's :data:`PAPER_WEIGHTS`
    are used.
    """
    scales = loop_scales(regressor, theta0)
    if scales is None:
        return dict(PAPER_WEIGHTS)
    b0, a0 = scales
    m1, m2 = multipliers
    mu1, mu2 = m1 * b0 * kp, m2 * (a0 + b0 * kd)
    if not (mu1 > 0 and mu2 >= 0):
        return dict(PAPER_WEIGHTS)
    # the weights' polynomial s^2 + mu2 s + mu1 (mu3 = 1) at least as damped as damping_floor
    mu2 = max(mu2, 2.0 * damping_floor * math.sqrt(mu1))
    return {"mu1": float(mu1), "mu2": float(mu2), "mu3": 1.0}


def loop_bandwidth(regressor: Regressor, theta0, kp: float, kd: float) -> float | None:
    """The magnitude (rad/s) of the fastest pole of the loop of :func:`loop_frequency`:
    ``wn`` when ``zeta <= 1``, ``wn (zeta + sqrt(zeta^2 - 1))`` when overdamped; None when unknown."""
    lf = loop_frequency(regressor, theta0, kp, kd)
    if lf is None:
        return None
    wn, zeta = lf
    return wn * (zeta + math.sqrt(zeta * zeta - 1.0)) if zeta > 1.0 else wn


def filtered_filter(regressor: Regressor, theta0, kp: float, kd: float, sample_time: float | None = None) -> dict:
    """``proposed-filtered``'s filter ``H(s) = r2 / (s^2 + r1 s + r2)`` placed by the loop: natural frequency
    ``w_f`` = :data:`FILTERED_LOOP_MULTIPLE` times the loop's natural frequency ``wn`` (:func:`loop_frequency`),
    damping :data:`FILTERED_DAMPING` (``r1 = 2 zeta_f w_f``, ``r2 = w_f^2``), at most ``0.5 / sample_time``
    (the discretisation's limit); ``{}`` (the fixed 80 rad/s) when the loop is unknown.  ``wn``, not the
    fastest pole of an overdamped loop: so it was chosen (the fastest pole was 0.1 points worse in median)."""
    lf = loop_frequency(regressor, theta0, kp, kd)
    if lf is None or loop_scales(regressor, theta0) is None:
        # no loop to place it by, or no linear input term (the weights then fall back to the paper's too)
        return {}
    wf = FILTERED_LOOP_MULTIPLE * lf[0]
    if sample_time is not None:
        wf = min(wf, 0.5 / sample_time)
    return {"r1": float(2.0 * FILTERED_DAMPING * wf), "r2": float(wf * wf)}


def reference_lines(reference):
    """``(amplitudes, frequencies)`` of the sines a reference is made of, or None: a sines reference's own; a
    recorded one's spectral lines (:meth:`~servoid.control.reference.SampledReference.lines`, None where it is not a
    sum of sines); None for a constant reference or none.  A configuration without a ``[reference]`` identifies with
    its log's reference recorded (:func:`servoid.identify`), so its defaults come from the sines the drive was
    driven with as those of a configuration that names them do."""
    if isinstance(reference, SampledReference):
        return reference.lines()
    amps, freqs = getattr(reference, "amplitudes", None), getattr(reference, "frequencies", None)
    if amps is None or freqs is None:
        return None
    return amps, freqs


def reference_frequency(reference) -> float | None:
    """The highest frequency (rad/s) of a reference's sines with a non-zero amplitude (:func:`reference_lines`), or
    None (a constant reference, none, a recorded one that is not a sum of sines)."""
    lines = reference_lines(reference)
    if lines is None:
        return None
    amps, freqs = lines
    w = [float(f) for a, f in zip(amps, freqs) if a != 0 and f > 0 and math.isfinite(f)]
    return max(w) if w else None


def state_variable_filter(reference) -> dict:
    """``{"r1": 2 w_f, "r2": w_f^2}`` with ``w_f = REFERENCE_MULTIPLE`` times :func:`reference_frequency`;
    ``{}`` when the reference has no known frequency."""
    w = reference_frequency(reference)
    if w is None:
        return {}
    wf = REFERENCE_MULTIPLE * w
    return {"r1": float(2.0 * wf), "r2": float(wf * wf)}


def estimation_substeps(regressor: Regressor, theta0, sample_time: float, ceiling: int = 4) -> int:
    """RK4 substeps per sample for an estimation system ``w'' = theta_hat . phi(w, w', u)`` (module docstring):
    :func:`~servoid.models.stiffness.substeps_for` of the rate bound at ``THETA0_MARGIN |theta0|``, in
    ``1 .. ceiling``."""
    theta = THETA0_MARGIN * np.abs(np.asarray(theta0, dtype=float))
    return substeps_for(rate_bound(regressor, theta), sample_time, ceiling)
