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


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except QuadctlError as exc:  # a command that forgot to catch: still one line
        typer.echo(f"error: {exc}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
