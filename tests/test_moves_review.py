"""A user's machine that runs point-to-point moves, not sines: steps, trapezoids, dwells (a review)."""

import copy
import dataclasses

import numpy as np
import pytest

import servoid
import servoid.consistency as consistency
from servoid.consistency import log_checks, reference_velocity_check
from servoid.control.reference import SampledReference
from servoid.io.config import parse_config

STAGE = {
    "plant": {"parameters": ["a", "k", "b"], "regressor": ["-velocity", "-position", "input"],
              "theta": [5.0, 100.0, 50.0]},
    "controller": {"kp": 20.0, "kd": 0.5},
    "sensor": {"resolution": 1e-6, "seed": 1},
    "simulation": {"duration": 3.0, "sample_time": 0.001},
    "identifier": {"uncertainty": "sandwich"},
}


def stage(**changes):
    raw = copy.deepcopy(STAGE)
    for section, values in changes.items():
        raw[section].update(values)
    return parse_config(raw)


def trapezoid(t, start, dist, vmax, amax):
    """A trapezoidal move of ``dist`` from ``start`` s on: position and velocity."""
    ta = vmax / amax
    tc = dist / vmax - ta
    tau = np.clip(t - start, 0.0, 2 * ta + tc)
    v = np.where(tau < ta, amax * tau, np.where(tau < ta + tc, vmax, vmax - amax * (tau - ta - tc)))
    v = np.where((t - start > 0) & (t - start < 2 * ta + tc), v, 0.0)
    p = np.cumsum(v) * (t[1] - t[0])
    return p, v


def simulate_with(cfg, t, r, rv):
    return servoid.simulate(dataclasses.replace(cfg, reference=SampledReference(t, r, rv)))


@pytest.fixture(scope="module")
def steps():
    """Set-point steps in dwells, the set-point generator logging their velocity as 0 (the drive fed 0 forward)."""
    cfg = stage()
    t = np.arange(3001) * 1e-3
    r = np.where(t < 0.5, 0.0, 0.01) - np.where(t < 1.5, 0.0, 0.02)
    return cfg, simulate_with(cfg, t, r, np.zeros_like(t))


def test_a_step_reference_with_its_zero_velocity_column_is_not_warned(steps):
    # before: "the reference velocity ... is 0 times the derivative of the reference ... it is not the reference's
    # velocity", and the controller check then fed the derivative's spike forward: "the logged input does not follow
    # the configured [controller] ... rms mismatch 3.6e+02 %", on the configuration the record was simulated with
    cfg, log = steps
    warnings, details = log_checks(log, cfg)
    assert warnings == [] and details["controller"]["consistent"]
    msg, det = reference_velocity_check(log, cfg)
    assert msg is None and det["jumps"] == 2
    assert np.count_nonzero(consistency.reference_jumps(log.reference)) == 4


def test_a_dead_velocity_column_under_moves_and_steps_is_still_named(steps):
    cfg = stage()
    t = np.arange(3001) * 1e-3
    p, v = trapezoid(t, 0.2, 0.02, 0.05, 1.0)
    r = p + np.where(t < 2.0, 0.0, 0.005)               # a move, then a step in the dwell
    log = simulate_with(cfg, t, r, v)
    assert reference_velocity_check(log, cfg)[0] is None
    msg, det = reference_velocity_check(dataclasses.replace(log, reference_velocity=0.0 * log.reference_velocity), cfg)
    assert msg is not None and "0 times the derivative" in msg and det["jumps"] == 1
    # a trapezoid's changes grow gradually: no jump in it
    assert not consistency.reference_jumps(p).any()
