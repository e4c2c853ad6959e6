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
    d = report.to_dict()
    modes = [
        [_ev(m.eigenvalue), fmt(m.natural_frequency), fmt(m.damping, 3), fmt(m.time_constant), m.axis]
        for m in report.modes
    ]
    margins = [
        [
            name,
            fmt(m["gain_margin_db"], 3),
            fmt(m["phase_margin_deg"], 3),
            fmt(m["delay_margin_s"], 3),
            fmt(m["disk_margin"], 3),
        ]
        for name, m in d["margins"].items()
    ]
    steps = []
    for s in d["steps"]:
        for kind in ("nonlinear", "linear"):
            m = s[kind]
            steps.append(
                [
                    f"{s['axis']} {s['size']:.3g}",
                    kind,
                    s["status"] if kind == "nonlinear" else "",
                    fmt(m.get("rise_time"), 3),
                    fmt(m.get("settling_time"), 3),
                    fmt(m.get("overshoot"), 3),
                    fmt(m.get("steady_state_error"), 3),
                    fmt(m.get("peak_tilt_deg"), 3),
                    fmt(m.get("peak_thrust"), 3),
                    fmt(m.get("saturation"), 3),
                ]
            )
    reqs = [
        [r["name"], fmt(r["value"]), fmt(r["limit"]), "PASS" if r["passed"] else "FAIL", r.get("reason", "")]
        for r in d["requirements"]
    ]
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
    d = report.to_dict()
    cl = d["closed_loop"]
    where = "continuous time" if cl["domain"] == "continuous" else f"sampled at {cl['rate_hz']:g} Hz"
    failed = [r["name"] for r in d["requirements"] if not r["passed"]]
    result = "PASS" if report.passed else "FAIL"
    text = (
        f"{result}: closed loop {report.verdict.upper()} ({where}, {cl['stability_margin_kind']} = "
        f"{fmt(cl['stability_margin'], 6)})"
    )
    if failed:
        text += f"; failed: {', '.join(failed)}"
    return text


def print_text(report: StabilityReport, console: Any = None) -> None:
    """Rich tables, verdict first."""
    import sys

    from rich.console import Console
    from rich.table import Table

    # Piped output (CI logs) gets a wide fixed width instead of rich's 80 columns.
    con = console or Console(width=None if sys.stdout.isatty() else 140)
    d = report.to_dict()
    colour = "green" if report.passed else "red"
    con.print(f"[bold {colour}]{_headline(report)}[/]")
    st = d["study"]
    ctrl = d["controller"]
    con.print(
        f"study [bold]{st['name']}[/]: vehicle {st['vehicle']['name']}, controller {ctrl['type']} "
        f"({ctrl['input']} input), hover at {st['hover']['position']} m"
    )
    con.print(
        f"open loop: {len(d['open_loop']['eigenvalues'])} eigenvalues at hover, controllable: "
        f"{fmt(d['open_loop']['controllable'])} (rank {d['open_loop']['controllability_rank']})"
    )
    if "bandwidth_ratio" in ctrl:
        con.print(f"inner/outer bandwidth ratio: {ctrl['bandwidth_ratio']:.3g}")
    if "note" in ctrl:
        con.print(f"[dim]{ctrl['note']}[/]")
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
            t.add_column(h)
        for r in rows:
            t.add_row(*r)
        con.print(t)


def to_markdown(report: StabilityReport) -> str:
    """A Markdown page that pastes into a pull request."""
    d = report.to_dict()
    out = [
        f"## quadctl stability report: {d['study']['name']}",
        "",
        f"**{_headline(report)}**",
        "",
        f"Vehicle `{d['study']['vehicle']['name']}`, controller `{d['controller']['type']}` "
        f"({d['controller']['input']} input), quadctl {d['quadctl_version']}.",
        "",
    ]
    if "bandwidth_ratio" in d["controller"]:
        out += [f"Inner/outer bandwidth ratio: {d['controller']['bandwidth_ratio']:.3g}", ""]
    if "note" in d["controller"]:
        out += [f"_{d['controller']['note']}_", ""]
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
