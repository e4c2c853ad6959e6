"""A tuple of records that can also be looked up by name, as the JSON keys them: ``rep.margins["Mx"]``,
``rep.steps["x"]``, while ``for m in rep.margins`` and ``rep.margins[0]`` keep working."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Generic, SupportsIndex, TypeVar, overload

__all__ = ["Named"]

T = TypeVar("T")


class Named(tuple[T, ...], Generic[T]):
    """The records, in order, each found by its ``key`` attribute (``channel``, ``axis``) too.

    Parameters
    ----------
    records : iterable
    key : str
        The attribute that names a record; a name two records share must be looked up by position.
    """

    key: str

    def __new__(cls, records: Iterable[T] = (), key: str = "name") -> Named[T]:
        obj = super().__new__(cls, tuple(records))
        obj.key = key
        return obj

    def __reduce__(self) -> tuple[Any, ...]:  # pickled as what it is (process pools, dask)
        return (Named, (tuple(self), self.key))

    def names(self) -> list[str]:
        """Each record's name, in order."""
        return [str(getattr(r, self.key)) for r in self]

    @overload
    def __getitem__(self, i: SupportsIndex) -> T: ...

    @overload
    def __getitem__(self, i: slice) -> tuple[T, ...]: ...

    @overload
    def __getitem__(self, i: str) -> T: ...

    def __getitem__(self, i: Any) -> Any:
        if not isinstance(i, str):
            return super().__getitem__(i)
        hits = [r for r in self if getattr(r, self.key) == i]
        if len(hits) == 1:
            return hits[0]
        if not hits:
            raise KeyError(f"{i!r}: no {self.key} of that name; there are {', '.join(self.names()) or 'none'}")
        raise KeyError(f"{i!r} names {len(hits)} records ({self.key} shared): look them up by position")
