r"""Inverse-dynamics least squares (IDIM-LS): the force as the target.

:func:`idim_ls_emps` is the EMPS benchmark's own form,
:math:`\tau = g_\tau v_{ir} = M \ddot q + F_v \dot q + F_c \operatorname{sign}\dot q + \text{offset}`;
:func:`inverse_dynamics_least_squares` the same for any configured model with a drive gain
(``[identifier.batch-ls] form = "force"``); :func:`emps_to_paper` maps the EMPS physical
parameters to the paper's form.  The preprocessing is that of
:func:`~servoid.estimators.batch.batch_least_squares` (:mod:`.lsq`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import replace

import numpy as np

from ..derivatives.offline import central_difference, zero_phase_lowpass
from ..errors import ServoidError
from ..models.terms import Regressor
from ..validators import positive
from .lsq import BatchResult, _choice, _select_rows, _vector, _with_rows, align_held_input, least_squares

__all__ = ["idim_ls_emps", "emps_to_paper", "inverse_dynamics_least_squares", "EMPS_PARAMETERS",
           "EMPS_ASYMMETRIC_PARAMETERS"]

#: Names of the EMPS parameters, symmetric friction: tau = M q'' + Fv q' + Fc sign(q') + offset.
EMPS_PARAMETERS = ("M", "Fv", "Fc", "offset")
#: Names of the EMPS parameters, asymmetric friction (see :func:`idim_ls_emps`).
EMPS_ASYMMETRIC_PARAMETERS = ("M", "Fv+", "Fc+", "Fv-", "Fc-")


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
