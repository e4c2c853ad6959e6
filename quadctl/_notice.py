"""A line for the user when numba compiles for long: ``compile_notice`` around a command, told by the kernels'
shim (:mod:`quadctl._numba`) when a compilation starts.

The notice in force is a context variable, set only inside the ``with`` block: nothing outlives the command, and
this module imports nothing heavy (a command that loads no kernel never imports numba).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from contextvars import ContextVar

__all__ = ["compile_notice", "started_compiling"]


class _Notice:
    """Say once, ``after_s`` after the first compilation starts, unless the block has ended."""

    def __init__(self, say: Callable[[], None], after_s: float) -> None:
        self.say, self.after_s = say, after_s
        self.done = threading.Event()
        self.timer: threading.Timer | None = None

    def started(self) -> None:
        if self.timer is None:
            self.timer = threading.Timer(self.after_s, self.fire)
            self.timer.daemon = True
            self.timer.start()

    def fire(self) -> None:
        if not self.done.is_set():
            self.done.set()
            self.say()

    def close(self) -> None:
        self.done.set()
        if self.timer is not None:
            self.timer.cancel()


_CURRENT: ContextVar[_Notice | None] = ContextVar("quadctl_compile_notice", default=None)


def started_compiling() -> None:
    """A compilation started (numba's ``numba:compile`` event): start the notice's timer, if one is in force."""
    notice = _CURRENT.get()
    if notice is not None:
        notice.started()


@contextlib.contextmanager
def compile_notice(say: Callable[[], None], after_s: float = 1.0) -> Iterator[None]:
    """Call ``say`` once if numba is still compiling ``after_s`` [s] after a compilation starts in the block (a
    warm run, whose kernels load from numba's cache, says nothing)."""
    notice = _Notice(say, after_s)
    token = _CURRENT.set(notice)
    try:
        yield
    finally:
        _CURRENT.reset(token)
        notice.close()
