"""The design judged over what identification did not pin down: the worst case over a box, and a pass fraction.

An analysis of many vehicles, beside the sweeps: :func:`judged_report` adds it to a study's report (``quadctl
report`` runs it for a study that says ``uncertainty: {from: identification}``).

The box is the vehicle's ``uncertainty.intervals`` (:class:`~quadctl.vehicle.UncertaintySpec`): the motor time
constant, the principal inertias and the yaw moment per thrust, each in its 95 % interval, the design held
fixed (designed on the nominal vehicle, as it will fly). Each point of the box is a vehicle: the nominal one
with :class:`~quadctl.sim.options.Mismatch` factors, so its figures are those ``quadctl report`` gives for
the study flown on it (:func:`~quadctl.analysis.summary.loop_summary`, the same grid).

Worst case, per figure (phase margin, both gain margins, delay margin, disk margin, least damping): every
corner of the box and its centre, then from the worst of those a compass search over the box (steps of a
quarter of each interval, halved down to 1/16 when no neighbour is worse), as robust-control tools search
real parameters: the figures are not monotone in every parameter, so the worst can sit inside. It is no
better than the worst corner by construction, and a point found, not a bound.

Pass fraction: ``samples`` uniform draws from the box, each passing when its loop is stable and meets every
linear requirement the study sets. The scenario bound: with ``k`` of ``N`` failing, the failing share of the
box is at most ``eps`` with confidence ``c``, ``eps`` the one-sided Clopper-Pearson bound (``1 - (1 - c)^(1/N)``
when none fails).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any

import numpy as np

from quadctl.analysis.margins import worst_margin
from quadctl.analysis.requirements import Requirement
from quadctl.analysis.setup import Requirements, Setup, UncertaintyRequest
from quadctl.analysis.stability import StabilityReport
from quadctl.analysis.summary import LoopSummary, loop_summary
from quadctl.plant import Quadrotor
from quadctl.sim.options import Mismatch
from quadctl.study import Study
from quadctl.vehicle import UNCERTAIN_PARAMETERS, Vehicle

__all__ = [
    "FIGURES",
    "UncertaintyBox",
    "UncertaintyVerdict",
    "figures",
    "judge_uncertainty",
    "judged_report",
    "scenario_bound",
    "worst_case",
]

#: The figures judged over the box, each worse when smaller (the lower gain margin by its size).
FIGURES = (
    "phase_margin_deg",
    "gain_margin_lower_db",
    "gain_margin_upper_db",
    "delay_margin_s",
    "disk_margin",
    "min_damping",
)
#: Which requirement limits which figure (the gain margin: both sides).
_LIMITS = {
    "min_phase_margin_deg": ("phase_margin_deg",),
    "min_gain_margin_db": ("gain_margin_lower_db", "gain_margin_upper_db"),
    "min_delay_margin_s": ("delay_margin_s",),
    "min_disk_margin": ("disk_margin",),
    "min_damping": ("min_damping",),
}
_FIRST_STEP = 0.25
_LAST_STEP = 1.0 / 16


@dataclasses.dataclass(frozen=True)
class UncertaintyBox:
    """The intervals of the parameters the identification left uncertain (those of nonzero width).

    Attributes
    ----------
    names : tuple of str
        From :data:`~quadctl.vehicle.UNCERTAIN_PARAMETERS`.
    nominal, low, high : ndarray, shape (d,)
        The vehicle's values and the interval ends [s, kg m^2, m].
    confidence : float
        Of the intervals.
    """

    names: tuple[str, ...]
    nominal: np.ndarray
    low: np.ndarray
    high: np.ndarray
    confidence: float

    @staticmethod
    def of(vehicle: Vehicle) -> UncertaintyBox:
        u = vehicle.spec.uncertainty
        if u is None:
            raise ValueError(f"vehicle {vehicle.name!r} carries no uncertainty block")
        nominal = vehicle.spec.identified_values()
        names = tuple(n for n in UNCERTAIN_PARAMETERS if n in u.intervals and u.intervals[n][1] > u.intervals[n][0])
        return UncertaintyBox(
            names,
            np.array([nominal[n] for n in names]),
            np.array([u.intervals[n][0] for n in names]),
            np.array([u.intervals[n][1] for n in names]),
            u.confidence,
        )

    def at(self, unit: np.ndarray) -> np.ndarray:
        """The parameter values at ``unit`` (d,) in [0, 1]^d (0: each interval's low end)."""
        return self.low + np.clip(unit, 0.0, 1.0) * (self.high - self.low)

    def mismatch(self, values: np.ndarray) -> Mismatch:
        """The :class:`Mismatch` that flies the nominal vehicle with ``values`` (d,)."""
        v = dict(zip(self.names, values, strict=True))
        nominal = dict(zip(self.names, self.nominal, strict=True))

        def ratio(name: str) -> float:
            return float(v[name] / nominal[name]) if name in v else 1.0

        return Mismatch(
            inertia_scale=(ratio("inertia_xx"), ratio("inertia_yy"), ratio("inertia_zz")),
            k_moment_scale=ratio("yaw_moment_per_thrust"),
            motor_time_constant=float(v["motor_time_constant"]) if "motor_time_constant" in v else None,
        )


def figures(summary: LoopSummary) -> dict[str, float]:
    """The judged figures of one loop, each worse when smaller: ``-inf`` for all when it is not stable,
    ``+inf`` for a margin no channel has (nothing binds)."""
    if not summary.stable:
        return dict.fromkeys(FIGURES, -math.inf)
    m = summary.judged_margins
    lower = [abs(c.gain_margin_lower_db) for c in m if c.gain_margin_lower_db is not None]
    out = {
        "phase_margin_deg": worst_margin(m, "phase_margin_deg"),
        "gain_margin_lower_db": min(lower) if lower else None,
        "gain_margin_upper_db": worst_margin(m, "gain_margin_upper_db"),
        "delay_margin_s": worst_margin(m, "delay_margin_s"),
        "disk_margin": worst_margin(m, "disk_margin"),
        "min_damping": summary.min_damping,
    }
    return {k: math.inf if v is None else float(v) for k, v in out.items()}


class _Evaluator:
    """The figures at points of the box, each point's loop analysed once."""

    def __init__(self, setup: Setup, box: UncertaintyBox) -> None:
        self.setup, self.box = setup, box
        self.cache: dict[tuple[float, ...], dict[str, float]] = {}

    def __call__(self, unit: np.ndarray) -> dict[str, float]:
        key = tuple(np.round(np.clip(unit, 0.0, 1.0), 12))
        if key not in self.cache:
            plant = Quadrotor(self.box.mismatch(self.box.at(np.array(key))).apply(self.setup.plant.vehicle))
            self.cache[key] = figures(loop_summary(self.setup, plant, cascade=False))
        return self.cache[key]


@dataclasses.dataclass(frozen=True)
class WorstCase:
    """Per figure: its worst value over the box and where it sits (unit coordinates (d,))."""

    values: dict[str, float]
    at: dict[str, np.ndarray]
    evaluations: int


def worst_case(setup: Setup, box: UncertaintyBox) -> WorstCase:
    """The worst of each figure over ``box``: corners and centre, then a compass search from the worst."""
    f = _Evaluator(setup, box)
    d = len(box.names)
    for corner in itertools.product((0.0, 1.0), repeat=d):
        f(np.array(corner))
    f(np.full(d, 0.5))
    values, at = {}, {}
    for name in FIGURES:
        start = min(f.cache, key=lambda k: f.cache[k][name])
        u, best = _compass(f, np.array(start), name)
        values[name], at[name] = best, u
    return WorstCase(values, at, len(f.cache))


def _compass(f: _Evaluator, u: np.ndarray, name: str) -> tuple[np.ndarray, float]:
    best = f(u)[name]
    h = _FIRST_STEP
    while h >= _LAST_STEP and math.isfinite(best):
        moved = False
        for i, sign in itertools.product(range(len(u)), (1.0, -1.0)):
            trial = u.copy()
            trial[i] = min(max(trial[i] + sign * h, 0.0), 1.0)
            value = f(trial)[name]
            if value < best - 1e-9 * max(1.0, abs(best)):  # not on round-off: a flat direction stays put
                u, best, moved = trial, value, True
        if not moved:
            h /= 2
    return np.clip(u, 0.0, 1.0), best


def _passes(fig: dict[str, float], req: Requirements) -> bool:
    for limit_name, names in _LIMITS.items():
        limit = getattr(req, limit_name)
        if limit is not None and any(fig[n] < limit for n in names):
            return False
    return all(v > -math.inf for v in fig.values())


def scenario_bound(failures: int, samples: int, confidence: float) -> float:
    """The share of the box that may fail, with ``confidence``, after ``failures`` of ``samples`` uniform
    draws failed: the one-sided Clopper-Pearson bound (``1 - (1 - confidence)^(1/N)`` with none failing)."""
    if failures >= samples:
        return 1.0
    if failures == 0:
        return 1.0 - (1.0 - confidence) ** (1.0 / samples)
    from scipy.stats import beta

    return float(beta.ppf(confidence, failures + 1, samples - failures))


@dataclasses.dataclass(frozen=True, eq=False)
class UncertaintyVerdict:
    """The report's ``uncertainty`` block (:meth:`to_dict` is its JSON).

    Attributes
    ----------
    box : UncertaintyBox
    worst : WorstCase
    samples, failures : int
        The random draws and how many of them failed a linear requirement (or were not stable).
    confidence : float
    failing_share_bound : float
        With ``confidence``, at most this share of the box fails (:func:`scenario_bound`).
    requirements : tuple of Requirement
        The study's linear requirements judged at the worst case (``worst_case.<name>``).
    """

    box: UncertaintyBox
    worst: WorstCase
    samples: int
    failures: int
    confidence: float
    failing_share_bound: float
    requirements: tuple[Requirement, ...]

    @property
    def pass_fraction(self) -> float:
        return (self.samples - self.failures) / self.samples

    def vehicle_at(self, name: str) -> dict[str, float]:
        """Where figure ``name``'s worst case sits: each uncertain parameter's value."""
        return {n: float(v) for n, v in zip(self.box.names, self.box.at(self.worst.at[name]), strict=True)}

    def statement(self) -> str:
        c, n = 100 * self.confidence, self.samples
        return (
            f"{n - self.failures} of {n} uniform draws from the box pass: with {c:g} % confidence at least "
            f"{100 * (1 - self.failing_share_bound):.3g} % of the box passes (scenario bound)"
        )

    def to_dict(self) -> dict[str, Any]:
        worst = dict(self.worst.values)
        worst["gain_margin_lower_db"] = -worst["gain_margin_lower_db"]  # the report's sign: a gain reduction
        return {
            "parameters": {
                n: {"nominal": float(v), "interval": [float(lo), float(hi)]}
                for n, v, lo, hi in zip(self.box.names, self.box.nominal, self.box.low, self.box.high, strict=True)
            },
            "confidence_of_intervals": self.box.confidence,
            "worst_case": worst,
            "worst_vehicle": {name: self.vehicle_at(name) for name in FIGURES},
            "evaluations": self.worst.evaluations,
            "pass_fraction": self.pass_fraction,
            "samples": self.samples,
            "failures": self.failures,
            "confidence": self.confidence,
            "failing_share_bound": self.failing_share_bound,
            "statement": self.statement(),
        }


def judge_uncertainty(setup: Setup, request: UncertaintyRequest) -> UncertaintyVerdict:
    """The worst case over the vehicle's identified box and the pass fraction of ``request.samples`` draws,
    with the study's linear requirements judged at the worst case."""
    box = UncertaintyBox.of(setup.plant.vehicle)
    worst = worst_case(setup, box)
    rng = np.random.default_rng(request.seed)
    f = _Evaluator(setup, box)
    failures = sum(not _passes(f(rng.uniform(size=len(box.names))), setup.requirements) for _ in range(request.samples))
    reqs = []
    for limit_name, names in _LIMITS.items():
        limit = getattr(setup.requirements, limit_name)
        if limit is None:
            continue
        name = min(names, key=lambda n: worst.values[n])
        value = worst.values[name]
        where = ", ".join(f"{k} {v:.4g}" for k, v in zip(box.names, box.at(worst.at[name]), strict=True))
        reqs.append(
            Requirement(
                f"worst_case.{limit_name}",
                limit,
                value if math.isfinite(value) else None,
                value >= limit,
                f"over the identified uncertainty, at {where}"
                + ("" if value > -math.inf else ": the loop is not stable there"),
            )
        )
    bound = scenario_bound(failures, request.samples, request.confidence)
    return UncertaintyVerdict(box, worst, request.samples, failures, request.confidence, bound, tuple(reqs))


def judged_report(study: Study, report: StabilityReport | None = None) -> StabilityReport:
    """The study's report (``report``, or :meth:`Study.report`) with its ``uncertainty`` judged: the verdict
    attached and its requirements in place of the one that stands for it until then. A study without
    ``uncertainty`` gets its report unchanged."""
    rep = study.report() if report is None else report
    setup = study.setup
    if setup.uncertainty is None:
        return rep
    verdict = judge_uncertainty(setup, setup.uncertainty)
    kept = tuple(r for r in rep.requirements if r.name != "uncertainty")
    return dataclasses.replace(rep, requirements=(*kept, *verdict.requirements), uncertainty=verdict)
