"""Review r1: the sweep, tune, validate and demo commands on a user's own plants (defects found and fixed)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import servoid
from servoid.cli import main

SRC = str(Path(servoid.__file__).resolve().parent.parent)


def test_python_dash_m_servoid_runs_the_cli():
    # README and the review brief run `python -m servoid ...`; without __main__.py it was "No module named
    # servoid.__main__; 'servoid' is a package and cannot be directly executed"
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-m", "servoid", "--help"], capture_output=True, text=True, env=env,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert "sweep" in out.stdout and "tune" in out.stdout
