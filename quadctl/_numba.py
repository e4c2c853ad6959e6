"""numba's ``njit`` and the two ways the hot loops use it, or no-op stand-ins so the package still
imports (slowly) where numba is missing.

``compiled``
    ``njit(cache=True, error_model="numpy")``: a float division by zero gives inf/nan instead of
    raising. The Python error model keeps a raise path at every division, which made the 13-state
    derivative 3.5x slower (76 vs 21 ns a call here) although it never raised; the simulator turns a
    non-finite state or command into a run status anyway.
``leaf``
    ``compiled`` without numba's reference counting (``_nrt=False``), for functions that allocate
    nothing and only read and write the arrays they are given. A reference-counted function
    increments and decrements an atomic count on every array argument it passes on: one such layer
    between the simulation loop and the law cost 55 ns a call here. A leaf can neither allocate an
    array nor return one it was not given (numba refuses to compile it), so the flag cannot hide a
    leak.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from typing import Any, TypeVar, cast

__all__ = ["njit", "compiled", "leaf", "compile_notice"]

F = TypeVar("F", bound=Callable[..., Any])

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a runtime dependency

    def njit(*args: Any, **kwargs: Any) -> Any:  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]

        def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
            return f

        return wrap


def compiled(fn: F) -> F:
    """Compile ``fn`` for the hot loops (cached, numpy error model)."""
    return cast(F, njit(cache=True, error_model="numpy")(fn))


def leaf(fn: F) -> F:
    """Compile a non-allocating ``fn`` without reference counting (module docstring)."""
    # ``_nrt`` is numba's target option for reference counting (numba.core.options.TargetOptions).
    no_refcount: dict[str, Any] = {"_nrt": False}
    return cast(F, njit(cache=True, error_model="numpy", **no_refcount)(fn))


@contextlib.contextmanager
def compile_notice(say: Callable[[], None], after_s: float = 1.0) -> Iterator[None]:
    """Call ``say`` once if numba is still compiling ``after_s`` [s] after a compilation starts in the block.

    numba announces each compilation (a cache miss; a kernel loaded from its cache is not one) as a
    ``numba:compile`` event: the first starts a timer, and the line is said only when compiling takes long
    enough to be noticed, so a warm run says nothing.
    """
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - numba is a runtime dependency
        yield
        return
    said = threading.Event()
    timer: list[threading.Timer] = []

    def fire() -> None:
        if not said.is_set():
            said.set()
            say()

    class _Started(event.Listener):
        def on_start(self, ev: Any) -> None:
            if not timer:
                timer.append(threading.Timer(after_s, fire))
                timer[0].daemon = True
                timer[0].start()

        def on_end(self, ev: Any) -> None:
            pass

    listener = _Started()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)
        said.set()
        for t in timer:
            t.cancel()
