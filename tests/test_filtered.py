"""The derivative-free variant of the proposed identifier (servoid.estimators.filtered)."""

import copy
import math

import numpy as np
import pytest

import servoid
from conftest import config_from
from servoid.errors import ConfigError
from servoid.estimators.filtered import FilteredConfig, FilteredProposedIdentifier, foh_matrices
from servoid.estimators.information import forgetting_constants
from servoid.io.config import parse_config


def _ideal(name, duration=None):
    """An example with an ideal sensor (raw["sensor"] = {"seed": 1}), optionally shortened."""
    raw = copy.deepcopy(servoid.load_config(servoid.example_path(name)).raw)
    raw["sensor"] = {"seed": 1}
    if duration is not None:
        raw["simulation"]["duration"] = duration
    return parse_config(raw), raw


def _gains(raw, **over):
    """The example's published-method weights and covariance, with the variant's defaults otherwise."""
    g = {k: raw["identifier"]["proposed"][k] for k in ("mu1", "mu2", "mu3", "lam", "T", "P0")}
    g.update(over)
    return FilteredConfig(**g)


def _estimator(cfg, h, fcfg):
    return FilteredProposedIdentifier(cfg.plant.phi, h, fcfg, cfg.theta0(), controller=cfg.controller)


def _run(est, log, **kw):
    nan = np.full(len(log), np.nan)
    return est.run(log.position, nan, nan, log.input, log.reference, log.reference_velocity, **kw)


@pytest.mark.parametrize("name", ["servo-benchmark", "mass-spring-coulomb", "duffing"])
def test_noise_free_recovery_within_one_percent(name):
    """Ideal sensor, estimates 50 % off, the example's weights, no derivatives at all: < 1 % at 20 s."""
    cfg, raw = _ideal(name)
    log = servoid.simulate(cfg)
    hist = _run(_estimator(cfg, log.sample_time, _gains(raw)), log)
    truth = np.array(cfg.plant.theta)
    err = 100 * (hist.theta[-1] - truth) / truth
    assert not hist.diverged
    assert hist.active[0], "identification starts at the first sample (no differentiator warm-up)"
    assert np.max(np.abs(err)) < 1.0, err


def test_run_is_exactly_a_loop_of_update_and_ignores_derivatives():
    cfg, raw = _ideal("servo-benchmark", duration=2.0)
    log = servoid.simulate(cfg)
    est = _estimator(cfg, log.sample_time, _gains(raw))
    hist = _run(est, log)
    est.reset()
    rows = [est.update(log.position[k], math.nan, math.nan, log.input[k], log.reference[k],
                       log.reference_velocity[k]).copy() for k in range(len(log))]
    np.testing.assert_array_equal(hist.theta, np.array(rows))
    # the plant's velocity and acceleration, when given, change nothing
    other = est.run(log.position, log.true_velocity, log.true_acceleration, log.input, log.reference,
                    log.reference_velocity)
    np.testing.assert_array_equal(other.theta, hist.theta)


def test_a_derivative_delay_does_not_apply():
    cfg, raw = _ideal("servo-benchmark", duration=0.5)
    log = servoid.simulate(cfg)
    a = _run(_estimator(cfg, log.sample_time, _gains(raw)), log)
    est = FilteredProposedIdentifier(cfg.plant.phi, log.sample_time, _gains(raw), cfg.theta0(),
                                     controller=cfg.controller, delay_samples=7)
    np.testing.assert_array_equal(_run(est, log).theta, a.theta)


def test_warmup_holds_the_estimates():
    cfg, raw = _ideal("servo-benchmark", duration=1.0)
    log = servoid.simulate(cfg)
    hist = _run(_estimator(cfg, log.sample_time, _gains(raw, warmup=0.25)), log)
    first = int(np.argmax(hist.active))
    assert first == 250
    np.testing.assert_array_equal(hist.theta[:first], np.tile(cfg.theta0(), (first, 1)))


# -- a readable numpy twin of the kernel, for the servo benchmark's regressor ------------------------

def _twin_phi(x, v, u):
    # phi = [-velocity, input, -sin(position), 1]
    return np.array([-v, u, -np.sin(x), 1.0])


def _twin_foh(r1, r2, h):
    """(F5) on the eigenvalues of A: Ad = e^{Ah}, G0 = int_0^h e^{As} ds B, G1 = int_0^h e^{A(h-s)} B s ds."""
    A = np.array([[0.0, 1.0], [-r2, -r1]])
    B = np.array([0.0, r2])
    lam, V = np.linalg.eig(A.astype(complex))
    Vi = np.linalg.inv(V)
    e1 = np.expm1(lam * h)

    def on(f):
        return np.real(V @ np.diag(f) @ Vi)

    Ad = on(e1 + 1.0)
    G0 = on(e1 / lam) @ B
    G1 = on((e1 - lam * h) / lam ** 2) @ B
    return Ad, G0 - G1 / h, G1 / h


def _twin(log, fc, theta0, kp, kd, h, substeps=4):
    """The derivative-free identifier, written out with numpy (F1)-(F6), (6), (29), (51)/(22)."""
    Ad, B0, B1 = _twin_foh(fc.r1, fc.r2, h)
    d, c = forgetting_constants(fc.lam, fc.T, h)
    p = len(theta0)
    X = np.eye(p) / fc.P0
    theta = np.array(theta0, float)
    F = X @ theta
    w1, w2 = log.position[0], 0.0
    z_e = np.array([0.0, 0.0])                   # (H[eps1], s H[eps1]), eps1(0) = 0
    z_x = np.array([log.position[0], 0.0])       # (H[x], s H[x]) at rest at x(0)
    z_p = np.zeros((p, 2))                       # (H[phi2_i], s H[phi2_i]) from zero
    eps_prev, x_prev = 0.0, log.position[0]
    out = []
    for k in range(len(log)):
        x, r, rv = log.position[k], log.reference[k], log.reference_velocity[k]
        eps1 = x - w1
        if k > 0:
            z_e = Ad @ z_e + B0 * eps_prev + B1 * eps1
            z_x = Ad @ z_x + B0 * x_prev + B1 * x
        eps_prev, x_prev = eps1, x
        u_e = kp * (r - w1) + kd * (rv - w2)
        phi_left = _twin_phi(w1, w2, u_e)
        phi_f = z_p[:, 0].copy()
        s2e = fc.r2 * (eps1 - z_e[0]) - fc.r1 * z_e[1]
        e_f = fc.mu1 * z_e[0] + fc.mu2 * z_e[1] + fc.mu3 * s2e
        if fc.form == "augmented":
            y = fc.r2 * (x - z_x[0]) - fc.r1 * z_x[1] + (fc.mu1 * z_e[0] + fc.mu2 * z_e[1]) / fc.mu3
        else:
            y = theta @ phi_f + e_f / fc.mu3
        X = d * X + c * np.outer(phi_f, phi_f)
        F = d * F + c * phi_f * y
        theta = np.linalg.solve(X, F)
        dt = h / substeps

        def f(s):
            return np.array([s[1], theta @ _twin_phi(s[0], s[1], u_e)])

        s = np.array([w1, w2])
        for _ in range(substeps):
            k1 = f(s)
            k2 = f(s + 0.5 * dt * k1)
            k3 = f(s + 0.5 * dt * k2)
            k4 = f(s + dt * k3)
            s = s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        w1, w2 = s
        phi_right = _twin_phi(w1, w2, u_e)
        z_p = z_p @ Ad.T + np.outer(phi_left, B0) + np.outer(phi_right, B1)
        out.append(theta.copy())
    return np.array(out)


@pytest.mark.parametrize("form", ["augmented", "error"])
def test_kernel_matches_a_numpy_twin(form):
    """200 samples: the estimates move by orders of magnitude there, the worst case for rounding."""
    cfg, raw = _ideal("servo-benchmark", duration=0.2)
    log = servoid.simulate(cfg)
    fc = _gains(raw, form=form)
    hist = _run(_estimator(cfg, log.sample_time, fc), log)
    ref = _twin(log, fc, cfg.theta0(), cfg.controller.kp, cfg.controller.kd, log.sample_time)
    # normwise per sample (a component crossing zero has no relative error of its own)
    rel = np.max(np.max(np.abs(hist.theta - ref), axis=1) / np.max(np.abs(ref), axis=1))
    # the kernel's L D L^T factors are updated (rank one per sample), not refactorised from X as the twin's
    # solve is: its round-off accumulates over the samples, amplified by cond(X) (1.7e-12 seen, 1e-12 before)
    assert rel < 1e-11, rel


def test_foh_matrices_match_the_closed_forms():
    Ad, Bd = foh_matrices(112.0, 6400.0, 1e-3)
    Ad2, B0, B1 = _twin_foh(112.0, 6400.0, 1e-3)
    np.testing.assert_allclose(Ad, Ad2, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Bd, np.column_stack([B0, B1]), rtol=1e-10, atol=1e-14)
    # a constant input held: B0 + B1 is the zero-order-hold column; the DC gain of H is 1
    np.testing.assert_allclose(np.linalg.solve(np.eye(2) - Ad, Bd.sum(axis=1)), [1.0, 0.0], atol=1e-12)


def test_the_filtered_regression_is_exact_at_the_true_parameters():
    """(F6): with theta_hat = theta (held) the augmented target equals theta . phi_f up to the
    first-order-hold interpolation of the positions (a few 1e-4 of the target)."""
    cfg, raw = _ideal("servo-benchmark", duration=5.0)
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)
    fc = FilteredConfig(mu1=0.02 * 87.0, mu2=0.02 * 9.05, mu3=0.02, lam=1.0, P0=1e-14, r1=28.0, r2=400.0)
    est = FilteredProposedIdentifier(cfg.plant.phi, log.sample_time, fc, truth, controller=cfg.controller)
    hist = _run(est, log, diagnostics=True)
    theta_before = np.vstack([truth, hist.theta[:-1]])
    phi_f = hist.extras["phi"]
    y_aug = np.sum(theta_before * phi_f, axis=1) + hist.extras["e_f"] / fc.mu3 + hist.extras["swap"]
    resid = y_aug - phi_f @ truth
    assert np.max(np.abs(hist.extras["eps1"])) < 1e-10
    assert np.max(np.abs(resid)) < 1e-3 * np.sqrt(np.mean(y_aug ** 2))


def test_information_matrix_stays_positive_definite():
    cfg, raw = _ideal("servo-benchmark", duration=5.0)
    log = servoid.simulate(cfg)
    est = _estimator(cfg, log.sample_time, _gains(raw))
    hist = _run(est, log, diagnostics=True)
    assert np.all(hist.info_min[hist.active] > 0)
    np.testing.assert_array_equal(est.info.X, est.info.X.T)
    np.linalg.cholesky(est.info.X)


@pytest.mark.parametrize("bad, key", [
    ({"mu1": -1.0}, "mu1"), ({"mu2": float("nan")}, "mu2"), ({"mu3": 0.0}, "mu3"), ({"lam": 1.5}, "lam"),
    ({"T": 0.0}, "T"), ({"P0": -1.0}, "P0"), ({"r1": 0.0}, "r1"), ({"r2": -400.0}, "r2"),
    ({"substeps": 0}, "substeps"), ({"warmup": -0.1}, "warmup"), ({"form": "exact"}, "form"),
    ({"mu3": "x"}, "mu3"),
])
def test_bad_gains_raise_config_error(bad, key):
    with pytest.raises(ConfigError) as info:
        FilteredConfig(**{"mu1": 7.83, "mu2": 0.4525, "mu3": 0.02, **bad})
    assert info.value.key == f"identifier.proposed-filtered.{key}"


def test_weights_are_all_given_or_all_from_the_scale_free_rule():
    with pytest.raises(ConfigError) as info:
        FilteredConfig(mu1=7.83)
    assert info.value.key == "identifier.proposed-filtered.mu2"
    cfg, raw = _ideal("servo-benchmark")
    log = servoid.simulate(cfg)
    est = _estimator(cfg, log.sample_time, FilteredConfig())
    # this variant's rule mu1 = 2 b0 kp, mu2 = 2 (a0 + b0 kd), mu3 = 1 (b0 = 43.5, a0 = 0.175 from theta0, kp = 1,
    # kd = 0.1), not the published method's (9, 5)
    np.testing.assert_allclose(est.weights, (87.0, 9.05, 1.0), rtol=1e-12)
    hist = _run(est, log)
    err = 100 * (hist.theta[-1] - np.array(cfg.plant.theta)) / np.array(cfg.plant.theta)
    assert np.max(np.abs(err)) < 1.0, err


def test_bad_estimator_arguments_raise_config_error():
    cfg, _ = _ideal("servo-benchmark", duration=0.1)
    with pytest.raises(ConfigError, match="proposed-filtered.r2"):
        _estimator(cfg, 1e-2, FilteredConfig(r2=6400.0))            # sqrt(r2) h = 0.8
    with pytest.raises(ConfigError, match="proposed-filtered.P0"):
        _estimator(cfg, 1e-3, FilteredConfig(P0=[1.0, 2.0]))        # 4 parameters
    with pytest.raises(ConfigError, match="theta0"):
        FilteredProposedIdentifier(cfg.plant.phi, 1e-3, FilteredConfig(), [1.0], controller=cfg.controller)
    with pytest.raises(ConfigError):
        FilteredProposedIdentifier(cfg.plant.phi, 1e-3, {"mu1": 1.0}, cfg.theta0(), controller=cfg.controller)


def test_the_defaults_are_derived_from_the_loop_and_a_users_values_are_kept():
    """Neither r1 nor r2 given: the filter at five times the loop's natural frequency as theta0 and the PD gains
    place it (damping 0.7, at most 0.5 / h); P0 = 1e2 diag(theta0^2) times the prior's unit scale; a user's filter
    and P0 are kept."""
    from servoid.assembly import method_gains, prior_scale
    from servoid.estimators.defaults import loop_frequency, relative_covariance

    cfg = config_from("servo-benchmark")
    wn, _ = loop_frequency(cfg.plant.phi, cfg.theta0(), cfg.controller.kp, cfg.controller.kd)
    g = method_gains(cfg, "proposed-filtered", 1e-3)
    assert g.natural_frequency == pytest.approx(5 * wn, rel=1e-12) and g.damping == pytest.approx(0.7, rel=1e-12)
    np.testing.assert_allclose(g.P0, relative_covariance(cfg.theta0(), 1e2 * prior_scale(cfg)), rtol=1e-12)
    # a fast loop: the filter stops at sqrt(r2) h = 0.5
    fast = config_from("servo-benchmark", controller={"kp": 1e4, "kd": 10.0})
    assert method_gains(fast, "proposed-filtered", 1e-3).natural_frequency == pytest.approx(500.0, rel=1e-12)
    mine = config_from("servo-benchmark", **{"identifier.proposed-filtered": {"r1": 112.0, "r2": 6400.0, "P0": 1e4}})
    g = method_gains(mine, "proposed-filtered", 1e-3)
    assert (g.r1, g.r2, g.P0) == (112.0, 6400.0, 1e4)


def test_the_defaults_keep_a_zoo_plant_that_the_previous_ones_lost():
    """Zoo seed 1's duffing-017 (a tuning plant, ``docs/derivative-free.md``), its record cut to 15 s: the previous
    defaults (the published method's weights (9, 5), a fixed 80 rad/s filter, P0 = 1e4 diag(theta0^2)) end 224 %
    off, the present ones within 0.2 % (0.10 %).  The weights alone make most of the difference here: with the
    previous filter and P0 they end at 0.09 % too (the filter and P0 were chosen on the zoo as a whole)."""
    from servoid.experiments.zoo import draw_plants
    from servoid.io.config import parse_config

    plant = draw_plants(18, 1)[17]
    assert plant.name == "duffing-017"
    raw = copy.deepcopy(plant.raw)
    raw.setdefault("identifier", {})["uncertainty"] = "none"
    raw["simulation"]["duration"] = 15.0
    cfg = parse_config(copy.deepcopy(raw))
    log = servoid.simulate(cfg)
    truth = np.array(cfg.plant.theta)

    def worst(config):
        return float(np.max(np.abs(servoid.identify(log, config, "proposed-filtered").theta / truth - 1)) * 100)

    from servoid.estimators.defaults import output_error_weights, relative_covariance
    old = copy.deepcopy(raw)
    weights = output_error_weights(cfg.plant.phi, cfg.theta0(), cfg.controller.kp, cfg.controller.kd, (9.0, 5.0))
    old["identifier"]["proposed-filtered"] = {**weights, "r1": 112.0, "r2": 6400.0,
                                              "P0": relative_covariance(cfg.theta0(), 1e4)}
    assert worst(parse_config(old)) > 50.0
    assert worst(cfg) < 0.2


def test_the_published_method_keeps_its_weights_and_a_half_given_filter_keeps_the_class_value():
    """The variant's (2, 2) rule leaves ``proposed``'s (9, 5) alone; a section that names only one of r1, r2 gets
    no derived filter (the other keeps its class value); a model without a linear input term gets the paper's
    weights and the fixed 80 rad/s filter."""
    from servoid.assembly import build_estimator, method_gains
    from servoid.estimators.defaults import filtered_filter, loop_scales, output_error_weights
    from servoid.models.terms import Regressor

    plain = config_from("mass-spring-coulomb")
    w = output_error_weights(plain.plant.phi, plain.theta0(), plain.controller.kp, plain.controller.kd)
    b0, a0 = loop_scales(plain.plant.phi, plain.theta0())
    mu1 = 9 * b0 * plain.controller.kp
    # this loop is lightly damped: the weights' polynomial is held at its damping floor (test_proposed.py)
    assert (w["mu1"], w["mu2"]) == pytest.approx((mu1, max(5 * (a0 + b0 * plain.controller.kd), 2.4 * mu1 ** 0.5)))
    est = build_estimator(plain, 1e-3, "proposed-filtered")
    assert est.weights == pytest.approx((2 * b0 * plain.controller.kp, 2 * (a0 + b0 * plain.controller.kd), 1.0))
    half = config_from("servo-benchmark", **{"identifier.proposed-filtered": {"r2": 900.0}})
    g = method_gains(half, "proposed-filtered", 1e-3)
    assert (g.r1, g.r2) == (FilteredConfig.r1, 900.0)
    cubic = Regressor.parse(["-velocity", "input^3"])
    assert filtered_filter(cubic, [1.0, 10.0], 1.0, 0.1, 1e-3) == {}
    assert output_error_weights(cubic, [1.0, 10.0], 1.0, 0.1, (2.0, 2.0))["mu3"] == 0.02      # the paper's
