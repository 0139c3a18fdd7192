import copy
import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import servoid  # noqa: E402
from servoid.io.config import parse_config  # noqa: E402
from servoid.parallel import limit_to_one_blas_thread  # noqa: E402

# as every servoid command and study worker does (servoid.parallel): two test processes on two cores, each
# with a BLAS thread per core, took 83 s for the suite against 63 s with one each
limit_to_one_blas_thread()


#: True when the suite runs with the numba JIT disabled (the kernels' pure-Python path):
#: long runs are shortened then, the properties tested stay the same.
JIT_DISABLED = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")


def slow_without_jit(test):
    """Marks ``test`` ``slow`` in the pure-Python run only (deselected there, run in the compiled one): an
    orchestration of many identifications (tune, sweep, every method with its twins) that would take most of a
    minute there, over kernels whose pure-Python path the kernels' own tests cover."""
    return pytest.mark.slow(test) if JIT_DISABLED else test


if JIT_DISABLED:
    # Without the JIT each simulated twin, and each closed-loop simulation of the model-corrected batch LS,
    # costs seconds: the pure-Python run checks the kernels with the sandwich std, and compares on-line
    # results with the plain low-pass batch LS; the twins and the corrected comparison are tested in both runs
    # by the tests that ask for them explicitly.  Set for the whole process (module-scoped fixtures, such as
    # the reduced paper study, run before any function-scoped one, and their worker processes fork from here).
    import servoid.assessment

    import servoid.weight_choice

    servoid.assessment.AUTO_UNCERTAINTY = "sandwich"
    servoid.assessment.COMPARE_DERIVATIVES = "lowpass"
    # and the proposed method's rule weights (the choice on twins runs the method six more times)
    servoid.weight_choice.AUTO_WEIGHTS = "rule"


def sigint_as(kind: str):
    """A ``preexec_fn`` that gives a child process SIGINT as a terminal (``"default"``: Python's KeyboardInterrupt) or
    as a script's background job (``"ignored"``) gives it, whatever this test run inherited: pytest started with
    ``&`` from a script has SIGINT ignored, its children inherit that, and a Ctrl-C test of a child then waited for
    a child that rightly ignored it."""
    import signal

    disposition = {"default": signal.SIG_DFL, "ignored": signal.SIG_IGN}[kind]
    return lambda: signal.signal(signal.SIGINT, disposition)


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


def drag_pendulum_raw(duration: float) -> dict:
    """A pendulum in a fluid, ``x'' = -a v - d v |v| - c sin x + b u``, in a loop with three sines: a quadratic
    drag, which no example has."""
    return {"plant": {"parameters": ["a", "d", "c", "b"],
                      "regressor": ["-velocity", "-velocity*abs(velocity)", "-sin(position)", "input"],
                      "theta": [0.4, 0.8, 6.0, 40.0]},
            "controller": {"kp": 2.0, "kd": 0.15, "reference_velocity": True},
            "reference": {"kind": "sines", "amplitudes": [0.8, 0.5, 0.3], "frequencies": [0.7, 1.9, 4.1]},
            "sensor": {"encoder_ppr": 4000, "seed": 3},
            "simulation": {"duration": duration, "sample_time": 0.001},
            "identifier": {"theta0": [0.6, 0.5, 8.0, 30.0]}}


def short_example(tmp_path, name: str, duration: float = 3.0):
    """A shipped example written to ``tmp_path`` with a shorter simulation (for CLI tests)."""
    import tomli_w

    raw = example_raw(name)
    raw.setdefault("simulation", {})["duration"] = duration
    p = tmp_path / f"{name}-short.toml"
    p.write_text(tomli_w.dumps(raw))
    return str(p)
