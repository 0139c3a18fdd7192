"""The fused simulate-and-identify trial, prepared from a configuration.

:func:`servoid.simulation.kernels.trial` runs the closed loop, the derivative source and any
on-line identifier in one compiled loop.  :func:`fused_reason` says whether it covers a
configuration and method (None) or why not; :func:`prepare_trial` reads, once per grid cell,
every constant the kernel needs from the objects the Python path builds (the estimator of
:func:`servoid.assembly.build_estimator` with the sample time :func:`servoid.identify` reads
from the simulated log, the derivative source, the reference tables), so that a fused trial
runs with exactly the numbers of ``simulate`` followed by ``identify``
(``tests/test_fused.py``).

Covered: the on-line methods of :data:`~servoid.estimators.online_kernels.METHOD_CODES`
with the algebraic differentiator or the exact derivatives, and ``proposed-corrected`` (which
``proposed`` runs as on the ``auto`` source, and which differentiates the measured position
itself: :func:`~servoid.simulation.kernels.corrected_trial`); any reference, a parameter change,
an initial estimation-system state; rls's and kalman's friction velocity observer (their default on a
model with friction terms) with their state-variable filter.  Not covered (the Python path):
``[faults]`` (the streaming path), ``[identifier.change]`` (change detection), the other derivative
sources and the observer with the derivative stage (``filter = "none"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .._jit import interrupt_after
from ..assembly import AUTO_SOURCE, build_estimator, has_friction, resolve_method
from ..config import Config
from ..derivatives.algebraic import INTERPOLATION_SUMS, INTERPOLATION_WEIGHTS, KERNEL_A, KERNEL_V
from ..estimators.filtered_kernels import FS_W1, FS_W2
from ..estimators.kernels import ST_W1, ST_W2
from ..estimators.online_kernels import (
    AUX_SIZE,
    AX_ALPHA,
    AX_C,
    AX_D,
    AX_FILTER,
    AX_KAPPA1,
    AX_KAPPA2,
    AX_KD,
    AX_KP,
    AX_NEEDS_VELOCITY,
    AX_R,
    AX_R1,
    AX_R2,
    AX_RHO,
    AX_STEP,
    AX_WARMUP,
    M_FILTERED,
    M_KALMAN,
    M_MATCHED,
    M_RLS,
    METHOD_CODES,
    V_COEF,
    V_DU,
    V_DV,
    V_GAIN,
    VEC_ROWS,
)
from ..estimators.observer import observer_arrays
from ..estimators.regression import DirectStage, FilterStage
from ..record import check_time
from ..simulation.closed_loop import plant_substeps, reference_tables
from ..simulation.kernels import corrected_trial, reference_table, trial

__all__ = ["FusedTrial", "fused_reason", "prepare_trial", "SOURCES"]

#: derivative source kind -> the kernel's ``source`` code (``"auto"`` is the algebraic differentiator for every
#: method but the proposed one, which :func:`~servoid.assembly.resolve_method` turns into ``proposed-corrected``)
SOURCES = {"algebraic": 1, AUTO_SOURCE: 1, "exact": 2}
#: index of the number of samples in :attr:`FusedTrial.plant`
_SAMPLES = 7
#: ... and of the record's RK4 substeps (set per trial from its true parameters, :meth:`FusedTrial.run`)
_SUBSTEPS = 8
#: the method with a fused kernel of its own (:func:`~servoid.simulation.kernels.corrected_trial`)
CORRECTED = "proposed-corrected"


def fused_reason(cfg: Config, method: str) -> str | None:
    """None when the fused kernel covers ``method`` on ``cfg``; else why it does not."""
    rcfg, ran = resolve_method(cfg, method)
    if ran != method and ran != CORRECTED:
        return f"method {method!r} with the derivative source 'auto' runs as {ran!r}, which has no fused kernel"
    if ran not in METHOD_CODES and ran != CORRECTED:
        return f"method {method!r} has no fused kernel"
    if cfg.faults is not None:
        return "[faults] runs on the streaming path"
    if cfg.identifier.change.enabled:
        return "[identifier.change] (change detection and roll-back) runs in the Python estimator"
    if cfg.sensor.kernel_offsets != (0.0, 0.0) or cfg.sensor.truncates:
        return "a sensor that truncates or whose grid is offset ([sensor] quantizer, phase) runs on the Python path"
    if ran == CORRECTED:
        # it differentiates the measured position itself: no derivative source to cover
        return None
    kind = rcfg.identifier.differentiator.kind
    if kind not in SOURCES:
        return f"the derivative source {kind!r} (the fused kernel has {sorted(SOURCES)})"
    gains = rcfg.identifier.gains.get(method, {})
    if gains.get("velocity") == "observer" and has_friction(cfg.plant.phi) and gains.get("filter") == "none":
        return (f"{method}'s friction velocity observer (velocity = 'observer') with the derivative stage "
                "(filter = 'none') runs in the record loop, not the fused one")
    return None


@dataclass
class FusedTrial:
    """The constants of one grid cell for :func:`~servoid.simulation.kernels.trial`; :meth:`run` runs a trial.

    ``theta`` is the configured true parameters; ``t`` the simulated log's time axis (for the times
    to the band).  ``corrected``: the trial is :func:`~servoid.simulation.kernels.corrected_trial`, and
    ``method`` holds a reset ``proposed-corrected`` estimator's kernel arrays (copied for every trial).
    ``model, simulation``: the plant and the simulation settings, from which each trial takes the record's RK4
    substeps at its own true parameters, as ``simulate`` does (None: the count in ``plant`` is kept).
    """

    plant: tuple
    reference: tuple
    source: tuple
    method: tuple
    theta: np.ndarray
    t: np.ndarray
    samples: int
    corrected: bool = False
    model: object = None
    simulation: object = None

    def load(self) -> None:
        """Compile the kernel, or load it from numba's disk cache, in this process (a run of no samples)."""
        empty = replace(self, plant=self.plant[:_SAMPLES] + (0,) + self.plant[_SAMPLES + 1:])
        empty.run(self.theta, np.random.default_rng(0), 1, np.empty((0, self.theta.size)))

    def run(self, theta, rng: np.random.Generator, every: int, history: np.ndarray):
        """One trial with the true parameters ``theta`` and the noise of ``rng``; returns ``(theta_hat, status)``.

        ``history`` (``(ceil(samples / every), p)``, or zero rows) receives the estimates after every
        ``every``-th sample.  ``status``: 0 ok, 1 the plant diverged, 2 the update was refused on
        some samples (the information matrix would have lost definiteness; the run went on without them), 3 the
        estimation system diverged.
        """
        theta = np.ascontiguousarray(theta, dtype=float)
        plant = self.plant
        if self.model is not None:
            # the record's RK4 substeps at this trial's true parameters, as simulate() takes them
            count = plant_substeps(self.model, self.simulation, theta)
            plant = plant[:_SUBSTEPS] + (count,) + plant[_SUBSTEPS + 1:]
        after, change_at, *loop = plant
        with interrupt_after():                 # a Ctrl-C inside the kernel's call: KeyboardInterrupt after it
            if self.corrected:
                arrays = tuple(a.copy() for a in self.method)
                th, status = corrected_trial(theta, theta if after is None else after, change_at, *loop, rng,
                                             *self.reference, *arrays, int(every), history)
            else:
                th, status = trial(theta, theta if after is None else after, change_at, *loop, rng, *self.reference,
                                   *self.source, *self.method, int(every), history)
        return th.copy(), int(status)


def prepare_trial(cfg: Config, method: str) -> FusedTrial:
    """Everything the fused kernel needs for ``method`` on ``cfg`` (see :func:`fused_reason`)."""
    reason = fused_reason(cfg, method)
    if reason is not None:
        raise ValueError(f"no fused kernel for this configuration: {reason}")
    sim, plant = cfg.simulation, cfg.plant
    h, n, p = sim.sample_time, sim.samples, plant.size
    # the time axis simulate_closed_loop writes (it restarts its loop at a parameter change), and the
    # sample time identify reads from it
    split = sim.change_sample
    t = np.arange(n) * h
    if split < n:
        t[split:] = split * h + np.arange(n - split) * h
    h_log = check_time(t)
    after = None if sim.change_theta is None else np.asarray(sim.change_theta, dtype=float)
    x0, v0 = plant.initial_state
    loop = (after, split, plant.phi.codes, plant.phi.params, float(x0), float(v0), h, n, plant_substeps(plant, sim),
            cfg.controller.kernel_array(), float(cfg.sensor.step), float(cfg.sensor.noise_std))
    kind, amp, freq, offset, rtab, rvtab = reference_tables(cfg.reference, 0.0 + np.arange(n) * h)
    reference = (int(kind), np.asarray(amp, dtype=float), np.asarray(freq, dtype=float), float(offset),
                 np.asarray(rtab, dtype=float), np.asarray(rvtab, dtype=float))
    if kind == 0:
        # sines: evaluated once here by the loop's own kernel at the loop's own times (``t``, restarted at a change
        # as the kernel restarts it), the same numbers bit for bit, then read by every trial (evaluated in the loop
        # they cost each trial 35-45 ns per sample, docs/performance.md)
        r, rv = np.empty(n), np.empty(n)
        reference_table(*reference, t, r, rv)
        reference = (1, reference[1], reference[2], reference[3], r, rv)

    est = build_estimator(cfg, h_log, method)
    if est.method == CORRECTED:
        # the estimator's own arrays after its reset: the kernel starts where the class starts
        arrays = tuple(np.array(a, copy=True) for a in est._kernel_arrays)
        return FusedTrial(loop, reference, (), arrays, np.array(plant.theta, dtype=float), t, n, corrected=True,
                          model=plant, simulation=sim)
    code = METHOD_CODES[method]
    stage = getattr(est, "stage", None)
    if code <= M_MATCHED:
        uses_derivatives = True
    elif code == M_FILTERED:
        uses_derivatives = False
    else:
        # (the friction velocity observer, where it runs, gives the stage its velocity)
        uses_derivatives = isinstance(stage, DirectStage) or (stage.needs_velocity and
                                                               getattr(est, "observer", None) is None)
    source_code, half, inv_dt, inv_dt2 = 0, 1, 1.0, 1.0
    if uses_derivatives:
        source_code = SOURCES[cfg.identifier.differentiator.kind]
        if source_code == 1:
            diff = cfg.identifier.differentiator.build(h_log)
            half = diff.half_window_samples
            inv_dt = 1.0 / diff.sample_time
            inv_dt2 = inv_dt * inv_dt
    # writable copies of the read-only constants: a worker process unpickles every array writable, and a read-only
    # one here would be another argument type, for which the worker would compile the whole kernel again
    constants = (INTERPOLATION_WEIGHTS, INTERPOLATION_SUMS, KERNEL_V, KERNEL_A)
    source = (source_code, int(half), *(np.array(c) for c in constants),
              inv_dt, inv_dt2)

    # the estimator's own constants (after its reset), so that the kernel starts where the class starts
    settings = np.zeros(1)
    aux = np.zeros(AUX_SIZE)
    vectors = np.zeros((VEC_ROWS, p))
    mode = np.zeros(p, dtype=np.int64)
    Ad, Bf, Bz = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2)
    Q = np.zeros((p, p))
    X0, F0 = np.zeros((p, p)), np.zeros(p)
    initial = np.full(2, math.nan)
    if code <= M_FILTERED:
        settings = est._settings.copy()
        X0, F0 = est.info.X.copy(), est.info.F.copy()
        w1, w2 = (FS_W1, FS_W2) if code == M_FILTERED else (ST_W1, ST_W2)
        initial = np.array([est.state[w1], est.state[w2]])
        if code == M_FILTERED:
            Ad, Bf = est.Ad, est.Bd
        if code == M_MATCHED:
            vectors[V_DU], vectors[V_DV] = est._du, est._dv
            aux[AX_KAPPA1], aux[AX_KAPPA2] = est.config.kappa1, est.config.kappa2
            aux[AX_KP], aux[AX_KD] = est.kp, est.kd
    else:
        if isinstance(stage, FilterStage):
            aux[AX_FILTER] = 1.0
            aux[AX_R1], aux[AX_R2] = stage.config.r1, stage.config.r2
            aux[AX_NEEDS_VELOCITY] = float(stage.needs_velocity)
            aux[AX_WARMUP] = float(stage.warmup)
            Ad, Bf, Bz, mode = stage.Ad, stage.Bf, stage.Bz, stage.mode
            vectors[V_COEF] = stage.coef
        elif not (isinstance(stage, DirectStage) and stage.D == 0):
            raise ValueError(f"{method}: the fused kernel has the undelayed derivative stage only")
        if code == M_RLS:
            X0, F0 = est.info.X.copy(), est.info.F.copy()
            aux[AX_D], aux[AX_C] = est.info.d, est.info.c
        elif code == M_KALMAN:
            X0, Q = est.cov.copy(), est.Q.copy()
            aux[AX_R] = est.R
        else:
            vectors[V_GAIN] = est._gain
            aux[AX_RHO], aux[AX_STEP] = est._rho, est._step_size
            aux[AX_ALPHA] = getattr(est, "_alpha", 0.0)
    # rls's and kalman's friction velocity observer, as reset (disabled for every other method and without it)
    observer = getattr(est, "observer", None)
    if observer is not None and not isinstance(stage, FilterStage):
        raise ValueError(f"{method}: the fused kernel has the friction velocity observer with the filter stage only")
    obs = tuple(np.array(a, copy=True) for a in observer_arrays(observer, p))
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (settings, aux, est.theta0, X0, F0, Q, vectors)]
    matrices = [np.ascontiguousarray(a, dtype=float) for a in (Ad, Bf, Bz)]
    method_args = (code, *arrays, np.ascontiguousarray(mode, dtype=np.int64), *matrices, initial, *obs)
    return FusedTrial(loop, reference, source, method_args, np.array(plant.theta, dtype=float), t, n, model=plant,
                      simulation=sim)
