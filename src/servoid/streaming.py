"""One sample at a time over a record: the fault guard, periodic checkpoints and resumption.

:func:`stream` runs an :class:`~servoid.assembly.OnlineIdentifier` behind a
:class:`~servoid.faults.FaultGuard` over a log, writing a checkpoint every ``checkpoint_every``
samples (and at the end) and optionally resuming from one; it returns the raw run
(:class:`StreamRun`), which :func:`servoid.identification.identify_streaming` turns into an
:class:`~servoid.result.Identification`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .assembly import OnlineIdentifier
from .checkpoint import (RecordDigest, checkpoint_sample_time, checkpoint_weights_samples, load_checkpoint,
                         save_checkpoint)
from .config import Config, check_config
from .errors import ServoidError
from .estimators.base import EstimatorHistory
from .faults import FaultConfig, FaultGuard
from .record import Log

__all__ = ["StreamRun", "stream", "guarded_identifier", "RESUME_SAMPLE_TIME_TOLERANCE"]

#: The relative difference between a checkpoint's sample time and the log's within which a resumed run goes on at the
#: checkpoint's (a longer record's mean step; the record's first samples are the checkpoint's, by their digests).
RESUME_SAMPLE_TIME_TOLERANCE = 0.01


@dataclass
class StreamRun:
    """What :func:`stream` leaves: the guarded identifier, its estimator, the history and where it started."""

    online: FaultGuard
    estimator: object
    history: EstimatorHistory
    start: int
    #: the sample time the estimator runs at: the log's, or on a resume the checkpoint's (its record's mean step)
    sample_time: float = 0.0


def guarded_identifier(config: Config, sample_time: float, method: str | None = None, *,
                       t0: float = 0.0) -> FaultGuard:
    """The configured on-line identifier behind the fault guard: the one per-sample update of every streaming path
    (public as ``servoid.guarded_identifier``).

    ``update(position, input, reference, reference_velocity)`` takes one sample, ``position`` NaN for a dropout,
    and returns a copy of the estimates; the configuration's ``[faults]`` (or its defaults: gaps bridged up to
    ``max_gap`` samples, then held and skipped) handles dropouts, spikes, a frozen encoder, bounds and divergence,
    and ``summary()`` lists what it did.  :func:`stream` runs it over a record; :mod:`servoid.live` runs it over
    samples as they arrive.  Sharing it is what makes a live run without loss bit-identical to ``identify``.
    ``method`` defaults to the configuration's; ``t0`` is the first sample's time (the events' times).
    """
    config = check_config(config, "guarded_identifier")
    method = method or config.identifier.method
    return FaultGuard(OnlineIdentifier(config, sample_time, method, guarded=True), config.faults or FaultConfig(),
                      parameters=config.plant.parameters, sample_time=sample_time,
                      saturation=config.controller.saturation, t0=float(t0))


def stream(log: Log, config: Config, method: str, *, checkpoint=None, checkpoint_every: int = 0,
           resume=None) -> StreamRun:
    """Run ``method`` sample by sample over ``log`` (bit-identical to the batch run), with checkpoints."""
    # a resumed run goes on at the sample time its estimator was built for: the mean step of a record grown since
    # (stamps that jitter, or rounded in the last bit) differed from it, and the resume was refused as "written with
    # other settings ... servoid 0.1.0 derived them differently"
    h = float(log.sample_time)
    was = checkpoint_sample_time(resume) if resume is not None else None
    if was is not None and was != h and abs(was / h - 1.0) <= RESUME_SAMPLE_TIME_TOLERANCE:
        h = was
    online = guarded_identifier(config, h, method, t0=float(log.t[0]))
    n = len(log)
    start = 0
    rv = log.reference_velocity_or_zeros(config.controller.reference_velocity)
    x, u, r = log.position, log.input, log.reference
    # the samples a checkpoint has seen: it resumes on this record (or this record grown), not on another log
    digest = RecordDigest({"t": log.t, "position": x, "reference": r, "input": u, "reference_velocity": rv})
    # the record the weights were chosen on (identify chooses them on the record a run starts on, and a resumed run
    # keeps them): this one, or the one the checkpoint's run started on
    chosen_on = n if resume is None else checkpoint_weights_samples(resume)
    if resume is not None:
        start = load_checkpoint(resume, online, config=config, method=method,
                                record=lambda k: digest.digest(k) if k <= n else None)
        if not 0 <= start <= n:
            raise ServoidError(f"checkpoint {resume!r} stops at sample {start}, beyond this log's {n} samples")
        if start == n:
            raise ServoidError(f"checkpoint {resume!r} stops at sample {start}, the end of this log: nothing is left "
                               "to identify (it is the final state of a finished run); run without --resume for the "
                               "whole result, or resume on a log that goes on beyond it")
    est = online.online.estimator
    p = est.p
    theta = np.full((n, p), np.nan)
    phi = np.full((n, p), np.nan)
    target = np.full(n, np.nan)
    active = np.zeros(n, dtype=bool)
    for k in range(start, n):
        theta[k] = online.update(x[k], u[k], r[k], rv[k])
        if not math.isnan(est.error):
            active[k] = True
            phi[k] = est.update_regressor
            target[k] = est.target
        if checkpoint and checkpoint_every and (k + 1) % checkpoint_every == 0:
            save_checkpoint(checkpoint, online, sample=k + 1, config=config, method=method,
                            record=digest.digest(k + 1), weights_samples=chosen_on, sample_time=h)
    if checkpoint:
        save_checkpoint(checkpoint, online, sample=n, config=config, method=method, record=digest.digest(n),
                        weights_samples=chosen_on, sample_time=h)
    nan = np.full(n, np.nan)
    # a run the guard stopped ([faults] diverge) diverged too: a sweep counted its frozen estimates as a success, and
    # the twins and the weight choice scored them
    hist = EstimatorHistory(theta, nan.copy(), active, nan, nan, nan, est.diverged or online.stopped,
                            {"phi": phi, "target": target})
    return StreamRun(online, est, hist, start, h)
