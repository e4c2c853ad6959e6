"""Report figures (matplotlib, imported only here and only when plots are asked for)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.analysis.stability import StabilityReport

__all__ = ["write_plots", "plot_simulation"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _thrusts(ax: Any, t: np.ndarray, thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray) -> None:
    for i in range(thrust.shape[1]):
        ax.plot(t, thrust[:, i], label=f"F{i + 1}")
    ax.axhline(fmax[0], color="r", ls="--", lw=0.8, label="limits")
    ax.axhline(fmin[0], color="r", ls="--", lw=0.8)
    ax.set_ylabel("rotor thrust [N]")


def pole_map(report: StabilityReport, path: Path) -> Path:
    """s- or z-plane pole map with constant-damping lines."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ev = report.eigenvalues
    dt = report.loop.dt
    zetas = (0.2, 0.4, 0.6, 0.8)
    if dt is None:
        r = max(1.0, float(np.abs(ev).max()) * 1.1)
        for z in zetas:
            ang = math.acos(z)
            ax.plot([0, -r * math.cos(ang)], [0, r * math.sin(ang)], ":", color="0.6", lw=0.8)
            ax.plot([0, -r * math.cos(ang)], [0, -r * math.sin(ang)], ":", color="0.6", lw=0.8)
            ax.annotate(f"ζ={z}", (-r * math.cos(ang), r * math.sin(ang)), fontsize=7, color="0.4")
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel("Re(s) [1/s]")
        ax.set_ylabel("Im(s) [rad/s]")
        ax.set_title(f"Closed-loop poles (s-plane): {report.verdict}")
    else:
        th = np.linspace(0, 2 * math.pi, 400)
        ax.plot(np.cos(th), np.sin(th), "k", lw=0.8, label="|z| = 1")
        wmax = math.pi / dt
        for z in zetas:
            w = np.linspace(0, wmax, 200)
            s = -z * w + 1j * w * math.sqrt(1 - z * z)
            zz = np.exp(s * dt)
            ax.plot(zz.real, zz.imag, ":", color="0.6", lw=0.8)
            ax.plot(zz.real, -zz.imag, ":", color="0.6", lw=0.8)
        ax.set_aspect("equal")
        ax.set_xlabel("Re(z)")
        ax.set_ylabel("Im(z)")
        ax.set_title(f"Closed-loop poles (z-plane, {1 / dt:g} Hz): {report.verdict}; dotted: ζ = 0.2 … 0.8")
    ax.plot(ev.real, ev.imag, "x", color="C3", ms=8, label="closed loop")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, path)


def step_plots(report: StabilityReport, folder: Path) -> list[Path]:
    """Per step: response (nonlinear vs linear) and rotor thrusts with their limits."""
    plt = _plt()
    paths = []
    for k, s in enumerate(report.steps):
        unit = "rad" if s.axis == "yaw" else "m"
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
        a1.plot(s.sim.t, s.nonlinear_y, label=f"nonlinear ({s.status})")
        a1.plot(s.linear_t, s.linear_y, "--", label="linear prediction")
        a1.axhline(s.size, color="k", lw=0.6, ls=":", label="set-point")
        a1.set_ylabel(f"{s.axis} - {s.axis}0 [{unit}]")
        a1.set_title(f"Step {s.axis} = {s.size:.3g} {unit}")
        a1.legend()
        a1.grid(True, alpha=0.3)
        _thrusts(a2, s.sim.t, s.sim.thrust, s.sim.thrust_min, s.sim.thrust_max)
        a2.set_xlabel("t [s]")
        a2.set_title("Applied rotor thrusts (nonlinear run)")
        a2.legend(ncol=5, fontsize=8)
        a2.grid(True, alpha=0.3)
        paths.append(_save(fig, folder / f"step_{k + 1}_{s.axis}.png"))
    return paths


def bode_plots(report: StabilityReport, folder: Path) -> list[Path]:
    """Bode plot of each broken loop with its gain and phase margins marked."""
    import control

    from quadctl.analysis.margins import loop_transfer

    plt = _plt()
    paths = []
    dt = report.loop.dt
    hi = 1e4 if dt is None else 0.999 * math.pi / dt
    w = np.logspace(-2, math.log10(hi), 800)
    for i, m in enumerate(report.margins):
        L = loop_transfer(report.loop, i)
        resp = control.frequency_response(L, w)
        mag = np.abs(resp.complex).ravel()
        ph = np.degrees(np.unwrap(np.angle(resp.complex).ravel()))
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
        a1.set_title(f"Loop broken at {m.channel}: GM {gm}, PM {pm} deg")
        a2.semilogx(w, ph, label="∠L")
        for k in range(math.floor((ph.min() + 180) / 360), math.ceil((ph.max() + 180) / 360) + 1):
            a2.axhline(-180 + 360 * k, color="k", lw=0.6, ls=":")
        if m.gain_crossover_rad_s:
            a1.axvline(m.gain_crossover_rad_s, color="C2", ls="--", lw=0.8, label="gain crossover")
            a2.axvline(m.gain_crossover_rad_s, color="C2", ls="--", lw=0.8, label="PM at gain crossover")
        if m.phase_crossover_rad_s:
            a1.axvline(m.phase_crossover_rad_s, color="C3", ls="--", lw=0.8, label="phase crossover (GM)")
            a2.axvline(m.phase_crossover_rad_s, color="C3", ls="--", lw=0.8, label="phase crossover")
        a2.set_xlabel("frequency [rad/s]")
        a2.set_ylabel("phase [deg]")
        a1.legend(fontsize=8)
        a2.legend(fontsize=8)
        a1.grid(True, which="both", alpha=0.3)
        a2.grid(True, which="both", alpha=0.3)
        paths.append(_save(fig, folder / f"bode_{m.channel}.png"))
    return paths


def write_plots(report: StabilityReport, folder: str | Path) -> list[Path]:
    """Write the pole map, step responses with rotor thrusts, and one Bode plot per channel."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [pole_map(report, folder / "poles.png"), *step_plots(report, folder), *bode_plots(report, folder)]


def plot_simulation(result: Any, path: str | Path) -> Path:
    """Position, attitude and rotor thrusts of one simulation."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for i, n in enumerate("xyz"):
        axes[0].plot(result.t, result.x[:, i], label=n)
    axes[0].set_ylabel("position [m]")
    axes[0].set_title(f"Simulation: {result.status} ({result.message})")
    for i, n in enumerate(("roll φ", "pitch θ", "yaw ψ")):
        axes[1].plot(result.t, np.degrees(result.x[:, 3 + i]), label=n)
    axes[1].set_ylabel("attitude [deg]")
    _thrusts(axes[2], result.t, result.thrust, result.thrust_min, result.thrust_max)
    axes[2].set_xlabel("t [s]")
    for a in axes:
        a.legend(fontsize=8, ncol=5)
        a.grid(True, alpha=0.3)
    return _save(fig, Path(path))
