import math

import numpy as np
import pytest
from naive import regressor as naive_regressor

from servoid.errors import TermError
from servoid.models import Regressor, parse_term


@pytest.mark.parametrize(
    "text, x, v, u, expected",
    [
        ("-velocity", 1.0, 2.0, 3.0, -2.0),
        ("input", 1.0, 2.0, 3.0, 3.0),
        ("-sin(position)", 0.5, 0.0, 0.0, -math.sin(0.5)),
        ("-tanh(20*velocity)", 0.0, 0.01, 0.0, -math.tanh(0.2)),
        ("-sign(velocity)", 0.0, -0.3, 0.0, 1.0),
        ("-position^3", 2.0, 0.0, 0.0, -8.0),
        ("1", 9.0, 9.0, 9.0, 1.0),
        ("0.5*input", 0.0, 0.0, 4.0, 2.0),
        ("+ 2.5 * cos( 3 * position )", 1.0, 0.0, 0.0, 2.5 * math.cos(3.0)),
        ("abs(velocity)", 0.0, -4.0, 0.0, 4.0),
        ("-atan(2*velocity)", 0.0, 1.0, 0.0, -math.atan(2.0)),
        ("-1e-3*position^2", 3.0, 0.0, 0.0, -9e-3),
        ("sign(velocity)", 0.0, 0.0, 0.0, 0.0),
    ],
)
def test_term_values(text, x, v, u, expected):
    assert parse_term(text)(x, v, u) == pytest.approx(expected, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize(
    "bad",
    ["velocity*position", "exp(position)", "__import__('os')", "sin(position", "position^-1", "position^0",
     "0", "0*input", "sin(0*position)", "x", "2*", "", "sin(position)^2", "1+position", "input input"],
)
def test_malformed_terms_are_rejected_with_the_allowed_forms(bad):
    with pytest.raises(TermError) as exc:
        parse_term(bad)
    assert repr(bad) in str(exc.value)


def test_non_string_term():
    with pytest.raises(TermError):
        parse_term(3)


def test_regressor_kernel_matches_numpy_twin(rng):
    terms = ["-velocity", "input", "-sin(position)", "-tanh(20*velocity)", "1", "-position^3", "abs(input)",
             "-2*cos(0.5*position)", "-sign(velocity)", "atan(3*input)"]
    reg = Regressor.parse(terms)
    for _ in range(50):
        x, v, u = rng.normal(scale=3.0, size=3)
        got = reg(x, v, u)
        want = naive_regressor(reg.codes, reg.params, x, v, u)
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)


def test_columns_equal_scalar_evaluation(rng):
    reg = Regressor.parse(["-velocity", "input", "-sin(position)", "-tanh(20*velocity)", "1", "-position^3"])
    x, v, u = rng.normal(size=(3, 40))
    cols = reg(x, v, u)
    assert cols.shape == (40, 6)
    for k in range(40):
        np.testing.assert_allclose(cols[k], reg(x[k], v[k], u[k]), rtol=1e-14, atol=1e-15)


def test_columns_equal_the_kernel_to_the_last_bit_for_every_power(rng):
    """The column twin raises to integer powers by the kernel's repeated multiplication (not numpy's pow, which
    rounds once and can differ in the last bit from power 3 on): the batch LS and the on-line methods read the
    same numbers."""
    reg = Regressor.parse(["-position", "-position^2", "-position^3", "velocity^5", "input^9", "-sin(position)"])
    x, v, u = 3.0 * rng.normal(size=(3, 500))
    cols = reg(x, v, u)
    for k in range(500):
        assert np.array_equal(cols[k], reg(x[k], v[k], u[k]))


@pytest.mark.parametrize("bad, hint", [
    # a user writing a belt axis's model from scratch got only the grammar, whatever the slip
    ("-sinn(position)", "write 'sinn' as 'sin'"),
    ("-x'", "write \"x'\" as 'velocity'"),
    ("tanh(50*x'", "write \"x'\" as 'velocity'; its parentheses do not balance"),
    ("x''", "the acceleration is the model's left side (x'' = theta . phi), not a term"),
    ("u", "write 'u' as 'input'"),
    ("-Position", "write 'Position' as 'position'"),
    ("-velocity*abs(velocity)", "a term reads one signal once: a product of signals"),
    ("1+position", "a sum is several terms, one parameter each"),
    ("-sin(position + 0.1)", "a function reads scale*signal only: an offset inside it (sin(position + 0.1)) is not "
                             "a term; sin(x + c) = cos(c) sin(x) + sin(c) cos(x) is two terms, -sin(position) and "
                             "-cos(position)"),
    ("exp(position)", "'exp' is neither a signal nor a function"),
])
def test_a_malformed_term_says_what_is_wrong_in_it(bad, hint):
    with pytest.raises(TermError) as exc:
        parse_term(bad)
    assert f"is not understood: {hint}" in str(exc.value) or f"; {hint}" in str(exc.value)
    assert "Allowed:" in str(exc.value)
