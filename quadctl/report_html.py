"""The stability report as one self-contained HTML page: what a CI job keeps and a reviewer opens.

Inline CSS, every figure of ``--plots`` as inline SVG, the same tables as the
text and Markdown reports; no script, no external fetch (fonts, styles and
images are all in the file), so it reads the same offline and in a mail client.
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
"""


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
    for title, columns in report_tables(report):
        out.append(f"<h2>{e(title)}</h2>")
        out.append("<table><thead><tr>" + "".join(f"<th>{e(c.header)}</th>" for c in columns) + "</tr></thead><tbody>")
        for row in zip(*(c.cells for c in columns), strict=True):
            out.append("<tr>" + "".join(f"<td>{e(x)}</td>" for x in row) + "</tr>")
        out.append("</tbody></table>")
    out.append("<h2>Figures</h2>")
    for name, fig in report_figures(report):
        out.append(f'<figure id="fig-{e(name)}">{svg(fig)}<figcaption>{e(name)}</figcaption></figure>')
    out.append("</body></html>")
    return "\n".join(out)
