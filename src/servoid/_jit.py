"""numba on first use: the kernels' ``njit``, which imports numba when a kernel is first called.

``import servoid`` loads no numba: the kernel modules decorate their functions with
:func:`njit` from here, which records the function and its options and returns a
:class:`LazyKernel` in its place.  The first call of any kernel (or the first access to a
dispatcher attribute such as ``signatures``) runs :func:`load`:

1. numba is imported and every kernel recorded so far becomes ``numba.njit(**options)(function)``
   at once (a kernel calling another must find a numba dispatcher, compiled lazily as before,
   not a placeholder, in its module's namespace);
2. in every loaded ``servoid`` module the placeholders are replaced by their dispatchers (by
   identity, so aliases such as ``new_proposed_state_jit`` are kept), so a module-level name
   costs afterwards what it cost before;
3. a placeholder held anywhere else (a registry entry, an attribute, a test module) forwards its
   calls and attributes to its dispatcher, and numba types it as that dispatcher.

Kernels decorated after :func:`load` get their dispatcher directly.  Nothing is compiled here:
numba compiles each kernel on its first call and keeps it in its on-disk cache (``cache=True``);
with ``NUMBA_DISABLE_JIT=1`` the dispatcher is the Python function itself.

**Stale caches.**  numba checks a cached kernel against the modification time and size of the file that
defines it, not of the files whose functions it compiled in: ``proposed_run`` (in
``estimators/online_kernels.py``) inlines ``proposed_step`` (in ``estimators/kernels.py``), and after an edit
of the latter alone numba would load the old compiled ``proposed_run``.  So :func:`load` first runs
:func:`drop_stale_caches`: a digest of the package's kernel modules is kept beside its cache, and where it
differs from the sources every cached kernel of the package is removed (recompiled on first use).  A release
installed afresh changes every file's stamp anyway; this is for a working tree, where one file changes.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import os
import pickle
import sys
import threading
from pathlib import Path

__all__ = ["njit", "LazyKernel", "load", "loaded", "cache_counts", "sources_digest", "drop_stale_caches"]

#: every placeholder made before :func:`load`
_PENDING: list = []
#: every numba dispatcher made (by :func:`load` and after it)
_DISPATCHERS: list = []
_LOCK = threading.RLock()
_LOADED = False


class LazyKernel:
    """A kernel before numba is imported: a callable standing for ``numba.njit(**options)(py_func)``.

    Parameters
    ----------
    py_func : callable
        The plain Python function of arrays and scalars.
    options : dict
        The keyword options for ``numba.njit`` (``cache=True`` for every kernel of servoid).
    """

    def __init__(self, py_func, options: dict):
        functools.update_wrapper(self, py_func)
        self.py_func = py_func
        self._options = dict(options)
        self._dispatcher = None

    @property
    def dispatcher(self):
        """The numba dispatcher (numba imported on first access)."""
        if self._dispatcher is None:
            load()
        return self._dispatcher

    def __call__(self, *args, **kwargs):
        d = self._dispatcher
        if d is None:
            load()
            d = self._dispatcher
        return d(*args, **kwargs)

    def __getattr__(self, name):
        # called only for names not found on the placeholder: the dispatcher's (signatures, stats, ...)
        if name.startswith("__") or name in ("py_func", "_options", "_dispatcher"):
            raise AttributeError(name)
        return getattr(self.dispatcher, name)

    def __reduce__(self):
        # by name (the module's attribute is the placeholder or, after load, the dispatcher)
        return _placeholder, (self.py_func.__module__, self.py_func.__qualname__, tuple(sorted(self._options.items())))

    def __repr__(self) -> str:
        state = "loaded" if self._dispatcher is not None else "numba not imported yet"
        return f"<servoid kernel {self.__module__}.{self.__qualname__} ({state})>"


def _placeholder(module: str, qualname: str, options: tuple):
    """The placeholder of the function ``module.qualname`` compiled with ``options`` (unpickling)."""
    importlib.import_module(module)
    for k in _PENDING:
        if (k.py_func.__module__, k.py_func.__qualname__) == (module, qualname) \
                and tuple(sorted(k._options.items())) == options:
            return k
    raise pickle.UnpicklingError(f"no servoid kernel {module}.{qualname} with options {dict(options)}")


def njit(*args, **options):
    """``numba.njit`` deferred: ``@njit(cache=True)`` or ``njit(cache=True)(function)``.

    Returns a :class:`LazyKernel` until :func:`load` has run, the numba dispatcher after.
    Explicit signatures are not supported (the kernels are typed on their first call).
    """
    if len(args) == 1 and callable(args[0]) and not options:
        return _wrap(args[0], {})
    if args:
        raise TypeError("servoid._jit.njit takes keyword options only (no signatures): njit(cache=True)")
    return lambda func: _wrap(func, options)


def _wrap(func, options):
    with _LOCK:
        if _LOADED:
            import numba

            d = numba.njit(**options)(func)
            _DISPATCHERS.append(d)
            return d
        k = LazyKernel(func, options)
        _PENDING.append(k)
        return k


def loaded() -> bool:
    """Whether :func:`load` has run (numba imported, every placeholder given its dispatcher)."""
    return _LOADED


def sources_digest(package: Path) -> str:
    """SHA-256 of the kernel modules under ``package`` (the ``.py`` files that mention ``njit``): their paths
    relative to it and their bytes, in order.

    A kernel calls only kernels and reads only the constants of kernel modules (the layouts ``ST_*``, ``PC_*``
    ... live beside the kernels that use them), so an edit elsewhere keeps the caches.
    """
    h = hashlib.sha256()
    for f in sorted(package.rglob("*.py")):
        text = f.read_bytes()
        if b"njit" in text:
            h.update(f.relative_to(package).as_posix().encode() + b"\0")
            h.update(text + b"\0")
    return h.hexdigest()


#: The digest's file, in the package's top ``__pycache__`` (where numba keeps the caches of a working tree).
STAMP = Path("__pycache__") / "kernel-sources.sha256"


def drop_stale_caches(package: Path) -> int:
    """Remove the package's cached kernels when its sources changed since the digest kept beside them.

    Returns the number of cache files removed (0 when the digest matches, or when the directory cannot be
    written: an installed, read-only package, whose caches numba keeps elsewhere and a new release
    invalidates by its files' stamps).  The digest is written after the removal, by a rename.
    """
    stamp = package / STAMP
    digest = sources_digest(package)
    try:
        if stamp.read_text() == digest:
            return 0
    except OSError:
        pass
    removed = 0
    try:
        for f in package.rglob("__pycache__/*.nb[ic]"):
            f.unlink(missing_ok=True)
            removed += 1
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        pass
    return removed


def load() -> None:
    """Import numba and give every kernel its dispatcher (idempotent; see the module docstring)."""
    global _LOADED
    with _LOCK:
        if _LOADED:
            return
        if os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0"):
            drop_stale_caches(Path(__file__).resolve().parent)
        import numba
        from numba.extending import typeof_impl

        @typeof_impl.register(LazyKernel)
        def _typeof_placeholder(val, c):
            return typeof_impl(val.dispatcher, c)

        for k in _PENDING:
            k._dispatcher = numba.njit(**k._options)(k.py_func)
            _DISPATCHERS.append(k._dispatcher)
        # the placeholders in servoid's namespaces become their dispatchers (by identity)
        for name, module in list(sys.modules.items()):
            if name != "servoid" and not name.startswith("servoid."):
                continue
            namespace = getattr(module, "__dict__", None) or {}
            for key, value in list(namespace.items()):
                if type(value) is LazyKernel and value._dispatcher is not None:
                    namespace[key] = value._dispatcher
        _LOADED = True


def cache_counts() -> dict:
    """Signatures of every kernel so far: ``{"compiled": n, "from_cache": m}`` (numba's cache statistics).

    ``compiled`` counts the compilations this process made (misses of the on-disk cache),
    ``from_cache`` the ones loaded from it; both 0 before :func:`load` and without the JIT.
    """
    compiled = from_cache = 0
    for d in _DISPATCHERS:
        stats = getattr(d, "stats", None)
        if stats is not None:
            compiled += sum(stats.cache_misses.values())
            from_cache += sum(stats.cache_hits.values())
    return {"compiled": compiled, "from_cache": from_cache}
