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
from typing import Any, Protocol

import numpy as np

from quadctl.analysis.cascade import CascadeLoop, MultiRateLoop
from quadctl.analysis.closed_loop import ClosedLoop
from quadctl.analysis.margins import ChannelMargins
from quadctl.analysis.modes import Mode, marginal_band, modes
from quadctl.analysis.requirements import Requirement, StepOutcome, check_requirements
from quadctl.analysis.setup import DesignedController, Setup
from quadctl.analysis.summary import FlownLoop, LoopSummary, loop_summary
from quadctl.analysis.verification import StepResult, mpc_counts, verify_step
from quadctl.named import Named
from quadctl.sim.loop import budget_runs

# Requirement, StepOutcome and check_requirements are requirements.py's, re-exported where they were first.
__all__ = ["Requirement", "StabilityReport", "analyze", "json_safe", "check_requirements", "StepOutcome", "FlownLoop"]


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


#: The reason a study's ``uncertainty`` requirement fails in a report of its nominal vehicle alone.
UNJUDGED = "not judged over the identified uncertainty: quadctl.explore.uncertainty.judged_report(study) judges it"


class JudgedBlock(Protocol):
    """A judgement beyond the one vehicle (the uncertainty verdict): its requirements and its JSON."""

    @property
    def requirements(self) -> tuple[Requirement, ...]: ...

    def to_dict(self) -> dict[str, Any]: ...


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
    #: By position, or by channel as the JSON keys them (``rep.margins["Mx"]``; :class:`~quadctl.named.Named`).
    margins: tuple[ChannelMargins, ...]
    #: By position, or by axis (``rep.steps["x"]``; a name two steps share by position only).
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
    #: A rotor-thrust law's margins at the axis channels u1, Mx, My, Mz (empty for a wrench law).
    axis_margins: tuple[ChannelMargins, ...] = ()
    #: The design over the vehicle's identified uncertainty (a study's ``uncertainty``): an analysis of many
    #: vehicles, so ``quadctl.explore.uncertainty`` computes it and its requirements join :attr:`requirements`.
    uncertainty: JudgedBlock | None = None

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
            "axis_margins": {m.channel: m.to_dict() for m in self.axis_margins},
            "cascade_margins": {c.name: c.to_dict() for c in self.cascade},
            "multirate_loop": None if self.multirate is None else self.multirate.to_dict(),
            "flown_loop": None if self.flown is None else dataclasses.asdict(self.flown),
            **({} if self.design_model is None else {"design_model": _design_model_dict(self.design_model)}),
            "steps": [s.to_dict() for s in self.steps],
            "recovery": None if self.recovery is None else dataclasses.asdict(self.recovery),
            **({} if self.uncertainty is None else {"uncertainty": self.uncertainty.to_dict()}),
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
    lin, loop, ev, verdict_ = flown.thrust_model, flown.loop, flown.eigenvalues, flown.verdict
    mds = tuple(modes(ev, flown.vectors, loop.state_names, loop.dt))
    rest = flown.rest_point(setup, setup.flown_plant, setup.options.disturbances)
    offset = bool(np.any(setup.initial_state != setup.equilibrium.x))
    # The report keeps every step's recording: the memory budget is the steps' (and the recovery's) together.
    budget_runs(len(setup.steps) + offset, setup.duration, setup.options, setup.flown_plant.n_inputs)
    recovery = _recovery(setup) if offset else None
    steps = tuple(verify_step(setup, s, loop, stable=verdict_ == "stable", rest=rest) for s in setup.steps)
    cascade = flown.cascade
    requirements = check_requirements(
        setup.requirements, flown.min_damping, flown.judged_margins, steps, verdict_, cascade, recovery
    )
    if setup.uncertainty is not None:
        # This report flies one vehicle: until the box is judged (quadctl.explore.uncertainty.judged_report,
        # which `quadctl report` runs) the study's verdict cannot pass.
        requirements.append(Requirement("uncertainty", 1.0, None, False, UNJUDGED))
    return StabilityReport(
        verdict=verdict_,
        decay_rate_1_s=flown.decay_rate_1_s,
        open_loop_eigenvalues=lin.eigenvalues(),
        controllable=lin.controllable,
        controllability_rank=lin.controllability_rank,
        loop=loop,
        eigenvalues=ev,
        modes=mds,
        margins=Named(flown.margins, "channel"),
        axis_margins=Named(flown.axis_margins, "channel"),
        steps=Named(steps, "axis"),
        requirements=tuple(requirements),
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
