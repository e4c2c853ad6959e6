"""The ``quadctl`` command line (typer + rich).

A user's mistake (bad arguments, a bad config) ends with one line on stderr
and exit code 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from collections.abc import Sequence
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer
import typer.core
from typer.core import TyperGroup

from quadctl.errors import ConfigError, QuadctlError
from quadctl.files import not_an_input, output_file, output_folder, vehicle_files, write_text_atomic

if TYPE_CHECKING:
    from quadctl.bridge.px4 import PX4Export
    from quadctl.study import Study


def _usage_error() -> type[Exception]:
    """click's UsageError: the copy typer vendors (typer >= 0.20), else click's own."""
    vendored = getattr(typer.core, "_click", None)
    if vendored is not None:
        return vendored.exceptions.UsageError
    import click

    return click.exceptions.UsageError


@dataclasses.dataclass
class _Run:
    """One invocation's state, kept on its click context (``ctx.obj``): the --debug flag, and the exit
    code the command has decided before it prints (for a reader that closes stdout early)."""

    debug: bool = False
    exit: int = 0


def _verdict(ctx: typer.Context, code: int) -> None:
    """Record the command's exit code before it prints: a closed stdout then ends with it."""
    ctx.ensure_object(_Run).exit = code


class _OneLineErrors(TyperGroup):
    """Usage errors (unknown option, bad choice, missing argument) as one line on stderr, exit 2."""

    _run: _Run | None = None

    def invoke(self, ctx: Any) -> Any:
        run = ctx.ensure_object(_Run)
        if self._run is None:
            self._run = run  # read by main() after the context has closed
        try:
            return super().invoke(ctx)
        except QuadctlError as exc:
            # Every command's bad input, in one place: one line naming the field, exit 2 (--debug: raised,
            # and main() prints the traceback).
            if run.debug:
                raise
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None
        except BrokenPipeError:
            # The reader closed stdout (`quadctl report | head`): the verdict, not the pipe, is the exit code
            # (click would make it 1, which a CI gate reads as "the design fails").
            _quiet_stdout()
            raise typer.Exit(run.exit) from None

    def main(  # type: ignore[override]
        self, args: Any = None, prog_name: str | None = None, standalone_mode: bool = True, **kwargs: Any
    ) -> Any:
        self._run = None
        try:
            rv = super().main(args, prog_name, standalone_mode=False, **kwargs)
            sys.stdout.flush()
        except BrokenPipeError:
            # The reader closed stdout (`quadctl report | head`): the verdict, not the pipe, is the exit code.
            _quiet_stdout()
            raise SystemExit(0 if self._run is None else self._run.exit) from None
        except QuadctlError:
            raise  # --debug: main() prints its traceback, exit 2
        except typer.Abort:
            typer.echo("error: aborted", err=True)
            raise SystemExit(130) from None
        except _usage_error() as exc:
            ctx = getattr(exc, "ctx", None)
            if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:  # bare `quadctl`: the help
                typer.echo(ctx.get_help())
                raise SystemExit(2) from None
            message = " ".join(exc.format_message().split())  # type: ignore[attr-defined]
            where = f"{ctx.command_path}: " if ctx is not None else ""
            typer.echo(f"error: {where}{message} (see --help)", err=True)
            raise SystemExit(2) from None
        except Exception as exc:
            # Not a verdict: CI gates read exit 1 as "the design fails", so a crash has its own code.
            if (self._run is not None and self._run.debug) or os.environ.get("QUADCTL_DEBUG"):
                raise
            typer.echo(
                f"internal error: {type(exc).__name__}: {' '.join(str(exc).split())[:300]} (a quadctl bug; "
                "--debug or QUADCTL_DEBUG=1 shows the traceback)",
                err=True,
            )
            raise SystemExit(3) from None
        if not standalone_mode:
            return rv
        raise SystemExit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=_OneLineErrors,
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # Plain help text: rich markup would swallow the units in brackets ([m], [rad]).
    rich_markup_mode=None,
    help="Control-design workbench for quadrotor hover stabilisation.",
)


def _console(**kwargs: Any) -> Any:
    """A rich Console on stdout whose closed pipe ends the command with its verdict's exit code (rich's own
    handler exits 1, which a CI gate reads as "the design fails")."""
    from rich.console import Console

    class _Pipe(Console):
        def on_broken_pipe(self) -> None:
            self.quiet = True
            # As any write to the closed pipe: the command's group ends it with the decided exit code.
            raise BrokenPipeError

    return _Pipe(**kwargs)


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that nothing more (nor the interpreter's last flush) hits the closed pipe."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # pragma: no cover - stdout without a descriptor (an in-process runner)
        pass


class Fmt(str, Enum):
    text = "text"
    json = "json"


class InputKind(str, Enum):
    thrusts = "thrusts"
    wrench = "wrench"


def _version(value: bool) -> None:
    if value:
        from quadctl import __version__

        typer.echo(f"quadctl {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(
    ctx: typer.Context,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks for errors.")] = False,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    ctx.ensure_object(_Run).debug = debug


def _write_output(path: str | Path, text: str, option: str, write: Any = None) -> None:
    """Write an output (atomically, or with ``write(path)``) and say so on stderr, and whether it
    replaced a file that was there (an output that is an input is refused earlier, by :func:`output_file`)."""
    existed = Path(path).exists()
    if write is None:
        write_text_atomic(path, text, option)
    else:
        write(path)
    typer.echo(f"wrote {path}" + (" (replaced the file that was there)" if existed else ""), err=True)


def _print(before: Sequence[str], tables: Sequence[Any], after: Sequence[str] = (), console: Any = None) -> None:
    """Lines, then tables fitted to the width (:mod:`quadctl.tables`), then lines, on stdout (or ``console``)."""
    from rich.markup import escape

    from quadctl.tables import print_tables, text_width

    con = console or _console(width=text_width())
    for line in before:
        con.print(escape(line), highlight=False)
    print_tables(con, tables)
    for line in after:
        con.print(escape(line), highlight=False)


def _study_file(study: str | None) -> Path:
    """The study file a command reads (the bundled default when none is given)."""
    from quadctl.config import default_study_path

    return Path(study) if study else default_study_path()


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
    from quadctl.vehicle import load_vehicle

    plant = Quadrotor(load_vehicle(vehicle))
    model = _linearize(plant, plant.hover(position, yaw), inputs=inputs.value)
    if fmt is Fmt.json:
        data = model.to_dict()
        data["vehicle"] = plant.vehicle.to_dict()
        typer.echo(json.dumps(data, indent=2))
        return
    from quadctl.summaries import linearize_lines, linearize_tables

    before, after = linearize_lines(plant.vehicle, model, yaw)
    _print(before, linearize_tables(model), after)


class ReportFmt(str, Enum):
    text = "text"
    json = "json"
    markdown = "markdown"
    html = "html"


class Axis(str, Enum):
    x = "x"
    y = "y"
    z = "z"
    yaw = "yaw"


StudyArg = Annotated[str | None, typer.Argument(help="Study YAML (default: the bundled Crazyflie LQR study).")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a field: key.path=value (repeatable).")]


def _study(path: str | None, sets: list[str] | None) -> Study:
    from quadctl.study import load_study

    return load_study(path, overrides=sets or ())


@app.command()
def report(
    ctx: typer.Context,
    study: StudyArg = None,
    fmt: Annotated[ReportFmt, typer.Option("--format", help="Output format.")] = ReportFmt.text,
    plots: Annotated[str | None, typer.Option("--plots", help="Folder to write PNG figures into.")] = None,
    output: Annotated[str | None, typer.Option("-o", "--output", help="Write the report to this file.")] = None,
    sets: SetOpt = None,
) -> None:
    """Stability report: modes, margins, nonlinear steps, requirements. Exit 0 = stable and all passed."""
    if output:
        suffix = {"html": (".html", ".htm"), "json": (".json",), "markdown": (".md",), "text": (".txt",)}
        output_file(output, "--output", suffix[fmt.value], (_study_file(study),))
    folder = output_folder(plots, "--plots") if plots else None
    st = _study(study, sets)
    if output:
        not_an_input(Path(output), "--output", st.inputs)
    from quadctl.explore.uncertainty import judged_report

    rep = judged_report(st)
    if folder is not None:
        from quadctl.plots import write_plots

        written = write_plots(rep, folder, keep=st.inputs)
    from quadctl import report as render

    _verdict(ctx, rep.exit_code)
    if fmt is ReportFmt.text and not output:
        render.print_text(rep, _console(width=render.text_width()))
    else:
        if fmt is ReportFmt.json:
            text = render.to_json(rep)
        elif fmt is ReportFmt.markdown:
            text = render.to_markdown(rep)
        elif fmt is ReportFmt.html:
            from quadctl.report_html import to_html

            text = to_html(rep)
        else:
            import io

            from rich.console import Console

            buf = io.StringIO()
            render.print_text(rep, Console(file=buf, width=render.text_width()))
            text = buf.getvalue()
        if output:
            _write_output(output, text if text.endswith("\n") else text + "\n", "--output")
        else:
            typer.echo(text)
    if plots:
        typer.echo(f"wrote {len(written)} figures to {plots}", err=True)
    raise typer.Exit(rep.exit_code)


@app.command()
def simulate(
    ctx: typer.Context,
    study: Annotated[str, typer.Argument(help="Study YAML.")],
    csv: Annotated[str | None, typer.Option("--csv", help="Write the run as CSV.")] = None,
    npz: Annotated[str | None, typer.Option("--npz", help="Write the run as NumPy .npz.")] = None,
    plot: Annotated[str | None, typer.Option("--plot", help="Write a PNG of the run.")] = None,
    sets: SetOpt = None,
) -> None:
    """Fly the study's controller from its initial offset; exit 1 unless the run ends ok."""
    if csv:
        output_file(csv, "--csv", (".csv",))
    if npz:
        output_file(npz, "--npz", (".npz",))
    if plot:
        output_file(plot, "--plot", (".png", ".svg", ".pdf"))
    st = _study(study, sets)
    for given, option in ((csv, "--csv"), (npz, "--npz"), (plot, "--plot")):
        if given:
            not_an_input(Path(given), option, st.inputs)
    res = st.simulate()
    if csv:
        res.to_csv(csv)
    if npz:
        res.to_npz(npz)
    if plot:
        from quadctl.plots import plot_simulation

        plot_simulation(res, plot)
    code = 0 if res.ok else 1
    _verdict(ctx, code)
    x = res.x[-1]
    typer.echo(f"status: {res.status} ({res.message})")
    typer.echo(f"final position [m]: {x[0]:.4f} {x[1]:.4f} {x[2]:.4f}; yaw {math.degrees(x[5]):.3f} deg")
    typer.echo(f"max tilt: {math.degrees(res.max_tilt):.2f} deg; rotor saturation: {res.saturation_fraction:.3f}")
    from quadctl.controllers.info import MPCInfo

    info = res.controller_info
    if isinstance(info, MPCInfo):
        typer.echo(
            f"mpc: {info.solves} solves, {info.fallbacks} fallbacks ({info.fallbacks_shifted_plan} shifted plan, "
            f"{info.fallbacks_lqr} LQR), {info.infeasible} infeasible; worst solve {1e3 * info.max_solve_time:.3g} ms"
        )
    raise typer.Exit(code)


@app.command()
def step(
    ctx: typer.Context,
    study: Annotated[str, typer.Argument(help="Study YAML.")],
    axis: Annotated[Axis, typer.Option("--axis", help="Axis of the set-point step.")],
    size: Annotated[
        float | None, typer.Option("--size", help="Step size: [m] for x, y, z; [rad] for yaw (or --size-deg).")
    ] = None,
    size_deg: Annotated[
        float | None, typer.Option("--size-deg", help="Yaw step size [deg] (the YAML's size_deg).")
    ] = None,
    fmt: Annotated[Fmt, typer.Option("--format", help="Output format.")] = Fmt.text,
    plot: Annotated[str | None, typer.Option("--plot", help="Write a figure of the step (.png, .svg, .pdf).")] = None,
    sets: SetOpt = None,
) -> None:
    """One set-point step: nonlinear simulation next to the linear prediction."""
    if (size is None) == (size_deg is None):
        raise ConfigError("--size", "give exactly one of --size [m or rad] and --size-deg [deg, yaw only]")
    if size_deg is not None and axis.value != "yaw":
        raise ConfigError("--size-deg", "is for the yaw axis; x, y and z steps are --size in metres", size_deg)
    value = size if size is not None else size_deg
    assert value is not None
    if value == 0 or not math.isfinite(value):
        raise ConfigError("--size" if size is not None else "--size-deg", "must be non-zero and finite", value)
    key = "size" if size is not None else "size_deg"
    if plot:
        output_file(plot, "--plot", (".png", ".svg", ".pdf"), (study,))
    st = _study(study, [*(sets or []), f"steps=[{{axis: {axis.value}, {key}: {value!r}}}]"])
    if plot:
        not_an_input(Path(plot), "--plot", st.inputs)
    rep = st.report()
    if plot:
        from quadctl.plots import save_figure, step_figures

        save_figure(next(step_figures(rep))[1], plot)
    s = rep.to_dict()["steps"][0]
    code = 0 if s["status"] == "ok" else 1
    _verdict(ctx, code)
    if fmt is Fmt.json:
        typer.echo(json.dumps(s, indent=2))
    else:
        from quadctl.summaries import step_tables

        _print([], step_tables(rep))
    raise typer.Exit(code)


@app.command()
def compare(
    ctx: typer.Context,
    studies: Annotated[list[str], typer.Argument(help="Two or more study YAMLs.")],
    fmt: Annotated[Fmt, typer.Option("--format", help="Output format.")] = Fmt.text,
    steps: Annotated[
        list[str] | None,
        typer.Option(
            "--step",
            help="AXIS:SIZE flown on every study ([m]; yaw in deg), repeatable (default: the first study's steps).",
        ),
    ] = None,
    plot: Annotated[
        str | None,
        typer.Option("--plot", help="Write a figure of every study's flown steps, overlaid (.png, .svg, .pdf)."),
    ] = None,
    sets: SetOpt = None,
) -> None:
    """Controllers or gains side by side on the same steps: verdict, slowest mode, damping, margins, step
    metrics, and which requirement each study failed."""
    from quadctl.summaries import compare_columns, compare_rows

    if plot:
        output_file(plot, "--plot", (".png", ".svg", ".pdf"), tuple(studies))

    if steps:
        common = [_step_option(text) for text in steps]
    else:
        common = [st.model_dump(mode="json", exclude_none=True) for st in _study(studies[0], sets).spec.steps]
    flown = [*(sets or []), f"steps={json.dumps(common)}"]

    from quadctl.explore.uncertainty import judged_report

    reports = [judged_report(_study(path, flown)) for path in studies]
    rows = compare_rows(studies, reports)
    if plot:
        from quadctl.plots import compare_figure, save_figure

        save_figure(compare_figure(reports, [Path(p).stem for p in studies]), plot)
    code = 0 if all(r["passed"] for r in rows) else 1
    _verdict(ctx, code)
    if fmt is Fmt.json:
        typer.echo(json.dumps(rows, indent=2))
    else:
        _print([], [("quadctl compare", compare_columns(rows))])
    raise typer.Exit(code)


def _step_option(text: str) -> dict[str, Any]:
    """``AXIS:SIZE`` (``x:0.5``; yaw in degrees, ``yaw:30``) as a study step."""
    axis, _, size = text.partition(":")
    try:
        value = float(size)
    except ValueError:
        raise ConfigError("--step", "expected AXIS:SIZE, e.g. x:0.5 (m) or yaw:30 (deg)", text) from None
    if axis not in ("x", "y", "z", "yaw"):
        raise ConfigError("--step", "the axis is x, y, z or yaw", text)
    if value == 0 or not math.isfinite(value):
        raise ConfigError("--step", "the size must be non-zero and finite", text)
    return {"axis": axis, "size_deg": value} if axis == "yaw" else {"axis": axis, "size": value}


class ExecutorOpt(str, Enum):
    local = "local"
    process = "process"
    dask = "dask"


def _progress(enabled: bool) -> Any:
    """A rich progress bar callback (None when output is JSON or not a terminal)."""
    if not enabled or not sys.stderr.isatty():
        return None, None
    from rich.progress import Progress

    bar = Progress(transient=True)
    task = bar.add_task("samples", total=None)
    bar.start()

    def update(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    return update, bar


@app.command()
def sweep(
    ctx: typer.Context,
    study: Annotated[str, typer.Argument(help="Study YAML with a sweep section.")],
    samples: Annotated[
        int | None, typer.Option("--samples", help="Number of samples (overrides sweep.samples).")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Seed (overrides sweep.seed).")] = None,
    executor: Annotated[ExecutorOpt, typer.Option("--executor", help="Where samples run.")] = ExecutorOpt.local,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help="Dask scheduler address (tcp://...).")] = None,
    workers: Annotated[int | None, typer.Option("--workers", help="Processes (process/dask LocalCluster).")] = None,
    chunk_size: Annotated[int | None, typer.Option("--chunk-size", help="Samples per chunk.")] = None,
    only: Annotated[int | None, typer.Option("--only", help="Evaluate one sample index alone.")] = None,
    fmt: Annotated[ReportFmt, typer.Option("--format", help="Output format.")] = ReportFmt.text,
    csv_path: Annotated[str | None, typer.Option("--csv", help="Write every sample as CSV.")] = None,
    plots: Annotated[str | None, typer.Option("--plots", help="Folder for the sweep's histograms.")] = None,
    sets: SetOpt = None,
) -> None:
    """Monte Carlo sweep: success rate (95 % Wilson interval), percentiles, worst margins, failures.

    Exit 0 when the success rate's lower bound meets sweep.min_success_rate (or none is set), else 1.
    """
    from quadctl.explore.sweep import overrides_for
    from quadctl.explore.sweep import sweep as run_sweep

    if csv_path:
        output_file(csv_path, "--csv", (".csv",))
    if scheduler is not None:
        from quadctl.explore.executors import check_scheduler

        if executor is not ExecutorOpt.dask:
            raise ConfigError("--scheduler", "only with --executor dask", scheduler)
        check_scheduler(scheduler)
    folder = output_folder(plots, "--plots") if plots else None
    st = _study(study, sets)
    update, bar = _progress(fmt is ReportFmt.text and only is None)
    try:
        res = run_sweep(
            st,
            samples=samples,
            seed=seed,
            executor=executor.value,
            scheduler=scheduler,
            workers=workers,
            chunk_size=chunk_size,
            only=None if only is None else [only],
            progress=update,
        )
    finally:
        if bar is not None:
            bar.stop()
    _verdict(ctx, res.exit_code)
    if csv_path:
        res.to_csv(csv_path)
    if folder is not None:
        from quadctl.plots import sweep_plots

        sweep_plots(res, folder)
    d = res.to_dict()
    if only is not None:
        s = res.samples[0]
        _verdict(ctx, 0 if s.success else 1)
        sets_text = " ".join(f"--set '{o}'" for o in overrides_for(s))
        if fmt is ReportFmt.json:
            typer.echo(json.dumps(s.to_dict(), indent=2))
        else:
            typer.echo(f"sample {s.index}: {'success' if s.success else 'FAIL'} ({s.status}) {s.reason}".rstrip())
            typer.echo(f"values: {json.dumps(s.values)}")
            typer.echo(f"its steps as a single study: quadctl report {study} {sets_text}")
            typer.echo(f"its recovery: quadctl simulate {study} {sets_text}")
        raise typer.Exit(0 if s.success else 1)
    if fmt is ReportFmt.json:
        typer.echo(json.dumps(d, indent=2, allow_nan=False))
    else:
        from quadctl.summaries import print_sweep, sweep_markdown

        if fmt is ReportFmt.markdown:
            typer.echo(sweep_markdown(res))
        else:
            print_sweep(res)
    raise typer.Exit(res.exit_code)


@app.command()
def roa(
    study: Annotated[str, typer.Argument(help="Study YAML.")],
    x: Annotated[str, typer.Option("--x", help="Grid axis name:low:high:n, e.g. roll_deg:0:80:41.")],
    y: Annotated[str, typer.Option("--y", help="Grid axis name:low:high:n, e.g. rate_deg_s:0:720:37.")],
    fmt: Annotated[Fmt, typer.Option("--format", help="Output format.")] = Fmt.text,
    plots: Annotated[str | None, typer.Option("--plots", help="Folder for roa.png.")] = None,
    adaptive: Annotated[
        bool, typer.Option("--adaptive", help="Bisect along --y for each --x value instead of flying the grid.")
    ] = False,
    resolution: Annotated[
        float | None, typer.Option("--resolution", help="--adaptive: the boundary's resolution (default: y's step).")
    ] = None,
    sets: SetOpt = None,
) -> None:
    """Region of attraction: which initial offsets recover, the boundary, and the Lyapunov estimate."""
    from quadctl.explore.roa import adaptive_boundary, parse_axis, region_of_attraction

    ax, ay = parse_axis(x, "--x"), parse_axis(y, "--y")
    if resolution is not None and not adaptive:
        raise ConfigError("--resolution", "only with --adaptive", resolution)
    if adaptive:
        if plots:
            raise ConfigError("--plots", "the adaptive boundary has no map to draw; fly the grid for one")
        found = adaptive_boundary(_study(study, sets), ax, ay, resolution)
        if fmt is Fmt.json:
            typer.echo(json.dumps(found.to_dict(), indent=2))
        else:
            typer.echo(
                f"{found.study}: boundary of {ay.name} per {ax.name} to {found.resolution:g} by bisection, "
                f"{found.runs} runs (the grid: {ax.n * ay.n})"
            )
            for bx, by in found.boundary:
                typer.echo(f"  {ax.name} = {bx:g}: {'none fails' if by is None else f'{by:g}'}")
        raise typer.Exit(0)
    folder = output_folder(plots, "--plots") if plots else None
    res = region_of_attraction(_study(study, sets), ax, ay)
    if folder is not None:
        from quadctl.plots import roa_plot

        roa_plot(res, folder / "roa.png")
    if fmt is Fmt.json:
        typer.echo(json.dumps(res.to_dict(), indent=2))
    else:
        import collections

        counts = collections.Counter(str(v) for v in res.status.ravel())
        typer.echo(
            f"{res.study}: {100 * res.recovered.mean():.1f} % of {res.recovered.size} cells recover "
            f"({', '.join(f'{k} {v}' for k, v in sorted(counts.items()))})"
        )
        typer.echo(f"linear (Lyapunov) estimate: {int(res.lyapunov_inside.sum())} cells, all recovered: "
                   f"{bool(np.all(res.recovered[res.lyapunov_inside]))}")  # fmt: skip
        typer.echo(f"boundary ({ay.name} of the first failure per {ax.name}):")
        for bx, by in res.boundary:
            typer.echo(f"  {ax.name} = {bx:g}: {'none fails' if by is None else f'{by:g}'}")
    raise typer.Exit(0)


class ObjectiveOpt(str, Enum):
    settling_time = "settling_time"
    control_effort = "control_effort"
    overshoot = "overshoot"
    peak_tilt = "peak_tilt"


@app.command()
def tune(
    ctx: typer.Context,
    study: Annotated[str, typer.Argument(help="Study YAML.")],
    fields: Annotated[
        list[str],
        typer.Option("--tune", help="FIELD or FIELD:LOW:HIGH (repeatable); FIELD,SIBLING:... moves both together."),
    ],
    objective: Annotated[ObjectiveOpt, typer.Option("--objective", help="What to minimise.")] = (
        ObjectiveOpt.settling_time
    ),
    over_sweep: Annotated[bool, typer.Option("--over-sweep", help="Requirements across the sweep.")] = False,
    budget: Annotated[int, typer.Option("--budget", help="Most evaluations.")] = 200,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the space-filling start.")] = 0,
    executor: Annotated[
        ExecutorOpt, typer.Option("--executor", help="Where --over-sweep's samples run.")
    ] = ExecutorOpt.local,
    scheduler: Annotated[str | None, typer.Option("--scheduler", help="Dask scheduler address (tcp://...).")] = None,
    workers: Annotated[int | None, typer.Option("--workers", help="Processes for --over-sweep.")] = None,
    out: Annotated[
        str | None, typer.Option("-o", "--output", "--out", help="Write the tuned study YAML (--out: the old name).")
    ] = None,
    sets: SetOpt = None,
) -> None:
    """Tune weights or gains so the requirements hold and the objective is smallest; exit 0 if it passes."""
    from quadctl.explore.tune import current_value, parse_tune_field
    from quadctl.explore.tune import tune as run_tune

    if out:
        output_file(out, "--output", (".yaml", ".yml"), (_study_file(study),))
    if not over_sweep and (executor is not ExecutorOpt.local or scheduler is not None or workers is not None):
        raise ConfigError("--executor", "--executor, --scheduler and --workers are for --over-sweep")
    if scheduler is not None:
        from quadctl.explore.executors import check_scheduler

        check_scheduler(scheduler)
    if seed < 0:
        raise ConfigError("--seed", "must be >= 0", seed)
    st = _study(study, sets)
    if out:
        not_an_input(Path(out), "--output", st.inputs)
    parsed = [parse_tune_field(f, st) for f in fields]
    options = {"executor": executor.value, "scheduler": scheduler, "workers": workers}
    update, bar = _progress(True)
    try:
        res = run_tune(
            st,
            parsed,
            objective=objective.value,
            over_sweep=over_sweep,
            budget=budget,
            seed=seed,
            progress=update,
            sweep_options=options,
        )
    finally:
        if bar is not None:
            bar.stop()
    _verdict(ctx, res.after.exit_code)
    from quadctl.summaries import tune_lines, tune_tables

    start = {path: float(current_value(st, path)) for fld in res.fields for path in fld.paths}
    _print([], tune_tables(res, start), tune_lines(res))
    if out:
        _write_output(out, "", "--output", res.write)
    raise typer.Exit(res.after.exit_code)


class ExportTo(str, Enum):
    px4 = "px4"
    crazyflie = "crazyflie"
    c_header = "c-header"
    yaml = "yaml"
    json = "json"


_EXPORT_SUFFIX = {
    "px4": (".params", ".txt"),
    "crazyflie": (".txt", ".params", ".json", ".yaml", ".yml"),
    "c-header": (".h",),
    "yaml": (".yaml", ".yml"),
    "json": (".json",),
}


def _print_comparison(ex: PX4Export) -> None:
    """The study's plant-input margins next to its nearest cascade's (stderr)."""
    from quadctl.summaries import export_comparison

    table, caption = export_comparison(ex)
    _print([], [table], [caption], console=_console(stderr=True))


@app.command()
def export(
    study: StudyArg = None,
    to: Annotated[ExportTo, typer.Option("--to", help="What to write.")] = ExportTo.yaml,
    output: Annotated[str | None, typer.Option("-o", "--output", help="File to write (default: stdout).")] = None,
    sets: SetOpt = None,
    base: Annotated[
        str | None,
        typer.Option("--base", help="--to px4: a PX4 tune (.params or .ulg) whose filters and limits are kept."),
    ] = None,
    filters: Annotated[
        str, typer.Option("--filters", help="--to px4: keep (the base's or PX4's defaults) or off (exact loop).")
    ] = "keep",
) -> None:
    """Hand a design to a flight stack: PX4 or Crazyflie parameters, a C header, or the gains as YAML/JSON
    (type: static)."""
    from quadctl import __version__

    if (base is not None or filters != "keep") and to is not ExportTo.px4:
        raise ConfigError("--base" if base is not None else "--filters", "only with --to px4")
    if filters not in ("keep", "off"):
        raise ConfigError("--filters", "must be keep or off", filters)
    if output:
        output_file(output, "--output", _EXPORT_SUFFIX[to.value], (_study_file(study), *((base,) if base else ())))
    st = _study(study, sets)
    if output:
        not_an_input(Path(output), "--output", st.inputs)
    if to is ExportTo.px4:
        from quadctl.bridge.px4 import export_px4
        from quadctl.controllers.px4.params import read_params

        ex = export_px4(st, base=None if base is None else read_params(base), filters=filters)
        text = ex.text(st.spec.name, __version__)
    elif to is ExportTo.crazyflie:
        from quadctl.bridge.crazyflie import export_crazyflie

        suffix = Path(output).suffix.lower() if output else ""
        text = export_crazyflie(st, {".json": "json", ".yaml": "yaml", ".yml": "yaml"}.get(suffix, "text"))
    else:
        from quadctl.bridge import export as ex_mod

        data = ex_mod.gain_data(st)
        text = {"yaml": ex_mod.to_yaml, "json": ex_mod.to_json}.get(to.value, ex_mod.c_header)(data)
    if to is ExportTo.px4:
        for note in ex.notes:
            typer.echo(f"note: {note}", err=True)
        typer.echo(
            "PX4's cascade reproduces the study's linear loop exactly"
            if ex.exact
            else "PX4's cascade does NOT reproduce the study's linear loop exactly (notes above)",
            err=True,
        )
        if ex.original is not None and ex.nearest is not None:
            _print_comparison(ex)
        for line in ex.differences():
            typer.echo(f"study -> exported tune, flown in quadctl: {line}", err=True)
    if output:
        _write_output(output, text, "--output")
    else:
        typer.echo(text, nl=False)


px4_app = typer.Typer(
    cls=_OneLineErrors, no_args_is_help=True, rich_markup_mode=None, help="Analyse a PX4 tune: import its parameters."
)
app.add_typer(px4_app, name="px4")


@px4_app.command("import")
def px4_import(
    params: Annotated[
        str,
        typer.Argument(
            help="PX4 flight log (.ulg: its initial parameters) or parameter file (QGroundControl .params, NAME VALUE)."
        ),
    ],
    vehicle: Annotated[
        str | None, typer.Option("--vehicle", help="Preset or vehicle YAML (default: derived from SIH_* parameters).")
    ] = None,
    output: Annotated[str | None, typer.Option("-o", "--output", help="Study YAML to write (default: stdout).")] = None,
    rate_hz: Annotated[float | None, typer.Option("--rate-hz", help="Run every loop at this one rate [Hz].")] = None,
) -> None:
    """A study that analyses a PX4 tune on a vehicle: run `quadctl report` on it."""
    import yaml

    from quadctl.bridge.px4 import CASCADE_GATE_SOURCE, import_study

    if output:
        output_file(output, "--output", (".yaml", ".yml"), (params, *vehicle_files(vehicle)))
    if rate_hz is not None and not (rate_hz > 0 and rate_hz < float("inf")):
        raise ConfigError("--rate-hz", "must be > 0 and finite", rate_hz)
    data, p = import_study(params, vehicle, rate_hz=rate_hz, out=output)
    warning = p.warning()
    if warning:
        typer.echo(f"warning: {warning}", err=True)
    for what in p.conversions.values():
        typer.echo(f"converted: {what}", err=True)
    if p.changed_in_flight:
        typer.echo(f"changed in flight (the initial values are used): {', '.join(p.changed_in_flight)}", err=True)
    head = (
        "# Imported by quadctl px4 import; analyse with: quadctl report <this file>\n"
        f"# requirements.cascade: every loop of the cascade gated at {CASCADE_GATE_SOURCE}\n"
    )
    text = head + yaml.safe_dump(data, sort_keys=False)
    if output:
        _write_output(output, text, "--output")
    else:
        typer.echo(text, nl=False)


crazyflie_app = typer.Typer(
    cls=_OneLineErrors,
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Analyse a Crazyflie PID tune: import its firmware parameters.",
)
app.add_typer(crazyflie_app, name="crazyflie")


@crazyflie_app.command("import")
def crazyflie_import(
    params: Annotated[
        str,
        typer.Argument(help="Parameter list: 'group.name value' lines, or a JSON or YAML mapping of those names."),
    ],
    vehicle: Annotated[
        str | None, typer.Option("--vehicle", help="Preset or vehicle YAML (default: crazyflie, measured).")
    ] = None,
    output: Annotated[str | None, typer.Option("-o", "--output", help="Study YAML to write (default: stdout).")] = None,
) -> None:
    """A study that analyses a Crazyflie PID tune on a vehicle: run `quadctl report` on it."""
    import yaml

    from quadctl.bridge.crazyflie import import_study

    if output:
        output_file(output, "--output", (".yaml", ".yml"), (params, *vehicle_files(vehicle)))
    data, ignored = import_study(params, vehicle, out=output)
    if ignored:
        groups = sorted({k.split(".", 1)[0] for k in ignored})
        typer.echo(f"set aside: {len(ignored)} parameters of groups the PID cascade does not read "
                   f"({', '.join(groups)})", err=True)  # fmt: skip
    head = (
        "# Imported by quadctl crazyflie import; analyse with: quadctl report <this file>\n"
        "# Every parameter not listed is the firmware's stock value (bitcraze/crazyflie-firmware 2a18fc29).\n"
    )
    text = head + yaml.safe_dump(data, sort_keys=False)
    if output:
        _write_output(output, text, "--output")
    else:
        typer.echo(text, nl=False)


@app.command()
def identify(
    logs: Annotated[list[str], typer.Argument(help="Flight logs: Crazyflie uSD binary logs or PX4 .ulg files.")],
    vehicle: Annotated[
        str | None,
        typer.Option(
            help="Base vehicle (preset or YAML): its rotor positions and yaw signs are the geometry "
            "(body frame x forward, y left, z up). Default: the Crazyflie 2.1 of the bundled logs."
        ),
    ] = None,
    mass: Annotated[float | None, typer.Option(help="Take-off mass [kg] (default: the base vehicle's).")] = None,
    izz: Annotated[float | None, typer.Option(help="Izz [kg m^2] (default: 1.832 x mean(Ixx, Iyy)).")] = None,
    fmt: Annotated[Fmt, typer.Option("--format", help="Output format.")] = Fmt.text,
    out: Annotated[
        str | None,
        typer.Option("-o", "--output", "--out", help="Write the identified vehicle YAML here (--out: the old name)."),
    ] = None,
    plots: Annotated[
        str | None, typer.Option("--plots", help="Folder for the thrust fit, lag, torque and replay figures.")
    ] = None,
    name: Annotated[str, typer.Option(help="Name of the written vehicle.")] = "identified",
    window: Annotated[
        list[str] | None, typer.Option(help="LOG:START:END [s]: use this stretch instead of the automatic windows.")
    ] = None,
    bootstrap: Annotated[int, typer.Option(help="Block-bootstrap replicates for the 95 % intervals.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the bootstrap.")] = 0,
    no_progress: Annotated[bool, typer.Option("--no-progress", help="No progress display.")] = False,
    strict: Annotated[
        bool, typer.Option("--strict", help="Exit 1 when the held-out validation does not beat its baseline.")
    ] = False,
    validate: Annotated[
        list[str] | None,
        typer.Option("--validate", help="A flight log to validate on instead of held-out blocks (repeatable)."),
    ] = None,
) -> None:
    """Identify a vehicle from flight logs: motor lag, thrust curve, inertia, yaw moment, hover command."""
    from quadctl.identify.fit import CRAZYFLIE_GEOMETRY, Geometry, Window
    from quadctl.identify.fit import identify as _identify
    from quadctl.identify.logs import read_log
    from quadctl.identify.vehicle import vehicle_yaml

    if not 10 <= bootstrap <= 10000:
        raise ConfigError("--bootstrap", "must be in [10, 10000]", bootstrap)
    inputs = (*logs, *(validate or ()), *vehicle_files(vehicle))
    target = output_file(out, "-o", (".yaml", ".yml"), inputs) if out else None
    folder = output_folder(plots, "--plots") if plots else None
    geometry, base_mass = CRAZYFLIE_GEOMETRY, 0.027
    if vehicle is not None:
        from quadctl.vehicle import load_vehicle

        v = load_vehicle(vehicle, path="--vehicle")
        geometry, base_mass = Geometry.of_vehicle(v), v.mass
    m = base_mass if mass is None else mass
    wins = [Window.parse(w) for w in window] if window else None
    from rich.console import Console as _Console
    from rich.progress import Progress

    show = not no_progress and sys.stderr.isatty()
    with Progress(transient=True, disable=not show, console=_Console(stderr=True)) as bar:
        task = bar.add_task("reading logs", total=len(logs) + 5)
        read = []
        for lg in logs:
            read.append(read_log(lg))
            bar.advance(task)
        unseen = [read_log(lg) for lg in validate or ()]

        def stage(what: str) -> None:
            bar.update(task, description=what)
            bar.advance(task)

        if wins is not None:
            known = {r.path for r in read}
            for w in wins:
                if w.log not in known:
                    raise ConfigError("--window", f"{w.log} is not one of the logs given", w.log)
        res = _identify(
            read, m, geometry, izz=izz, windows=wins, bootstrap=bootstrap, seed=seed, progress=stage,
            geometry_option=None if vehicle is None else "--vehicle", validate=unseen,
        )  # fmt: skip
    if target is not None:
        import yaml

        from quadctl.vehicle import load_vehicle

        text = vehicle_yaml(res, name)
        # The document must be a vehicle before it replaces anything: checked as it will read back.
        load_vehicle(yaml.safe_load(text), path="-o")
        write_text_atomic(target, text, "-o")
    written = []
    if folder is not None:
        from quadctl.plots import identification_plots

        written = identification_plots(res, folder)
    if written:
        typer.echo(f"wrote {len(written)} figures to {plots}", err=True)
    d = res.to_dict()
    from quadctl.identify.fit import baseline_warnings

    beaten = not baseline_warnings(res.validation)
    if fmt is Fmt.json:
        typer.echo(json.dumps(d, indent=2))
    else:
        from quadctl.summaries import identify_lines, identify_tables

        _print([], identify_tables(d), identify_lines(d))
        if target is not None:
            typer.echo(f"wrote {target}")
    if strict and not beaten:
        raise typer.Exit(1)


@app.command()
def schema() -> None:
    """Print the JSON Schema of study files (for editor completion and checking)."""
    from quadctl.config import study_json_schema

    typer.echo(json.dumps(study_json_schema(), indent=2))


def main() -> None:
    """Console-script entry point."""
    if sys.stdout is None:
        # Started with stdout closed (`quadctl report >&-`): the output goes nowhere, and the verdict's
        # exit code stands, as it does when a reader closes the pipe early.
        sys.stdout = open(os.devnull, "w")
    import warnings

    def one_line(message: Warning | str, category: type[Warning], *_: object, **__: object) -> None:
        # A user reads "warning: ..." on one line, never a source path into quadctl's internals (--debug or
        # QUADCTL_DEBUG=1 keeps Python's own format for a developer).
        text = " ".join(str(message).split())
        typer.echo(f"warning: {category.__name__}: {text}", err=True)

    debug = "--debug" in sys.argv or bool(os.environ.get("QUADCTL_DEBUG"))
    from quadctl._notice import compile_notice

    def compiling() -> None:
        typer.echo(
            "compiling quadctl's numba kernels: once for this environment (about a minute), cached after",
            err=True,
        )

    try:
        with warnings.catch_warnings(), compile_notice(compiling):
            if not debug:
                warnings.showwarning = one_line
            _run_app()
    finally:
        # The command is done and its process ends. Left to the interpreter's shutdown, the last collection
        # frees every object in a reference cycle that numba, llvmlite, scipy and pydantic built, each
        # through its finaliser (0.22-0.30 s of a 1.4-1.9 s report here); frozen, the OS reclaims them.
        import gc

        gc.freeze()


def _run_app() -> None:
    try:
        app()
    except QuadctlError:  # only under --debug (see _OneLineErrors.invoke): the traceback, exit 2
        import traceback

        traceback.print_exc()
        sys.exit(2)


if __name__ == "__main__":
    main()
