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


#: a two-module kernel package: ``b.g`` inlines ``a.f`` from another file
MINI_A = "from servoid._jit import njit\n\n\n@njit(cache=True, inline='always')\ndef f(x):\n    return x + {v}\n"
MINI_B = "from servoid._jit import njit\n\nfrom .a import f\n\n\n@njit(cache=True)\ndef g(x):\n    return f(x)\n"
MINI_RUN = ("import json, servoid._jit as j\nfrom minikernels.b import g\n"
            "print(json.dumps({'g': g(1.0), **j.cache_counts(), 'stamped': j.digest_stamped(j._DISPATCHERS[-1])}))")


@pytest.mark.skipif(JIT_DISABLED, reason="no compiled kernels, no cache")
def test_an_edited_kernel_inlined_from_another_file_is_not_loaded_from_a_stale_cache(tmp_path):
    """numba checks a cached kernel against its own file only: after an edit of ``a.py`` alone it would load the
    old ``g`` (which compiled the old ``f`` in).  With the kernel-source digest in the stamp the edit recompiles."""
    import json
    import os

    pkg = tmp_path / "minikernels"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(MINI_A.format(v=1.0))
    (pkg / "b.py").write_text(MINI_B)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path)] + [p for p in sys.path if p])

    def run():
        out = subprocess.run([sys.executable, "-c", MINI_RUN], cwd=tmp_path, env=env, capture_output=True,
                             text=True, check=True).stdout
        return json.loads(out.splitlines()[-1])

    first = run()
    assert first["g"] == 2.0 and first["compiled"] == 1 and first["stamped"]
    again = run()
    assert again["g"] == 2.0 and again["compiled"] == 0 and again["from_cache"] == 1      # the cache is used
    (pkg / "a.py").write_text(MINI_A.format(v=10.0))
    (pkg / ".#a.py").symlink_to(tmp_path / "nowhere")                                    # an editor's lock file
    edited = run()
    assert edited["g"] == 11.0 and edited["compiled"] == 1                                # not the stale 2.0
    assert run()["from_cache"] == 1


#: a process where numba finds no writable place for a cache: the installed package's folder and the per-user cache
#: both read-only (a system or container install run by a service account), NUMBA_CACHE_DIR unset
NO_CACHE_RUN = ("import json, warnings\nimport numba.core.caching as c\n\n\nclass Nowhere:\n"
                "    @classmethod\n    def from_function(cls, py_func, source_path):\n        return None\n\n\n"
                "(getattr(c, 'CacheImpl', None) or c._CacheImpl)._locator_classes = [Nowhere]\n"
                "import servoid._jit as j\nfrom minikernels.b import g\n"
                "with warnings.catch_warnings(record=True) as w:\n    warnings.simplefilter('always')\n"
                "    values = [g(1.0), g(2.0)]\n"
                "print(json.dumps({'g': values, **j.cache_counts(), 'stamped': j.digest_stamped(j._DISPATCHERS[-1]), "
                "'warned': [str(x.message) for x in w if issubclass(x.category, RuntimeWarning)]}))")


@pytest.mark.skipif(JIT_DISABLED, reason="no compiled kernels, no cache")
def test_kernels_run_where_numba_finds_no_writable_cache(tmp_path):
    """before: numba's "cannot cache function 'pd_output': no locator available" ended every command at its first
    kernel; now the kernels compile in memory and one warning names NUMBA_CACHE_DIR."""
    import json
    import os

    pkg = tmp_path / "minikernels"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(MINI_A.format(v=1.0))
    (pkg / "b.py").write_text(MINI_B)
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_CACHE_LOCATOR_CLASSES")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path)] + [p for p in sys.path if p])
    done = subprocess.run([sys.executable, "-c", NO_CACHE_RUN], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.splitlines()[-1])
    assert out["g"] == [2.0, 3.0] and out["from_cache"] == 0 and not out["stamped"]
    assert len(out["warned"]) == 1 and "NUMBA_CACHE_DIR" in out["warned"][0], out["warned"]
    assert list(pkg.rglob("*.nbi")) == []


def test_the_kernel_source_digest_follows_kernel_modules_only(tmp_path):
    """The digest changes with a kernel module's bytes (on disk, or as imported), not with another module's,
    and skips hidden and unreadable files."""
    from servoid._jit import sources_digest

    (tmp_path / "sub").mkdir()
    kern = tmp_path / "sub" / "kernels.py"
    kern.write_text("@njit(cache=True)\ndef step(x):\n    return x\n")
    (tmp_path / "cli.py").write_text("def main():\n    pass\n")
    d0 = sources_digest(tmp_path)
    (tmp_path / "cli.py").write_text("def main():\n    return 1\n")
    (tmp_path / ".#kernels.py").symlink_to(tmp_path / "nowhere")
    assert sources_digest(tmp_path) == d0
    kern.write_text("@njit(cache=True)\ndef step(x):\n    return 2 * x\n")
    d1 = sources_digest(tmp_path)
    assert d1 != d0
    old = b"@njit(cache=True)\ndef step(x):\n    return x\n"
    assert sources_digest(tmp_path, {str(kern.resolve()): old}) == d0       # the bytes it was imported from


@pytest.mark.skipif(JIT_DISABLED, reason="no compiled kernels, no cache")
def test_every_kernel_of_servoid_carries_the_digest_in_its_cache_stamp():
    import servoid._jit as j

    j.load()
    assert j._DISPATCHERS and all(j.digest_stamped(d) for d in j._DISPATCHERS
                                  if getattr(d, "py_func", None) is not None
                                  and d.py_func.__module__.startswith("servoid."))
