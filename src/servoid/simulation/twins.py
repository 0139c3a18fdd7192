"""Simulated twins of a record: the identified model in the record's own loop, new sensor noise.

A twin replays what produced the log with known parameters: the configured plant terms with
``theta`` (usually the identified values), the configured PD controller and sensor, driven by
the log's recorded reference (and additive input), from the log's first position at rest,
with the log's sample time and length.  Identifying a twin with the same method shows what
that method does on such a record when the truth is known (``servoid.assessment``,
``servoid tune``).

A replay integrates the model with fewer RK4 substeps than the configured simulation when the model
is smooth enough over the record's range (:func:`replay_substeps`): the configured count (4 where it is
not set) is the ceiling, so a stiff model (sharp friction) keeps it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..control.reference import SampledReference
from ..errors import ConfigError, ServoidError
from ..models.stiffness import fastest_rate, substeps_for
from ..sensing.encoder import SensorConfig
from .closed_loop import DEFAULT_SUBSTEPS, SimulationConfig, simulate_closed_loop

__all__ = ["simulate_twins", "iter_twins", "beyond_range", "twin_rng", "twin_starts", "twin_sensor", "model_trajectory", "replay_substeps"]


def twin_sensor(log, sensor: SensorConfig) -> SensorConfig:
    """The configured sensor, or, when the configuration gives an ideal one, the quantization
    step read off the log (the smallest nonzero position change, when every change is a whole
    multiple of it)."""
    if sensor.resolution or sensor.encoder_ppr or sensor.noise_std:
        return sensor
    d = np.abs(np.diff(np.asarray(log.position, dtype=float)))
    d = d[np.isfinite(d) & (d > 0)]
    if d.size < 10:
        return sensor
    step = float(d.min())
    ratio = d / step
    if step > 0 and np.mean(np.abs(ratio - np.rint(ratio)) < 1e-3) > 0.99:
        return dataclasses.replace(sensor, resolution=step)
    return sensor


def replay_substeps(log, config, theta) -> int:
    """RK4 substeps per sample of a replay of ``log`` with ``theta``: the fewest that keep each substep within
    ``RK4_STEP / lambda`` (:mod:`servoid.models.stiffness`; ``lambda`` over the record's positions and their
    central-difference velocities), at least 1 and at most ``[simulation] substeps`` (where it is not set,
    :data:`~servoid.simulation.closed_loop.DEFAULT_SUBSTEPS`).

    On zoo seeds 2 and 13 (96 plants, ``docs/performance.md``) the replay's position moved by at most 2.7e-3 of
    a quantum against the configured 4 substeps; 67 of the 96 replays take 1 substep, 14 keep 4.
    """
    ceiling = int(config.simulation.substeps or DEFAULT_SUBSTEPS)
    x = np.asarray(log.position, dtype=float)
    if x.size < 3 or ceiling <= 1:
        return max(ceiling, 1)
    h = float(log.sample_time)
    return substeps_for(fastest_rate(config.plant.phi, theta, x, np.gradient(x, h)), h, ceiling)


def twin_starts(x0: float, step: float, n: int, base: int) -> list[float]:
    """The twins' initial positions: ``x0`` (the log's first, measured, position) plus, when the sensor
    quantizes, an offset drawn uniformly in ``[-step/2, step/2)`` from ``default_rng([base, i, 1])``.

    The logged start says where the plant was only to within one quantum.  Each twin draws where in that
    cell it starts, so that its quantization errors are its own: with a noise-free encoder the twins
    would otherwise be the same record, and their spread (``servoid.assessment.twin_std``) one
    deterministic deviation times a Student factor.  The stream is apart from the noise's
    (:func:`twin_rng`), so a noisy sensor's draws are unchanged."""
    if not step > 0.0:
        return [x0] * n
    return [x0 + step * (float(np.random.default_rng([base, i, 1]).random()) - 0.5) for i in range(n)]


def twin_rng(base: int, i: int) -> np.random.Generator:
    """Twin ``i``'s noise: the ``i``-th child of the seed ``base`` (``SeedSequence(base, spawn_key=(i,))``), never the
    stream ``default_rng(base)`` a record simulated with that seed drew.  (``default_rng([base, i])`` was it for
    ``i = 0``: numpy pads a seed's words with zeros, so ``[base, 0]`` is ``base``; twin 0 replayed the record's own
    noise, and ``validate`` measured its reference on it: the true parameters "did not explain" a noisy record.)"""
    return np.random.default_rng(np.random.SeedSequence(int(base), spawn_key=(int(i),)))


def simulate_twins(log, config, theta, n: int, *, seed: int | None = None, infer_sensor: bool = True,
                   first: int = 0) -> list:
    """``n`` twins of ``log`` with parameters ``theta``; twin ``i`` (numbered from ``first``) draws its noise from
    :func:`twin_rng` of ``seed`` (``seed`` defaults to ``[sensor] seed``) and its start within one quantum of
    the log's first position (:func:`twin_starts`); ``infer_sensor`` reads the quantization off the log when
    the configured sensor is ideal (:func:`twin_sensor`).  All ``n`` at once: :func:`iter_twins` holds one."""
    return list(iter_twins(log, config, theta, n, seed=seed, infer_sensor=infer_sensor, first=first))


def iter_twins(log, config, theta, n: int, *, seed: int | None = None, infer_sensor: bool = True, first: int = 0):
    """The twins of :func:`simulate_twins` (the same arguments, the same twins bit for bit), each simulated when
    it is asked for: a caller that identifies a twin and drops it holds one twin's log at a time, not ``n``
    (3 x 64 B a sample on a long record).

    Yields
    ------
    Log
        Twin ``first``, then ``first + 1``, ... ``first + n - 1``.
    """
    h = log.sample_time
    sim = SimulationConfig(duration=(len(log) - 1) * h, sample_time=h, substeps=replay_substeps(log, config, theta))
    ref = SampledReference(log.t, log.reference, log.reference_velocity)
    sensor = twin_sensor(log, config.sensor) if infer_sensor else config.sensor
    base = config.sensor.seed if seed is None else int(seed)
    x0 = float(log.position[0]) if math.isfinite(float(log.position[0])) else 0.0
    starts = twin_starts(x0, float(sensor.step), first + n, base)
    for i in range(first, first + n):
        twin = simulate_closed_loop(config.plant, config.controller, ref, sensor, sim, theta=np.asarray(theta, float),
                                    rng=twin_rng(base, i), initial_state=(starts[i], 0.0),
                                    t0=float(log.t[0]), additive_input=log.additive_input)
        far = beyond_range(log, twin.true_position)
        if far is not None:
            # an unstable loop that stayed finite (a bias-corrected estimate far off: a twin of the paper's Table 1
            # at [88, -709, 1372, -8.4, 1143] reached 1e160 and its identification overflowed in numpy's warnings)
            values = ", ".join(f"{v:.6g}" for v in np.asarray(theta, float))
            raise ServoidError(f"no simulated twin of the record with the parameters [{values}]: twin {i}'s loop is "
                               f"unstable (its position reached {far:.4g}, beyond ten times the record's range about "
                               "its mean); these parameters do not describe a machine that tracked this record")
        yield twin


def beyond_range(log, x) -> float | None:
    """The largest ``|x - centre|`` of a simulated position ``x`` where it leaves ten times the record's range about
    its mean (an unstable model loop, finite or not), else None; None for a record without motion."""
    y = np.asarray(log.position, dtype=float)
    y = y[np.isfinite(y)]
    centre, span = (float(np.mean(y)), float(np.ptp(y))) if y.size else (0.0, 0.0)
    if not span > 0:
        return None
    with np.errstate(over="ignore", invalid="ignore"):
        dev = np.abs(np.asarray(x, dtype=float) - centre)
    worst = float(np.max(dev)) if dev.size else 0.0
    if not np.all(np.isfinite(dev)):
        return math.inf
    return worst if worst > 10.0 * span else None


def model_trajectory(log, config, theta, *, quantum: float = 0.0):
    """The noise-free twin of ``log`` with ``theta``: ``(x, x', x'', u)`` of the model in the record's
    loop (an ideal sensor), or None when that loop diverges: the simulation fails, leaves the finite
    numbers, or the position leaves ten times the record's own range (an unstable model loop).

    With ``quantum > 0`` the model's loop is closed through a noise-free sensor of that step, as the
    plant's is through its own, and the model's measured position is returned fifth:
    ``(x, x', x'', u, y)``."""
    h = log.sample_time
    sim = SimulationConfig(duration=(len(log) - 1) * h, sample_time=h, substeps=replay_substeps(log, config, theta))
    ref = SampledReference(log.t, log.reference, log.reference_velocity)
    x0 = float(log.position[0]) if math.isfinite(float(log.position[0])) else 0.0
    try:
        # the configured grid's offset where the step is the configured one (a truncating counter's record read at
        # its cells' centres, servoid.identification.centred_log)
        phase = config.sensor.phase if quantum == config.sensor.step else 0.0
        sensor = SensorConfig(resolution=float(quantum), phase=phase) if quantum > 0 else SensorConfig()
        m = simulate_closed_loop(config.plant, config.controller, ref, sensor, sim,
                                 theta=np.asarray(theta, float), rng=np.random.default_rng(0), initial_state=(x0, 0.0),
                                 t0=float(log.t[0]), additive_input=log.additive_input)
    except ConfigError:
        return None
    out = (m.true_position, m.true_velocity, m.true_acceleration, m.input)
    if not all(np.all(np.isfinite(s)) for s in out) or beyond_range(log, m.true_position) is not None:
        return None
    return out + (m.position,) if quantum > 0 else out
