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
(:func:`candidates`): a constant, ``x, x^2, x^3, sin x, cos x``, ``x', x'^3``, a quadratic drag ``x' |x'|``, three frictions
``tanh(K x')`` with ``K rms(x') = 35, 7, 1.5`` (sharp, middle, soft), and the input; a candidate of
the same signal and function as a model term (any scale) is left out, and a friction candidate within
a factor 2.2 of the sharpness of a model's friction term (``tanh``, ``atan``, ``sign``; ``abs`` is even
and is not one).  :func:`servoid.assessment.assess` skips the test where the excitation check fires or
the batch LS it leans on did not settle (a batch LS that failed on a correct model leaves a residual a
candidate explains).

The position's periodic candidates (:func:`periodic_grid`, :func:`_periodic_search`): a cogging force (a motor's
slot or pole period, ``2 pi / N`` in its angle; a linear motor's magnet pitch), a position-dependent friction or an
encoder's eccentricity is ``sin(k x + phase)``, which ``sin x, cos x`` and the polynomials do not fit.  The pair
``sin(k x), cos(k x)`` is added for each ``k`` of a grid that the record resolves, whatever the position's units
(nothing assumes radians): from 2 periods over the position's range ``R`` (rows of the regression) to the shortest
spatial period the low-pass still passes on a tenth of the samples (``2 pi f_c / k`` above the 10th percentile of
``|D LP[x]|``: the force of a short period shows where the axis moves slowly) and at least 8 sensor steps long,
``pi / R`` apart (columns decorrelate at ``dk ~ 2 pi / R`` whatever ``k`` is), at most 400 points; a model's own
``sin(k0 x)`` or ``cos(k0 x)`` replaces the grid points within a step of it.  The replay's share is subtracted at the
record's 8 best grid points; the 3 best of those net are refined (golden section between the grid's neighbours), and
the best named, ``k`` to 3 digits and the share computed at that text, which parses as a regressor term: one of the
pair alone where it explains 90 % of the pair's share, else both.  The thresholds are the library's; the many
columns raise what chance explains on a correct model (zoo seeds 1 and 5, 84 correct models where the test runs: the
best share 0.022 before, 0.103 with the grid; 0.146 before the short-record bound), still below ``MIN_EXPLAINED``;
a cogging term added to those plants' true models (3-30 periods over the range, 5-30 % of the largest force) is
named on 71 of the 78 records where the test runs, ``k`` within 5 % (``docs/uncertainty.md``).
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

__all__ = ["LackOfFit", "lack_of_fit", "candidates", "periodic_grid", "MIN_EXPLAINED", "MIN_RELATIVE"]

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
    periodic : the best periodic candidate (see :func:`_periodic_search`): its ``label`` (the key in ``explained``),
        ``terms`` (one or both of ``sin(k*position)``, ``cos(k*position)``), ``share``, ``relative``, ``k``,
        ``period`` (``2 pi / k``), ``periods`` (over the record's range) and ``grid`` (first and last ``k``, points);
        None when the record covers too few periods.
    fit : the regression's own estimate of the model's parameters on the record (empty where it did not run): where
        ``theta_gap`` is large the estimates given are not the record's (another plant's, or off), and the test is
        better run again with these (:func:`servoid.validation.validate` does).
    """

    explained: dict
    relative: dict
    best: str | None
    cutoff_hz: float
    theta_gap: float = 0.0
    periodic: dict | None = None
    fit: tuple = ()

    @property
    def missing(self) -> bool:
        """Whether the best candidate passes both thresholds (:data:`MIN_EXPLAINED`, :data:`MIN_RELATIVE`)."""
        return (self.best is not None and self.explained[self.best] >= MIN_EXPLAINED
                and self.relative[self.best] >= MIN_RELATIVE)

    def message(self) -> str:
        term = self.best
        hint = {"tanh(": " (Coulomb-like friction; sign(velocity) or a tanh of another sharpness may fit better)",
                "velocity*abs(": " (a quadratic drag, as of a fan, a propeller or a fluid)"}.get(
            next((k for k in ("tanh(", "velocity*abs(") if term.startswith(k)), None), "")
        names, verb, add = f"'{term}'", "explains", "the term, or one like it"
        per = self.periodic
        if per is not None and term == per["label"]:
            names = " and ".join(f"'{t}'" for t in per["terms"])
            if len(per["terms"]) > 1:
                verb, add = "explain", "the terms, or ones like them"
            hint = (f" (a force periodic in the position, such as cogging, a position-dependent friction or an "
                    f"encoder's eccentricity: a period of {per['period']:.3g} in the position's units, "
                    f"{per['periods']:.3g} periods over the record's range)")
        return (f"the model may be missing a term: {names}{hint} added to the regressor {verb} "
                f"{100 * self.explained[term]:.0f} % of the residual of the record's equation error "
                f"({100 * self.relative[term]:.2g} % of the acceleration's rms); the estimates absorb what the model "
                f"lacks and can be off by much more than their std: add {add}, and identify again")

    def details(self) -> dict:
        return {"explained": {k: float(v) for k, v in self.explained.items()},
                "relative": {k: float(v) for k, v in self.relative.items()},
                "best": self.best, "cutoff_hz": float(self.cutoff_hz), "theta_gap": float(self.theta_gap),
                "missing": bool(self.missing),
                "periodic": None if self.periodic is None else
                {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.periodic.items()}}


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
               "velocity^3", "velocity*abs(velocity)"]
    # the model's friction terms' sharpness in units of 1 / rms velocity (sign: infinitely sharp)
    have_k = [math.inf if t.func == 1 + FUNCTIONS.index("sign") else abs(t.scale) * vr
              for t in regressor.terms if t.signal == 1 and t.func in _FRICTION_FUNCS and t.power == 1]
    for k in FRICTION_SHARPNESS:
        if not any(k / SHARPNESS_BAND <= kk <= k * SHARPNESS_BAND for kk in have_k):
            library.append(f"tanh({float(f'{k / vr:.3g}')!r}*velocity)")
    library.append("input")
    have = {t.shape for t in regressor.terms}
    out = []
    for text in library:
        t = parse_term(text)
        if t.func not in _FRICTION_FUNCS and t.shape in have:
            continue
        out.append(text)
    return out


#: The position's periodic candidates, ``sin(k x)`` and ``cos(k x)`` as one pair for each ``k`` of a grid (a cogging
#: force, a position-dependent friction, an encoder's eccentricity; the phase unknown): from this many periods over
#: the record's position range ...
PERIODIC_MIN_PERIODS = 2.0
#: ... to the shortest spatial period that the low-pass passes on this share of the record's samples (those slower
#: than ``2 pi f_c / k``: the force of a short period shows where the axis moves slowly, at reversals and stops; on
#: zoo seeds 1 and 5 a missing cogging explained 0.4-1.0 of the residual where 5-60 % of the samples were that
#: slow, and ``k rms(x') / 2 pi = f_c``, a bound at the rms speed, left out 44 of 78) ...
PERIODIC_SLOW_SHARE = 0.1
#: ... and at least this many sensor steps, this many periods over the range apart: two such columns over a position
#: range ``R`` decorrelate at ``dk ~ 2 pi / R`` whatever ``k`` is (the lobe of a missing ``sin(8 x)`` on a review's
#: 5.3 rad record: 0.6 of its share at ``dk = 0.5``, 0.1 at ``dk = 1``), so the grid is even in ``k`` (a geometric
#: one would be too coarse at a large ``k`` or too fine at a small one) with half that spacing: at least 0.8 of the
#: lobe's top on a grid point, the top then found by a golden-section search between its neighbours.
PERIODIC_MIN_STEPS = 8.0
PERIODIC_STEP_PERIODS = 0.5
#: At most this many grid points (the lowest ``k``): a record that rests long has a low speed quantile.
PERIODIC_MAX = 400
#: The periodic candidates' blocks hold at most this many samples times pairs (:meth:`_Regression.periodic_drops`): 64
#: pairs up to 32768 samples (the zoo's 30 s at 1 kHz), 2 pairs for 10^6 samples (about 130 MB a block).
PERIODIC_BLOCK_VALUES = 1 << 21
#: ... and fewer on a short record: of ``M`` pairs on a white residual of ``n = 2 f_c T`` independent samples (the
#: low-passed record's), chance gives the best about ``(2 + 2 ln M) / n`` of the residual, so ``M`` is held to
#: where that is at most this (a correct model on an 8 s record, ``n = 101``, 73 pairs: 0.111 against 0.10 so
#: estimated; the bound leaves it 39 pairs, the best of them the same).
PERIODIC_CHANCE = 0.1
#: The replay's share is subtracted at the record's this many best grid points (local maxima).
PERIODIC_PEAKS = 8
#: ... and the best this many of those refined (see :func:`_periodic_search`).
PERIODIC_REFINED = 3
#: One of the pair is named alone when it explains at least this share of what the pair explains.
PERIODIC_ALONE = 0.9


def _periodic_scales(regressor: Regressor) -> list[float]:
    """The scales ``k`` of the model's own ``sin(k x)`` and ``cos(k x)`` terms."""
    return sorted({abs(t.scale) for t in regressor.terms if t.signal == 0 and t.func in (1, 2) and t.power == 1})


def periodic_grid(position_range: float, slow_speed: float, cutoff_hz: float, regressor: Regressor,
                  sensor_step: float = 0.0, independent: float = math.inf) -> np.ndarray:
    """The grid of ``k`` of the periodic candidates (see :data:`PERIODIC_MIN_PERIODS`), ``slow_speed`` the speed
    below which the record spends :data:`PERIODIC_SLOW_SHARE` of its samples; a grid point within one step of a
    model's own ``sin(k0 x)`` or ``cos(k0 x)`` is replaced by ``k0`` (the pair there adds what the model's one
    function leaves, the other phase); ``independent`` the record's independent samples (``2 f_c T``, see
    :data:`PERIODIC_CHANCE`).  Empty where the record covers too few periods, or is too short to test one pair."""
    r, vs = float(position_range), float(slow_speed)
    if not (r > 0 and math.isfinite(r) and vs >= 0 and cutoff_hz > 0):
        return np.empty(0)
    dk = 2.0 * math.pi * PERIODIC_STEP_PERIODS / r
    k_lo = 2.0 * math.pi * PERIODIC_MIN_PERIODS / r
    k_hi = 2.0 * math.pi * cutoff_hz / vs if vs > 0 else math.inf
    if sensor_step > 0:
        k_hi = min(k_hi, 2.0 * math.pi / (PERIODIC_MIN_STEPS * sensor_step))
    if k_hi < k_lo:
        return np.empty(0)
    n = PERIODIC_MAX if not math.isfinite(k_hi) else min(int(math.floor((k_hi - k_lo) / dk)) + 1, PERIODIC_MAX)
    if math.isfinite(independent):
        n = min(n, int(math.floor(math.exp(min((PERIODIC_CHANCE * independent - 2.0) / 2.0, 700.0)))))
    if n < 1:
        return np.empty(0)
    grid = k_lo + dk * np.arange(n)
    own = [k for k in _periodic_scales(regressor) if k_lo - dk <= k <= grid[-1] + dk]
    for k0 in own:
        grid = grid[np.abs(grid - k0) >= dk]
    return np.sort(np.concatenate([grid, own])) if own else grid


def _periodic_texts(k: float) -> tuple[str, str]:
    """``sin(k x)`` and ``cos(k x)`` as regressor terms, ``k`` to 3 digits (see :func:`_named_k`)."""
    s = repr(float(k))
    return f"sin({s}*position)", f"cos({s}*position)"


def _named_k(k: float, own) -> float:
    """``k`` as the warning names it: to 3 digits, or exactly a model's own scale."""
    return float(k) if k in own else float(f"{k:.3g}")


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


def _sin_cos_rows(ks: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``(2m, N)``: ``sin(k_j x)`` in rows ``0..m-1``, ``cos(k_j x)`` in rows ``m..2m-1``.  On an even grid (the
    periodic candidates' own, ``k_j = k_0 + j dk``) by the angle-addition recurrence
    ``sin(k_{j+1} x) = sin(k_j x) cos(dk x) + cos(k_j x) sin(dk x)``, ``cos(k_{j+1} x) = cos(k_j x) cos(dk x) -
    sin(k_j x) sin(dk x)``: four products a row instead of two transcendental functions (a block of 64 pairs on a
    30 s record, a third of the search's time), its rounding ``j`` units of the last place after ``j`` rows."""
    m = ks.size
    out = np.empty((2 * m, x.size))
    d = np.diff(ks)
    if m < 3 or not np.allclose(d, d[0], rtol=1e-12, atol=0.0):
        arg = np.outer(ks, x)
        np.sin(arg, out=out[:m])
        np.cos(arg, out=out[m:])
        return out
    sd, cd = np.sin(d[0] * x), np.cos(d[0] * x)
    out[0], out[m] = np.sin(ks[0] * x), np.cos(ks[0] * x)
    for j in range(m - 1):
        s0, c0 = out[j], out[m + j]
        np.multiply(s0, cd, out=out[j + 1])
        out[j + 1] += c0 * sd
        np.multiply(c0, cd, out=out[m + j + 1])
        out[m + j + 1] -= s0 * sd
    return out


class _Regression:
    """The equation error of one record (the module docstring's ``y`` and ``X``), fitted with the model's terms;
    :meth:`drop` is what a candidate removes from its residual's sum of squares."""

    def __init__(self, x, u, v_model, regressor, h, cutoff, rows):
        self.lowpass = lambda s: zero_phase_lowpass(np.asarray(s, dtype=float), cutoff, 1.0 / h, 4)  # noqa: E731
        xf = self.lowpass(x)
        self.vf = central_difference(xf, h)
        self.y = central_difference(self.vf, h)[rows]
        self.x, self.u, self.vm, self.rows, self.h = x, u, v_model, rows, h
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

    def periodic_drops(self, ks, block: int = 64) -> np.ndarray:
        """What ``sin(k x)`` and ``cos(k x)`` remove from the residual's sum of squares, for each ``k`` of ``ks``:
        rows ``(pair, sin alone, cos alone)``; a column the model's columns span (its own ``sin(k x)``) adds nothing
        and the pair is the other alone.  ``block`` pairs are filtered at once, fewer on a long record (at most
        :data:`PERIODIC_BLOCK_VALUES` values a block: two (N, 2 block) arrays live at once, and were 3.8 GB for a
        review's 10^6 samples at 64 pairs)."""
        ks = np.atleast_1d(np.asarray(ks, dtype=float))
        block = max(1, min(int(block), PERIODIC_BLOCK_VALUES // max(self.x.size, 1)))
        out = np.zeros((3, ks.size))
        for lo in range(0, ks.size, block):
            kb = ks[lo:lo + block]
            m = kb.size
            # (2m, N) in C order is (N, 2m) in Fortran order: the low-pass along axis 0 is 15 times faster on it
            c = self.lowpass(_sin_cos_rows(kb, self.x).T)[self.rows]
            # the projection by einsum: a threaded BLAS product of these tall blocks is 50 times slower on a loaded
            # machine (1.5 s against 0.025 s for 30000 x 64 on 2 busy cores)
            cc0 = np.einsum("ij,ij->j", c, c)
            # z = c - q q^T c written over the product, and c let go: two (N, 2 block) arrays live here, not three
            z = np.einsum("ij,jk->ik", self.q, np.einsum("ij,ik->jk", self.q, c))
            z = np.subtract(c, z, out=z)
            c = None
            zz = np.einsum("ij,ij->j", z, z)
            rz = self.r0 @ z
            live = zz > 1e-12 * cc0
            single = np.where(live, rz * rz / np.where(live, zz, 1.0), 0.0)
            ss, cc, rs, rc = zz[:m], zz[m:], rz[:m], rz[m:]
            sc = np.einsum("ij,ij->j", z[:, :m], z[:, m:])
            det = ss * cc - sc * sc
            both = live[:m] & live[m:] & (det > 1e-9 * ss * cc)
            pair = np.where(both, (rs * rs * cc - 2.0 * rs * rc * sc + rc * rc * ss) / np.where(both, det, 1.0),
                            np.maximum(single[:m], single[m:]))
            out[0, lo:lo + m] = np.maximum(pair, np.maximum(single[:m], single[m:]))
            out[1, lo:lo + m] = single[:m]
            out[2, lo:lo + m] = single[m:]
        return out


def _periodic_search(record: _Regression, twin: _Regression, regressor: Regressor, cutoff: float,
                     sensor_step: float) -> dict | None:
    """The best periodic candidate (see :data:`PERIODIC_MIN_PERIODS`): of the record's :data:`PERIODIC_PEAKS` best
    grid points, the :data:`PERIODIC_REFINED` that explain most net of the replay's refined on the record by a
    golden-section search between the grid's neighbours and rounded to 3 digits, and of those the one that explains
    most net of the replay's; ``{"label", "terms", "share", "relative", "k",
    ...}`` or None (no grid)."""
    xr = record.x[record.rows]
    span = float(np.max(xr) - np.min(xr))
    slow = float(np.quantile(np.abs(record.vf[record.rows]), PERIODIC_SLOW_SHARE))
    independent = 2.0 * cutoff * xr.size * record.h
    grid = periodic_grid(span, slow, cutoff, regressor, sensor_step, independent)
    if grid.size == 0:
        return None
    raw = record.periodic_drops(grid)[0]
    # the record's local maxima, best first; the replay's share at those (what the regression's own error explains)
    peak = np.flatnonzero((raw >= np.r_[-np.inf, raw[:-1]]) & (raw >= np.r_[raw[1:], -np.inf]))
    peak = peak[np.argsort(-raw[peak])][:PERIODIC_PEAKS]
    net = np.maximum(raw[peak] - twin.periodic_drops(grid[peak])[0], 0.0)
    own = _periodic_scales(regressor)
    dk = float(grid[1] - grid[0]) if grid.size > 1 else 0.25 * float(grid[0])

    def refine(i):
        # the lobe's top between the grid's neighbours (a golden-section search on the record's share)
        k = float(grid[i])
        if k in own:
            return k
        lo, hi = max(float(grid[i - 1]) if i > 0 else k - dk, 0.5 * k), float(grid[i + 1]) if i + 1 < grid.size \
            else k + dk

        def f(kk):
            return -float(record.periodic_drops([kk])[0, 0])
        g = (math.sqrt(5.0) - 1.0) / 2.0
        a, b = lo, hi
        c1, c2 = b - g * (b - a), a + g * (b - a)
        f1, f2 = f(c1), f(c2)
        while b - a > 2e-3 * k:
            if f1 < f2:
                b, c2, f2 = c2, c1, f1
                c1 = b - g * (b - a)
                f1 = f(c1)
            else:
                a, c1, f1 = c1, c2, f2
                c2 = a + g * (b - a)
                f2 = f(c2)
        return (c1 if f1 < f2 else c2) if -min(f1, f2) > raw[i] else k

    # the best few peaks refined (at a large k the record shows the force only where it is slow, at a few
    # reversals, and a neighbouring lobe may top the grid), the one that explains most net of the replay named
    top = peak[np.argsort(-net)][:PERIODIC_REFINED]
    ks = np.array([_named_k(refine(int(i)), own) for i in top])
    k = float(ks[int(np.argmax(record.periodic_drops(ks)[0] - twin.periodic_drops(ks)[0]))])
    sin_t, cos_t = _periodic_texts(k)
    k = parse_term(sin_t).scale   # the drops at the named k, as the user pastes it
    d = np.maximum(record.periodic_drops([k])[:, 0] - twin.periodic_drops([k])[:, 0], 0.0)
    if max(d[1], d[2]) >= PERIODIC_ALONE * d[0]:
        terms = (sin_t,) if d[1] >= d[2] else (cos_t,)
        drop = max(d[1], d[2])
    else:
        terms, drop = (sin_t, cos_t), d[0]
    return {"label": ", ".join(terms), "terms": terms, "share": drop / record.rss0,
            "relative": math.sqrt(drop / record.yy), "k": k, "period": 2.0 * math.pi / k,
            "periods": span * k / (2.0 * math.pi), "grid": [float(grid[0]), float(grid[-1]), int(grid.size)]}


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
        return LackOfFit({}, {}, None, cutoff, gap, fit=tuple(map(float, record.theta)))
    explained, relative = {}, {}
    for text in candidates(phi, float(np.sqrt(np.mean(record.vf * record.vf)))):
        drop = max(record.drop(text) - twin.drop(text), 0.0)
        explained[text] = drop / record.rss0
        relative[text] = math.sqrt(drop / record.yy)
    periodic = _periodic_search(record, twin, phi, cutoff, float(getattr(config.sensor, "step", 0.0) or 0.0))
    if periodic is not None:
        explained[periodic["label"]] = periodic["share"]
        relative[periodic["label"]] = periodic["relative"]
    best = max(explained, key=explained.get) if explained else None
    return LackOfFit(explained, relative, best, cutoff, gap, periodic, tuple(map(float, record.theta)))
