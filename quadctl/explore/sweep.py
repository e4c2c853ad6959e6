"""Monte Carlo sweeps: the study's design flown on many perturbed worlds, with statistics.

Each sample ``i`` is the study with the ``sweep.vary`` fields set to the values
drawn for ``(seed, i)`` (:mod:`quadctl.distributions`). What the study means
follows: when only ``simulation.*`` fields vary, the controller is designed once
on the nominal model and flown on each sample's world (mismatch, delay, wind,
noise, initial offset); when a design field varies (``vehicle.*``,
``controller.*``, ``hover.*``) each sample is redesigned and analysed as a study
of its own.

Per sample: a *recovery* from hover plus the sample's
``simulation.initial_offset`` back to hover (what ``quadctl simulate`` flies),
and every configured step from hover (what ``quadctl report`` flies); the
linear analysis of the perturbed loop (the flown vehicle
linearised at its own hover with the nominal controller): decay rate, damping,
margins; and the study's requirements. A sample succeeds when every run ends
``ok`` and every requirement holds.

Samples are evaluated in chunks (runs batched in the compiled loop), in-process,
on a local process pool or on a Dask cluster; a chunk reduces its runs to
figures at once (no trajectory is kept), and a sample depends on (seed, index)
alone, so the JSON (outside ``executor`` and ``timing``) is byte-identical
whatever the executor, chunk size and worker count.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from quadctl.config import StudySpec, schema_defaults, set_path
from quadctl.distributions import Distribution, SweepSpec
from quadctl.errors import ConfigError
from quadctl.explore.executors import run_dask, run_local, run_process
from quadctl.explore.results import Executor, SampleResult, SweepResult
from quadctl.explore.samples import copy_json, draw_error, run_label
from quadctl.explore.uncertainty import UncertaintyBox
from quadctl.study import Study
from quadctl.validation import validate

__all__ = ["sweep", "overrides_for", "WORLD_FIELDS", "DESIGN_FIELDS", "MAX_WORKERS"]

#: Most worker processes a sweep may ask for (it starts at most one per CPU and per sample).
MAX_WORKERS = 1024


def sweep(
    study: Study,
    *,
    samples: int | None = None,
    seed: int | None = None,
    executor: Executor = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    only: Sequence[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run the study's ``sweep:`` section (``samples`` / ``seed`` override it).

    Parameters
    ----------
    study : Study
        With a ``sweep`` section.
    executor : {"local", "process", "dask"}
        In-process batches, a local process pool, or a Dask cluster (``scheduler`` address, or a
        ``LocalCluster`` of ``workers`` processes when None).
    chunk_size : int, optional
        Samples per chunk (default: 64 in-process, else spread over the workers, at most 64).
    only : sequence of int, optional
        Evaluate just these sample indices (each exactly as in the full sweep).
    progress : callable, optional
        ``progress(done, total)`` after each chunk.

    Raises
    ------
    ConfigError
        For a missing or bad sweep section, naming the field.
    """
    if study.spec.sweep is None:
        raise ConfigError("sweep", "the study has no sweep section (sweep: {samples, seed, vary})")
    spec = study.spec.sweep
    if samples is not None:
        if not 1 <= samples <= 1_000_000:
            raise ConfigError("--samples", "must be in [1, 1000000]", samples)
        spec = spec.model_copy(update={"samples": samples})
    if seed is not None:
        if seed < 0:
            raise ConfigError("--seed", "must be >= 0", seed)
        spec = spec.model_copy(update={"seed": seed})
    if not spec.vary:
        raise ConfigError("sweep.vary", "needs at least one field to vary (path: {normal|uniform|choice|grid: ...})")
    spec = _identified_vehicles(study, spec)
    if executor not in ("local", "process", "dask"):
        raise ConfigError("--executor", "must be local, process or dask", executor)
    data = study.document()
    data.pop("sweep", None)
    # A sample is one vehicle's verdict: the box of an `uncertainty` section is the report's question, not each
    # sample's (a sweep over identified vehicles is `vary: {vehicle: identification}`).
    data.pop("uncertainty", None)
    payload = json.dumps({"study": data, "sweep": spec.model_dump(mode="json")}, sort_keys=True)
    indices = list(range(spec.samples)) if only is None else sorted(set(only))
    if only is not None and any(not 0 <= i < spec.samples for i in indices):
        raise ConfigError("--only", f"sample indices are 0 .. {spec.samples - 1}", list(only))
    # An invalid draw is the user's error, not a failed sample: a design draw is checked here, a world's
    # where its sample's world is built (the first invalid one ends the sweep with its ConfigError).
    _check_paths(study, spec, indices)
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise ConfigError("--workers", f"must be a whole number from 1 to {MAX_WORKERS}", workers)
    if chunk_size is not None and not 1 <= chunk_size <= 1_000_000:
        raise ConfigError("--chunk-size", "must be a whole number from 1 to 1000000", chunk_size)
    cpus = os.cpu_count() or 1
    # More processes than CPUs only compete, more than samples only idle: start at most that many.
    n_workers = max(1, min(workers or cpus, cpus, len(indices)))
    # Chunks bound the memory: a chunk records its runs whole (at most 1 kHz) before reducing them.
    size = chunk_size or (64 if executor == "local" else max(1, min(64, math.ceil(len(indices) / (4 * n_workers)))))
    chunks = [indices[a : a + size] for a in range(0, len(indices), size)]
    done = [0]

    def tick(n: int) -> None:
        done[0] += n
        if progress is not None:
            progress(done[0], len(indices))

    t0 = time.perf_counter()
    if executor == "local":
        parts = run_local(payload, chunks, tick)
    elif executor == "process":
        parts = run_process(payload, chunks, n_workers, tick)
    else:
        parts = run_dask(payload, chunks, scheduler, n_workers, tick)
    results = [r for part in parts for r in part]
    wall = time.perf_counter() - t0
    labels = ("recovery", *(run_label(s) for s in study.setup.steps))
    info: dict[str, Any] = {"kind": executor, "workers": 1 if executor == "local" else n_workers, "chunk_size": size}
    if executor == "dask":
        info["scheduler"] = scheduler or "LocalCluster"
    return SweepResult(
        study=study.spec.name,
        run_labels=labels,
        samples=tuple(sorted(results, key=lambda s: s.index)),
        min_success_rate=spec.min_success_rate,
        executor=info,
        timing={"wall_s": wall, "samples_per_s": len(results) / wall if wall > 0 else math.inf},
    )


#: What a sweep may vary. The world the design flies in (``simulation.*`` below: model mismatch,
#: computation delay, disturbances, sensor noise, initial offsets and rotor thrusts) is flown with the
#: nominal design; a design field (the vehicle designed for, the controller, the hover point) is
#: redesigned per sample. The rest is the test the design must pass (requirements, steps, the run's
#: duration, rates, integrator and bounds) or the sweep itself: varying it would change the question.
WORLD_FIELDS = (
    "simulation.mismatch",
    "simulation.delay_steps",
    "simulation.disturbances",
    "simulation.noise",
    "simulation.initial_offset",
    "simulation.initial_rotor_thrusts",
)
DESIGN_FIELDS = ("vehicle", "controller", "hover")


def _field_kind(path: str) -> str | None:
    """``world``, ``design`` or None (not a field a sweep may vary)."""
    head = path.split("[", 1)[0]
    if any(head == f or head.startswith(f + ".") for f in WORLD_FIELDS):
        return "world"
    if head.split(".", 1)[0] in DESIGN_FIELDS:
        return "design"
    return None


def _identified_vehicles(study: Study, spec: SweepSpec) -> SweepSpec:
    """``vary: {vehicle: identification}`` as the draw it means: ``simulation.mismatch`` chosen among the
    vehicle's joint bootstrap replicates (each the nominal vehicle with a replicate's inertias, yaw moment per
    thrust and motor lag), flown with the nominal design."""
    if spec.vary.get("vehicle") != "identification":
        return spec
    vehicle = study.setup.plant.vehicle
    u = vehicle.spec.uncertainty
    if u is None or not u.replicates:
        raise ConfigError(
            "sweep.vary.vehicle",
            f"identification: the vehicle {vehicle.name!r} carries no uncertainty replicates to draw "
            "(quadctl identify -o writes them)",
        )
    clash = [p for p in spec.vary if p.startswith("simulation.mismatch")]
    if clash or study.spec.simulation.mismatch is not None:
        raise ConfigError(
            "sweep.vary.vehicle",
            "identification draws the flown vehicle (as simulation.mismatch): drop the study's own mismatch "
            f"{'and ' + ', '.join(clash) if clash else ''}".strip(),
        )
    # Each replicate flown as the box flies a point of it (a parameter the fit fixed stays at its value).
    box = UncertaintyBox.of(vehicle)
    rows = np.column_stack([u.replicates[n] for n in box.names])
    mismatches = [box.mismatch(r).model_dump(mode="json", exclude_none=True) for r in rows]
    vary = {("simulation.mismatch" if p == "vehicle" else p): d for p, d in spec.vary.items()}
    vary["simulation.mismatch"] = Distribution(choice=mismatches)
    return spec.model_copy(update={"vary": vary})


def _check_paths(study: Study, spec: SweepSpec, indices: Sequence[int]) -> None:
    """Every ``sweep.vary`` path is a world or design field and, where one is a design field, every
    sample's draw is valid in the study's schema: checked before any work, naming the first invalid sample
    and field. Whether a design draw can be designed is each sample's own outcome. A world draw is
    checked where its world is built, with the vehicle it flies (``quadctl.explore.samples``): a sweep of
    the world builds each world once, in the worker that flies it.

    Raises
    ------
    ConfigError
        Under ``sweep.vary.<path>``.
    """
    for path in spec.vary:
        if _field_kind(path) is None:
            raise ConfigError(
                f"sweep.vary.{path}",
                "is not a field a sweep varies: vary the world (simulation.mismatch, delay_steps, disturbances, "
                "noise, initial_offset, initial_rotor_thrusts) or a design field (vehicle, controller, hover); "
                "requirements, steps and the run's settings are the test",
            )
    if all(_field_kind(p) == "world" for p in spec.vary):
        return
    base = study.document()
    base.pop("sweep", None)
    base.pop("uncertainty", None)
    defaults = schema_defaults()
    for i in indices:
        values = spec.values(i)
        doc = copy_json(base)
        for path, v in values.items():
            set_path(doc, path, v, where=f"sweep.vary.{path}", defaults=defaults)
        try:
            validate(StudySpec, doc)
        except ConfigError as exc:
            raise draw_error(spec, i, values, exc) from None


def overrides_for(result: SampleResult) -> list[str]:
    """``--set`` overrides that reproduce a sample as a single study (``quadctl report``)."""
    return [f"{k}={json.dumps(v)}" for k, v in result.values.items()]
