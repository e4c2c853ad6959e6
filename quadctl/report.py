"""Rendering a :class:`~quadctl.analysis.stability.StabilityReport`: rich text, Markdown, JSON.

Text and Markdown read the report's records; JSON is ``to_dict()``. The
tables are :mod:`quadctl.tables`' (fitted to the terminal, numbers never cut);
the other commands' tables are in :mod:`quadctl.summaries`.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np

from quadctl.analysis.modes import DEADBEAT, Mode, verdict
from quadctl.analysis.stability import StabilityReport
from quadctl.analysis.verification import StepResult
from quadctl.controllers.info import ControllerInfo, MPCInfo
from quadctl.explore.uncertainty import UncertaintyVerdict
from quadctl.states import STATE_NAMES, UNITS
from quadctl.tables import Column, Table, fit_columns, fmt, markdown_tables, md_escape, print_tables, signed, text_width

__all__ = ["to_json", "to_markdown", "print_text", "fmt", "headline", "Column", "fit_columns", "text_width"]


def to_json(report: StabilityReport) -> str:
    """The JSON contract, deterministic (same study, same text)."""
    return json.dumps(report.to_dict(), indent=2, allow_nan=False)


def _ev(e: complex) -> str:
    return f"{e.real:.4g}{e.imag:+.4g}j" if abs(e.imag) > 0 else f"{e.real:.4g}"


def step_label(s: StepResult) -> str:
    """The step in the study's own unit: ``x 0.5 m``, ``yaw 30 deg`` (``yaw 0.52 rad`` when given in rad)."""
    if s.step.size_deg is not None:
        text = f"{s.axis} {s.step.size_deg:g} deg"
        if not math.isclose(s.flown_size, s.size):
            text += f" (flown {math.degrees(s.flown_size):.3g} deg)"
        return text
    unit = "rad" if s.axis == "yaw" else "m"
    text = f"{s.axis} {s.size:.3g} {unit}"
    if not math.isclose(s.flown_size, s.size):
        text += f" (flown {s.flown_size:.3g} {unit})"
    return text


def _design_columns(report: StabilityReport) -> list[Column]:
    """The design model's margins beside the flown loop's, when the study flies another vehicle."""
    d = report.design_model
    if d is None:
        return []
    dm = {m.channel: m for m in d.margins}
    ch = [m.channel for m in report.margins]
    return [
        Column("design PM [deg]", tuple(fmt(dm[c].phase_margin_deg, 3) if c in dm else "—" for c in ch), priority=2),
        Column("design GM [dB]", tuple(signed(dm[c].gain_margin_db) if c in dm else "—" for c in ch), priority=2),
        Column("design delay [s]", tuple(fmt(dm[c].delay_margin_s, 3) if c in dm else "—" for c in ch), priority=3),
    ]


def report_tables(report: StabilityReport) -> list[Table]:
    """Every table of the report as titled columns (shared by text and Markdown)."""
    out: list[Table] = []
    req = report.requirements
    out.append(
        (
            "Requirements",
            [
                Column("requirement", tuple(r.name for r in req)),
                Column("value", tuple(r.shown or _req_value(r.name, r.value) for r in req)),
                Column("limit", tuple(fmt(r.limit) for r in req)),
                Column("result", tuple("PASS" if r.passed else "FAIL" for r in req)),
                Column("note", tuple(r.reason for r in req), priority=1, numeric=False),
            ],
        )
    )
    md, beat = split_deadbeat(report)
    title = "Closed-loop modes"
    if beat:
        title += f" ({len(beat)} deadbeat poles, |z| < {DEADBEAT:g}, in the last row)"
    mode_rows = [
        (_ev(m.eigenvalue), fmt(m.natural_frequency), fmt(m.damping, 3), fmt(m.time_constant), m.axis, m.participation)
        for m in md
    ]
    if beat:
        # Filter and hold registers whose state is gone within one sample: not motion modes.
        mode_rows.append((f"{len(beat)} at |z| < {DEADBEAT:g}", "—", "—", f"< {report.loop.dt:g}", "deadbeat", ()))
    out.append(
        (
            title,
            [
                Column("eigenvalue", tuple(r[0] for r in mode_rows)),
                Column("ωn [rad/s]", tuple(r[1] for r in mode_rows)),
                Column("ζ [-]", tuple(r[2] for r in mode_rows)),
                Column("τ [s]", tuple(r[3] for r in mode_rows)),
                Column("mode", tuple(r[4] for r in mode_rows)),
                Column(
                    "participation",
                    tuple(", ".join(f"{g} {f:.2f}" for g, f in r[5]) for r in mode_rows),
                    priority=1,
                    numeric=False,
                ),
            ],
        )
    )
    mg = report.margins
    out.append(
        (
            "Margins (loop broken at each plant input)",
            [
                Column("channel", tuple(m.channel for m in mg)),
                Column("GM [dB]", tuple(signed(m.gain_margin_db) for m in mg)),
                Column("GM− [dB]", tuple(signed(m.gain_margin_lower_db) for m in mg), priority=3),
                Column("GM+ [dB]", tuple(signed(m.gain_margin_upper_db) for m in mg), priority=3),
                Column("PM [deg]", tuple(fmt(m.phase_margin_deg, 3) for m in mg)),
                Column("delay [s]", tuple(fmt(m.delay_margin_s, 3) for m in mg)),
                Column("disk α [-]", tuple(fmt(m.disk_margin, 3) for m in mg)),
                Column("disk GM [dB]", tuple(_interval(m.disk_gain_margin_db) for m in mg), priority=4),
                Column("disk PM [deg]", tuple(fmt(m.disk_phase_margin_deg, 3) for m in mg), priority=4),
                Column("Ms [-]", tuple(fmt(m.sensitivity_peak, 3) for m in mg), priority=2),
                Column("Mt [-]", tuple(fmt(m.complementary_peak, 3) for m in mg), priority=3),
                *_design_columns(report),
            ],
        )
    )
    ax = report.axis_margins
    if ax:
        out.append(
            (
                "Margins at the axis channels (the rotor commands as the wrench they make; the requirements "
                "judge the worse of these and the rotors')",
                [
                    Column("channel", tuple(m.channel for m in ax)),
                    Column("GM− [dB]", tuple(signed(m.gain_margin_lower_db) for m in ax)),
                    Column("GM+ [dB]", tuple(signed(m.gain_margin_upper_db) for m in ax)),
                    Column("PM [deg]", tuple(fmt(m.phase_margin_deg, 3) for m in ax)),
                    Column("ωc [rad/s]", tuple(fmt(m.gain_crossover_rad_s, 3) for m in ax), priority=2),
                    Column("delay [s]", tuple(fmt(m.delay_margin_s, 3) for m in ax)),
                    Column("disk α [-]", tuple(fmt(m.disk_margin, 3) for m in ax), priority=2),
                ],
            )
        )
    if report.cascade:
        rows = [(c, m) for c in report.cascade for m in c.margins]
        out.append(
            (
                "Margins inside the cascade (each loop broken at its output, outer loops open)",
                [
                    Column(
                        "loop", tuple(c.name if i == 0 else "" for c in report.cascade for i in range(len(c.margins)))
                    ),
                    Column("axis", tuple(m.channel for _, m in rows)),
                    Column("GM− [dB]", tuple(signed(m.gain_margin_lower_db) for _, m in rows), priority=3),
                    Column("GM+ [dB]", tuple(signed(m.gain_margin_upper_db) for _, m in rows)),
                    Column("PM [deg]", tuple(fmt(m.phase_margin_deg, 3) for _, m in rows)),
                    Column("ωc [rad/s]", tuple(fmt(m.gain_crossover_rad_s, 3) for _, m in rows)),
                    Column("delay [s]", tuple(fmt(m.delay_margin_s, 3) for _, m in rows), priority=2),
                    Column("disk α [-]", tuple(fmt(m.disk_margin, 3) for _, m in rows), priority=2),
                    Column("closed", tuple(c.verdict for c, _ in rows), priority=4),
                ],
            )
        )
    labels, kinds, status, rise, settle, over, err, tilt, thrust, sat = ([] for _ in range(10))
    for s in report.steps:
        unit = "rad" if s.axis == "yaw" else "m"
        for kind, fig in (("nonlinear", s.nonlinear), ("linear", s.linear)):
            m = None if fig is None else fig.metrics
            labels.append(step_label(s) if kind == "nonlinear" else "")
            kinds.append(kind)
            status.append(s.status if kind == "nonlinear" else ("" if fig is not None else "unstable"))
            rise.append(fmt(None if m is None else m.rise_time, 3))
            settle.append(fmt(None if m is None else m.settling_time, 3))
            over.append(fmt(None if m is None else m.overshoot, 3))
            err.append("—" if m is None else f"{m.steady_state_error:.2g} {unit}")
            tilt.append(fmt(None if fig is None else fig.peak_tilt_deg, 3))
            thrust.append(fmt(None if fig is None else fig.peak_thrust, 3))
            sat.append(fmt(None if fig is None else fig.saturation, 3))
    if report.steps:
        out.append(
            (
                "Steps: nonlinear simulation vs linear prediction",
                [
                    Column("step", tuple(labels)),
                    Column("model", tuple(kinds)),
                    Column("status", tuple(status)),
                    Column("rise [s]", tuple(rise)),
                    Column("settle [s]", tuple(settle)),
                    Column("OS [%]", tuple(over)),
                    Column("ss error", tuple(err), priority=1),
                    Column("tilt [deg]", tuple(tilt), priority=2),
                    Column("max thrust [N]", tuple(thrust), priority=3),
                    Column("saturation [-]", tuple(sat), priority=4),
                ],
            )
        )
    runs = [s for s in report.steps if s.mpc is not None]
    if runs:
        out.append(
            (
                "MPC solves per nonlinear run",
                [
                    Column("step", tuple(step_label(s) for s in runs)),
                    Column("solves", tuple(str(s.mpc["solves"]) for s in runs if s.mpc)),
                    Column("fallbacks", tuple(str(s.mpc["fallbacks"]) for s in runs if s.mpc)),
                    Column("shifted plan", tuple(str(s.mpc["fallbacks_shifted_plan"]) for s in runs if s.mpc)),
                    Column("LQR", tuple(str(s.mpc["fallbacks_lqr"]) for s in runs if s.mpc)),
                    Column("infeasible", tuple(str(s.mpc["infeasible"]) for s in runs if s.mpc)),
                    Column(
                        "worst solve [ms]",
                        tuple(fmt(1e3 * _max_solve_time(s.sim.controller_info), 3) for s in runs),
                        priority=1,
                    ),
                ],
            )
        )
    if isinstance(report.uncertainty, UncertaintyVerdict):
        out.append(_uncertainty_table(report.uncertainty))
    out.append(_gain_table(report))
    return out


_SHORT = {
    "motor_time_constant": "T_m",
    "inertia_xx": "Ixx",
    "inertia_yy": "Iyy",
    "inertia_zz": "Izz",
    "yaw_moment_per_thrust": "kappa",
}


def _uncertainty_table(u: UncertaintyVerdict) -> Table:
    """Each figure's worst case over the identified box and the vehicle where it sits; the pass fraction."""
    d = u.to_dict()
    names = list(d["worst_case"])
    where = [", ".join(f"{_SHORT[k]} {v:.4g}" for k, v in d["worst_vehicle"][n].items()) for n in names]
    box = ", ".join(f"{_SHORT[n]} [{p['interval'][0]:.4g}, {p['interval'][1]:.4g}]" for n, p in d["parameters"].items())
    return (
        f"Over the identified uncertainty ({box}): worst case (corners, centre, compass search); {u.statement()}",
        [
            Column("figure", tuple(names), numeric=False),
            Column("worst", tuple(fmt(d["worst_case"][n], 4) for n in names)),
            Column("at", tuple(where), numeric=False),
        ],
    )


def split_deadbeat(report: StabilityReport) -> tuple[list[Mode], list[Mode]]:
    """The report's modes split into motion modes and deadbeat poles (sampled loops only)."""
    if report.loop.dt is None:
        return list(report.modes), []
    keep = [m for m in report.modes if abs(m.eigenvalue) >= DEADBEAT]
    return keep, [m for m in report.modes if abs(m.eigenvalue) < DEADBEAT]


def _interval(iv: tuple[float, float | None] | None) -> str:
    if iv is None:
        return "—"
    hi = "∞" if iv[1] is None else f"{iv[1]:+.3g}"
    return f"[{iv[0]:+.3g}, {hi}]"


def _req_value(name: str, value: float | None) -> str:
    if name == "min_gain_margin_db":
        return signed(value)
    if name == "failed_nonlinear_runs" and value is not None:
        return f"{value:.0f}"
    return fmt(value)


_STATE_UNITS = dict(zip(STATE_NAMES, UNITS, strict=True))
_STATE_UNITS.update({"int_x": "m s", "int_y": "m s", "int_z": "m s", "int_psi": "rad s"})
_STATE_UNITS.update({"int_p": "rad", "int_q": "rad", "int_r": "rad"})
# The Crazyflie cascade's integrators, in the firmware's units (deg, m).
_STATE_UNITS.update({f"rate_integ_{a}": "deg" for a in ("roll", "pitch", "yaw")})
_STATE_UNITS.update({f"att_integ_{a}": "deg s" for a in ("roll", "pitch", "yaw")})
_STATE_UNITS.update({f"vel_integ_{a}": "m" for a in "xyz"})
_STATE_UNITS.update({f"pos_integ_{a}": "m s" for a in "xyz"})


#: Controller states that are a filter's or a hold's registers (PX4's cascade: gyro_lp1_p, vel_prev_x,
#: hold_thrust_z, ...): folded into one row of the gain table.
_REGISTER = re.compile(r"_lp\d?_|_lp$|_prev_|^hold_")


_CHANNEL_STATE = re.compile(r"^(?:motor_estimate|delay_command\d+_)(\d+)$")


def _unit_of(state: str, channels: tuple[str, ...]) -> str:
    """A state's unit; a law's motor estimate and a command in flight carry their input channel's (u1 and
    rotor thrusts [N], moments [N m])."""
    m = _CHANNEL_STATE.match(state)
    if m is None:
        return _STATE_UNITS.get(state, "-")
    k = int(m.group(1)) - 1
    if not 0 <= k < len(channels):
        return "-"
    return "N m" if channels[k] in ("Mx", "My", "Mz") else "N"


def _gain_table(report: StabilityReport) -> Table:
    """The gain K (du = -K [dx; xi]) transposed: one row per state, one column per input channel."""
    d = report.design
    K = d.gain
    states = [*report.loop.state_names[:12], *d.linear.state_names]
    chan = report.loop.channel_names
    names = states[: K.shape[1]]
    shown = [j for j, n in enumerate(names) if not _REGISTER.search(n)]
    folded = [j for j in range(len(names)) if j not in shown]
    labels = [f"{names[j]} [{_unit_of(names[j], chan)}]" for j in shown]
    if folded:
        labels.append(f"{len(folded)} filter and hold registers (largest |K|)")
    cols = [Column("state", tuple(labels))]
    for i, c in enumerate(chan):
        # Entries below 1e-9 of the channel's largest are round-off of a zero (decoupled axes).
        tiny = 1e-9 * float(np.abs(K[i]).max())
        cells = ["0" if abs(K[i, j]) <= tiny else f"{K[i, j]:.4g}" for j in shown]
        if folded:
            big = float(np.abs(K[i, folded]).max())
            cells.append("0" if big <= tiny else f"{big:.4g}")
        cols.append(Column(c, tuple(cells)))
    title = f"Gain K ({d.linear.input} channels; du = -K [dx; integrators])"
    if folded:
        title += f"; {len(folded)} filter and hold registers folded into the last row (JSON: controller.gain)"
    return title, cols


def _max_solve_time(info: ControllerInfo | None) -> float:
    return info.max_solve_time if isinstance(info, MPCInfo) else 0.0


def headline(report: StabilityReport) -> str:
    """One line: PASS/FAIL, the verdict, and what failed."""
    dt = report.loop.dt
    where = "continuous time" if dt is None else f"sampled at {1.0 / dt:g} Hz"
    raw = (
        f"max Re(s) = {fmt(report.spectral_abscissa, 4)}"
        if dt is None
        else f"max |z| = {fmt(report.spectral_radius, 6)}"
    )
    detail = f"({where}; decay rate {fmt(report.decay_rate_1_s, 4)} 1/s, {raw})"
    mr = report.multirate
    if mr is not None and mr.verdict != "stable" and mr.verdict == report.verdict:
        detail = (
            f"with the outer loops at their own rates (exact multi-rate loop, max |z| = "
            f"{fmt(mr.spectral_radius, 6)} per {1e3 * mr.period_s:g} ms)"
        )
    fl = report.flown
    if fl is not None and fl.verdict != "stable" and fl.verdict == report.verdict:
        at_rate = f"at the physics rate {fl.rate_hz:g} Hz (max |z| = {fmt(fl.spectral_radius, 4)})"
        if verdict(report.eigenvalues, None)[0] == "stable":
            detail = (
                f"when flown {at_rate}, though stable in continuous time (decay rate "
                f"{fmt(report.decay_rate_1_s, 4)} 1/s): give controller.rate_hz or a slower design"
            )
        else:
            # The law fails the model itself: sampling is not the cause, and a rate would not cure it.
            detail = (
                f"in continuous time (decay rate {fmt(report.decay_rate_1_s, 4)} 1/s, {raw}), and so when flown "
                f"{at_rate}: the law does not stabilise the model"
            )
    failed = [r.name for r in report.requirements if not r.passed]
    if report.passed:
        return f"PASS: {report.verdict} {detail}; all {len(report.requirements)} requirements met"
    if report.verdict == "stable":
        return f"FAIL: stable {detail}, but {', '.join(failed)} failed"
    text = f"FAIL: {report.verdict} {detail}"
    if failed:
        text += f"; also failed: {', '.join(failed)}"
    return text


def intro_lines(report: StabilityReport) -> list[str]:
    st, d = report.study, report.design
    lines = [
        f"study {st['name']}: vehicle {st['vehicle']['name']}, controller {d.kind} ({d.linear.input} input), "
        f"hover at ({', '.join(f'{v:g}' for v in st['hover']['position'])}) m",
        f"open loop: {len(report.open_loop_eigenvalues)} eigenvalues at hover, controllable: "
        f"{fmt(report.controllable)} (rank {report.controllability_rank})",
    ]
    if d.bandwidth_ratio is not None:
        lines.append(
            f"inner/outer bandwidth ratio {d.bandwidth_ratio:.3g} (roll/pitch over x/y natural frequency; "
            "the cascade analysis assumes it well above 1)"
        )
    elif d.note is not None:
        lines.append(d.note)
    params_line = getattr(d.controller, "params_line", None)
    line = params_line() if callable(params_line) else None
    if line is not None:
        lines.append(line)
    rc = report.recovery
    if rc is not None:
        counts = "" if rc.mpc is None else f"; MPC: {rc.mpc['fallbacks']} of {rc.mpc['solves']} solves fell back"
        lines.append(
            f"recovery from the initial offset (simulation.initial_offset): {rc.status}, {rc.final_error_m:.3g} m "
            f"from hover at the end, peak tilt {rc.peak_tilt_deg:.3g} deg{counts}"
        )
    mr = report.multirate
    if mr is not None:
        lines.append(
            f"multi-rate loop, exact over its {1e3 * mr.period_s:g} ms period ({mr.samples} rate-loop samples): "
            f"{mr.verdict}, decay rate {fmt(mr.decay_rate_1_s, 4)} 1/s, max |z| = {fmt(mr.spectral_radius, 6)} per "
            f"period (single-rate model: {fmt(mr.single_rate_radius, 6)}); the verdict is the worse of the two"
        )
    dm = report.design_model
    if dm is not None:
        pms = [m.phase_margin_deg for m in dm.margins if m.phase_margin_deg is not None]
        lines.append(
            "the flown vehicle is not the design model: every figure is the designed law on the flown vehicle; on "
            f"its design model the loop is {dm.verdict}, decay rate {fmt(dm.decay_rate_1_s, 4)} 1/s, damping "
            f"{fmt(dm.min_damping, 3)}" + (f", worst PM {min(pms):.3g} deg" if pms else "") + " (design columns)"
        )
    return lines


def print_text(report: StabilityReport, console: Any = None) -> None:
    """Rich tables, verdict first, fitted to the terminal width (see :func:`text_width`)."""
    from rich.console import Console
    from rich.markup import escape

    con = console or Console(width=text_width())
    colour = "green" if report.passed else "red"
    con.print(f"[bold {colour}]{escape(headline(report))}[/]")
    for line in intro_lines(report):
        con.print(escape(line), highlight=False)
    print_tables(con, report_tables(report))


def to_markdown(report: StabilityReport) -> str:
    """A Markdown page that pastes into a pull request (every column); the study's own text is escaped."""
    st, d = report.study, report.design
    out = [
        f"## quadctl stability report: {md_escape(st['name'])}",
        "",
        f"**{md_escape(headline(report))}**",
        "",
        f"Vehicle {md_escape(st['vehicle']['name'])}, controller `{d.kind}` ({d.linear.input} input), "
        f"quadctl {report.version}.",
        "",
    ]
    lines = intro_lines(report)
    out += [*(f"{md_escape(line)}." for line in lines[2:]), ""] if len(lines) > 2 else []
    return "\n".join(out + markdown_tables(report_tables(report)))
