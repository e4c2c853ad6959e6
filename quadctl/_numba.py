"""numba's ``njit``, or a no-op stand-in so the package still imports (slowly) where numba is missing."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["njit"]

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a runtime dependency

    def njit(*args: Any, **kwargs: Any) -> Any:  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]

        def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
            return f

        return wrap
