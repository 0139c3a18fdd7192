"""The exact hold step of the information form: twins, LS equivalence, SPD for any step."""

import numpy as np
import pytest
from naive import covariance_step
from naive import information_step as naive_step

from servoid.errors import ServoidError
from servoid.estimators.information import InformationForm, forgetting_constants, information_step


def _spd(rng, p, scale=1.0):
    A = rng.normal(size=(p, p))
    return scale * (A @ A.T + p * np.eye(p))


def _form(P0, lam=1.0, T=1.0, h=1e-3, theta0=None):
    f = InformationForm(P0, lam, T, h, method="test")
    theta = np.zeros(P0.shape[0]) if theta0 is None else np.array(theta0, dtype=float)
    f.reset(theta)
    return f, theta


@pytest.mark.parametrize("lam, T, h", [(1.0, 1.0, 1e-3), (0.9999, 0.1, 1e-3), (0.95, 0.1, 1e-2), (0.5, 1.0, 1e-1)])
def test_kernel_matches_numpy_twin_and_the_covariance_form(rng, lam, T, h):
    p = 5
    P0 = _spd(rng, p)
    f, theta = _form(P0, lam, T, h, rng.normal(size=p))
    P, th_cov = P0.copy(), theta.copy()
    for _ in range(30):
        phi, y = rng.normal(size=p), rng.normal()
        X_ref, F_ref, th_ref = naive_step(f.X.copy(), f.F.copy(), phi, y, f.d, f.c)
        P, th_cov = covariance_step(P, th_cov, phi, y, f.d, f.c)
        f.step(theta, phi, y)
        np.testing.assert_allclose(f.X, X_ref, rtol=1e-12)
        np.testing.assert_allclose(f.F, F_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(theta, th_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(theta, th_cov, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(f.P, P, rtol=1e-8, atol=1e-12)


def test_forgetting_constants_solve_the_ode():
    lam, T, h = 0.9, 0.1, 0.05
    gamma = -np.log(lam) / T
    d, c = forgetting_constants(lam, T, h)
    assert d == pytest.approx(np.exp(-gamma * h), rel=1e-15)
    assert c == pytest.approx((1 - np.exp(-gamma * h)) / gamma, rel=1e-14)
    assert forgetting_constants(1.0, 1.0, h) == (1.0, h)


def test_lambda_one_equals_regularised_batch_least_squares(rng):
    """With lam = 1 the recursion is exactly LS with prior P0^-1 and weight h per sample."""
    p, n, h = 4, 500, 1e-3
    Phi = rng.normal(size=(n, p))
    Y = Phi @ np.array([0.35, 87.0, 13.2, 0.5]) + 0.01 * rng.normal(size=n)
    P0, theta0 = 1e2 * np.eye(p), np.ones(p)
    f, theta = _form(P0, theta0=theta0)
    for k in range(n):
        f.step(theta, Phi[k], Y[k])
    X = np.linalg.inv(P0) + h * Phi.T @ Phi
    batch = np.linalg.solve(X, np.linalg.inv(P0) @ theta0 + h * Phi.T @ Y)
    np.testing.assert_allclose(theta, batch, rtol=1e-12)
    np.testing.assert_allclose(f.X, X, rtol=1e-12)


@pytest.mark.parametrize("P0", [1e6, 1e9, 1e12])
def test_lambda_one_with_a_vague_prior_equals_ordinary_least_squares(rng, P0):
    p, n, h = 4, 500, 1e-3
    Phi = rng.normal(size=(n, p))
    Y = Phi @ np.array([0.35, 87.0, 13.2, 0.5]) + 0.01 * rng.normal(size=n)
    f, theta = _form(P0 * np.eye(p))
    for k in range(n):
        f.step(theta, Phi[k], Y[k])
    ols = np.linalg.lstsq(Phi, Y, rcond=None)[0]
    prior_bias = 1.0 / (P0 * h * np.linalg.eigvalsh(Phi.T @ Phi)[0])
    np.testing.assert_allclose(theta, ols, rtol=max(1e-12, 10 * prior_bias))


@pytest.mark.parametrize("h, lam", [(h, lam) for h in (1e-5, 1e-3, 1e-1, 1.0, 10.0) for lam in (0.9999, 1.0)]
                         + [(h, 0.5) for h in (1e-5, 1e-3, 1e-2, 1e-1)])
def test_information_matrix_stays_symmetric_positive_definite_for_any_step(rng, h, lam):
    """(With lam = 0.5 per T = 0.1 s and h >= 1 s, d = lam^(h/T) < 1e-3 per step: the information is
    then essentially the last phi phi^T, rank one, singular for any method, and detected as such.)"""
    p = 5
    f, theta = _form(100.0 * np.eye(p), lam, 0.1, h)
    for k in range(2000):
        phi = rng.normal(size=p) * (10.0 if k % 2 else 0.1)
        f.step(theta, phi, rng.normal())
        assert np.array_equal(f.X, f.X.T)
    assert np.linalg.eigvalsh(f.X)[0] > 0 and np.linalg.eigvalsh(f.P)[0] > 0
    assert np.all(np.isfinite(theta))


def test_explicit_euler_on_21_diverges_where_the_exact_step_does_not():
    """The pitfall the exact step avoids: Euler on P' = -P phi phi^T P, P0 = 100 I, 1 ms."""
    p, h = 4, 1e-3
    phi = np.array([-3.0, 1.0, -0.9, 1.0]) * 10
    P_euler = 100.0 * np.eye(p)
    f, theta = _form(100.0 * np.eye(p), 1.0, 1.0, h)
    with np.errstate(all="ignore"):
        for _ in range(50):
            P_euler = P_euler - h * P_euler @ np.outer(phi, phi) @ P_euler
            f.step(theta, phi, 1.0)
    assert not (np.all(np.isfinite(P_euler)) and np.linalg.eigvalsh(P_euler)[0] > 0)
    assert np.linalg.eigvalsh(f.X)[0] > 0


def test_loss_of_definiteness_is_detected_not_hidden():
    """Forgetting without excitation in one direction drives cond(X) past 1e13: the step is refused (X, F and
    theta unchanged), counted and named in a warning; the next exciting sample is used again.  Non-finite
    data raise."""
    p = 2
    f, theta = _form(np.eye(p), lam=0.5, T=0.01, h=0.01)
    assert f.refusal_warning() == ""
    for k in range(10_000):
        X_before, F_before, theta_before = f.X.copy(), f.F.copy(), theta.copy()
        r = f.step(theta, np.array([1.0, 0.0]), 1.0)
        if np.isnan(r):
            break
    else:
        raise AssertionError("forgetting without excitation never reached the definiteness limit")
    assert f.refused == 1 and k > 10
    np.testing.assert_array_equal(f.X, X_before)
    np.testing.assert_array_equal(f.F, F_before)
    np.testing.assert_array_equal(theta, theta_before)
    assert "refused on 1 of 20 samples" in f.refusal_warning(20) and "positive definiteness" in f.refusal_warning()
    # an exciting sample is taken again, and the form stays SPD
    assert np.isfinite(f.step(theta, np.array([0.0, 1.0]), 1.0)) and f.refused == 1
    assert np.linalg.eigvalsh(f.X)[0] > 0
    X_before = f.X.copy()
    with pytest.raises(ServoidError, match="non-finite"):
        f.step(theta, np.array([np.nan, 0.0]), 1.0)
    np.testing.assert_array_equal(f.X, X_before)
    f.reset(theta)
    assert f.refused == 0


def _factor_error(f):
    """``max |L D L^T - X|_ij / sqrt(X_ii X_jj)`` of the kept factorisation (``L`` unit lower triangular, the
    diagonal kept as ``1 / D_kk``)."""
    L = np.tril(f.ldl, -1) + np.eye(f.X.shape[0])
    D = np.diag(1.0 / np.diag(f.ldl))
    scale = np.sqrt(np.outer(np.diag(f.X), np.diag(f.X)))
    return np.max(np.abs(L @ D @ L.T - f.X) / scale)


@pytest.mark.parametrize("lam, T, h", [(0.999, 0.1, 1e-3), (0.9, 0.1, 1e-2), (0.5, 1.0, 1e-2)])
def test_rank_one_factor_update_matches_the_numpy_twin_over_thousands_of_steps(rng, lam, T, h):
    """The O(p^2) update of the kept factor (d < 1, badly scaled phi) against the numpy twin's fresh solve."""
    p = 4
    scale = np.array([1e-2, 1.0, 1e2, 1e3])
    f, theta = _form(np.diag(1.0 / scale**2), lam, T, h, rng.normal(size=p) / scale)
    assert f.d < 1.0
    X, F = f.X.copy(), f.F.copy()
    worst_theta = worst_factor = 0.0
    for _ in range(5000):
        phi, y = scale * rng.normal(size=p), rng.normal()
        X, F, th_ref = naive_step(X, F, phi, y, f.d, f.c)
        f.step(theta, phi, y)
        # the parameters scale as 1 / scale: compare them on a common footing
        worst_theta = max(worst_theta, np.max(np.abs((theta - th_ref) * scale)) / np.max(np.abs(th_ref * scale)))
        worst_factor = max(worst_factor, _factor_error(f))
    np.testing.assert_allclose(f.X, X, rtol=1e-10)
    assert worst_theta < 1e-10
    assert worst_factor < 1e-12   # round-off of 5000 updates (each ~1e-16)
    assert np.all(np.diag(f.ldl) > 0)


def test_a_refused_step_changes_nothing_and_an_outside_write_refactorises(rng):
    p = 3
    f, theta = _form(np.eye(p), 0.9, 0.1, 1e-2, rng.normal(size=p))
    for _ in range(20):
        f.step(theta, rng.normal(size=p), rng.normal())
    X_before, F_before, theta_before = f.X.copy(), f.F.copy(), theta.copy()
    assert np.isnan(information_step(f.X, f.F, theta, np.array([np.inf, 0.0, 0.0]), 1.0, f.d, f.c, f.S, f.ldl))
    for after, before in ((f.X, X_before), (f.F, F_before), (theta, theta_before)):
        np.testing.assert_array_equal(after, before)
    assert _factor_error(f) < 1e-14
    # X written from outside (a covariance reset, a roll-back): invalidate, and the next step refactorises
    f.X *= 0.5
    f.invalidate()
    phi, y = rng.normal(size=p), rng.normal()
    X_ref, F_ref, th_ref = naive_step(f.X.copy(), f.F.copy(), phi, y, f.d, f.c)
    f.step(theta, phi, y)
    np.testing.assert_allclose(theta, th_ref, rtol=1e-12)
    assert _factor_error(f) < 1e-14


def test_a_pivot_refused_after_updated_columns_changes_nothing_and_refactorises():
    """A step refused at column k = 1, after column 0 of the factors was already updated: X, F and theta are
    unchanged, the factors marked unknown, and the next step is the numpy twin's solve from the unchanged X."""
    eps = 1e-6
    f, theta = _form(np.eye(2), 1.0, 1.0, 1e-3, [0.3, -0.2])
    f.X[:] = [[1.0, 1.0 - eps], [1.0 - eps, 1.0]]                  # D_1 = 2 eps: nearly singular, still definite
    f.F[:] = f.X @ theta
    f.invalidate()
    f.step(theta, np.zeros(2), 0.0)                                # factorised, nothing added
    assert f.ldl[0, 0] > 0 and _factor_error(f) < 1e-14
    X_before, F_before, theta_before = f.X.copy(), f.F.copy(), theta.copy()
    big = 1e6 * np.array([1.0, 1.0])                              # along the strong direction: D+_1 / X+_11 < 1e-13
    assert np.isnan(information_step(f.X, f.F, theta, big, 1.0, f.d, f.c, f.S, f.ldl))
    for after, before in ((f.X, X_before), (f.F, F_before), (theta, theta_before)):
        np.testing.assert_array_equal(after, before)
    assert f.ldl[0, 0] == 0.0                                      # column 0 was touched: refactorise
    phi, y = np.array([0.5, -1.0]), 0.7
    X_ref, F_ref, th_ref = naive_step(f.X.copy(), f.F.copy(), phi, y, f.d, f.c)
    f.step(theta, phi, y)
    np.testing.assert_allclose(theta, th_ref, rtol=1e-9)
    assert _factor_error(f) < 1e-12


def test_an_accepted_step_keeps_x_definite_where_the_pivots_alone_did_not():
    """The fuzz case CI found once refused steps no longer stop the run (lam = 0.5 per 0.01 s at h = 0.059, a memory
    under two samples, p = 5): a step whose pivot ratios all passed 1e-13 left the scaled X with its smallest
    eigenvalue at rounding level (-4e-16).  The pivots bound it only from above; the step now also bounds it from
    below (1 / ||C^-1||_F) where a pivot ratio is small, and refuses it beyond cond ~1e13: every accepted X stays
    Cholesky-definite with a positive smallest eigenvalue of its scaled form."""
    scale, h, lam, T, p = 328249.0, 0.05859375, 0.5, 0.01, 5
    rng = np.random.default_rng(0)
    f, theta = _form(np.eye(p) * 1e2, lam=lam, T=T, h=h)
    accepted = 0
    for _ in range(300):
        phi, y = scale * rng.uniform(-1, 1, p), scale * rng.uniform(-1, 1)
        if np.isnan(f.step(theta, phi, y)):
            continue
        accepted += 1
        np.linalg.cholesky(f.X)
        dx = np.sqrt(np.diag(f.X))
        assert np.linalg.eigvalsh(f.X / np.outer(dx, dx))[0] > 0
        assert np.all(np.isfinite(theta))
    assert accepted >= 1 and f.refused > 100
