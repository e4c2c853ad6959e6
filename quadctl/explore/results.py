"""Results of a sweep: per-sample records, the sweep's statistics (Wilson interval), JSON and CSV."""

from __future__ import annotations

import csv
import dataclasses
import html
import io
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np

from quadctl.analysis.stability import json_safe
from quadctl.analysis.verification import StepFigures
from quadctl.files import write_text_atomic

__all__ = ["SampleResult", "SweepResult", "RunOutcome", "RunFigures", "LinearFigures", "wilson", "METRICS", "Executor"]

Executor = Literal["local", "process", "dask"]
# Wilson score interval at 95 % (Wilson 1927): z = Phi^-1(0.975).
_Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, ``(low, high)``."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclasses.dataclass(frozen=True)
class RunOutcome:
    """One flown run of a sample, as the requirements read it."""

    axis: str
    status: str
    nonlinear: StepFigures | None
    mpc: dict[str, Any] | None


@dataclasses.dataclass(frozen=True)
class RunFigures:
    """One flown run's figures (a step's, or a recovery's): None where undefined (a recovery has no
    settling time; a step that never settled has none either).

    Attributes
    ----------
    settling_time : float or None
        [s].
    overshoot : float or None
        [%] of the step.
    final_error : float or None
        Steady-state error of a step [m or rad]; a recovery's final distance to hover [m].
    peak_tilt_deg : float or None
        [deg].
    peak_thrust : float or None
        [N].
    saturation : float or None
        Fraction of the run's rotor samples at a limit.
    """

    settling_time: float | None = None
    overshoot: float | None = None
    final_error: float | None = None
    peak_tilt_deg: float | None = None
    peak_thrust: float | None = None
    saturation: float | None = None

    def to_dict(self) -> dict[str, float | None]:
        return dataclasses.asdict(self)


#: Per-run figures summarised by the sweep (the step's, or a recovery's): :class:`RunFigures`' fields.
METRICS = tuple(f.name for f in dataclasses.fields(RunFigures))


@dataclasses.dataclass(frozen=True)
class LinearFigures:
    """The one analysis's figures of a sample's loop, worst channel (all None for a sample that made no
    vehicle).

    Attributes
    ----------
    verdict : str or None
        ``stable``, ``marginal`` or ``unstable``, as ``quadctl report`` judges the loop.
    decay_rate_1_s : float or None
        [1/s]; negative when unstable.
    min_damping : float or None
        Smallest damping ratio of the closed-loop modes.
    phase_margin_deg, gain_margin_db, delay_margin_s, disk_margin : float or None
        The worst channel's (the gain margin: the side nearest 0 dB, sign kept).
    """

    verdict: str | None = None
    decay_rate_1_s: float | None = None
    min_damping: float | None = None
    phase_margin_deg: float | None = None
    gain_margin_db: float | None = None
    delay_margin_s: float | None = None
    disk_margin: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class SampleResult:
    """One sample: its values, how its runs ended, its figures and its loop's margins.

    Attributes
    ----------
    index : int
    values : dict
        The varied fields and their values.
    success : bool
        Every run ended ok and every requirement held.
    status : str
        ``ok``, the first run status that was not, or ``invalid`` (the values make no vehicle).
    reason : str
        Why it failed ("" on success).
    runs : tuple of RunFigures
        Per run: the recovery first, then each step (empty when the sample made no vehicle).
    linear : LinearFigures
        The perturbed loop's figures (worst channel).
    """

    index: int
    values: dict[str, Any]
    success: bool
    status: str
    reason: str
    runs: tuple[RunFigures, ...]
    linear: LinearFigures

    def to_dict(self) -> dict[str, Any]:
        """The sample as JSON (``quadctl sweep --only N --format json``)."""
        return json_safe(
            {"index": self.index, "values": self.values, "success": self.success, "status": self.status,
             "reason": self.reason, "runs": [r.to_dict() for r in self.runs], "linear": self.linear.to_dict()}
        )  # fmt: skip


@dataclasses.dataclass(frozen=True, eq=False)
class SweepResult:
    """A finished sweep: the summary (``to_dict``) and every sample (``to_csv``)."""

    study: str
    run_labels: tuple[str, ...]
    samples: tuple[SampleResult, ...]
    min_success_rate: float | None
    executor: dict[str, Any]
    timing: dict[str, float]

    @property
    def n_samples(self) -> int:
        return len(self.samples)

    @property
    def successes(self) -> int:
        return sum(s.success for s in self.samples)

    def __repr__(self) -> str:
        lo, hi = self.success_rate_ci
        return (
            f"<SweepResult {self.study!r}: {'PASS' if self.passed else 'FAIL'}, {self.n_samples} samples, success "
            f"{100 * self.success_rate:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %)>"
        )

    def _repr_html_(self) -> str:
        failed = [s for s in self.samples if not s.success][:10]
        rows = "".join(
            f"<tr><td>{s.index}</td><td>{html.escape(s.status)}</td><td>{html.escape(s.reason)}</td></tr>"
            for s in failed
        )
        table = f"<table><tr><th>failed sample</th><th>status</th><th>reason</th></tr>{rows}</table>" if rows else ""
        return f"<p><b>{html.escape(repr(self).strip('<>'))}</b></p>{table}"

    @property
    def success_rate(self) -> float:
        return self.successes / self.n_samples if self.samples else 0.0

    @property
    def success_rate_ci(self) -> tuple[float, float]:
        return wilson(self.successes, self.n_samples)

    @property
    def passed(self) -> bool:
        """The success rate's lower 95 % bound meets ``sweep.min_success_rate`` (or none is set)."""
        return self.min_success_rate is None or self.success_rate_ci[0] >= self.min_success_rate

    @property
    def exit_code(self) -> int:
        return 0 if self.passed else 1

    def percentiles(self) -> dict[str, dict[str, dict[str, float | None]]]:
        """Per run label and metric: p5, p50, p95 and max over the samples where it is defined."""
        out: dict[str, dict[str, dict[str, float | None]]] = {}
        for k, label in enumerate(self.run_labels):
            out[label] = {}
            for m in METRICS:
                vals = np.array(
                    [v for s in self.samples if k < len(s.runs) and (v := getattr(s.runs[k], m)) is not None],
                    dtype=float,
                )
                if m == "final_error":
                    vals = np.abs(vals)
                if vals.size == 0:
                    out[label][m] = {"p5": None, "p50": None, "p95": None, "max": None, "n": 0}
                    continue
                p5, p50, p95 = np.percentile(vals, [5, 50, 95])
                out[label][m] = {"p5": p5, "p50": p50, "p95": p95, "max": float(vals.max()), "n": int(vals.size)}
        return out

    def worst_margins(self) -> dict[str, Any]:
        """The worst linear figure over the samples, with the sample it came from."""
        out: dict[str, Any] = {}
        for key in ("decay_rate_1_s", "min_damping", "phase_margin_deg", "gain_margin_db", "delay_margin_s",
                    "disk_margin"):  # fmt: skip
            cand = [(float(v), s.index) for s in self.samples if (v := getattr(s.linear, key)) is not None]
            if not cand:
                out[key] = {"value": None, "index": None}
                continue
            value, index = min(cand, key=lambda c: abs(c[0]) if key == "gain_margin_db" else c[0])
            out[key] = {"value": value, "index": index}
        unstable = [s.index for s in self.samples if s.linear.verdict not in (None, "stable")]
        out["unstable_samples"] = len(unstable)
        return out

    def failures(self, limit: int = 1000) -> list[dict[str, Any]]:
        return [
            {"index": s.index, "values": s.values, "status": s.status, "reason": s.reason}
            for s in self.samples
            if not s.success
        ][:limit]

    def to_dict(self) -> dict[str, Any]:
        """The JSON summary: identical across executors outside ``executor`` and ``timing``."""
        lo, hi = self.success_rate_ci
        n_fail = self.n_samples - self.successes
        return json_safe(
            {
                "study": self.study,
                "n_samples": self.n_samples,
                "successes": self.successes,
                "success_rate": self.success_rate,
                "success_rate_ci": [lo, hi],
                "min_success_rate": self.min_success_rate,
                "passed": self.passed,
                "percentiles": self.percentiles(),
                "worst_margins": self.worst_margins(),
                "failures": self.failures(),
                "failures_listed": min(n_fail, 1000),
                "failures_total": n_fail,
                "executor": self.executor,
                "timing": self.timing,
            }
        )

    def to_csv(self, path: str | Path) -> None:
        """One row per sample: index, values, success, status, reason, per-run metrics, linear figures."""
        keys = list(self.samples[0].values) if self.samples else []
        lin = [f.name for f in dataclasses.fields(LinearFigures)]
        runs = [f"{label}:{m}" for label in self.run_labels for m in METRICS]
        fh = io.StringIO(newline="")
        w = csv.writer(fh)
        w.writerow(["index", *keys, "success", "status", "reason", *runs, *lin])
        for s in self.samples:
            cells = [
                getattr(s.runs[k], m) if k < len(s.runs) else None for k in range(len(self.run_labels)) for m in METRICS
            ]
            w.writerow(
                [s.index, *(s.values[k] for k in keys), s.success, s.status, s.reason, *cells,
                 *(getattr(s.linear, k) for k in lin)]
            )  # fmt: skip
        write_text_atomic(path, fh.getvalue(), "--csv")


# -- evaluation ----------------------------------------------------------------------------------------------
