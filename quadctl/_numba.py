"""numba's ``njit`` and the two ways the hot loops use it, or no-op stand-ins so the package still
imports (slowly) where numba is missing.

``compiled``
    ``njit(cache=True, error_model="numpy")`` (optionally ``nogil``): a float division by zero gives inf/nan instead of
    raising. The Python error model keeps a raise path at every division, which made the 13-state
    derivative 3.5x slower (76 vs 21 ns a call here) although it never raised; the simulator turns a
    non-finite state or command into a run status anyway.
``leaf``
    ``compiled`` without numba's reference counting (``_nrt=False``), for functions that allocate
    nothing and only read and write the arrays they are given. A reference-counted function
    increments and decrements an atomic count on every array argument it passes on: one such layer
    between the simulation loop and the law cost 55 ns a call here. A leaf can neither allocate an
    array nor return one it was not given (numba refuses to compile it), so the flag cannot hide a
    leak. ``leaf(inline=True)`` has numba inline it into each kernel that calls it, for a function
    called several times in a hot loop: passing its arrays costs a call more than a short body (the
    rigid-body derivative, four calls an RK4 step: a batch flight's physics took 17 % less inlined).
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable
from typing import Any, TypeVar, cast, overload

from quadctl._notice import started_compiling

__all__ = ["njit", "compiled", "released", "leaf"]

F = TypeVar("F", bound=Callable[..., Any])

try:
    from numba import njit
    from numba.core import event as _event

    class _CompileListener(_event.Listener):
        """Tells :mod:`quadctl._notice` that numba started compiling (a kernel loaded from its cache does not)."""

        def on_start(self, ev: Any) -> None:
            started_compiling()

        def on_end(self, ev: Any) -> None:
            pass

    # Registered once, where the kernels are defined: a command that never loads one never imports numba.
    _event.register("numba:compile", _CompileListener())

    import os as _os

    from numba.core import caching as _caching

    _PACKAGE = _os.path.dirname(_os.path.abspath(__file__))

    @functools.cache
    def _kernel_sources_digest() -> str:
        """SHA-256 over every package source file that defines a kernel (path and content, in path order)."""
        digest = hashlib.sha256()
        for root, dirs, files in sorted(_os.walk(_PACKAGE)):
            dirs[:] = sorted(d for d in dirs if d not in ("_kernels", "__pycache__"))
            for name in sorted(f for f in files if f.endswith(".py")):
                path = _os.path.join(root, name)
                with open(path, "rb") as fh:
                    text = fh.read()
                if b"@compiled" in text or b"@released" in text or b"@leaf" in text or b"njit(" in text:
                    digest.update(_os.path.relpath(path, _PACKAGE).encode() + b"\0" + text + b"\0")
        return digest.hexdigest()

    class _PackageCacheLocator(_caching._SourceFileBackedLocatorMixin, _caching._CacheLocator):
        """quadctl's kernels cached inside the package (``quadctl/_kernels``), where an install built from
        source finds the kernels its build compiled (``setup.py``): they are keyed by the content of every
        kernel source together (:func:`_kernel_sources_digest`) and this machine's CPU, so a stale or foreign
        entry is recompiled, never used."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            rel = _os.path.relpath(_os.path.dirname(_os.path.abspath(py_file)), _PACKAGE)
            self._cache_path = _os.path.join(_PACKAGE, "_kernels", rel)

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> Any:
            # numba stamps a kernel with its own file only, but a kernel inlines the kernels it calls
            # from other files: one edited there left a stale caller that crashed (NRT_adapt_ndarray's
            # "descr is NULL"). The package's kernel sources together are the stamp instead.
            return _kernel_sources_digest()

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not _os.path.abspath(py_file).startswith(_PACKAGE + _os.sep):
                return None
            return super().from_function(py_func, py_file)

    from numba.core.runtime import rtsys as _rtsys

    class _LoadingCache(_caching.FunctionCache):
        """numba's cache of compile results, except that loading one does not refresh the compiler.

        numba refreshes its target context before every load: it imports and installs every lowering
        and typing registry (0.23-0.34 s the first time in a process here, and again in part at each
        later load; ``quadctl report`` took 2.51-3.20 s with it against 1.41-2.33 s without). A loaded
        kernel is machine code linked against numba's runtime alone, so only the runtime is initialised
        here; a kernel that is compiled still gets the full refresh, since numba's compiler does it
        itself (``numba.core.compiler.CompilerBase``)."""

        def load_overload(self, sig: Any, target_context: Any) -> Any:
            _rtsys.initialize(target_context)
            with self._guard_against_spurious_io_errors():
                return self._load_overload(sig, target_context)

    def _cached_jit(fn: Any, **options: Any) -> Any:
        # ``cache=True`` would build numba's own cache first (a locator search and a test file written in
        # the cache folder, per kernel); the dispatcher gets the loading cache instead.
        dispatcher = njit(error_model="numpy", **options)(fn)
        dispatcher._cache = _LoadingCache(dispatcher.py_func)
        return dispatcher

    # After NUMBA_CACHE_DIR (a user's explicit choice still wins), before numba's __pycache__ locator.
    _impl = getattr(_caching, "CacheImpl", None) or getattr(_caching, "_CacheImpl")  # noqa: B009 (0.68 / before)
    _locators = _impl._locator_classes
    if _PackageCacheLocator.__name__ not in {c.__name__ for c in _locators}:
        _locators.insert(1, _PackageCacheLocator)
except ImportError:  # pragma: no cover - numba is a runtime dependency

    def njit(*args: Any, **kwargs: Any) -> Any:  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]

        def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
            return f

        return wrap

    def _cached_jit(fn: Any, **options: Any) -> Any:
        return fn


def compiled(fn: F, *, nogil: bool = False) -> F:
    """Compile ``fn`` for the hot loops (cached, numpy error model); ``nogil``: it releases the GIL while
    it runs, so a thread of the same process can fly while another analyses (a kernel that takes
    milliseconds: releasing and taking the GIL back costs a fraction of a microsecond a call)."""
    return cast(F, _cached_jit(fn, nogil=nogil))


def released(fn: F) -> F:
    """``compiled(fn, nogil=True)``, as a decorator."""
    return compiled(fn, nogil=True)


@overload
def leaf(fn: F) -> F: ...


@overload
def leaf(*, inline: bool) -> Callable[[F], F]: ...


def leaf(fn: F | None = None, *, inline: bool = False) -> F | Callable[[F], F]:
    """Compile a non-allocating ``fn`` without reference counting; ``inline``: into every kernel that
    calls it (module docstring)."""
    # ``_nrt`` is numba's target option for reference counting (numba.core.options.TargetOptions).
    options: dict[str, Any] = {"_nrt": False}
    if inline:
        options["inline"] = "always"
    if fn is None:
        return lambda f: cast(F, _cached_jit(f, **options))
    return cast(F, _cached_jit(fn, **options))
