"""Gain tuning: search the study's own fields so its requirements hold and an objective is smallest.

Each ``--tune FIELD[:LOW:HIGH]`` is a study path (``controller.bryson.max_input[0]``,
``controller.position.wn[0]``, ...) searched within its bounds (default: a
decade either side of its current value); positive weights and gains are
searched on a log scale. A candidate is the study with those fields set,
validated, designed and analysed like any study; its cost is the objective when
it meets the requirements, else a constant above any objective plus its
violation (:func:`violation`, continuous in the figures), so a feasible design
always beats an infeasible one and the search can follow the violation down.
With ``over_sweep`` the requirements must hold across the study's ``sweep:``
samples too (their failure fraction adds to the violation). The
search in the unit box is global then local (:func:`tune`), stopped after ``budget`` evaluations.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

from quadctl.analysis.stability import StabilityReport
from quadctl.config import dotted_keys, parse_path, set_path
from quadctl.errors import ConfigError, QuadctlError
from quadctl.explore.uncertainty import judged_report
from quadctl.study import Study, absolute_paths, load_study

__all__ = [
    "TuneField",
    "TuneResult",
    "tune",
    "parse_tune_field",
    "current_value",
    "violation",
    "cost_of",
    "Objective",
    "OBJECTIVES",
    "PENALTY",
    "INFEASIBLE",
]

Objective = Literal["settling_time", "control_effort", "overshoot", "peak_tilt"]
OBJECTIVES: tuple[str, ...] = ("settling_time", "control_effort", "overshoot", "peak_tilt")
#: Cost per unit of requirement violation, on top of :data:`INFEASIBLE`.
PENALTY = 100.0
#: Where the cost of a candidate that misses a requirement starts: above any objective's value.
INFEASIBLE = 1e6
_UNSETTLED = 1e3  # s, the settling time of a step that never settles


@dataclasses.dataclass(frozen=True)
class TuneField:
    """One searched field: a study path and its bounds; ``log`` searches the logarithm; ``tied``:
    further paths set to the same value (``--tune 'a.position[0],position[1]:LOW:HIGH'``)."""

    path: str
    low: float
    high: float
    log: bool
    tied: tuple[str, ...] = ()

    @property
    def paths(self) -> tuple[str, ...]:
        return (self.path, *self.tied)


def _get(data: Any, path: str) -> Any:
    node = data
    for part in dotted_keys(data, parse_path(path, "--tune")):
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
    spec, *bounds = text.split(":")
    first, *rest = [p.strip() for p in spec.split(",")]
    # A tied path without the controller prefix is a sibling of the first: same parent, its own last part.
    parent = first.rsplit(".", 1)[0] if "." in first else ""
    paths = [first, *(p if p.startswith("controller.") or not parent else f"{parent}.{p}" for p in rest)]
    resolved = _resolved(study)
    values = []
    for path in paths:
        if path.split(".", 1)[0] != "controller":
            # Tuning the requirements, the steps, the run or the flown vehicle changes the test, not the design.
            raise ConfigError(
                f"--tune {path}",
                "only design fields (controller.*) may be tuned: requirements, steps, simulation and the vehicle "
                "are the test the design must pass",
            )
        value = _get(resolved, path)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"--tune {path}", "must name a number", value)
        values.append(value)
    if len(set(paths)) != len(paths):
        raise ConfigError(f"--tune {spec}", "names a field twice")
    path, current = first, values[0]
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
    return TuneField(path, low, high, log=low > 0, tied=tuple(paths[1:]))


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
    converged: bool = True
    search: str = ""
    source: Path | None = None
    #: The ``--set`` paths the study was loaded with: written into the tuned file too, so it reloads as
    #: the study that was tuned (not the file as it was before the overrides).
    overridden: tuple[str, ...] = ()

    def overrides(self) -> list[str]:
        return [f"{k}={v!r}" for k, v in self.values.items()]

    def write(self, path: str | Path) -> Path:
        """The tuned study as YAML (it reloads and reports the same as ``after``).

        A study read from a file is written back with its comments and layout (a round-trip YAML
        writer) and only the tuned values changed; its file references are made relative to the new
        file's folder. A study given as data is written as plain YAML.
        """
        from quadctl.files import write_text_atomic

        head = "# Tuned by quadctl tune: " + ", ".join(f"{k} = {v:.6g}" for k, v in self.values.items()) + "\n"
        if self.source is not None and self.source.is_file():
            text = _round_trip(self.source, self.values, Path(path).resolve().parent, self.data, self.overridden)
        else:
            import yaml

            text = yaml.safe_dump(self.data, sort_keys=False)
        return write_text_atomic(path, head + text, "--out")


def _indentation(text: str) -> tuple[int, int]:
    """The file's own block indentation: a nested mapping's indent and a block sequence's dash offset
    (from the first ``key:`` line followed by a deeper line of each kind; 2 and 0 when it has none)."""
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    mapping = offset = None
    for a, b in itertools.pairwise(lines):
        if not a.rstrip().endswith(":"):
            continue
        depth = len(a) - len(a.lstrip())
        step = len(b) - len(b.lstrip()) - depth
        if b.lstrip().startswith("- "):
            offset = step if offset is None else offset
        elif step > 0:
            mapping = step if mapping is None else mapping
    return mapping or 2, offset or 0


def _round_trip(
    source: Path, values: dict[str, float], out_dir: Path, data: dict[str, Any], overridden: tuple[str, ...] = ()
) -> str:
    """``source``'s YAML text with ``values`` set at their paths, comments and layout kept (ruamel.yaml).

    A path the file leaves to a default gets the resolved study's section (``data``) written in; each
    path of ``overridden`` (the study's ``--set`` keys) gets ``data``'s value there, or where the file's
    value at that path is not a mapping to walk (a vehicle preset name given one field), the section.
    """
    import io
    import os

    from ruamel.yaml import YAML

    text = source.read_text(encoding="utf-8")
    mapping, offset = _indentation(text)
    rt = YAML(typ="rt")
    rt.preserve_quotes = True
    rt.width = 4096  # never re-wrap a long line
    rt.indent(mapping=mapping, sequence=offset + 2, offset=offset)
    doc = rt.load(text)
    for key in overridden:
        parts = dotted_keys(data, parse_path(key, "--set"))
        node, full = doc, cast(Any, data)
        for part in parts[:-1]:
            full = full[part]
            if isinstance(node, dict):
                child = node.get(part)
            else:
                child = node[part] if isinstance(part, int) and part < len(node) else None
            if not isinstance(child, (dict, list)):
                node[part] = copy.deepcopy(full)
                break
            node = child
        else:
            node[parts[-1]] = copy.deepcopy(full[parts[-1]])
    for path, value in values.items():
        parts = dotted_keys(data, parse_path(path, "--tune"))
        node, full = doc, cast(Any, data)
        for part in parts[:-1]:
            full = full[part]
            if isinstance(part, str) and part not in node:
                node[part] = copy.deepcopy(full)
            node = node[part]
        node[parts[-1]] = float(value)
    base = source.parent
    refs = [("vehicle",), ("controller", "params"), ("controller", "gain_file")]
    for ref in refs:
        node = doc
        for key in ref[:-1]:
            node = node.get(key) if isinstance(node, dict) else None
        if isinstance(node, dict) and isinstance(node.get(ref[-1]), str):
            value = node[ref[-1]]
            if not Path(value).is_absolute() and (base / value).exists():
                node[ref[-1]] = os.path.relpath((base / value).resolve(), out_dir)
    buf = io.StringIO()
    rt.dump(doc, buf)
    return buf.getvalue()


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


def violation(rep: StabilityReport) -> float:
    """How far the report is from meeting its requirements, continuous in the figures (0 when met).

    Each failed requirement adds its relative distance to the limit (a minimum ``(limit - |value|) /
    limit``, a maximum ``(value - limit) / limit``; a count above 0 by itself), capped at 10; a figure
    that does not exist (an unsettled step, no margin) and an unstable loop add 10. Unlike a count of
    failures, it slopes towards the feasible region, so a local search can follow it there.
    """
    out = 0.0 if rep.verdict == "stable" else 10.0
    for r in rep.requirements:
        if r.passed:
            continue
        if r.value is None or not math.isfinite(r.value):
            out += 10.0
            continue
        if r.limit == 0:
            gap = abs(r.value)
        elif r.name.startswith("min_") or ".min_" in r.name:
            gap = (r.limit - abs(r.value)) / abs(r.limit)
        else:
            gap = (r.value - r.limit) / abs(r.limit)
        out += min(max(gap, 1e-6), 10.0)
    return out


def cost_of(rep: StabilityReport, objective: str) -> float:
    """A candidate's cost: the objective when it meets the requirements; else :data:`INFEASIBLE` plus
    ``PENALTY`` times its :func:`violation` (any design that meets them beats any that does not, and
    among those that do not, the nearer one wins)."""
    v = violation(rep)
    return _objective(rep, objective) if v == 0 else INFEASIBLE + PENALTY * v


def tune(
    study: Study,
    fields: Sequence[TuneField],
    *,
    objective: Objective = "settling_time",
    over_sweep: bool = False,
    budget: int = 200,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    sweep_options: dict[str, Any] | None = None,
) -> TuneResult:
    """Search ``fields`` for the smallest ``objective`` subject to the study's requirements.

    The search is global, then local: half the budget (at most 32 points per field) on a scrambled
    Halton sequence over the box, then scipy's Powell method from the best three distinct points
    with what is left. ``progress(done, budget)`` is called after each evaluation; ``sweep_options``
    go to :func:`~quadctl.explore.sweep.sweep` for ``over_sweep`` (executor, workers). The result
    lies in the box; :attr:`TuneResult.converged` is False when the budget ran out first.

    Raises
    ------
    ConfigError
        For no field, an unknown objective, a budget below 1, or ``over_sweep`` without a sweep section.
    """
    from scipy.optimize import minimize

    if not fields:
        raise ConfigError("--tune", "give at least one field to tune")
    seen: set[str] = set()
    for f in fields:
        for path in f.paths:
            if path in seen:
                raise ConfigError("--tune", "the same field is given twice (one --tune per field)", path)
            seen.add(path)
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
        return {p: float(math.exp(v) if f.log else v) for f, v in zip(fields, z, strict=True) for p in f.paths}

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
            rep = judged_report(cand)  # a study with `uncertainty` is tuned over its box
        except QuadctlError:
            cache[key] = (10 * INFEASIBLE, None)  # cannot even be analysed: worse than any analysed candidate
            return cache[key]
        cost = cost_of(rep, objective)
        if over_sweep:
            from quadctl.explore.sweep import sweep

            failed = 1.0 - sweep(cand, **(sweep_options or {})).success_rate
            if failed > 0:
                cost = max(cost, INFEASIBLE) + PENALTY * failed
        cache[key] = (cost, (data, rep))
        return cache[key]

    t0 = time.perf_counter()
    current = {p: float(_get(base, f.path)) for f in fields for p in f.paths}  # tied: the first one's value
    cost0, found0 = evaluate(current)
    if found0 is None:
        raise ConfigError("--tune", "the study as given cannot be analysed")
    z0 = np.array([math.log(current[f.path]) if f.log else current[f.path] for f in fields])
    # A start outside the box is not a candidate: the result must lie within the bounds asked for.
    inside = all(f.low <= current[f.path] <= f.high for f in fields)
    tried: list[tuple[float, np.ndarray]] = []
    if inside:
        tried.append((cost0, (z0 - lo) / (hi - lo)))

    def fun(u: np.ndarray) -> float:
        u = np.clip(u, 0.0, 1.0)
        if evaluations[0] >= budget:
            return math.inf  # out of budget: nothing new is evaluated
        cost, _ = evaluate(values_of(u))
        tried.append((cost, u.copy()))
        if progress is not None:
            progress(min(evaluations[0], budget), budget)
        return cost

    # 1. Global: a scrambled Halton sequence over the box (log scale for positive fields) finds the
    #    basins a local method started at the nominal point misses on a piecewise-constant landscape.
    from scipy.stats import qmc

    d = len(fields)
    n_global = max(1, min(budget // 2, 32 * d))
    for u in qmc.Halton(d, scramble=True, seed=seed).random(n_global):
        fun(u)
    # 2. Local: Powell from the best few distinct points, sharing what is left of the budget.
    starts: list[np.ndarray] = []
    for _, u in sorted(tried, key=lambda cu: cu[0]):
        if all(np.max(np.abs(u - v)) > 0.05 for v in starts):
            starts.append(u)
        if len(starts) == 3:
            break
    converged = True
    for i, u in enumerate(starts):
        left = budget - evaluations[0]
        if left <= 0:
            converged = False
            break
        share = max(1, left // (len(starts) - i))
        res = minimize(
            fun, u, method="Powell", bounds=[(0.0, 1.0)] * d, options={"maxfev": share, "xtol": 1e-3, "ftol": 1e-4}
        )
        converged &= bool(res.success) and evaluations[0] < budget
    best_cost, best_u = min(tried, key=lambda cu: cu[0]) if tried else (math.inf, None)
    values = current if best_u is None or (inside and cost0 <= best_cost) else values_of(best_u)
    cost1, found1 = evaluate(values)
    if found1 is None:
        boxes = ", ".join(f"{f.path} in [{f.low:g}, {f.high:g}]" for f in fields)
        raise ConfigError(
            "--tune",
            f"no candidate could be analysed ({evaluations[0]} tried, each refused by the study's checks)",
            boxes,
        )
    data1, rep1 = found1
    search = (
        f"{n_global} space-filling points (scrambled Halton, seed {seed}), then Powell from the best "
        f"{len(starts)}; {evaluations[0]} of {budget} evaluations"
        + ("" if converged else ": the local searches hit the budget before converging (raise --budget)")
    )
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
        converged=converged,
        search=search,
        source=None if study.path is None else Path(study.path).resolve(),
        overridden=study.overridden,
    )
