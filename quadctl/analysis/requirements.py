"""The study's requirements checked against one analysis's figures: pass/fail records with the reason.

:func:`check_requirements` is the one judge: ``quadctl report`` (:func:`~quadctl.analysis.stability.analyze`),
every sweep sample and every tuning candidate call it with the loop's damping, margins and cascade loops and
with the flown runs' figures.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, Protocol

from quadctl.analysis.cascade import CascadeLoop
from quadctl.analysis.margins import ChannelMargins, worst_margin
from quadctl.analysis.setup import CASCADE_AXES, Requirements
from quadctl.analysis.verification import StepFigures

__all__ = ["Requirement", "StepOutcome", "check_requirements"]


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

    def binding(
        attr: str, margins: Sequence[ChannelMargins] = margins, verdict_: str = verdict_
    ) -> tuple[float | None, str]:
        if verdict_ != "stable":
            return None, f"closed loop {verdict_}: no margins"
        worst = worst_margin(margins, attr)
        if worst is None:
            return math.inf, "infinite on every channel"
        if attr == "gain_margin_db":
            # Both sides count: the binding margin is the smallest |dB| over every channel and side.
            ch = next(m.channel for m in margins if m.gain_margin_db == worst)
            side = "gain reduction" if worst < 0 else "gain increase"
            return worst, f"{ch}, {side}"
        return worst, ""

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
            value, why = binding(attr)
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
            for name, attr in (
                ("min_phase_margin_deg", "phase_margin_deg"),
                ("min_gain_margin_db", "gain_margin_db"),
                ("min_delay_margin_s", "delay_margin_s"),
            ):
                limit = getattr(lim, name)
                if limit is None:
                    continue
                full = f"cascade.{loop}.{name}"
                if c is None:
                    out.append(Requirement(full, limit, None, False, "the controller has no such loop"))
                    continue
                picked = [m for m in c.margins if m.channel in axes]
                value, why = binding(attr, picked, c.verdict)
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
