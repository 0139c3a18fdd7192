r"""Does the model miss a term?  A lack-of-fit test of the record against a library of candidate terms.

A model without a term the plant has (Coulomb friction, gravity, an offset, a stiffness) still fits:
its estimates absorb what it lacks, they can be far off while their std is small, and the residual
is all that shows it.  Here the record's equation error is fitted once with the model's terms and
once more with each candidate term added; a candidate that explains a large part of the residual is
named in a warning (:func:`servoid.assessment.assess`, check (f); ``docs/uncertainty.md``).

The regression (one per record and configuration; it filters both sides alike, so that it is exact
for the true model up to the sensor's noise):

.. math::

    y = D^2 \mathrm{LP}[x], \qquad
    X_i = \begin{cases} c_i\, D\, \mathrm{LP}[x] & \text{a term } c_i x' \\
                        \mathrm{LP}[\varphi_i(x, v_m, u)] & \text{otherwise} \end{cases}

with ``LP`` the zero-phase Butterworth low-pass (order 4) at the model-corrected batch LS's cut-off
(:func:`servoid.assembly.corrected_cutoff_hz`), ``D`` the central difference, ``u`` the held input
re-aligned (:func:`~servoid.estimators.batch.align_held_input`) and ``v_m`` the velocity of the
model with the batch LS's estimates in the record's loop (:func:`~servoid.simulation.twins.model_trajectory`):
a noise-free velocity, so that a sharp friction term is not evaluated on differentiated quantization
noise.  With ``RSS_0`` the residual sum of squares of the model's terms and ``RSS_c`` with the
candidate ``c`` added,

.. math::

    f_c = 1 - \mathrm{RSS}_c / \mathrm{RSS}_0, \qquad \rho_c = \sqrt{(\mathrm{RSS}_0 - \mathrm{RSS}_c) / \lVert y \rVert^2}:

the share of the residual the candidate explains and its size against the acceleration's.  The
warning fires for the best candidate when ``f_c >= MIN_EXPLAINED`` and ``rho_c >= MIN_RELATIVE``
(the second keeps a round-off residual of an exact record from counting).  The library
(:func:`candidates`): a constant, ``x, x^2, x^3, sin x, cos x``, ``x', x'^3``, a sharp friction
``tanh(K x')`` with ``K = 50 / rms(x')``, and the input; a candidate of the same signal and
function as a model term (any scale) is left out, and so is the friction candidate when the model
has a friction term already.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .assembly import corrected_cutoff_hz, method_gains
from .derivatives.offline import central_difference, zero_phase_lowpass
from .estimators.batch import align_held_input
from .models.terms import CONSTANT, Regressor, parse_term
from .simulation.twins import model_trajectory

__all__ = ["LackOfFit", "lack_of_fit", "candidates", "MIN_EXPLAINED", "MIN_RELATIVE"]

#: A candidate counts when it explains at least this share of the residual's sum of squares.  On the correct
#: models of zoo seed 1 (48 plants, their own sensors) the best candidate explained at most 0.16 (0.007 but on one
#: plant that its data hardly identify), with ideal sensors at most 0.054; on review 2's 16 cases of a missing term
#: the best explained 0.48-1.0 on 15 (the sixteenth, a small missing cubic damping, leaves its estimates within 1 %).
MIN_EXPLAINED = 0.3
#: ... and when what it explains is at least this share of the acceleration's rms (correct models with ideal
#: sensors: at most 1.8e-3, at explained shares below 0.06; the smallest missing term above: 5.6e-3).
MIN_RELATIVE = 1e-3
#: The friction candidate's sharpness: ``tanh(K x')`` with ``K`` this over the rms velocity.
FRICTION_SHARPNESS = 50.0


@dataclass(frozen=True)
class LackOfFit:
    """Result of :func:`lack_of_fit`.

    Attributes
    ----------
    explained : {term: f_c}, the share of the residual each candidate explains.
    relative : {term: rho_c}, what it explains against the acceleration's rms.
    best : the candidate with the largest ``f_c`` (None when there is none).
    cutoff_hz : the low-pass cut-off of the regression.
    """

    explained: dict
    relative: dict
    best: str | None
    cutoff_hz: float

    @property
    def missing(self) -> bool:
        """Whether the best candidate passes both thresholds (:data:`MIN_EXPLAINED`, :data:`MIN_RELATIVE`)."""
        return (self.best is not None and self.explained[self.best] >= MIN_EXPLAINED
                and self.relative[self.best] >= MIN_RELATIVE)

    def message(self) -> str:
        term = self.best
        hint = " (Coulomb-like friction; sign(velocity) or a tanh of another sharpness may fit better)" \
            if term.startswith("tanh(") else ""
        return (f"the model may be missing a term: '{term}'{hint} added to the regressor explains "
                f"{100 * self.explained[term]:.0f} % of the residual of the record's equation error "
                f"({100 * self.relative[term]:.2g} % of the acceleration's rms); the estimates absorb what the model "
                "lacks and can be off by much more than their std: add the term, or one like it, and identify again")

    def details(self) -> dict:
        return {"explained": {k: float(v) for k, v in self.explained.items()},
                "relative": {k: float(v) for k, v in self.relative.items()},
                "best": self.best, "cutoff_hz": float(self.cutoff_hz), "missing": bool(self.missing)}


def candidates(regressor: Regressor, velocity_rms: float) -> list[str]:
    """The library's terms that the model does not have (see the module docstring)."""
    k = FRICTION_SHARPNESS / velocity_rms if velocity_rms > 0 and math.isfinite(velocity_rms) else 50.0
    library = ["1", "position", "position^2", "position^3", "sin(position)", "cos(position)", "velocity",
               "velocity^3", f"tanh({float(f'{k:.3g}')!r}*velocity)", "input"]
    have = {(t.signal, t.func, t.power if t.func == 0 else 0) for t in regressor.terms}
    friction = any(t.signal == 1 and t.func != 0 for t in regressor.terms)
    out = []
    for text in library:
        t = parse_term(text)
        if (t.signal, t.func, t.power if t.func == 0 else 0) in have:
            continue
        if t.signal == 1 and t.func != 0 and friction:
            continue
        out.append(text)
    return out


def _columns(regressor: Regressor, x, v_filtered, v_model, u, lowpass) -> np.ndarray:
    out = np.empty((x.size, regressor.size))
    for i, t in enumerate(regressor.terms):
        if t.signal == 1 and t.is_linear:
            # c x': the derivative of the low-passed position (exact: the low-pass commutes with it)
            out[:, i] = t.coef * v_filtered
        elif t.signal == CONSTANT:
            out[:, i] = t.coef
        else:
            out[:, i] = lowpass(Regressor((t,))(x, v_model, u)[:, 0])
    return out


def lack_of_fit(log, config, theta) -> LackOfFit | None:
    """The test of the module docstring on ``log`` for ``config``'s model, the model velocity from ``theta``
    (the batch LS's estimates); None when it cannot run (the model's loop diverges with ``theta``, a record
    too short for the filter, non-finite samples)."""
    h = float(log.sample_time)
    x = np.asarray(log.position, dtype=float)
    u_raw = np.asarray(log.input, dtype=float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u_raw))):
        return None
    cutoff = corrected_cutoff_hz(config, method_gains(config, "batch-ls", h), h)
    skip = int(math.ceil(2.0 / (cutoff * h)))
    p = config.plant.size
    if x.size - 2 * skip < 20 * (p + 1):
        return None
    m = model_trajectory(log, config, np.asarray(theta, dtype=float))
    if m is None:
        return None
    lowpass = lambda s: zero_phase_lowpass(np.asarray(s, dtype=float), cutoff, 1.0 / h, 4)  # noqa: E731
    xf = lowpass(x)
    vf = central_difference(xf, h)
    y = central_difference(vf, h)
    u = align_held_input(u_raw, "zoh")
    vm = np.asarray(m[1], dtype=float)
    rows = slice(skip, x.size - skip)
    y = y[rows]
    phi = config.plant.phi
    base = _columns(phi, x, vf, vm, u, lowpass)[rows]

    # the model's fit by a QR factorisation; a candidate column c adds to it its part z orthogonal to the model's
    # columns, which removes (r0 . z)^2 / (z . z) from the residual's sum of squares (one Gram-Schmidt step)
    q, _ = np.linalg.qr(base)
    r0 = y - q @ (q.T @ y)
    rss0 = float(r0 @ r0)
    yy = float(y @ y)
    if not (rss0 > 0 and yy > 0):
        return LackOfFit({}, {}, None, cutoff)
    explained, relative = {}, {}
    for text in candidates(phi, float(np.sqrt(np.mean(vf * vf)))):
        c = _columns(Regressor.parse([text]), x, vf, vm, u, lowpass)[rows, 0]
        z = c - q @ (q.T @ c)
        zz = float(z @ z)
        # a candidate the model's columns already span (to round-off) explains nothing
        drop = float(r0 @ z) ** 2 / zz if zz > 1e-12 * float(c @ c) else 0.0
        explained[text] = drop / rss0
        relative[text] = math.sqrt(drop / yy)
    best = max(explained, key=explained.get) if explained else None
    return LackOfFit(explained, relative, best, cutoff)
