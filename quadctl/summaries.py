"""The other commands' results as tables: linearize, step, compare, sweep, tune, export, identify.

Each function turns one command's result record into titled :mod:`quadctl.tables`
tables (and the lines printed around them); the CLI only prints them. The
stability report's own tables are :mod:`quadctl.report`'s.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from quadctl.analysis.margins import worst_margin
from quadctl.analysis.stability import StabilityReport, json_safe
from quadctl.report import headline, step_label
from quadctl.tables import Column, Table, fmt, markdown_tables, md_escape, print_tables, signed, text_width

if TYPE_CHECKING:
    from quadctl.bridge.px4 import PX4Export
    from quadctl.explore.results import SweepResult
    from quadctl.explore.tune import TuneResult
    from quadctl.linearize import LinearModel
    from quadctl.vehicle import Vehicle

__all__ = [
    "compare_columns", "compare_rows", "export_comparison", "identify_lines", "identify_tables", "linearize_lines",
    "linearize_tables", "print_sweep", "step_tables", "sweep_headline", "sweep_markdown", "sweep_tables",
    "tune_lines", "tune_tables",
]  # fmt: skip


def _matrix(title: str, M: Any, rows: Sequence[str], cols: Sequence[str]) -> Table:
    columns = [Column("", tuple(rows))]
    columns += [Column(c, tuple("0" if v == 0 else f"{v:.4g}" for v in M[:, j])) for j, c in enumerate(cols)]
    return title, columns


def linearize_tables(model: LinearModel) -> list[Table]:
    """A and B, a row per state and a column per state or input."""
    return [
        _matrix("A", model.A, model.state_names, model.state_names),
        _matrix("B", model.B, model.state_names, model.input_names),
    ]


def linearize_lines(vehicle: Vehicle, model: LinearModel, yaw: float) -> tuple[list[str], list[str]]:
    """The lines before the matrices (vehicle, hover point) and after them (eigenvalues, rank, subsystems)."""
    data = model.to_dict()
    before = [
        f"{vehicle.name}: m = {vehicle.mass:g} kg, {vehicle.n_rotors} rotors, "
        f"thrust/weight = {vehicle.thrust_to_weight:.3g}",
        f"hover at {list(model.equilibrium.position)} m, yaw {yaw:g} rad: thrusts "
        f"{[round(f, 6) for f in model.equilibrium.thrusts.tolist()]} N, rotor speeds "
        f"{[round(w, 1) for w in vehicle.hover_speeds.tolist()]} rad/s",
    ]
    after = [
        "open-loop eigenvalues: " + ", ".join(f"{e[0]:.3g}{e[1]:+.3g}j" for e in data["eigenvalues"]),
        f"controllability rank: {data['controllability_rank']} of {model.n_states} "
        f"({'controllable' if data['controllable'] else 'NOT controllable'})",
        "decoupled subsystems: " + "; ".join(f"{s['name']} <- {', '.join(s['inputs'])}" for s in data["subsystems"]),
    ]
    return before, after


def step_tables(report: StabilityReport) -> list[Table]:
    """The report's first step: each metric, nonlinear beside linear."""
    s = report.to_dict()["steps"][0]
    names = tuple(s["linear"])
    return [
        (
            f"step {step_label(report.steps[0])}: {s['status']} ({s['message']})",
            [
                Column("metric", names),
                Column("nonlinear", tuple(fmt(s["nonlinear"].get(k)) for k in names)),
                Column("linear", tuple(fmt(s["linear"].get(k)) for k in names)),
            ],
        )
    ]


def compare_rows(studies: Sequence[str], reports: Sequence[StabilityReport]) -> list[dict[str, Any]]:
    """One row per study: verdict, slowest mode, damping, worst margins, each step's metrics, what failed."""
    rows = []
    for path, rep in zip(studies, reports, strict=True):
        slow = rep.slowest_mode()
        per_step: dict[str, Any] = {}
        for st in rep.steps:
            fig = st.nonlinear
            per_step[f"{step_label(st)}: settling_time_s"] = None if fig is None else fig.metrics.settling_time
            per_step[f"{step_label(st)}: overshoot_pct"] = None if fig is None else fig.metrics.overshoot
        rows.append(
            {
                "study": path,
                "controller": rep.design.kind,
                "verdict": rep.verdict,
                "passed": rep.passed,
                "failed": ", ".join(r.name for r in rep.requirements if not r.passed) or "none",
                "decay_rate_1_s": rep.decay_rate_1_s,
                "slowest_mode_s": None if slow is None else slow.time_constant,
                "min_damping": min((m.damping for m in rep.modes), default=None),
                "min_phase_margin_deg": worst_margin(rep.margins, "phase_margin_deg"),
                "min_gain_margin_db": worst_margin(rep.margins, "gain_margin_db"),
                "min_delay_margin_s": worst_margin(rep.margins, "delay_margin_s"),
                "min_disk_margin": worst_margin(rep.margins, "disk_margin"),
                **per_step,
            }
        )
    return json_safe(rows)


def compare_columns(rows: Sequence[dict[str, Any]]) -> list[Column]:
    """One row per quantity, one column per study (the studies beyond the width are left out first)."""
    names = [k for k in rows[0] if k != "study"]
    cols = [Column("", tuple(names))]
    for r in rows:
        cells = tuple(
            signed(r[k]) if k == "min_gain_margin_db" else r[k] if isinstance(r[k], str) else fmt(r[k], 3)
            for k in names
        )
        cols.append(Column(Path(r["study"]).stem, cells, priority=1))
    return cols


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else json.dumps(v)


def sweep_tables(res: SweepResult) -> list[Table]:
    """Percentiles over the samples, the worst linear figures, and the first failures."""
    d = res.to_dict()
    rows: list[tuple[str, str, dict[str, Any]]] = []
    for label, metrics in d["percentiles"].items():
        for m, q in metrics.items():
            rows.append((label, m, q))
    units = {"settling_time": "s", "overshoot": "%", "final_error": "m/rad", "peak_tilt_deg": "deg",
             "peak_thrust": "N", "saturation": "-"}  # fmt: skip
    pct = [
        Column("run", tuple(r[0] for r in rows)),
        Column("metric", tuple(f"{r[1]} [{units[r[1]]}]" for r in rows)),
        Column("p5", tuple(fmt(r[2]["p5"], 3) for r in rows)),
        Column("p50", tuple(fmt(r[2]["p50"], 3) for r in rows)),
        Column("p95", tuple(fmt(r[2]["p95"], 3) for r in rows)),
        Column("max", tuple(fmt(r[2]["max"], 3) for r in rows)),
        Column("n", tuple(str(r[2]["n"]) for r in rows), priority=1),
    ]
    wm = [(k, v) for k, v in d["worst_margins"].items() if isinstance(v, dict)]
    worst = [
        Column("linear figure (worst sample)", tuple(k for k, _ in wm)),
        Column("value", tuple(signed(v["value"]) if k == "gain_margin_db" else fmt(v["value"], 4) for k, v in wm)),
        Column("sample", tuple(fmt(v["index"]) for _, v in wm)),
    ]
    fails = d["failures"][:20]
    failures = [
        Column("sample", tuple(str(f["index"]) for f in fails)),
        Column("status", tuple(f["status"] for f in fails)),
        Column(
            "values", tuple(", ".join(f"{k}={_short(v)}" for k, v in f["values"].items()) for f in fails), numeric=False
        ),
        Column("reason", tuple(f["reason"] for f in fails), priority=1, numeric=False),
    ]
    out = [("Percentiles over the samples", pct), ("Worst linear figures", worst)]
    if fails:
        out.append((f"Failures (first {len(fails)} of {d['failures_total']}; --only N reruns one)", failures))
    return out


def sweep_headline(res: SweepResult) -> str:
    lo, hi = res.success_rate_ci
    verdict = "PASS" if res.passed else "FAIL"
    need = "" if res.min_success_rate is None else f", required >= {res.min_success_rate:g} (lower bound)"
    return (
        f"{verdict}: {res.successes} of {res.n_samples} samples succeeded ({100 * res.success_rate:.1f} %, 95 % "
        f"interval {100 * lo:.1f} .. {100 * hi:.1f} %{need})"
    )


def print_sweep(res: SweepResult, console: Any = None) -> None:
    """The sweep summary as fitted text tables."""
    from rich.console import Console
    from rich.markup import escape

    con = console or Console(width=text_width())
    con.print(f"[bold {'green' if res.passed else 'red'}]{escape(sweep_headline(res))}[/]")
    t = res.timing
    con.print(
        escape(f"executor {res.executor['kind']} ({res.executor['workers']} worker(s), chunks of "
               f"{res.executor['chunk_size']}); {t['wall_s']:.2f} s, {t['samples_per_s']:.1f} samples/s"),
        highlight=False,
    )  # fmt: skip
    print_tables(con, sweep_tables(res))


def sweep_markdown(res: SweepResult) -> str:
    out = [f"## quadctl sweep: {md_escape(res.study)}", "", f"**{md_escape(sweep_headline(res))}**", ""]
    return "\n".join(out + markdown_tables(sweep_tables(res)))


def tune_tables(res: TuneResult, start: dict[str, float]) -> list[Table]:
    """Each tuned field before and after (``start``: its value in the study), the violation, each requirement."""
    from quadctl.explore.tune import violation

    names: list[str] = []
    before: list[str] = []
    after: list[str] = []
    for fld in res.fields:
        for path in fld.paths:
            names.append(path)
            before.append(fmt(start[path]))
            after.append(fmt(res.values[path]))
    names.append("requirements violation")
    before.append(fmt(violation(res.before)))
    after.append(fmt(violation(res.after)))
    for r0, r1 in zip(res.before.requirements, res.after.requirements, strict=False):
        names.append(r0.name)
        before.append(f"{fmt(r0.value)} {'PASS' if r0.passed else 'FAIL'}")
        after.append(f"{fmt(r1.value)} {'PASS' if r1.passed else 'FAIL'}")
    title = f"quadctl tune: {res.evaluations} evaluations in {res.wall_s:.1f} s"
    return [(title, [Column("", tuple(names)), Column("before", tuple(before)), Column("after", tuple(after))])]


def tune_lines(res: TuneResult) -> list[str]:
    """How the search went, and the headlines before and after."""
    return [f"search: {res.search}", "before: " + headline(res.before), "after:  " + headline(res.after)]


def export_comparison(ex: PX4Export) -> tuple[Table, str]:
    """The study's plant-input margins next to its nearest cascade's, and the caption saying how to read them."""
    assert ex.original is not None and ex.nearest is not None
    a_m, b_m = ex.original.margins, ex.nearest.margins
    caption = f"verdict: study {ex.original.verdict}, nearest cascade {ex.nearest.verdict}"
    if [m.channel for m in a_m] != [m.channel for m in b_m]:
        # A rotor-thrust law (6 channels on a hexa) against the cascade's wrench channels: other break
        # points, so the margins are listed one after the other, not side by side.
        caption += "; the two laws are broken at different plant inputs, so the rows are not paired"
    rows = [(name, m) for name, margins in (("study", a_m), ("cascade", b_m)) for m in margins]
    title = "Margins: the study's law vs the nearest PX4 cascade (loop broken at each plant input)"
    columns = [
        Column("law", tuple(name for name, _ in rows)),
        Column("channel", tuple(m.channel for _, m in rows)),
        Column(
            "GM− / GM+ [dB]",
            tuple(f"{signed(m.gain_margin_lower_db)} / {signed(m.gain_margin_upper_db)}" for _, m in rows),
        ),
        Column("PM [deg]", tuple(fmt(m.phase_margin_deg, 3) for _, m in rows)),
    ]
    return (title, columns), caption


def identify_tables(d: dict[str, Any]) -> list[Table]:
    """The identified quantities (``d``: the identification's ``to_dict()``) with their 95 % intervals."""
    rows: list[tuple[str, float, list[float], str]] = [
        ("motor time constant", d["motor_time_constant"], d["motor_time_constant_ci95"], "s")
    ]
    for j, c in enumerate(("c0", "c1", "c2")):
        tc = d["thrust_curve"]
        rows.append((f"thrust curve {c}", tc["coefficients"][j], tc["coefficients_ci95"][j], "N"))
    for j, ax in enumerate(("Ixx", "Iyy", "Izz")):
        rows.append((ax, d["inertia"][j], d["inertia_ci95"][j], "kg m^2"))
    if d["yaw_moment_per_thrust"] is not None:  # None: no flight excites yaw (the warnings say so)
        rows.append(("yaw moment per thrust", d["yaw_moment_per_thrust"], d["yaw_moment_per_thrust_ci95"], "m"))
        rows.append(("rotor reaction J_r dw/dc", d["rotor_reaction"], d["rotor_reaction_ci95"], "N m s"))
    rows.append(("hover command", d["hover_command"], d["hover_command_ci95"], "-"))
    per = d["thrust_curves_per_motor"]
    for i, (v, ci) in enumerate(zip(per["scale"], per["scale_ci95"], strict=True)):
        rows.append((f"motor {i + 1} thrust / common curve", v, ci, "-"))
    columns = [
        Column("quantity", tuple(r[0] for r in rows), numeric=False),
        Column("value", tuple(f"{r[1]:.4g}" for r in rows)),
        Column("95 % interval", tuple(f"[{r[2][0]:.4g}, {r[2][1]:.4g}]" for r in rows)),
        Column("unit", tuple(r[3] for r in rows)),
    ]
    return [("Identified vehicle (95 % intervals: flights, then their blocks, resampled)", columns)]


def _g3(v: Any) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_g3(x) for x in v) + "]"
    return "n/a" if v is None else f"{v:.3g}"


def identify_lines(d: dict[str, Any]) -> list[str]:
    """Held-out validation, where Izz came from, the windows used, and the notes."""
    val = d["validation"]
    base = val.get("baseline", {})
    where = "held-out" if "logs" not in val else "on " + ", ".join(Path(lg).name for lg in val["logs"])
    return [
        f"{where} validation ({val.get('held_out_s', 0):.1f} s): thrust NRMSE {_g3(val.get('thrust_nrmse'))}, "
        f"angular acceleration NRMSE (roll, pitch, yaw) {_g3(val.get('angular_acceleration_nrmse'))}, "
        f"{val.get('replay_horizon_s', 0):g} s rate replay NRMSE {_g3(val.get('replay_rate_nrmse'))}",
        "baseline that knows nothing of the commands (thrust at its mean, zero angular acceleration, the rate "
        f"held): thrust NRMSE {_g3(base.get('thrust_nrmse'))}, angular acceleration "
        f"{_g3(base.get('angular_acceleration_nrmse'))}, rate replay {_g3(base.get('replay_rate_nrmse'))}",
        f"Izz: {d['izz_source']}",
        "windows: " + "; ".join(f"{Path(w['log']).name} {w['start']:.2f}-{w['end']:.2f} s" for w in d["windows"]),
        *(f"note: {w}" for w in d["warnings"]),
    ]
