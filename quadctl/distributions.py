"""The ``sweep:`` section of a study: which fields vary, by which distribution, how many samples.

```yaml
sweep:
  samples: 1000
  seed: 7
  min_success_rate: 0.95
  vary:
    simulation.mismatch.mass_scale: {normal: {mean: 1.0, std: 0.1}}
    simulation.initial_offset.attitude_deg[0]: {uniform: {low: -30, high: 30}}
    simulation.delay_steps: {choice: [0, 1, 2]}
```

``vehicle: identification`` draws the vehicle from its ``uncertainty`` block (``quadctl identify -o`` writes it):
each sample one of the bootstrap's joint replicates, flown as ``simulation.mismatch`` with the nominal design
(:func:`quadctl.explore.sweep.sweep` expands it, since it reads the vehicle).

Sample ``i`` draws its values from ``numpy.random.default_rng([seed, i])``, one
field after the other in the order of ``vary``, so a sample's values depend on
(seed, i) alone: not on the executor, the chunking or the number of workers.
A ``normal`` is truncated to ``[low, high]`` by redrawing (``low`` defaults to 0
for fields that must be positive: scales, mass, time constants, delays); a
``grid`` enumerates its points across the samples (with several grids, their
Cartesian product).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from quadctl.errors import ConfigError
from quadctl.validation import StrictModel

__all__ = ["Normal", "Uniform", "Grid", "Distribution", "SweepSpec", "MAX_SAMPLES", "positive_field"]

#: Largest sweep the schema admits.
MAX_SAMPLES = 1_000_000


class Normal(StrictModel):
    """Normal distribution, optionally truncated to ``[low, high]`` (by redrawing)."""

    mean: float
    std: float = Field(ge=0)
    low: float | None = None
    high: float | None = None

    @model_validator(mode="after")
    def _ordered(self) -> Normal:
        if self.low is not None and self.high is not None and not self.low < self.high:
            raise ValueError(f"low must be < high, got low = {self.low}, high = {self.high}")
        return self


class Uniform(StrictModel):
    """Uniform distribution on ``[low, high]``."""

    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Uniform:
        if self.low > self.high:
            raise ValueError(f"low must be <= high, got low = {self.low}, high = {self.high}")
        return self


class Grid(StrictModel):
    """``n`` evenly spaced points from ``low`` to ``high`` (inclusive), enumerated across the samples."""

    low: float
    high: float
    n: int = Field(ge=1, le=100_000)

    @model_validator(mode="after")
    def _ordered(self) -> Grid:
        if self.low > self.high:
            raise ValueError(f"low must be <= high, got low = {self.low}, high = {self.high}")
        return self

    def points(self) -> np.ndarray:
        return np.linspace(self.low, self.high, self.n)


class Distribution(StrictModel):
    """Exactly one of ``normal``, ``uniform``, ``choice`` or ``grid``."""

    normal: Normal | None = None
    uniform: Uniform | None = None
    choice: list[Any] | None = Field(default=None, min_length=1)
    grid: Grid | None = None

    @model_validator(mode="after")
    def _one(self) -> Distribution:
        given = [k for k in ("normal", "uniform", "choice", "grid") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of normal, uniform, choice, grid (got {', '.join(given) or 'none'})")
        return self

    @property
    def spread(self) -> float:
        """Zero when every sample gets the same value."""
        if self.normal is not None:
            return self.normal.std
        if self.uniform is not None:
            return self.uniform.high - self.uniform.low
        if self.grid is not None:
            return self.grid.high - self.grid.low if self.grid.n > 1 else 0.0
        return 0.0 if self.choice is not None and len(set(map(repr, self.choice))) == 1 else 1.0

    def draw(self, rng: np.random.Generator, path: str, grid_index: int) -> Any:
        """One value for the field ``path`` (``grid_index``: this sample's point of a grid)."""
        if self.normal is not None:
            n = self.normal
            low = n.low if n.low is not None else (0.0 if positive_field(path) else -math.inf)
            high = n.high if n.high is not None else math.inf
            if n.std == 0:
                if not low <= n.mean <= high:
                    raise ConfigError(
                        f"{path}.normal", f"std 0 puts every draw at {n.mean:g}, outside [{low:g}, {high:g}]"
                    )
                return float(n.mean)
            # The probability inside the bounds: a truncation that keeps (almost) nothing is a mistake
            # in the study, not a constant (redrawing would never land, and clamping hides it).
            a, b = (low - n.mean) / n.std, (high - n.mean) / n.std
            inside = 0.5 * (math.erfc(-b / math.sqrt(2)) - math.erfc(-a / math.sqrt(2)))
            if not inside >= 1e-6:
                raise ConfigError(
                    f"{path}.normal",
                    f"normal(mean {n.mean:g}, std {n.std:g}) has probability {inside:.2g} inside [{low:g}, {high:g}]: "
                    "move the bounds or the mean",
                )
            for _ in range(1000):
                v = float(n.mean + n.std * rng.standard_normal())
                if low < v < high:
                    return v
            # A thin slice of the distribution: draw it by the inverse CDF (same law, no redraws).
            from scipy.special import ndtr, ndtri

            return float(n.mean + n.std * ndtri(rng.uniform(ndtr(a), ndtr(b))))
        if self.uniform is not None:
            return float(rng.uniform(self.uniform.low, self.uniform.high))
        if self.choice is not None:
            return self.choice[int(rng.integers(len(self.choice)))]
        if self.grid is None:  # pragma: no cover - the validator admits nothing else
            raise ValueError("empty distribution")
        return float(self.grid.points()[grid_index % self.grid.n])


def positive_field(path: str) -> bool:
    """Fields whose physics demands a positive value: a truncated normal stays above 0 there."""
    leaf = path.split(".")[-1].split("[")[0]
    return leaf.endswith("_scale") or leaf in {"mass", "motor_time_constant", "delay_steps", "k_thrust", "k_moment"}


class SweepSpec(StrictModel):
    """The ``sweep:`` section."""

    samples: int = Field(default=100, ge=1, le=MAX_SAMPLES)
    seed: int = Field(default=0, ge=0)
    min_success_rate: float | None = Field(default=None, ge=0, le=1)
    vary: dict[str, Distribution | Literal["identification"]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _identification_is_the_vehicle(self) -> SweepSpec:
        for path, dist in self.vary.items():
            if dist == "identification" and path != "vehicle":
                raise ValueError(f"vary.{path}: 'identification' draws a vehicle: vary: {{vehicle: identification}}")
        return self

    def values(self, index: int) -> dict[str, Any]:
        """The values of sample ``index`` (deterministic in (seed, index))."""
        rng = np.random.default_rng([self.seed, index])
        out: dict[str, Any] = {}
        stride = 1
        for path, dist in self.vary.items():
            if isinstance(dist, str):
                raise ConfigError(
                    f"sweep.vary.{path}", "the identified vehicle is drawn by quadctl.explore.sweep (it reads it)"
                )
            grid_index = 0
            if dist.grid is not None:
                grid_index = (index // stride) % dist.grid.n
                stride *= dist.grid.n
            out[path] = dist.draw(rng, path, grid_index)
        return out
