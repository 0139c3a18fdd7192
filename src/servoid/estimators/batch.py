r"""Off-line batch least squares: the baseline of the paper (the IDIM-LS of the EMPS benchmark: :mod:`.idim`).

The plant model is linear in its parameters,

.. math::

    \ddot x = \theta^\top \varphi(x, \dot x, u),

so a whole record gives the over-determined linear system ``y = X theta + e`` with
one row per (kept) sample.  Off-line, the derivatives can be computed without lag:

1. optional zero-phase Butterworth low-pass of the measured position,
   :math:`x_f` (:func:`~servoid.derivatives.offline.zero_phase_lowpass`, MATLAB
   ``filtfilt`` edge handling);
2. :math:`v = D x_f`, :math:`y = \ddot x \approx D v` with :math:`D` the central
   difference (one-sided at the two ends,
   :func:`~servoid.derivatives.offline.central_difference`);
3. regressor rows :math:`X_k = \varphi(x_{f,k}, v_k, \bar u_k)`, where
   :math:`\bar u_k` re-aligns a zero-order-held input with the difference stencil
   (see ``input_hold`` below);
4. optionally drop ``skip_start`` / ``skip_end`` samples (edge effects), then
   low-pass and decimate every column of ``X`` *and* ``y`` by the same factor
   (MATLAB ``decimate``, :func:`~servoid.derivatives.offline.decimate_matlab`) --
   the "parallel filtering" of IDIM: a linear operation applied to both sides
   keeps the equation, and removes the noise above the bandwidth;
5. ordinary least squares, :math:`\hat\theta = \arg\min \lVert y - X\theta \rVert_2`
   (:func:`numpy.linalg.lstsq`).

The statistics of the estimate (residual variance, covariance, relative std and error, condition
number) are those of :func:`~servoid.estimators.lsq.least_squares` (see :mod:`.lsq`).

:func:`idim_ls_emps` is the benchmark's own form, with the force as target:
:math:`\tau = g_\tau v_{ir} = M \ddot q + F_v \dot q + F_c \operatorname{sign}\dot q + \text{offset}`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from ..derivatives.offline import central_difference, zero_phase_lowpass
from ..errors import ConfigError, ServoidError
from ..models.terms import Regressor
from ..validators import positive
from .idim import (  # noqa: F401 - re-exported: they lived here
    EMPS_ASYMMETRIC_PARAMETERS,
    EMPS_PARAMETERS,
    emps_to_paper,
    idim_ls_emps,
    inverse_dynamics_least_squares,
)
from .lsq import (  # noqa: F401 - re-exported: they lived here
    INPUT_HOLDS,
    SIGMA_DOFS,
    BatchResult,
    _select_rows,
    _vector,
    _with_rows,
    align_held_input,
    least_squares,
)

__all__ = [
    "BatchLSConfig",
    "BatchResult",
    "least_squares",
    "batch_least_squares",
    "align_held_input",
    "idim_ls_emps",
    "emps_to_paper",
    "inverse_dynamics_least_squares",
    "EMPS_PARAMETERS",
    "EMPS_ASYMMETRIC_PARAMETERS",
    "INPUT_HOLDS",
    "SIGMA_DOFS",
    "BATCH_DERIVATIVES",
]


# --------------------------------------------------------------------------- x'' = theta . phi
def batch_least_squares(position, input, sample_time: float, regressor, *,
                        lowpass_hz: float | None = None, order: int = 4, decimate: int | None = None,
                        skip_start: int = 0, skip_end: int = 0, input_hold: str = "zoh",
                        sigma_dof: str = "n-p", filter_form: str = "ba") -> BatchResult:
    r"""Off-line least squares of ``x'' = theta . phi(x, x', u)`` from a closed-loop record.

    .. math::

        x_f = \mathrm{LP}(x), \quad v = D x_f, \quad y = D v, \quad
        X_k = \varphi(x_{f,k}, v_k, \bar u_k), \quad
        \hat\theta = \arg\min_\theta \lVert \mathcal{S}(y) - \mathcal{S}(X)\theta \rVert

    with ``LP`` the zero-phase Butterworth low-pass (identity when ``lowpass_hz`` is
    None), ``D`` the central difference, :math:`\bar u` the re-aligned input
    (:func:`align_held_input`) and :math:`\mathcal S` the row selection: drop
    ``skip_start``/``skip_end`` samples, then (if ``decimate``) low-pass and
    decimate every column and the target with MATLAB ``decimate``.

    Parameters
    ----------
    position : array_like, shape (N,)
        Measured position.
    input : array_like, shape (N,)
        Plant input ``u`` (controller output).
    sample_time : float
        Sample time ``h`` (s).
    regressor : Regressor or sequence of str
        The regressor ``phi`` (e.g. ``["-velocity", "input", "-sin(position)", "1"]``).
    lowpass_hz : float, optional
        Cut-off (Hz) of the zero-phase Butterworth low-pass on the position;
        None (default) = no filtering.
    order : int
        Order of that Butterworth filter (default 4).
    decimate : int, optional
        Decimation factor of the parallel filtering (MATLAB ``decimate``), None = none.
    skip_start, skip_end : int
        Samples dropped at the start / end before decimation (edge effects of the
        filters and of the one-sided end differences).
    input_hold : {"zoh", "average", "sample"}
        How the input is aligned with the acceleration (:func:`align_held_input`);
        default ``"zoh"``, right for servoid's simulated logs.
    sigma_dof : {"n-p", "n-1", "n"}
        Denominator of the residual variance (:func:`least_squares`).
    filter_form : {"ba", "sos"}
        Form of the Butterworth filter (:func:`~servoid.derivatives.offline.zero_phase_lowpass`).

    Returns
    -------
    BatchResult
        Named by the regressor's terms; ``rows`` are the indices of the fitted
        samples in the original record.

    Examples
    --------
    >>> reg = Regressor.parse(["-velocity", "input", "-sin(position)", "1"])    # doctest: +SKIP
    >>> res = batch_least_squares(log.position, log.input, 1e-3, reg, skip_start=3, skip_end=3)  # doctest: +SKIP
    """
    if not isinstance(regressor, Regressor):
        if isinstance(regressor, str) or not isinstance(regressor, Sequence):
            raise ServoidError(f"regressor = {regressor!r}: pass a servoid.models.terms.Regressor or a list of "
                               "term strings such as ['-velocity', 'input', '-sin(position)', '1']")
        regressor = Regressor.parse(list(regressor))
    if regressor.size == 0:
        raise ServoidError("regressor: has no terms; give at least one term such as 'input'")
    x = _vector(position, "position", min_size=3)
    u = _vector(input, "input", min_size=3)
    if u.size != x.size:
        raise ServoidError(f"input: has {u.size} samples but position has {x.size}; pass records of equal length")
    h = positive(sample_time, "sample_time", "give the sample time in seconds (> 0)")
    if lowpass_hz is not None:
        xf = zero_phase_lowpass(x, lowpass_hz, 1.0 / h, order, form=filter_form)
    else:
        xf = x
    v = central_difference(xf, h)
    acc = central_difference(v, h)
    ub = align_held_input(u, input_hold)
    X = regressor(xf, v, ub)
    X, y, rows = _select_rows(X, acc, skip_start, skip_end, decimate)
    return _with_rows(least_squares(X, y, names=regressor.texts, sigma_dof=sigma_dof), rows)


#: The input the model-corrected batch LS evaluates its input terms on (``[identifier.batch-ls] input``).
CORRECTED_INPUTS = ("auto", "lowpass", "raw")

#: Where the off-line LS takes velocity and acceleration from (``[identifier.batch-ls] derivatives``).
BATCH_DERIVATIVES = ("corrected", "lowpass", "source")


@dataclass(frozen=True)
class BatchLSConfig:
    """``[identifier.batch-ls]``: the off-line LS baseline and its preprocessing.

    ``derivatives`` says where velocity and acceleration come from:

    * ``"corrected"`` (default): model-corrected instrumental variables
      (:mod:`servoid.estimators.instrumental`), started from the ``"lowpass"`` estimate; the low-pass
      cut-off is ``cutoff_multiple`` times the closed loop's fastest pole as ``theta0`` and the PD gains
      see it (:func:`servoid.estimators.defaults.loop_bandwidth`), over 2 pi; at most ``iterations``
      solves; the nonlinear velocity terms (friction) are evaluated on the model's velocity corrected by
      the plant-model difference low-passed at ``friction_multiple`` times that pole (0: the model's
      velocity alone; ``friction_multiple = cutoff_multiple``: the corrected velocity of the other
      terms).  Chosen on zoo seed 1, reported on seed 2 (``docs/batch-ls.md``).  With a quantizing sensor
      (``quantum`` > 0, by default the ``[sensor]`` section's step) a second pass closes the model's loop
      through a noise-free sensor of that step (:func:`servoid.estimators.instrumental.refine_through_sensor`),
      kept when it settles and fits the record no worse.  ``input`` says what the input terms read:
      ``"lowpass"`` the model's input plus the low-passed plant-model difference, as the derivative operator
      delivers the acceleration it drives; ``"raw"`` the logged input; ``"auto"`` (default) ``"lowpass"`` when
      the PD law differentiates the encoder (``velocity_source`` "difference" or "difference2"), else ``"raw"``.
    * ``"lowpass"``: the paper's off-line LS: a zero-phase Butterworth low-pass at ``lowpass_hz``,
      central differences, ``decimate`` (parallel filtering), ordinary least squares.  The paper applies
      "a low-pass non-causal zero-phase digital filter" and central differences with the settings of its
      ref. [25], which are not available; the values here are the project's: 30 Hz (4th order),
      decimation by 10, 50 samples dropped at each end.  Only the position is filtered before
      differentiation, so the cut-off must lie well above the closed loop's bandwidth (on the servo
      benchmark, noise-free: 10 Hz biases beta by 4.8 %, 30 Hz by 0.04 %).
    * ``"source"``: ordinary least squares on the configured ``[identifier.differentiator]`` (e.g.
      ``kind = "exact"`` on a simulated log).
    """

    lowpass_hz: float | None = 30.0
    order: int = 4
    decimate: int | None = 10
    skip_start: int = 50
    skip_end: int = 50
    input_hold: str = "zoh"
    form: str = "acceleration"
    sigma_dof: str = "n-p"
    derivatives: str = "corrected"
    cutoff_multiple: float = 3.0
    friction_multiple: float = 0.5
    iterations: int = 6
    quantum: float = 0.0
    input: str = "auto"

    def __post_init__(self):
        sec = "identifier.batch-ls"
        if self.input not in CORRECTED_INPUTS:
            raise ConfigError(f"{sec}.input", self.input,
                              "use 'auto' (the low-passed input where the PD law differentiates the encoder), "
                              "'lowpass' (the model's input plus the low-passed plant-model difference) or 'raw' "
                              "(the logged input)")
        if self.derivatives not in BATCH_DERIVATIVES:
            raise ConfigError(f"{sec}.derivatives", self.derivatives,
                              "use 'corrected' (model-corrected instrumental variables), 'lowpass' (zero-phase "
                              "low-pass and central differences, the paper's) or 'source' (the configured "
                              "[identifier.differentiator], e.g. kind = 'exact' on a simulated log)")
        if (isinstance(self.cutoff_multiple, bool) or not isinstance(self.cutoff_multiple, (int, float))
                or not (math.isfinite(self.cutoff_multiple) and self.cutoff_multiple > 0)):
            raise ConfigError(f"{sec}.cutoff_multiple", self.cutoff_multiple,
                              "give a positive multiple of the loop's bandwidth (default 3)")
        if (isinstance(self.friction_multiple, bool) or not isinstance(self.friction_multiple, (int, float))
                or not (math.isfinite(self.friction_multiple) and self.friction_multiple >= 0)):
            raise ConfigError(f"{sec}.friction_multiple", self.friction_multiple,
                              "give a multiple >= 0 of the loop's bandwidth for the friction terms' velocity (default "
                              "0.5; 0 = the model's velocity; equal to cutoff_multiple = the other terms' velocity)")
        q = self.quantum
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not (math.isfinite(q) and q >= 0):
            raise ConfigError(f"{sec}.quantum", q, "give the sensor's quantization step the model's loop is closed "
                                                   "through (>= 0 position units; 0 = an exact position)")
        if isinstance(self.iterations, bool) or not isinstance(self.iterations, int) or self.iterations < 1:
            raise ConfigError(f"{sec}.iterations", self.iterations, "give a whole number of solves >= 1 (default 6)")
        if self.lowpass_hz is not None and (isinstance(self.lowpass_hz, bool) or not isinstance(self.lowpass_hz, (int, float))
                                            or not (math.isfinite(self.lowpass_hz) and self.lowpass_hz > 0)):
            raise ConfigError(f"{sec}.lowpass_hz", self.lowpass_hz, "give a cutoff in Hz > 0 (below half the sample rate)")
        for k, lo in (("order", 1), ("skip_start", 0), ("skip_end", 0)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ConfigError(f"{sec}.{k}", v, f"give a whole number >= {lo}")
        if self.decimate is not None and (isinstance(self.decimate, bool) or not isinstance(self.decimate, int)
                                          or self.decimate < 1):
            raise ConfigError(f"{sec}.decimate", self.decimate, "give a whole decimation factor >= 1")
        if self.input_hold not in INPUT_HOLDS:
            raise ConfigError(f"{sec}.input_hold", self.input_hold, f"use one of {list(INPUT_HOLDS)}")
        if self.form not in ("acceleration", "force"):
            raise ConfigError(f"{sec}.form", self.form, "use 'acceleration' (x'' as the target) or 'force' (IDIM-LS: "
                                                        "gain * u as the target; needs a [physical] section)")
        if self.sigma_dof not in SIGMA_DOFS:
            raise ConfigError(f"{sec}.sigma_dof", self.sigma_dof, f"use one of {list(SIGMA_DOFS)}")

    def kwargs(self) -> dict:
        d = {f: getattr(self, f) for f in ("lowpass_hz", "order", "decimate", "skip_start", "skip_end", "input_hold",
                                           "sigma_dof")}
        if d["decimate"] == 1:
            d["decimate"] = None
        return d
