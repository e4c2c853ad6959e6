"""The ``quadctl`` command line (typer + rich).

A user's mistake (bad arguments, a bad config) ends with one line on stderr
and exit code 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import json
import sys
from enum import Enum
from typing import Annotated, Any

import typer

from quadctl.errors import QuadctlError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Control-design workbench for quadrotor hover stabilisation.",
)

_STATE = {"debug": False}


class Fmt(str, Enum):
    text = "text"
    json = "json"


class InputKind(str, Enum):
    thrusts = "thrusts"
    wrench = "wrench"


def _fail(exc: BaseException) -> None:
    if _STATE["debug"]:
        raise exc
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(2)


@app.callback()
def _main(debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks for errors.")] = False) -> None:
    _STATE["debug"] = debug


def _matrix_table(title: str, M: Any, rows: tuple[str, ...], cols: tuple[str, ...]) -> Any:
    from rich.table import Table

    t = Table(title=title, show_lines=False)
    t.add_column("")
    for c in cols:
        t.add_column(c, justify="right")
    for name, row in zip(rows, M, strict=True):
        t.add_row(name, *("0" if v == 0 else f"{v:.4g}" for v in row))
    return t


@app.command()
def linearize(
    vehicle: Annotated[str, typer.Argument(help="Preset name or vehicle YAML path.")] = "crazyflie",
    position: Annotated[tuple[float, float, float], typer.Option(help="Hover position X Y Z [m].")] = (0.0, 0.0, 0.0),
    yaw: Annotated[float, typer.Option(help="Hover yaw [rad].")] = 0.0,
    inputs: Annotated[InputKind, typer.Option(help="Input channels.")] = InputKind.thrusts,
    fmt: Annotated[Fmt, typer.Option("--format", help="Output format.")] = Fmt.text,
) -> None:
    """Hover equilibrium, A and B, open-loop eigenvalues and controllability of a vehicle."""
    from quadctl.linearize import linearize as _linearize
    from quadctl.plant import Quadrotor

    try:
        plant = Quadrotor(vehicle)
        model = _linearize(plant, plant.hover(position, yaw), inputs=inputs.value)
    except QuadctlError as exc:
        _fail(exc)
        return
    data = model.to_dict()
    data["vehicle"] = plant.vehicle.to_dict()
    if fmt is Fmt.json:
        typer.echo(json.dumps(data, indent=2))
        return
    from rich.console import Console

    con = Console()
    v = plant.vehicle
    con.print(f"[bold]{v.name}[/]: m = {v.mass:g} kg, {v.n_rotors} rotors, thrust/weight = {v.thrust_to_weight:.3g}")
    con.print(
        f"hover at {list(model.equilibrium.position)} m, yaw {yaw:g} rad: thrusts "
        f"{[round(f, 6) for f in model.equilibrium.thrusts.tolist()]} N, rotor speeds "
        f"{[round(w, 1) for w in v.hover_speeds.tolist()]} rad/s"
    )
    con.print(_matrix_table("A", model.A, model.state_names, model.state_names))
    con.print(_matrix_table("B", model.B, model.state_names, model.input_names))
    ev = ", ".join(f"{e[0]:.3g}{e[1]:+.3g}j" for e in data["eigenvalues"])
    con.print(f"open-loop eigenvalues: {ev}")
    con.print(
        f"controllability rank: {data['controllability_rank']} of {model.n_states} "
        f"({'controllable' if data['controllable'] else 'NOT controllable'})"
    )
    con.print(
        "decoupled subsystems: " + "; ".join(f"{s['name']} <- {', '.join(s['inputs'])}" for s in data["subsystems"])
    )


class ReportFmt(str, Enum):
    text = "text"
    json = "json"
    markdown = "markdown"


class Axis(str, Enum):
    x = "x"
    y = "y"
    z = "z"
    yaw = "yaw"


StudyArg = Annotated[str | None, typer.Argument(help="Study YAML (default: the bundled Crazyflie LQR study).")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a field: key.path=value (repeatable).")]


def _study(path: str | None, sets: list[str] | None) -> Any:
    from quadctl.study import load_study

    return load_study(path, overrides=sets or ())


@app.command()
def report(
    study: StudyArg = None,
    fmt: Annotated[ReportFmt, typer.Option("--format", help="Output format.")] = ReportFmt.text,
    plots: Annotated[str | None, typer.Option("--plots", help="Folder to write PNG figures into.")] = None,
    sets: SetOpt = None,
) -> None:
    """Stability report: modes, margins, nonlinear steps, requirements. Exit 0 = stable and all passed."""
    try:
        rep = _study(study, sets).report()
        if plots:
            from quadctl.plots import write_plots

            written = write_plots(rep, plots)
    except QuadctlError as exc:
        _fail(exc)
        return
    from quadctl import report as render

    if fmt is ReportFmt.json:
        typer.echo(render.to_json(rep))
    elif fmt is ReportFmt.markdown:
        typer.echo(render.to_markdown(rep))
    else:
        render.print_text(rep)
    if plots:
        typer.echo(f"wrote {len(written)} figures to {plots}", err=True)
    raise typer.Exit(rep.exit_code)


@app.command()
def simulate(
    study: Annotated[str, typer.Argument(help="Study YAML.")],
    csv: Annotated[str | None, typer.Option("--csv", help="Write the run as CSV.")] = None,
    npz: Annotated[str | None, typer.Option("--npz", help="Write the run as NumPy .npz.")] = None,
    plot: Annotated[str | None, typer.Option("--plot", help="Write a PNG of the run.")] = None,
    sets: SetOpt = None,
) -> None:
    """Fly the study's controller from its initial offset; exit 1 unless the run ends ok."""
    try:
        st = _study(study, sets)
        res = st.simulate()
    except QuadctlError as exc:
        _fail(exc)
        return
    if csv:
        res.to_csv(csv)
    if npz:
        res.to_npz(npz)
    if plot:
        from quadctl.plots import plot_simulation

        plot_simulation(res, plot)
    import math

    x = res.x[-1]
    typer.echo(f"status: {res.status} ({res.message})")
    typer.echo(f"final position [m]: {x[0]:.4f} {x[1]:.4f} {x[2]:.4f}; yaw {math.degrees(x[5]):.3f} deg")
    typer.echo(f"max tilt: {math.degrees(res.max_tilt):.2f} deg; rotor saturation: {res.saturation_fraction:.3f}")
    raise typer.Exit(0 if res.ok else 1)


@app.command()
def step(
    study: Annotated[str, typer.Argument(help="Study YAML.")],
    axis: Annotated[Axis, typer.Option("--axis", help="Axis of the set-point step.")],
    size: Annotated[float, typer.Option("--size", help="Step size [m] (yaw: [rad]).")],
    fmt: Annotated[Fmt, typer.Option("--format", help="Output format.")] = Fmt.text,
    sets: SetOpt = None,
) -> None:
    """One set-point step: nonlinear simulation next to the linear prediction."""
    try:
        if size == 0 or size != size:
            from quadctl.errors import ConfigError

            raise ConfigError("--size", "must be non-zero and finite", size)
        st = _study(study, [*(sets or []), f"steps=[{{axis: {axis.value}, size: {size!r}}}]"])
        rep = st.report()
    except QuadctlError as exc:
        _fail(exc)
        return
    s = rep.to_dict()["steps"][0]
    if fmt is Fmt.json:
        typer.echo(json.dumps(s, indent=2))
    else:
        from rich.console import Console
        from rich.table import Table

        from quadctl.report import fmt as f

        t = Table(title=f"step {axis.value} = {size:g}: {s['status']} ({s['message']})")
        t.add_column("metric")
        t.add_column("nonlinear", justify="right")
        t.add_column("linear", justify="right")
        for k in s["linear"]:
            t.add_row(k, f(s["nonlinear"].get(k)), f(s["linear"].get(k)))
        Console().print(t)
    raise typer.Exit(0 if s["status"] == "ok" else 1)


@app.command()
def compare(
    studies: Annotated[list[str], typer.Argument(help="Two or more study YAMLs.")],
    fmt: Annotated[Fmt, typer.Option("--format", help="Output format.")] = Fmt.text,
    sets: SetOpt = None,
) -> None:
    """Controllers or gains side by side: verdict, slowest mode, damping, margins, step metrics."""
    rows = []
    try:
        for path in studies:
            rep = _study(path, sets).report()
            d = rep.to_dict()
            slow = rep.slowest_mode()
            ms = d["margins"].values()

            def worst(key: str, values: Any = ms) -> float | None:
                vals = [abs(m[key]) if key == "gain_margin_db" else m[key] for m in values if m[key] is not None]
                return min(vals) if vals else None

            first = d["steps"][0]["nonlinear"] if d["steps"] else {}
            rows.append(
                {
                    "study": path,
                    "controller": d["controller"]["type"],
                    "verdict": d["verdict"],
                    "passed": d["passed"],
                    "slowest_mode_s": None if slow is None else slow.time_constant,
                    "min_damping": min((m.damping for m in rep.modes), default=None),
                    "min_phase_margin_deg": worst("phase_margin_deg"),
                    "min_gain_margin_db": worst("gain_margin_db"),
                    "min_delay_margin_s": worst("delay_margin_s"),
                    "min_disk_margin": worst("disk_margin"),
                    "first_step": f"{d['steps'][0]['axis']} {d['steps'][0]['size']:g}" if d["steps"] else None,
                    "settling_time_s": first.get("settling_time"),
                    "overshoot_pct": first.get("overshoot"),
                }
            )
    except QuadctlError as exc:
        _fail(exc)
        return
    from quadctl.analysis.stability import json_safe

    rows = json_safe(rows)
    if fmt is Fmt.json:
        typer.echo(json.dumps(rows, indent=2))
    else:
        from rich.console import Console
        from rich.table import Table

        from quadctl.report import fmt as f

        t = Table(title="quadctl compare")
        for k in rows[0]:
            t.add_column(k)
        for r in rows:
            t.add_row(*(f(v, 3) for v in r.values()))
        Console(width=200).print(t)
    raise typer.Exit(0 if all(r["passed"] for r in rows) else 1)


@app.command()
def schema() -> None:
    """Print the JSON Schema of study files (for editor completion and checking)."""
    from quadctl.config import study_json_schema

    typer.echo(json.dumps(study_json_schema(), indent=2))


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except QuadctlError as exc:  # raised again by _fail under --debug, or a command that forgot to catch
        if _STATE["debug"]:
            import traceback

            traceback.print_exc()
        else:
            typer.echo(f"error: {exc}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
