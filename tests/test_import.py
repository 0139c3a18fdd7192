"""Start-up: importing servoid loads no numba, scipy.signal or matplotlib and compiles nothing;
numba is imported on the first kernel call (``servoid._jit``), the kernels compiled lazily."""

import pickle
import subprocess
import sys

import pytest
from conftest import JIT_DISABLED

HEAVY = ("numba", "scipy.signal", "matplotlib")

#: prints the heavy modules loaded so far
PROBE = f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"


def _run(code: str) -> list[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()


@pytest.mark.parametrize("module", ["servoid", "servoid.cli"])
def test_import_loads_no_heavy_dependency_and_identify_still_works(module):
    code = (f"import sys\nimport {module}\n" + PROBE
            + "import servoid\n"
              "raw = servoid.load_config(servoid.example_path('servo-benchmark')).raw\n"
              "raw['simulation']['duration'] = 2.0\n"
              "raw['identifier']['uncertainty'] = 'none'\n"
              "from servoid.io.config import parse_config\n"
              "cfg = parse_config(raw)\n"
              "res = servoid.identify(servoid.simulate(cfg), cfg)\n"
              "import numpy as np\n"
              "print(bool(np.all(np.isfinite(res.theta))), res.method)\n" + PROBE)
    before, identified, after = _run(code)
    assert before == "[]", (f"import {module} loaded {before}: decorate kernels with servoid._jit.njit, import scipy "
                            "inside the functions that use it (docs/architecture.md)")
    assert identified == "True proposed"
    # the same probe sees numba once a kernel has run (through the JIT or its pure-Python path)
    assert "'numba'" in after


def test_identify_after_a_lazy_import_equals_the_kernels_loaded_first():
    # the placeholders change nothing: loading numba first (every kernel a dispatcher from the start)
    # gives the same estimates bit for bit
    code = ("import sys\nimport servoid\n{load}"
            "raw = servoid.load_config(servoid.example_path('servo-benchmark')).raw\n"
            "raw['simulation']['duration'] = 2.0\n"
            "raw['identifier']['uncertainty'] = 'none'\n"
            "from servoid.io.config import parse_config\n"
            "cfg = parse_config(raw)\n"
            "print(servoid.identify(servoid.simulate(cfg), cfg).theta.tobytes().hex())\n")
    lazy = _run(code.format(load=""))
    eager = _run(code.format(load="import servoid._jit\nservoid._jit.load()\n"))
    assert lazy == eager


def test_load_gives_every_kernel_its_dispatcher():
    code = ("import sys, gc, servoid, servoid.experiments, servoid.derivatives, servoid.estimators\n"
            "from servoid import _jit\n"
            "from servoid.estimators.registry import METHODS\n"
            "import servoid.control.pd as pd, servoid.estimators.kernels as ek\n"
            "print(_jit.loaded(), type(pd.pd_output).__name__)\n"
            "_jit.load()\n"
            "print(_jit.loaded(), isinstance(pd.pd_output, _jit.LazyKernel), isinstance(ek.proposed_step, _jit.LazyKernel),"
            " type(ek.new_proposed_state).__name__)\n"
            "k = METHODS['proposed'].kernel\n"
            "print(isinstance(k, _jit.LazyKernel), k.dispatcher is ek.proposed_step, len(_jit._PENDING))\n")
    before, after, registry = _run(code)
    assert before == "False LazyKernel"
    # module-level names became dispatchers; the plain function behind new_proposed_state_jit stayed
    assert after == "True False False function"
    held, same, n = registry.split()
    # a placeholder held by the registry forwards to the dispatcher of its module
    assert held == "True" and same == "True" and int(n) >= 10


@pytest.mark.skipif(JIT_DISABLED, reason="without the JIT there is nothing to compile")
def test_load_compiles_no_kernel():
    code = ("import gc, servoid, servoid.experiments, servoid.derivatives, servoid.estimators, servoid._jit\n"
            "servoid._jit.load()\n"
            "from numba.core.registry import CPUDispatcher\n"
            "ds = [o for o in gc.get_objects() if isinstance(o, CPUDispatcher)]\n"
            "print(len(ds), sum(bool(d.signatures) for d in ds))")
    kernels, compiled = map(int, _run(code)[0].split())
    assert compiled == 0 and kernels >= 10


def test_a_compiled_function_can_call_a_placeholder():
    # numba types a placeholder held outside servoid's modules as its dispatcher
    code = ("import numpy as np, servoid\n"
            "from servoid._jit import LazyKernel, load\n"
            "from servoid.control.kernels import pd_output\n"
            "assert isinstance(pd_output, LazyKernel)\n"
            "load()\n"
            "import numba\n"
            "@numba.njit\n"
            "def twice(cfg, mem):\n"
            "    return pd_output(cfg, mem, 0.0, 0.0, 1.0, 0.0, 0.0, 0.01) * 2.0\n"
            "cfg = np.array([3.0, 0.5, 0.0, 0.0, 0.0])\n"
            "print(twice(cfg, np.full(2, np.nan)), pd_output(cfg, np.full(2, np.nan), 0.0, 0.0, 1.0, 0.0, 0.0, 0.01))\n")
    twice, once = map(float, _run(code)[0].split())
    assert twice == 2.0 * once == 6.0


def test_a_placeholder_pickles_to_itself():
    from servoid._jit import LazyKernel
    from servoid.estimators.registry import METHODS

    k = METHODS["proposed"].kernel
    assert isinstance(k, LazyKernel)
    assert pickle.loads(pickle.dumps(k)) is k


def test_a_changed_kernel_module_drops_the_package_s_cached_kernels(tmp_path):
    """numba checks a cached kernel against its own file only; a kernel that inlined a function of another file
    would be loaded stale after that file changed.  The package's digest of its kernel modules catches it: an
    edit of a kernel module removes every cached kernel, an edit elsewhere and an unchanged tree keep them."""
    from servoid._jit import STAMP, drop_stale_caches

    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    (pkg / "sub" / "kernels.py").write_text("@njit(cache=True)\ndef step(x):\n    return x\n")
    (pkg / "cli.py").write_text("def main():\n    pass\n")

    def cache_files():
        for name in ("step-1.py311.nbi", "step-1.py311.1.nbc"):
            (pkg / "sub" / "__pycache__" / name).write_bytes(b"compiled")
        (pkg / "sub" / "__pycache__" / "kernels.cpython-311.pyc").write_bytes(b"bytecode")

    cache_files()
    assert drop_stale_caches(pkg) == 2                 # no digest yet: the caches are of unknown sources
    assert (pkg / STAMP).exists() and (pkg / "sub" / "__pycache__" / "kernels.cpython-311.pyc").exists()
    cache_files()
    assert drop_stale_caches(pkg) == 0                 # unchanged
    (pkg / "cli.py").write_text("def main():\n    return 1\n")
    assert drop_stale_caches(pkg) == 0                 # not a kernel module
    (pkg / "sub" / "kernels.py").write_text("@njit(cache=True)\ndef step(x):\n    return 2 * x\n")
    assert drop_stale_caches(pkg) == 2                 # a kernel module changed: every cached kernel goes
    assert not list(pkg.rglob("*.nb[ic]"))
    assert drop_stale_caches(pkg) == 0
