"""Mutants of the shipped configurations and of a simulated log, as a systematic fuzz of the CLI found them: each
fails with a message that names the key (or the column and row), the value and the fix, or is read as it says."""

import pytest
from conftest import example_raw

import servoid
from servoid.io.config import parse_config


def _servo(duration: float = 2.0, **identifier):
    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = duration
    raw["identifier"].update({"uncertainty": "none", **identifier})
    return raw


@pytest.fixture(scope="module")
def servo_log():
    return servoid.simulate(parse_config(_servo()))


def test_theta0_far_off_names_the_divergence_not_the_warm_up(servo_log):
    # theta0 = [1e12, 43.5, 6.6, 0.25] for a damping of 0.35: the estimation system left the plant at its first
    # sample, and the run said the 2 s record was "shorter than the differentiator's warm-up" (a 0.7 s window)
    config = parse_config(_servo(theta0=[1e12, 43.5, 6.6, 0.25]))
    with pytest.raises(servoid.ServoidError) as exc:
        servoid.identify(servo_log, config, "proposed")
    msg = str(exc.value)
    assert "warm-up" not in msg
    assert "diverged" in msg and "before its first update" in msg and "identifier.theta0 = [1000000000000.0" in msg
    # the same start 50 % off the truth identifies
    assert servoid.identify(servo_log, parse_config(_servo()), "proposed").theta.size == 4
