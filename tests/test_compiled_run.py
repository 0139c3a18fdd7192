"""``run`` through a compiled loop of the method's step is still exactly ``reset()`` and a loop of ``update``.

Every on-line method (its state lives in arrays) and the algebraic and Jacobi differentiators run a whole record in one compiled loop (``_run_kernel``, ``_run_record``).  Checked here
against the Python loop of ``update``, field by field and bit for bit: the estimates, the error, the active
flags, the regressor and target the assessment reads; the state it leaves (``update`` continues from it);
the samples it hands back to Python (a diverged estimation system, a refused update, a non-finite
position) with the same reasons and errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import servoid
from servoid.assembly import build_estimator, inputs_for
from servoid.derivatives import AlgebraicDifferentiator, JacobiDifferentiator
from servoid.errors import ServoidError

from conftest import config_from

METHODS = ["proposed", "rmc", "matched", "proposed-corrected", "proposed-filtered", "rls", "kalman", "gradient",
           "normalized-gradient"]
#: (example, method, sections): the data stages of the regression methods (filter, direct, delayed for friction;
#: friction on the observer's velocity, with and without its growing memory)
STAGES = [("mass-spring-coulomb", "rls", {"identifier.differentiator": {"kind": "auto"}}),
          ("mass-spring-coulomb", "kalman", {"identifier.differentiator": {"kind": "auto"}}),
          ("mass-spring-coulomb", "rls", {"identifier.differentiator": {"kind": "auto"},
                                          "identifier.rls": {"memory_exponent": 0.0}}),
          ("mass-spring-coulomb", "kalman", {"identifier.differentiator": {"kind": "auto"},
                                             "identifier.kalman": {"memory_exponent": 0.0}}),
          ("mass-spring-coulomb", "rls", {"identifier.differentiator": {"kind": "auto"},
                                          "identifier.rls": {"velocity": "source"}}),
          ("mass-spring-coulomb", "rls", {}),
          ("servo-benchmark", "rls", {"identifier.rls": {"filter": "none"}}),
          ("servo-benchmark", "kalman", {"identifier.kalman": {"filter": "none"}}),
          ("servo-benchmark", "normalized-gradient", {"identifier.normalized-gradient": {"filter": "none"}}),
          ("mass-spring-coulomb", "normalized-gradient", {"identifier.differentiator": {"kind": "auto"}})]


def _columns(method, example="servo-benchmark", **sections):
    # rls and kalman wait 1.38 s for their filter's start-up: a longer record for them
    cfg = config_from(example, simulation={"duration": 3.0 if method in ("rls", "kalman") else 2.0}, **sections)
    log = servoid.simulate(cfg)
    est = build_estimator(cfg, log.sample_time, method)
    vel, acc, rv = inputs_for(log, cfg, est)
    return est, [np.array(c, dtype=float) for c in (log.position, vel, acc, log.input, log.reference, rv)]


def _loop(est, cols, start=0):
    """What ``run`` records, by ``update`` per sample (from the estimator's current state)."""
    n = len(cols[0]) - start
    theta, error = np.empty((n, est.p)), np.empty(n)
    phi, target = np.full((n, est.p), np.nan), np.full(n, np.nan)
    for j in range(n):
        theta[j] = est.update(*(float(c[start + j]) for c in cols))
        error[j] = est.error
        if not math.isnan(est.error):
            phi[j], target[j] = est.update_regressor, est.target
    return theta, error, phi, target


def _assert_same(hist, rows):
    theta, error, phi, target = rows
    np.testing.assert_array_equal(hist.theta, theta)
    np.testing.assert_array_equal(hist.error, error)
    np.testing.assert_array_equal(hist.active, ~np.isnan(error))
    np.testing.assert_array_equal(hist.extras["phi"], phi)
    np.testing.assert_array_equal(hist.extras["target"], target)


@pytest.mark.parametrize("method", METHODS)
def test_compiled_run_records_what_the_loop_of_update_records(method):
    est, cols = _columns(method)
    n = len(cols[0])
    outs = (np.empty((n, est.p)), np.empty(n), np.full((n, est.p), np.nan), np.full(n, np.nan))
    assert est._run_kernel(0, cols, outs)[0] == n          # the compiled loop ran the whole record
    hist = est.run(*cols)
    last = (est.error, est.target)
    est.reset()
    rows = _loop(est, cols)
    _assert_same(hist, rows)
    assert hist.active.sum() > 0.5 * len(cols[0])
    np.testing.assert_array_equal([last[0], last[1]], [est.error, est.target])


def test_unrecorded_diagnostics_are_read_only_nan_views():
    """Without ``diagnostics`` the three information columns are not recorded: read-only NaN views that cost no
    memory, so that a write raises; a copy of the history gives each an array of its own; with ``diagnostics``
    each is recorded."""
    import copy

    est, cols = _columns("proposed")
    hist = est.run(*cols)
    for col in (hist.info_min, hist.info_cond, hist.R_min):
        assert col.shape == (len(cols[0]),) and np.isnan(col).all() and col.strides == (0,)
        with pytest.raises(ValueError, match="read-only"):
            col[0] = 1.0
    dup = copy.deepcopy(hist)
    dup.info_min[0] = 1.0
    assert np.isnan(dup.info_cond[0]) and np.isnan(dup.R_min[0]) and np.isnan(hist.info_min[0])
    full = est.run(*cols, diagnostics=True)
    assert np.isfinite(full.info_min[full.active]).all() and np.isfinite(full.R_min[full.active]).all()
    np.testing.assert_array_equal(full.theta, hist.theta)


@pytest.mark.parametrize("example, method, sections", STAGES)
def test_compiled_regression_stages_record_what_the_loop_records(example, method, sections):
    est, cols = _columns(method, example, **sections)
    # the friction model on the auto source runs the observer unless told to read the source
    observed = example == "mass-spring-coulomb" and method in ("rls", "kalman") and \
        sections.get("identifier.differentiator", {}).get("kind") == "auto" and \
        sections.get(f"identifier.{method}", {}).get("velocity") != "source"
    assert (getattr(est, "observer", None) is not None) == observed
    hist = est.run(*cols)
    est.reset()
    _assert_same(hist, _loop(est, cols))
    assert hist.active.sum() > 0.3 * len(cols[0])


@pytest.mark.parametrize("method", METHODS)
def test_update_continues_from_the_state_run_leaves(method):
    est, cols = _columns(method)
    half = len(cols[0]) // 2
    est.run(*(c[:half] for c in cols))
    tail = _loop(est, cols, half)
    est.reset()
    whole = _loop(est, cols)
    np.testing.assert_array_equal(tail[0], whole[0][half:])
    np.testing.assert_array_equal(tail[1], whole[1][half:])


def test_a_subclass_with_a_step_of_its_own_keeps_the_python_loop():
    est, cols = _columns("proposed")

    class Damped(type(est)):
        def _step(self, *sample):
            ok = super()._step(*sample)
            self.theta *= 0.999                  # a step the compiled loop does not know
            return ok

    est.__class__ = Damped
    assert est._run_kernel(0, cols, (None,) * 4) is None
    hist = est.run(*cols)
    est.reset()
    _assert_same(hist, _loop(est, cols))


def test_a_diverging_estimation_system_is_handed_back_with_its_reason():
    # theta0 with the input gain's sign flipped: the estimation system's loop diverges
    est, cols = _columns("rmc", identifier={"theta0": [1.0, 1.0, 0.5, -40.0]})
    hist = est.run(*cols)
    reason = est.diverged
    assert reason.startswith("the estimation system diverged") and hist.diverged == reason
    est.reset()
    rows = _loop(est, cols)
    assert est.diverged == reason
    _assert_same(hist, rows)


def test_a_refused_update_raises_the_same_error():
    est, cols = _columns("proposed")
    cols[2][700] = math.inf                               # a non-finite acceleration reaches the update
    with pytest.raises(ServoidError) as compiled:
        est.run(*cols)
    est.reset()
    with pytest.raises(ServoidError) as looped:
        _loop(est, cols)
    assert str(compiled.value) == str(looped.value) and str(compiled.value).startswith("proposed: ")


def test_a_non_finite_position_raises_with_its_sample_index():
    est, cols = _columns("proposed-corrected")
    cols[0][900] = math.nan
    with pytest.raises(ServoidError, match="at sample 900"):
        est.run(*cols)


@pytest.mark.parametrize("make", [lambda h: AlgebraicDifferentiator(window=0.02, sample_time=h),
                                  lambda h: JacobiDifferentiator(window=0.04, sample_time=h, alpha=2, beta=2, N=2)])
def test_differentiators_run_the_record_as_their_update_does(make):
    h = 1e-3
    t = np.arange(3000) * h
    x = np.sin(3 * t) + 0.3 * np.cos(11 * t) + np.random.default_rng(5).normal(0, 1e-4, t.size)
    d = make(h)
    v, a = d.run(x)
    d.reset()
    rows = np.array([d.update(xi) for xi in x])
    np.testing.assert_array_equal(v, rows[:, 0])
    np.testing.assert_array_equal(a, rows[:, 1])
    # the state left behind is update's: one more sample gives the same estimate
    d2 = make(h)
    d2.run(x[:-1])
    np.testing.assert_array_equal(d2.update(x[-1]), rows[-1])
    x[1234] = math.nan
    with pytest.raises(ServoidError, match="at sample 1234"):
        make(h).run(x)


def test_a_differentiator_or_gradient_with_its_own_update_keeps_the_python_loop():
    class Halved(AlgebraicDifferentiator):
        def update(self, position):
            v, a = super().update(position)
            return 0.5 * v, a

    d = Halved(window=0.02, sample_time=1e-3)
    x = np.sin(np.arange(500) * 3e-3)
    v, _ = d.run(x)
    d.reset()
    np.testing.assert_array_equal(v, [d.update(xi)[0] for xi in x])

    est, cols = _columns("normalized-gradient")

    class Slower(type(est)):
        def _update_gain(self):
            super()._update_gain()
            self._gain *= 0.5

    est.__class__ = Slower
    assert est._run_kernel(0, cols, (None,) * 4) is None
    hist = est.run(*cols)
    est.reset()
    _assert_same(hist, _loop(est, cols))
