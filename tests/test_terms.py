import math

import numpy as np
import pytest
from naive import regressor as naive_regressor

from servoid.errors import TermError
from servoid.models import Regressor, parse_term
from conftest import slow_without_jit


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
        ("-velocity*abs(velocity)", 0.0, -1.5, 0.0, 2.25),
        ("-abs(velocity)*velocity", 0.0, 1.5, 0.0, -2.25),
        ("0.5*velocity^2*sign(velocity)", 0.0, -2.0, 0.0, -2.0),
        ("position*cos(2*position)", 0.3, 0.0, 0.0, 0.3 * math.cos(0.6)),
        ("-tanh(10*velocity)*velocity^2", 0.0, 0.1, 0.0, -math.tanh(1.0) * 0.01),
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


def test_a_product_of_a_power_and_a_function_of_one_signal_is_a_term(rng):
    """A quadratic drag ``d v |v|`` (a fan, a propeller, a fluid damper) was refused ("a product of signals is not a
    term"), so its plant could not be modelled.  A power of a signal times a function of the same signal, in either
    order, is now a term: the kernel, its column twin and the written-out twin agree to the last bit (the column
    twin and the kernel) and to rounding (the written-out one); a product of two signals is still refused and says
    it cannot be written."""
    reg = Regressor.parse(["-velocity*abs(velocity)", "-abs(velocity)*velocity^2", "-velocity^3*sign(velocity)",
                           "position*cos(0.5*position)", "-tanh(10*velocity)*velocity", "atan(2*input)*input^2"])
    assert [t.power for t in reg.terms] == [2, 3, 4, 2, 2, 3]
    x, v, u = 3.0 * rng.normal(size=(3, 200))
    cols = reg(x, v, u)
    exact = [0, 1, 2]           # no transcendental function (numpy's vector tanh or cos may round otherwise)
    for k in range(200):
        assert np.array_equal(cols[k, exact], reg(x[k], v[k], u[k])[exact])
        np.testing.assert_allclose(cols[k], reg(x[k], v[k], u[k]), rtol=1e-15, atol=1e-15)
        np.testing.assert_allclose(cols[k], naive_regressor(reg.codes, reg.params, x[k], v[k], u[k]), rtol=1e-14,
                                   atol=1e-14)
    np.testing.assert_allclose(cols[:, 0], -v * np.abs(v), rtol=1e-15)
    np.testing.assert_allclose(cols[:, 3], x * np.cos(0.5 * x), rtol=1e-15)
    for bad in ("velocity*sign(position)", "-input*cos(position)"):
        with pytest.raises(TermError, match="a product reads one signal in both factors.*cannot be written as a term"):
            parse_term(bad)


def test_proportional_products_are_refused_as_one_column():
    """``velocity*abs(velocity)`` and ``velocity^2*sign(velocity)`` are the same column (v |v|): a model with both
    can never separate their parameters, and is refused as two terms that are the same function are."""
    from servoid.errors import ConfigError
    from servoid.models.plant import Plant

    for pair in (["-velocity*abs(velocity)", "-velocity^2*sign(velocity)"],
                 ["-velocity*abs(velocity)", "-abs(2*velocity)*velocity"],
                 ["abs(velocity)", "velocity*sign(velocity)"]):
        with pytest.raises(ConfigError, match="the same function of the same signal"):
            Plant(("p", "q"), tuple(pair))
    Plant(("p", "q"), ("-abs(velocity)", "-velocity*abs(velocity)"))      # |v| and v |v|: two columns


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
    ("velocity*abs(velocity)*velocity", "a product is a power of the signal times one function of it"),
    ("1+position", "a sum is several terms, one parameter each"),
    ("-sin(position + 0.1)", "a function reads scale*signal only: an offset inside it (sin(position + 0.1)) is not "
                             "a term; sin(x + c) = cos(c) sin(x) + sin(c) cos(x) is two terms, -sin(position) and "
                             "-cos(position)"),
    ("exp(position)", "'exp' is neither a signal nor a function"),
    # a friction written with its sign inside was told of an offset inside the function, a coefficient without its
    # '*' of a misspelt 'elocity'
    ("-tanh(-50*velocity)", "a function's scale and signal are unsigned: the sign goes in front"),
    ("cos(-position)", "a function's scale and signal are unsigned"),
    ("-tanh(50 velocity)", "a coefficient or a scale multiplies with '*' (50*velocity)"),
    ("-2sin(position)", "a coefficient or a scale multiplies with '*'"),
    ("-tanh(velocity/0.02)", "a scale is a factor: write velocity/0.02 as 50*velocity"),
    # a gear's scale written as a division was told the example above, not its own factor
    ("-sin(position/50)", "a scale is a factor: write position/50 as 0.02*position"),
    ("-tanh(velocity/4e-3)", "a scale is a factor: write velocity/4e-3 as 250*velocity"),
    ("-sin(position/0)", "a scale is a factor: write velocity/0.02 as 50*velocity"),
    ("-2*-velocity", "a term has one sign, in front"),
    # a product's function read the same way: a signed signal or an offset inside it was told to put the coefficient
    # first; an exponent's sign is no offset
    ("-velocity*abs(-velocity)", "a function's scale and signal are unsigned: the sign goes in front"),
    ("-velocity*abs(velocity + 0.1)", "a function reads scale*signal only: an offset inside it"),
    ("velocity*tanh(1e+3*velocity)*velocity", "a product is a power of the signal times one function of it"),
    # a drag written as on paper got the grammar alone
    ("-velocity*|velocity|", "an absolute value is a function: write |velocity| as abs(velocity)"),
    ("-0.5*v*|v|", "write 'v' as 'velocity'; an absolute value is a function: write |v| as abs(v)"),
])
def test_a_malformed_term_says_what_is_wrong_in_it(bad, hint):
    with pytest.raises(TermError) as exc:
        parse_term(bad)
    assert f"is not understood: {hint}" in str(exc.value) or f"; {hint}" in str(exc.value)
    assert "Allowed:" in str(exc.value)


@slow_without_jit
def test_a_plant_with_quadratic_drag_is_identified_by_every_main_method():
    """A pendulum in a fluid, ``x'' = -a v - d v |v| - c sin x + b u``: simulated and identified with the defaults,
    every main method ends within 1 % of each parameter (the drag term could not be written before)."""
    import copy

    import servoid
    from servoid.io.config import parse_config

    from conftest import drag_pendulum_raw

    raw = drag_pendulum_raw(12.0)
    raw["identifier"]["uncertainty"] = "none"
    cfg = parse_config(copy.deepcopy(raw))
    log = servoid.simulate(cfg)
    truth = np.array(raw["plant"]["theta"])
    for method in ("proposed", "rls", "batch-ls"):
        theta = servoid.identify(log, cfg, method).theta
        assert np.max(np.abs(theta - truth) / truth) < 0.01, (method, theta)


def test_the_bounds_of_a_products_slope_hold(rng):
    """The observer's substep bound and the Lyapunov margin's Lipschitz constant of a product ``z^k f(s z)`` bound
    its slope, measured by differences, and the compiled bound equals its written-out twin."""
    from naive import observer_substeps as naive_observer_substeps

    from servoid.diagnostics import lipschitz_constant
    from servoid.estimators.observer_kernels import observer_substeps

    texts = ["velocity*abs(velocity)", "velocity^2*sign(velocity)", "position*cos(3*position)",
             "position^2*atan(2*position)", "velocity*tanh(5*velocity)"]
    R = 1.7
    z = np.linspace(-R, R, 20001)
    for text in texts:
        t = parse_term(text)
        col = Regressor((t,))
        zs = (z, 0 * z, 0 * z) if t.signal == 0 else (0 * z, z, 0 * z)
        f = col(*zs)[:, 0]
        slope = np.max(np.abs(np.diff(f) / np.diff(z)))
        assert slope <= lipschitz_constant(t, R) * (1 + 1e-9), text
    reg = Regressor.parse(texts)
    for _ in range(200):
        theta = rng.normal(size=len(texts)) * 10
        x, v = rng.normal(scale=3.0, size=2)
        h = float(rng.choice([1e-3, 5e-3]))
        assert observer_substeps(theta, reg.codes, reg.params, x, v, 120.0, 3600.0, h) == \
            naive_observer_substeps(theta, reg.codes, reg.params, x, v, 60.0, h)


@pytest.mark.parametrize("text, said", [
    # 'scale 0 makes the function constant; write velocity^1 times a number': sin(0) is 0, the term is 0
    ("velocity*sin(0*velocity)", "scale 0 makes the term identically zero (sin(0) = 0)"),
    ("-velocity*abs(0*velocity)", "scale 0 makes the term identically zero (abs(0) = 0)"),
    ("velocity*cos(0*velocity)", "cos(0) = 1; write velocity instead"),
    ("position^2*cos(0*position)", "cos(0) = 1; write position^2 instead"),
])
def test_a_product_whose_function_has_scale_0_is_told_what_it_is(text, said):
    with pytest.raises(TermError) as exc:
        parse_term(text)
    assert said in str(exc.value)
