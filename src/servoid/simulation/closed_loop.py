"""Sampled-data closed-loop simulation of a plant under the PD law.

Once per sample ``t_k = k h``: the sensor measures the position, the controller
computes ``u_k`` from the measurement (and the velocity its ``velocity_source``
names), optional on-line estimators consume the sample, and the plant is
integrated over ``[t_k, t_k + h]`` with ``u_k`` held (RK4, ``substeps`` per sample).
The run is deterministic: the only randomness is the sensor noise, drawn from a
generator seeded by ``[sensor] seed`` (or passed in).  The loop itself is the compiled
:func:`servoid.simulation.kernels.closed_loop`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .._jit import interrupt_after
from ..control.pd import PDConfig
from ..control.reference import ConstantReference, Reference, SinesReference
from ..errors import ConfigError
from ..models.kernels import rk4_hold
from ..models.plant import Plant
from ..models.terms import SIGNALS
from ..models.stiffness import MAX_SUBSTEPS, rate_bound, substeps_for
from ..record import Log
from ..sensing.encoder import SensorConfig
from .kernels import LOST_TRACK_RATIO, closed_loop, track_tail

__all__ = ["SimulationConfig", "simulate_closed_loop", "reference_tables", "plant_substeps", "DEFAULT_SUBSTEPS",
           "lost_track", "LOST_TRACK_RATIO", "uncontrolled", "machine_memory", "SIMULATED_SAMPLE_BYTES"]

#: RK4 substeps per sample where neither the configuration nor the model sets them (a term whose slope is
#: unbounded, ``position^3`` or ``sign(velocity)``), and the ceiling of a derived count.
DEFAULT_SUBSTEPS = 4


@dataclass(frozen=True)
class SimulationConfig:
    """Duration (s), sample time (s), RK4 substeps per sample, and an optional sudden change of the
    true parameters to ``change_theta`` at ``change_time`` (s), e.g. a load whose inertia doubles.

    ``substeps = None`` (the default) takes them from the model (:func:`plant_substeps`)."""

    duration: float = 20.0
    sample_time: float = 1e-3
    substeps: int | None = None
    change_time: float | None = None
    change_theta: tuple | None = None

    def __post_init__(self):
        for key in ("duration", "sample_time"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"simulation.{key}", v, "give a finite time in seconds > 0")
            object.__setattr__(self, key, float(v))
        if self.duration < 3 * self.sample_time:
            raise ConfigError("simulation.duration", self.duration,
                              f"must cover at least 3 samples of simulation.sample_time = {self.sample_time:g} s: give a "
                              f"duration >= {3 * self.sample_time:g} s, or a shorter sample_time")
        if self.substeps is not None and (isinstance(self.substeps, bool) or not isinstance(self.substeps, int)
                                          or not 1 <= self.substeps <= MAX_SUBSTEPS):
            raise ConfigError("simulation.substeps", self.substeps, f"give a whole number from 1 to {MAX_SUBSTEPS} "
                              "(RK4 steps per sample; finer is a shorter sample_time), or leave it out to take it from "
                              "the model")
        if (self.change_time is None) != (self.change_theta is None):
            raise ConfigError("simulation.change_time", self.change_time,
                              "a parameter change needs both change_time (s) and change_theta (the new true values)")
        if self.change_time is not None and not (0 < self.change_time < self.duration):
            raise ConfigError("simulation.change_time", self.change_time,
                              f"must lie inside the run: give a time between 0 and simulation.duration = "
                              f"{self.duration:g} s (exclusive)")
        if self.change_time is not None and self.change_time < self.sample_time:
            raise ConfigError("simulation.change_time", self.change_time,
                              f"must be at least one sample time ({self.sample_time:g} s) after the start; for a "
                              "plant changed from the start simulate with change_theta as plant.theta")
        if self.change_time is not None and self.change_sample >= self.samples:
            last = (self.samples - 1) * self.sample_time
            raise ConfigError("simulation.change_time", self.change_time,
                              f"is after the run's last sample (t = {last:g} s, simulation.duration = "
                              f"{self.duration:g} s at sample_time = {self.sample_time:g} s): the plant would never "
                              f"run changed; give a time up to {last:g} s")

    @property
    def samples(self) -> int:
        """Samples of the run: at ``t = k sample_time`` for every ``k`` with ``t <= duration`` (to the division's
        rounding), the last at the duration where it is a whole number of sample times and before it where it is not
        (the nearest whole number was taken, and the run went on to half a sample past the duration: 5.001 s of a
        5 s run at 3 ms)."""
        q = self.duration / self.sample_time
        k = round(q)
        # the nearest whole number of sample times, less one where it is past the duration by more than the division's
        # rounding
        return int(k - (k - q > max(1e-6, 1e-15 * q))) + 1

    @property
    def change_sample(self) -> int:
        """The first sample the changed plant runs from: the first at or after ``change_time`` (to the division's
        rounding; the nearest was taken, and a change at 1.0004 s at 1 ms ran from 1.000 s, a sample before the
        record's truth, :meth:`servoid.config.Config.truth_at`, changed); :attr:`samples` without a change."""
        if self.change_time is None:
            return self.samples
        q = self.change_time / self.sample_time
        return int(math.ceil(q - max(1e-6, 1e-15 * q)))


def plant_substeps(plant: Plant, simulation: SimulationConfig, theta=None) -> int:
    """RK4 substeps per sample of a simulation of ``plant``: ``simulation.substeps`` where it is set, else the
    fewest that keep each substep within ``0.1 / lambda`` (:mod:`servoid.models.stiffness`), ``lambda`` the terms'
    rate bound at the true parameters ``theta`` (default the plant's) and at a change's ``change_theta``, at most
    :data:`DEFAULT_SUBSTEPS` (which a term of unbounded slope keeps).

    The input is held over the sample, so the controller adds no rate inside it.  On the servo benchmark
    (``lambda = sqrt(c) = 3.6`` 1/s at 1 kHz) this is 1 substep, a local error of ``(lambda h)^5 / 120 = 5e-15``
    per sample.
    """
    if simulation.substeps is not None:
        return int(simulation.substeps)
    theta = plant.theta_array() if theta is None else np.asarray(theta, dtype=float)
    rate = rate_bound(plant.phi, theta)
    if simulation.change_theta is not None:
        rate = max(rate, rate_bound(plant.phi, np.asarray(simulation.change_theta, dtype=float)))
    return substeps_for(rate, simulation.sample_time, DEFAULT_SUBSTEPS)


def simulate_closed_loop(plant: Plant, controller: PDConfig, reference: Reference, sensor: SensorConfig,
                         simulation: SimulationConfig, *, rng: np.random.Generator | None = None,
                         theta=None, initial_state=None, t0: float = 0.0, additive_input=None) -> Log:
    """Simulate the loop and return its :class:`~servoid.record.Log`.

    Parameters
    ----------
    plant, controller, reference, sensor, simulation
        The configuration's sections (``config.plant``, ``config.controller``, ...): the model ``x'' = theta .
        phi``, the PD law, the reference, the encoder and noise, the duration and sample time.
    theta : array, optional
        True parameters (default: ``plant.theta``).
    rng : numpy.random.Generator, optional
        Noise generator (default: seeded from ``sensor.seed``).
    initial_state : (x0, v0), optional
        Default ``plant.initial_state``.
    t0 : float
        Time of the first sample (the reference is evaluated at ``t0 + k h``).
    additive_input : array, optional
        A command added to the controller output before saturation, one value per sample.
    """
    theta = plant.theta_array() if theta is None else np.asarray(theta, dtype=float)
    h, n = simulation.sample_time, simulation.samples
    _check_memory(simulation, n)
    m = plant_substeps(plant, simulation, theta)
    extra = np.zeros(n) if additive_input is None else np.asarray(additive_input, dtype=float)
    if extra.shape != (n,):
        raise ConfigError("additive_input", extra.shape, f"give one value per sample ({n})")
    kind, amp, freq, offset, rtab, rvtab = reference_tables(reference, t0 + np.arange(n) * h)
    rng = rng if rng is not None else np.random.default_rng(sensor.seed)
    x0, v0 = plant.initial_state if initial_state is None else map(float, initial_state)
    # the log's columns, written by the kernel in place: t, y, r, r', u, x, v, x''
    cols = [np.empty(n) for _ in range(8)]
    ccfg = controller.kernel_array()
    mem = np.full(2, np.nan)                    # the controller's past measured positions, kept through a change
    split = simulation.change_sample
    with interrupt_after():                     # a Ctrl-C inside the kernel's call: KeyboardInterrupt after it
        bad = closed_loop(theta, plant.phi.codes, plant.phi.params, float(x0), float(v0), float(t0), h, m, ccfg, mem,
                          sensor.step, *sensor.kernel_offsets, sensor.truncates, sensor.noise_std, rng, kind, amp, freq, offset, rtab,
                          rvtab, extra,
                          *(c[:split] for c in cols))
    if bad < 0 and split < n:
        # the same loop continues from the state reached, with the new true parameters (its controller's memory kept)
        work = np.empty(plant.size)
        xs, vs = rk4_hold(theta, plant.phi.codes, plant.phi.params, cols[5][split - 1], cols[6][split - 1],
                          cols[4][split - 1], h, m, work)
        theta2 = np.asarray(simulation.change_theta, dtype=float)
        with interrupt_after():
            tail = closed_loop(theta2, plant.phi.codes, plant.phi.params, xs, vs, float(t0) + split * h, h, m, ccfg, mem,
                               sensor.step, *sensor.kernel_offsets, sensor.truncates, sensor.noise_std, rng, kind, amp, freq, offset,
                               rtab[split:] if kind == 1 else rtab, rvtab[split:] if kind == 1 else rvtab,
                               extra[split:], *(c[split:] for c in cols))
        bad = -1 if tail < 0 else split + tail
    if bad >= 0:
        # the input beside the position: kp = 1e308 read "diverged at t = 0 s (position 0)", the input inf unsaid
        at = f"position {cols[5][bad]:.4g}, input {cols[4][bad]:.4g}"
        why = (uncontrolled(plant, theta) if bad < split else
               uncontrolled(plant, simulation.change_theta, "simulation.change_theta"))
        if why is not None:
            raise ConfigError(why[0], why[1], f"the closed loop diverged at t = {cols[0][bad]:.4g} s ({at}); {why[2]}")
        raise ConfigError(
            "controller", {"kp": controller.kp, "kd": controller.kd},
            f"the closed loop diverged at t = {cols[0][bad]:.4g} s ({at}); use gains that "
            "stabilise this plant or a smaller sample time",
        )
    t, y, r, rv, u, x, v, a = cols
    return Log.from_simulation(t=t, position=y, reference=r, reference_velocity=rv, input=u, true_position=x,
                               true_velocity=v, true_acceleration=a)




def uncontrolled(plant: Plant, theta, key: str = "plant.theta") -> tuple | None:
    """``(key, value, fix)`` of the :class:`ConfigError` for a plant the PD command cannot act on: no regressor term
    reads the input, or every term that does has its parameter at 0 in ``theta`` (``key``: the configuration's name of
    ``theta``); None where the input reaches the plant.  A loop
    that then diverges or loses the reference is the model's, not the gains' (the message blamed the gains)."""
    terms = [i for i, t in enumerate(plant.phi.terms) if t.signal == SIGNALS.index("input")]
    if not terms:
        return ("plant.regressor", list(plant.phi.texts),
                "the plant's model has no input term (no term reads 'input'), so the controller's command never "
                "reaches the plant and no kp, kd can make it follow the reference; add the actuator's term, e.g. "
                "\"input\" with its gain in plant.theta")
    theta = np.asarray(theta, dtype=float)
    if all(theta[i] == 0.0 for i in terms):
        return (key, [float(v) for v in theta],
                f"the input's parameter {', '.join(plant.parameters[i] for i in terms)} is 0, so the controller's "
                "command never reaches the plant and no kp, kd can make it follow the reference; give the actuator's "
                "gain")
    return None


#: bytes a simulated sample takes: the log's eight columns, the additive input and the reference's tables
SIMULATED_SAMPLE_BYTES = 11 * 8


def machine_memory() -> int | None:
    """This machine's physical memory in bytes, or None where the system does not say (not POSIX)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def _check_memory(simulation: SimulationConfig, n: int) -> None:
    """Refuse a run whose log cannot fit in this machine's memory, before allocating it (duration = 1e9 s at 1 kHz
    ended in a numpy MemoryError traceback asking for 7.28 TiB)."""
    need, have = n * SIMULATED_SAMPLE_BYTES, machine_memory()
    if have is not None and need > have:
        raise ConfigError("simulation.duration", simulation.duration,
                          f"{n if n < 10**15 else f'{float(n):.3g}'} samples at sample_time = {simulation.sample_time:g} s need about {need / 2**30:.3g} GiB "
                          f"for the simulated log, more than this machine's {have / 2**30:.3g} GiB; give a shorter "
                          "duration (a record of tens of loop time constants identifies the plant)")


def lost_track(t, x, r, x0: float, step: float = 0.0):
    """Why the loop ``x`` has lost the reference ``r`` (a bounded divergence: an unstable sampled loop that the
    input's saturation holds finite, or a limit cycle), or None.

    The kernel stops at a non-finite state; this catches the rest: the standard deviation of ``x - r`` over the
    last tenth of the run (at least :data:`~servoid.simulation.kernels.TRACK_TAIL_MIN` samples) above
    :data:`LOST_TRACK_RATIO` times ``ptp(r) + |x0 - r0| + 10 step``, the motion asked
    for.  The deviation, not the rms: a steady error (gravity or a constant load against a PD loop's finite
    stiffness) is a loop that tracks, and a loop that tracks, however badly damped, varies about it by well
    below half of that scale."""
    n = x.shape[0]
    scale = float(np.ptp(r) + abs(x0 - r[0]) + 10.0 * step)
    if n < 10 or not scale > 0.0:
        return None
    tail = slice(track_tail(n), n)
    with np.errstate(over="ignore", invalid="ignore"):     # a state near the float limit: inf, not a RuntimeWarning
        err = float(np.std(x[tail] - r[tail]))
    if not err > LOST_TRACK_RATIO * scale:
        return None
    span = "the last tenth of the run" if n - tail.start == n // 10 else f"the run's last {n - tail.start} samples"
    return (f"over {span} (from t = {t[tail.start]:.4g} s) the tracking error varies by {err:.4g} "
            f"(standard deviation), {err / scale:.3g} times the motion asked for ({scale:.4g}: the reference's range, "
            f"the initial error and ten sensor steps); the position reached {float(np.max(np.abs(x))):.4g}")


def reference_tables(reference: Reference, t: np.ndarray):
    """The kernel's view of a reference: sines evaluated in the loop, anything else as tables.

    Raises :class:`ConfigError` for a reference that is not finite at every sample (the kernel checks the
    plant's state only, and a simulated log is not scanned again: :meth:`Log.from_simulation`).
    """
    empty = np.zeros(1)
    if isinstance(reference, SinesReference):
        out = (0, np.array(reference.amplitudes, float), np.array(reference.frequencies, float),
               float(reference.offset), empty, empty)
    elif isinstance(reference, ConstantReference):
        out = (0, np.zeros(0), np.zeros(0), float(reference.value_), empty, empty)
    else:
        out = (1, np.zeros(0), np.zeros(0), 0.0, np.asarray(reference.value(t), float),
               np.asarray(reference.velocity(t), float))
    for name, value in zip(("amplitudes", "frequencies", "offset or value", "value", "velocity"), out[1:]):
        bad = np.flatnonzero(~np.isfinite(np.atleast_1d(value)))
        if bad.size:
            where = f" at t = {t[bad[0]]:.6g} s" if out[0] == 1 and name in ("value", "velocity") else ""
            raise ConfigError(f"reference.{name}", float(np.atleast_1d(value)[bad[0]]),
                              f"the reference must be finite{where}; repair or drop the non-finite reference samples")
    return out
