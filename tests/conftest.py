import copy
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import servoid  # noqa: E402
from servoid.io.config import parse_config  # noqa: E402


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
