r"""Off-line model-corrected instrumental variables: the batch LS whose derivatives keep the regression exact.

The plain batch LS (:func:`servoid.estimators.batch.batch_least_squares`) differentiates a low-passed
position.  Two things bias it on a closed-loop record, and neither shows in its residual:

* the **low-pass and the differences distort** the signals: amplitude and phase at the loop's
  frequencies, and the acceleration's jumps at every friction reversal smeared over the filter's
  impulse response (a bias of roughly filter length times reversal rate);
* the **sensor's noise is in the regressor** (quantization through the differences): least squares
  with noise on both sides is biased towards zero.

Both are removed here with what the identifier already has, the estimation model in its closed loop
(the estimation system of the proposed method, run off-line):

1. simulate the model with the current estimate :math:`\hat\theta_j` in the record's own loop (the
   configured PD controller, the recorded reference, from the record's first position at rest,
   noise-free): :math:`x_m, \dot x_m, \ddot x_m, u_m`, all exact;
2. apply the *same* linear derivative operator :math:`L = (L_0, L_1, L_2)` (zero-phase Butterworth
   low-pass, then one and two central differences) to the measured position and to the model's, and
   subtract the model's error on its exactly known signals:

   .. math::

       \tilde x = L_0[x] - (L_0[x_m] - x_m), \quad
       \tilde v = L_1[x] - (L_1[x_m] - \dot x_m), \quad
       \tilde a = L_2[x] - (L_2[x_m] - \ddot x_m);

   :math:`L` is linear, so :math:`\tilde a = \ddot x + (\mathrm{trunc}(x) - \mathrm{trunc}(x_m)) +
   L_2[n]`: the distortion cancels as far as the model moves like the plant, exactly at
   :math:`\hat\theta = \theta`; what remains is the noise :math:`L[n]`;
3. instrumental variables with the model's noise-free regressor as instruments,
   :math:`Z = \varphi(x_m, \dot x_m, u_m)`, :math:`X = \varphi(\tilde x, \tilde v, u)`:

   .. math::

       \hat\theta_{j+1} = (Z^\top X)^{-1} Z^\top \tilde a

   (the noise in :math:`X` is uncorrelated with :math:`Z`, so it does not bias the estimate as it
   biases least squares); repeat from 1 until the estimate stops moving.

This is the refined instrumental-variable idea of continuous-time identification (Young's RIVC /
SRIVC, the CONTSID toolbox) carried to a nonlinear closed-loop model, with the model's own signals
correcting the derivative operator instead of a prefilter chosen from the estimated denominator.
The input column uses the input samples as they are: the model's input is held like the plant's, so
the correction also removes the half-sample offset of a held input against the differences.

Nonlinear functions of the velocity (friction) are evaluated on a velocity of their own,

.. math::

    \tilde v_f = \dot x_m + L_{1,f}[x - x_m],

the model's exact velocity corrected by the slowly differentiated difference between the plant and
the model (:math:`L_f` is :math:`L` with the lower cut-off ``friction_cutoff_hz``; 0 is the model's
velocity alone, the cut-off of :math:`L` gives :math:`\tilde v` itself).  Noise does not average out
through a sharp nonlinearity such as :math:`\tanh(100 v)`: on :math:`\tilde v` it leaves a bias of
1-5 % on sharp friction with a coarse encoder; the difference :math:`x - x_m` moves within the loop's
bandwidth (at the true parameters it is the loop's response to the sensor's noise), so a cut-off below
the loop's bandwidth keeps the velocity's sign where the plant's is and drops most of the noise
(``docs/batch-ls.md``).

**The model's loop closed through the sensor** (:func:`refine_through_sensor`).  The plant's PD law
acts on the quantized position, the model's on its exact one, so even at :math:`\hat\theta = \theta`
the two loops differ by the plant's response to its own quantization, and the operator reads a
staircase on the plant and a smooth curve on the model.  A second pass, started from the first
pass's estimate, closes the model's loop through a noise-free sensor of the same step and lets the
operator read the model's *measured* position :math:`y_m` in place of :math:`x_m` (in
:math:`L[\cdot]` and in :math:`x - x_m`): on a record without added noise the fixed point is then
exact on a quantized record too.  A quantized loop is a discontinuous function of
:math:`\theta`, so its iterates need not converge: where its last step is above the settle limit it runs a few
more and reports their mean (evaluated there; their jitter is then its step).  The pass is kept only when it
settled or was averaged so, and its model's measured position is no further from the record than the first pass's
estimate's (rms of :math:`y - y_m`, both through the sensor).

**The input where the PD law differentiates the encoder** (``input_lowpass``).  A drive's PD law reads the
backward difference of its encoder, so the logged command jumps by :math:`k_d q / h` at every count.  The
low-pass of :math:`L` removes those jumps from :math:`\tilde a`, not from the logged input, and the model's
loop (exact or through its own sensor) jumps at its own counts, not the plant's: the input column then carries
a fast part that neither the target nor the correction has.  With ``input_lowpass`` the input terms read

.. math::

    \tilde u = u_m + Z[L_0[u - u_m]],

the model's input corrected by the plant-model difference as the operator delivers the acceleration it drives
(:math:`Z` the nested differences' average of a held input), the same construction as :math:`\tilde x`;
noise-free and unquantized, :math:`u_m = u` at the true parameters and the fixed point stays exact.

The covariance is the instrumental-variable one,
:math:`\sigma^2 (Z^\top X)^{-1} Z^\top Z (X^\top Z)^{-1}` with the residual variance of
:math:`\tilde a - X \hat\theta` (white-noise formula; the pipeline's assessment adds the spread on
simulated twins).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..derivatives.offline import central_difference, zero_phase_lowpass
from ..errors import ServoidError
from ..models.terms import Regressor
from ..record import delayed
from .lsq import BatchResult, _frozen, _frozen_rows, _vector, _with_rows

__all__ = ["CorrectedIVInfo", "model_corrected_iv", "refine_through_sensor", "derivative_operator",
           "input_delay_residuals", "AVERAGED_ITERATES"]

#: ``trajectory(theta) -> (x_m, v_m, a_m, u_m)`` of the model in the record's loop, or None when it diverges; a
#: fifth array, the model's measured position ``y_m``, is what the derivative operator reads when given.
Trajectory = Callable[[np.ndarray], "tuple[np.ndarray, ...] | None"]


@dataclass(frozen=True)
class CorrectedIVInfo:
    """How the iteration went.

    start : the estimate the iteration started from.
    iterations : instrumental-variable solves done.
    step_percent : the largest relative change of a parameter (%) at the last solve.
    converged : ``step_percent`` fell below the requested ``rtol``.
    cutoff_hz : the low-pass cut-off of the derivative operator.
    friction_cutoff_hz : the cut-off of the friction terms' velocity correction (0: the model's velocity;
        None: the operator's, as the other terms).
    """

    start: tuple
    iterations: int
    step_percent: float
    converged: bool
    cutoff_hz: float | None
    friction_cutoff_hz: float | None = None


def derivative_operator(x: np.ndarray, sample_time: float, cutoff_hz: float | None, order: int = 4):
    r"""``(L0[x], L1[x], L2[x])``: zero-phase Butterworth low-pass (``cutoff_hz``, None = none), then one
    and two central differences (:func:`~servoid.derivatives.offline.central_difference`)."""
    xf = zero_phase_lowpass(x, cutoff_hz, 1.0 / sample_time, order) if cutoff_hz else np.asarray(x, dtype=float)
    v = central_difference(xf, sample_time)
    return xf, v, central_difference(v, sample_time)


def _column_norms(A: np.ndarray) -> np.ndarray:
    """The 2-norm of each column of ``A``, 1 where a column is zero (its scale carries nothing to equilibrate)."""
    n = np.sqrt(np.sum(A * A, axis=0))
    return np.where(n > 0, n, 1.0)


def model_corrected_iv(position, input, sample_time: float, regressor: Regressor, trajectory: Trajectory,
                       theta_start, *, cutoff_hz: float | None, friction_cutoff_hz: float | None = None,
                       order: int = 4, iterations: int = 6, skip: int = 0, rtol: float = 1e-9,
                       input_lowpass: bool = False) -> tuple[BatchResult, CorrectedIVInfo]:
    r"""Model-corrected instrumental variables from a closed-loop record (module docstring).

    Parameters
    ----------
    position, input : (N,) arrays
        The measured position and the plant input.
    sample_time : float
    regressor : Regressor
    trajectory : callable
        ``trajectory(theta) -> (x_m, v_m, a_m, u_m)``: the model with ``theta`` in the record's loop,
        noise-free, one value per sample; None when that loop diverges.  A fifth array ``y_m``, the
        model's position as a sensor like the plant's reads it, is differentiated in place of ``x_m``.
    theta_start : (p,) array
        First estimate (the plain batch LS, or ``theta0``).
    cutoff_hz : float or None
        Cut-off of the derivative operator's low-pass (:func:`derivative_operator`).
    friction_cutoff_hz : float or None
        Cut-off of the operator that corrects the velocity of the nonlinear velocity terms
        (:math:`\tilde v_f`, module docstring): 0 evaluates them on the model's velocity, None (default)
        on :math:`\tilde v` like the linear terms.
    order : int
        Order of the operators' Butterworth low-passes (default 4).
    iterations : int
        At most this many solves; the iteration stops earlier once no parameter moves by more than
        ``rtol`` relative.  0: no solve, the regression's residual and covariance at ``theta_start`` itself
        (:func:`refine_through_sensor` reports the mean of its iterates so).
    skip : int
        Samples left out at each end (filter edges).
    rtol : float
        The relative step of every parameter below which the iteration stops (default 1e-9).
    input_lowpass : bool
        Evaluate the input terms on :math:`\tilde u = u_m + Z[L_0[u - u_m]]` (``Z`` the nested differences'
        average of a held input, :func:`servoid.estimators.batch.align_held_input`'s ``"zoh"``) instead of the
        logged input: the input as the operator delivers the acceleration it drives.  For loops whose PD law
        differentiates the encoder (their command jumps by ``kd q / h`` at every count, jumps the low-pass
        removes from :math:`\tilde a` and the model's loop does not have); False (default) reads ``u``.

    Returns
    -------
    (BatchResult, CorrectedIVInfo)
        The last solve (``regressor_matrix`` is :math:`X`, ``target`` is :math:`\tilde a`, ``rows`` the
        samples used), and how the iteration went.

    Raises
    ------
    ServoidError
        When the model's loop diverges with the starting estimate, or the instruments do not separate
        the parameters.
    """
    x = _vector(position, "position", min_size=3)
    u = _vector(input, "input", min_size=3)
    n = x.size
    if u.size != n:
        raise ServoidError(f"input: has {u.size} samples but position has {n}; pass records of equal length")
    p = regressor.size
    theta = np.array(theta_start, dtype=float)
    if theta.shape != (p,) or not np.all(np.isfinite(theta)):
        raise ServoidError(f"theta_start = {theta_start!r}: give {p} finite values")
    skip = int(skip)
    rows = np.arange(skip, n - skip)
    if rows.size <= 2 * p:
        raise ServoidError(f"skip = {skip}: leaves {rows.size} of {n} samples for {p} parameters; use a longer record")
    start = tuple(float(v) for v in theta)
    Lx = derivative_operator(x, sample_time, cutoff_hz, order)
    # the nonlinear velocity terms (friction) and the velocity they are evaluated on (v~_f)
    friction = np.array([t.signal == 1 and not (t.func == 0 and t.power == 1) for t in regressor.terms], dtype=bool)
    own = friction.any() and friction_cutoff_hz is not None and friction_cutoff_hz != cutoff_hz
    step = math.inf
    done = 0
    last = None
    stable = theta                          # the last estimate whose loop was stable (set with last)
    evaluate_only = int(iterations) == 0
    for _ in range(max(int(iterations), 1)):
        m = trajectory(theta)
        if m is None:
            if last is None:
                raise ServoidError(f"the model's closed loop diverges with the starting estimate {list(start)}; "
                                   "model-corrected IV needs a stabilising estimate to start from")
            theta, step = stable, math.inf  # keep the last estimate whose loop was stable
            break
        xm, vm, am, um = (np.asarray(s, dtype=float) for s in m[:4])
        # what the operator reads of the model: its measured position when the trajectory gives one
        ym = np.asarray(m[4], dtype=float) if len(m) > 4 else xm
        Lm = derivative_operator(ym, sample_time, cutoff_hz, order)
        xt = Lx[0] - (Lm[0] - xm)
        vt = Lx[1] - (Lm[1] - vm)
        at = Lx[2] - (Lm[2] - am)
        ux = u
        if input_lowpass:
            # u~ = u_m + Z[L0[u - u_m]]: the input as the operator delivers the acceleration it drives (the
            # low-pass, and the nested differences' average of a held input), the model's own exactly
            du = u - um
            ux = um + _zoh_align(zero_phase_lowpass(du, cutoff_hz, 1.0 / sample_time, order) if cutoff_hz else du)
        X = regressor(xt[rows], vt[rows], ux[rows])
        if own:
            # v~_f = x_m' + L1_f[x - x_m]: the small difference filtered itself (filtering x and x_m apart and
            # subtracting would lose it to the low-pass's rounding at a low cut-off)
            vf = vm + derivative_operator(x - ym, sample_time, friction_cutoff_hz, order)[1] if friction_cutoff_hz else vm
            X[:, friction] = regressor(xt[rows], vf[rows], u[rows])[:, friction]
        Z = regressor(xm[rows], vm[rows], um[rows])
        y = at[rows]
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Z)) and np.all(np.isfinite(y))):
            if last is None:
                raise ServoidError("the model-corrected regression is not finite with the starting estimate "
                                   f"{list(start)}; check the record for gaps")
            theta, step = stable, math.inf
            break
        G = Z.T @ X
        # the separation test on the equilibrated matrix (columns of X and Z scaled to unit norm): free of the
        # units of the parameters and of the position (a user's review: nm and uV records were refused here)
        se = np.linalg.svd(G / np.outer(_column_norms(Z), _column_norms(X)), compute_uv=False)
        s = np.linalg.svd(G, compute_uv=False)       # the reported condition number: of G as it is
        if not se[-1] > se[0] * p * np.finfo(float).eps * 1e3:
            if last is not None:               # keep the last estimate whose instruments separated the parameters
                theta, step = stable, math.inf
                break
            raise ServoidError(f"the instruments do not separate the parameters {list(regressor.texts)} "
                               f"(condition number {se[0] / max(se[-1], 1e-300):.3g} with the columns scaled to "
                               "unit norm); use a richer reference")
        stable = theta
        if evaluate_only:
            # the statistics at theta_start, no solve (no step was taken)
            last, step = (X, Z, y, s), 0.0
            break
        new = np.linalg.solve(G, Z.T @ y)
        done += 1
        scale = np.where(np.abs(new) > 0, np.abs(new), 1.0)
        step = float(100.0 * np.max(np.abs(new - theta) / scale))
        theta = new
        last = (X, Z, y, s)
        if step <= 100.0 * rtol:
            break
        # this solve's signals go before the next trajectory is simulated: held through it, they were 14 arrays of
        # the record's length beside the new ones (about 110 MB at 10^6 samples)
        m = xm = vm = am = um = ym = Lm = xt = vt = at = ux = du = vf = X = Z = y = None
    Lx = m = xm = vm = am = um = ym = Lm = xt = vt = at = ux = du = vf = None
    X, Z, y, s = last
    r = y - X @ theta
    dof = max(y.size - p, 1)
    sigma2 = float(r @ r) / dof
    Gi = np.linalg.inv(Z.T @ X)
    cov = sigma2 * Gi @ (Z.T @ Z) @ Gi.T
    cov = 0.5 * (cov + cov.T)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(theta != 0, 100.0 * std / np.abs(theta), np.inf)
    ny = float(np.linalg.norm(y))
    res = BatchResult(
        theta=_frozen(theta), std=_frozen(std), relative_std_percent=_frozen(rel), covariance=_frozen(cov),
        sigma2=sigma2, dof=int(dof), condition_number=float(s[0] / s[-1]),
        relative_error_percent=float(100.0 * np.linalg.norm(r) / ny) if ny > 0 else math.inf,
        residual=_frozen(r), samples=int(y.size), names=tuple(regressor.texts),
        regressor_matrix=_frozen(X), target=_frozen(y), rows=_frozen_rows(y.size), instruments=_frozen(Z),
    )
    info = CorrectedIVInfo(start, done, step, step <= 100.0 * rtol, None if cutoff_hz is None else float(cutoff_hz),
                           float(friction_cutoff_hz) if own else None)
    return _with_rows(res, rows), info


def _zoh_align(u: np.ndarray) -> np.ndarray:
    """``(u[k-2] + 3u[k-1] + 3u[k] + u[k+1]) / 8``: a held input as the nested central differences average it
    (``servoid.estimators.batch.align_held_input``), the ends left as they are."""
    out = np.array(u, dtype=float)
    if out.size >= 4:
        out[2:-1] = (u[:-3] + 3.0 * u[1:-2] + 3.0 * u[2:-1] + u[3:]) / 8.0
    return out


def _output_error(position: np.ndarray, m) -> float:
    """rms of ``y - y_m``: the record's position against the model's measured one in the trajectory ``m`` (inf
    when the loop diverged)."""
    if m is None or len(m) < 5:
        return math.inf
    d = np.asarray(position, dtype=float) - np.asarray(m[4], dtype=float)
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d * d))) if d.size else math.inf


#: Iterates of the second pass averaged where its ``iterations`` end unsettled (:func:`refine_through_sensor`): the
#: last of them and this many minus one more.
AVERAGED_ITERATES = 6


def refine_through_sensor(position, input, sample_time: float, regressor: Regressor, measured: Trajectory,
                          first: BatchResult, *, settle_percent: float, average: int = AVERAGED_ITERATES,
                          **iv) -> tuple:
    r"""The second pass of the module docstring: model-corrected IV with the model's loop closed through the
    sensor, from the first pass's estimate, kept when it settles (or its
    unsettled iterates are averaged) and fits the record no worse.

    Parameters
    ----------
    position, input, sample_time, regressor
        As :func:`model_corrected_iv`.
    measured : callable
        ``measured(theta) -> (x_m, v_m, a_m, u_m, y_m)``: the model's loop closed through a noise-free sensor
        like the plant's, ``y_m`` its measured position; None when that loop diverges.
    first : BatchResult
        The first pass (the model's loop with an exact position).
    settle_percent : float
        The pass is kept only when its last step is at most this (%) or its iterates were averaged (below), and
        it fits the record no worse.
    average : int
        Where the last step exceeds ``settle_percent``, the iteration runs ``average - 1`` more solves and the
        pass reports the mean of its last ``average`` iterates, its residual and covariance evaluated there
        (:func:`model_corrected_iv` with ``iterations = 0``); its ``step_percent`` is then their jitter, the
        largest relative standard deviation of a parameter over them (%).  A loop closed through a quantizer is a
        discontinuous function of the parameters: the fixed-point iterates need not converge, and jitter about
        the fixed point's region instead (a user's arm whose PD law differentiates a 1024-count encoder: steps of
        0.03-1.7 % for 20 iterations, every iterate within about 2 % of the truth, the first pass's estimate 4 %
        and 20 % off on two parameters).  The mean is kept on its fit alone, whatever its jitter (on zoo seeds 1
        and 5 a jitter limit of the settle limit kept the first pass's 3.9, 185 and 74 % where the mean is 0.73,
        130 and 42 % off; ``docs/batch-ls.md``).  0 or 1: no averaging.
    **iv
        :func:`model_corrected_iv`'s keywords (``cutoff_hz``, ``friction_cutoff_hz``, ``order``, ``iterations``,
        ``skip``).

    Returns
    -------
    (BatchResult or None, CorrectedIVInfo or None, dict)
        The second pass and its information when it is kept (else None, None), and a note: ``kept``,
        ``output_error`` (the rms of ``y - y_m`` at the first and the second estimate), ``iterations``,
        ``step_percent``, ``first_residual_rms`` (the first pass's residual rms), ``averaged`` (None, or the number
        of iterates averaged and the last step before them, ``{"iterates", "last_step_percent"}``) and, when the
        pass could not run or was not kept, ``reason``.
    """
    start = np.array(first.theta, dtype=float)
    start_error = []
    newest = {}

    def remembered(theta):
        # the pass's first trajectory is the first estimate's: its output error is taken from it (one simulation
        # less; the number, not the trajectory, is kept: five arrays of the record's length); the newest trajectory
        # is kept (the averaged iterates' mean is evaluated there and then compared with the record)
        key = np.asarray(theta, dtype=float).tobytes()
        if key in newest:
            return newest[key]
        newest.clear()
        m = measured(theta)
        if not start_error and np.array_equal(theta, start):
            start_error.append(_output_error(position, m))
        newest[key] = m
        return m

    r1 = np.asarray(first.residual, dtype=float)
    # what the first pass leaves: the residual to compare a record whose pass is not kept with (docs/batch-ls.md)
    first_rms = float(np.sqrt(np.mean(r1 * r1))) if r1.size else math.nan
    try:
        res, info = model_corrected_iv(position, input, sample_time, regressor, remembered, start, **iv)
    except ServoidError as exc:
        return None, None, {"kept": False, "reason": str(exc), "first_residual_rms": first_rms}
    averaged = None
    if not info.step_percent <= settle_percent and math.isfinite(info.step_percent) and int(average) > 1:
        res, info, averaged = _averaged_iterates(position, input, sample_time, regressor, remembered, res, info,
                                                 int(average), iv)
    e1 = start_error[0] if start_error else _output_error(position, measured(start))
    e2 = _output_error(position, remembered(np.asarray(res.theta, dtype=float)))
    # the averaged iterates are kept on their fit alone: their jitter is their step, and the std counts it
    settled = info.step_percent <= settle_percent or averaged is not None
    kept = bool(settled and math.isfinite(e2) and e2 <= e1)
    note = {"kept": kept, "output_error": [e if math.isfinite(e) else None for e in (e1, e2)], "iterations": info.iterations,
            "step_percent": info.step_percent if math.isfinite(info.step_percent) else None,
            "first_residual_rms": first_rms, "averaged": averaged}
    if not settled:
        note["reason"] = f"had not settled after {info.iterations} iterations (last step {info.step_percent:.3g} %)"
    elif not math.isfinite(e2):
        note["reason"] = "its model's measured position could not be compared with the record"
    elif not kept:
        note["reason"] = f"its model fits the record less well (rms of y - y_m {e2:.3g} against {e1:.3g})"
    return (res, info, note) if kept else (None, None, note)


def _averaged_iterates(position, input, sample_time, regressor, trajectory, res, info, n: int, iv: dict) -> tuple:
    """``(result, info, note)``: ``n - 1`` more solves from ``res``, and the mean of the last ``n`` iterates with the
    regression evaluated there (:func:`refine_through_sensor`'s ``average``).  Fewer iterates where a solve fails
    (its loop diverges, or it keeps its start); the unaveraged ``(res, info, None)`` where the mean's own loop
    cannot be evaluated."""
    iterates = [np.asarray(res.theta, dtype=float)]
    last_step = info.step_percent
    one = {**iv, "iterations": 1}
    for _ in range(n - 1):
        try:
            r, i = model_corrected_iv(position, input, sample_time, regressor, trajectory, iterates[-1], **one)
        except ServoidError:
            break
        if not math.isfinite(i.step_percent):
            break
        iterates.append(np.asarray(r.theta, dtype=float))
    if len(iterates) < 2:
        return res, info, None
    T = np.array(iterates)
    mean = T.mean(axis=0)
    try:
        at, _ = model_corrected_iv(position, input, sample_time, regressor, trajectory, mean, **{**iv, "iterations": 0})
    except ServoidError:
        return res, info, None
    scale = np.where(np.abs(mean) > 0, np.abs(mean), 1.0)
    jitter = float(100.0 * np.max(T.std(axis=0) / scale))
    done = info.iterations + len(iterates) - 1
    return at, CorrectedIVInfo(info.start, done, jitter, False, info.cutoff_hz, info.friction_cutoff_hz), \
        {"iterates": len(iterates), "last_step_percent": float(last_step)}


def input_delay_residuals(position, input, sample_time: float, regressor: Regressor, model, theta,
                          shifts, **iv) -> dict:
    r"""``{shift: BatchResult}``: one model-corrected IV solve per shift of the input column, all on the same model
    trajectory ``model`` (the model's loop at ``theta``, :data:`Trajectory`'s tuple): how well the acceleration the
    record's position shows is explained by the input delayed by ``shift`` samples (negative: advanced).  A drive
    that applies each command one sample after logging it fits best at ``shift = 1`` (``docs/batch-ls.md``).
    ``**iv``: :func:`model_corrected_iv`'s keywords."""
    u = np.asarray(input, dtype=float)
    return {int(s): model_corrected_iv(position, delayed(u, s), sample_time, regressor, lambda th: model, theta,
                                       iterations=1, **iv)[0] for s in shifts}
