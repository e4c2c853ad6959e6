"""Tables that fit the terminal: cells formatted once, columns fitted to the width, Markdown alike.

A result becomes a list of titled tables, each a list of :class:`Column`; the
text renderer fits each table to the terminal (its width, ``COLUMNS`` when
piped, else 100) by leaving out its lowest-priority columns, never by cutting a
number, and says which it left out. Markdown keeps every column.
"""

from __future__ import annotations

import dataclasses
import html
import math
import os
import re
import shutil
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["Column", "fit_columns", "fmt", "markdown_tables", "md_escape", "print_tables", "signed", "text_width"]

#: A titled table: its title and its columns, left to right.
Table = tuple[str, list["Column"]]

#: Width of text output when it goes to no terminal and ``COLUMNS`` is not set.
DEFAULT_WIDTH = 100


def fmt(v: Any, digits: int = 4) -> str:
    """Compact number formatting; None/NaN print as an em dash."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float | np.floating):
        if not math.isfinite(v):
            return "∞" if v > 0 else ("-∞" if v < 0 else "—")
        return f"{v:.{digits}g}"
    return str(v)


def signed(v: float | None, digits: int = 3) -> str:
    """A margin in dB with its sign always shown (+25.9, -14.3)."""
    return "—" if v is None else f"{v:+.{digits}g}"


@dataclasses.dataclass(frozen=True)
class Column:
    """A table column: header (with its unit), cells, priority (0 = always kept; higher = dropped first).

    ``numeric`` cells are never wrapped or cut; text cells may wrap."""

    header: str
    cells: tuple[str, ...]
    priority: int = 0
    numeric: bool = True


def fit_columns(columns: Sequence[Column], width: int) -> tuple[list[Column], list[Column]]:
    """The columns that fit ``width`` characters without cutting a cell, and those left out.

    A rich table with borders needs ``3`` characters per column plus ``1``; a column is as wide as
    its header or its widest cell. Columns are dropped highest priority first.
    """
    kept = list(columns)
    dropped: list[Column] = []

    def need(cols: Sequence[Column]) -> int:
        return 1 + sum(3 + _natural(c) for c in cols)

    while need(kept) > width:
        candidates = [c for c in kept if c.priority > 0]
        if not candidates:
            break
        worst = max(candidates, key=lambda c: (c.priority, kept.index(c)))
        kept.remove(worst)
        dropped.append(worst)
    return kept, dropped


#: Text (non-numeric) columns may wrap; they claim at most this width when a table is fitted.
_TEXT_WIDTH = 24


def _natural(c: Column) -> int:
    wide = max([len(c.header), *(len(x) for x in c.cells)])
    return wide if c.numeric else min(wide, max(_TEXT_WIDTH, max((len(w) for w in c.header.split()), default=0)))


def text_width() -> int:
    """The terminal's width; ``COLUMNS`` when not a terminal (CI logs, pipes); else :data:`DEFAULT_WIDTH`."""
    if sys.stdout.isatty():
        return shutil.get_terminal_size((DEFAULT_WIDTH, 24)).columns
    try:
        return max(40, int(os.environ.get("COLUMNS", "")))
    except ValueError:
        return DEFAULT_WIDTH


def print_tables(con: Any, tables: Sequence[Table]) -> None:
    """Titled tables on a rich console, each fitted to its width (low-priority columns left out)."""
    from rich.markup import escape
    from rich.table import Table

    for title, columns in tables:
        kept, dropped = fit_columns(columns, con.width)
        caption = _dropped(dropped)
        t = Table(title=escape(title), caption=None if caption is None else escape(caption), caption_justify="left")
        for c in kept:
            t.add_column(escape(c.header), no_wrap=c.numeric, min_width=_natural(c) if c.numeric else None)
        for row in zip(*(c.cells for c in kept), strict=True):
            t.add_row(*(escape(x) for x in row))
        con.print(t)


def markdown_tables(tables: Sequence[Table]) -> list[str]:
    """Titled tables as Markdown lines (every column)."""
    out: list[str] = []
    for title, columns in tables:
        out += [f"### {title}", "", "| " + " | ".join(c.header for c in columns) + " |", "|" + "---|" * len(columns)]
        out += [
            "| " + " | ".join(x.replace("|", "\\|") for x in row) + " |"
            for row in zip(*(c.cells for c in columns), strict=True)
        ]
        out.append("")
    return out


def _dropped(dropped: Sequence[Column]) -> str | None:
    if not dropped:
        return None
    return "left out to fit the width: " + ", ".join(c.header for c in dropped) + " (see --format markdown/json)"


_MD_SPECIAL = re.compile(r"([\\`*_\[\]()#!|~{}])")


def md_escape(text: str) -> str:
    """User text (a study or vehicle name, a path, a note) as inert Markdown: one line, no raw HTML
    (``<script>`` becomes text), no link, emphasis or code syntax (``[x](javascript:...)`` stays text)."""
    flat = "".join(c if c.isprintable() else " " for c in str(text))
    return _MD_SPECIAL.sub(r"\\\1", html.escape(flat, quote=False))
