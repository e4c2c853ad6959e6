"""Gain tuning: search the study's own fields so its requirements hold and an objective is smallest.

Each ``--tune FIELD[:LOW:HIGH]`` is a study path (``controller.bryson.max_input[0]``,
``controller.position.wn[0]``, ...) searched within its bounds (default: a
decade either side of its current value); positive weights and gains are
searched on a log scale. A candidate is the study with those fields set,
validated, designed and analysed like any study; its cost is the objective plus
``PENALTY`` for every failed requirement (and the size of its violation), so a
feasible design always beats an infeasible one. With ``over_sweep`` the
requirements must hold across the study's ``sweep:`` samples: the penalty is
the sweep's failure fraction. The search is scipy's derivative-free Powell
method in the unit box, stopped after ``budget`` evaluations.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from quadctl.analysis.stability import StabilityReport
from quadctl.config import parse_path, set_path
from quadctl.errors import ConfigError, QuadctlError
from quadctl.study import Study, absolute_paths, load_study

__all__ = ["TuneField", "TuneResult", "tune", "parse_tune_field", "current_value", "Objective", "OBJECTIVES", "PENALTY"]

Objective = Literal["settling_time", "control_effort", "overshoot", "peak_tilt"]
OBJECTIVES: tuple[str, ...] = ("settling_time", "control_effort", "overshoot", "peak_tilt")
#: Cost of one failed requirement (objectives are O(1)-O(10) in their units).
PENALTY = 100.0
_UNSETTLED = 1e3  # s, the settling time of a step that never settles


@dataclasses.dataclass(frozen=True)
class TuneField:
    """One searched field: a study path and its bounds; ``log`` searches the logarithm."""

    path: str
    low: float
    high: float
    log: bool


def _get(data: Any, path: str) -> Any:
    node = data
    for part in parse_path(path, "--tune"):
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            raise ConfigError(f"--tune {path}", "names no field of the study (give it in the study first)") from None
    return node


def parse_tune_field(text: str, study: Study) -> TuneField:
    """``path`` or ``path:low:high``; the current value must be a number.

    Raises
    ------
    ConfigError
        Naming ``--tune`` for a field outside the design (not ``controller.*``), an unknown field, a
        non-number, or bad bounds.
    """
    path, *bounds = text.split(":")
    if path.split(".", 1)[0] != "controller":
        # Tuning the requirements, the steps, the run or the flown vehicle changes the test, not the design.
        raise ConfigError(
            f"--tune {path}",
            "only design fields (controller.*) may be tuned: requirements, steps, simulation and the vehicle "
            "are the test the design must pass",
        )
    current = _get(_resolved(study), path)
    if isinstance(current, bool) or not isinstance(current, int | float):
        raise ConfigError(f"--tune {path}", "must name a number", current)
    if bounds:
        if len(bounds) != 2:
            raise ConfigError(f"--tune {text}", "expected FIELD or FIELD:LOW:HIGH")
        try:
            low, high = float(bounds[0]), float(bounds[1])
        except ValueError:
            raise ConfigError(f"--tune {text}", "LOW and HIGH must be numbers") from None
    else:
        if current <= 0:
            raise ConfigError(f"--tune {path}", "give bounds (FIELD:LOW:HIGH) for a value <= 0", current)
        low, high = current / 10, current * 10
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ConfigError(f"--tune {text}", "needs finite LOW < HIGH")
    return TuneField(path, low, high, log=low > 0)


def current_value(study: Study, path: str) -> Any:
    """The study's value at ``path``, defaults filled in."""
    return _get(_resolved(study), path)


def _resolved(study: Study) -> dict[str, Any]:
    data = copy.deepcopy(study.data)
    full = study.spec.model_dump(mode="json", exclude_none=True)
    for key, value in full.items():
        data.setdefault(key, value)
    return data


@dataclasses.dataclass(frozen=True, eq=False)
class TuneResult:
    """The best candidate found, with the reports before and after."""

    fields: tuple[TuneField, ...]
    values: dict[str, float]
    before: StabilityReport
    after: StabilityReport
    cost_before: float
    cost_after: float
    evaluations: int
    wall_s: float
    data: dict[str, Any]

    def overrides(self) -> list[str]:
        return [f"{k}={v!r}" for k, v in self.values.items()]

    def write(self, path: str | Path) -> Path:
        """The tuned study as YAML (it reloads and reports the same as ``after``)."""
        import yaml

        from quadctl.files import write_text_atomic

        return write_text_atomic(
            path,
            "# Tuned by quadctl tune: " + ", ".join(f"{k} = {v:.6g}" for k, v in self.values.items()) + "\n"
            + yaml.safe_dump(self.data, sort_keys=False),
            "--out",
        )  # fmt: skip


def _objective(rep: StabilityReport, objective: str) -> float:
    if not rep.steps:
        raise ConfigError("--objective", "the study has no steps to measure")
    if objective == "settling_time":
        vals = [s.nonlinear.metrics.settling_time if s.nonlinear else None for s in rep.steps]
        return max(_UNSETTLED if v is None else v for v in vals)
    if objective == "overshoot":
        return max((s.nonlinear.metrics.overshoot or 0.0) if s.nonlinear else _UNSETTLED for s in rep.steps)
    if objective == "peak_tilt":
        return max(s.nonlinear.peak_tilt_deg if s.nonlinear else _UNSETTLED for s in rep.steps)
    # Control effort: the mean squared rotor-thrust deviation from hover over the runs [N^2].
    hover = rep.steps[0].sim.thrust[0]
    return float(np.mean([np.mean((s.sim.thrust - hover) ** 2) for s in rep.steps])) * 1e3


def _penalty(rep: StabilityReport) -> float:
    out = 0.0 if rep.verdict == "stable" else 10 * PENALTY
    for r in rep.requirements:
        if r.passed:
            continue
        size = 1.0
        if r.value is not None and r.limit:
            size += abs(abs(r.value) - r.limit) / abs(r.limit)
        out += PENALTY * min(size, 10.0)
    return out


def tune(
    study: Study,
    fields: Sequence[TuneField],
    *,
    objective: Objective = "settling_time",
    over_sweep: bool = False,
    budget: int = 200,
) -> TuneResult:
    """Search ``fields`` for the smallest ``objective`` subject to the study's requirements.

    Raises
    ------
    ConfigError
        For no field, an unknown objective, a budget below 1, or ``over_sweep`` without a sweep section.
    """
    from scipy.optimize import minimize

    if not fields:
        raise ConfigError("--tune", "give at least one field to tune")
    if objective not in OBJECTIVES:
        raise ConfigError("--objective", f"must be one of {', '.join(OBJECTIVES)}", objective)
    if not 1 <= budget <= 100_000:
        raise ConfigError("--budget", "must be in [1, 100000] evaluations", budget)
    if over_sweep and study.spec.sweep is None:
        raise ConfigError("--over-sweep", "the study has no sweep section")
    base = absolute_paths(_resolved(study), study.base_dir)
    lo = np.array([math.log(f.low) if f.log else f.low for f in fields])
    hi = np.array([math.log(f.high) if f.log else f.high for f in fields])
    evaluations = [0]
    cache: dict[tuple[float, ...], tuple[float, Any]] = {}

    def values_of(u: np.ndarray) -> dict[str, float]:
        z = lo + np.clip(u, 0.0, 1.0) * (hi - lo)
        return {f.path: float(math.exp(v) if f.log else v) for f, v in zip(fields, z, strict=True)}

    def evaluate(values: dict[str, float]) -> tuple[float, Any]:
        key = tuple(round(v, 12) for v in values.values())
        if key in cache:
            return cache[key]
        evaluations[0] += 1
        data = copy.deepcopy(base)
        for path, v in values.items():
            set_path(data, path, v, where="--tune")
        try:
            cand = load_study(data)
            rep = cand.report()
        except QuadctlError:
            cache[key] = (1e6, None)
            return cache[key]
        cost = _objective(rep, objective) + _penalty(rep)
        if over_sweep:
            from quadctl.explore.sweep import sweep

            cost += PENALTY * (1.0 - sweep(cand).success_rate)
        cache[key] = (cost, (data, rep))
        return cache[key]

    t0 = time.perf_counter()
    current = {f.path: float(_get(base, f.path)) for f in fields}
    cost0, found0 = evaluate(current)
    if found0 is None:
        raise ConfigError("--tune", "the study as given cannot be analysed")
    z0 = np.array([math.log(current[f.path]) if f.log else current[f.path] for f in fields])
    start = (z0 - lo) / (hi - lo)
    # A start outside the box is not a candidate: the result must lie within the bounds asked for.
    inside = all(f.low <= current[f.path] <= f.high for f in fields)
    best_cost, best_values = (cost0, current) if inside else (math.inf, current)

    def fun(u: np.ndarray) -> float:
        nonlocal best_cost, best_values
        vals = values_of(u)
        cost, _ = evaluate(vals)
        if cost < best_cost:
            best_cost, best_values = cost, vals
        return cost

    minimize(
        fun,
        np.clip(start, 0.0, 1.0),
        method="Powell",
        bounds=[(0.0, 1.0)] * len(fields),
        options={"maxfev": budget, "xtol": 1e-3, "ftol": 1e-4},
    )
    values = best_values
    cost1, found1 = evaluate(values)
    data1, rep1 = found1
    return TuneResult(
        fields=tuple(fields),
        values=values,
        before=found0[1],
        after=rep1,
        cost_before=cost0,
        cost_after=cost1,
        evaluations=evaluations[0],
        wall_s=time.perf_counter() - t0,
        data=data1,
    )
