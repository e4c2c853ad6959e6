"""Rendering a :class:`~quadctl.analysis.stability.StabilityReport`: rich text, Markdown, JSON."""

from __future__ import annotations

import json
import math
from typing import Any

from quadctl.analysis.stability import StabilityReport

__all__ = ["to_json", "to_markdown", "print_text", "fmt"]


def fmt(v: Any, digits: int = 4) -> str:
    """Compact number formatting; None/NaN print as an em dash."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "∞" if v > 0 else ("-∞" if v < 0 else "—")
        return f"{v:.{digits}g}"
    return str(v)


def to_json(report: StabilityReport) -> str:
    """The JSON contract, deterministic (same study, same text)."""
    return json.dumps(report.to_dict(), indent=2, allow_nan=False)


def _ev(e: complex) -> str:
    return f"{e.real:.4g}{e.imag:+.4g}j" if abs(e.imag) > 0 else f"{e.real:.4g}"


def _rows(report: StabilityReport) -> dict[str, list[list[str]]]:
    modes = [
        [_ev(m.eigenvalue), fmt(m.natural_frequency), fmt(m.damping, 3), fmt(m.time_constant), m.axis]
        for m in report.modes
    ]
    margins = [
        [
            m.channel,
            fmt(m.gain_margin_db, 3),
            fmt(m.phase_margin_deg, 3),
            fmt(m.delay_margin_s, 3),
            fmt(m.disk_margin, 3),
        ]
        for m in report.margins
    ]
    steps = []
    for s in report.steps:
        for kind, fig in (("nonlinear", s.nonlinear), ("linear", s.linear)):
            m = None if fig is None else fig.metrics
            steps.append(
                [
                    f"{s.axis} {s.size:.3g}",
                    kind,
                    s.status if kind == "nonlinear" else "",
                    fmt(None if m is None else m.rise_time, 3),
                    fmt(None if m is None else m.settling_time, 3),
                    fmt(None if m is None else m.overshoot, 3),
                    fmt(None if m is None else m.steady_state_error, 3),
                    fmt(None if fig is None else fig.peak_tilt_deg, 3),
                    fmt(None if fig is None else fig.peak_thrust, 3),
                    fmt(None if fig is None else fig.saturation, 3),
                ]
            )
    reqs = [[r.name, fmt(r.value), fmt(r.limit), "PASS" if r.passed else "FAIL", r.reason] for r in report.requirements]
    return {"modes": modes, "margins": margins, "steps": steps, "requirements": reqs}


HEAD = {
    "modes": ["eigenvalue", "ωn [rad/s]", "ζ", "τ [s]", "axis"],
    "margins": ["channel", "GM [dB]", "PM [deg]", "delay [s]", "disk"],
    "steps": [
        "step",
        "model",
        "status",
        "rise [s]",
        "settle [s]",
        "overshoot [%]",
        "ss error",
        "tilt [deg]",
        "max thrust [N]",
        "saturation",
    ],
    "requirements": ["requirement", "value", "limit", "result", "note"],
}


def _headline(report: StabilityReport) -> str:
    dt = report.loop.dt
    where = "continuous time" if dt is None else f"sampled at {1.0 / dt:g} Hz"
    kind = "max Re(s)" if dt is None else "max |z|"
    failed = [r.name for r in report.requirements if not r.passed]
    result = "PASS" if report.passed else "FAIL"
    text = f"{result}: closed loop {report.verdict.upper()} ({where}, {kind} = {fmt(report.stability_margin, 6)})"
    if failed:
        text += f"; failed: {', '.join(failed)}"
    return text


def print_text(report: StabilityReport, console: Any = None) -> None:
    """Rich tables, verdict first."""
    import sys

    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    # Piped output (CI logs) gets a wide fixed width instead of rich's 80 columns.
    con = console or Console(width=None if sys.stdout.isatty() else 140)
    colour = "green" if report.passed else "red"
    con.print(f"[bold {colour}]{_headline(report)}[/]", markup=True)
    st, d = report.study, report.design
    con.print(
        f"study [bold]{escape(str(st['name']))}[/]: vehicle {escape(str(st['vehicle']['name']))}, controller {d.kind} "
        f"({d.linear.input} input), hover at {escape(str(st['hover']['position']))} m"
    )
    con.print(
        f"open loop: {len(report.open_loop_eigenvalues)} eigenvalues at hover, controllable: "
        f"{fmt(report.controllable)} (rank {report.controllability_rank})"
    )
    if d.bandwidth_ratio is not None:
        con.print(f"inner/outer bandwidth ratio: {d.bandwidth_ratio:.3g}")
    if d.note is not None:
        con.print(f"[dim]{escape(d.note)}[/]")
    for key, title in (
        ("modes", "Closed-loop modes"),
        ("margins", "Margins (loop broken at each plant input)"),
        ("steps", "Steps: nonlinear simulation vs linear prediction"),
        ("requirements", "Requirements"),
    ):
        rows = _rows(report)[key]
        if not rows:
            continue
        t = Table(title=title)
        for h in HEAD[key]:
            t.add_column(escape(h))
        for r in rows:
            t.add_row(*r)
        con.print(t)


def to_markdown(report: StabilityReport) -> str:
    """A Markdown page that pastes into a pull request."""
    st, d = report.study, report.design
    out = [
        f"## quadctl stability report: {st['name']}",
        "",
        f"**{_headline(report)}**",
        "",
        f"Vehicle `{st['vehicle']['name']}`, controller `{d.kind}` ({d.linear.input} input), quadctl {report.version}.",
        "",
    ]
    if d.bandwidth_ratio is not None:
        out += [f"Inner/outer bandwidth ratio: {d.bandwidth_ratio:.3g}", ""]
    if d.note is not None:
        out += [f"_{d.note}_", ""]
    rows = _rows(report)
    for key, title in (
        ("requirements", "Requirements"),
        ("modes", "Closed-loop modes"),
        ("margins", "Margins"),
        ("steps", "Steps (nonlinear vs linear)"),
    ):
        if not rows[key]:
            continue
        out += [f"### {title}", "", "| " + " | ".join(HEAD[key]) + " |", "|" + "---|" * len(HEAD[key])]
        out += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows[key]]
        out.append("")
    return "\n".join(out)
