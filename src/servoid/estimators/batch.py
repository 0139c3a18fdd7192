r"""Off-line batch least squares: the baseline of the paper and the IDIM-LS of the EMPS benchmark.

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

Statistics of the estimate (:func:`least_squares`), with ``N`` rows and ``p``
parameters and residual :math:`r = y - X \hat\theta`:

.. math::

    \hat\sigma^2 = \frac{\lVert r \rVert^2}{N - p}, \qquad
    \operatorname{cov}\hat\theta = \hat\sigma^2 (X^\top X)^{-1}, \qquad
    \sigma_{\hat\theta_i} = \sqrt{\hat\sigma^2 \big[(X^\top X)^{-1}\big]_{ii}},

relative standard deviation :math:`100\,\sigma_{\hat\theta_i} / |\hat\theta_i|` %,
relative error :math:`100 \lVert r \rVert / \lVert y \rVert` % and the 2-norm
condition number of ``X``.  (The published EMPS table uses
:math:`\lVert r\rVert^2/(N-1)`, i.e. MATLAB ``var(r)``; ``sigma_dof="n-1"``.)

:func:`idim_ls_emps` is the benchmark's own form, with the force as target:
:math:`\tau = g_\tau v_{ir} = M \ddot q + F_v \dot q + F_c \operatorname{sign}\dot q + \text{offset}`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ..derivatives.offline import central_difference, decimate_matlab, decimate_indices, zero_phase_lowpass
from ..errors import ConfigError, ServoidError
from ..models.terms import Regressor
from ..validators import positive, whole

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
]

#: Names of the EMPS parameters, symmetric friction: tau = M q'' + Fv q' + Fc sign(q') + offset.
EMPS_PARAMETERS = ("M", "Fv", "Fc", "offset")
#: Names of the EMPS parameters, asymmetric friction (see :func:`idim_ls_emps`).
EMPS_ASYMMETRIC_PARAMETERS = ("M", "Fv+", "Fc+", "Fv-", "Fc-")
#: Accepted values of ``input_hold``.
INPUT_HOLDS = ("zoh", "average", "sample")
#: Accepted values of ``sigma_dof`` (denominator of the residual variance).
SIGMA_DOFS = ("n-p", "n-1", "n")


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _frozen_rows(n: int) -> np.ndarray:
    r = np.arange(n, dtype=np.int64)
    r.flags.writeable = False
    return r


@dataclass(frozen=True)
class BatchResult:
    """Result of an off-line least-squares fit ``y ~ X theta``.

    Arrays are read-only.

    Attributes
    ----------
    theta : numpy.ndarray, shape (p,)
        Least-squares estimate.
    std : numpy.ndarray, shape (p,)
        Standard deviations ``sqrt(sigma2 * [(X^T X)^-1]_ii)``.
    relative_std_percent : numpy.ndarray, shape (p,)
        ``100 * std / |theta|`` (inf where ``theta`` is 0).
    covariance : numpy.ndarray, shape (p, p)
        ``sigma2 * (X^T X)^-1``.
    sigma2 : float
        Residual variance ``||r||^2 / dof``.
    dof : int
        Its denominator (``N - p`` by default).
    condition_number : float
        2-norm condition number of ``X`` (:func:`numpy.linalg.cond`).
    relative_error_percent : float
        ``100 * ||y - X theta|| / ||y||``.
    residual : numpy.ndarray, shape (N,)
        ``y - X theta``.
    samples : int
        Number of rows ``N`` used by the fit.
    names : tuple of str
        One name per parameter (regressor term texts, or the EMPS names).
    regressor_matrix, target : numpy.ndarray
        ``X`` (N, p) and ``y`` (N,) actually fitted (after skipping/decimation).
    rows : numpy.ndarray of int, shape (N,)
        Index in the original record of each row (``arange(N)`` for :func:`least_squares`).
    """

    theta: np.ndarray
    std: np.ndarray
    relative_std_percent: np.ndarray
    covariance: np.ndarray
    sigma2: float
    dof: int
    condition_number: float
    relative_error_percent: float
    residual: np.ndarray
    samples: int
    names: tuple[str, ...]
    regressor_matrix: np.ndarray = field(repr=False)
    target: np.ndarray = field(repr=False)
    rows: np.ndarray = field(repr=False)

    @property
    def params(self) -> dict[str, float]:
        """``{name: estimate}``."""
        return {n: float(v) for n, v in zip(self.names, self.theta)}

    def __getitem__(self, name: str) -> float:
        """The estimate of the parameter called ``name`` (e.g. ``result["M"]``)."""
        try:
            return float(self.theta[self.names.index(name)])
        except ValueError:
            raise ServoidError(f"parameter {name!r} is not in this result; its parameters are {list(self.names)}") from None

    def table(self, digits: int = 4) -> str:
        """A plain-text table: name, estimate, standard deviation, relative standard deviation."""
        w = max([9] + [len(n) for n in self.names])
        lines = [f"{'parameter':<{w}}  {'estimate':>14}  {'std. dev.':>12}  {'rel. std.':>10}"]
        for n, v, s, r in zip(self.names, self.theta, self.std, self.relative_std_percent):
            lines.append(f"{n:<{w}}  {v:>14.{digits}f}  {s:>12.{digits}f}  {r:>9.{digits}f}%")
        lines.append(f"samples {self.samples}, condition number {self.condition_number:.{digits}f}, "
                     f"relative error {self.relative_error_percent:.{digits}f} %")
        return "\n".join(lines)


# --------------------------------------------------------------------------- checks
def _vector(x, name: str, *, min_size: int = 1) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ServoidError(f"{name}: cannot be read as numbers (got {type(x).__name__}); pass a 1-D array") from None
    if arr.ndim != 1:
        raise ServoidError(f"{name}: has shape {arr.shape}; pass a 1-D array with one value per sample")
    if arr.size < min_size:
        raise ServoidError(f"{name}: has {arr.size} samples; need at least {min_size}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ServoidError(f"{name}: sample {bad[0]} is {arr[bad[0]]} (not finite); remove or repair it")
    return arr


def _choice(value, name: str, choices: Sequence[str], meaning: str) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ServoidError(f"{name} = {value!r}: choose one of {', '.join(repr(c) for c in choices)} ({meaning})")
    return value


# --------------------------------------------------------------------------- core LS
def least_squares(X, y, *, names: Sequence[str] | None = None, sigma_dof: str = "n-p") -> BatchResult:
    r"""Ordinary least squares ``min ||y - X theta||`` with the IDIM-LS statistics.

    Parameters
    ----------
    X : array_like, shape (N, p)
        Regressor (observation) matrix, ``N > p``, full column rank.
    y : array_like, shape (N,)
        Target.
    names : sequence of str, optional
        Parameter names (default ``theta0, theta1, ...``).
    sigma_dof : {"n-p", "n-1", "n"}
        Denominator of :math:`\hat\sigma^2 = \lVert r \rVert^2 / \text{dof}`: ``"n-p"``
        (default, unbiased), ``"n-1"`` (MATLAB ``var`` of the residual, which the
        published EMPS table uses), ``"n"`` (maximum likelihood).

    Returns
    -------
    BatchResult

    Raises
    ------
    ServoidError
        When the shapes disagree, values are not finite, ``N <= p`` or ``X`` is
        rank deficient (parameters not identifiable).
    """
    try:
        X = np.asarray(X, dtype=float)
    except (TypeError, ValueError):
        raise ServoidError(f"X: cannot be read as numbers (got {type(X).__name__}); pass an (N, p) array") from None
    if X.ndim != 2 or X.shape[1] == 0:
        raise ServoidError(f"X: has shape {X.shape}; pass a 2-D (samples x parameters) regressor matrix")
    y = _vector(y, "y")
    n, p = X.shape
    if y.size != n:
        raise ServoidError(f"y: has {y.size} samples but X has {n} rows; pass one target value per row of X")
    if not np.all(np.isfinite(X)):
        i, j = np.argwhere(~np.isfinite(X))[0]
        raise ServoidError(f"X: entry ({i}, {j}) is {X[i, j]} (not finite); remove or repair that row")
    if n <= p:
        raise ServoidError(f"X: has {n} rows for {p} parameters; least squares needs more rows than parameters")
    names = tuple(f"theta{i}" for i in range(p)) if names is None else tuple(str(s) for s in names)
    if len(names) != p:
        raise ServoidError(f"names: has {len(names)} entries for {p} columns of X; give one name per column")
    sigma_dof = _choice(sigma_dof, "sigma_dof", SIGMA_DOFS, "denominator of the residual variance")
    dof = {"n-p": n - p, "n-1": n - 1, "n": n}[sigma_dof]

    u_, s, vt = np.linalg.svd(X, full_matrices=False)
    tol = s[0] * max(n, p) * np.finfo(float).eps
    if s[-1] <= tol:
        null = vt[-1]
        k = np.argsort(-np.abs(null))[:3]
        raise ServoidError(
            f"X: its {p} columns are linearly dependent (rank {int(np.sum(s > tol))} < {p}); the parameters "
            f"{', '.join(names[i] for i in k)} cannot be separated: remove a redundant column (for example a "
            "constant next to complementary indicator columns) or use a richer excitation"
        )
    theta = np.linalg.lstsq(X, y, rcond=None)[0]
    r = y - X @ theta
    sigma2 = float(r @ r) / dof
    cov = (vt.T / s**2) @ vt * sigma2           # sigma^2 (X^T X)^-1 from the SVD
    std = np.sqrt(np.diag(cov))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(theta != 0, 100.0 * std / np.abs(theta), np.inf)
    ny = float(np.linalg.norm(y))
    return BatchResult(
        theta=_frozen(theta), std=_frozen(std), relative_std_percent=_frozen(rel), covariance=_frozen(cov),
        sigma2=sigma2, dof=int(dof), condition_number=float(s[0] / s[-1]),
        relative_error_percent=float(100.0 * np.linalg.norm(r) / ny) if ny > 0 else math.inf,
        residual=_frozen(r), samples=int(n), names=names,
        regressor_matrix=_frozen(X), target=_frozen(y), rows=_frozen_rows(n),
    )


# --------------------------------------------------------------------------- shared pipeline
def _select_rows(X: np.ndarray, y: np.ndarray, skip_start: int, skip_end: int, decimate):
    """Drop ``skip_start``/``skip_end`` samples, then MATLAB-decimate every column and the target."""
    n = y.size
    skip_start = whole(skip_start, "skip_start", 0, "give the number of samples to drop at the start (int >= 0)")
    skip_end = whole(skip_end, "skip_end", 0, "give the number of samples to drop at the end (int >= 0)")
    if decimate is not None:
        decimate = whole(decimate, "decimate", 1,
                            "give a whole decimation factor >= 1 (e.g. 10), or None for no decimation")
    keep = n - skip_start - skip_end
    need = 25 if decimate not in (None, 1) else 2
    if keep < need:
        raise ServoidError(
            f"skip_start = {skip_start}, skip_end = {skip_end}: leave {keep} of {n} samples; "
            f"keep at least {need} (drop fewer samples or pass a longer record)"
        )
    rows = np.arange(skip_start, n - skip_end)
    X, y = X[rows], y[rows]
    if decimate not in (None, 1):
        idx = decimate_indices(rows.size, decimate)
        X = decimate_matlab(X, decimate)
        y = decimate_matlab(y, decimate)
        rows = rows[idx]
    return X, y, rows


def _with_rows(res: BatchResult, rows: np.ndarray) -> BatchResult:
    rows = np.array(rows, dtype=np.int64)
    rows.flags.writeable = False
    return replace(res, rows=rows)


def align_held_input(u, hold: str = "zoh") -> np.ndarray:
    r"""Re-align a sampled input with the (nested) central-difference acceleration.

    When ``u_k`` is held constant on ``[t_k, t_{k+1})`` (zero-order hold, as in
    servoid's simulations and most digital controllers), the nested central
    difference :math:`(x_{k+2} - 2x_k + x_{k-2}) / (4h^2)` is the average of
    :math:`\ddot x` with a triangular weight over :math:`[t_k - 2h, t_k + 2h]`; on the
    input this average is exactly

    .. math::

        \bar u_k = \tfrac18 (u_{k-2} + 3 u_{k-1} + 3 u_k + u_{k+1})
        \qquad (\texttt{hold="zoh"}),

    while ``hold="average"`` uses :math:`\bar u_k = \tfrac12 (u_{k-1} + u_k)` (exact for
    the plain second difference :math:`(x_{k+1} - 2x_k + x_{k-1})/h^2`, and of the same
    centre), and ``hold="sample"`` returns ``u`` unchanged (an input sampled from a
    continuous signal, or the benchmark's convention).  Without re-alignment the input
    column leads the acceleration by half a sample, which biases the estimates by about
    ``omega h / 2`` relative (1-3 % on servoid's examples at 1 kHz); ``"zoh"`` removes
    this to about 0.001 %.  Missing neighbours at the two ends are replaced by the
    nearest sample.
    """
    hold = _choice(hold, "input_hold", INPUT_HOLDS,
                   "'zoh': input held between samples, matched to the nested central difference; "
                   "'average': (u[k-1] + u[k]) / 2; 'sample': use the samples as they are")
    u = np.asarray(u, dtype=float)
    if hold == "sample" or u.size < 2:
        return u.copy()
    n = u.size
    k = np.arange(n)
    at = lambda j: u[np.clip(j, 0, n - 1)]  # noqa: E731
    if hold == "average":
        return 0.5 * (at(k - 1) + u)
    return (at(k - 2) + 3.0 * at(k - 1) + 3.0 * u + at(k + 1)) / 8.0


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


# --------------------------------------------------------------------------- EMPS benchmark
def idim_ls_emps(qm, vir, gtau: float, *, sample_time: float = 1e-3, lowpass_hz: float = 100.0,
                 order: int = 4, decimate: int | None = 10, skip_start: int = 49, skip_end: int = 0,
                 friction: str = "symmetric", sigma_dof: str = "n-1") -> BatchResult:
    r"""IDIM-LS of the EMPS benchmark (Janot, Gautier and Brunot 2019), force as the target.

    .. math::

        g_\tau v_{ir} = M \ddot q + F_v \dot q + F_c \operatorname{sign}(\dot q) + \text{offset}

    (``friction="symmetric"``, parameters :data:`EMPS_PARAMETERS`), or with asymmetric
    friction (``friction="asymmetric"``, :data:`EMPS_ASYMMETRIC_PARAMETERS`)

    .. math::

        g_\tau v_{ir} = M \ddot q + F_{v+} \dot q [\dot q > 0] + F_{c+} [\dot q > 0]
                       + F_{v-} \dot q [\dot q < 0] - F_{c-} [\dot q < 0]

    (no offset: it would be the sum of the two indicator columns).  Procedure, with
    the defaults reproducing every printed digit of the published table:

    1. ``q = filtfilt(butter(4, 100 / 500), qm)`` (MATLAB edge handling);
    2. ``q' = D q``, ``q'' = D q'`` (central differences, one-sided at the ends,
       sample time exactly 1 ms -- not the slightly irregular ``t`` of the file);
    3. columns ``[q'', q', sign(q'), 1]`` and target ``gtau * vir``;
    4. drop the first 49 samples (1-based samples 1..49; nothing at the end);
    5. MATLAB ``decimate(., 10)`` of every column and of the target: Chebyshev
       order 8, filtfilt, kept samples aligned to the *end* of the 24792 remaining
       samples (1-based 2, 12, ..., 24792 of them), 2480 rows;
    6. ordinary least squares; standard deviations with
       :math:`\hat\sigma^2 = \lVert r\rVert^2/(N-1)` (``sigma_dof="n-1"``; the usual
       :math:`N - p` gives 0.1085, 1.1467, 0.1013, 0.0444).

    Parameters
    ----------
    qm, vir : array_like, shape (N,)
        Measured motor position (m) and controller output (V).
    gtau : float
        Drive gain (N/V).
    sample_time, lowpass_hz, order, decimate, skip_start, skip_end, sigma_dof
        As in :func:`batch_least_squares`; defaults are the benchmark's.
    friction : {"symmetric", "asymmetric"}

    Returns
    -------
    BatchResult
        Named by :data:`EMPS_PARAMETERS` (``result["M"]``, ...).
    """
    q = _vector(qm, "qm", min_size=3)
    tau_v = _vector(vir, "vir", min_size=3)
    if tau_v.size != q.size:
        raise ServoidError(f"vir: has {tau_v.size} samples but qm has {q.size}; pass records of equal length")
    if isinstance(gtau, np.ndarray) and gtau.size == 1:
        gtau = gtau.item()
    g = positive(gtau, "gtau", "give the drive gain in N/V (> 0), 35.15065 for EMPS")
    h = positive(sample_time, "sample_time", "give the sample time in seconds (> 0), 0.001 for EMPS")
    friction = _choice(friction, "friction", ("symmetric", "asymmetric"),
                       "symmetric: Fv, Fc, offset; asymmetric: Fv+, Fc+, Fv-, Fc-")
    qf = zero_phase_lowpass(q, lowpass_hz, 1.0 / h, order) if lowpass_hz is not None else q
    dq = central_difference(qf, h)
    ddq = central_difference(dq, h)
    if friction == "symmetric":
        X = np.column_stack([ddq, dq, np.sign(dq), np.ones_like(dq)])
        names = EMPS_PARAMETERS
    else:
        pos, neg = (dq > 0).astype(float), (dq < 0).astype(float)
        X = np.column_stack([ddq, dq * pos, pos, dq * neg, -neg])
        names = EMPS_ASYMMETRIC_PARAMETERS
    X, y, rows = _select_rows(X, g * tau_v, skip_start, skip_end, decimate)
    return _with_rows(least_squares(X, y, names=names, sigma_dof=sigma_dof), rows)


def emps_to_paper(M: float, Fv: float, Fc: float, offset: float, *, gtau: float) -> dict[str, float]:
    r"""EMPS physical parameters -> the paper's form ``q'' = -a q' - c2 sign(q') + beta + b u``.

    Dividing :math:`g_\tau u = M\ddot q + F_v \dot q + F_c \operatorname{sign}\dot q + \text{offset}`
    by ``M`` (with ``u = vir``):

    .. math::

        a = F_v / M, \quad b = g_\tau / M, \quad c_2 = F_c / M, \quad \beta = -\text{offset} / M.

    Returns
    -------
    dict
        ``{"a": ..., "b": ..., "c2": ..., "beta": ...}``; with the regressor
        ``["-velocity", "input", "-sign(velocity)", "1"]`` the order is ``a, b, c2, beta``.
    """
    vals = {"M": M, "Fv": Fv, "Fc": Fc, "offset": offset, "gtau": gtau}
    for k, v in vals.items():
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise ServoidError(f"{k} = {v!r}: give a finite number")
    if M <= 0:
        raise ServoidError(f"M = {M!r}: the moving mass must be > 0 (kg)")
    M = float(M)
    return {"a": float(Fv) / M, "b": float(gtau) / M, "c2": float(Fc) / M, "beta": -float(offset) / M}


#: Where the off-line LS takes velocity and acceleration from (``[identifier.batch-ls] derivatives``).
BATCH_DERIVATIVES = ("lowpass", "source")


@dataclass(frozen=True)
class BatchLSConfig:
    """``[identifier.batch-ls]``: preprocessing of the off-line LS baseline.

    The paper applies "a low-pass non-causal zero-phase digital filter" and central
    differences with the settings of its ref. [25], which are not available; the
    defaults here are the project's: 30 Hz Butterworth (4th order), decimation by 10,
    50 samples dropped at each end (filter edge effects).  Only the position is filtered
    before differentiation, so the cut-off must lie well above the closed loop's bandwidth
    (on the servo benchmark, noise-free: 10 Hz biases beta by 4.8 %, 30 Hz by 0.04 %).
    """

    lowpass_hz: float | None = 30.0
    order: int = 4
    decimate: int | None = 10
    skip_start: int = 50
    skip_end: int = 50
    input_hold: str = "zoh"
    form: str = "acceleration"
    sigma_dof: str = "n-p"
    derivatives: str = "lowpass"

    def __post_init__(self):
        sec = "identifier.batch-ls"
        if self.derivatives not in BATCH_DERIVATIVES:
            raise ConfigError(f"{sec}.derivatives", self.derivatives,
                              "use 'lowpass' (zero-phase low-pass and central differences) or 'source' (the "
                              "configured [identifier.differentiator], e.g. kind = 'exact' on a simulated log)")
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


def inverse_dynamics_least_squares(position, input, sample_time: float, regressor: Regressor, *, gain: float,
                                   input_term: int, names=None, lowpass_hz: float | None = None, order: int = 4,
                                   decimate: int | None = None, skip_start: int = 0, skip_end: int = 0,
                                   input_hold: str = "sample", sigma_dof: str = "n-p") -> BatchResult:
    r"""IDIM-LS: force as the target, ``gain u = M x'' + sum_i P_i psi_i(x_f, v)``.

    ``psi_i`` are the non-input terms with their coefficients stripped, so the unknowns are
    the physical parameters ``(M, P_i)`` (see :mod:`servoid.models.physical`).  The
    preprocessing is that of :func:`batch_least_squares`; with the EMPS benchmark's
    settings (100 Hz, order 4, ``skip_start = 49``, ``decimate = 10``, ``sigma_dof = "n-1"``)
    it is exactly :func:`idim_ls_emps`.
    """
    x = _vector(position, "position", min_size=3)
    u = _vector(input, "input", min_size=3)
    if u.size != x.size:
        raise ServoidError(f"input: has {u.size} samples but position has {x.size}; pass records of equal length")
    h = positive(sample_time, "sample_time", "give the sample time in seconds (> 0)")
    xf = zero_phase_lowpass(x, lowpass_hz, 1.0 / h, order) if lowpass_hz is not None else x
    v = central_difference(xf, h)
    acc = central_difference(v, h)
    ub = align_held_input(u, input_hold)
    bare = Regressor(tuple(replace(t, coef=1.0) for i, t in enumerate(regressor.terms) if i != input_term))
    X = np.column_stack([acc, bare(xf, v, ub)]) if bare.size else acc[:, None]
    X, y, rows = _select_rows(X, gain * ub, skip_start, skip_end, decimate)
    return _with_rows(least_squares(X, y, names=names, sigma_dof=sigma_dof), rows)
