r"""Ordinary least squares with its statistics, and the row handling every off-line fit shares.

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
Used by :mod:`.batch` (``x'' = theta . phi``) and :mod:`.idim` (force as the target).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ..derivatives.offline import decimate_indices, decimate_matlab
from ..errors import ServoidError
from ..validators import whole

__all__ = ["BatchResult", "least_squares", "align_held_input", "INPUT_HOLDS", "SIGMA_DOFS"]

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
    instruments : numpy.ndarray or None, shape (N, p)
        The instruments ``Z`` of an instrumental-variable fit (``theta = (Z^T X)^-1 Z^T y``), None for least
        squares.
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
    instruments: np.ndarray | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        # a notebook's echo (idim_ls_emps(...), docs/batch-ls.md): the estimates and what to read next, not the
        # covariance's and the residual's arrays
        est = ", ".join(f"{n}={float(v):.6g} (std {float(s):.3g})" for n, v, s in zip(self.names, self.theta, self.std))
        return (f"<BatchResult: {est}; {self.samples} rows, condition number {self.condition_number:.4g}, relative "
                f"error {self.relative_error_percent:.4g} %; .table() shows it all>")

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
    eps = max(n, p) * np.finfo(float).eps
    if s[-1] > s[0] * eps:
        theta = np.linalg.lstsq(X, y, rcond=None)[0]
        cov_unit = (vt.T / s**2) @ vt           # (X^T X)^-1 from the SVD
    else:
        # columns of very different sizes (positions in nm next to a constant) look dependent to the raw SVD:
        # decide on X with unit-norm columns, D, and solve there, theta = D lstsq(X D), (X^T X)^-1 = D (.)^-1 D
        norms = np.sqrt(np.sum(X * X, axis=0))
        d = 1.0 / np.where(norms > 0, norms, 1.0)
        _, se, vte = np.linalg.svd(X * d, full_matrices=False)
        tol = se[0] * eps
        if se[-1] <= tol:
            null = vte[-1]
            k = np.argsort(-np.abs(null))[:3]
            raise ServoidError(
                f"X: its {p} columns are linearly dependent (rank {int(np.sum(se > tol))} < {p}); the parameters "
                f"{', '.join(names[i] for i in k)} cannot be separated: remove a redundant column (for example a "
                "constant next to complementary indicator columns) or use a richer excitation"
            )
        theta = d * np.linalg.lstsq(X * d, y, rcond=None)[0]
        cov_unit = d[:, None] * ((vte.T / se**2) @ vte) * d[None, :]
    r = y - X @ theta
    sigma2 = float(r @ r) / dof
    cov = cov_unit * sigma2                     # sigma^2 (X^T X)^-1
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
            f"the record has {n} samples: skip_start = {skip_start} and skip_end = {skip_end} "
            f"([identifier.batch-ls]) leave {max(keep, 0)}; keep at least {need} (drop fewer samples or pass a "
            "longer record)"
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
