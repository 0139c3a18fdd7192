"""Accuracy and convergence metrics of estimate trajectories."""

from __future__ import annotations

import numpy as np

__all__ = ["rms_error", "time_to_band", "final_error_percent"]


def rms_error(theta_history: np.ndarray, truth) -> np.ndarray:
    """(60): ``sqrt(mean_k (theta_i - theta_hat_i(k))^2)`` per parameter, over the whole run."""
    d = np.asarray(truth, dtype=float) - np.asarray(theta_history, dtype=float)
    return np.sqrt(np.mean(d * d, axis=0))


def time_to_band(t: np.ndarray, theta_history: np.ndarray, truth, band: float = 0.02) -> np.ndarray:
    """First time after which every later estimate stays within ``band`` (relative) of the truth.

    ``nan`` when the estimate is outside the band at the end of the run.
    """
    truth = np.asarray(truth, dtype=float)
    inside = np.abs(np.asarray(theta_history) - truth) <= band * np.abs(truth)
    out = np.full(truth.shape, np.nan)
    for i in range(truth.size):
        col = inside[:, i]
        if not col[-1]:
            continue
        bad = np.flatnonzero(~col)
        out[i] = t[0] if bad.size == 0 else t[min(bad[-1] + 1, t.size - 1)]
    return out


def final_error_percent(theta, truth) -> np.ndarray:
    truth = np.asarray(truth, dtype=float)
    return 100.0 * (np.asarray(theta, dtype=float) - truth) / truth
