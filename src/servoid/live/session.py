"""One live identification: samples in as they arrive, the estimates, their std and the link's counts out.

:class:`LiveSession` is the network-free core of ``servoid live``: decoded samples
(:mod:`servoid.live.wire`) go through the :class:`~servoid.live.link.Link` (order,
duplicates, gaps) into the same guarded identifier as ``servoid identify``
(:func:`servoid.streaming.guarded_identifier`), one sample at a time, so that a run without
loss ends bit-identical to ``identify`` on the same log.

Memory is bounded whatever the length of the stream: a decimated history of at most
``history_points`` points for the dashboard (halved in resolution whenever it fills), and the
regression of the last ``recent`` samples, over which the std (the batch-means sandwich of
:func:`servoid.assessment.score_covariance`, weighted by the method's forgetting) and the
excitation (:func:`servoid.diagnostics.excitation`) are computed.

Time: the identifier counts samples (``t = t_first + k h``, as ``identify`` does on a log), and
so do the std's forgetting and 5 s excitation window, the drift's last 20 % and the dashboard's
time axis (:attr:`LiveSession.tk`); the machine's ``t`` is shown as the last sample's time and
checked: the stream's time step over its first :data:`RATE_SAMPLES` samples must be the
configured sample time within :data:`RATE_TOLERANCE` (:class:`SampleRateError` otherwise), and
within :data:`RATE_WARN_TOLERANCE` over :func:`rate_window` samples (a warning otherwise, said at
once: more than clock jitter explains, and the estimates biased by about as much); the stream's
interval measured is :attr:`LiveSession.measured_h` (``measured_sample_time``); a
step of ``t`` that departs from ``h`` per sequence number by more than :func:`jump_tolerance` is
warned as a time jump (counted in ``time_jumps``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..assessment import DRIFT_SHARE, drift_warnings, interval_warning, relative_std, score_covariance, tolerance_percent
from ..checkpoint import load_checkpoint, save_checkpoint
from ..config import Config
from ..consistency import log_checks
from ..diagnostics import excitation
from ..errors import ServoidError
from ..record import Log
from ..export import to_json_dict
from ..estimators.base import EstimatorHistory
from ..result import Identification
from ..sensing.encoder import grid_mismatch, position_unit
from ..streaming import guarded_identifier
from .link import DEFAULT_WINDOW, Link, clock_text

__all__ = ["LiveSession", "ERROR_JUMP", "SampleRateError", "warm_up", "compute_std", "LINK_COUNTS", "RECENT_SECONDS",
           "HISTORY_POINTS", "RATE_SAMPLES", "RATE_TOLERANCE", "RATE_WARN_TOLERANCE", "rate_window", "jump_tolerance",
           "JUMP_RUN", "GRID_SAMPLES"]

#: The link's counts that ``result.json`` and ``/api/state`` carry at the top level.
#: ``received + dropped`` is every sequence number from the first processed to the last (``dropped``: the gaps'
#: samples and the outages' ``outage_samples``); ``buffer_drops`` counts datagrams the system dropped at a full
#: receive buffer (Linux; 0 where it cannot be read): the receiver fell behind.
LINK_COUNTS = ("samples", "received", "dropped", "duplicates", "reordered", "malformed", "late", "stalls", "strays",
               "outages", "outage_samples", "buffer_drops", "time_jumps")
#: Sequence numbers over which the stream's time step is compared with the configured sample time ...
RATE_SAMPLES = 200
#: ... and the relative difference allowed.
RATE_TOLERANCE = 0.02
#: The relative difference of the stream's interval from the sample time beyond which a warning is given, over
#: :func:`rate_window` sequence numbers: a timestamp jitter of 1 ms moves the interval measured over 2 s by 0.1 %.
RATE_WARN_TOLERANCE = 0.002


def rate_window(h: float) -> int:
    """Sequence numbers over which the interval is compared with :data:`RATE_WARN_TOLERANCE`: 2000, at least 2 s."""
    return max(2000, int(round(2.0 / h)))


#: Reasons of the last malformed datagrams or lines kept (``/api/state``, the end's summary).
MALFORMED_KEPT = 5


def jump_tolerance(h: float) -> float:
    """Seconds by which ``t`` may depart from ``h`` per sequence number before it is a time jump: 0.1 s or 100 samples."""
    return max(0.1, 100.0 * h)


class SampleRateError(ServoidError):
    """The stream's time step is not the configured sample time (the run cannot go on)."""


#: Time jumps in a row before the rate check has passed that make the stream's step wrong, not its clock jumpy (a
#: clock in milliseconds against a sample time in seconds: every step a "time jump", and the rate never checked).
JUMP_RUN = 5
#: Received samples whose t repeats the one before's after which the stream is told its t lacks digits.
T_REPEATS_SAY = 10
#: Received positions over which the stream's position is checked against the configured sensor's grid, once.
GRID_SAMPLES = 2000
#: Seconds of the most recent regression kept for the std and the excitation (at most :data:`RECENT_MAX` samples).
RECENT_SECONDS = 20.0
RECENT_MAX = 20_000
#: The std's batch length is chosen afresh every this many computations (about a minute), reused in between.
BATCH_EVERY = 60
#: Points of the dashboard's decimated history.
HISTORY_POINTS = 2048
#: The normalised lambda_min of the last 5 s at or below which the live run warns that the excitation is too poor.
EXCITATION_WARN = 1e-4


def _finite(v):
    """``v`` as a float, or None when it is not finite (JSON has no NaN)."""
    v = float(v)
    return v if math.isfinite(v) else None


def compute_std(phi, y, tk, theta, rate, h, names, batch=None):
    """``(std, excitation, batch, message)``: the batch-means sandwich std of ``y ~ phi . theta`` with forgetting
    weights (:func:`servoid.assessment.score_covariance`), the lambda-PE of the last 5 s
    (:func:`servoid.diagnostics.excitation`), the batch length used, and the excitation's warning when it is at
    or below :data:`EXCITATION_WARN` (``identify``'s words, which name the parameters the data do not identify;
    "" otherwise).

    ``batch=None`` chooses the batch length from the score's correlation time (the costly part,
    about six times the rest); a given ``batch`` reuses one chosen before.
    """
    w = np.exp(-rate * (tk[-1] - tk)) if rate > 0 else None
    sc = score_covariance(phi, y, theta, w, batch=batch)
    std = np.sqrt(np.maximum(np.diag(sc["cov"]), 0.0)) * sc["tfactor"]
    last = tk >= tk[-1] - 5.0
    ex = excitation(phi[last], np.ones(int(last.sum()), dtype=bool), h, names, threshold=EXCITATION_WARN)
    message = "" if ex.worst > EXCITATION_WARN else "over the last 5 s of the stream: " + ex.message()
    return np.where(np.isfinite(std), std, np.inf), ex.worst, int(sc["batch"]), message


def warm_up(config: Config, method: str, sample_time: float, *, stop=None) -> None:
    """Run a throw-away copy of the identifier past its warm-up, and the std once, so that the compiled
    kernels and the statistics are ready before the first real sample arrives (loading them then would
    stall the link for up to seconds).  ``stop()``, checked between the steps, ends it early (a signal held
    by the caller)."""
    stop = stop or (lambda: False)
    guard = guarded_identifier(config, sample_time, method)
    # past the estimator's first updates (rls's wait out its filter: they compiled on the link's 1382nd sample)
    guard.warm_up()
    if stop():
        return
    # the record's checks (at the first GRID_SAMPLES samples) import their filters (a second): do it now too
    t = np.arange(GRID_SAMPLES) * sample_time
    x, r = np.sin(3.0 * t), np.sin(3.0 * t + 0.2)
    try:
        log_checks(Log(t=t, position=x, input=0.5 * config.controller.kp * (r - x), reference=r,
                       reference_velocity=3.0 * np.cos(3.0 * t + 0.2)), config)
    except Exception:  # noqa: BLE001 - only a warm-up: the run's own check says what is wrong
        pass
    if stop():
        return
    # the std's first computation imports its statistics (a tenth of a second): do it now too
    rng = np.random.default_rng(0)
    p = guard.theta.size
    phi = rng.standard_normal((500, p))
    compute_std(phi, phi.sum(axis=1), np.arange(500) * sample_time, np.ones(p), 0.0, sample_time,
                tuple(config.plant.parameters))


#: The live error-jump warning's factor (:meth:`LiveSession.error_jump`): a plant whose mass doubled left a review's
#: proposed run 500 times its error before, and 16 times 8 s later; a constant plant's error falls as it converges.
ERROR_JUMP = 10.0


def _checkpoint_sample_time(path):
    """The sample time a live checkpoint was written at (its session's ``h``), or None (not a live checkpoint, or
    unreadable: :func:`~servoid.checkpoint.load_checkpoint` then says what is wrong)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return float(z["s:h"]) if "s:h" in z.files else None
    except Exception:  # noqa: BLE001 - load_checkpoint names the problem
        return None


class LiveSession:
    """The guarded on-line identifier behind a :class:`Link`, with bounded diagnostics.

    Parameters
    ----------
    config : Config
    method : str
        An on-line method of the registry.
    sample_time : float
        The machine's sample time (s).
    window : int
        The link's reordering window (samples).
    limit : int
        Stop after this many samples (0: no limit); :attr:`done` turns true.
    recent : int, optional
        Samples of the most recent regression kept for the std and the excitation; default
        :data:`RECENT_SECONDS` of them, at least 100 and at most :data:`RECENT_MAX`.
    history_points : int
        Points of the dashboard's decimated history (halved in resolution whenever it fills).
    origin : str, optional
        Where ``sample_time`` came from, for the messages (``"--sample-time"``); default: the configuration's
        ``[log] sample_time`` or ``[simulation] sample_time`` when it is theirs.
    """

    def __init__(self, config: Config, method: str, sample_time: float, *, window: int = DEFAULT_WINDOW,
                 limit: int = 0, recent: int | None = None, history_points: int = HISTORY_POINTS,
                 origin: str | None = None):
        self.config = config
        self.method = method
        self.h = float(sample_time)
        logged = getattr(getattr(config, "log", None), "sample_time", None)
        if origin is None:
            # where the sample time came from, for the messages that name what to change
            origin = ("[log] sample_time" if logged is not None and float(logged) == self.h else
                      "[simulation] sample_time" if logged is None and config.simulation.sample_time == self.h else
                      "the sample time given")
        self.origin = origin
        self.guard = guarded_identifier(config, self.h, method)
        # the longest gap worth filling: beyond max_gap plus the differentiator's memory every further dropout only
        # holds the position and skips (docs/hardening.md); a longer one is an outage of this many dropouts
        self.link = Link(window, bridge=self.bridge_for(self.guard, window), sample_time=self.h)
        self.limit = int(limit)
        est = self.guard.online.estimator
        p = est.p
        self.names = tuple(config.plant.parameters)
        n = int(recent) if recent else int(min(max(round(RECENT_SECONDS / self.h), 100), RECENT_MAX))
        # the regression of the most recent updates, a ring
        self.recent_phi = np.zeros((n, p))
        self.recent_target = np.zeros(n)
        self.recent_t = np.zeros(n)
        self.recent_n = 0
        self.recent_at = 0
        # the dashboard's decimated history
        H = int(history_points)
        self.hist_t = np.zeros(H)
        self.hist_theta = np.zeros((H, p))
        self.hist_std = np.full((H, p), np.nan)
        self.hist_error = np.full(H, np.nan)
        self.hist_n = 0
        self.stride = 1
        self.err_sum = 0.0
        self.err_count = 0
        self.std = np.full(p, np.nan)
        self.std_at = -1
        self.std_batch = 0
        self.std_count = 0
        self.excitation = math.nan
        self.excitation_message = ""            # the warning of compute_std when the excitation is too poor
        self.samples = 0
        self.made = 0                           # of them, dropouts the link made (the rest were received)
        self.first_seq = -1
        self.next_seq = -1                      # the first sequence number not processed
        self.t_first = math.nan                 # the machine time of the first sample: tk = t_first + (k - 1) h
        self.tk = math.nan
        self.time_jumps = 0
        self.clock_epoch = 0                    # +1 at each time jump or jump of the sequence numbers (the lag's base)
        self.malformed_reasons = []
        self._rate_from = None                  # (seq, t) of this process's first received sample
        self._clock_from = None                 # (seq, t) where the interval's measure starts (after any jump)
        self.measured_h = math.nan              # the stream's interval measured (s): (t - t0) / (seq - seq0)
        self.rate_warned = False
        self.notify = None                      # called with a warning to say at once (the server: stderr)
        self._prev = None                       # (seq, t) of the last received sample processed
        self._jump_run = 0                      # time jumps in a row (every step one: t is not in seconds)
        self.t_repeats = 0                      # received samples whose t is the one before's (t with too few digits)
        self._jump_from = None                  # (seq, t) where that run started
        self._rate_ok = False                   # the rate check over RATE_SAMPLES passed in this process
        # the first GRID_SAMPLES received samples in a row (t, x, u, r, rv), for the sensor's grid and the record's
        # checks (the controller, the reference velocity), as identify checks a log
        self.grid_rows = np.zeros((GRID_SAMPLES, 5))
        self.grid_n = 0
        self._received_before = 0               # received before this process (a resumed run's)
        self.resumed_at = 0
        self.resumed_seq = -1
        self.t = math.nan
        self.first_update_t = math.nan          # the first update's time: where the drift's span starts
        self.malformed = 0
        self.stalls = 0
        self.buffer_drops = 0                   # datagrams the system dropped at the full receive buffer (the server)
        self.buffer_known = False               # whether buffer_drops could be read at all
        self.warnings = []
        self._out = []

    # -- samples in -------------------------------------------------------------------
    @staticmethod
    def bridge_for(guard, window: int) -> int:
        """The longest gap the link fills with dropouts: ``[faults] max_gap`` + the memory the guard skips + ``window``."""
        return int(guard.config.max_gap) + int(guard.window) + int(window)

    @property
    def received(self) -> int:
        """Samples processed that were received (not dropouts the link made): what ``--samples`` counts."""
        return self.samples - self.made

    @property
    def received_here(self) -> int:
        """Samples received by this process (a resumed run's earlier ones not included)."""
        return self.received - self._received_before

    @property
    def done(self) -> bool:
        return bool(self.limit) and self.received >= self.limit

    @property
    def theta(self) -> np.ndarray:
        return self.guard.theta

    def feed(self, records) -> int:
        """Take decoded samples (an array of :data:`~servoid.live.wire.RECORD`); returns how many were processed."""
        out = self._out
        push = self.link.push
        for s, t, x, u, r, rv in zip(records["seq"].tolist(), records["t"].tolist(), records["position"].tolist(),
                                     records["input"].tolist(), records["reference"].tolist(),
                                     records["reference_velocity"].tolist()):
            push(s, (t, x, u, r, rv), out)
        return self._process(out)

    def drain(self) -> int:
        """At the end of the stream: process what the link still holds (its gaps as dropouts)."""
        self.link.drain(self._out)
        return self._process(self._out)

    def count_malformed(self, n: int = 1, reason: str = "") -> None:
        self.malformed += n
        if reason:
            self.malformed_reasons.append(reason[:200])
            del self.malformed_reasons[:-MALFORMED_KEPT]

    def _process(self, out: list) -> int:
        done = 0
        guard = self.guard
        h = self.h
        limit = self.limit
        try:
            for seq, t, x, u, r, rv, made in out:
                if limit and self.samples - self.made >= limit:
                    break
                if self.samples == 0:
                    self.first_seq = seq
                    guard.t0 = t
                if self.t_first != self.t_first:
                    self.t_first = t - self.samples * h
                if made:
                    self.made += 1
                    if self.grid_n < GRID_SAMPLES:
                        self.grid_n = 0                 # the checks read samples in a row
                else:
                    self._check_time(seq, t)
                    if self.grid_n < GRID_SAMPLES:
                        if x == x:
                            # on the identifier's time (it counts samples), not the machine's t
                            self.grid_rows[self.grid_n] = (self.t_first + self.samples * h, x, u, r, rv)
                            self.grid_n += 1
                            if self.grid_n == GRID_SAMPLES:
                                self._check_record()
                        else:
                            self.grid_n = 0
                guard.update(x, u, r, rv)
                self.samples += 1
                self.next_seq = seq + 1
                self.t = t
                self.tk = tk = self.t_first + (self.samples - 1) * h
                self._after(tk)
                done += 1
        finally:
            out.clear()
        return done

    def _check_time(self, seq: int, t: float) -> None:
        """The stream's time step against ``h`` (once, over the first samples) and jumps of ``t`` (every sample)."""
        h = self.h
        prev = self._prev
        self._prev = (seq, t)
        if prev is None or not 0 < seq - prev[0] <= self.link.bridge + 1:
            # the first sample, or the link's sequence numbers jumped (an outage or a wrap: the link says so)
            if prev is not None:
                self.clock_epoch += 1
            self._rate_from = self._clock_from = (seq, t)
            return
        step = t - prev[1] - (seq - prev[0]) * h
        if abs(step) > jump_tolerance(h):
            if not self._jump_run:
                self._jump_from = prev
            self._jump_run += 1
            if self._jump_run >= JUMP_RUN and not self._rate_ok:
                # not a clock that jumped once but every step beyond h: a clock in other units, a wrong sample time
                jf = self._jump_from
                raise SampleRateError(self._rate_error((t - jf[1]) / (seq - jf[0]), jf[0], seq))
            self.time_jumps += 1
            self.clock_epoch += 1
            self._rate_from = self._clock_from = (seq, t)
            self.warnings.append(f"time jump: t went from {clock_text(prev[1], h)} s to {clock_text(t, h)} s "
                                 f"between seq {prev[0]} and {seq} ({step:+.6g} s beyond the {h:g} s per sample); "
                                 "the std, the drift and the dashboard run on the sample count, not on t")
            del self.warnings[:-10]
            return
        self._jump_run = 0
        if t == prev[1]:
            self.t_repeats += 1
            if self.t_repeats == T_REPEATS_SAY:
                self._say(f"the machine's t repeats its value: seq {seq} has the t of seq {prev[0]}, "
                          f"{clock_text(t, h)} s ({T_REPEATS_SAY} samples so far): t is sent with too few digits "
                          "(C's %g keeps 6: at 3000 s a step of 10 ms), or the machine's clock ticks more coarsely "
                          "than its loop, and the stream's interval is measured only to that; send t in seconds with "
                          "all its digits (%.17g in C, repr in Python)")
        cf = self._clock_from
        if cf is not None and seq > cf[0]:
            self.measured_h = dt = (t - cf[1]) / (seq - cf[0])
            if not self.rate_warned and seq - cf[0] >= rate_window(h) and not abs(dt / h - 1.0) <= RATE_WARN_TOLERANCE:
                self.rate_warned = True
                self._say(f"the stream's sample interval is {dt:.6g} s ({1 / dt:.6g} Hz) over seq {cf[0]} to {seq}, "
                          f"{100 * (dt / h - 1):+.2g} % from the sample time {h:g} s ({1 / h:g} Hz, {self.origin}): "
                          f"more than clock jitter explains ({100 * RATE_WARN_TOLERANCE:g} %), and the estimates are "
                          f"biased by about as much; {self._repeats_first()}{self._fix(dt)} (servoid identify on the "
                          "recorded log uses the log's own step)")
        rf = self._rate_from
        if rf is not None and seq - rf[0] >= RATE_SAMPLES:
            self._rate_from = None              # checked once per process
            dt = (t - rf[1]) / (seq - rf[0])
            if not abs(dt / h - 1.0) <= RATE_TOLERANCE:
                raise SampleRateError(self._rate_error(dt, rf[0], seq))
            self._rate_ok = True

    def _fix(self, dt: float) -> str:
        """How to run at the stream's step ``dt``: where the sample time came from decides what to change."""
        if self.origin == "[log] sample_time":
            # OnlineIdentifier refuses a --sample-time other than a configured [log] sample_time
            return f"set [log] sample_time = {dt:.6g} in the config (and tune the config for that rate)"
        return f"restart with --sample-time {dt:.6g} (and a config tuned for that rate)"

    def _rate_error(self, dt: float, seq0: int, seq: int) -> str:
        """The message of :class:`SampleRateError` for the stream's step ``dt`` over ``seq0 .. seq``."""
        h = self.h
        if not dt > 0:
            # before: "the stream's time step is 0 s (inf Hz) ...: restart with --sample-time 0", which is refused
            return (f"the stream's t did not advance over seq {seq0} to {seq} ({dt:.6g} s per sample, where the sample "
                    f"time is {h:g} s, {self.origin}): the machine's t is frozen, or sent with too few digits (C's %g "
                    "keeps 6: on the Unix-epoch clock, 1.76664e+09 for 10 s on end); send t in seconds with all its "
                    "digits (%.17g in C, repr in Python; docs/live.md)")
        head = (f"the stream's time step is {dt:.6g} s ({1 / dt:.6g} Hz) over seq {seq0} "
                f"to {seq}, but the sample time is {h:g} s ({1 / h:g} Hz, {self.origin}): identifying with the wrong "
                "sample time gives wrong estimates; ")
        for factor, unit in ((1e3, "milliseconds"), (1e6, "microseconds"), (1e9, "nanoseconds")):
            if abs(dt / h / factor - 1.0) <= RATE_TOLERANCE:
                return head + (f"the step is {factor:g} times the sample time: the machine's t looks like {unit}; "
                               f"send t in seconds (t / {factor:g}; the wire's t is in s, docs/live.md)")
        return head + self._repeats_first() + self._fix(dt)

    def _repeats_first(self) -> str:
        """Before a sample-time fix: the digits of t, when it repeats (its measured step is then its resolution's)."""
        if not self.t_repeats:
            return ""
        # before: a sender printing t with %g at 3000 s was told "restart with --sample-time 0.001004"
        return (f"but t repeats its value on {self.t_repeats} samples, so the step is measured only to its "
                "resolution: first send t with all its digits (%.17g in C, repr in Python), and only if the step "
                "stays off, ")

    def _check_record(self) -> None:
        """The first :data:`GRID_SAMPLES` received samples in a row checked as ``identify`` checks a record: the
        positions against the configured sensor's grid (:func:`servoid.sensing.encoder.grid_mismatch`: a machine
        that sends raw encoder counts or degrees where the config is in radians is named, with the factor; the
        stream is taken in the config's units, no ``[log]`` scale applies to it), and the input against the
        configured controller and the reference velocity against the reference
        (:func:`servoid.consistency.log_checks`: wrong gains bias the proposed method, a review's joint by 15 %)."""
        where = f"over the first {self.grid_n} samples of the stream: "
        rows = self.grid_rows[:self.grid_n]
        try:
            log = Log(t=rows[:, 0].copy(), position=rows[:, 1].copy(), input=rows[:, 2].copy(),
                      reference=rows[:, 3].copy(), reference_velocity=rows[:, 4].copy())
        except ServoidError:
            log = None                          # a time axis the log checks cannot read (jitter): not checked
        try:
            found = log_checks(log, self.config)[0] if log is not None else []
        except Exception as exc:  # noqa: BLE001 - advisory: a check that cannot read these samples never ends the run
            found = []
            self.warnings.append(f"{where}the record's checks could not run ({type(exc).__name__}: {str(exc)[:120]})")
        for text in found:
            self._say(where + text.replace("the logged input", "the input").replace(" over the record", ""))
        sensor = self.config.sensor
        step = float(sensor.step)
        if not step > 0:
            return
        x = rows[:, 1]
        unit = position_unit(x, step, sensor.noise_std)
        if unit is not None:
            scale, why, how = unit
            logged = float(getattr(self.config.log, "position_scale", 1.0) or 1.0)
            note = (f" (the config's [log] position_scale = {logged!r} is for reading logs: servoid live applies no "
                    "[log] scale; servoid replay sends a log scaled)" if logged != 1.0 else "")
            self._say(where + f"sensor: {why.replace('logged', 'sent')}: servoid live takes the position, the "
                      f"reference and the reference velocity in the config's units{note}; multiply them by "
                      f"{scale!r} ({how}) before sending, or the estimates are wrong")
            return
        message = grid_mismatch(x, step, sensor.noise_std, encoder_ppr=int(getattr(sensor, "encoder_ppr", 0) or 0))
        if message:
            self._say(where + message)

    def _say(self, text: str) -> None:
        """A warning, kept (the last 10) and said at once where :attr:`notify` says."""
        self.warnings.append(text)
        del self.warnings[:-10]
        if self.notify is not None:
            self.notify(text)

    def _after(self, tk: float) -> None:
        """The update's regression into the ring, the history point."""
        est = self.guard.online.estimator
        e = est.error
        if e == e:  # an update (not NaN): its regression into the ring
            if self.first_update_t != self.first_update_t:
                self.first_update_t = tk
            i = self.recent_at
            self.recent_phi[i] = est.update_regressor
            self.recent_target[i] = est.target
            self.recent_t[i] = tk
            self.recent_at = i + 1 if i + 1 < self.recent_target.size else 0
            if self.recent_n < self.recent_target.size:
                self.recent_n += 1
            self.err_sum += e * e
            self.err_count += 1
        if self.samples % self.stride == 0:
            self._record()

    def _record(self) -> None:
        H = self.hist_t.size
        if self.hist_n == H:
            # full: halve the resolution, keep every other point
            keep = slice(1, H, 2)
            m = H // 2
            self.hist_t[:m] = self.hist_t[keep]
            self.hist_theta[:m] = self.hist_theta[keep]
            self.hist_std[:m] = self.hist_std[keep]
            self.hist_error[:m] = self.hist_error[keep]
            self.hist_n = m
            self.stride *= 2
            if self.samples % self.stride:
                return
        k = self.hist_n
        self.hist_t[k] = self.tk
        self.hist_theta[k] = self.guard.theta
        self.hist_std[k] = self.std
        self.hist_error[k] = math.sqrt(self.err_sum / self.err_count) if self.err_count else math.nan
        self.err_sum = 0.0
        self.err_count = 0
        self.hist_n = k + 1

    # -- diagnostics -------------------------------------------------------------------
    def _recent(self):
        n, at = self.recent_n, self.recent_at
        size = self.recent_target.size
        order = np.arange(at - n, at) % size
        return self.recent_phi[order], self.recent_target[order], self.recent_t[order]

    def update_std(self, *, fresh: bool = False) -> None:
        """Recompute the std and the excitation over the recent updates (``fresh``: the batch length too)."""
        inputs = self.std_inputs(fresh=fresh)
        if inputs is not None:
            self.apply_std(compute_std(*inputs))

    def std_inputs(self, *, fresh: bool = False):
        """A copy of what :func:`compute_std` needs (None when nothing new or too few updates).

        Taking the copy is quick; the computation can then run on another thread
        (:class:`~servoid.live.server.LiveServer` does) while samples keep arriving.  The batch
        length is chosen afresh every :data:`BATCH_EVERY` computations (and when ``fresh``),
        reused in between.
        """
        if self.std_at == self.samples and not fresh:
            return None
        self.std_at = self.samples
        p = self.guard.theta.size
        if self.recent_n <= 20 * (p + 1):
            return None
        phi, y, tk = self._recent()
        est = self.guard.online.estimator
        rate = est.info.rate if est.info is not None else 0.0
        self.std_count += 1
        batch = None if fresh or not self.std_batch or self.std_count % BATCH_EVERY == 0 else self.std_batch
        return phi, y, tk, self.guard.theta.copy(), rate, self.h, self.names, batch

    def apply_std(self, values) -> None:
        """Take the result of :func:`compute_std`."""
        std, ex, batch, message = values
        self.std[:] = std
        self.excitation = ex
        self.std_batch = batch
        self.excitation_message = message

    def counts(self) -> dict:
        """The counts of :data:`LINK_COUNTS`."""
        link = self.link
        return {"samples": self.samples, "received": self.received, "dropped": link.dropped,
                "duplicates": link.duplicates, "reordered": link.reordered, "malformed": self.malformed,
                "late": link.late, "stalls": self.stalls, "strays": link.strays, "outages": link.outages,
                "outage_samples": link.outage_samples, "buffer_drops": self.buffer_drops, "time_jumps": self.time_jumps}

    def all_warnings(self, *, final: bool = False) -> list:
        """What the engineer must know now: divergence, a stopped identifier, data faults, loss, stalls, weak
        excitation, and as ``identify`` says them: estimates still moving over the last 20 % of the stream (from
        the decimated history) and 95 % intervals wider than the tolerance.  ``final``: at the end of the run, when
        an identifier that never made an update is said too (:meth:`never_started`; during the run it is starting)."""
        est = self.guard.online.estimator
        out = [] if self.received_here else [self.nothing_received()]
        if final and self.received_here and not self.started:
            out.append(self.never_started())
        if self.link.restarted:
            out.append(self.link.restarted)
        if self.resumed_at:
            out.append(f"resumed at sample {self.resumed_at} (sequence number {self.resumed_seq}) from a checkpoint: "
                       "the estimates, the std's recent regression and the history carry on as in an uninterrupted "
                       "run")
        out += [est.diverged] if est.diverged else []
        out += [w for w in (est.refusal_warning(),) if w]
        if self.guard.stopped:
            out.append(self.guard.stopped)
        if est.change is not None and est.change.count:
            out.append(est.change.message(self.guard.t0))
        faults = {k: v for k, v in self.guard.counts.items() if v}
        if faults:
            out.append("data faults handled: " + ", ".join(f"{k} {v}" for k, v in faults.items()))
        c = self.counts()
        lost = {k: c[k] for k in ("dropped", "duplicates", "reordered", "malformed", "late", "strays", "outages")
                if c[k]}
        if lost:
            out.append("link: " + ", ".join(f"{k} {v}" for k, v in lost.items())
                       + (f" ({c['outage_samples']} of the dropped in the outages)" if c["outages"] else ""))
        if self.buffer_drops:
            out.append(f"the receiver fell behind: the system dropped {self.buffer_drops} datagrams at the full "
                       "receive buffer (the processing did not keep up with the stream); their samples are among the "
                       "dropped: send fewer samples per second (or a slower replay), run a cheaper method, or give "
                       "servoid live a core of its own")
        elif c["dropped"] and self.buffer_known:
            out.append(f"the receive buffer never overflowed: the {c['dropped']} samples dropped were lost on the way "
                       "(or late, or never sent), not by the receiver")
        if self.malformed_reasons:
            out.append(f"malformed: the last {len(self.malformed_reasons)} reasons: " + "; ".join(self.malformed_reasons))
        out += [e for e in self.link.events if e != "link: " + self.link.restarted]
        if self.excitation_message:
            out.append(self.excitation_message)
        jump = self.error_jump() if est.change is None else None
        if jump:
            out.append(jump)
        return out + self._std_warnings() + list(self.warnings)

    def error_jump(self) -> str | None:
        """A warning when the method's error over the newest tenth of the history (at least 3 points) is more than
        :data:`ERROR_JUMP` times its median over the history before it (its first fifth, the start-up, left out):
        the plant changed, or the machine's loop did, and the estimates no longer describe it; None otherwise."""
        n = self.hist_n
        if n < 20:
            return None
        e = self.hist_error[:n]
        recent = max(3, n // 10)
        before = e[n // 5:n - recent]
        before = before[np.isfinite(before)]
        now = e[n - recent:]
        now = now[np.isfinite(now)]
        if before.size < 3 or now.size < 3:
            return None
        ref, last = float(np.median(before)), float(np.median(now))
        if not (ref > 0 and last > ERROR_JUMP * ref):
            return None
        since = float(self.hist_t[n - recent])
        return (f"the method's error since t = {clock_text(since, self.h)} s is {last / ref:.3g} times its level "
                f"before (rms {last:.3g} against {ref:.3g}): the machine changed (a load picked up or put down, a new "
                "tool) or its loop did, and the estimates may describe neither the old plant nor the new; enable "
                "[identifier.change] (enabled = true) to detect a change and follow it, or restart the run")

    @property
    def started(self) -> bool:
        """Whether the identifier has made an update (this run or the checkpoint's): before it, the estimates are
        ``theta0``."""
        return math.isfinite(self.first_update_t)

    def never_started(self) -> str:
        """The warning of a run whose identifier made no update (as ``servoid identify`` refuses a record too short
        for the method's start-up)."""
        skipped = int(self.guard.counts.get("skipped", 0))
        return (f"the identifier never started: no update in the {self.samples} samples processed "
                f"({self.samples * self.h:.3g} s of the stream): the stream ended within the method's start-up "
                f"(the derivative source's window or the filter's settling; servoid identify refuses a record this "
                f"short)" + (f", and {skipped} samples were skipped as faulty" if skipped else "")
                + "; the estimates are theta0, the initial values, nothing was identified: stream for longer")

    def nothing_received(self) -> str:
        """The warning of a run that received no sample."""
        resumed = f" since the resume at sample {self.resumed_at}" if self.resumed_at else ""
        return (f"no valid sample received{resumed}: the estimates are "
                f"{'the checkpoint' if self.resumed_at else 'theta0, the initial values'}, nothing was identified; "
                f"check that the machine sends to the --listen address, in the wire format of docs/live.md "
                f"({self.malformed} malformed datagrams, samples or lines)")

    def _std_warnings(self) -> list:
        """``identify``'s warnings (a) and (e) (:mod:`servoid.assessment`) on the live std: nothing until it exists."""
        if not np.all(np.isfinite(self.std)) or not self.hist_n:
            return []
        theta = self.guard.theta
        tol = tolerance_percent(self.config)
        t = self.hist_t[:self.hist_n]
        # the span of the updates, as identify's (the history's first points may hold theta0 before the first update)
        start = self.first_update_t if math.isfinite(self.first_update_t) else t[0]
        cut = t[-1] - DRIFT_SHARE * (t[-1] - max(t[0], start))
        then = self.hist_theta[max(int(np.searchsorted(t, cut, side="right")) - 1, 0)]
        out, _ = drift_warnings(theta, then, self.std, self.names, tol, span="stream")
        wide = interval_warning(relative_std(theta, self.std), self.names, tol)
        return out + ([wide] if wide else [])

    def state(self) -> dict:
        """What ``GET /api/state`` returns (the server adds ``lag_ms``, ``rate_hz`` and ``running``)."""
        th = self.guard.theta
        truth = self.config.truth_at(self.t) if self.samples else self.config.plant.theta
        out = {"method": self.method, "samples": self.samples, "t": _finite(self.t),
               "parameters": {n: _finite(v) for n, v in zip(self.names, th)},
               "std": {n: _finite(v) for n, v in zip(self.names, self.std)},
               "true": {n: float(v) for n, v in zip(self.names, truth)} if truth is not None else None,
               "output_error_rms": _finite(self.hist_error[self.hist_n - 1]) if self.hist_n else None,
               "excitation": _finite(self.excitation), "stream_t": _finite(self.tk),
               "measured_sample_time": _finite(self.measured_h),
               "warnings": self.all_warnings(), "faults": dict(self.guard.counts),
               "malformed_reasons": list(self.malformed_reasons)}
        out.update(self.counts())
        return out

    def history(self) -> dict:
        """The decimated history for the dashboard's charts (JSON-able, NaN as None)."""
        n = self.hist_n

        def col(a):
            return [_finite(v) for v in a[:n]]

        return {"t": col(self.hist_t), "stride": self.stride, "output_error_rms": col(self.hist_error),
                "parameters": {name: col(self.hist_theta[:n, i]) for i, name in enumerate(self.names)},
                "std": {name: col(self.hist_std[:n, i]) for i, name in enumerate(self.names)}}

    # -- the end --------------------------------------------------------------------------
    def identification(self) -> Identification:
        """The run so far as an :class:`~servoid.result.Identification` (final estimates, std, warnings)."""
        self.update_std(fresh=True)
        est = self.guard.online.estimator
        cfg = self.config
        theta = self.guard.theta.copy()
        std = self.std.copy() if np.all(np.isfinite(self.std)) else None
        physical = cfg.physical.to_physical(theta, cfg.plant.parameters, cfg.plant.phi) if cfg.physical else None
        # the live std as identify's (its table said "no std" beside the model parameters' std); no covariance here
        physical_std = (cfg.physical.to_physical_std(theta, std, cfg.plant.parameters, cfg.plant.phi)
                        if cfg.physical and std is not None else None)
        truth = cfg.truth_at(self.t) if self.samples else cfg.plant.theta
        truth = None if truth is None else np.array(truth)
        source = self.guard.online.estimator.source_config
        settings = {"config": cfg.source, "differentiator": dataclasses.asdict(source),
                    "sample_time": self.h, "measured_sample_time": _finite(self.measured_h), "samples": self.samples, "resumed_at": self.resumed_at, "streaming": True,
                    "live": True, "runs_as": self.guard.online.estimator.method,
                    "first_sequence": self.first_seq, "next_sequence": self.next_sequence,
                    "faults": dict(self.guard.counts), "fault_events": list(self.guard.events),
                    "link": self.link.counts(), "uncertainty": "sandwich",
                    "uncertainty_samples": int(self.recent_n), "excitation_lambda_min": _finite(self.excitation)}
        if est.change is not None:
            settings["change"] = est.change.summary(self.guard.t0)
        nan = np.full(1, np.nan)
        hist = EstimatorHistory(theta[None, :], nan, np.ones(1, dtype=bool), nan, nan, nan, est.diverged)
        return Identification(self.method, est.label, cfg.plant.parameters, theta, est.theta0.copy(), truth,
                              np.array([self.t]), hist, settings, std=std, warnings=self.all_warnings(final=True),
                              physical=physical, physical_std=physical_std)

    def result_table(self) -> str:
        """The final table, as ``servoid identify`` prints it."""
        return self.identification().table()

    def result(self) -> dict:
        """``result.json``: the schema of ``servoid identify --json`` plus the link's counts."""
        out = to_json_dict(self.identification(), self.config)
        out.update(self.counts())
        out["measured_sample_time"] = _finite(self.measured_h)
        return out

    @property
    def next_sequence(self) -> int:
        """The first sequence number not processed (where ``--resume`` continues; -1 before any sample)."""
        return self.next_seq if self.samples else self.link.next

    def save(self, path) -> None:
        """Checkpoint (atomic): the identifier, the link's position and counts, the diagnostics."""
        nxt = self.next_sequence
        save_checkpoint(path, self, sample=nxt if nxt >= 0 else 0, config=self.config, method=self.method)

    def load(self, path) -> int:
        """Resume from a checkpoint of the same configuration and method; returns the next sequence number."""
        limit, window = self.limit, self.link.window
        written = _checkpoint_sample_time(path)
        if written is not None and written != self.h:
            # before: "written with other settings of the estimator ... servoid 0.1.0 derived them differently"
            raise ServoidError(f"checkpoint {str(path)!r} was written by a run at the sample time {written!r} s, and "
                               f"this run's is {self.h!r} s ({self.origin}): a run cannot change its sample time; "
                               f"resume at {written!r} s (--sample-time {written!r}, or the config that gave it), or "
                               "start afresh without --resume")
        nxt = load_checkpoint(path, self, config=self.config, method=self.method)
        # the run's own options, not the checkpoint's
        self.limit, self.link.window = limit, window
        self.link.next = self.next_seq = nxt if self.samples else -1
        self.link.top = self.link.next - 1
        self.link.pending.clear()
        self.link.restarted = ""
        self.link.bridge = self.bridge_for(self.guard, window)
        self.resumed_at = self.samples
        self.resumed_seq = nxt
        self._rate_ok = False                   # checked afresh in this process
        self._received_before = self.received
        return nxt
