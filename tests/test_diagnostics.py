"""The lambda-PE test's compiled Gram matrices against their numpy twin."""

import numpy as np
import pytest

from servoid.diagnostic_kernels import scale_moments, window_grams
from servoid.diagnostics import excitation


def grams_twin(phi, active, L, decay):
    """Readable numpy: the active rows, normalised by their mean squares, weighted per window, oldest first."""
    z = phi[active]
    n = z.shape[0]
    if n == 0:
        return np.zeros((0, phi.shape[1], phi.shape[1]))
    m = np.mean(z * z, axis=0)
    z = z / np.sqrt(np.where(m > 0, m, np.inf))
    out = []
    for start in range(0, max(n - L + 1, 1), L):
        seg = z[start:start + L]
        w = decay ** np.arange(seg.shape[0] - 1, -1, -1)
        out.append((seg * w[:, None]).T @ seg / w.sum())
    return np.array(out)


@pytest.mark.parametrize("n, L, decay", [(2000, 300, 1.0), (2000, 300, 0.999), (2000, 2000, 1.0), (150, 300, 0.99),
                                         (901, 300, 1.0), (3000, 1000, 1.0 - 1e-12)])
def test_window_grams_equal_the_numpy_twin(rng, n, L, decay):
    phi = rng.normal(size=(n, 4)) * np.array([1e-3, 1.0, 30.0, 0.0 if n == 901 else 2.0])
    active = rng.random(n) > 0.2
    active[:17] = False
    phi[~active] = np.nan                      # rows the test does not read may hold anything
    got = window_grams(phi, active, L, decay)
    want = grams_twin(phi, active, L, decay)
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_no_active_row_gives_no_window_and_a_failed_test():
    phi = np.ones((50, 3))
    assert window_grams(phi, np.zeros(50, dtype=bool), 10, 1.0).shape == (0, 3, 3)
    ex = excitation(phi, np.zeros(50, dtype=bool), 1e-3, ["a", "b", "c"])
    assert not ex.passed and ex.worst == 0.0


def test_a_direction_never_excited_fails_and_is_named(rng):
    n = 20000
    phi = rng.normal(size=(n, 3))
    phi[:, 2] = 2.0 * phi[:, 0]               # c's column is a's: the pair is not identified
    ex = excitation(phi, np.ones(n, dtype=bool), 1e-3, ["a", "b", "c"])
    assert not ex.passed and set(ex.weak) == {"a", "c"}
    ex = excitation(rng.normal(size=(n, 3)), np.ones(n, dtype=bool), 1e-3, ["a", "b", "c"])
    assert ex.passed and ex.window_min.shape == (4,)


def test_rows_and_mask_of_different_lengths_are_refused():
    with pytest.raises(ValueError, match="active"):
        excitation(np.ones((50, 3)), np.ones(49, dtype=bool), 1e-3, ["a", "b", "c"])


def test_scale_moments_equal_the_numpy_twin(rng):
    """The common-scale moments: m the mean squares of the active rows, q the mean square of theta . phi."""
    phi = rng.normal(size=(3000, 4)) * np.array([1e-3, 1.0, 30.0, 2.0])
    active = rng.random(3000) > 0.3
    phi[~active] = np.nan
    theta = np.array([5.0, -0.2, 1e-2, 3.0])
    m, q = scale_moments(phi, active, theta)
    rows = phi[active]
    np.testing.assert_allclose(m, np.mean(rows * rows, axis=0), rtol=1e-12)
    np.testing.assert_allclose(q, np.mean((rows @ theta) ** 2), rtol=1e-12)
    m0, q0 = scale_moments(phi, np.zeros(3000, dtype=bool), theta)
    assert np.all(m0 == 0.0) and q0 == 0.0


def test_a_standstill_window_is_located_and_the_record_names_the_worst_identified_relative_to_its_value():
    """A trapezoid's dwell: the velocity term is zero for a whole window, so that window identifies nothing of
    it, while the record does; relative to its value the small offset is what the record identifies worst."""
    h = 1e-3
    t = np.arange(20000) * h
    u = np.sin(2 * np.pi * 0.7 * t)
    v = np.cos(2 * np.pi * 1.1 * t)
    v[(t >= 10.0) & (t < 15.0)] = 0.0
    phi = np.column_stack([u, np.ones_like(t), v])
    active = np.ones(t.size, dtype=bool)
    ex = excitation(phi, active, h, ("b", "beta", "a"), theta=np.array([45.0, 0.05, 1.2]))
    assert not ex.passed and ex.weak == ("a",)
    assert ex.span == pytest.approx((10.0, 14.999))
    assert ex.record_min > 0.1 and ex.record_weak == ("beta",)
    text = ex.message()
    assert "in the window from 10 to 15 s; there the data do not identify a" in text
    assert "relative to its value, is beta" in text
    # without the estimates the whole record's weakest direction is that of the normalised information
    plain = excitation(phi, active, h, ("b", "beta", "a"))
    G = phi.T @ phi / t.size
    s = 1 / np.sqrt(np.diag(G))
    vec = np.linalg.eigh(G * np.outer(s, s))[1][:, 0]
    assert plain.record_weak == tuple(n for n, c in zip(("b", "beta", "a"), vec) if abs(c) >= 0.4)


@pytest.mark.parametrize("method", ["gradient", "kalman"])
def test_estimates_that_leave_the_finite_numbers_are_named_and_the_excitation_test_survives_them(method):
    """A method without a divergence test of its own whose estimates go to NaN says so (a user's kalman run on a
    cubic-drag plant ended NaN with ``diverged`` empty, and the excitation test stopped ``identify`` with numpy's
    LinAlgError on the overflowing regressor rows, 4e158)."""
    import warnings

    from servoid.api import example_path, load_config, simulate
    from servoid.assembly import build_estimator

    cfg = load_config(example_path("duffing"))
    log = simulate(cfg)
    n = 2000
    u = log.input[:n].copy()
    u[1000:] = 1e200
    est = build_estimator(cfg, log.sample_time, method)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        h = est.run(log.position[:n], log.true_velocity[:n], log.true_acceleration[:n], u, log.reference[:n],
                    log.reference_velocity[:n])
        assert not np.all(np.isfinite(h.theta[-1]))
        assert h.diverged.startswith("the estimates left the finite numbers at sample 1")
        # the gradients have no P0 ("identifier.gradient.P0" named a key the configuration refuses): their gamma
        key = "gamma" if method == "gradient" else "P0"
        assert f"a smaller identifier.{method}.{key} or another method" in h.diverged
        ex = excitation(h.extras["phi"], h.active, log.sample_time, cfg.plant.parameters, theta=h.theta[-1])
    assert ex.excluded > 0 and not ex.passed and ex.message()


def test_an_excitation_test_on_rows_that_are_all_nan_says_nan_not_only_beyond_1e150():
    """NaN rows are left out with the huge ones; the message named only "beyond 1e150" for them."""
    phi = np.full((50, 2), np.nan)
    phi[:10] = 1e200
    ex = excitation(phi, np.ones(50, dtype=bool), 0.01, ("a", "b"))
    assert ex.excluded == 50 and not ex.passed
    assert "NaN, infinite, or beyond 1e+150 in magnitude" in ex.message()


def test_the_excitation_test_never_reports_a_negative_eigenvalue():
    """One update's Gram matrix is rank one: eigh's rounding gave -9.9e-16, printed as the information's lambda_min."""
    rng = np.random.default_rng(2)
    phi = np.zeros((4000, 4))
    phi[100] = rng.normal(size=4)
    active = np.zeros(4000, dtype=bool)
    active[100] = True
    ex = excitation(phi, active, 1e-3, ("a", "b", "c", "d"), window=5.0)
    assert ex.worst >= 0.0 and np.all(ex.window_min >= 0.0) and ex.record_min >= 0.0 and not ex.passed
    assert "-" not in ex.message().split("falls to ")[1].split(" ")[0]
