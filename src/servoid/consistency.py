r"""Does the record agree with the configuration's loop?  The controller and the reference velocity.

Every method leans on the configured controller: the proposed family runs its estimation system in its own copy of
the PD loop (it never reads the logged input), the model-corrected batch LS and the simulated twins replay the
record's loop with it, and the plant regressions (RLS, Kalman, gradients) read the logged input as the plant's.  A
log whose input is not what the configured law gives from the logged position and reference (a negated or dead
input channel, other gains, another velocity source) identifies a loop that is not the machine's, and nothing in a
method's own residual says so.  :func:`controller_consistency` says so, naming what matches better.

The check
---------
The command the configured law gives over the record (:func:`servoid.control.pd.pd_command`, the project's own
law, with its saturation and the log's ``additive_input`` added before it as the simulator adds it) is compared
with the logged input after the law's start-up (its first :data:`STARTUP_SAMPLES` samples):

.. math:: m = \operatorname{rms}(u - u_{\mathrm{law}}) / \operatorname{rms}(u).

The same is done for every velocity source the law supports (``"state"`` reads the log's ``true_velocity``, or,
without it, a central difference of the position) and for the other ``reference_velocity`` setting; and a
least-squares fit of ``kp`` and ``kd`` to the logged input gives each of these laws' best mismatch ``m_fit``.  With a
configured saturation every comparison leaves out the samples the log shows at the limit (there the input says only
that the command was beyond it) and reads the law unclipped on the rest; a log flat at an extreme with no saturation
configured (:func:`flat_top`) is checked with the law clipped there, and ``[controller] saturation`` named.

What the measurement can tell: the law is recomputed from the logged position, so a position that is not exactly
the one the controller read (another reading of the encoder, a velocity the log does not hold) moves the command
by the position's uncertainty ``sigma = sqrt(step^2 / 12 + noise_std^2)`` (``[sensor]``) through the law,

.. math:: f = \sqrt{(k_p \sigma)^2 + (k_d \sigma g / h)^2} / \operatorname{rms}(u),

``g`` the velocity's gain on white position noise (``sqrt 2`` for the backward difference, ``sqrt 2 / 2`` for
``difference2`` and for the central difference that stands in for a ``"state"`` velocity; 0 for a ``"state"``
law checked on the log's own ``true_velocity``, with ``kp sigma`` then 0 as well: a simulated log is the law's
own record).  On a log that *is* the controller's record the law is reproduced to the file's digits, far below
``f``; the threshold of each law is

.. math:: T = \max(M_{\min},\ K \min(m_{\mathrm{fit}}, f)),

:data:`MISMATCH_MIN` and :data:`FLOOR_MULTIPLE`: the record shows how well a PD law of that structure can
reproduce it (``m_fit``), and ``f`` caps what is excused by the position's uncertainty, so that a command that is
no PD law at all is not excused by its own misfit.  The configured law is consistent when ``m <= T`` and no other
law matches ``K`` times better within its own threshold.  Measured (``docs/uncertainty.md``): the review's belt
axis 6e-7 % (``f`` 90 %: the log is the controller's own), ``kp = 10`` instead of 9 4.2 %, ``kd = 0.5``
instead of 0.7 26 %, the input negated 200 %, the EMPS record 0.237 % (``f`` 0.166 %, ``T`` 0.50 %), every
example and zoo plant at round-off.

When it is not, the warning names, in this order, the first that explains the input: a constant input (a dead or
mis-mapped channel), a saturation the configuration omits, the input's sign (``u = -u_law``), another
``velocity_source`` or ``reference_velocity`` with the configured gains, a least-squares fit of ``kp`` and ``kd``
("the logged input fits kp = 9, kd = 0.7; the configuration has kp = 10"), or none of them (the command is not a PD
law: its best fit is given).

The reference velocity
----------------------
:func:`reference_velocity_check`: the logged ``reference_velocity`` against the central difference of the logged
``reference``, by their least-squares ratio: outside ``1 +/- REFERENCE_RATE_TOLERANCE``, or a residual above
:data:`REFERENCE_RATE_RESIDUAL` of the column's rms, it warns, naming the column and the ratio (1000 is a
millisecond clock whose rates are per second, ``[log] rate_time_scale`` forgotten).  The controller check then
reads the reference's derivative in place of the column, so that it tests the controller, not the column.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .control.pd import VELOCITY_SOURCES, PDConfig, pd_command
from .control.reference import LINE_FLOOR, SinesReference, spectral_lines
from .derivatives.offline import zero_phase_lowpass
from .estimators.registry import METHODS
from .io.log import mixed_axes
from .sensing.encoder import DEGREES_TOLERANCE, position_unit, quantize

__all__ = ["ControllerCheck", "controller_consistency", "reference_velocity_check", "log_checks", "flat_top",
           "MISMATCH_MIN", "FLOOR_MULTIPLE", "STARTUP_SAMPLES", "REFERENCE_RATE_TOLERANCE", "REFERENCE_RATE_RESIDUAL",
           "SLOW_SHARE", "slow_cutoff_hz", "velocity_noise_gain", "reference_jumps", "JUMP_FACTOR", "JUMP_SHARE",
           "tracking_factor", "TRACKING_UNITS_FACTOR", "reference_sines_check", "REFERENCE_SINES_TOLERANCE"]

#: The smallest relative rms mismatch of the logged input and the configured law that warns (1 %).
MISMATCH_MIN = 0.01
#: A law is consistent within this many times the smaller of its own best fit and the position's uncertainty
#: through the law; another law must match this many times better to be named.
FLOOR_MULTIPLE = 3.0
#: Samples of the law's start-up left out (the difference velocities read 0 before their memory is filled).
STARTUP_SAMPLES = 2
#: The slow part of a mismatch lies below this share of the sampling rate (20 Hz at 1 kHz): the position's
#: quantization reaches the command mostly through the differenced velocity, above it; a wrong gain, a sign, a
#: feed-forward not in the log are in the loop's band, below it.
SLOW_SHARE = 0.02
#: The logged reference velocity may differ from the reference's derivative by this share of it ...
REFERENCE_RATE_TOLERANCE = 0.1
#: ... and leave at most this share of its rms unexplained by a common scale.
REFERENCE_RATE_RESIDUAL = 0.3
#: A change of the reference more than this many times both its neighbours' is a jump (a step of the set point) ...
JUMP_FACTOR = 20.0
#: ... where such changes are at most this share of the samples (:func:`reference_jumps`).
JUMP_SHARE = 0.01


def _num(v: float, digits: int = 3) -> str:
    v = float(v)
    if not math.isfinite(v):
        return "infinite"
    return f"{v:.{digits}g}"


def _pct(v: float) -> str:
    return _num(100.0 * v, 2) + " %"


def _column(config, field_name: str) -> str:
    """How a log field is mapped, for a message: ``'dac_V' ([log] input)``."""
    cols = getattr(getattr(config, "log", None), "columns", None) or {}
    return f"'{cols.get(field_name, field_name)}' ([log] {field_name})"


@dataclass
class _Law:
    """One candidate law: its structure, its mismatch with the configured gains and its best fit (relative to the
    input's rms; ``slow``: the part below :func:`slow_cutoff_hz`)."""

    velocity_source: str
    reference_velocity: bool
    mismatch: float
    slow: float
    negated_slow: float
    floor: float
    floor_slow: float
    noise: float = math.inf
    band: float = 1.0
    fit_kp: float = math.nan
    fit_kd: float = math.nan
    fit_mismatch: float = math.inf
    fit_slow: float = math.inf

    @property
    def threshold(self) -> float:
        """For the whole mismatch: ``max(MISMATCH_MIN, K min(noise, floor))``."""
        return max(MISMATCH_MIN, FLOOR_MULTIPLE * min(self.noise, self.floor))

    @property
    def threshold_slow(self) -> float:
        """For the slow part: the record's noise (the fast part of this law's residual) carried into the slow band
        as the position's noise through the law's velocity is, capped by the position's uncertainty there."""
        return max(MISMATCH_MIN, FLOOR_MULTIPLE * min(self.noise * self.band, self.floor_slow))

    def details(self) -> dict:
        return {"velocity_source": self.velocity_source, "reference_velocity": self.reference_velocity,
                "mismatch": float(self.mismatch), "slow": float(self.slow), "negated_slow": float(self.negated_slow),
                "floor": float(self.floor), "floor_slow": float(self.floor_slow), "noise": float(self.noise),
                "threshold": float(self.threshold), "threshold_slow": float(self.threshold_slow),
                "fit": {"kp": float(self.fit_kp), "kd": float(self.fit_kd), "mismatch": float(self.fit_mismatch),
                        "slow": float(self.fit_slow)}}


@dataclass
class ControllerCheck:
    """Result of :func:`controller_consistency`.

    Attributes
    ----------
    mismatch : float
        ``rms(u - u_law) / rms(u)`` of the configured law (inf for a constant input).
    threshold : float
        The configured law's threshold ``T`` (module docstring).
    floor : float
        The position's uncertainty through the configured law, relative to ``rms(u)``.
    consistent : bool
        No warning.
    warning : str or None
        The message, naming the field, the value and the fix.
    laws : list of dict
        Every candidate law's numbers (:meth:`details`).
    """

    mismatch: float
    threshold: float
    floor: float
    consistent: bool
    warning: str | None = None
    laws: list = field(default_factory=list)
    explanation: str = "consistent"
    slow: float = math.nan

    def details(self) -> dict:
        return {"mismatch": float(self.mismatch), "slow": float(self.slow), "threshold": float(self.threshold),
                "floor": float(self.floor),
                "consistent": bool(self.consistent), "explanation": self.explanation, "laws": list(self.laws)}


def _rms(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a))) if a.size else 0.0


def _sigma(config) -> float:
    s = config.sensor
    return math.sqrt(s.step ** 2 / 12.0 + s.noise_std ** 2)


def reference_jumps(r) -> np.ndarray:
    """The samples whose central difference spans a jump of the reference ``r`` (a step of the set point), as a mask.

    A jump is a change from one sample to the next more than :data:`JUMP_FACTOR` times both its neighbours' (a step
    in a dwell or on top of a move; a trapezoid's or an S-curve's changes grow gradually); where such changes are
    more than :data:`JUMP_SHARE` of the samples (a reference on a coarse grid, a staircase), none is taken.  A step's
    derivative is a Dirac that no velocity column logs (a set-point generator logs 0 there, or omits the jump): the
    comparison of the column with the reference's derivative leaves those samples out (before: a step reference
    with its correct zero velocity column was warned as "0 times the derivative of the reference", and the
    controller check then fed the derivative's spike forward and warned a correct configuration 370 % off).
    """
    r = np.asarray(r, dtype=float)
    out = np.zeros(r.shape, dtype=bool)
    if r.size < 3:
        return out
    a = np.abs(np.diff(r))
    a = np.where(np.isfinite(a), a, 0.0)
    left = np.concatenate(([0.0], a[:-1]))
    right = np.concatenate((a[1:], [0.0]))
    j = np.flatnonzero((a > 0.0) & (a > JUMP_FACTOR * np.maximum(left, right)))
    if j.size == 0 or j.size > JUMP_SHARE * r.size:
        return out
    out[j] = True
    out[j + 1] = True
    return out


def _on_grid(reference, velocity, h: float) -> tuple | None:
    """For a reference that moves in whole steps ``q`` of a grid (a drive's set point in encoder counts), the
    velocity column against it through the column's integral: ``(q, fits, ratio, residual)``, ``fits`` where the
    integral follows the reference within two steps over the whole record, ``ratio`` and ``residual`` the
    least-squares scale of the integral on the reference and the share of the integral's spread it leaves; None for
    a reference not on a grid.

    Such a staircase's central difference is a train of spikes that no velocity column matches sample by sample:
    before, a joint's set point on its 4096-count grid with the profile's own velocity column was warned "0.1293
    times the derivative of the reference ... it is not the reference's velocity", and the controller check, fed
    the staircase's derivative, warned the configuration the record was simulated with (proposing kd = 0.00365).
    """
    r = np.asarray(reference, dtype=float)
    v = np.asarray(velocity, dtype=float)
    if r.size < 3 or v.shape != r.shape or not (np.all(np.isfinite(r)) and np.all(np.isfinite(v))):
        return None
    dr = np.abs(np.diff(r))
    moves = dr[dr > 0]
    if moves.size < 10:
        return None
    q = float(moves.min())
    m = moves / q
    if np.any(np.abs(m - np.round(m)) > 1e-6 * np.maximum(m, 1.0)):
        return None
    integral = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * h)))
    fits = float(np.ptp(r - integral)) <= 2.0 * q
    rc, ic = r - r.mean(), integral - integral.mean()
    ratio = float(ic @ rc / (rc @ rc))
    spread = _rms(ic)
    residual = float(_rms(ic - ratio * rc) / spread) if spread > 0 else 1.0
    return q, fits, ratio, residual


#: How far the logged reference's top frequency and rms may be from the ``[reference]`` sines' before
#: :func:`reference_sines_check` warns (relative): a resolved logged sine is read to round-off, two that share a
#: lobe to a few per cent.
REFERENCE_SINES_TOLERANCE = 0.1


def _sines_summary(amplitudes, frequencies) -> tuple[float, float] | None:
    """``(top frequency, rms)`` of sines, the top over those above :data:`LINE_FLOOR` of the largest amplitude
    (what a spectrum of the record shows), or None."""
    pairs = [(abs(float(a)), float(w)) for a, w in zip(amplitudes, frequencies) if a and w > 0]
    if not pairs:
        return None
    big = max(a for a, _ in pairs)
    top = max(w for a, w in pairs if a >= LINE_FLOOR * big)
    return top, math.sqrt(sum(a * a for a, _ in pairs) / 2.0)


def reference_sines_check(log, config) -> tuple[str | None, dict]:
    """The ``[reference]`` sines against the logged reference's (:func:`servoid.control.reference.spectral_lines`):
    they place rls's and kalman's filter and the prior's unit scale (``servoid.estimators.defaults``), while the
    identification reads the log's column, so a ``[reference]`` copied from an example and left unchanged placed
    them for another motion without a word.

    Returns
    -------
    (warning or None, details)
        ``details``: ``checked``, and the named and logged ``top`` frequency (rad/s) and ``rms``.  Nothing is
        judged where the configuration names no sines or the logged reference reads as none (a step, a trajectory,
        sines of fewer than about two periods).
    """
    ref = config.reference
    if not isinstance(ref, SinesReference) or getattr(log, "reference", None) is None:
        return None, {"checked": False, "why": "no [reference] sines"}
    named = _sines_summary(ref.amplitudes, ref.frequencies)
    lines = spectral_lines(log.t, log.reference)
    logged = None if lines is None else _sines_summary(*lines)
    if named is None or logged is None:
        return None, {"checked": False, "why": "the logged reference reads as no sines" if named else "no sines"}
    det = {"checked": True, "named": {"top": named[0], "rms": named[1]}, "logged": {"top": logged[0], "rms": logged[1]}}
    off = [abs(g / n - 1.0) for g, n in zip(logged, named)]
    if max(off) <= REFERENCE_SINES_TOLERANCE:
        return None, det
    return (f"[reference] names sines (top frequency {_num(named[0], 4)} rad/s, rms {_num(named[1], 4)}) that are "
            f"not the logged reference's (top {_num(logged[0], 4)} rad/s, rms {_num(logged[1], 4)}): the "
            "identification reads the log's column, but the defaults the reference places (rls's and kalman's "
            "state-variable filter, the prior's unit scale) follow [reference]; correct it to the sines the machine "
            "ran, or remove the section to have them read from the log (settings.reference)"), det


def reference_velocity_check(log, config) -> tuple[str | None, dict]:
    """The logged reference velocity against the derivative of the logged reference.

    Returns
    -------
    (warning or None, details)
        ``details``: ``ratio`` (least-squares scale of the column on the derivative), ``residual`` (share of the
        column's rms the scale leaves), ``checked``.
    """
    rv = getattr(log, "reference_velocity", None)
    if rv is None or len(log) < 5:
        return None, {"checked": False, "why": "no reference_velocity column"}
    h = float(log.sample_time)
    r = np.asarray(log.reference, dtype=float)
    rv = np.asarray(rv, dtype=float)
    d = np.gradient(r, h)
    jump = reference_jumps(r)
    ok = np.isfinite(d) & np.isfinite(rv) & ~jump
    d, rv = d[ok], rv[ok]
    rd, rr = _rms(d), _rms(rv)
    if rd == 0.0 and rr == 0.0:
        why = "the reference is constant" + (" between its jumps" if jump.any() else "")
        return None, {"checked": False, "why": why, "jumps": int(np.count_nonzero(jump) // 2)}
    col = _column(config, "reference_velocity")
    if rd == 0.0:
        return (f"the reference velocity {col} is not zero (rms {_num(rr)}) while the reference {_column(config, 'reference')} "
                "is constant: the column is not the reference's velocity; map [log] reference_velocity to it, or "
                "leave it out and set [controller] reference_velocity = false",
                {"checked": True, "ratio": math.inf, "residual": 1.0})
    ratio = float(rv @ d / (d @ d))
    residual = _rms(rv - ratio * d) / rr if rr > 0 else 1.0
    det = {"checked": True, "ratio": ratio, "residual": float(residual), "jumps": int(np.count_nonzero(jump) // 2)}
    if abs(ratio - 1.0) <= REFERENCE_RATE_TOLERANCE and residual <= REFERENCE_RATE_RESIDUAL:
        return None, det
    grid = _on_grid(log.reference, log.reference_velocity, h)
    if grid is not None:
        # a staircase's difference is spikes: the column is compared with the reference through its integral
        q, fits, ratio, residual = grid
        det.update(grid=q, ratio=ratio, residual=residual)
        if fits:
            return None, det
    opts = getattr(config, "log", None)
    rate = None
    if opts is not None and hasattr(opts, "time_scale"):
        rate = opts.time_scale if opts.rate_time_scale is None else opts.rate_time_scale
    if residual > REFERENCE_RATE_RESIDUAL:
        fix = (f"a common scale leaves {_pct(residual)} of it: it is not the reference's velocity; map "
               "[log] reference_velocity to the column that is, or leave it out and set [controller] "
               "reference_velocity = false")
    else:
        fix = "scale it by 1/ratio"
        unit = _time_unit(rate * ratio) if rate is not None and ratio > 0 else None
        if abs(ratio * math.pi / 180.0 - 1.0) <= DEGREES_TOLERANCE:
            # 180/pi: degrees per second beside a reference in rad, within 5 % of 60 (it read "rate_time_scale = 60")
            fix = ("180/pi = 57.3: the column looks in deg/s beside a reference in rad; log the reference velocity in "
                   "the reference's unit per second, or leave it out and set [controller] reference_velocity = false")
        elif unit is not None:
            fix = (f"set [log] rate_time_scale = {unit:g} (the time unit of the rate columns in seconds; it is "
                   f"{rate:g} now{', the clock' + chr(39) + 's' if opts.rate_time_scale is None else ''})")
        elif ratio > 0:
            # a ratio no time unit gives (0.5: a review's suggestion 'rate_time_scale = 0.5' fixed nothing)
            fix = (f"{_num(ratio, 4)} is no change of time unit (a power of ten, or 60): the column holds a scaled "
                   "velocity or another one; scale it by 1/ratio in the log, map [log] reference_velocity to the "
                   "reference's own velocity, or leave it out and set [controller] reference_velocity = false")
    return (f"the reference velocity {col} is {_num(ratio, 4)} times the derivative of the reference "
            f"{_column(config, 'reference')}: {fix}"), det


def _time_unit(scale: float) -> float | None:
    """``scale`` rounded to the time unit it is within 5 % of (a power of ten, or 60 or 3600 times one: per minute,
    per hour), None where it is none."""
    if not (scale > 0 and math.isfinite(scale)):
        return None
    for base in (1.0, 60.0, 3600.0):
        p10 = 10.0 ** round(math.log10(scale / base))
        if abs(scale / (base * p10) - 1.0) < 0.05:
            return base * p10
    return None


def slow_cutoff_hz(sample_time: float) -> float:
    """The cut-off below which a mismatch counts as slow: :data:`SLOW_SHARE` of the sampling rate (20 Hz at 1 kHz)."""
    return SLOW_SHARE / float(sample_time)


_GAIN_MEMO: dict = {}


def velocity_noise_gain(source: str, sample_time: float, samples: int = 8192) -> tuple[float, float]:
    """``(g, g_slow)``: the rms of the velocity that ``source`` reads from white position noise of unit std, whole and
    below :func:`slow_cutoff_hz` (1/s; the ``"state"`` velocity as the central difference that stands in for it).

    Measured once per source and sample time on seeded noise, through the law itself
    (:func:`servoid.control.pd.pd_command`): a differenced noise is blue, so its slow share is far below white
    noise's.
    """
    key = (source, float(sample_time))
    if key not in _GAIN_MEMO:
        h = float(sample_time)
        w = np.random.default_rng(0).standard_normal(samples)
        if source == "state":
            v = np.gradient(w, h)
        else:
            law = PDConfig(1.0, 1.0, reference_velocity=False, velocity_source=source)
            v = -(pd_command(law, h, w, np.zeros(samples)) + w)
        v = v[STARTUP_SAMPLES:]
        vs = zero_phase_lowpass(v, slow_cutoff_hz(h), 1.0 / h, 4)
        cut = samples // 8
        _GAIN_MEMO[key] = (_rms(v[cut:-cut]), _rms(vs[cut:-cut]))
    return _GAIN_MEMO[key]


#: A "state" law read without the log's velocity is told its gains where the fitted ones match the input this many
#: times better in the slow band, though within the grid's floor.
FIT_BETTER = 2.0

#: grid offsets averaged over by :func:`_requantized_difference`
GRID_PHASES = 4


def _requantized_difference(x, h: float, config, idx, slow) -> tuple[float, float]:
    """``(gq, gq_slow)``: the rms of the error the sensor's grid puts into a central-difference velocity on this
    record's motion, whole and slow (``slow`` as :func:`_laws` filters), over the samples ``idx``; ``(0, 0)``
    without a grid or with too few samples.

    The motion is the position smoothed well above the slow band (zero phase, 4 :func:`slow_cutoff_hz`); its
    difference is compared with the difference of the same motion read on the sensor's grid
    (:func:`servoid.sensing.encoder.quantize`).  A grid's error is white noise of ``step / sqrt(12)`` only where
    the motion crosses many counts per sample; where it dwells, reverses or crawls the error is slow, and so is
    much of its difference.
    """
    step = float(config.sensor.step)
    if not step > 0 or idx.size <= 30:
        return 0.0, 0.0
    ok = np.isfinite(x)
    k = np.arange(x.size)
    xf = x if ok.all() else np.interp(k, k[ok], x[ok])
    smooth = zero_phase_lowpass(xf, min(4.0 * slow_cutoff_hz(h), 0.4 / h), 1.0 / h, 4)
    v = np.gradient(smooth, h)
    whole = slow_part = 0.0
    for k in range(GRID_PHASES):
        # the grid at GRID_PHASES offsets: where the true motion sits on it is not known (the smoothed record keeps
        # the steps of the grid it was read on where it crawls, and re-read on that same grid shows no error there)
        dq = np.gradient(quantize(smooth, step, cell=(k + 0.5) * step / GRID_PHASES), h) - v
        whole += _rms(dq[idx]) ** 2 / GRID_PHASES
        slow_part += _rms(slow(dq)) ** 2 / GRID_PHASES
    return math.sqrt(whole), math.sqrt(slow_part)


def _laws(log, config, u, rv, vstate, keep, rms_u):
    """Every candidate law's mismatch (whole and slow), its slow negated mismatch, floors and best fit."""
    c = config.controller
    h = float(log.sample_time)
    x = np.asarray(log.position, dtype=float)
    r = np.asarray(log.reference, dtype=float)
    extra = None if log.additive_input is None else np.asarray(log.additive_input, dtype=float)
    sigma = _sigma(config)
    fc = slow_cutoff_hz(h)
    share = 2.0 * fc * h                     # the slow band's share of white noise's power
    band = math.sqrt(share / (1.0 - share))  # white noise in the slow band per unit in the fast one
    idx = np.flatnonzero(keep)

    def slow(d):
        # the slow part over the kept samples (a dropped sample's gap is closed: a rare, short seam)
        return zero_phase_lowpass(d[idx], fc, 1.0 / h, 4) if idx.size > 30 else d[idx]

    structures = [(s, f) for s in VELOCITY_SOURCES for f in ((True, False) if rv is not None else (False,))]
    # a "state" law without the log's velocity reads the position's central difference instead of the state's:
    # what the encoder's grid puts into that difference, measured on this record's own motion
    gq, gq_slow = (0.0, 0.0) if log.true_velocity is not None else _requantized_difference(x, h, config, idx, slow)
    out = []
    y = u if extra is None else u - extra
    for src, ff in structures:
        # without its saturation: the kept samples are those the logged input does not show clipped
        # (:func:`_controller_consistency`), where the drive's command is the law's own; a command recomputed from a
        # noisy velocity (a "state" law without the log's velocity) and clipped would carry the noise's clipped part
        # into the slow band (a review's pendulum at a 0.28 limit: 18 % slow mismatch on the correct law)
        law = dataclasses.replace(c, velocity_source=src, reference_velocity=ff, saturation=None)
        exact_state = src == "state" and log.true_velocity is not None
        ul = pd_command(law, h, x, r, rv, velocity=vstate, additive_input=extra)
        d = u - ul
        # white position noise of the sensor's sigma through the law's velocity: whole and slow (per unit sigma)
        g, g_slow = (0.0, 0.0) if exact_state else velocity_noise_gain(src, h)
        kp_part = 0.0 if exact_state else c.kp * sigma
        kd_part, kd_slow = c.kd * sigma * g, c.kd * sigma * g_slow
        law_band = g_slow / g if g > 0 else band
        if src == "state" and gq > 0:
            # the grid's error is white only where the motion crosses many counts per sample; where it dwells or
            # reverses it is slow, and its difference's slow part far above a white noise's (a correct state law
            # was told "does not follow" on 40-50 % of a record's 2 s windows)
            noise = config.sensor.noise_std
            kd_part = max(kd_part, c.kd * math.hypot(noise * g, gq))
            kd_slow = max(kd_slow, c.kd * math.hypot(noise * g_slow, gq_slow))
            law_band = max(law_band, gq_slow / gq)
        item = _Law(src, ff, _rms(d[idx]) / rms_u, _rms(slow(d)) / rms_u, _rms(slow(u + ul)) / rms_u,
                    math.hypot(kp_part, kd_part) / rms_u, math.hypot(kp_part * band, kd_slow) / rms_u,
                    band=law_band)
        # kp and kd fitted to the input (the law is linear in them) on the samples the saturation does not clip
        e = pd_command(dataclasses.replace(law, kp=1.0, kd=0.0, saturation=None), h, x, r, None, velocity=vstate)
        vel = pd_command(dataclasses.replace(law, kp=1.0, kd=1.0, saturation=None), h, x, r, rv,
                         velocity=vstate) - e
        m = keep
        A = np.column_stack([e[m], vel[m]])
        if m.sum() > 4 and np.all(np.isfinite(A)):
            if src == "state" and not exact_state and idx.size > 30:
                # the drive's velocity is the state, here the position's central difference with the sensor's
                # noise on it (1.6 rad/s per sample for a 4000-pulse encoder at 1 kHz): fitted on every sample, kd
                # shrinks to fit that noise away (errors in variables: a drive's kd = 0.3 fitted as 0.028); in the
                # slow band the difference is the state's velocity, and the fit is the law's
                coef, *_ = np.linalg.lstsq(np.column_stack([slow(e), slow(vel)]), slow(y), rcond=None)
            else:
                coef, *_ = np.linalg.lstsq(A, y[m], rcond=None)
            item.fit_kp, item.fit_kd = float(coef[0]), float(coef[1])
            if coef[0] > 0 and coef[1] >= 0:
                # the fitted law on the samples the log does not show clipped
                fitted = dataclasses.replace(law, kp=item.fit_kp, kd=item.fit_kd)
                resid = u - pd_command(fitted, h, x, r, rv, velocity=vstate, additive_input=extra)
            else:
                resid = np.zeros_like(u)
                resid[m] = y[m] - A @ coef
            item.fit_mismatch = _rms(resid[idx]) / rms_u
            item.fit_slow = _rms(slow(resid)) / rms_u
        # the record's noise: the fast part of this law's residual (the position's uncertainty through the
        # velocity where the law is right; a fit would shrink kd to fit that noise away, errors in variables)
        item.noise = _rms(d[idx] - slow(d)) / rms_u
        out.append(item)
    return out


def _setting(item: _Law, c) -> str:
    parts = []
    if item.velocity_source != c.velocity_source:
        parts.append(f'velocity_source = "{item.velocity_source}"')
    if item.reference_velocity != c.reference_velocity:
        parts.append(f"reference_velocity = {str(item.reference_velocity).lower()}")
    return " and ".join(parts)


#: Fitted gains both this close (relative) to one common multiple of the configured ones are a unit error.
COMMON_FACTOR_TOLERANCE = 0.05


def _common_factor(c, item: _Law) -> float | None:
    """The factor ``f`` (not 1) where both fitted gains are ``f`` times the configured ``c.kp`` and ``c.kd``, to
    :data:`COMMON_FACTOR_TOLERANCE`, else None."""
    if not (c.kp > 0 and c.kd > 0 and item.fit_kp > 0 and item.fit_kd > 0):
        return None
    fp, fd = item.fit_kp / c.kp, item.fit_kd / c.kd
    if abs(fp / fd - 1.0) > COMMON_FACTOR_TOLERANCE or abs(math.log(fp)) < math.log(1.0 + COMMON_FACTOR_TOLERANCE):
        return None
    return math.sqrt(fp * fd)


def _gains_per_file_unit(config, item: _Law) -> str | None:
    """Where both fitted gains are ``1 / |position_scale|`` times the configured ones (``[log] position_scale`` not
    1), the gains were given per unit of the file's position column (a drive's gains per encoder count, beside
    ``position_scale`` = the step per count), while ``[controller]`` reads them per position unit after the scale.
    The message, or None.  (It was named as the position or the input read in other units, with ``position_scale =
    1`` as a fix, and "set kp and kd to the drive's only if the log's units are right".)"""
    c = config.controller
    f = _common_factor(c, item)
    ps = abs(float(getattr(getattr(config, "log", None), "position_scale", 1.0) or 1.0))
    if f is None or ps == 1.0 or abs(f * ps - 1.0) > COMMON_FACTOR_TOLERANCE:
        return None
    return (f"both fitted gains are {_num(f, 4)} times the configured ones, 1 / [log] position_scale "
            f"(position_scale = {ps:.6g}): the gains look given per unit of the file's position column (a drive's "
            "gains per count), but [controller] kp and kd are per position unit after position_scale (input/pos): "
            f"divide them by position_scale, kp = {c.kp / ps:.6g}, kd = {c.kd / ps:.6g}")


def _unit_hint(log, config, item: _Law, common: str | None = None) -> str | None:
    """Where both fitted gains are one common factor ``f`` times the configured ones, the likelier cause is a
    column read in other units than the gains': the position (the grid check's counts or degrees,
    :func:`servoid.sensing.encoder.position_unit`, named first where the record shows it) or the input.  The
    message, or None."""
    f = _common_factor(config.controller, item)
    if f is None:
        return None
    opts = getattr(config, "log", None)
    ps = float(getattr(opts, "position_scale", 1.0) or 1.0)
    us = float(getattr(opts, "input_scale", 1.0) or 1.0)
    x = np.asarray(log.position, dtype=float)
    unit = position_unit(x[np.isfinite(x)], config.sensor.step, config.sensor.noise_std, position_scale=ps)
    common = common or f"both fitted gains are {_num(f, 4)} times the configured ones"
    if unit is not None and abs(unit[0] / (ps * f) - 1.0) <= 2 * COMMON_FACTOR_TOLERANCE:
        return (f"{common}, as a position read in other units gives: {unit[1]}: set [log] position_scale = "
                f"{unit[0]!r} ({unit[2]}), which converts the reference and the velocity columns too")
    return (f"{common}: a column read in other units than the gains' gives this, the position (set [log] "
            f"position_scale = {ps * f:.6g}) or the input (set [log] input_scale = {us / f:.6g})")


def _round_factor(f: float, tolerance: float = 0.02) -> float | None:
    """The round number ``m 10^k`` (``m`` 1, 2, 2.5 or 5), or its inverse, within ``tolerance`` of ``f``, or None."""
    best = None
    for g, inverse in ((f, False), (1.0 / f, True)):
        k = math.floor(math.log10(g))
        for m in (1.0, 2.0, 2.5, 5.0, 10.0):
            cand = m * 10.0 ** k
            if abs(g / cand - 1.0) <= tolerance and (best is None or abs(g / cand - 1.0) < best[0]):
                best = (abs(g / cand - 1.0), 1.0 / cand if inverse else cand)
    return None if best is None else float(f"{best[1]:.12g}")


def _scaled_law(log, config, u, rv, vstate, keep, conf: _Law):
    """``(f, mismatch, hint)`` where the logged input's slow part is one factor ``f`` (not 1) times the configured
    law's, to within a fifth of the configured law's own slow mismatch, else None.

    The gains fitted to the whole input (:func:`_laws`) read the velocity's noise as part of the law and shrink kd
    (errors in variables): an input logged in % of a drive's range (10 times the command) fitted kp = 10, kd = 2.6
    times the configured and was called "not a PD law"; the slow part of the configured law's command carries
    little of that noise, so a common factor shows there."""
    c = config.controller
    h = float(log.sample_time)
    idx = np.flatnonzero(keep)
    if idx.size <= 30:
        return None
    extra = None if log.additive_input is None else np.asarray(log.additive_input, dtype=float)
    law = dataclasses.replace(c, saturation=None)
    ul = pd_command(law, h, np.asarray(log.position, dtype=float), np.asarray(log.reference, dtype=float), rv,
                    velocity=vstate)
    y = u if extra is None else u - extra
    fc = slow_cutoff_hz(h)
    su = zero_phase_lowpass(y[idx], fc, 1.0 / h, 4)
    sl = zero_phase_lowpass(ul[idx], fc, 1.0 / h, 4)
    # the law's command regressed on the logged input (not the other way): the noise is the law's, read through
    # the differenced velocity; regressed the other way it shrinks the factor (1.4 % on a 4096-count axis)
    den = float(np.dot(su, sl))
    if not (den > 0 and np.all(np.isfinite(su)) and np.all(np.isfinite(sl))):
        return None
    f = float(np.dot(su, su)) / den
    if not (f > 0 and abs(math.log(f)) > math.log(1.0 + COMMON_FACTOR_TOLERANCE)):
        return None
    left = _rms(su - f * sl) / max(_rms(su), 1e-300)
    if not (FLOOR_MULTIPLE * left < conf.slow and left <= max(conf.threshold_slow, 0.2 * conf.slow / FLOOR_MULTIPLE)):
        return None
    # a unit's factor is a round number (10 V over 100 %): named where the record's is within 2 % of one (the
    # law recomputed from a differenced position carries a few % of noise into the slow band)
    nice = _round_factor(f)
    if nice is not None:
        f = nice
    item = dataclasses.replace(conf, fit_kp=f * c.kp, fit_kd=f * c.kd)
    hint = _unit_hint(log, config, item, "a common factor") if c.kp > 0 and c.kd > 0 else None
    if hint is None:
        opts = getattr(config, "log", None)
        us = float(getattr(opts, "input_scale", 1.0) or 1.0)
        hint = (f"a column read in other units than the gains' gives this, the input (set [log] input_scale = "
                f"{us / f:.6g}; an input logged in % of the drive's range, in mV or DAC counts)")
    return f, left, hint


def controller_consistency(log, config, *, reference_velocity=None) -> ControllerCheck | None:
    """Compare the logged input with the command of the configured ``[controller]`` (module docstring).

    Where the law feeds the reference velocity forward (``[controller] reference_velocity = true``) but the log has
    no such column (a method that runs on, the batch LS's low-pass fallback), the law can only be checked without
    its feed-forward; a mismatch is then put down to the missing column (explanation ``"reference velocity
    missing"``), with the mismatch of the configured law on the reference's derivative in its place, and the
    ``[log] reference_velocity`` mapping as the fix, instead of a diagnosis of the law.

    Parameters
    ----------
    log : Log
        The record: ``position``, ``reference``, ``reference_velocity``, ``input``, optional ``additive_input``
        and ``true_velocity``.
    config : Config
        Its ``[controller]`` and ``[sensor]`` (the floor), ``[log]`` (the column names in messages).
    reference_velocity : (N,) array, optional
        The reference velocity to use in place of the log's column (:func:`log_checks` passes the reference's
        derivative where :func:`reference_velocity_check` found the column wrong).

    Returns
    -------
    ControllerCheck or None
        None where there is nothing to compare (fewer than ten samples after the start-up, or a loop at rest: the
        law and the input both zero).
    """
    check = _controller_consistency(log, config, reference_velocity)
    c = config.controller
    if check is not None and not check.consistent and c.saturation is None and check.explanation != "constant input":
        _saturation_hint(log, config, reference_velocity, check)
    if (check is None or check.consistent or not c.reference_velocity or reference_velocity is not None
            or log.reference_velocity is not None or check.explanation == "saturation"):
        return check
    # the law's feed-forward has no column to read: the mismatch is that column's, whatever else the law has
    h = float(log.sample_time)
    derived = _controller_consistency(log, config, np.gradient(np.asarray(log.reference, dtype=float), h))
    col = _column(config, "reference_velocity")
    on = ("" if derived is None else
          f"; with the reference's derivative in its place the configured law matches it to {_pct(derived.slow)} "
          f"below {_num(slow_cutoff_hz(h))} Hz" + ("" if derived.consistent else " (still above its threshold: "
                                                   "check the gains too once the column is read)"))
    check.explanation = "reference velocity missing"
    check.warning = (f"the logged input {_column(config, 'input')} does not follow the configured [controller] read "
                     f"without its feed-forward (rms mismatch {_pct(check.mismatch)} of the input, {_pct(check.slow)} "
                     f"below {_num(slow_cutoff_hz(h))} Hz, threshold {_pct(check.threshold)}): [controller] "
                     f"reference_velocity = true, but the log has no reference-velocity column ({col} is not in the "
                     f"file), so the law can only be checked without it{on}; map the column in "
                     "the config's [log] section, reference_velocity = \"<column>\", or set [controller] "
                     "reference_velocity = false if the drive does not feed the reference velocity forward")
    return check


#: The logged input is read as clipped where at least this share of its samples (and FLAT_TOP_SAMPLES) sit at its
#: extreme value to the file's digits: a drive's command limit the configuration does not give.
FLAT_TOP_SHARE = 0.005
FLAT_TOP_SAMPLES = 5


def flat_top(u) -> tuple | None:
    """``(limit, share)``: the largest ``|u|`` at which at least :data:`FLAT_TOP_SHARE` of the finite samples (and
    :data:`FLAT_TOP_SAMPLES`) sit, to relative ``1e-9``, at ``+limit`` or ``-limit``, and that share; None where
    neither extreme is flat."""
    u = np.asarray(u, dtype=float)
    u = u[np.isfinite(u)]
    if u.size < 10:
        return None
    big = float(np.max(np.abs(u)))
    if big <= 0:
        return None
    tol = 1e-9 * big
    found = None
    for v in (float(np.max(u)), float(np.min(u))):
        n = int(np.count_nonzero(np.abs(u - v) <= tol))
        if v != 0 and n >= FLAT_TOP_SAMPLES and n >= FLAT_TOP_SHARE * u.size:
            if found is None or abs(v) > found[0]:
                found = (abs(v), n / u.size)
    # a symmetric limit only: a side flat at +U while the other goes beyond -U is not a saturation of |u| <= U
    if found is not None and big > found[0] * (1.0 + 1e-9):
        return None
    return found


def _saturation_hint(log, config, reference_velocity, check: ControllerCheck) -> None:
    """Where the logged input sits flat at an extreme (:func:`flat_top`) and the configuration has no
    ``[controller] saturation``: the law clipped there is checked, and the warning names the key (replacing it where
    the clipped law matches, adding to it where it does not)."""
    u = np.asarray(log.input, dtype=float)[STARTUP_SAMPLES:]
    top = flat_top(u)
    if top is None:
        return
    limit, share = top
    clipped = dataclasses.replace(config, controller=dataclasses.replace(config.controller, saturation=limit))
    derived = _controller_consistency(log, clipped, reference_velocity)
    col = _column(config, "input")
    seen = f"sits at +/-{_num(limit, 6)} on {_pct(share)} of the samples, as a drive that clips its command does"
    if derived is not None and derived.consistent:
        check.explanation = "saturation"
        check.warning = (f"the logged input {col} does not follow the configured [controller], which has no "
                         f"saturation (rms mismatch {_pct(check.mismatch)} of the input, {_pct(check.slow)} below "
                         f"{_num(slow_cutoff_hz(float(log.sample_time)))} Hz, threshold {_pct(check.threshold)}); "
                         f"it {seen}, and the configured law clipped at {_num(limit, 6)} matches it to "
                         f"{_pct(derived.slow)} where it is not clipped: set [controller] saturation = {limit:.6g} "
                         "(the proposed methods' estimation system, the model-corrected batch LS and the simulated "
                         "twins replay the loop with it; until then their estimates, and every method's std, are "
                         "off)")
    elif check.warning:
        check.warning += (f"; the logged input {seen}: if it does, set [controller] saturation = {limit:.6g} (with it "
                          "the configured "
                          f"law still leaves {_pct(derived.slow) if derived is not None else 'an unknown share'} "
                          "where the input is not clipped)")


def _controller_consistency(log, config, reference_velocity) -> ControllerCheck | None:
    """:func:`controller_consistency` with the log's columns as they are."""
    c = config.controller
    n = len(log)
    x = np.asarray(log.position, dtype=float)
    u = np.asarray(log.input, dtype=float)
    d = int(getattr(log, "input_delay", 0) or 0)
    if d:
        # the input was read delayed by [log] input_delay (the plant's input): the command is it advanced, unknown
        # for the last d samples
        u = np.concatenate([u[d:], np.full(min(d, n), np.nan)])[:n]
    keep = np.zeros(n, dtype=bool)
    keep[STARTUP_SAMPLES:] = True
    # a dropped position (NaN) spoils the difference velocities of the two samples after it, and the central
    # difference (the "state" law's velocity without the log's) of the sample before it
    bad = ~np.isfinite(x)
    spike = getattr(getattr(config, "faults", None), "spike", 0.0)
    if spike and n > 1:
        # a jump beyond [faults] spike is a dropout to the fault guard, and so here (a review's pendulum: one 30 deg
        # spike in the log made the check name "no PD law of this form", 530 % rms mismatch); the sample after it
        # (the jump back) goes too
        with np.errstate(invalid="ignore"):
            bad[1:] |= np.abs(np.diff(x)) > spike
    for lag in range(3):
        keep[lag:] &= ~bad[:n - lag]
    keep[:-1] &= ~bad[1:]
    keep &= np.isfinite(u)
    if keep.sum() < 10:
        return None
    rv = log.reference_velocity if reference_velocity is None else reference_velocity
    rv = None if rv is None else np.asarray(rv, dtype=float)
    h = float(log.sample_time)
    vstate = log.true_velocity
    if vstate is None:
        vstate = np.gradient(np.where(np.isfinite(x), x, 0.0), h)
    col = _column(config, "input")
    configured = pd_command(c, h, x, log.reference, rv, velocity=vstate, additive_input=log.additive_input)
    rms_law = _rms(configured[keep])
    spread = float(np.std(u[keep]))
    if spread <= 1e-9 * max(rms_law, abs(float(np.mean(u[keep])))) or spread == 0.0:
        if rms_law == 0.0:
            return None
        level = float(np.mean(u[keep]))
        msg = (f"the logged input {col} is constant ({_num(level, 4)}) over the record, while the configured "
               f"[controller] (kp = {_num(c.kp, 4)}, kd = {_num(c.kd, 4)}) gives commands of rms {_num(rms_law, 3)} "
               "from the logged position and reference: the input channel is dead or another column is mapped; map "
               "[log] input to the command the drive received (every method reads the loop through it)")
        return ControllerCheck(math.inf, MISMATCH_MIN, math.nan, False, msg, [], "constant input", math.inf)
    over = None
    if c.saturation is not None:
        # at the limit the logged input says only that the command was beyond it: compared where it is not clipped;
        # beyond the limit it says the configured limit is not the drive's (kept, and named below)
        au = np.abs(u)
        over = keep & (au > c.saturation * (1.0 + 1e-9))
        keep = keep & ~(np.abs(au - c.saturation) <= 1e-9 * c.saturation)
        if keep.sum() < 10:
            return None
    rms_u = _rms(u[keep])
    laws = _laws(log, config, u, rv, vstate, keep, rms_u)
    conf = next(item for item in laws if item.velocity_source == c.velocity_source
                and item.reference_velocity == (c.reference_velocity and rv is not None))
    details = [item.details() for item in laws]
    ok = conf.slow <= conf.threshold_slow
    if (ok and c.velocity_source == "state" and log.true_velocity is None and conf.slow > MISMATCH_MIN
            and conf.fit_kp > 0 and conf.fit_kd >= 0 and FIT_BETTER * conf.fit_slow < conf.slow):
        # a state law without the log's velocity: its floor (the grid's error in the central difference) hides a
        # gain 10 % off beneath it, but the same law with its gains fitted matches the input FIT_BETTER times better
        # in the slow band (a correct law's fit only takes the noise's share of two parameters)
        ok = False
    # another law that reproduces the input K times better: whole (a velocity source's fast part) or slow
    better = [item for item in laws if item is not conf and conf.mismatch > MISMATCH_MIN
              and ((item.mismatch <= item.threshold and FLOOR_MULTIPLE * item.mismatch < conf.mismatch)
                   or (item.slow <= item.threshold_slow and FLOOR_MULTIPLE * item.slow < conf.slow))]
    beyond = int(over.sum()) if over is not None else 0
    check = ControllerCheck(conf.mismatch, conf.threshold_slow, conf.floor_slow,
                            ok and not better and beyond < FLAT_TOP_SAMPLES, None, details, slow=conf.slow)
    if check.consistent:
        return check
    if beyond >= FLAT_TOP_SAMPLES:
        top = flat_top(u[keep | over])
        found = (f"; the log sits flat at +/-{_num(top[0], 6)}: set [controller] saturation = {top[0]:.6g}"
                 if top is not None and top[0] > c.saturation else
                 "; set [controller] saturation to the drive's limit")
        check.explanation = "saturation"
        check.warning = (f"the logged input {col} goes beyond the configured [controller] saturation = "
                         f"{_num(c.saturation, 6)}: |u| up to {_num(float(np.max(np.abs(u[over]))), 6)} on "
                         f"{_pct(beyond / max(int((keep | over).sum()), 1))} of the samples, which a drive that clips at "
                         f"{_num(c.saturation, 6)} cannot log{found}, or remove the key if the drive does not clip "
                         "(the proposed methods' estimation system, the model-corrected batch LS and the simulated "
                         "twins replay the loop with the configured limit)")
        return check
    head = (f"the logged input {col} does not follow the configured [controller] (kp = {_num(c.kp, 4)}, "
            f"kd = {_num(c.kd, 4)}, velocity_source = \"{c.velocity_source}\", reference_velocity = "
            f"{str(c.reference_velocity).lower()}): rms mismatch {_pct(conf.mismatch)} of the input, "
            f"{_pct(conf.slow)} below {_num(slow_cutoff_hz(h))} Hz (threshold {_pct(conf.threshold_slow)})"
            + (f", within the encoder's error in the velocity the law reads, but the law with its gains fitted matches "
               f"it {_num(conf.slow / conf.fit_slow, 3)} times better" if conf.slow <= conf.threshold_slow else ""))
    neg = min(laws, key=lambda item: item.negated_slow)
    if not ok and neg.negated_slow <= neg.threshold_slow and FLOOR_MULTIPLE * neg.negated_slow < conf.slow:
        other = _setting(neg, c)
        log_scale = getattr(getattr(config, "log", None), "input_scale", 1.0) or 1.0
        check.explanation = "sign"
        check.warning = (f"{head}; it is the negative of the law's command (mismatch of -u {_pct(neg.negated_slow)}"
                         + (f", with {other}" if other else "") + "): the input is logged with the opposite sign "
                         "(an inverted channel or sign convention); set [log] input_scale = "
                         f"{_num(-float(log_scale), 6)} so that it is the command the law gives (rls and the batch LS "
                         "read it as the plant's input: their input gain comes out negated)")
        return check
    if better:
        item = min(better, key=lambda i: (i.mismatch, i.slow))
        check.explanation = "structure"
        check.warning = (f"{head}; with {_setting(item, c)} the same gains match it to {_pct(item.mismatch)}: set "
                         f"{_setting(item, c)} in [controller]")
        return check
    fits = [item for item in laws if item.fit_slow <= item.threshold_slow and item.fit_kp > 0 and item.fit_kd >= 0]
    if fits:
        item = conf if conf in fits else min(fits, key=lambda i: i.fit_mismatch)
        wrong = []
        if abs(item.fit_kp - c.kp) > 1e-3 * c.kp:
            wrong.append(f"kp = {_num(c.kp, 4)}")
        if abs(item.fit_kd - c.kd) > 1e-3 * max(c.kd, abs(item.fit_kd)):
            wrong.append(f"kd = {_num(c.kd, 4)}")
        other = _setting(item, c)
        if other:
            wrong.append(f'velocity_source = "{c.velocity_source}", reference_velocity = '
                         f"{str(c.reference_velocity).lower()}")
        check.explanation = "gains"
        per_count = _gains_per_file_unit(config, item)
        units = None if per_count else _unit_hint(log, config, item)
        if per_count:
            head = f"{head}; {per_count}"
        elif units:
            check.explanation = "units"
            head = f"{head}; {units}"
        check.warning = (f"{head}; the logged input fits kp = {_num(item.fit_kp, 4)}, kd = {_num(item.fit_kd, 3)}"
                         + (f" with {other}" if other else "")
                         + (f" (mismatch {_pct(item.fit_slow)} below {_num(slow_cutoff_hz(h))} Hz, where the "
                            "position's difference stands in for the state's velocity)"
                            if item.velocity_source == "state" and log.true_velocity is None
                            else f" (mismatch {_pct(item.fit_mismatch)})")
                         + "; the configuration has " + ", ".join(wrong or
                                                                                                    ["those"])
                         + ": set [controller] kp and kd" + (f" and {other}" if other else "") + " to the drive's"
                         + (" only if the log's units are right" if units else ""))
        return check
    scaled = _scaled_law(log, config, u, rv, vstate, keep, conf)
    if scaled is not None:
        f, left, units = scaled
        check.explanation = "units"
        check.warning = (f"{head}; below {_num(slow_cutoff_hz(h))} Hz it is {_num(f, 4)} times the configured law's "
                         f"command (mismatch {_pct(left)} of it): {units}")
        return check
    follows = tracking_factor(log)
    if follows is not None:
        # a position in counts beside a reference in rad (position_scale converts both alike): "no PD law of this
        # form reproduces it ... the drive's controller is not the configured PD law" named no unit
        check.explanation = "units"
        check.warning = (f"{head}; the position follows the reference at {_num(follows, 4)} times its size: the "
                         "position and reference columns look logged in different units ([log] position_scale "
                         "converts both alike, e.g. encoder counts beside a reference in rad); write them in one "
                         "unit in the file, and expect every method's estimates to be wrong until then")
        return check
    item = min(laws, key=lambda i: i.fit_slow)
    item = item if FLOOR_MULTIPLE * item.fit_slow < conf.fit_slow else conf
    check.explanation = "not a PD law"
    axes = mixed_axes(getattr(getattr(config, "log", None), "columns", None) or {})
    if axes:
        head = f"{head}; {axes}"
    check.warning = (f"{head}; no PD law of this form reproduces it: the best fit, kp = {_num(item.fit_kp, 4)}, "
                     f"kd = {_num(item.fit_kd, 3)} with velocity_source = \"{item.velocity_source}\", leaves "
                     f"{_pct(item.fit_slow)} below {_num(slow_cutoff_hz(h))} Hz (the position's uncertainty "
                     f"through the law allows {_pct(item.floor_slow)}): the drive's controller is not the configured "
                     "PD law (an integrator, a filter, a feed-forward not in the log), the input or position "
                     "column is not the loop's, or the log keeps every n-th sample of a faster loop (whose velocity "
                     "difference spans the loop's period, not the log's: log every controller sample); log a "
                     "feed-forward as [log] additive_input.  " + _law_consequence())
    return check


def _law_consequence() -> str:
    """What a law that is not the configured one does to each method: the estimation-system methods run the
    configured law on their own states and are biased by it, the batch LS's default less (its model-corrected
    instruments and derivative corrections come from a model run in the configured loop); the on-line plant
    regressions read the logged input, the plant's whatever law made it (a 3 s record of a drive with an unlogged
    feed-forward: rls 0.5 % off, batch-ls 5.3 %, proposed 215 %; ``tests/test_consistency.py``)."""
    loop = [n for n, m in METHODS.items() if not m.regression]
    plant = [n for n, m in METHODS.items() if m.regression and m.online]
    return (f"With another law in the drive, the methods that run an estimation system under the configured law "
            f"({', '.join(loop)}) are biased by it, and so, less, is batch-ls (its model-corrected default runs the "
            f"model in the configured loop); the on-line plant regressions on the logged input ({', '.join(plant)}) "
            "are not: identify with --method rls or kalman; a column that is not the loop's biases every method")


#: The size of the position relative to the reference (or its inverse) beyond which a closed loop whose position
#: follows the reference's shape is read as the two columns logged in different units (:func:`tracking_factor`).
TRACKING_UNITS_FACTOR = 20.0


def tracking_factor(log) -> float | None:
    """The least-squares factor ``k`` of ``position - mean ~ k (reference - mean)`` where the position follows the
    reference's shape (correlation at least 0.9) at a size beyond ``TRACKING_UNITS_FACTOR`` or below its inverse
    (a loop that tracks has ``k`` near 1); None otherwise, or for a constant reference."""
    x = np.asarray(log.position, dtype=float)
    r = np.asarray(log.reference, dtype=float)
    ok = np.isfinite(x) & np.isfinite(r)
    x, r = x[ok] - np.mean(x[ok]), r[ok] - np.mean(r[ok])
    rr, xx = float(r @ r), float(x @ x)
    if not (rr > 0 and xx > 0):
        return None
    xr = float(x @ r)
    k = xr / rr
    if xr / math.sqrt(rr * xx) < 0.9 or 1.0 / TRACKING_UNITS_FACTOR <= k <= TRACKING_UNITS_FACTOR:
        return None
    return k


def log_checks(log, config) -> tuple[list, dict]:
    """The checks of the record against the configuration that every method reports: the reference velocity
    (:func:`reference_velocity_check`), the controller (:func:`controller_consistency`) and the ``[reference]``
    sines (:func:`reference_sines_check`).

    Returns
    -------
    (warnings, details)
        ``details``: ``{"reference_velocity": ..., "controller": ..., "reference_sines": ...}`` for the result's
        settings.
    """
    warnings, details = [], {}
    msg, det = reference_velocity_check(log, config)
    details["reference_velocity"] = det
    rv = None
    if msg:
        warnings.append(msg)
        if det.get("residual", 1.0) <= REFERENCE_RATE_RESIDUAL and math.isfinite(det.get("ratio", math.inf)) \
                and det["ratio"] != 0:
            rv = np.asarray(log.reference_velocity, dtype=float) / det["ratio"]
        else:
            rv = np.gradient(np.asarray(log.reference, dtype=float), float(log.sample_time))
    check = controller_consistency(log, config, reference_velocity=rv)
    details["controller"] = None if check is None else check.details()
    if check is not None and check.warning:
        warnings.append(check.warning)
    msg, det = reference_sines_check(log, config)
    details["reference_sines"] = det
    if msg:
        warnings.append(msg)
    return warnings, details
