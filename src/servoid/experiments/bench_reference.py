"""An independent reference loop for the speed benchmark: the servo benchmark hand-coded in numba.

The speed issue compares servoid's public API (``simulate`` then ``identify`` of
``examples/servo-benchmark.toml``) against "an independent numba loop of the same closed loop
and identifier, measured in the same run".  This module is that loop.  It was written separately,
from the paper (Miranda-Colorado 2018, Int. J. Control Autom. Syst. 16(3)) and from servoid's
*documents* (``docs/method.md``, ``docs/differentiator.md``, ``docs/configuration.md``), not from
servoid's kernels, and it shares no code with them: it imports nothing from servoid but the deferred
``njit`` of :mod:`servoid._jit` (so that ``import servoid`` still loads no numba).  Its estimates
agree with ``simulate`` + ``identify`` to about 1e-11 (``tests/test_bench_reference.py``).

What one sample ``k`` (``t_k = k h``) does, all in one compiled function:

1. the plant (58) ``x'' = -a x' - c sin(x) + beta + b u``, ``theta = (a, b, c, beta)``, is read at
   ``t_k``; a 2000-pulse-per-revolution encoder gives ``q = s round(x / s)``, ``s = 2 pi / 2000``;
2. the reference ``x_d2 = 1.2 sin(t) + 2 sin(2 t)`` of (57) and its derivative, evaluated in the loop
   (as ``simulate`` does);
3. the plant's PD (28) ``u = kp (r - q) + kd (r' - x')`` on the measured position and the *state*
   velocity (``[controller] velocity_source = "state"``, the documented default);
4. the resetting algebraic differentiator (53)-(56), with (54) as corrected in
   ``docs/differentiator.md``, on ``q``: two estimators reset every ``window`` s, offset by half a
   window, each keeping five running moments of the exactly integrated degree-5 interpolant (its
   interval integrals taken of the raw positions and ``x_r / (m + 1)`` subtracted after, where
   ``docs/differentiator.md`` subtracts ``x_r`` first: the same to rounding for the benchmark's
   positions of a few radians, less accurate far from zero);
5. the estimation system (59) under its own PD (29) ``u_e = kp (r - w1) + kd (r' - w2)``, the
   regressor (50) ``phi2 = [-w2, u_e, -sin(w1), 1]``, the output error (49) and the update
   (48)/(21) integrated exactly over the held sample (recursive least squares with forgetting
   ``d = lam^(h/T)`` on the target ``y = (mu1 eps1 + mu2 eps2) / mu3 + xi2'``), ``P(0) = P0 I``;
6. one RK4 step of the estimation system (``u_e`` held, the new estimates) and one of the plant
   (``u`` held).

What it does **not** do that servoid does: no configuration file (the benchmark's numbers are
written below), no validation of anything, no other plant, regressor, reference, sensor noise,
saturation or derivative source, no fault handling (spikes, dropouts, frozen encoder, divergence
stop), no refusal of an ill-conditioned update (the covariance is only symmetrised), no log, no
diagnostics, no uncertainty, no change detection, no checkpoints; it keeps the estimates' history
and nothing else.  It is a yardstick for speed, with its final estimates as a sanity check.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction
from typing import NamedTuple

import numpy as np

from .._jit import njit

__all__ = ["BENCHMARK", "ReferenceTiming", "interpolation_weights", "reference_estimates", "reference_run"]

#: The servo benchmark (``examples/servo-benchmark.toml``), written out by hand.
BENCHMARK = {
    "theta": (0.35, 87.0, 13.2, 0.5),          # a, b, c, beta of (58)
    "theta0": (0.175, 43.5, 6.6, 0.25),        # 50 % of the truth
    "kp": 1.0, "kd": 0.1,                      # PD (28)/(29), with the reference velocity
    "encoder_ppr": 2000,
    "sample_time": 1e-3, "samples": 20001,     # 20 s at 1 kHz
    "window": 0.7,                             # algebraic differentiator's reset period kappa
    "mu1": 7.83, "mu2": 0.4525, "mu3": 0.02,
    "lam": 0.9999, "T": 0.1, "P0": 1e4,
}


def interpolation_weights() -> np.ndarray:
    """``W[m, i] = int_0^1 u^m L_i(u) du`` (5 x 6), computed in exact rationals.

    ``L_i`` is the Lagrange basis polynomial of sample ``x_{k-i}`` on the nodes ``u = 1 - i``
    (``u = 0`` at sample ``k - 1``, ``u = 1`` at sample ``k``), so that
    ``int_0^1 u^m p(u) du = sum_i W[m, i] x_{k-i}`` for the degree-5 interpolant ``p`` of the six
    newest samples (``docs/differentiator.md``, "Exact increment").
    """
    nodes = [Fraction(1 - i) for i in range(6)]
    W = np.zeros((5, 6))
    for i in range(6):
        poly = [Fraction(1)]                      # coefficients, lowest power first
        for j in range(6):
            if j == i:
                continue
            scale = nodes[i] - nodes[j]
            new = [Fraction(0)] * (len(poly) + 1)
            for p, cp in enumerate(poly):         # poly * (u - node_j) / scale
                new[p + 1] += cp / scale
                new[p] -= cp * nodes[j] / scale
            poly = new
        for m in range(5):
            W[m, i] = float(sum(cp / (p + m + 1) for p, cp in enumerate(poly)))
    return W


@njit(cache=True)
def _accel(x1, x2, u, a, b, c, beta):
    """The plant (58) / estimation system (59): ``x'' = -a x' - c sin(x) + beta + b u``."""
    return -a * x2 - c * math.sin(x1) + beta + b * u


@njit(cache=True)
def _rk4(x1, x2, u, a, b, c, beta, h):
    """One classical RK4 step of (58) over ``h`` with ``u`` held."""
    k1x = x2
    k1v = _accel(x1, x2, u, a, b, c, beta)
    k2x = x2 + 0.5 * h * k1v
    k2v = _accel(x1 + 0.5 * h * k1x, k2x, u, a, b, c, beta)
    k3x = x2 + 0.5 * h * k2v
    k3v = _accel(x1 + 0.5 * h * k2x, k3x, u, a, b, c, beta)
    k4x = x2 + h * k3v
    k4v = _accel(x1 + h * k3x, k4x, u, a, b, c, beta)
    return (x1 + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            x2 + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v))


@njit(cache=True)
def _differentiate(k, buf, W, half, M, xr):
    """Feed sample ``k`` (already at ``buf[0]``, ``buf[i] = x_{k-i}``) to the two resetting estimators.

    Returns ``(v, a, ok)`` in sample units (divide by ``h`` and ``h^2``); ``ok`` is False before the
    first valid output (sample ``5 + half``).  ``M[e, j]`` are estimator ``e``'s moments
    ``int_0^tau s^j (x - x_r) ds`` (time in samples), ``xr[e]`` its reset value.  Estimator 0 resets
    at samples ``5, 5 + 2 half, ...``, estimator 1 at ``5 + half, 5 + 3 half, ...``; the output comes
    from the one whose age lies in ``[half, 2 half)`` ((55)-(56) as read in ``docs/differentiator.md``).
    """
    v = 0.0
    acc = 0.0
    ok = False
    if k < 5:
        return v, acc, ok
    # int_0^1 u^m p(u) du for the interpolant of the six newest samples
    q0 = W[0, 0] * buf[0] + W[0, 1] * buf[1] + W[0, 2] * buf[2] + W[0, 3] * buf[3] + W[0, 4] * buf[4] + W[0, 5] * buf[5]
    q1 = W[1, 0] * buf[0] + W[1, 1] * buf[1] + W[1, 2] * buf[2] + W[1, 3] * buf[3] + W[1, 4] * buf[4] + W[1, 5] * buf[5]
    q2 = W[2, 0] * buf[0] + W[2, 1] * buf[1] + W[2, 2] * buf[2] + W[2, 3] * buf[3] + W[2, 4] * buf[4] + W[2, 5] * buf[5]
    q3 = W[3, 0] * buf[0] + W[3, 1] * buf[1] + W[3, 2] * buf[2] + W[3, 3] * buf[3] + W[3, 4] * buf[4] + W[3, 5] * buf[5]
    q4 = W[4, 0] * buf[0] + W[4, 1] * buf[1] + W[4, 2] * buf[2] + W[4, 3] * buf[3] + W[4, 4] * buf[4] + W[4, 5] * buf[5]
    period = 2 * half
    for e in range(2):
        first = 5 + e * half
        if k < first:
            continue
        age = (k - first) % period
        if age == 0:                                   # reset
            xr[e] = buf[0]
            for j in range(5):
                M[e, j] = 0.0
            continue
        x0 = xr[e]
        # moments of (x - x_r): the interpolant reproduces constants, int_0^1 u^m du = 1 / (m + 1)
        p0 = q0 - x0
        p1 = q1 - x0 / 2.0
        p2 = q2 - x0 / 3.0
        p3 = q3 - x0 / 4.0
        p4 = q4 - x0 / 5.0
        s = float(age - 1)                             # the interval [s, s + 1] since the reset
        s2 = s * s
        s3 = s2 * s
        M[e, 0] += p0
        M[e, 1] += s * p0 + p1
        M[e, 2] += s2 * p0 + 2.0 * s * p1 + p2
        M[e, 3] += s3 * p0 + 3.0 * s2 * p1 + 3.0 * s * p2 + p3
        M[e, 4] += s3 * s * p0 + 4.0 * s3 * p1 + 6.0 * s2 * p2 + 4.0 * s * p3 + p4
        if age >= half:                                # this estimator gives the output
            tau = float(age)
            m0 = M[e, 0] / tau
            m1 = M[e, 1] / (tau * tau)
            m2 = M[e, 2] / (tau * tau * tau)
            m3 = M[e, 3] / (tau * tau * tau * tau)
            m4 = M[e, 4] / (tau * tau * tau * tau * tau)
            xt = buf[0] - x0
            # (53) and corrected (54) in moment form (docs/differentiator.md, "Kernel / moment form")
            v = (-30.0 * m0 + 840.0 * m1 - 5040.0 * m2 + 10080.0 * m3 - 6300.0 * m4 + 30.0 * xt) / tau
            acc = (-120.0 * m0 + 2520.0 * m1 - 10080.0 * m2 + 10080.0 * m3 - 300.0 * xt + 24.0 * tau * v) / (tau * tau)
            ok = True
    return v, acc, ok


@njit(cache=True)
def _loop(theta, theta0, n, h, kp, kd, step, half, W, mu1, mu2, mu3, lam, T, P0, history):
    """The closed loop and the identifier for ``len(r)`` samples; writes ``history[k] = theta_hat(t_k)``
    (after the update of sample ``k``) and returns the final ``theta_hat``."""
    a, b, c, beta = theta[0], theta[1], theta[2], theta[3]
    # forgetting per sample, exact over a held sample: X <- d X + cg phi phi^T
    if lam < 1.0:
        gamma = -math.log(lam) / T
        d = math.exp(-gamma * h)
        cg = (1.0 - d) / gamma
    else:
        d = 1.0
        cg = h
    th = theta0.copy()
    P = np.zeros((4, 4))
    for i in range(4):
        P[i, i] = P0
    phi = np.zeros(4)
    Pphi = np.zeros(4)
    buf = np.zeros(6)
    M = np.zeros((2, 5))
    xr = np.zeros(2)
    x1 = 0.0
    x2 = 0.0
    w1 = 0.0                                           # the first measured position, at rest (x(0) = 0)
    w2 = 0.0
    inv_h = 1.0 / h
    inv_h2 = inv_h * inv_h
    for k in range(n):
        # the reference x_d2 of (57) and its derivative, at t_k = k h (evaluated here, as a simulation does)
        t = k * h
        r = 1.2 * math.sin(t) + 2.0 * math.sin(2.0 * t)
        rv = 1.2 * math.cos(t) + 4.0 * math.cos(2.0 * t)
        # sensor: the 2000-pulse encoder
        q = step * math.floor(x1 / step + 0.5)
        # plant's PD (28): measured position, state velocity
        u = kp * (r - q) + kd * (rv - x2)
        # derivative estimates from the measured position
        for i in range(5, 0, -1):
            buf[i] = buf[i - 1]
        buf[0] = q
        vs, as_, ok = _differentiate(k, buf, W, half, M, xr)
        # estimation system's PD (29) and regressor (50)
        ue = kp * (r - w1) + kd * (rv - w2)
        phi[0] = -w2
        phi[1] = ue
        phi[2] = -math.sin(w1)
        phi[3] = 1.0
        if ok:
            xi2 = vs * inv_h
            xi2dot = as_ * inv_h2
            # target of the exact hold step of (48)/(21): y = w2' + e / mu3
            y = (mu1 * (q - w1) + mu2 * (xi2 - w2)) / mu3 + xi2dot
            pred = th[0] * phi[0] + th[1] * phi[1] + th[2] * phi[2] + th[3] * phi[3]
            for i in range(4):
                Pphi[i] = P[i, 0] * phi[0] + P[i, 1] * phi[1] + P[i, 2] * phi[2] + P[i, 3] * phi[3]
            den = d + cg * (phi[0] * Pphi[0] + phi[1] * Pphi[1] + phi[2] * Pphi[2] + phi[3] * Pphi[3])
            g = cg * (y - pred) / den
            for i in range(4):
                th[i] += g * Pphi[i]
            f = cg / den
            for i in range(4):                         # P <- (P - cg Pphi Pphi^T / den) / d, kept symmetric
                for j in range(i, 4):
                    pij = (P[i, j] - f * Pphi[i] * Pphi[j]) / d
                    P[i, j] = pij
                    P[j, i] = pij
        for i in range(4):
            history[k, i] = th[i]
        # advance both systems over [t_k, t_k + h] with their inputs held
        w1, w2 = _rk4(w1, w2, ue, th[0], th[1], th[2], th[3], h)
        x1, x2 = _rk4(x1, x2, u, a, b, c, beta, h)
    return th


class ReferenceTiming(NamedTuple):
    """Final estimates and the best time of the reference loop."""

    theta: np.ndarray
    """theta_hat at the last sample (a, b, c, beta)."""
    seconds: float
    """Best wall time of one whole run (s)."""
    ns_per_sample: float
    """``seconds / samples`` in ns."""


def _inputs(n: int, sample_time: float | None = None):
    cfg = BENCHMARK
    h = cfg["sample_time"] if sample_time is None else float(sample_time)
    half = int(round(cfg["window"] / (2.0 * h)))
    args = (np.array(cfg["theta"], dtype=float), np.array(cfg["theta0"], dtype=float), int(n), h,
            cfg["kp"], cfg["kd"], 2.0 * math.pi / cfg["encoder_ppr"], half, interpolation_weights(),
            cfg["mu1"], cfg["mu2"], cfg["mu3"], cfg["lam"], cfg["T"], cfg["P0"])
    return args


def reference_estimates(n: int = 20001, sample_time: float | None = None) -> np.ndarray:
    """The estimates' history ``(n, 4)`` of one run of the reference loop on ``n`` samples.

    ``sample_time`` replaces the benchmark's 1 ms (everything else as in :data:`BENCHMARK`; the
    window must stay a whole even number of samples, at least 12, which is not checked).
    """
    history = np.empty((n, 4))
    _loop(*_inputs(n, sample_time), history)
    return history


def reference_run(n: int = 20001, repeats: int = 3) -> ReferenceTiming:
    """Run the reference loop once (compiling it), then time ``repeats`` runs and keep the best.

    The timed call is the compiled loop alone (the reference evaluated inside it), on constants built
    beforehand (the interpolation weights), into a preallocated history.
    """
    args = _inputs(n)
    history = np.empty((n, 4))
    theta = _loop(*args, history)                      # compiles (or loads the cache)
    best = math.inf
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        theta = _loop(*args, history)
        best = min(best, time.perf_counter() - t0)
    return ReferenceTiming(np.asarray(theta), best, best / n * 1e9)
