"""The stability report: one record with everything ``quadctl report`` prints.

JSON contract (``StabilityReport.to_dict()``, documented in the README): top-level
``stable``, ``verdict``, ``open_loop``, ``closed_loop``, ``margins``, ``steps``,
``requirements``, ``controller``, ``study``, ``quadctl_version``. Eigenvalues are
``[re, im]`` pairs; no NaN or infinity appears anywhere (``null`` plus a
``<key>_reason`` sibling instead).
"""

from __future__ import annotations

import dataclasses
import html
import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from quadctl.analysis.cascade import CascadeLoop, MultiRateLoop
from quadctl.analysis.closed_loop import ClosedLoop
from quadctl.analysis.margins import ChannelMargins
from quadctl.analysis.modes import Mode, marginal_band, modes
from quadctl.analysis.setup import CASCADE_AXES, DesignedController, Requirements, Setup
from quadctl.analysis.summary import FlownLoop, LoopSummary, loop_summary
from quadctl.analysis.verification import StepFigures, StepResult, mpc_counts, verify_step
from quadctl.sim.loop import budget_runs

__all__ = ["Requirement", "StabilityReport", "analyze", "json_safe", "check_requirements", "StepOutcome", "FlownLoop"]


@dataclasses.dataclass(frozen=True)
class Requirement:
    """One pass/fail check: ``value`` against ``limit`` (``kind`` "min" or "max")."""

    name: str
    limit: float
    value: float | None
    passed: bool
    reason: str = ""
    #: The value as the report shows it where it differs from the number (a gain margin: both sides).
    shown: str = ""


@dataclasses.dataclass(frozen=True)
class Recovery:
    """The flight back to hover from the study's ``simulation.initial_offset`` (what ``quadctl simulate``
    flies, and a sweep sample's recovery run), when the offset is not zero.

    Attributes
    ----------
    status, message : str
        How the run ended.
    final_error_m : float
        Distance from the hover point at the end [m].
    peak_tilt_deg : float
    mpc : dict or None
        An MPC's solve and fallback counts over the run.
    """

    status: str
    message: str
    final_error_m: float
    peak_tilt_deg: float
    mpc: dict[str, Any] | None = None

    # What the requirements read of a run (StepOutcome): a recovery has no step, so no step figures.
    @property
    def axis(self) -> str:
        return "recovery"

    @property
    def nonlinear(self) -> None:
        return None


@dataclasses.dataclass(frozen=True, eq=False)
class StabilityReport:
    """Everything the report shows; :meth:`to_dict` is the JSON contract."""

    verdict: str
    decay_rate_1_s: float
    open_loop_eigenvalues: np.ndarray
    controllable: bool
    controllability_rank: int
    loop: ClosedLoop
    eigenvalues: np.ndarray
    modes: tuple[Mode, ...]
    margins: tuple[ChannelMargins, ...]
    steps: tuple[StepResult, ...]
    requirements: tuple[Requirement, ...]
    design: DesignedController
    study: dict[str, Any]
    version: str
    flown: FlownLoop | None = None
    cascade: tuple[CascadeLoop, ...] = ()
    multirate: MultiRateLoop | None = None
    design_model: LoopSummary | None = None
    recovery: Recovery | None = None

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"

    def __repr__(self) -> str:
        failed = [r.name for r in self.requirements if not r.passed]
        what = "PASS" if self.passed else "FAIL"
        tail = f", failed: {', '.join(failed)}" if failed else f", {len(self.requirements)} requirements met"
        return (
            f"<StabilityReport {self.study.get('name', '?')!r}: {what}, {self.verdict}, decay rate "
            f"{self.decay_rate_1_s:.4g} 1/s{tail}>"
        )

    def _repr_html_(self) -> str:
        """A notebook's view: the verdict and the requirements (the whole report: quadctl.report_html)."""
        e = html.escape
        rows = "".join(
            f"<tr><td>{e(r.name)}</td><td>{e(r.shown or _short(r.value))}</td><td>{_short(r.limit)}</td>"
            f"<td>{'PASS' if r.passed else 'FAIL'}</td><td>{e(r.reason)}</td></tr>"
            for r in self.requirements
        )
        head = e(repr(self).strip("<>"))
        return (
            f"<p><b>{head}</b></p><table><tr><th>requirement</th><th>value</th><th>limit</th><th>result</th>"
            f"<th>note</th></tr>{rows}</table>"
        )

    @property
    def passed(self) -> bool:
        """Stable and every requirement passed (exit code 0)."""
        return self.stable and all(r.passed for r in self.requirements)

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    @property
    def spectral_radius(self) -> float | None:
        """max |z| of a sampled loop (None for a continuous one)."""
        return None if self.loop.dt is None else float(np.abs(self.eigenvalues).max())

    @property
    def spectral_abscissa(self) -> float | None:
        """max Re s [1/s] of a continuous loop (None for a sampled one)."""
        return float(self.eigenvalues.real.max()) if self.loop.dt is None else None

    @property
    def domain(self) -> str:
        return "continuous" if self.loop.dt is None else "discrete"

    @property
    def controller(self) -> dict[str, Any]:
        """The designed controller as plain data (the JSON ``controller`` section)."""
        d = self.design
        info: dict[str, Any] = {
            "type": d.kind,
            "input": d.linear.input,
            "rate_hz": None if d.linear.dt is None else 1.0 / d.linear.dt,
            "gain": d.gain.tolist(),
        }
        if d.bandwidth_ratio is not None:
            info["bandwidth_ratio"] = d.bandwidth_ratio
        if d.note is not None:
            info["note"] = d.note
        info.update(d.details)
        return info

    @property
    def marginal_band(self) -> float:
        """Half-width of the marginal band of the decay rate [1/s] (see :mod:`quadctl.analysis.modes`)."""
        return marginal_band(self.eigenvalues, self.loop.dt)

    def slowest_mode(self) -> Mode | None:
        finite = [m for m in self.modes if math.isfinite(m.time_constant) and m.time_constant > 0]
        return max(finite, key=lambda m: m.time_constant) if finite else None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data (the documented contract)."""
        dt = self.loop.dt
        data: dict[str, Any] = {
            "stable": self.stable,
            "verdict": self.verdict,
            "open_loop": {
                "eigenvalues": _pairs(self.open_loop_eigenvalues),
                "controllable": self.controllable,
                "controllability_rank": self.controllability_rank,
            },
            "closed_loop": {
                "domain": self.domain,
                "rate_hz": None if dt is None else 1.0 / dt,
                "eigenvalues": _pairs(self.eigenvalues),
                "decay_rate_1_s": self.decay_rate_1_s,
                "spectral_radius": self.spectral_radius,
                "spectral_abscissa": self.spectral_abscissa,
                "marginal_band_1_s": self.marginal_band,
                "states": list(self.loop.state_names),
                "modes": [
                    {
                        "eigenvalue": [m.eigenvalue.real, m.eigenvalue.imag],
                        "natural_frequency": m.natural_frequency,
                        "damping": m.damping,
                        "time_constant": m.time_constant,
                        "axis": m.axis,
                        "participation": [{"group": g, "fraction": f} for g, f in m.participation],
                    }
                    for m in self.modes
                ],
            },
            "margins": {m.channel: m.to_dict() for m in self.margins},
            "cascade_margins": {c.name: c.to_dict() for c in self.cascade},
            "multirate_loop": None if self.multirate is None else self.multirate.to_dict(),
            "flown_loop": None if self.flown is None else dataclasses.asdict(self.flown),
            **({} if self.design_model is None else {"design_model": _design_model_dict(self.design_model)}),
            "steps": [s.to_dict() for s in self.steps],
            "recovery": None if self.recovery is None else dataclasses.asdict(self.recovery),
            "requirements": [
                {
                    "name": r.name,
                    "limit": r.limit,
                    "value": r.value,
                    "passed": r.passed,
                    **({"reason": r.reason} if r.reason else {}),
                }
                for r in self.requirements
            ],
            "passed": self.passed,
            "controller": self.controller,
            "study": self.study,
            "quadctl_version": self.version,
        }
        return json_safe(data)


def _design_model_dict(d: LoopSummary) -> dict[str, Any]:
    """The design model's own figures, shown beside the flown loop's (the JSON ``design_model`` block)."""
    return {
        "verdict": d.verdict,
        "decay_rate_1_s": d.decay_rate_1_s,
        "min_damping": d.min_damping,
        "eigenvalues": _pairs(d.eigenvalues),
        "flown_loop": None if d.flown is None else dataclasses.asdict(d.flown),
        "multirate_loop": None if d.multirate is None else d.multirate.to_dict(),
        "margins": {m.channel: m.to_dict() for m in d.margins},
    }


def _short(v: float | None) -> str:
    return "—" if v is None else f"{v:.4g}"


def _pairs(ev: np.ndarray) -> list[list[float]]:
    return [[float(e.real), float(e.imag)] for e in ev]


def json_safe(obj: Any, key: str = "") -> Any:
    """Replace NaN/inf by None, adding a ``<key>_reason`` next to it; numpy scalars become floats."""
    if isinstance(obj, dict):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            fv = json_safe(v, k)
            out[k] = fv
            if fv is None and isinstance(v, float | np.floating) and not math.isfinite(v) and f"{k}_reason" not in obj:
                out[f"{k}_reason"] = {math.inf: "infinite", -math.inf: "minus infinity"}.get(float(v), "undefined")
        return out
    if isinstance(obj, list | tuple):
        return [json_safe(v, key) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist(), key)
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


class StepOutcome(Protocol):
    """What the requirements read of a flown step (a StepResult, or a sweep sample's run)."""

    @property
    def axis(self) -> str: ...

    @property
    def status(self) -> str: ...

    @property
    def nonlinear(self) -> StepFigures | None: ...

    @property
    def mpc(self) -> dict[str, Any] | None: ...


def check_requirements(
    req: Requirements,
    damping: float | None,
    margins: Sequence[ChannelMargins],
    steps: Sequence[StepOutcome],
    verdict_: str,
    cascade: Sequence[CascadeLoop] = (),
    recovery: StepOutcome | None = None,
) -> list[Requirement]:
    """Every requirement that is set, checked against a loop's least modal damping (``min_damping``),
    its margins, its flown steps, a cascade's own loops (``cascade``, for ``requirements.cascade``), and
    the recovery from the study's initial offset (``recovery``: it counts in ``failed_nonlinear_runs``
    and the MPC's fallback fraction, as a sweep sample's does; it has no step metrics)."""
    out: list[Requirement] = []

    def worst_margin(
        attr: str, margins: Sequence[ChannelMargins] = margins, verdict_: str = verdict_
    ) -> tuple[float | None, str]:
        if verdict_ != "stable":
            return None, f"closed loop {verdict_}: no margins"
        vals = [getattr(m, attr) for m in margins]
        finite = [v for v in vals if v is not None]
        if not finite:
            return math.inf, "infinite on every channel"
        if attr == "gain_margin_db":
            # Both sides count: the binding margin is the smallest |dB| over every channel and side.
            worst = min(finite, key=abs)
            ch = next(m.channel for m in margins if m.gain_margin_db == worst)
            side = "gain reduction" if worst < 0 else "gain increase"
            return worst, f"{ch}, {side}"
        return min(finite), ""

    def both_sides(margins: Sequence[ChannelMargins], limit: float) -> str:
        """``-a / +b dB`` (each side's closest channel), and whether each is beyond ``limit``."""
        lo = [abs(m.gain_margin_lower_db) for m in margins if m.gain_margin_lower_db is not None]
        hi = [m.gain_margin_upper_db for m in margins if m.gain_margin_upper_db is not None]
        a = f"-{min(lo):.3g}" if lo else "-inf"
        b = f"+{min(hi):.3g}" if hi else "+inf"
        ok = [x >= limit for x in (min(lo) if lo else math.inf, min(hi) if hi else math.inf)]
        verdict = (
            "both beyond"
            if all(ok)
            else "reduction within"
            if not ok[0] and ok[1]
            else ("increase within" if ok[0] else "both within")
        )
        return f"{a} / {b} dB ({verdict} {limit:g} dB)"

    def check_min(
        name: str, limit: float | None, value: float | None, reason: str = "", shown: str | None = None
    ) -> None:
        if limit is None:
            return
        size = None if value is None else (abs(value) if name == "min_gain_margin_db" else value)
        passed = size is not None and size >= limit
        out.append(Requirement(name, limit, value, passed, reason, shown or ""))

    def check_max(name: str, limit: float | None, value: float | None, reason: str = "") -> None:
        if limit is None:
            return
        passed = value is not None and value <= limit
        out.append(Requirement(name, limit, value, passed, reason))

    check_min("min_damping", req.min_damping, damping, "" if verdict_ == "stable" else f"closed loop {verdict_}")
    for name, attr in (
        ("min_phase_margin_deg", "phase_margin_deg"),
        ("min_gain_margin_db", "gain_margin_db"),
        ("min_delay_margin_s", "delay_margin_s"),
        ("min_disk_margin", "disk_margin"),
    ):
        limit = getattr(req, name)
        if limit is not None:
            value, why = worst_margin(attr)
            gm = attr == "gain_margin_db" and verdict_ == "stable" and value is not None and math.isfinite(value)
            check_min(name, limit, value, why, both_sides(margins, limit) if gm else None)

    def over_steps(key: str, absolute: bool = False) -> tuple[float | None, str]:
        if not steps:
            return None, "no steps configured"
        vals = [_figure(s, key) for s in steps]
        if any(v is None for v in vals):
            return None, "a step did not reach or settle at its set-point"
        nums = [float(v) for v in vals if v is not None]
        return max(abs(v) if absolute else v for v in nums), ""

    for name, key, absolute in (
        ("max_settling_time_s", "settling_time", False),
        ("max_overshoot", "overshoot", False),
        ("max_steady_state_error", "steady_state_error", True),
        ("max_tilt_deg", "peak_tilt_deg", False),
        ("max_rotor_saturation", "saturation", False),
    ):
        limit = getattr(req, name)
        if limit is not None:
            value, why = over_steps(key, absolute)
            check_max(name, limit, value, why)
    if req.max_sensitivity_peak is not None:
        if verdict_ != "stable":
            out.append(Requirement("max_sensitivity_peak", req.max_sensitivity_peak, None, False,
                                   f"closed loop {verdict_}: no sensitivity"))  # fmt: skip
        else:
            known = [m for m in margins if m.sensitivity_peak is not None]
            peak = max(known, key=lambda m: m.sensitivity_peak or 0.0) if known else None
            ms = None if peak is None else peak.sensitivity_peak
            why = "" if peak is None else f"{peak.channel} at {peak.sensitivity_peak_rad_s or 0.0:.4g} rad/s"
            check_max("max_sensitivity_peak", req.max_sensitivity_peak, ms, why)
    if req.cascade is not None:
        by_name = {c.name.removesuffix(" loop"): c for c in cascade}
        for loop in CASCADE_AXES:
            lim = getattr(req.cascade, loop)
            if lim is None:
                continue
            c = by_name.get(loop)
            axes = lim.axes or list(CASCADE_AXES[loop])
            for name, attr in (("min_phase_margin_deg", "phase_margin_deg"), ("min_gain_margin_db", "gain_margin_db")):
                limit = getattr(lim, name)
                if limit is None:
                    continue
                full = f"cascade.{loop}.{name}"
                if c is None:
                    out.append(Requirement(full, limit, None, False, "the controller has no such loop"))
                    continue
                picked = [m for m in c.margins if m.channel in axes]
                value, why = worst_margin(attr, picked, c.verdict)
                if why == "" and value is not None:
                    why = next(m.channel for m in picked if getattr(m, attr) == value)
                gm = attr == "gain_margin_db" and c.verdict == "stable" and value is not None and math.isfinite(value)
                check_min(name, limit, value, why, both_sides(picked, limit) if gm else None)
                out[-1] = dataclasses.replace(out[-1], name=full)
    runs = [*steps, *([] if recovery is None else [recovery])]
    mpc = [(s.axis, s.mpc) for s in runs if s.mpc is not None]
    if mpc and req.max_mpc_fallback_fraction is not None:
        axis, worst = max(mpc, key=lambda c: c[1]["fallback_fraction"])
        why = (
            f"{axis}: {worst['fallbacks']} of {worst['solves']} solves fell back ({worst['infeasible']} infeasible; "
            f"{worst['fallbacks_shifted_plan']} shifted plan, {worst['fallbacks_lqr']} LQR)"
        )
        check_max("max_mpc_fallback_fraction", req.max_mpc_fallback_fraction, worst["fallback_fraction"], why)
    if runs:
        bad = [f"{s.axis} {s.status}" for s in runs if s.status != "ok"]
        out.append(Requirement("failed_nonlinear_runs", 0.0, float(len(bad)), not bad, "; ".join(bad)))
    return out


def _figure(step: StepOutcome, key: str) -> float | None:
    """One nonlinear figure of a step: a metric (rise, settling, ...) or a peak; None when the run has none."""
    f = step.nonlinear
    if f is None:
        return None
    if key in ("peak_tilt_deg", "peak_thrust", "saturation"):
        return float(getattr(f, key))
    if key == "steady_state_error":
        return float(f.metrics.steady_state_error)
    value = getattr(f.metrics, key)
    return None if value is None else float(value)


def analyze(setup: Setup) -> StabilityReport:
    """Analyse a resolved study: linear loop, modes, margins, nonlinear steps, requirements.

    Parameters
    ----------
    setup : Setup
        From :func:`quadctl.study.resolve` (the controller is already designed; nothing is redesigned).
    """
    from quadctl import __version__

    flown = loop_summary(setup)
    design = None if setup.flown_plant is setup.plant else loop_summary(setup, setup.plant)
    lin, loop, ev, verdict_ = flown.linear_model, flown.loop, flown.eigenvalues, flown.verdict
    mds = tuple(modes(ev, flown.vectors, loop.state_names, loop.dt))
    rest = flown.rest_point(setup, setup.flown_plant, setup.options.disturbances)
    offset = bool(np.any(setup.initial_state != setup.equilibrium.x))
    # The report keeps every step's recording: the memory budget is the steps' (and the recovery's) together.
    budget_runs(len(setup.steps) + offset, setup.duration, setup.options, setup.flown_plant.n_inputs)
    recovery = _recovery(setup) if offset else None
    steps = tuple(verify_step(setup, s, loop, stable=verdict_ == "stable", rest=rest) for s in setup.steps)
    cascade = flown.cascade
    return StabilityReport(
        verdict=verdict_,
        decay_rate_1_s=flown.decay_rate_1_s,
        open_loop_eigenvalues=lin.eigenvalues(),
        controllable=lin.controllable,
        controllability_rank=lin.controllability_rank,
        loop=loop,
        eigenvalues=ev,
        modes=mds,
        margins=flown.margins,
        steps=steps,
        requirements=tuple(
            check_requirements(setup.requirements, flown.min_damping, flown.margins, steps, verdict_, cascade, recovery)
        ),
        design=setup.design,
        study=setup.study,
        version=__version__,
        flown=flown.flown,
        cascade=cascade,
        multirate=flown.multirate,
        design_model=design,
        recovery=recovery,
    )


def _recovery(setup: Setup) -> Recovery:
    """Fly the study's initial offset back to hover with the designed law (as ``quadctl simulate`` does)."""
    from quadctl.sim import simulate
    from quadctl.sim.result import tilt_angle

    eq = setup.equilibrium
    law = setup.design.with_reference(np.array(eq.position, dtype=float), eq.yaw)
    run = simulate(setup.flown_plant, law, setup.initial_state, setup.duration, setup.options)
    return Recovery(
        status=run.status,
        message=run.message,
        final_error_m=float(np.linalg.norm(run.x[-1, 0:3] - np.array(eq.position))),
        peak_tilt_deg=float(np.degrees(float(tilt_angle(run.quat).max()))),
        mpc=mpc_counts(run.controller_info),
    )
