"""Report figures (matplotlib, imported only here and only when plots are asked for)."""

from __future__ import annotations

import dataclasses
import io
import itertools
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.analysis.modes import DEADBEAT, NOT_PHYSICAL
from quadctl.analysis.stability import StabilityReport
from quadctl.files import not_an_input, write_bytes_atomic

__all__ = ["write_plots", "plot_simulation"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path, where: str = "--plots") -> Path:
    """A figure in the format its name says (.png, .svg or .pdf), written atomically (a failed write
    leaves any old figure whole)."""
    fig.tight_layout()
    buf = io.BytesIO()
    fmt = path.suffix.lower().lstrip(".") or "png"
    if fmt not in ("png", "svg", "pdf"):
        raise ValueError(f"{path}: a figure is written as .png, .svg or .pdf")
    fig.savefig(buf, format=fmt, dpi=110, metadata={"Date": None} if fmt == "svg" else None)
    _plt().close(fig)
    write_bytes_atomic(path, buf.getvalue(), where)
    return path


_ROTOR_STYLES = ("-", "--", "-.", ":")


def _title(ax: Any, text: str, **kwargs: Any) -> None:
    """``ax.set_title`` at the axes' top edge, fixed: no figure here has ticks or labels on top, which is
    all matplotlib's automatic placement looks for, and that search measured every tick label of the
    figure each draw (a twentieth of the report's figures' work); the page is the same byte for byte."""
    ax.set_title(text, y=1.0, **kwargs)


def _thrusts(ax: Any, t: np.ndarray, thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray) -> None:
    # Colour and line style both vary, so the four traces stay apart where they overlap (hover).
    for i in range(thrust.shape[1]):
        ax.plot(t, thrust[:, i], _ROTOR_STYLES[i % 4], color=f"C{i}", lw=1.2, label=f"F{i + 1}")
    ax.axhline(fmax[0], color="r", ls="--", lw=0.8, label="limits")
    ax.axhline(fmin[0], color="r", ls="--", lw=0.8)
    ax.set_ylabel("rotor thrust [N]")


def _disturbance_windows(axes: Any, report_study: dict[str, Any], t_end: float) -> None:
    """Shade each configured disturbance's active window on every axis."""
    for d in report_study.get("simulation", {}).get("disturbances", []):
        start = float(d.get("start", 0.0))
        end = float(d["end"]) if d.get("end") is not None else t_end
        for ax in axes:
            ax.axvspan(start, min(end, t_end), color="0.85", alpha=0.5, lw=0)
        axes[0].text(start, 1.0, f" {d['kind']} {d.get('target', 'force')}", transform=axes[0].get_xaxis_transform(),
                     fontsize=7, va="top", color="0.3")  # fmt: skip


def _s_plane_grid(ax: Any, radius: float, zetas: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8)) -> None:
    """Constant-damping rays and constant-wn circles (labelled) in the left half plane."""
    for z in zetas:
        ang = math.acos(z)
        x, y = -radius * math.cos(ang), radius * math.sin(ang)
        ax.plot([0, x], [0, y], ":", color="0.6", lw=0.8)
        ax.plot([0, x], [0, -y], ":", color="0.6", lw=0.8)
        ax.annotate(f"ζ={z}", (x, y), fontsize=7, color="0.4")
    th = np.linspace(math.pi / 2, 3 * math.pi / 2, 100)
    for frac in (0.25, 0.5, 0.75, 1.0):
        r = frac * radius
        ax.plot(r * np.cos(th), r * np.sin(th), ":", color="0.75", lw=0.7)
        ax.annotate(f"ωn={r:.3g}", (-r, 0), fontsize=7, color="0.4", ha="right", va="bottom")
    ax.axvline(0, color="k", lw=0.8)


def _kind_of(mode_axis: str) -> str:
    return mode_axis if mode_axis in NOT_PHYSICAL else "plant"


def pole_figure(report: StabilityReport) -> Any:
    """Closed-loop poles: the s-plane (a sampled loop's poles as ln z / T), zoomed to the dominant modes,
    with labelled damping rays and wn circles; for a sampled loop the z-plane next to it. Delay and motor
    poles are marked apart from the plant's."""
    plt = _plt()
    dt = report.loop.dt
    ev = report.eigenvalues
    fig, axes = plt.subplots(1, 1 if dt is None else 2, figsize=(6.5 if dt is None else 12, 6))
    ax_s = axes if dt is None else axes[0]
    # One marker per pole, styled by what the mode is (participation label of its mode).
    labels = {complex(m.eigenvalue): m.axis for m in report.modes}
    kinds = [_kind_of(labels.get(complex(e), labels.get(complex(e.conjugate()), ""))) for e in ev]
    s = np.array([complex(np.log(e)) / dt if dt is not None and e != 0 else complex(e) for e in ev])
    if dt is not None:
        s = np.where(ev == 0, -np.inf, s)
    style = {
        "plant": ("x", "C3", "plant"),
        "delay": ("s", "C0", "computation delay"),
        "actuator": ("^", "C2", "motor lag"),
        "observer": ("d", "C1", "motor-state observer"),
    }
    plant = np.array([k == "plant" for k in kinds])
    finite = np.isfinite(s.real)
    # The plant's band: a sampled loop's deadbeat poles (|z| ~ 0, filter and hold registers) and poles
    # above a quarter of the Nyquist rate (filters) would set the scale and squash the motion modes.
    beat = np.abs(ev) < DEADBEAT if dt is not None else np.zeros(len(ev), dtype=bool)
    in_band = plant & finite & ~beat
    if dt is not None:
        in_band &= np.abs(s) <= 0.25 * math.pi / dt
    dominant = s[in_band]
    radius = 1.3 * float(np.abs(dominant).max()) if dominant.size else 1.0
    off = beat | ~finite | (np.abs(s) > 1.05 * radius)
    _s_plane_grid(ax_s, radius)
    for kind, (marker, colour, name) in style.items():
        sel = np.array([k == kind for k in kinds]) & ~off
        if sel.any():
            ax_s.plot(s[sel].real, s[sel].imag, marker, color=colour, ms=8, mfc="none" if kind != "plant" else None,
                      label=name)  # fmt: skip
    if off.any():
        # Off-scale poles drawn at the left edge in their direction, counted in the legend.
        d = np.where(finite, s, -1.0)[off]
        edge_y = np.clip((d / np.abs(d)).imag * radius, -radius, radius)
        what = f"{int(off.sum())} off-scale ({int(beat.sum())} deadbeat, |s| > {1.05 * radius:.3g} 1/s)"
        ax_s.plot(np.full(int(off.sum()), -1.02 * radius), edge_y, "<", color="0.45", ms=7, label=what)
    ax_s.set_xlim(-1.05 * radius, 0.15 * radius)
    ax_s.set_ylim(-1.05 * radius, 1.05 * radius)
    ax_s.set_xlabel("Re(s) [1/s]")
    ax_s.set_ylabel("Im(s) [rad/s]")
    title = "s-plane" if dt is None else "s-plane equivalent (ln z / T)"
    _title(ax_s, f"Poles, {title}: {report.verdict}", fontsize=10)
    ax_s.grid(True, alpha=0.3)
    ax_s.legend(loc="lower left", fontsize=8)
    if dt is not None:
        ax_z = axes[1]
        th = np.linspace(0, 2 * math.pi, 400)
        ax_z.plot(np.cos(th), np.sin(th), "k", lw=0.8, label="|z| = 1")
        wmax = math.pi / dt
        for z in (0.2, 0.4, 0.6, 0.8):
            w = np.linspace(0, wmax, 200)
            zz = np.exp((-z * w + 1j * w * math.sqrt(1 - z * z)) * dt)
            ax_z.plot(zz.real, zz.imag, ":", color="0.6", lw=0.8)
            ax_z.plot(zz.real, -zz.imag, ":", color="0.6", lw=0.8)
        for kind, (marker, colour, name) in style.items():
            sel = np.array([k == kind for k in kinds]) & ~beat
            if sel.any():
                ax_z.plot(ev[sel].real, ev[sel].imag, marker, color=colour, ms=8,
                          mfc="none" if kind != "plant" else None, label=name)  # fmt: skip
        if beat.any():
            ax_z.plot(ev[beat].real, ev[beat].imag, "o", color="0.45", ms=6, mfc="none",
                      label=f"{int(beat.sum())} deadbeat (|z| < {DEADBEAT:g})")  # fmt: skip
        ax_z.set_aspect("equal")
        ax_z.set_xlabel("Re(z)")
        ax_z.set_ylabel("Im(z)")
        _title(ax_z, f"z-plane at {1 / dt:g} Hz (dotted: ζ = 0.2 … 0.8)")
        ax_z.grid(True, alpha=0.3)
        ax_z.legend(loc="lower left", fontsize=8)
    return fig


def pole_map(report: StabilityReport, path: Path) -> Path:
    """:func:`pole_figure` as a PNG."""
    return _save(pole_figure(report), path)


def step_figures(report: StabilityReport) -> Iterator[tuple[str, Any]]:
    """Per step ``(name, figure)``: response (nonlinear vs linear), tilt, and rotor thrusts with their
    limits; disturbance windows shaded."""
    plt = _plt()
    for k, s in enumerate(report.steps):
        unit = "rad" if s.axis == "yaw" else "m"
        fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
        # At most ~1000 points per trace: a 1 kHz record is denser than the figure can show.
        stride = max(1, len(s.sim.t) // 1000)
        a1.plot(s.sim.t[::stride], s.nonlinear_y[::stride], label=f"nonlinear ({s.status})")
        if s.linear is not None:
            a1.plot(s.linear_t, s.linear_y, "--", label="linear prediction")
        else:
            a1.plot([], [], " ", label=s.linear_reason)
        a1.axhline(s.flown_size, color="k", lw=0.6, ls=":", label="set-point")
        a1.set_ylabel(f"{s.axis} - {s.axis}0 [{unit}]")
        _title(a1, f"Step {s.axis} = {s.flown_size:.3g} {unit}")
        a1.legend(fontsize=8)
        a2.plot(s.sim.t[::stride], np.degrees(s.sim.tilt[::stride]), color="C4", label="tilt (nonlinear)")
        limit = report.study.get("requirements", {}).get("max_tilt_deg")
        if limit is not None:
            a2.axhline(limit, color="r", ls="--", lw=0.8, label="max_tilt_deg")
        a2.set_ylabel("tilt [deg]")
        a2.legend(fontsize=8)
        _thrusts(a3, s.sim.t[::stride], s.sim.thrust[::stride], s.sim.thrust_min, s.sim.thrust_max)
        a3.set_xlabel("t [s]")
        _title(a3, "Applied rotor thrusts (nonlinear run)")
        a3.legend(ncol=5, fontsize=8)
        for a in (a1, a2, a3):
            a.grid(True, alpha=0.3)
        _disturbance_windows((a1, a2, a3), report.study, float(s.sim.t[-1]))
        yield f"step_{k + 1}_{s.axis}", fig


def compare_figure(reports: Sequence[Any], names: Sequence[str]) -> Any:
    """Every study's flown steps overlaid, one panel per step (``quadctl compare --plot``): the nonlinear
    response of each, and the set-point."""
    plt = _plt()
    steps = reports[0].steps
    fig, axes = plt.subplots(len(steps), 1, figsize=(8, 3 * max(1, len(steps))), sharex=False, squeeze=False)
    for k, ax in enumerate(axes[:, 0]):
        s0 = steps[k]
        unit = "rad" if s0.axis == "yaw" else "m"
        for rep, name in zip(reports, names, strict=True):
            s = rep.steps[k]
            stride = max(1, len(s.sim.t) // 1000)
            ax.plot(s.sim.t[::stride], s.nonlinear_y[::stride], label=f"{name} ({s.status})")
        ax.axhline(s0.flown_size, color="k", lw=0.6, ls=":", label="set-point")
        ax.set_ylabel(f"{s0.axis} - {s0.axis}0 [{unit}]")
        _title(ax, f"Step {s0.axis} = {s0.flown_size:.3g} {unit} (nonlinear runs)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    return fig


def save_figure(fig: Any, path: str | Path, where: str = "--plot") -> Path:
    """Write ``fig`` to ``path`` (its suffix picks the format) and close it."""
    return _save(fig, Path(path), where)


def bode_figures(report: StabilityReport) -> Iterator[tuple[str, Any]]:
    """Bode plot of each broken loop with its gain and phase margins marked (the same loop evaluation as
    the margins: :class:`~quadctl.analysis.margins.LoopResponse`): every plant input, then each loop of a
    cascade per axis (PX4 tunes)."""
    from quadctl.analysis.closed_loop import broken_loop

    for i, m in enumerate(report.margins):
        A, B, C = broken_loop(report.loop, i)
        yield f"bode_{m.channel}", _bode((A, B, C, report.loop.dt), m, f"Loop broken at {m.channel}")
    for c in report.cascade:
        for m, broken in zip(c.margins, c.broken, strict=True):
            name = c.name.replace(" loop", "")
            yield f"bode_{name}_{m.channel}", _bode(broken, m, f"{c.name.capitalize()}, {m.channel}")


@dataclasses.dataclass(frozen=True)
class _Crossing:
    frequency_rad_s: float
    gain_margin_db: float | None


def _bode(broken: tuple[np.ndarray, np.ndarray, np.ndarray, float | None], m: Any, title: str) -> Any:
    """One Bode figure of ``L = -C (sI - A)^-1 B`` (or in z) with the margins ``m`` marked."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    from quadctl.analysis.margins import LoopResponse

    A, B, C, dt = broken
    plt = _plt()
    hi = 1e4 if dt is None else 0.999 * math.pi / dt
    w = np.logspace(-2, math.log10(hi), 500)
    resp = LoopResponse.of(A, B, -C, np.zeros((1, 1)), dt)(w)
    mag = np.abs(resp)
    ph = np.degrees(np.unwrap(np.angle(resp)))
    # Shift by whole turns so the phase at the gain crossover reads in (-360, 0]: PM = 180 + phase there.
    ref = np.interp(m.gain_crossover_rad_s, w, ph) if m.gain_crossover_rad_s else ph[0]
    ph = ph - 360.0 * math.ceil(ref / 360.0)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    a1.semilogx(w, 20 * np.log10(np.maximum(mag, 1e-300)), label="|L|")
    a1.axhline(0, color="k", lw=0.6)
    a1.set_ylabel("magnitude [dB]")
    gm = "∞ dB" if m.gain_margin_db is None else f"{m.gain_margin_db:.2f} dB"
    if m.gain_margin_db is not None and m.gain_margin_db < 0:
        gm += " (gain reduction)"
    pm = "∞" if m.phase_margin_deg is None else f"{m.phase_margin_deg:.1f}"
    _title(a1, f"{title}: GM {gm}, PM {pm} deg")
    a2.semilogx(w, ph, label="∠L")
    for k in range(math.floor((ph.min() + 180) / 360), math.ceil((ph.max() + 180) / 360) + 1):
        a2.axhline(-180 + 360 * k, color="k", lw=0.6, ls=":")
    if m.gain_crossover_rad_s:
        a1.axvline(m.gain_crossover_rad_s, color="C2", ls="--", lw=0.8, label="gain crossover")
        a2.axvline(m.gain_crossover_rad_s, color="C2", ls="--", lw=0.8, label="PM at gain crossover")
    # Every phase crossing, each with the gain change it allows; the binding one solid and named.
    crossings = list(getattr(m, "crossings", ()) or ())
    if m.phase_crossover_rad_s and not any(c.frequency_rad_s == m.phase_crossover_rad_s for c in crossings):
        crossings.append(_Crossing(m.phase_crossover_rad_s, m.gain_margin_db))
    for c in crossings:
        binding = c.frequency_rad_s == m.phase_crossover_rad_s
        gm_c = "∞" if c.gain_margin_db is None else f"{c.gain_margin_db:+.1f}"
        label = f"phase crossing, GM {gm_c} dB" + (" (binding)" if binding else "")
        style = {"color": "C3", "lw": 1.0 if binding else 0.7, "ls": "--" if binding else ":"}
        a1.axvline(c.frequency_rad_s, label=label, **style)
        a2.axvline(c.frequency_rad_s, **style)
    a2.set_xlabel("frequency [rad/s]")
    a2.set_ylabel("phase [deg]")
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    for a in (a1, a2):
        # Plain decimals (0.01 ... 1000) rather than 10^k: no mathtext layout, the slowest text there is.
        a.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        a.xaxis.set_minor_locator(NullLocator())
        a.grid(True, alpha=0.3)
        _decade_grid(a)
    return fig


def _decade_grid(ax: Any, subs: tuple[float, ...] = (2.0, 5.0)) -> None:
    """The log axis's grid at ``subs`` x 10^k, styled as its major grid, as one line collection.

    Drawn as minor ticks' grid lines, each line was a tick of three lines and two texts: without them the
    report's eight figures take 13 % fewer Python calls to draw (2.66 M against 3.07 M)."""
    from matplotlib import rcParams
    from matplotlib.collections import LineCollection

    lo, hi = ax.get_xlim()
    decades = range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
    xs = [k * 10.0**d for d in decades for k in subs if lo <= k * 10.0**d <= hi]
    grid = LineCollection(
        [[(x, 0.0), (x, 1.0)] for x in xs],
        transform=ax.get_xaxis_transform(),  # x in data, y across the axes
        colors=rcParams["grid.color"],
        linewidths=rcParams["grid.linewidth"],
        linestyles=rcParams["grid.linestyle"],
        alpha=0.3,
        zorder=1.5,  # where matplotlib draws grid lines (axes.axisbelow "line"): under the data
    )
    ax.add_collection(grid, autolim=False)


def report_figures(report: StabilityReport) -> Iterator[tuple[str, Any]]:
    """Every figure of the report, ``(name, matplotlib figure)``: poles, steps, Bode plots."""
    # One at a time: a caller saves and closes each before the next is drawn (a PX4 report has dozens).
    for name, fig in itertools.chain([("poles", pole_figure(report))], step_figures(report), bode_figures(report)):
        _at_most_six_ticks(fig)
        yield name, fig


def _at_most_six_ticks(fig: Any) -> None:
    """At most six intervals of 1, 2, 2.5 or 5 (times a power of ten) on each linear axis of ``fig`` (log
    axes keep a tick a decade).

    matplotlib's automatic locator gives an axis as many ticks as its length holds: 11 on the step plots'
    time axes. Each tick is three lines and two texts to build, copy and draw, and the ticks were most of
    the report's drawing: with six, its 8 figures took 1,614,315 Python calls to draw against 2,008,422
    (cProfile, 2026-12-21)."""
    from matplotlib.ticker import MaxNLocator

    for ax in fig.axes:
        for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
            if scale == "linear":
                axis.set_major_locator(MaxNLocator(6, steps=[1, 2, 2.5, 5, 10]))


def svg(fig: Any) -> str:
    """A figure as inline SVG text (closed afterwards)."""
    import io

    import matplotlib

    # Fixed margins instead of tight_layout, which costs as much as drawing the figure (~0.3 s each);
    # the page shows every figure at one width, so one set of margins serves them all.
    fig.subplots_adjust(left=0.1, right=0.97, top=0.93, bottom=0.08, hspace=0.35, wspace=0.28)
    buf = io.StringIO()
    # Text as text (smaller, faster) and no date or random ids: the same report gives the same page.
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "quadctl"}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    _plt().close(fig)
    text = buf.getvalue()
    return text[text.index("<svg") :]


def write_plots(report: StabilityReport, folder: str | Path, keep: tuple[Path, ...] = ()) -> list[Path]:
    """Write the pole map, step responses with rotor thrusts, and one Bode plot per channel; ``keep``:
    files that must not be replaced (the command's inputs: refused, naming both, before any is written)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = list(report_figures(report))
    for name, _ in figures:
        not_an_input(folder / f"{name}.png", "--plots", keep)
    return [_save(fig, folder / f"{name}.png") for name, fig in figures]


def plot_simulation(result: Any, path: str | Path) -> Path:
    """Position, attitude and rotor thrusts of one simulation."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for i, n in enumerate("xyz"):
        axes[0].plot(result.t, result.x[:, i], label=n)
    axes[0].set_ylabel("position [m]")
    _title(axes[0], f"Simulation: {result.status} ({result.message})")
    for i, n in enumerate(("roll φ", "pitch θ", "yaw ψ")):
        axes[1].plot(result.t, np.degrees(result.x[:, 3 + i]), label=n)
    axes[1].set_ylabel("attitude [deg]")
    _thrusts(axes[2], result.t, result.thrust, result.thrust_min, result.thrust_max)
    axes[2].set_xlabel("t [s]")
    for a in axes:
        a.legend(fontsize=8, ncol=5)
        a.grid(True, alpha=0.3)
    return _save(fig, Path(path), "--plot")


def sweep_plots(res: Any, folder: Path) -> list[Path]:
    """Histograms of each run's settling time and peak tilt over the samples, success vs failure."""
    plt = _plt()
    paths = []
    for k, label in enumerate(res.run_labels):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for ax, metric, unit in ((axes[0], "settling_time", "s"), (axes[1], "peak_tilt_deg", "deg")):
            for ok, colour, name in ((True, "C0", "success"), (False, "C3", "failure")):
                vals = [getattr(s.runs[k], metric) for s in res.samples if s.success == ok and k < len(s.runs)]
                vals = [v for v in vals if v is not None]
                if vals:
                    ax.hist(vals, bins=30, color=colour, alpha=0.6, label=f"{name} ({len(vals)})")
            ax.set_xlabel(f"{metric} [{unit}]")
            ax.set_ylabel("samples")
            ax.legend(fontsize=8)
            ax.grid(True, alpha=0.3)
        fig.suptitle(f"{res.study}: {label}, {res.n_samples} samples")
        safe = "".join(ch if ch.isalnum() else "_" for ch in label)
        paths.append(_save(fig, Path(folder) / f"sweep_{k + 1}_{safe}.png"))
    return paths


def roa_plot(res: Any, path: Path) -> Path:
    """The simulated region (recovered / failed by status), its boundary, the Lyapunov estimate and the
    nominal operating point, written to ``path``."""
    return _save(roa_figure(res), path)


def roa_figure(res: Any) -> Any:
    """The figure of :func:`roa_plot`; its legend sits below the axes, clear of the region it explains."""
    plt = _plt()
    from quadctl.explore.roa import VARIABLES

    fig, ax = plt.subplots(figsize=(8, 6.5))
    gx, gy = np.meshgrid(res.x.values, res.y.values)
    styles = {"ok": ("o", "C2", "recovered"), "not_recovered": ("x", "C1", "not recovered"),
              "saturated": ("s", "C3", "saturated"), "diverged": ("^", "C3", "diverged"),
              "crashed": ("v", "k", "crashed"), "controller_error": ("*", "C4", "controller error")}  # fmt: skip
    for key, (marker, colour, name) in styles.items():
        sel = res.status == key
        if sel.any():
            ax.plot(gx[sel], gy[sel], marker, color=colour, ms=4, ls="none", label=name, mfc="none")
    bx = [b[0] for b in res.boundary if b[1] is not None]
    by = [b[1] for b in res.boundary if b[1] is not None]
    if bx:
        ax.plot(bx, by, "-", color="C3", lw=1.5, label="boundary (first failure)")
    # The Lyapunov level set in this plane: z = u e1 + v e2, z' P z = c.
    e = res.plane
    M = e @ res.P @ e.T
    uu, vv = np.meshgrid(np.linspace(res.x.low, res.x.high, 200), np.linspace(res.y.low, res.y.high, 200))
    V = M[0, 0] * uu**2 + 2 * M[0, 1] * uu * vv + M[1, 1] * vv**2
    ax.contour(uu, vv, V, levels=[res.lyapunov_level], colors=["C0"], linewidths=1.5)
    ax.plot([], [], "-", color="C0", label="linear estimate (Lyapunov, no saturation)")
    ax.plot(*res.nominal, "k+", ms=12, mew=2, label="nominal initial offset")
    ax.set_xlabel(VARIABLES[res.x.name][2])
    ax.set_ylabel(VARIABLES[res.y.name][2])
    _title(ax, f"Region of attraction: {res.study} ({100 * res.recovered.mean():.0f} % of cells recover)")
    ax.grid(True, alpha=0.3)
    # Inside the axes any corner covers part of the boundary on some study: below them it covers nothing.
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, frameon=False)
    fig.tight_layout()
    return fig


def identification_plots(ident: Any, folder: Path) -> list[Path]:
    """The figures of ``quadctl identify --plots``: the thrust fit, the fit error against the motor
    time constant, torque against angular acceleration per axis, and a held-out replay of the rates.

    Parameters
    ----------
    ident : quadctl.identify.fit.Identification
        With its ``diagnostics``.
    folder : Path
        An existing folder; the files are ``identify_thrust_fit.png``, ``identify_lag.png``,
        ``identify_torque.png``, ``identify_replay.png`` (the last only when data was held out).
    """
    plt = _plt()
    d = ident.diagnostics
    if d is None:  # pragma: no cover - identify() always records them
        return []
    folder = Path(folder)
    paths = []
    tau = ident.motor_time_constant
    fig, ax = plt.subplots(figsize=(5.5, 5))
    ax.plot(d.thrust_measured, d.thrust_fitted, ".", ms=1.5, alpha=0.4)
    lo, hi = float(np.min(d.thrust_measured)), float(np.max(d.thrust_measured))
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="equal")
    ax.set_xlabel("measured vertical force m a_z [N]")
    ax.set_ylabel(f"fitted rotor thrust sum (T_m = {1e3 * tau.value:.1f} ms) [N]")
    _title(ax, "Thrust fit (fit data)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    paths.append(_save(fig, folder / "identify_thrust_fit.png"))
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.semilogx(1e3 * d.lag_grid, d.lag_sse / np.min(d.lag_sse), "o-", ms=3)
    ax.axvline(1e3 * tau.value, color="C3", label=f"identified {1e3 * tau.value:.1f} ms")
    ax.axvspan(1e3 * tau.ci95[0], 1e3 * tau.ci95[1], color="C3", alpha=0.2, label="95 % interval")
    ax.set_xlabel("motor time constant [ms]")
    ax.set_ylabel("thrust fit error / its minimum [-]")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    paths.append(_save(fig, folder / "identify_lag.png"))
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    inertia = [e.value for e in ident.inertia]
    kappa = ident.yaw_moment_per_thrust
    slopes = (inertia[0], inertia[1], inertia[2] / kappa.value if kappa is not None else math.nan)
    for k, (ax, name) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=True)):
        acc, tq = d.angular_acceleration[k], d.torque[k]
        ax.plot(acc, tq, ".", ms=1.5, alpha=0.4)
        if acc.size:
            xs = np.array([float(np.min(acc)), float(np.max(acc))])
            ax.plot(xs, slopes[k] * xs + float(np.mean(tq) - slopes[k] * np.mean(acc)), "C3", lw=1.2)
        ax.set_xlabel(f"{name} angular acceleration [rad/s^2]")
        ax.set_ylabel("modelled torque [N m]" if k < 2 else "modelled torque / kappa [N]")
        _title(ax, f"{name}: slope {slopes[k]:.3g}")
        ax.grid(True, alpha=0.3)
    paths.append(_save(fig, folder / "identify_torque.png"))
    if d.replay_t.size:
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
        for k, (ax, name) in enumerate(zip(axes, ("p", "q", "r"), strict=True)):
            ax.plot(d.replay_t, d.replay_logged[:, k], label="logged")
            ax.plot(d.replay_t, d.replay_model[:, k], "--", label="model replay")
            ax.set_xlabel("t from the stretch's start [s]")
            ax.set_ylabel(f"{name} [rad/s]")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle("Held-out replay of the logged commands against the logged rates")
        paths.append(_save(fig, folder / "identify_replay.png"))
    return paths
