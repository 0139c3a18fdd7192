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

**Stale caches.**  numba checks a cached kernel against the file that defines it (a hash of its contents, in
numba 0.68), not against the files whose functions it compiled in: ``proposed_run`` (in
``estimators/online_kernels.py``) inlines ``proposed_step`` (in ``estimators/kernels.py``), and after an edit
of the latter alone numba would load the old compiled ``proposed_run``, in a working tree and after an upgrade
alike.  So every dispatcher's cache stamp is extended by :func:`sources_digest` of its package's kernel
modules as this process compiles them (a module already imported counts with the bytes it was imported
from, the others with the files on disk): a cache written from other sources of any kernel module is stale
to numba itself, which then compiles afresh and overwrites it.  Nothing is deleted, every cache location
(in the tree, ``NUMBA_CACHE_DIR``, the per-user one) is covered, and concurrent processes need no
coordination.  This extends numba's private ``IndexDataCacheFile._source_stamp``; where a numba release no
longer has it, the kernels keep numba's own stamp (:func:`digest_stamped` says which).  A kernel module
first imported after the first kernel call, and edited between the two, is not covered.

**No writable cache.**  Where numba finds no writable place for the cache (a read-only install and a read-only
per-user cache, without ``NUMBA_CACHE_DIR``), the kernels are compiled without one, afresh in each process, and a
``RuntimeWarning`` says so once and names ``NUMBA_CACHE_DIR``.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import pickle
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path

__all__ = ["njit", "LazyKernel", "load", "loaded", "cache_counts", "sources_digest", "digest_stamped",
           "interrupt_after"]

#: every placeholder made before :func:`load`
_PENDING: list = []
#: every numba dispatcher made (by :func:`load` and after it)
_DISPATCHERS: list = []
_LOCK = threading.RLock()
_LOADED = False
#: the bytes each kernel module was imported from (read when its first kernel is decorated), by resolved path
_IMPORTED: dict = {}
#: the kernel-source digest of each package root, computed once per process
_DIGESTS: dict = {}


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


@contextmanager
def interrupt_after():
    """Around a call of a kernel that takes a ``numpy.random.Generator``: a Ctrl-C (SIGINT) inside is held and
    raised as ``KeyboardInterrupt`` when the call has returned.

    numba unboxes a Generator by running Python code (``ctypes.cast``, numba's ``_numba_unpickle``) inside the
    compiled function's call; a ``KeyboardInterrupt`` raised there is not checked by numba's unboxing of the
    Generator (numba 0.68.1, here, drops the bit generator's error flag), the kernel runs on and returns a result
    with the exception set, and Python turns that into ``SystemError: CPUDispatcher(...) returned a result with
    an exception set`` (``servoid sweep --cores 1`` ended so, rc 1, instead of "interrupted", rc 130).  Within
    the block the signal only sets a flag.  Only the main thread, and only while SIGINT has Python's default
    handler, is touched (a command's own handler, ``servoid live``'s, is left alone); the cost is two
    ``signal.signal`` calls, about 2 us, per call.
    """
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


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
        _remember_source(func)
        if _LOADED:
            import numba

            d = _dispatcher(numba, func, options)
            _stamp(d, func)
            _DISPATCHERS.append(d)
            return d
        k = LazyKernel(func, options)
        _PENDING.append(k)
        return k


def loaded() -> bool:
    """Whether :func:`load` has run (numba imported, every placeholder given its dispatcher)."""
    return _LOADED


def _is_hidden(path: Path, root: Path) -> bool:
    return any(part.startswith(".") for part in path.relative_to(root).parts)


def sources_digest(root: Path, imported: dict | None = None) -> str:
    """SHA-256 of the kernel modules under the package directory ``root``: every ``.py`` file that mentions
    ``njit``, its path relative to ``root`` and its bytes, in order.

    ``imported`` maps a resolved path to the bytes the module was imported from (those replace the file's
    current bytes).  Hidden files and folders (an editor's lock file) and files that cannot be read are skipped.
    A kernel calls only kernels and reads only the constants of kernel modules (the layouts ``ST_*``, ``PC_*``
    ... live beside the kernels that use them), so an edit elsewhere keeps the caches.
    """
    imported = imported or {}
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        if _is_hidden(f, root):
            continue
        key = str(f.resolve())
        text = imported.get(key)
        if text is None:
            try:
                text = f.read_bytes()
            except OSError:
                continue
        if b"njit" in text:
            h.update(f.relative_to(root).as_posix().encode() + b"\0")
            h.update(text + b"\0")
    return h.hexdigest()


def _module_path(func):
    """The resolved path of the file that defines ``func``, or None."""
    path = getattr(sys.modules.get(func.__module__), "__file__", None)
    return str(Path(path).resolve()) if path else None


def _remember_source(func) -> None:
    """Keep the bytes of ``func``'s module as they are now, while it is being imported (once per module)."""
    path = _module_path(func)
    if path and path not in _IMPORTED:
        try:
            _IMPORTED[path] = Path(path).read_bytes()
        except OSError:
            pass


def _package_root(func):
    """The directory of ``func``'s top-level package (None for a module outside a package)."""
    top = sys.modules.get(func.__module__.split(".")[0])
    paths = list(getattr(top, "__path__", None) or [])
    return Path(paths[0]).resolve() if paths else None


def _stamp(dispatcher, func) -> None:
    """Extend ``dispatcher``'s cache stamp by the digest of its package's kernel modules (see the module
    docstring); nothing for a dispatcher without an on-disk cache or a numba without the attribute."""
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is None or not hasattr(cache_file, "_source_stamp"):
        return
    root = _package_root(func)
    if root is None:
        return
    digest = _DIGESTS.get(root)
    if digest is None:
        digest = _DIGESTS[root] = sources_digest(root, _IMPORTED)
    cache_file._source_stamp = (cache_file._source_stamp, "kernel sources " + digest)


#: whether the missing on-disk cache has been said (once per process)
_NO_CACHE_SAID = False


def _dispatcher(numba, func, options):
    """``numba.njit(**options)(func)``; without an on-disk cache where numba finds no writable place for one.

    An installed package's folder may be read-only (a system or container install) and so may the per-user
    cache (a service account, a read-only home): numba's ``cache=True`` then raises "cannot cache function ...:
    no locator available" at the decoration, and every command ended in that traceback at its first kernel.
    The kernels are then compiled in memory, each process afresh, and a warning says once how to keep them.
    """
    global _NO_CACHE_SAID
    try:
        return numba.njit(**options)(func)
    except RuntimeError as exc:
        if not options.get("cache") or "no locator available" not in str(exc):
            raise
    if not _NO_CACHE_SAID:
        _NO_CACHE_SAID = True
        import warnings

        where = _module_path(func) or func.__module__
        warnings.warn(f"numba finds no writable folder for servoid's compiled kernels (beside {where}, nor the "
                      "per-user cache): they are compiled in every process, tens of seconds each time; set "
                      "NUMBA_CACHE_DIR to a writable folder to keep them", RuntimeWarning, stacklevel=2)
    return numba.njit(**{**options, "cache": False})(func)


def digest_stamped(dispatcher) -> bool:
    """Whether ``dispatcher``'s on-disk cache carries the kernel-source digest in its stamp."""
    stamp = getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None), "_source_stamp", None)
    return isinstance(stamp, tuple) and len(stamp) == 2 and str(stamp[1]).startswith("kernel sources ")


def load() -> None:
    """Import numba and give every kernel its dispatcher (idempotent; see the module docstring)."""
    global _LOADED
    with _LOCK:
        if _LOADED:
            return
        import numba
        from numba.extending import typeof_impl

        @typeof_impl.register(LazyKernel)
        def _typeof_placeholder(val, c):
            return typeof_impl(val.dispatcher, c)

        for k in _PENDING:
            k._dispatcher = _dispatcher(numba, k.py_func, k._options)
            _stamp(k._dispatcher, k.py_func)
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
