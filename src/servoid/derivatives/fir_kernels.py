r"""Compiled per-sample kernels of the FIR (Jacobi) and dirty-derivative differentiators.

Plain functions of arrays and scalars, compiled lazily by numba (``cache=True``);
with ``NUMBA_DISABLE_JIT=1`` they run as ordinary Python. See
:mod:`servoid.derivatives.jacobi` and :mod:`servoid.derivatives.simple` for the
derivations; the numpy twins the tests compare against are in
``tests/test_differentiators.py``.

Both kernels work in *sample units* (time counted in samples, ``dt = 1``); the
callers rescale velocities by ``1/dt`` and accelerations by ``1/dt**2``.
"""

from __future__ import annotations

import math

from .._jit import njit

__all__ = ["fir_step", "fir_run", "fir_contiguous_step", "dirty_step"]


@njit(cache=True, inline="always")
def fir_step(buf, state, x, coef_v, coef_a):
    r"""One sample of a pair of causal FIR filters sharing a ring buffer.

    .. math::

        \hat v_k = \sum_{j=0}^{L-1} c^{(1)}_j\,(x_{k-j} - x_k), \qquad
        \hat a_k = \sum_{j=0}^{L-1} c^{(2)}_j\,(x_{k-j} - x_k).

    Because the weights of a differentiator annihilate constants
    (:math:`\sum_j c_j = 0`), subtracting the newest sample changes nothing
    mathematically, but it removes the cancellation of a large position offset
    and makes a constant input give exactly zero.

    Parameters
    ----------
    buf : ndarray, shape (L,)
        Ring buffer of the last ``L`` samples, updated in place.
    state : ndarray of int64, shape (2,)
        ``state[0]``: slot of ``buf`` the next sample is written to;
        ``state[1]``: number of samples seen since the reset. Updated in place.
    x : float
        Newest sample :math:`x_k`.
    coef_v, coef_a : ndarray, shape (L,)
        Weights :math:`c^{(1)}_j`, :math:`c^{(2)}_j` of sample :math:`x_{k-j}`
        (``j = 0`` is the newest), in sample units.

    Returns
    -------
    v, a : float
        The two filter outputs, ``nan`` until ``L`` samples have been seen.
    """
    n_taps = buf.shape[0]
    pos = state[0]
    buf[pos] = x
    state[0] = pos + 1 if pos + 1 < n_taps else 0
    state[1] += 1
    if state[1] < n_taps:
        return math.nan, math.nan
    sv = 0.0
    sa = 0.0
    idx = pos
    for j in range(n_taps):
        # x_{k-j} - x_k  (the weights annihilate constants)
        d = buf[idx] - x
        # v_k = sum_j c1_j (x_{k-j} - x_k)
        sv += coef_v[j] * d
        # a_k = sum_j c2_j (x_{k-j} - x_k)
        sa += coef_a[j] * d
        idx = idx - 1 if idx > 0 else n_taps - 1
    return sv, sa


@njit(cache=True, inline="always")
def fir_contiguous_step(ring, state, x, rev_v, rev_a):
    r""":func:`fir_step` on a doubled ring with the taps reversed: the same two outputs, summed from the oldest
    sample to the newest in two interleaved partial sums each.

    Each sample is written twice, at ``pos`` and ``pos + L``, so the window of the last ``L`` samples is the
    contiguous slice ``ring[pos + 1 : pos + 1 + L]`` (oldest first), and ``rev_v[m] = c^{(1)}_{L-1-m}`` (likewise
    ``rev_a``) runs along it.  Two partial sums per output halve the chain of dependent additions that bounds
    :func:`fir_step` (401 taps: 0.30 against 0.44 us per call in a back-to-back micro-benchmark); the sums
    differ from :func:`fir_step`'s in the last bits only (another order of the same products).

    Parameters
    ----------
    ring : ndarray, shape (2 L,)
        The doubled ring buffer, updated in place.
    state : ndarray of int64, shape (2,)
        ``state[0]``: the slot the next sample is written to (``0 .. L-1``); ``state[1]``: samples seen since
        the reset.  Updated in place.
    x : float
        Newest sample :math:`x_k`.
    rev_v, rev_a : ndarray, shape (L,)
        The weights in reverse order (oldest sample first), in sample units.

    Returns
    -------
    v, a : float
        :math:`\sum_j c_j (x_{k-j} - x_k)` for each set of weights, ``nan`` until ``L`` samples have been seen.
    """
    n_taps = rev_v.shape[0]
    pos = state[0]
    ring[pos] = x
    ring[pos + n_taps] = x
    state[0] = pos + 1 if pos + 1 < n_taps else 0
    state[1] += 1
    if state[1] < n_taps:
        return math.nan, math.nan
    base = pos + 1
    sv0 = 0.0
    sv1 = 0.0
    sa0 = 0.0
    sa1 = 0.0
    m = 0
    while m + 1 < n_taps:
        # x_{k-j} - x_k for j = L-1-m and L-2-m (the weights annihilate constants)
        d0 = ring[base + m] - x
        d1 = ring[base + m + 1] - x
        # v_k = sum_j c1_j (x_{k-j} - x_k), a_k likewise, in two partial sums each
        sv0 += rev_v[m] * d0
        sa0 += rev_a[m] * d0
        sv1 += rev_v[m + 1] * d1
        sa1 += rev_a[m + 1] * d1
        m += 2
    if m < n_taps:
        d0 = ring[base + m] - x
        sv0 += rev_v[m] * d0
        sa0 += rev_a[m] * d0
    return sv0 + sv1, sa0 + sa1


@njit(cache=True)
def fir_run(buf, state, x, coef_v, coef_a, inv_dt, inv_dt2, velocity, acceleration):
    """A whole record through :func:`fir_step` (every sample finite: the caller checks), scaled by
    ``inv_dt, inv_dt2`` into ``velocity, acceleration``: exactly the loop of ``JacobiDifferentiator.update``."""
    for k in range(x.shape[0]):
        # the FIR taps on sample k
        v, a = fir_step(buf, state, x[k], coef_v, coef_a)
        velocity[k] = v * inv_dt
        acceleration[k] = a * inv_dt2


@njit(cache=True, inline="always")
def dirty_step(state, x, pole, gain):
    r"""One sample of the Tustin-discretised dirty derivative, velocity and acceleration.

    .. math::

        v_k = c\,v_{k-1} + g\,(x_k - x_{k-1}), \qquad
        a_k = c\,a_{k-1} + g\,(v_k - v_{k-1}),

    with :math:`c = (2\tau - 1)/(2\tau + 1)` and :math:`g = 2/(2\tau + 1)`
    (:math:`\tau` in samples): the bilinear transform of
    :math:`s/(\tau s + 1)` applied twice.

    Parameters
    ----------
    state : ndarray, shape (4,)
        ``[x_{k-1}, v_{k-1}, a_{k-1}, started]``, updated in place;
        ``started == 0`` means no sample seen since the reset.
    x : float
        Newest sample :math:`x_k`.
    pole, gain : float
        :math:`c` and :math:`g`.

    Returns
    -------
    v, a : float
        Per sample and per sample squared; ``nan`` at the first sample, which
        only initialises the state (at rest: :math:`x_{-1} = x_0`,
        :math:`v = a = 0`).
    """
    if state[3] == 0.0:
        state[0] = x
        state[1] = 0.0
        state[2] = 0.0
        state[3] = 1.0
        return math.nan, math.nan
    # v_k = c v_{k-1} + g (x_k - x_{k-1})     (Tustin of s / (tau s + 1))
    v = pole * state[1] + gain * (x - state[0])
    # a_k = c a_{k-1} + g (v_k - v_{k-1})     (Tustin of s / (tau s + 1), again)
    a = pole * state[2] + gain * (v - state[1])
    state[0] = x
    state[1] = v
    state[2] = a
    return v, a
