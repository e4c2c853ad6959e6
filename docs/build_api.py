"""Build the API reference, ``docs/api/``, from the docstrings of quadctl's public names (pdoc).

    pip install ".[docs]" && python docs/build_api.py          # writes docs/api/quadctl.html

Every name in ``quadctl.__all__`` gets its docstring, signature and members (numpydoc sections rendered)
on the top-level page, and every public module (no leading underscore, not a deprecated alias of a moved
one) its own page. The build fails (exit 1, each problem on its own line) on a warning from pdoc (a public
name that does not resolve, a docstring it cannot read), on a public name the top-level page lacks, on a
link in the pages that points at no page or no anchor, and on a reference to a quadctl name that the pages
do not document (a docstring's ``:class:`quadctl....``` that pdoc could not link). The suite runs it
(tests/test_api_docs.py).
"""

from __future__ import annotations

import argparse
import html.parser
import pkgutil
import re
import sys
import warnings
from pathlib import Path
from urllib.parse import urldefrag

__all__ = ["build", "broken_links", "missing_names", "unresolved_references", "documented_modules", "main"]

DEFAULT_OUT = Path(__file__).resolve().parent / "api"


class _Anchors(html.parser.HTMLParser):
    """The ids a page defines and the relative links it holds."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(str(a["id"]))
        href = a.get("href")
        if tag == "a" and href and "://" not in href and not href.startswith(("mailto:", "javascript:")):
            self.links.append(href)


def _parse(page: Path) -> _Anchors:
    p = _Anchors()
    p.feed(page.read_text(encoding="utf-8"))
    return p


def broken_links(out: Path) -> list[str]:
    """Every relative link in the ``.html`` pages under ``out`` whose page or ``#anchor`` does not exist, as
    ``"page: href"``."""
    pages = {page.resolve(): _parse(page) for page in sorted(out.rglob("*.html"))}
    broken = []
    for page, parsed in pages.items():
        for href in parsed.links:
            target, anchor = urldefrag(href)
            dest = (page.parent / target).resolve() if target else page
            if dest not in pages and not dest.exists():
                broken.append(f"{page.relative_to(out.resolve())}: {href} (no such page)")
            elif anchor and dest in pages and anchor not in pages[dest].ids:
                broken.append(f"{page.relative_to(out.resolve())}: {href} (no such anchor)")
    return broken


#: A dotted quadctl name rendered as code and not inside a link: a reference pdoc could not resolve.
_UNLINKED = re.compile(r'(?<!">)<code>~?(quadctl(?:\.[A-Za-z_][A-Za-z0-9_]*)+)(?:\(\))?</code>')


def unresolved_references(out: Path) -> list[str]:
    """Every dotted quadctl name in the pages that is not a link, as ``"page: name"``."""
    return [
        f"{page.relative_to(out)}: {m.group(1)} (a reference to nothing the reference documents)"
        for page in sorted(out.rglob("*.html"))
        for m in _UNLINKED.finditer(page.read_text(encoding="utf-8"))
    ]


def documented_modules() -> list[str]:
    """``quadctl`` and its public modules: no name part with a leading underscore, and not a module kept
    only as a deprecated alias (its docstring starts with "Deprecated")."""
    import importlib.util

    import quadctl

    names = ["quadctl"]
    for info in pkgutil.walk_packages(quadctl.__path__, "quadctl."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        spec = importlib.util.find_spec(info.name)
        origin = Path(spec.origin) if spec is not None and spec.origin else None
        if origin is not None and origin.read_text(encoding="utf-8").lstrip().startswith('"""Deprecated'):
            continue
        names.append(info.name)
    return names


def _specs(modules: list[str]) -> list[str]:
    """The fewest of ``modules`` that pdoc expands to all of them (a package without ``__all__`` brings its
    submodules; naming one twice is a pdoc warning)."""
    import pdoc.extract

    covered: set[str] = set()
    specs = []
    for name in modules:
        if name not in covered:
            specs.append(name)
            covered.update(pdoc.extract.walk_specs([name]))
    return specs


def missing_names(out: Path, names: list[str]) -> list[str]:
    """The public names the top-level page has no entry (anchor) for."""
    ids = _parse(out / "quadctl.html").ids
    return [n for n in names if n not in ids]


def build(out: Path) -> list[str]:
    """Render the reference into ``out``; the problems found (empty when it is sound)."""
    import pdoc
    import pdoc.render

    import quadctl

    for name in quadctl.__all__:  # the lazily loaded names into the namespace pdoc reads
        getattr(quadctl, name)
    pdoc.render.configure(docformat="numpy", footer_text=f"quadctl {quadctl.__version__}", show_source=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*_specs(documented_modules()), output_directory=out)
    problems = [f"pdoc: {w.message}" for w in caught]
    problems += [f"no entry for the public name {n}" for n in missing_names(out, list(quadctl.__all__))]
    return problems + broken_links(out) + unresolved_references(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUT, help="folder to write (default docs/api)")
    args = ap.parse_args(argv)
    problems = build(args.output)
    for p in problems:
        print(p, file=sys.stderr)
    if not problems:
        print(f"API reference: {args.output / 'quadctl.html'}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
