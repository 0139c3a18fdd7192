"""One rule for user-given numbers (``servoid.validators``): a boolean is never a number."""

import numpy as np
import pytest

import servoid
from servoid.derivatives import AlgebraicDifferentiator, DirtyDerivative, JacobiDifferentiator
from servoid.derivatives.config import DifferentiatorConfig
from servoid.derivatives.offline import central_difference, decimate_matlab
from servoid.estimators.batch import batch_least_squares
from servoid.validators import is_real, is_whole, number, positive, readonly, whole


@pytest.mark.parametrize("make", [
    lambda: AlgebraicDifferentiator(window=True, sample_time=1e-3),
    lambda: AlgebraicDifferentiator(window=0.4, sample_time=True),
    lambda: JacobiDifferentiator(window=True, sample_time=1e-3),
    lambda: DirtyDerivative(tau=True, sample_time=1e-3),
    lambda: central_difference(np.zeros(10), True),
    lambda: decimate_matlab(np.zeros(100), True),
])
def test_every_argument_validator_rejects_booleans(make):
    with pytest.raises(servoid.ServoidError):
        make()


@pytest.mark.parametrize("key", ["window", "tau"])
def test_the_configuration_rejects_booleans(key):
    with pytest.raises(servoid.ConfigError, match=key):
        DifferentiatorConfig(**{key: True})


def test_the_rules():
    assert is_real(1) and is_real(np.float64(0.5)) and not is_real(True) and not is_real(np.bool_(True))
    assert is_whole(3) and is_whole(np.int64(3)) and not is_whole(False) and not is_whole(3.0)
    assert positive(2, "x", "fix") == 2.0 and whole(np.int64(4), "n", 1, "fix") == 4
    with pytest.raises(servoid.ServoidError, match="x = 0: fix"):
        positive(0, "x", "fix")
    with pytest.raises(servoid.ConfigError):
        number("identifier.rls", "lam", True)
    assert number("s", "k", 0, allow_zero=True) == 0.0
    t = readonly([1, 2])
    assert t.dtype == np.float64 and not t.flags.writeable


def test_batch_arguments_reject_booleans():
    with pytest.raises(servoid.ServoidError, match="sample_time"):
        batch_least_squares(np.zeros(50), np.zeros(50), True, servoid.load_config(
            servoid.example_path("servo-benchmark")).plant.phi)
