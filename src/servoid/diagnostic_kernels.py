r"""Compiled kernels of the lambda-PE test (27): the normalised, forgetting-weighted Gram matrices of a record's
consecutive windows, and the moments that say whether its weakest direction is the parameters' common scale, each
in one pass without a copy of the record.

Plain functions of arrays and scalars, compiled lazily by numba (``cache=True``); their numpy twins are in
``tests/test_diagnostics.py``.  :func:`servoid.diagnostics.excitation` takes each window's eigen-decomposition.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit

__all__ = ["window_grams", "scale_moments"]


@njit(cache=True)
def window_grams(phi, active, window, decay):
    r"""The normalised Gram matrix of every window of ``window`` consecutive active rows of ``phi``.

    With :math:`z_k = \phi_k / \sqrt{m}` (:math:`m_i` the mean of :math:`\phi_i^2` over the active rows) and,
    in a window of rows :math:`k = 1 \dots L` (oldest first), weights :math:`w_k = d^{L - k}`,

    .. math::

        G = \frac{\sum_k w_k z_k z_k^T}{\sum_k w_k}

    (27), for the windows that start at active rows ``0, L, 2 L, ...`` and hold ``L`` of them (a single
    window of all of them when there are fewer than ``L``).

    Parameters
    ----------
    phi : (n, p) array
        The regressor, one row per sample.
    active : (n,) bool array
        The rows the test reads.
    window : int
        ``L``, rows per window.
    decay : float
        ``d``, the forgetting per row (1: none).

    Returns
    -------
    (w, p, p) array
        One matrix per window; ``(0, p, p)`` when no row is active.
    """
    n, p = phi.shape
    count = 0
    m = np.zeros(p)
    for k in range(n):
        if active[k]:
            count += 1
            for i in range(p):
                # m_i = mean of phi_i^2 over the active rows
                m[i] += phi[k, i] * phi[k, i]
    if count == 0:
        return np.zeros((0, p, p))
    scale = np.empty(p)
    for i in range(p):
        scale[i] = 1.0 / np.sqrt(m[i] / count) if m[i] > 0.0 else 0.0
    nw = max((count - window) // window + 1, 1)
    out = np.zeros((nw, p, p))
    wsum = np.zeros(nw)
    z = np.empty(p)
    seen = 0
    for k in range(n):
        if not active[k]:
            continue
        j = seen // window
        seen += 1
        if j >= nw:
            break
        # a window's rows, oldest first: G <- d G + z z^T, the weights' sum likewise
        G = out[j]
        for i in range(p):
            z[i] = phi[k, i] * scale[i]
        for i in range(p):
            for q in range(p):
                G[i, q] = decay * G[i, q] + z[i] * z[q]
        # the sum of the weights likewise (the closed form (1 - d^L) / (1 - d) loses digits as d nears 1)
        wsum[j] = decay * wsum[j] + 1.0
    # every window divided by the sum of its weights
    for j in range(nw):
        for i in range(p):
            for q in range(p):
                out[j, i, q] /= wsum[j]
    return out


@njit(cache=True)
def scale_moments(phi, active, theta):
    r"""``(m, q)`` over the active rows of ``phi``: :math:`m_i` the mean of :math:`\phi_i^2` (the Gram's
    normalisation, as :func:`window_grams`) and :math:`q` the mean of :math:`(\theta \cdot \phi)^2`, the
    modelled acceleration's mean square; zeros when no row is active."""
    n, p = phi.shape
    m = np.zeros(p)
    q = 0.0
    count = 0
    for k in range(n):
        if active[k]:
            count += 1
            s = 0.0
            for i in range(p):
                v = phi[k, i]
                # m_i, and theta . phi of this row
                m[i] += v * v
                s += theta[i] * v
            q += s * s
    if count > 0:
        for i in range(p):
            m[i] /= count
        q /= count
    return m, q
