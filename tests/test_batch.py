"""Tests of the off-line batch least squares and its MATLAB-compatible signal processing.

(a) the EMPS benchmark's published IDIM-LS table, every printed digit;
(b) recovery of theta from noise-free simulated closed-loop data;
(c) properties of filtfilt_matlab / decimate_matlab / central_difference;
(d) bad arguments raise ServoidError naming the argument.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

import servoid
from servoid.data import emps_path, load_emps
from servoid.derivatives.offline import (
    central_difference,
    decimate_indices,
    decimate_matlab,
    decimation_filter,
    filtfilt_matlab,
    sosfiltfilt_matlab,
    zero_phase_lowpass,
)
from servoid.errors import ServoidError
from servoid.estimators.batch import (
    BatchResult,
    align_held_input,
    batch_least_squares,
    emps_to_paper,
    idim_ls_emps,
    least_squares,
)
from servoid.models.terms import Regressor

from conftest import config_from


# ---------------------------------------------------------------------------
# (a) EMPS: the published IDIM-LS numbers, to every printed digit
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def emps():
    return load_emps()


@pytest.fixture(scope="module")
def emps_symmetric(emps):
    return idim_ls_emps(emps["qm"], emps["vir"], emps["gtau"])


def _digits(values, n=4):
    return [round(float(v), n) for v in np.atleast_1d(values)]


def test_emps_data_shipped(emps):
    assert emps_path().is_file()
    assert emps["qm"].shape == emps["vir"].shape == emps["t"].shape == (24841,)
    assert round(emps["gtau"], 5) == 35.15065
    assert emps["kp"] == 160.18 and emps["kv"] == 243.45


def test_emps_idim_ls_published_table(emps_symmetric):
    r = emps_symmetric
    assert r.names == ("M", "Fv", "Fc", "offset")
    assert _digits(r.theta) == [95.1089, 203.5034, 20.3935, -3.1648]
    assert _digits(r.std) == [0.1085, 1.1460, 0.1012, 0.0444]
    assert _digits(r.relative_std_percent) == [0.1141, 0.5631, 0.4964, 1.4021]
    assert round(r.condition_number, 4) == 25.9883
    assert round(r.relative_error_percent, 4) == 4.0834
    assert r["M"] == r.theta[0] and r.params["offset"] == r.theta[3]


def test_emps_rows_are_end_aligned(emps_symmetric):
    r = emps_symmetric
    # first 49 samples dropped, 24792 left, MATLAB decimate keeps 2, 12, ..., 24792 (1-based) of them
    assert r.samples == 2480
    assert r.rows[0] == 50 and r.rows[-1] == 24840
    assert np.all(np.diff(r.rows) == 10)


def test_emps_asymmetric_friction(emps):
    r = idim_ls_emps(emps["qm"], emps["vir"], emps["gtau"], friction="asymmetric")
    assert r.names == ("M", "Fv+", "Fc+", "Fv-", "Fc-")
    assert _digits(r.theta) == [95.1540, 166.7061, 20.1440, 240.4236, 20.6277]
    assert round(r.relative_error_percent, 4) == 3.1117


def test_emps_sigma_dof_only_scales_std(emps_symmetric):
    r = emps_symmetric
    # the usual N - p denominator: same estimate, std larger by sqrt((N-1)/(N-p))
    r2 = least_squares(r.regressor_matrix, r.target, names=r.names, sigma_dof="n-p")
    np.testing.assert_allclose(r2.theta, r.theta, rtol=1e-12)
    np.testing.assert_allclose(r2.std, r.std * math.sqrt(2479 / 2476), rtol=1e-12)
    assert _digits(r2.std) == [0.1085, 1.1467, 0.1013, 0.0444]


def test_emps_start_aligned_decimation_does_not_reproduce(emps):
    # scipy-style decimation (keep samples 0, q, 2q, ...) changes the estimates in the 4th digit
    qf = zero_phase_lowpass(emps["qm"], 100.0, 1000.0)
    dq = central_difference(qf, 1e-3)
    ddq = central_difference(dq, 1e-3)
    X = np.column_stack([ddq, dq, np.sign(dq), np.ones_like(dq)])[49:]
    y = emps["gtau"] * emps["vir"][49:]
    b, a = decimation_filter(10)
    Xs, ys = filtfilt_matlab(b, a, X)[::10], filtfilt_matlab(b, a, y)[::10]
    assert _digits(least_squares(Xs, ys).theta) != [95.1089, 203.5034, 20.3935, -3.1648]


def test_emps_to_paper_mapping():
    p = emps_to_paper(95.1089, 203.5034, 20.3935, -3.1648, gtau=35.15065)
    assert p["a"] == pytest.approx(203.5034 / 95.1089)
    assert p["b"] == pytest.approx(35.15065 / 95.1089)
    assert p["c2"] == pytest.approx(20.3935 / 95.1089)
    assert p["beta"] == pytest.approx(3.1648 / 95.1089)
    assert all(isinstance(v, float) for v in p.values())


# ---------------------------------------------------------------------------
# (b) recovery of theta from noise-free simulated data
# ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ideal_log():
    cfg = config_from("servo-benchmark", sensor={"encoder_ppr": 0}, simulation={"duration": 5.0})
    return cfg, servoid.simulate(cfg)


def _max_rel_error(res: BatchResult, theta) -> float:
    theta = np.asarray(theta, float)
    return float(np.max(np.abs(res.theta - theta) / np.abs(theta)))


def test_batch_ls_recovers_theta_noise_free(ideal_log):
    cfg, log = ideal_log
    h = float(log.t[1] - log.t[0])
    reg = Regressor.parse(["-velocity", "input", "-sin(position)", "1"])
    res = batch_least_squares(log.position, log.input, h, reg, skip_start=3, skip_end=3)
    assert res.names == reg.texts
    assert _max_rel_error(res, cfg.plant.theta) < 1e-4          # 0.01 % (observed ~0.001 %)
    assert res.samples == log.t.size - 6
    assert np.all(res.std > 0) and res.condition_number > 1


def test_batch_ls_input_hold_matters(ideal_log):
    cfg, log = ideal_log
    h = float(log.t[1] - log.t[0])
    terms = ["-velocity", "input", "-sin(position)", "1"]
    sample = batch_least_squares(log.position, log.input, h, terms, skip_start=3, skip_end=3, input_hold="sample")
    average = batch_least_squares(log.position, log.input, h, terms, skip_start=3, skip_end=3, input_hold="average")
    assert _max_rel_error(sample, cfg.plant.theta) > 5e-3        # half-sample misalignment: biased
    assert _max_rel_error(average, cfg.plant.theta) < 1e-3       # within 0.1 %


def test_batch_ls_with_filter_and_decimation(ideal_log):
    cfg, log = ideal_log
    h = float(log.t[1] - log.t[0])
    terms = ["-velocity", "input", "-sin(position)", "1"]
    res = batch_least_squares(log.position, log.input, h, terms, lowpass_hz=100.0, decimate=10,
                              skip_start=50, skip_end=50)
    assert _max_rel_error(res, cfg.plant.theta) < 1e-4
    assert res.rows[-1] == log.t.size - 51                       # end-aligned on the kept samples
    sos = batch_least_squares(log.position, log.input, h, terms, lowpass_hz=100.0, skip_start=50,
                              skip_end=50, filter_form="sos")
    assert _max_rel_error(sos, cfg.plant.theta) < 1e-4


def test_least_squares_exact_and_statistics(rng):
    X = rng.standard_normal((200, 3))
    theta = np.array([1.5, -2.0, 0.25])
    y = X @ theta
    r = least_squares(X, y)
    np.testing.assert_allclose(r.theta, theta, rtol=1e-12)
    assert r.relative_error_percent < 1e-10
    e = 0.1 * rng.standard_normal(200)
    r = least_squares(X, y + e, names=["p", "q", "s"])
    res = y + e - X @ r.theta
    s2 = res @ res / (200 - 3)
    np.testing.assert_allclose(r.std, np.sqrt(s2 * np.diag(np.linalg.inv(X.T @ X))), rtol=1e-10)
    assert r.condition_number == pytest.approx(np.linalg.cond(X), rel=1e-12)
    assert r.relative_error_percent == pytest.approx(100 * np.linalg.norm(res) / np.linalg.norm(y + e))
    assert "p" in r.table() and r.dof == 197
    with pytest.raises(ValueError):
        r.theta[0] = 0.0                                          # read-only


def test_a_batch_results_repr_is_a_notebooks_summary(rng):
    # before: the dataclass's repr, the covariance's and the residual's arrays (idim_ls_emps(...) of
    # docs/batch-ls.md echoed 861 characters, 10 lines, for 4 parameters)
    X = rng.standard_normal((5000, 3))
    r = least_squares(X, X @ np.array([1.5, -2.0, 0.25]) + 0.1 * rng.standard_normal(5000), names=["M", "Fv", "Fc"])
    text = repr(r)
    assert text.startswith(f"<BatchResult: M={r.theta[0]:.6g} (std {r.std[0]:.3g}), Fv={r.theta[1]:.6g} "
                           f"(std {r.std[1]:.3g}), Fc={r.theta[2]:.6g} (std {r.std[2]:.3g}); 5000 rows, condition number ")
    assert "array(" not in text and "\n" not in text and len(text) < 200 and text.endswith(".table() shows it all>")


# ---------------------------------------------------------------------------
# (c) MATLAB-compatible filtering, decimation and differences
# ---------------------------------------------------------------------------

def _filtfilt_matlab_reference(b, a, x):
    """Direct transcription of MATLAB filtfilt.m for (b, a) and a column vector."""
    b, a = np.asarray(b, float) / a[0], np.asarray(a, float) / a[0]
    nfilt = max(b.size, a.size)
    b, a = np.r_[b, np.zeros(nfilt - b.size)], np.r_[a, np.zeros(nfilt - a.size)]
    nfact = max(1, 3 * (nfilt - 1))
    m = np.zeros((nfilt - 1, nfilt - 1))
    m[:, 0] = -a[1:]
    m[: nfilt - 2, 1:] = np.eye(nfilt - 2)
    zi = np.linalg.solve(np.eye(nfilt - 1) - m, b[1:] - b[0] * a[1:])
    y = np.r_[2 * x[0] - x[nfact:0:-1], x, 2 * x[-1] - x[-2:-nfact - 2:-1]]
    y = signal.lfilter(b, a, y, zi=zi * y[0])[0][::-1]
    y = signal.lfilter(b, a, y, zi=zi * y[0])[0][::-1]
    return y[nfact:-nfact]


def test_filtfilt_matlab_matches_transcription(rng):
    x = np.cumsum(rng.standard_normal(500))
    for b, a in (signal.butter(4, 0.2), signal.cheby1(8, 0.05, 0.08), signal.butter(2, 0.05), ([0.5, 0.5], [1.0])):
        # the initial state solves (I - M) z = b[1:] - b[0] a[1:] (scipy's lfilter_zi, MATLAB's backslash): two solvers
        # agree within cond(I - M) eps, which for the 8th-order Chebyshev in (b, a) form is 1.2e10 eps (scipy 1.18's
        # lfilter_zi differs from the transcription's solve by 1.25e-7 there, 1.17's by 0; the Butterworths 1e-13)
        n = max(len(a), len(b))
        M = np.zeros((n - 1, n - 1))
        if n > 1:
            M[:, 0] = -np.r_[a, np.zeros(n - len(a))][1:] / a[0]
            M[: n - 2, 1:] = np.eye(n - 2)
        cond = np.linalg.cond(np.eye(n - 1) - M) if n > 1 else 1.0
        np.testing.assert_allclose(filtfilt_matlab(b, a, x), _filtfilt_matlab_reference(b, a, x),
                                   rtol=1e-9, atol=max(1e-9, cond * np.finfo(float).eps * np.max(np.abs(x))))
    b, a = signal.butter(4, 0.2)
    # scipy's default padding (3 * max(len)) is different near the edges
    assert not np.allclose(signal.filtfilt(b, a, x)[:5], filtfilt_matlab(b, a, x)[:5], rtol=0, atol=1e-9)
    # columns are filtered independently, to the last bit as one signal alone, in either memory order
    X = np.column_stack([x, 2 * x[::-1], x ** 2])
    for Xo in (X, np.asfortranarray(X)):
        Y = filtfilt_matlab(b, a, Xo)
        for j in range(X.shape[1]):
            np.testing.assert_array_equal(Y[:, j], filtfilt_matlab(b, a, np.ascontiguousarray(X[:, j])))
        np.testing.assert_allclose(Y, signal.filtfilt(b, a, Xo, axis=0, padtype="odd", padlen=3 * (len(a) - 1)),
                                   rtol=0, atol=1e-12 * np.max(np.abs(X)))


def test_lowpass_preserves_constants_and_slow_sines():
    np.testing.assert_allclose(zero_phase_lowpass(np.full(200, 3.5), 100.0, 1000.0), 3.5, rtol=1e-12)
    t = np.arange(4000) * 1e-3
    x = np.sin(2 * np.pi * 2.0 * t)
    y = zero_phase_lowpass(x, 100.0, 1000.0)
    np.testing.assert_allclose(y[200:-200], x[200:-200], atol=1e-6)   # no phase lag, unit gain
    np.testing.assert_allclose(zero_phase_lowpass(x, 100.0, 1000.0, form="sos"), y, atol=1e-9)
    b, a = signal.butter(4, 0.2)
    np.testing.assert_allclose(sosfiltfilt_matlab(signal.butter(4, 0.2, output="sos"), x),
                               filtfilt_matlab(b, a, x), atol=1e-9)


@pytest.mark.parametrize("n", [25, 99, 100, 101, 1234, 24792])
@pytest.mark.parametrize("q", [2, 3, 10])
def test_decimate_length_and_end_alignment(n, q):
    idx = decimate_indices(n, q)
    assert idx.size == math.ceil(n / q)
    assert idx[-1] == n - 1 and idx[0] >= 0 and idx[0] < q
    assert np.all(np.diff(idx) == q)


def test_decimate_matlab_is_filtfilt_then_end_aligned_pick(rng):
    x = np.cumsum(rng.standard_normal(1003))
    b, a = decimation_filter(10)
    assert a.size == 9                                             # order 8 for q = 10
    y = decimate_matlab(x, 10)
    assert y.size == 101
    np.testing.assert_allclose(y, filtfilt_matlab(b, a, x)[2::10])
    # scipy keeps x[0], x[10], ... instead
    assert signal.decimate(x, 10, ftype="iir", zero_phase=True).size == 101
    np.testing.assert_array_equal(decimate_matlab(np.column_stack([x, x]), 10)[:, 1], y)


def test_decimate_constants_and_factor_one():
    # Chebyshev I of even order has gain -0.05 dB at DC; filtfilt squares it (MATLAB does the same)
    c = decimate_matlab(np.full(300, 2.0), 10)
    np.testing.assert_allclose(c, 2.0 * 10 ** (-0.1 / 20), rtol=1e-6)
    x = np.arange(10.0)
    out = decimate_matlab(x, 1)
    np.testing.assert_array_equal(out, x)
    assert out is not x
    assert decimation_filter(30)[1].size - 1 < 8                   # order lowered as MATLAB does


def test_central_difference():
    h = 0.01
    t = np.arange(50) * h
    x = 3 * t**2 - t + 2
    v = central_difference(x, h)
    np.testing.assert_allclose(v[1:-1], 6 * t[1:-1] - 1, atol=1e-9)
    assert v[0] == pytest.approx((x[1] - x[0]) / h)
    assert v[-1] == pytest.approx((x[-1] - x[-2]) / h)
    a = central_difference(v, h)
    np.testing.assert_allclose(a[2:-2], 6.0, atol=1e-6)


def test_align_held_input():
    u = np.array([0.0, 8.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(align_held_input(u, "zoh"), [1.0, 3.0, 3.0, 1.0, 0.0])
    np.testing.assert_allclose(align_held_input(u, "average"), [0.0, 4.0, 4.0, 0.0, 0.0])
    np.testing.assert_array_equal(align_held_input(u, "sample"), u)


# ---------------------------------------------------------------------------
# (d) bad arguments
# ---------------------------------------------------------------------------

def _raises(match, fn, *args, **kw):
    with pytest.raises(ServoidError, match=match):
        fn(*args, **kw)


def test_bad_arguments_name_the_argument():
    x = np.linspace(0.0, 1.0, 100)
    b, a = signal.butter(4, 0.2)
    _raises(r"^x: has 10 samples", filtfilt_matlab, b, a, x[:10])
    _raises(r"^a = ", filtfilt_matlab, b, [0.0, 1.0], x)
    _raises(r"^x: sample 3 is", filtfilt_matlab, b, a, np.r_[x[:3], np.nan, x[4:]])
    _raises(r"^q = 0", decimate_matlab, x, 0)
    _raises(r"^q = 2.5", decimate_matlab, x, 2.5)
    _raises(r"^dt = 0", central_difference, x, 0)
    _raises(r"^cutoff_hz = 500", zero_phase_lowpass, x, 500.0, 1000.0)
    _raises(r"^order = 0", zero_phase_lowpass, x, 100.0, 1000.0, 0)
    _raises(r"^form = 'zpk'", zero_phase_lowpass, x, 100.0, 1000.0, form="zpk")
    terms = ["-velocity", "input"]
    _raises(r"^input: has 99 samples", batch_least_squares, x, x[:99], 1e-3, terms)
    _raises(r"^sample_time = -1", batch_least_squares, x, x, -1, terms)
    _raises(r"^input_hold = 'foh'", batch_least_squares, x, x, 1e-3, terms, input_hold="foh")
    _raises(r"^the record has \d+ samples: skip_start = 60 and skip_end = 50 \(\[identifier.batch-ls\]\) leave 0",
            batch_least_squares, x, x, 1e-3, terms, skip_start=60, skip_end=50)
    _raises(r"^skip_end = -1", batch_least_squares, x, x, 1e-3, terms, skip_end=-1)
    _raises(r"^decimate = 0", batch_least_squares, x, x, 1e-3, terms, decimate=0)
    _raises(r"^regressor = 'input'", batch_least_squares, x, x, 1e-3, "input")
    _raises(r"^sigma_dof = 'n-2'", batch_least_squares, x, x, 1e-3, terms, sigma_dof="n-2")
    _raises(r"not understood", batch_least_squares, x, x, 1e-3, ["velocty"])
    _raises(r"^X: its 2 columns are linearly dependent", least_squares, np.column_stack([x, 2 * x]), x)
    _raises(r"^y: has 99 samples", least_squares, np.column_stack([x, x**2]), x[:99])
    _raises(r"^X: has 1 rows for 2", least_squares, [[1.0, 2.0]], [1.0])
    _raises(r"^friction = 'viscous'", idim_ls_emps, x, x, 35.0, friction="viscous")
    _raises(r"^gtau = -1", idim_ls_emps, x, x, -1.0)
    _raises(r"^M = 0", emps_to_paper, 0.0, 1.0, 1.0, 0.0, gtau=1.0)
    with pytest.raises(ServoidError, match="not in this result"):
        least_squares(np.column_stack([x, x**2]), x, names=["a", "b"])["c"]
