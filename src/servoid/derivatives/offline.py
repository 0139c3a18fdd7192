"""Off-line (non-causal) signal processing: zero-phase filters, decimation, differences.

These are the building blocks of the off-line batch least-squares baseline
(:mod:`servoid.estimators.batch`) and of the IDIM-LS procedure of the EMPS
benchmark.  They are written to reproduce MATLAB's Signal Processing Toolbox
sample for sample (up to floating-point rounding), because published results of
that benchmark depend on MATLAB's edge handling:

:func:`filtfilt_matlab`
    MATLAB ``filtfilt(b, a, x)``: odd (point-symmetric) reflection of
    ``3 (n - 1)`` samples at each end, ``n = max(len(a), len(b))``, and initial
    conditions from the filter's step steady state scaled by the first sample of
    the padded signal (forward pass) and by the last filtered sample (backward
    pass).  This is exactly :func:`scipy.signal.filtfilt` with ``padtype='odd'``
    and ``padlen = 3 (n - 1)``; scipy's *default* ``padlen = 3 n`` differs.
:func:`decimate_matlab`
    MATLAB ``decimate(x, r)`` (default IIR path): an order-8 Chebyshev type I
    low-pass with 0.05 dB ripple and cutoff ``0.8 / r`` (normalised to Nyquist),
    its order lowered until the design is sound (as MATLAB does), applied with
    :func:`filtfilt_matlab`; then the samples ``nbeg, nbeg + r, ...`` are kept with
    ``nbeg = r - (r * ceil(N / r) - N)`` (1-based), so that the *last* sample is
    always kept.  :func:`scipy.signal.decimate` differs: it keeps ``0, r, 2r, ...``
    (aligned to the start), uses scipy's default padding (``3 (n)`` samples) and
    an order-8 filter whatever ``r``.
:func:`central_difference`
    Central differences inside, one-sided first differences at the two ends
    (MATLAB ``gradient``; :func:`numpy.gradient` with ``edge_order=1``).
:func:`zero_phase_lowpass`
    Butterworth low-pass applied forward and backward with
    :func:`filtfilt_matlab` (or :func:`sosfiltfilt_matlab`).

All functions work along axis 0 of 1-D or 2-D arrays (columns of a 2-D array are
processed independently, as MATLAB does).
"""

from __future__ import annotations

import functools

import numpy as np

from ..errors import ServoidError
from ..validators import positive, whole

__all__ = [
    "filtfilt_matlab",
    "sosfiltfilt_matlab",
    "decimate_matlab",
    "decimation_filter",
    "decimate_indices",
    "central_difference",
    "zero_phase_lowpass",
]

#: Pass-band ripple (dB) of MATLAB ``decimate``'s Chebyshev filter.
DECIMATE_RIPPLE_DB = 0.05
#: Default order of MATLAB ``decimate``'s Chebyshev filter.
DECIMATE_ORDER = 8


# --------------------------------------------------------------------------- checks
def _signal_array(x, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ServoidError(f"{name}: cannot be read as an array of numbers (got {type(x).__name__}); "
                           "pass a 1-D array of samples, or a 2-D array with one signal per column") from None
    if arr.ndim not in (1, 2):
        raise ServoidError(f"{name}: has shape {arr.shape}; pass a 1-D array of samples, "
                           "or a 2-D array (samples x signals)")
    if arr.shape[0] == 0:
        raise ServoidError(f"{name}: is empty; pass at least a few samples")
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(arr.reshape(arr.shape[0], -1)).any(axis=1))[0])
        raise ServoidError(f"{name}: sample {i} is {arr.reshape(arr.shape[0], -1)[i]} (not finite); "
                           "remove or repair NaN/inf samples before filtering")
    return arr


def _coefficients(c, name: str) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(c, dtype=float))
    except (TypeError, ValueError):
        raise ServoidError(f"{name} = {c!r}: filter coefficients must be numbers") from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ServoidError(f"{name} = {c!r}: give a non-empty 1-D sequence of finite coefficients")
    return arr


def _check_length(x: np.ndarray, padlen: int, name: str, what: str) -> None:
    # MATLAB filtfilt: "data must have length more than 3 times the filter order" (Npts > nfact, nfact >= 1).
    need = max(1, padlen)
    if x.shape[0] <= need:
        raise ServoidError(f"{name}: has {x.shape[0]} samples but {what} pads {padlen} samples at each end and "
                           f"needs more than {need}; pass a longer record or a lower filter order")


# --------------------------------------------------------------------------- filtfilt
def filtfilt_matlab(b, a, x) -> np.ndarray:
    r"""Zero-phase filtering with MATLAB ``filtfilt(b, a, x)`` edge handling.

    With ``n = max(len(a), len(b))`` and ``L = 3 (n - 1)``, the record is extended
    by odd reflection about its end points,

    .. math::

        x_{-j} = 2 x_0 - x_j, \qquad x_{N-1+j} = 2 x_{N-1} - x_{N-1-j}, \qquad j = 1..L,

    filtered forward from the initial state :math:`z_0 = z_{ss}\, x_{-L}` and
    backward from :math:`z_{ss}\, y_{\text{end}}`, where :math:`z_{ss}` is the
    steady state of the direct-form-II-transposed filter for a unit step
    (:func:`scipy.signal.lfilter_zi`; MATLAB solves the same linear system), and the
    padding is cut off.  The result has the magnitude response :math:`|H|^2` and no
    phase shift; a constant signal is returned unchanged when :math:`H(1) = 1`.

    This is :func:`scipy.signal.filtfilt` with ``padtype='odd'`` and
    ``padlen=3*(n-1)`` (scipy's default ``padlen`` is ``3*n``), which the tests
    check against an explicit transcription of MATLAB's algorithm.

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator of the filter (``a[0] != 0``).
    x : array_like, shape (N,) or (N, m)
        Signal(s), filtered along axis 0.  ``N`` must exceed ``max(1, 3 (n - 1))``.

    Returns
    -------
    numpy.ndarray
        Filtered signal, same shape as ``x``.
    """
    from scipy import signal
    b = _coefficients(b, "b")
    a = _coefficients(a, "a")
    if a[0] == 0.0:
        raise ServoidError(f"a = {a.tolist()!r}: the leading denominator coefficient a[0] must not be 0")
    x = _signal_array(x, "x")
    n = max(a.size, b.size)
    padlen = 3 * (n - 1)
    _check_length(x, padlen, "x", "filtfilt")
    if x.ndim == 1 or x.shape[1] == 1:
        return signal.filtfilt(b, a, x, axis=0, padtype="odd", padlen=padlen)
    # column by column: the same numbers (scipy filters each column alone), two to three times faster than one
    # call along axis 0 of an (N, m) array (25000 x 128: 75 against 130-230 ms)
    out = np.empty(x.shape, order="F")
    for j in range(x.shape[1]):
        out[:, j] = signal.filtfilt(b, a, np.ascontiguousarray(x[:, j]), padtype="odd", padlen=padlen)
    return out


def _sos_order(sos: np.ndarray) -> int:
    # 2 per section, minus the trailing zero coefficients of first-order sections.
    return 2 * sos.shape[0] - min(int(np.sum(sos[:, 2] == 0)), int(np.sum(sos[:, 5] == 0)))


def sosfiltfilt_matlab(sos, x) -> np.ndarray:
    r"""Zero-phase filtering of second-order sections with the padding rule of :func:`filtfilt_matlab`.

    Odd reflection of ``3 * order`` samples at each end (the same length as the
    transfer-function form of the same filter, ``3 (n - 1)``), steady-state initial
    conditions, forward and backward passes (:func:`scipy.signal.sosfiltfilt`; its
    default padding is ``3 (order + 1)``).  Numerically safer than ``(b, a)`` for
    high orders or very low cutoffs; for well-conditioned filters the two agree to
    rounding.

    Parameters
    ----------
    sos : array_like, shape (n_sections, 6)
        Second-order sections, as returned by ``scipy.signal.butter(..., output='sos')``.
    x : array_like, shape (N,) or (N, m)
        Signal(s), filtered along axis 0.
    """
    from scipy import signal
    try:
        sos = np.asarray(sos, dtype=float)
    except (TypeError, ValueError):
        raise ServoidError(f"sos = {sos!r}: must be an (n_sections, 6) array of numbers") from None
    if sos.ndim != 2 or sos.shape[1] != 6 or sos.shape[0] == 0 or not np.all(np.isfinite(sos)):
        raise ServoidError(f"sos: has shape {sos.shape}; give an (n_sections, 6) array of finite second-order sections")
    x = _signal_array(x, "x")
    padlen = 3 * _sos_order(sos)
    _check_length(x, padlen, "x", "sosfiltfilt")
    return signal.sosfiltfilt(sos, x, axis=0, padtype="odd", padlen=padlen)


# --------------------------------------------------------------------------- decimate
def _magnitude_db(b: np.ndarray, a: np.ndarray, f: float) -> float:
    # MATLAB decimate's filtmag_db: |H| in dB at normalised frequency f (1 = Nyquist).
    zb = np.exp(-1j * np.pi * f * np.arange(b.size))
    za = np.exp(-1j * np.pi * f * np.arange(a.size))
    return float(20.0 * np.log10(abs((zb @ b) / (za @ a))))


def decimation_filter(q: int, order: int = DECIMATE_ORDER) -> tuple[np.ndarray, np.ndarray]:
    r"""The anti-aliasing filter of MATLAB ``decimate(x, q)``: Chebyshev type I, 0.05 dB, cutoff ``0.8/q``.

    As in MATLAB, the order starts at ``order`` (8) and is lowered while the
    ``(b, a)`` design is degenerate (all ``b`` zero) or its gain at the cutoff is
    not ``-0.05`` dB within ``1e-6`` dB (round-off in the polynomial form for large
    ``q``).

    Returns
    -------
    b, a : numpy.ndarray
        Transfer-function coefficients.
    """
    from scipy import signal
    q = whole(q, "q", 1, "the decimation factor must be a whole number >= 1")
    order = whole(order, "order", 1, "the Chebyshev filter order must be a whole number >= 1")
    wc = 0.8 / q
    n = order
    while n > 0:
        b, a = signal.cheby1(n, DECIMATE_RIPPLE_DB, wc)
        if not (np.all(b == 0) or abs(_magnitude_db(b, a, wc) + DECIMATE_RIPPLE_DB) > 1e-6):
            return b, a
        n -= 1
    raise ServoidError(f"q = {q}: no Chebyshev anti-aliasing filter of order <= {order} is numerically sound "
                       "for this factor; decimate in several stages with smaller factors (e.g. 10 then 10)")


def decimate_indices(n: int, q: int) -> np.ndarray:
    r"""0-based indices of the samples MATLAB ``decimate`` keeps from ``n`` samples.

    ``nout = ceil(n / q)`` samples are kept, starting at the 1-based index
    ``nbeg = q - (q * nout - n)``, i.e. the 0-based indices
    ``nbeg - 1, nbeg - 1 + q, ..., n - 1``: the last sample is always kept.
    """
    n = whole(n, "n", 1, "the number of samples must be a whole number >= 1")
    q = whole(q, "q", 1, "the decimation factor must be a whole number >= 1")
    nout = -(-n // q)
    nbeg = q - (q * nout - n)
    return np.arange(nbeg - 1, n, q)


def decimate_matlab(x, q: int) -> np.ndarray:
    r"""MATLAB ``decimate(x, q)`` (default Chebyshev IIR path), along axis 0.

    .. math::

        y = \big(\mathrm{filtfilt}(b, a, x)\big)[\,n_\text{beg} - 1 :: q\,], \qquad
        n_\text{beg} = q - (q \lceil N/q \rceil - N),

    with ``(b, a)`` from :func:`decimation_filter`.  The output has
    ``ceil(N / q)`` samples and its last sample is the filtered ``x[N-1]``; for a
    sample time ``h`` the kept samples are at times ``t[N-1] - j q h``.
    ``q = 1`` returns a copy of ``x``, unfiltered (as MATLAB).

    Differences from :func:`scipy.signal.decimate` (``ftype='iir', zero_phase=True``):
    scipy keeps ``x[0], x[q], ...`` (start-aligned; the same samples only when
    ``N - 1`` is a multiple of ``q``), pads ``3 * 9`` instead of ``3 * 8`` samples and
    never lowers the filter order.

    Parameters
    ----------
    x : array_like, shape (N,) or (N, m)
        Signal(s); ``N`` must exceed ``3 * order`` of the filter (24 for order 8).
    q : int
        Decimation factor >= 1.  MATLAB recommends factors <= 13; decimate in
        stages for larger factors.
    """
    from scipy import signal
    q = whole(q, "q", 1, "the decimation factor must be a whole number >= 1")
    x = _signal_array(x, "x")
    if q == 1:
        return x.copy()
    b, a = decimation_filter(q)
    padlen = 3 * (max(a.size, b.size) - 1)
    _check_length(x, padlen, "x", f"decimate (q = {q}, Chebyshev order {a.size - 1})")
    y = signal.filtfilt(b, a, x, axis=0, padtype="odd", padlen=padlen)
    return y[decimate_indices(x.shape[0], q)]


# --------------------------------------------------------------------------- differences, low-pass
def central_difference(x, dt: float) -> np.ndarray:
    r"""First derivative by central differences, one-sided differences at the two ends.

    .. math::

        \dot x_k \approx \frac{x_{k+1} - x_{k-1}}{2 h}\ (0 < k < N-1), \qquad
        \dot x_0 \approx \frac{x_1 - x_0}{h}, \qquad
        \dot x_{N-1} \approx \frac{x_{N-1} - x_{N-2}}{h}

    (:func:`numpy.gradient` with ``edge_order=1``; MATLAB ``gradient``).  Exact on
    quadratics inside, on straight lines at the ends.  Applied twice, the second
    difference is ``(x_{k+2} - 2 x_k + x_{k-2}) / (4 h^2)``: the true second derivative
    averaged with a triangular weight over ``[t_k - 2h, t_k + 2h]``.

    Parameters
    ----------
    x : array_like, shape (N,) or (N, m), N >= 2
    dt : float
        Sample time > 0.
    """
    dt = positive(dt, "dt", "give the sample time in seconds (> 0)")
    x = _signal_array(x, "x")
    if x.shape[0] < 2:
        raise ServoidError(f"x: has {x.shape[0]} sample; central differences need at least 2")
    return np.gradient(x, dt, axis=0, edge_order=1)


def _butter(order: int, wn: float, output: str):
    """``scipy.signal.butter(order, wn, output=output)``, designed once per (order, cut-off): an identification
    low-passes hundreds of signals at a few cut-offs, and scipy's design costs as much as filtering a short
    record.  Each call gets its own copy (scipy's ``sosfiltfilt`` needs a writable ``sos``, and a caller's
    change must not reach the next caller)."""
    out = _butter_design(order, wn, output)
    return tuple(a.copy() for a in out) if output == "ba" else out.copy()


@functools.lru_cache(maxsize=64)
def _butter_design(order: int, wn: float, output: str):
    from scipy import signal
    return signal.butter(order, wn, output=output)


def zero_phase_lowpass(x, cutoff_hz: float, fs: float, order: int = 4, *, form: str = "ba") -> np.ndarray:
    r"""Butterworth low-pass of order ``order`` applied forward and backward (zero phase).

    The filter is ``scipy.signal.butter(order, cutoff_hz / (fs / 2))`` (MATLAB
    ``butter(order, cutoff_hz / (fs/2))``); applied with :func:`filtfilt_matlab` it
    has the magnitude response :math:`|H(f)|^2` (``-6`` dB at ``cutoff_hz``, order
    ``2 * order`` roll-off) and no phase lag.

    Parameters
    ----------
    x : array_like, shape (N,) or (N, m)
    cutoff_hz : float
        Cut-off frequency (Hz), ``0 < cutoff_hz < fs / 2``.
    fs : float
        Sampling frequency (Hz).
    order : int
        Butterworth order (default 4).
    form : {"ba", "sos"}
        ``"ba"`` (default) filters the transfer function with :func:`filtfilt_matlab`
        as MATLAB ``filtfilt(b, a, x)`` does; ``"sos"`` uses second-order sections
        (:func:`sosfiltfilt_matlab`), safer for high orders or cutoffs far below
        Nyquist.
    """
    fs = positive(fs, "fs", "give the sampling frequency in Hz (> 0)")
    cutoff_hz = positive(cutoff_hz, "cutoff_hz", f"give a cut-off frequency in Hz between 0 and fs/2 = {fs / 2:g}")
    if cutoff_hz >= fs / 2:
        raise ServoidError(f"cutoff_hz = {cutoff_hz!r}: must be below the Nyquist frequency fs/2 = {fs / 2:g} Hz")
    order = whole(order, "order", 1, "give the Butterworth order as a whole number >= 1 (e.g. 4)")
    wn = cutoff_hz / (fs / 2)
    if form == "ba":
        b, a = _butter(order, wn, "ba")
        return filtfilt_matlab(b, a, x)
    if form == "sos":
        return sosfiltfilt_matlab(_butter(order, wn, "sos"), x)
    raise ServoidError(f"form = {form!r}: choose 'ba' (MATLAB filtfilt(b, a, x)) or 'sos' (second-order sections)")
