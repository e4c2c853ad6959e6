"""The stability report as one self-contained HTML page: what a CI job keeps and a reviewer opens.

Inline CSS, every figure of ``--plots`` as inline SVG, the same tables as the
text and Markdown reports; no script, no external fetch (fonts, styles and
images are all in the file), so it reads the same offline and in a mail client.
A table of contents links every section; each section folds (``<details>``),
and the long ones (the gain table, the Bode plots) start folded.
"""

from __future__ import annotations

import html

from quadctl.analysis.stability import StabilityReport
from quadctl.report import headline, intro_lines, report_tables

__all__ = ["to_html"]

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1100px;
       color: #1b1f24; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
.verdict { font-size: 1.15em; font-weight: 600; padding: 0.6em 0.9em; border-radius: 6px; margin: 0.8em 0; }
.pass { background: #e6f4ea; color: #1e6b34; border: 1px solid #9bd3ae; }
.fail { background: #fdecea; color: #8a1c1c; border: 1px solid #f1a9a0; }
table { border-collapse: collapse; margin: 0.6em 0 1.4em; font-size: 0.9em; }
th, td { border: 1px solid #d0d7de; padding: 0.25em 0.6em; text-align: right; white-space: nowrap; }
th { background: #f6f8fa; }
td:first-child, th:first-child { text-align: left; }
h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #d0d7de; padding-bottom: 0.2em; }
figure { margin: 1em 0 2em; }
figure svg { width: 100%; height: auto; display: block; }
figcaption { color: #57606a; font-size: 0.85em; }
.meta { color: #57606a; font-size: 0.9em; }
nav.toc { background: #f6f8fa; border: 1px solid #d0d7de; border-radius: 6px; padding: 0.4em 1em; margin: 1em 0; }
nav.toc ol { margin: 0.3em 0; padding-left: 1.4em; columns: 2; }
details > summary { cursor: pointer; list-style: revert; }
details > summary h2 { display: inline; border: none; }
section { border-bottom: 1px solid #d0d7de; margin-top: 1.2em; }
"""

#: Sections that start folded: long and read by few (the full gain, every Bode plot).
_FOLDED = ("Gain K", "Bode")


def to_html(report: StabilityReport) -> str:
    """The report as one HTML document (str), figures inline as SVG."""
    from quadctl.plots import report_figures, svg

    e = html.escape
    ok = "pass" if report.passed else "fail"
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>quadctl report: {e(str(report.study['name']))}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>quadctl stability report: {e(str(report.study['name']))}</h1>",
        f'<div class="verdict {ok}">{e(headline(report))}</div>',
        *(f'<p class="meta">{e(line)}</p>' for line in intro_lines(report)),
        f'<p class="meta">quadctl {e(report.version)}</p>',
    ]
    sections: list[tuple[str, str, list[str]]] = []  # (id, title, body)
    for i, (title, columns) in enumerate(report_tables(report)):
        body = ["<table><thead><tr>" + "".join(f"<th>{e(c.header)}</th>" for c in columns) + "</tr></thead><tbody>"]
        for row in zip(*(c.cells for c in columns), strict=True):
            body.append("<tr>" + "".join(f"<td>{e(x)}</td>" for x in row) + "</tr>")
        body.append("</tbody></table>")
        sections.append((f"table-{i}", title, body))
    figures: dict[str, list[str]] = {"Pole map": [], "Step responses": [], "Bode plots": []}
    for name, fig in report_figures(report):
        group = "Pole map" if name == "poles" else "Bode plots" if name.startswith("bode") else "Step responses"
        figures[group].append(f'<figure id="fig-{e(name)}">{svg(fig)}<figcaption>{e(name)}</figcaption></figure>')
    for group, body in figures.items():
        if body:
            sections.append((f"fig-{group.split()[0].lower()}", f"Figures: {group}", body))
    out.append('<nav class="toc"><strong>Contents</strong><ol>')
    out += [f'<li><a href="#{sid}">{e(title)}</a></li>' for sid, title, _ in sections]
    out.append("</ol></nav>")
    for sid, title, body in sections:
        folded = any(key in title for key in _FOLDED)
        out.append(f'<section id="{sid}"><details{"" if folded else " open"}><summary><h2>{e(title)}</h2></summary>')
        out += body
        out.append("</details></section>")
    out.append("</body></html>")
    return "\n".join(out)
