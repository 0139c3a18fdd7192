import copy
import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import servoid  # noqa: E402
from servoid.io.config import parse_config  # noqa: E402


#: True when the suite runs with the numba JIT disabled (the kernels' pure-Python path):
#: long runs are shortened then, the properties tested stay the same.
JIT_DISABLED = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")


@pytest.fixture(autouse=True)
def _sandwich_without_jit(monkeypatch):
    """Without the JIT each simulated twin costs seconds: the pure-Python run checks the kernels with
    the sandwich std; the twins are tested in both runs by the tests that ask for them explicitly."""
    if JIT_DISABLED:
        import servoid.assessment

        monkeypatch.setattr(servoid.assessment, "AUTO_UNCERTAINTY", "sandwich")
        # the model-corrected batch LS simulates the loop six times: on-line results are compared with the
        # plain batch LS here (the comparison with the corrected one runs in the JIT run)
        monkeypatch.setattr(servoid.assessment, "COMPARE_DERIVATIVES", "lowpass")


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


def example_raw(name: str) -> dict:
    return copy.deepcopy(servoid.load_config(servoid.example_path(name)).raw)


def config_from(name: str, **sections):
    """An example config with sections updated: config_from('duffing', simulation={'duration': 5})."""
    raw = example_raw(name)
    for sec, values in sections.items():
        if "." in sec:
            a, b = sec.split(".")
            raw.setdefault(a, {}).setdefault(b, {}).update(values)
        else:
            raw.setdefault(sec, {}).update(values)
    return parse_config(raw)


def short_example(tmp_path, name: str, duration: float = 3.0):
    """A shipped example written to ``tmp_path`` with a shorter simulation (for CLI tests)."""
    import tomli_w

    raw = example_raw(name)
    raw.setdefault("simulation", {})["duration"] = duration
    p = tmp_path / f"{name}-short.toml"
    p.write_text(tomli_w.dumps(raw))
    return str(p)
