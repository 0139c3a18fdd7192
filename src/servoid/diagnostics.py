"""Convergence diagnostics of the paper's Theorem 2, for any on-line run.

* **lambda-PE** (27): the regressor must excite every parameter over every window of
  length ``delta1``.  :func:`excitation` computes, over consecutive windows, the
  smallest eigenvalue of the forgetting-weighted Gram matrix
  ``G = int lambda^((t - tau)/T) phi phi^T d tau``, normalised by the whole run's
  per-parameter power (``G_ij / sqrt(m_i m_j)``, ``m_i`` the mean of ``phi_i^2``), so the
  test is scale-free: 1 means orthogonal, equally strong columns, 0 a direction
  never excited.  A run passes when every window's normalised ``lambda_min`` exceeds
  ``threshold``; the eigenvector of the worst window names the weak parameters.
* ``lambda_min(P^-1)``, its condition number and ``lambda_min(R)`` (46) are recorded
  per sample by ``run(..., diagnostics=True)``.
* :func:`lyapunov_margin`: ``s1 = lambda_min(Q) - 1.5 beta1 beta2`` (46) with ``P1``
  from the Lyapunov equation (36) ``(A^T P1 + P1 A) / 2 = -Q``,
  ``A = [[0, 1], [-b k1, -(a + b k2)]]``, ``beta1 = max(|p12|, |p22|)`` (41) and
  ``beta2 = max_i L_i |c_i|`` (42) over the nonlinear terms (``L_i`` their Lipschitz
  constants).  The project's choice: ``Q = I``, ``alpha1 = alpha2 = 1`` (the paper
  does not print them).
* :func:`omega1`: ``|theta_tilde^T phi2|`` against
  ``S(t) = 4 (alpha1 beta1 + mu3 beta2 + alpha2 beta3)(|eps1| + |eps2|) / alpha2`` (62),
  ``beta3 = max(mu3 b k1 - mu1, mu3 (a + b k2) - mu2)`` (45), when the truth is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .diagnostic_kernels import scale_moments, window_grams

from .models.terms import CONSTANT, FUNCTIONS, Regressor

__all__ = ["Excitation", "excitation", "LyapunovMargin", "lyapunov_margin", "omega1", "lipschitz_constant"]

#: Normalised lambda_min below which a window counts as not persistently exciting.
PE_THRESHOLD = 1e-3


@dataclass(frozen=True)
class Excitation:
    """Result of :func:`excitation`.

    Attributes
    ----------
    window_min : normalised lambda_min of each window's Gram matrix.
    worst : the smallest of them.
    passed : ``worst > threshold``.
    weak : parameter names dominating the worst window's weakest direction.
    scale_cos : with the estimates given, ``|cos|`` of the angle between that direction and the parameters'
        common scale (``theta`` itself, in the normalised coordinates), NaN without them.
    rho : with the estimates given, ``rms(theta . phi) / max_i rms(theta_i phi_i)`` over the active rows: the
        modelled acceleration against its largest term, NaN without them.
    span : ``(start, end)`` of the worst window, seconds from the record's first sample (NaN when unknown).
    record_min, record_weak : the whole record's normalised lambda_min, and the parameters that dominate its
        weakest direction (with the estimates given, of the information relative to their values, ``theta_i^2 m_i``
        times the normalised one): a window of standstill identifies nothing of the friction while the record may,
        and the parameters the record as a whole identifies worst can be others.
    """

    window_min: np.ndarray
    worst: float
    threshold: float
    passed: bool
    weak: tuple
    scale_cos: float = math.nan
    rho: float = math.nan
    span: tuple = (math.nan, math.nan)
    record_min: float = math.nan
    record_weak: tuple = ()
    excluded: int = 0

    def message(self) -> str:
        if self.passed:
            return f"lambda-PE test (27) passed: normalised lambda_min >= {self.worst:.3g} in every window"
        if self.excluded and not len(self.window_min):
            return (f"excitation not evaluated: the regressor of all {self.excluded} updates left the finite numbers "
                    f"(NaN, infinite, or beyond {FINITE_REGRESSOR:g} in magnitude: the estimates or the velocity they "
                    "read diverged)")
        where = (f" in the window from {self.span[0]:.4g} to {self.span[1]:.4g} s" if all(map(math.isfinite, self.span))
                 and len(self.window_min) > 1 else "")
        text = (f"excitation too poor: normalised lambda_min of the information matrix falls to {self.worst:.2e} "
                f"(threshold {self.threshold:g}){where}; there the data do not identify {', '.join(self.weak)}.")
        if len(self.window_min) > 1 and self.record_weak and math.isfinite(self.record_min):
            text += (f" Over the whole record (normalised lambda_min {self.record_min:.2e}) the least identified, "
                     f"relative to {'its value' if len(self.record_weak) == 1 else 'their values'}, "
                     f"{'is' if len(self.record_weak) == 1 else 'are'} {', '.join(self.record_weak)}.")
        if self.scale_cos >= SCALE_COS and self.rho < SCALE_RHO:
            # x'' = theta . phi: the direction theta itself carries the information sum (theta . phi)^2 = sum x''^2
            text += (f" The weakest direction is the common scale of every parameter (|cos| {self.scale_cos:.2f} "
                     f"with the estimates), i.e. the inertia: in the fitted regression the acceleration is {100 * self.rho:.3g} "
                     "% of the model's largest term, so a relative error of the acceleration becomes the same error in "
                     "every parameter. Drive the loop faster (reference frequencies nearer its bandwidth, or a faster loop), "
                     "or compare with the batch LS, whose instruments are least sensitive to it")
            return text
        return text + (" Use a richer reference (more sines, as in the paper's x_d3, x_d4) or fix those "
                       "parameters")


#: The weakest direction counts as the parameters' common scale beyond this ``|cos|`` (:func:`excitation`), where
#: the modelled acceleration is below this share of its largest term (a near-cancellation of forces).
SCALE_COS = 0.9
SCALE_RHO = 0.2


def excitation(phi: np.ndarray, active: np.ndarray, sample_time: float, names, *, window: float = 5.0,
               lam: float = 1.0, T: float = 1.0, threshold: float = PE_THRESHOLD, theta=None) -> Excitation:
    """The lambda-PE test (27) over consecutive windows of ``window`` seconds of the active samples.

    With the estimates ``theta``, the result also says whether the weakest direction is the parameters' common
    scale (``Excitation.scale_cos``, ``rho``; ``docs/zoo.md``: plants whose acceleration is a small difference of
    large forces)."""
    phi = np.ascontiguousarray(phi, dtype=float)
    active = np.ascontiguousarray(active, dtype=bool)
    if phi.ndim != 2 or active.shape != (phi.shape[0],):
        raise ValueError(f"excitation: phi has shape {phi.shape} and active {active.shape}; give (n, p) and (n,)")
    p = phi.shape[1]
    L = max(int(round(window / sample_time)), p)
    # rows that left the finite numbers (a diverged estimate, or an observer's velocity through v^3: 4e158 on a
    # user's plant, whose squares overflowed the Gram matrices and stopped eigh with a LinAlgError) carry nothing
    usable = np.all(np.abs(phi) < FINITE_REGRESSOR, axis=1)
    excluded = int(np.count_nonzero(active & ~usable))
    if excluded:
        active = active & usable
    # the windows' normalised Gram matrices in one compiled pass over the record (no copy of it)
    grams = window_grams(phi, active, L, float(lam ** (sample_time / T)))
    if grams.shape[0] == 0:
        if excluded and not active.any():
            return Excitation(np.array([]), math.nan, threshold, False, tuple(names), excluded=excluded)
        return Excitation(np.array([0.0]), 0.0, threshold, False, tuple(names), excluded=excluded)
    mins, worst_vec = [], None
    for G in grams:
        ev, vec = np.linalg.eigh(G)
        # a Gram matrix is positive semi-definite: a negative eigenvalue is eigh's rounding (-9.9e-16 was printed
        # for a window of one update), 0 to the test
        mins.append(max(float(ev[0]), 0.0))
        if mins[-1] <= min(mins):
            worst_vec = vec[:, 0]
    mins = np.array(mins)
    worst = float(mins.min())
    weak = _dominant(names, worst_vec)
    span = _window_span(active, L, int(np.argmin(mins)), sample_time) if grams.shape[0] > 1 else (math.nan, math.nan)
    G, m_rec = record_gram(phi, active)
    ev, vec = np.linalg.eigh(G)
    record_min, record_weak = max(float(ev[0]), 0.0), _dominant(names, vec[:, 0])
    scale_cos = rho = math.nan
    th = None if theta is None else np.asarray(theta, dtype=float)
    if th is not None and th.shape == (p,) and np.all(np.isfinite(th)):
        with np.errstate(over="ignore"):            # the kernel's numpy twin warns where its sum overflows
            m, q = scale_moments(phi, active, th)
        # theta . phi = sum_i theta_i sqrt(m_i) z_i: the common scale in the Gram's coordinates z = phi / sqrt(m)
        u = th * np.sqrt(m)
        with np.errstate(over="ignore"):
            nu = float(np.linalg.norm(u))           # inf (no scale) for estimates near the float limit
        if nu > 0 and math.isfinite(nu):
            scale_cos = float(abs(u @ worst_vec) / nu)
            # rms(theta . phi) against the largest rms(theta_i phi_i) = |u_i|
            rho = float(math.sqrt(q) / np.max(np.abs(u)))
        # relative to the values: the information about ln|theta_i| is theta_i^2 m_i times the normalised one, so a
        # small term (an offset beside a large input term) is the worst identified though its regressor is exciting
        d = th * np.sqrt(m_rec)
        if np.all(np.isfinite(d)) and np.any(d != 0):
            with np.errstate(over="ignore", invalid="ignore"):
                W = G * np.outer(d, d)
            if not np.all(np.isfinite(W)):
                # estimates of 1e200 (identifier.proposed.mu3 = 1e-300) overflowed the product and stopped eigh in a
                # LinAlgError; the eigenvectors do not depend on the scale of d
                d = d / np.max(np.abs(d))
                W = G * np.outer(d, d)
            record_weak = _dominant(names, np.linalg.eigh(W)[1][:, 0])
    return Excitation(mins, worst, threshold, worst > threshold, weak, scale_cos, rho, span, record_min, record_weak,
                      excluded)


#: A regressor row with a component beyond this is left out of :func:`excitation` (its squares would overflow).
FINITE_REGRESSOR = 1e150


def _dominant(names, vec) -> tuple:
    """The parameters that dominate a weakest direction: components of at least 0.4, else the largest."""
    return tuple(nm for nm, c in zip(names, vec) if abs(c) >= 0.4) or (names[int(np.argmax(np.abs(vec)))],)


def _window_span(active, L: int, j: int, sample_time: float) -> tuple:
    """Seconds from the record's first sample to the first and the last active row of window ``j``."""
    rows = np.flatnonzero(active)
    first, last = rows[min(j * L, rows.size - 1)], rows[min((j + 1) * L, rows.size) - 1]
    return float(first * sample_time), float(last * sample_time)


def record_gram(phi: np.ndarray, active: np.ndarray, chunk: int = 1 << 16) -> tuple[np.ndarray, np.ndarray]:
    """The whole record's normalised Gram matrix ``mean_k z_k z_k^T`` over the active rows, ``z = phi / sqrt(m)``
    as in :func:`servoid.diagnostic_kernels.window_grams` (no forgetting), and ``m`` (the mean of each ``phi_i^2``),
    in chunks (no copy of a long record)."""
    p = phi.shape[1]
    G = np.zeros((p, p))
    n = 0
    for s in range(0, phi.shape[0], chunk):
        rows = phi[s:s + chunk][active[s:s + chunk]]
        G += rows.T @ rows
        n += rows.shape[0]
    if n == 0:
        return G, np.zeros(p)
    m = np.diag(G) / n
    scale = np.where(m > 0, 1.0 / np.sqrt(np.where(m > 0, m, 1.0)), 0.0)
    return (G / n) * np.outer(scale, scale), m


def lipschitz_constant(term, position_range: float = 1.0) -> float:
    """Lipschitz constant of a nonlinear term's function (``inf`` for ``sign``).

    Powers ``x^n`` are only locally Lipschitz: ``n max|x|^(n-1)`` over ``|x| <= position_range``; so is a product
    ``x^k f(s x)``: ``k R^(k-1) sup|f| + R^k sup|f'|`` over ``|x| <= R``.
    """
    if term.signal == CONSTANT:
        return 0.0
    if term.func == 0:
        return 0.0 if term.power == 1 else term.power * position_range ** (term.power - 1)
    name = FUNCTIONS[term.func - 1]
    k, R, s = term.power - 1, position_range, abs(term.scale)
    if k == 0:
        return math.inf if name == "sign" else s
    # sup |f| and sup |f'| over |x| <= R (sign: no slope off 0, and x^k sign(x) has none at 0 for k >= 1)
    top = {"abs": s * R, "atan": math.pi / 2}.get(name, 1.0)
    slope = 0.0 if name == "sign" else s
    return k * R ** (k - 1) * top + R ** k * slope


@dataclass(frozen=True)
class LyapunovMargin:
    """``P1`` of (36), ``beta1`` (41), ``beta2`` (42), ``beta3`` (45) and ``s1`` (46)."""

    P1: np.ndarray
    beta1: float
    beta2: float
    beta3: float
    s1: float


def lyapunov_margin(regressor: Regressor, theta, *, kp: float, kd: float, mu, signal_range: float = 1.0,
                    input_term: int | None = None, damping_term: int | None = None, Q=None) -> LyapunovMargin:
    """Theorem 2's ``s1`` for the plant ``theta`` (true or estimated) under the PD gains.

    ``a`` is the coefficient of the linear ``-velocity`` term and ``b`` that of ``input``
    (found in the regressor unless given).  Linear position terms are part of the linear
    error dynamics; only the remaining terms enter ``beta2``.
    """
    import scipy.linalg
    theta = np.asarray(theta, dtype=float)
    terms = regressor.terms
    if input_term is None:
        input_term = next((i for i, t in enumerate(terms) if t.signal == 2 and t.func == 0 and t.power == 1), None)
    if damping_term is None:
        damping_term = next((i for i, t in enumerate(terms) if t.signal == 1 and t.func == 0 and t.power == 1), None)
    b = theta[input_term] * terms[input_term].coef if input_term is not None else 0.0
    a = -theta[damping_term] * terms[damping_term].coef if damping_term is not None else 0.0
    k = sum(-theta[i] * t.coef for i, t in enumerate(terms) if t.signal == 0 and t.func == 0 and t.power == 1)
    A = np.array([[0.0, 1.0], [-(b * kp + k), -(a + b * kd)]])
    Q = np.eye(2) if Q is None else np.asarray(Q, dtype=float)
    # (36): (A^T P1 + P1 A) / 2 = -Q  <=>  A^T P1 + P1 A = -2 Q
    P1 = scipy.linalg.solve_continuous_lyapunov(A.T, -2.0 * Q)
    beta1 = max(abs(P1[0, 1]), abs(P1[1, 1]))
    lin = {input_term, damping_term} | {i for i, t in enumerate(terms) if t.signal == 0 and t.func == 0 and t.power == 1}
    beta2 = max([lipschitz_constant(t, signal_range) * abs(theta[i] * t.coef)
                 for i, t in enumerate(terms) if i not in lin and t.signal != CONSTANT] or [0.0])
    mu1, mu2, mu3 = mu
    beta3 = max(mu3 * b * kp - mu1, mu3 * (a + b * kd) - mu2)
    s1 = float(np.linalg.eigvalsh(Q)[0] - 1.5 * beta1 * beta2)
    return LyapunovMargin(P1, beta1, beta2, beta3, s1)


def omega1(history, truth, margin: LyapunovMargin, mu3: float, *, alpha1: float = 1.0, alpha2: float = 1.0):
    """``(|theta_tilde^T phi2|, S(t))`` per sample (62); NaN where the identifier was inactive."""
    phi = history.extras["phi"]
    tt = np.asarray(truth, dtype=float) - history.theta
    lhs = np.abs(np.einsum("ij,ij->i", tt, phi))
    e = np.abs(history.extras["eps1"]) + np.abs(history.extras["eps2"])
    S = 4.0 * (alpha1 * margin.beta1 + mu3 * margin.beta2 + alpha2 * margin.beta3) * e / alpha2
    return lhs, S
