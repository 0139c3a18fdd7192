"""``Identification.table()``: what the terminal shows is honest about what it does not know."""

import numpy as np

from servoid.estimators.base import EstimatorHistory
from servoid.result import Identification


def _result(theta, std=None, truth=None, physical=None, physical_std=None):
    theta = np.asarray(theta, dtype=float)
    n = 10
    nan = np.full(n, np.nan)
    hist = EstimatorHistory(np.tile(theta, (n, 1)), nan, np.ones(n, dtype=bool), nan, nan, nan)
    return Identification("proposed", "Proposed", ("a", "b", "beta"), theta, 0.5 * theta,
                          None if truth is None else np.asarray(truth, dtype=float), np.arange(n) * 1e-3, hist, {},
                          std=None if std is None else np.asarray(std, dtype=float), warnings=["w"],
                          physical=physical, physical_std=physical_std)


def test_a_small_error_is_not_printed_as_zero():
    """batch-ls on the servo benchmark: an error of 8e-5 % was printed 0.000 (and -0.000)."""
    r = _result([13.20001, 87.0, 1.0], [0.1, 0.1, 0.1], truth=[13.2, 87.0, 1.0 + 1e-6])
    rows = {line.split()[0]: line.split() for line in r.table().splitlines()[2:5]}
    assert rows["a"][-1] == "7.6e-05" and rows["b"][-1] == "0.000" and rows["beta"][-1] == "-0.0001"


def test_a_true_value_of_zero_gives_the_absolute_error():
    r = _result([0.35, 87.0, -0.000896205], [0.1, 0.1, 0.0016], truth=[0.35, 87.0, 0.0])
    text = r.table()
    assert "error % is nan where the true value is 0 (beta: estimate - true = -0.0008962)" in text


def test_physical_parameters_without_their_std_say_so():
    r = _result([0.35, 87.0, 0.5], [0.1, 0.1, 0.1], physical={"M": 2.0, "Fv": 0.7, "offset": -1.0})
    text = r.table()
    assert "physical parameters (no std:" in text and "(std " not in text
    r = _result([0.35, 87.0, 0.5], [0.1, 0.1, 0.1], physical={"M": 2.0, "Fv": 0.7, "offset": -1.0},
                physical_std={"M": 0.01, "Fv": 0.02})                     # one missing: said, not a KeyError
    lines = r.table().splitlines()
    assert "physical parameters:" in lines
    assert any(line.split()[:2] == ["offset", "-1"] and "std not given" in line for line in lines)
    assert any(line.split()[0] == "M" and "(std 0.01)" in line for line in lines)


def test_physical_parameters_of_a_result_without_any_std_claim_nothing_about_it():
    """``uncertainty = "none"``: no std anywhere, so no note about one not propagated."""
    r = _result([0.35, 87.0, 0.5], physical={"M": 2.0, "Fv": 0.7, "offset": -1.0})
    assert "physical parameters:" in r.table().splitlines() and "std" not in r.table()


def test_a_result_that_was_not_assessed_says_so():
    """``uncertainty = "none"``: the table had no std column and no warning, and passed for a checked result."""
    r = _result([0.35, 87.0, 0.5])
    r.settings["assessment"] = {"uncertainty": "none"}
    r.warnings.clear()
    assert r.table().splitlines()[-1].startswith("not assessed: no std and no checks")
    checked = _result([0.35, 87.0, 0.5], [0.1, 0.1, 0.1])
    checked.settings["assessment"] = {"uncertainty": "twins"}
    assert "not assessed" not in checked.table()
