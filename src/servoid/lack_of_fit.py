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
noise.  With ``RSS_0`` the residual sum of squares of the model's terms, ``Delta_c`` what the
candidate ``c`` removes from it, and ``Delta_c^m`` what it removes from the same regression run on the
model's own noise-free replay (which has exactly the model's terms: what a candidate explains there is the
regression's own error, e.g. a sharp friction switching inside a sample at a low sample rate, which
the position's candidates then fit),

.. math::

    f_c = \max(\Delta_c - \Delta_c^m, 0) / \mathrm{RSS}_0, \qquad
    \rho_c = \sqrt{\max(\Delta_c - \Delta_c^m, 0) / \lVert y \rVert^2}:

the share of the residual the candidate explains and its size against the acceleration's.  The
warning fires for the best candidate when ``f_c >= MIN_EXPLAINED`` and ``rho_c >= MIN_RELATIVE``
(the second keeps a round-off residual of an exact record from counting).  The library
(:func:`candidates`): a constant, ``x, x^2, x^3, sin x, cos x``, ``x', x'^3``, three frictions
``tanh(K x')`` with ``K rms(x') = 35, 7, 1.5`` (sharp, middle, soft), and the input; a candidate of
the same signal and function as a model term (any scale) is left out, and a friction candidate within
a factor 2.2 of the sharpness of a model's friction term (``tanh``, ``atan``, ``sign``; ``abs`` is even
and is not one).  :func:`servoid.assessment.assess` skips the test where the excitation check fires or
the batch LS it leans on did not settle (a batch LS that failed on a correct model leaves a residual a
candidate explains).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .assembly import corrected_cutoff_hz, method_gains
from .derivatives.offline import central_difference, zero_phase_lowpass
from .estimators.batch import align_held_input
from .models.terms import CONSTANT, FUNCTIONS, Regressor, parse_term
from .simulation.twins import model_trajectory

__all__ = ["LackOfFit", "lack_of_fit", "candidates", "MIN_EXPLAINED", "MIN_RELATIVE"]

#: A candidate counts when it explains at least this share of the residual's sum of squares.  On the correct
#: models of zoo seed 1 (48 plants) the best candidate explained at most 0.16 (0.019 but on one plant whose batch LS
#: failed); on review 2's 16 cases of a missing term the best explained 0.48-1.0 on 15 (the sixteenth, a small
#: missing cubic damping, leaves its estimates within 1 %); docs/uncertainty.md has the checks on other seeds.
MIN_EXPLAINED = 0.3
#: ... and when what it explains is at least this share of the acceleration's rms (correct models with ideal
#: sensors: at most 1.8e-3, at explained shares below 0.06; the smallest missing term above: 5.6e-3).
MIN_RELATIVE = 1e-3


@dataclass(frozen=True)
class LackOfFit:
    """Result of :func:`lack_of_fit`.

    Attributes
    ----------
    explained : {term: f_c}, the share of the residual each candidate explains.
    relative : {term: rho_c}, what it explains against the acceleration's rms.
    best : the candidate with the largest ``f_c`` (None when there is none).
    cutoff_hz : the low-pass cut-off of the regression.
    theta_gap : the largest relative difference between the regression's own estimate and the estimates given
        (the batch LS's), for the record.
    """

    explained: dict
    relative: dict
    best: str | None
    cutoff_hz: float
    theta_gap: float = 0.0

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
                "best": self.best, "cutoff_hz": float(self.cutoff_hz), "theta_gap": float(self.theta_gap),
                "missing": bool(self.missing)}


#: The friction functions: odd and saturating (``abs`` is even: a model with ``abs(velocity)`` has no Coulomb term).
_FRICTION_FUNCS = tuple(1 + FUNCTIONS.index(f) for f in ("tanh", "sign", "atan"))
#: Three friction candidates, ``tanh(K x')`` with ``K`` these over the rms velocity: a sharp (Coulomb), a middle
#: and a soft one (a friction that saturates slowly, beside a sharp one); each is left out where the model has a
#: friction term within :data:`SHARPNESS_BAND` of it.
FRICTION_SHARPNESS = (35.0, 7.0, 1.5)
SHARPNESS_BAND = 2.2


def candidates(regressor: Regressor, velocity_rms: float) -> list[str]:
    """The library's terms that the model does not have (see the module docstring)."""
    vr = velocity_rms if velocity_rms > 0 and math.isfinite(velocity_rms) else 1.0
    library = ["1", "position", "position^2", "position^3", "sin(position)", "cos(position)", "velocity",
               "velocity^3"]
    # the model's friction terms' sharpness in units of 1 / rms velocity (sign: infinitely sharp)
    have_k = [math.inf if t.func == 1 + FUNCTIONS.index("sign") else abs(t.scale) * vr
              for t in regressor.terms if t.signal == 1 and t.func in _FRICTION_FUNCS]
    for k in FRICTION_SHARPNESS:
        if not any(k / SHARPNESS_BAND <= kk <= k * SHARPNESS_BAND for kk in have_k):
            library.append(f"tanh({float(f'{k / vr:.3g}')!r}*velocity)")
    library.append("input")
    have = {(t.signal, t.func, t.power if t.func == 0 else 0) for t in regressor.terms}
    out = []
    for text in library:
        t = parse_term(text)
        if t.func not in _FRICTION_FUNCS and (t.signal, t.func, t.power if t.func == 0 else 0) in have:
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


class _Regression:
    """The equation error of one record (the module docstring's ``y`` and ``X``), fitted with the model's terms;
    :meth:`drop` is what a candidate removes from its residual's sum of squares."""

    def __init__(self, x, u, v_model, regressor, h, cutoff, rows):
        self.lowpass = lambda s: zero_phase_lowpass(np.asarray(s, dtype=float), cutoff, 1.0 / h, 4)  # noqa: E731
        xf = self.lowpass(x)
        self.vf = central_difference(xf, h)
        self.y = central_difference(self.vf, h)[rows]
        self.x, self.u, self.vm, self.rows = x, u, v_model, rows
        base = _columns(regressor, x, self.vf, v_model, u, self.lowpass)[rows]
        # the model's fit by a QR factorisation; a candidate column c adds to it its part z orthogonal to the
        # model's columns, which removes (r0 . z)^2 / (z . z) from the residual's sum of squares (a Gram-Schmidt step)
        self.q, rr = np.linalg.qr(base)
        self.theta = np.linalg.lstsq(rr, self.q.T @ self.y, rcond=None)[0]
        self.r0 = self.y - self.q @ (self.q.T @ self.y)
        self.rss0 = float(self.r0 @ self.r0)
        self.yy = float(self.y @ self.y)

    def drop(self, text: str) -> float:
        c = _columns(Regressor.parse([text]), self.x, self.vf, self.vm, self.u, self.lowpass)[self.rows, 0]
        z = c - self.q @ (self.q.T @ c)
        zz = float(z @ z)
        # a candidate the model's columns already span (to round-off) explains nothing
        return float(self.r0 @ z) ** 2 / zz if zz > 1e-12 * float(c @ c) else 0.0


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
    theta = np.asarray(theta, dtype=float)
    m = model_trajectory(log, config, theta)
    if m is None:
        return None
    rows = slice(skip, x.size - skip)
    phi = config.plant.phi
    vm = np.asarray(m[1], dtype=float)
    record = _Regression(x, align_held_input(u_raw, "zoh"), vm, phi, h, cutoff, rows)
    # the model's own noise-free replay through the same regression: what a candidate explains there is the
    # regression's own error (a sharp friction switching inside a sample at a low rate), not a missing term
    twin = _Regression(np.asarray(m[0], dtype=float), align_held_input(np.asarray(m[3], dtype=float), "zoh"), vm,
                       phi, h, cutoff, rows)
    # the regression's own estimate against the one it was given: far apart, its velocity comes from a model that
    # does not fit the record, and a candidate would explain that
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = float(np.max(np.abs(record.theta - theta) / np.abs(theta))) if p else 0.0
    if not (record.rss0 > 0 and record.yy > 0):
        return LackOfFit({}, {}, None, cutoff, gap)
    explained, relative = {}, {}
    for text in candidates(phi, float(np.sqrt(np.mean(record.vf * record.vf)))):
        drop = max(record.drop(text) - twin.drop(text), 0.0)
        explained[text] = drop / record.rss0
        relative[text] = math.sqrt(drop / record.yy)
    best = max(explained, key=explained.get) if explained else None
    return LackOfFit(explained, relative, best, cutoff, gap)
