"""Property and fuzz tests: malformed input fails only with a clear servoid error; every
least-squares-type estimator keeps its information matrix symmetric positive definite and its
outputs finite for bounded inputs of any scale, any step size and forgetting factor."""

import copy
import os

import numpy as np
import pytest
from conftest import example_raw
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from servoid.errors import ServoidError
from servoid.estimators.information import InformationForm
from servoid.io.config import parse_config
from servoid.io.log import read_log_csv
from servoid.io.readers import LogOptions, read_log
from servoid.models.terms import parse_term

BASE = example_raw("servo-benchmark")
#: cases per property; SERVOID_FUZZ_EXAMPLES=3000 for a long local run
N_CASES = int(os.environ.get("SERVOID_FUZZ_EXAMPLES", "300"))
FUZZ = settings(max_examples=N_CASES, deadline=None, suppress_health_check=[HealthCheck.too_slow])

values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=10,
)


def _mutated(data):
    raw = copy.deepcopy(BASE)
    for path, value in data:
        node = raw
        for key in path[:-1]:
            if not isinstance(node, dict):
                break
            node = node.setdefault(key, {})
        if isinstance(node, dict):
            node[path[-1]] = value
    return raw


keys = st.sampled_from(["plant", "controller", "reference", "sensor", "simulation", "identifier", "log", "physical",
                        "parameters", "regressor", "theta", "kp", "kd", "saturation", "kind", "value", "amplitudes",
                        "frequencies", "encoder_ppr", "resolution", "sample_time", "duration", "method", "theta0",
                        "proposed", "mu3", "lam", "P0", "window", "differentiator", "position", "gain", "zzz"])


@FUZZ
@given(st.lists(st.tuples(st.lists(keys, min_size=1, max_size=3), values), min_size=1, max_size=4))
def test_config_parser_fails_only_with_servoid_errors(data):
    try:
        parse_config(_mutated(data))
    except ServoidError as exc:
        assert str(exc)


@FUZZ
@given(st.text(max_size=40))
def test_term_parser_never_crashes(text):
    try:
        parse_term(text)
    except ServoidError as exc:
        assert repr(text) in str(exc) or "zero" in str(exc) or "power" in str(exc) or "scale" in str(exc)


@FUZZ
@given(st.text(alphabet="0123456789.,-+eEnaifNAIF \n\rtpositionrefercvlu_x\"", max_size=300))
def test_csv_reader_fails_only_with_servoid_errors(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("fuzz") / "log.csv"
    p.write_text("t,position,reference,input\n" + text)
    try:
        log = read_log_csv(p)
        assert np.all(np.isfinite(log.position)) and np.all(np.diff(log.t) > 0)
    except ServoidError as exc:
        assert str(exc)


@FUZZ
@given(st.binary(max_size=200), st.sampled_from([".csv", ".mat", ".parquet"]))
def test_binary_garbage_fails_only_with_servoid_errors(tmp_path_factory, blob, suffix):
    p = tmp_path_factory.mktemp("fuzz") / f"log{suffix}"
    p.write_bytes(blob)
    try:
        read_log(p, LogOptions())
    except ServoidError as exc:
        assert str(exc)
    except UnicodeDecodeError:
        pytest.fail("undecodable CSV escaped as UnicodeDecodeError")


@settings(max_examples=N_CASES, deadline=None)
@given(scale=st.floats(1e-6, 1e6), h=st.floats(1e-5, 1e-1), lam=st.floats(0.5, 1.0), T=st.floats(1e-2, 10.0),
       p=st.integers(1, 6), seed=st.integers(0, 2**32 - 1))
def test_information_form_stays_spd_and_finite(scale, h, lam, T, p, seed):
    rng = np.random.default_rng(seed)
    form = InformationForm(np.eye(p) * 1e2, lam, T, h, method="fuzz")
    theta = np.zeros(p)
    form.reset(theta)
    for _ in range(300):
        phi = scale * rng.uniform(-1, 1, p)
        y = scale * rng.uniform(-1, 1)
        X_before = form.X.copy()
        if np.isnan(form.step(theta, phi, y)):
            # the documented refusal of a step that would lose definiteness: state untouched, counted
            assert form.refused >= 1 and np.array_equal(form.X, X_before)
        assert np.array_equal(form.X, form.X.T)
        assert np.all(np.isfinite(theta))
    assert np.linalg.eigvalsh(form.X)[0] > 0
