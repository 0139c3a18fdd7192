"""Importing servoid compiles nothing: every numba kernel is compiled lazily, on first call."""

import subprocess
import sys

import pytest
from conftest import JIT_DISABLED


@pytest.mark.skipif(JIT_DISABLED, reason="without the JIT there is nothing to compile")
def test_import_compiles_no_kernel():
    code = ("import gc, servoid, servoid.experiments, servoid.derivatives, servoid.estimators\n"
            "from numba.core.registry import CPUDispatcher\n"
            "ds = [o for o in gc.get_objects() if isinstance(o, CPUDispatcher)]\n"
            "print(len(ds), sum(bool(d.signatures) for d in ds))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    kernels, compiled = int(out[0]), int(out[1])
    assert compiled == 0 and kernels >= 10
