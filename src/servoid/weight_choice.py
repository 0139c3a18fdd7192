r"""The proposed method's output-error weights, chosen on simulated twins of the record.

The weight rule (:func:`servoid.estimators.defaults.output_error_weights`) sets the weights' polynomial
``mu3 s^2 + mu2 s + mu1`` from ``theta0`` and the PD gains: about the loop's own stiffness and damping, so
that one rule serves plants of any scale.  Which bandwidth of that polynomial identifies a plant best
differs from plant to plant (``docs/zoo.md``: linear stages and mass-spring plants prefer stiffer weights,
Duffing plants and robot joints softer ones), and no rule from ``theta0`` and the gains alone picked it on
the tuning seeds.  The record can: where the configuration gives no weights (no ``mu1``, ``mu2``, ``mu3``
in ``[identifier.proposed]`` or ``[identifier.proposed-corrected]``) and ``[identifier] weights = "auto"``
(the default), :func:`servoid.identify` first scores the rule's weights and the same polynomial with its
bandwidth scaled by each of :data:`BANDWIDTH_FACTORS`,

.. math::

    \mu_1 \to g^2 \mu_1, \qquad \mu_2 \to g\, \mu_2, \qquad \mu_3 \to \mu_3

(the damping ratio kept), on :data:`CHOICE_TWINS` simulated twins of the record whose truth is the batch
LS's estimate (:func:`servoid.simulation.twins.simulate_twins`: the record's loop, reference and sensor,
new sensor noise, a start within the logged start's quantum).  A candidate's score is the twins' mean worst
relative error, ``mean_j max_i |theta_hat_ji - theta_b,i| / |theta_b,i|``; the smallest score wins, and a
tie keeps the rule.  The record is then identified once, with the chosen weights, and assessed
(``servoid.assessment``) with them.  Chosen on zoo seeds 1 and 5, checked on seed 13 (``docs/zoo.md``).

What it needs from the record is what the assessment needs anyway: the batch LS (memoised, shared with the
on-line methods' comparison) and a stable loop at its estimate.  Where either is missing the rule's weights
are used and the reason is kept in the result's ``settings["weight_choice"]``.  On-line use cannot look ahead:
``servoid live`` and :class:`servoid.identification.OnlineIdentifier` run the rule's weights, and so do the
Monte Carlo trials of ``servoid sweep``, compiled or not; ``weights = "rule"`` makes ``identify`` do the same.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .assembly import scale_free_weights
from .assessment import comparison_batch
from .progress import quiet_stages, stage
from .estimators.registry import METHODS as REGISTRY
from .simulation.twins import simulate_twins

__all__ = ["WeightChoice", "choose_weights", "applies", "with_weights", "BANDWIDTH_FACTORS", "CHOICE_TWINS", "WEIGHT_MODES", "AUTO_WEIGHTS"]

#: The candidates' bandwidths as multiples of the rule's, the rule first (a tie keeps it).  Half and twice:
#: on the tuning seeds' 83 attainable plants the rule alone succeeds on 73, the three on 77-78 (two twins),
#: five factors (0.5, 0.71, 1, 1.41, 2) on 75-77; the best of the three in hindsight on 80.
BANDWIDTH_FACTORS = (1.0, 0.5, 2.0)
#: Twins per candidate (the same twins for every candidate).  Two: three and four scored 76-77 and 75-76 of the
#: 83 (the score's own noise; a twin costs one run of the method per candidate).
CHOICE_TWINS = 2
#: Where the twins' noise is drawn from: twin ``i`` uses ``twin_rng(seed, CHOICE_STREAM + i)``, apart from the
#: assessment's twins (numbered from 0).
CHOICE_STREAM = 1000
#: ``[identifier] weights``: "auto" chooses on twins where the configuration gives no weights, "rule" keeps the rule.
WEIGHT_MODES = ("auto", "rule")
#: What "auto" resolves to: "choose" (on twins) or "rule".  The test suite's pure-Python run sets "rule" (each of
#: the choice's six runs costs seconds there; the choice is tested by the tests that ask for it).
AUTO_WEIGHTS = "choose"


@dataclass(frozen=True)
class WeightChoice:
    """How the weights were chosen: each candidate's bandwidth factor, its weights and its twins' score
    (percent; inf where a twin could not be identified), the chosen factor, or the reason none was scored."""

    factors: tuple
    weights: tuple
    scores: tuple
    chosen: float
    reason: str = ""

    def details(self) -> dict:
        """For ``settings["weight_choice"]`` (JSON: an infinite score is None)."""
        return {"factors": list(self.factors), "scores_percent": [s if math.isfinite(s) else None for s in self.scores],
                "weights": [dict(w) for w in self.weights], "chosen_factor": self.chosen,
                "twins": CHOICE_TWINS, "reason": self.reason}


def applies(config, method: str) -> bool:
    """True where :func:`choose_weights` chooses: ``weights = "auto"``, a method that runs as the proposed method
    (``proposed``, ``proposed-corrected``) and no weight given in either section."""
    if getattr(config.identifier, "weights", "auto") != "auto" or AUTO_WEIGHTS != "choose" \
            or method not in ("proposed", "proposed-corrected"):
        return False
    if not REGISTRY[method].output_error_weights:
        return False
    given = set(config.identifier.gains.get("proposed", {})) | set(config.identifier.gains.get("proposed-corrected", {}))
    return not ({"mu1", "mu2", "mu3"} & given)


def with_weights(config, method: str, weights: dict):
    """``config`` with ``weights`` (``mu1``, ``mu2``, ``mu3``) written into ``[identifier.<method>]``."""
    gains = dict(config.identifier.gains)
    gains[method] = {**gains.get(method, {}), **weights}
    return dataclasses.replace(config, identifier=dataclasses.replace(config.identifier, gains=gains))


def _quiet(config, theta):
    return dataclasses.replace(config, identifier=dataclasses.replace(config.identifier, uncertainty="none"),
                               plant=dataclasses.replace(config.plant, theta=tuple(float(v) for v in theta)))


def choose_weights(log, config, method: str, identify):
    """``(config, choice)``: ``config`` with the chosen weights written into ``[identifier.<method>]`` and the
    :class:`WeightChoice`, or ``(config, None)`` where :func:`applies` is False.  ``identify`` is
    :func:`servoid.identification.identify` (passed in, as to :mod:`servoid.assessment`)."""
    if not applies(config, method):
        return config, None
    rule = scale_free_weights(config)
    weights = tuple({"mu1": g * g * rule["mu1"], "mu2": g * rule["mu2"], "mu3": rule["mu3"]} for g in BANDWIDTH_FACTORS)

    def keep_rule(reason):
        return with_weights(config, method, weights[0]), WeightChoice(
            BANDWIDTH_FACTORS, weights, tuple(math.nan for _ in weights), BANDWIDTH_FACTORS[0], reason)

    try:
        theta_b = np.asarray(comparison_batch(log, config, identify).theta, dtype=float)
    except Exception as exc:  # noqa: BLE001 - no batch LS, no truth for the twins: the rule
        return keep_rule(f"the batch LS failed ({type(exc).__name__}: {exc})")
    if not (np.all(np.isfinite(theta_b)) and np.all(theta_b != 0)):
        return keep_rule("the batch LS's estimate is not finite and nonzero")
    try:
        twins = simulate_twins(log, config, theta_b, CHOICE_TWINS, first=CHOICE_STREAM)
    except Exception as exc:  # noqa: BLE001 - the loop is unstable at the batch LS's estimate
        return keep_rule(f"no twin at the batch LS's estimate ({type(exc).__name__})")
    scores = []
    for k, w in enumerate(weights):
        cfg = _quiet(with_weights(config, method, w), theta_b)
        worst = []
        stage(f"choosing the weights: candidate {k + 1} of {len(weights)} on {len(twins)} twins")
        for tw in twins:
            try:
                with quiet_stages():
                    res = identify(tw, cfg, method)
                err = np.abs(np.asarray(res.theta, dtype=float) - theta_b) / np.abs(theta_b)
                worst.append(100.0 * float(np.max(err)) if np.all(np.isfinite(err)) and not res.history.diverged
                             else math.inf)
            except Exception:  # noqa: BLE001 - a candidate that raises on a twin loses
                worst.append(math.inf)
        scores.append(float(np.mean(worst)))
    best = int(np.argmin(scores)) if any(math.isfinite(s) for s in scores) else 0
    choice = WeightChoice(BANDWIDTH_FACTORS, weights, tuple(scores), BANDWIDTH_FACTORS[best],
                          "" if math.isfinite(scores[best]) else "no candidate identified the twins: the rule")
    return with_weights(config, method, weights[best]), choice
