"""One sweep sample's evaluation: its world flown with the nominal design (or a redesign), through the
one analysis (:func:`quadctl.analysis.summary.loop_summary`), reduced to figures in chunks."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from functools import lru_cache
from typing import Any

import numpy as np

from quadctl.analysis.margins import ChannelMargins, worst_margin
from quadctl.analysis.requirements import check_requirements
from quadctl.analysis.setup import Setup, Step
from quadctl.analysis.summary import LoopSummary, loop_summary
from quadctl.analysis.verification import (
    RecordedRun,
    StepFigures,
    linear_tail,
    mpc_counts,
    recorded_run,
    step_reference,
)
from quadctl.config import SimulationSpec, StudySpec, set_path
from quadctl.controllers.mpc import MPC
from quadctl.distributions import SweepSpec
from quadctl.errors import ConfigError, QuadctlError
from quadctl.explore.results import LinearFigures, RunFigures, RunOutcome, SampleResult
from quadctl.metrics import limit_fraction
from quadctl.plant import Quadrotor
from quadctl.sim import simulate, simulate_batch, simulate_batch_figures
from quadctl.sim.loop import Recordings, last_sample_time
from quadctl.sim.options import flown_plant
from quadctl.sim.result import BatchFigures, BatchResult, SimResult, tilt_angle
from quadctl.study import Study, load_study
from quadctl.validation import validate

__all__ = [
    "evaluate_chunk",
    "evaluate_chunks",
    "evaluate_overlapped",
    "SWEEP_GRID",
    "copy_json",
    "draw_error",
    "run_label",
]

_DESIGN_PREFIXES = ("vehicle", "controller", "hover")
# Frequencies bracketing each sample's crossings (refined to round-off after): 2 % steps over 7 decades.
SWEEP_GRID = 800


def run_label(step: Step | None) -> str:
    if step is None:
        return "recovery"
    if step.size_deg is not None:
        return f"{step.axis} {step.size_deg:g} deg"
    return f"{step.axis} {step.value:g} {'rad' if step.axis == 'yaw' else 'm'}"


def _run_figures(fig: StepFigures | None) -> RunFigures:
    if fig is None:
        return RunFigures()
    m = fig.metrics
    return RunFigures(
        settling_time=m.settling_time,
        overshoot=m.overshoot,
        final_error=m.steady_state_error,
        peak_tilt_deg=fig.peak_tilt_deg,
        peak_thrust=fig.peak_thrust,
        saturation=fig.saturation,
    )


def _recovery_figures(
    final_position: np.ndarray, target: np.ndarray, peak_tilt: float, peak_thrust: float, saturation: float
) -> RunFigures:
    """Figures of a recovery run: its final distance to ``target`` [m], its peak tilt (given in rad), peak
    thrust [N] and time at a thrust limit, however they were measured (recorded or reduced in flight)."""
    return RunFigures(
        final_error=float(np.linalg.norm(final_position - target)),
        peak_tilt_deg=float(np.degrees(peak_tilt)),
        peak_thrust=float(peak_thrust),
        saturation=float(saturation),
    )


def _recovery_run(run: SimResult, target: np.ndarray) -> RunFigures:
    """Figures of a recovery run flown alone, from its recording."""
    return _recovery_figures(
        run.x[-1, 0:3],
        target,
        float(tilt_angle(run.quat).max()),
        float(run.thrust.max()),
        limit_fraction(run.thrust, run.thrust_min, run.thrust_max),
    )


def _linear_figures(v: str, rate: float, damping: float | None, margins: Sequence[ChannelMargins]) -> LinearFigures:
    return LinearFigures(
        verdict=v,
        decay_rate_1_s=rate,
        min_damping=damping,
        phase_margin_deg=worst_margin(margins, "phase_margin_deg"),
        gain_margin_db=worst_margin(margins, "gain_margin_db"),
        delay_margin_s=worst_margin(margins, "delay_margin_s"),
        disk_margin=worst_margin(margins, "disk_margin"),
    )


@lru_cache(maxsize=4)
def _nominal(payload: str) -> tuple[Study, SweepSpec]:
    """The nominal study of a payload, resolved once per process (a worker evaluates many chunks)."""
    data = json.loads(payload)
    study = load_study(data["study"])
    study.setup  # noqa: B018 - design once, here
    return study, validate(SweepSpec, data["sweep"], prefix=("sweep",))


def evaluate_chunk(
    payload: str, indices: Sequence[int], recordings: Recordings | None = None, *, overlap: bool = True
) -> list[SampleResult]:
    """Evaluate the samples ``indices`` of a sweep (``payload``: see :func:`sweep`). Top-level and pure
    in its arguments, so a process pool or a Dask worker can run it. ``recordings``: buffers the
    chunk's batch runs record into (reused by a caller that evaluates many chunks; the results do not
    depend on them). ``overlap``: fly the chunk in a thread while this one analyses it
    (:func:`evaluate_overlapped` of this one chunk: a process that has a core to spare; the pool's
    workers have none)."""
    recordings = Recordings() if recordings is None else recordings
    if overlap:
        return [r for part in evaluate_overlapped(payload, [indices], recordings) for r in part]
    study, spec = _nominal(payload)
    base = study.document()
    if _redesigns(spec):
        return [_redesigned(study, base, spec, i) for i in indices]
    return _world_only(study, base, spec, list(indices), recordings)


def _redesigns(spec: SweepSpec) -> bool:
    """Does the sweep vary a design field (the vehicle designed for, the controller, the hover point)?"""
    return any(p.split(".")[0].split("[")[0] in _DESIGN_PREFIXES for p in spec.vary)


def evaluate_chunks(payload: str, chunks: Sequence[Sequence[int]], overlap: bool = False) -> list[SampleResult]:
    """:func:`evaluate_chunk` of each of ``chunks`` in turn, their batch runs recording into the same
    buffers: the unit of work a pool or cluster worker is given (a chunk each would give every chunk
    fresh buffers). Its chunks fly in this thread (``overlap``: see :func:`evaluate_chunk`)."""
    recordings = Recordings()
    return [r for c in chunks for r in evaluate_chunk(payload, c, recordings, overlap=overlap)]


def copy_json(data: Any) -> Any:
    """A copy of a JSON document (a ``model_dump(mode="json")``): its dicts and lists copied, its scalars
    (immutable) shared. ``copy.deepcopy`` does the same with a memo and per-object dispatch, at several
    times the cost, twice per sample."""
    if isinstance(data, dict):
        return {k: copy_json(v) for k, v in data.items()}
    if isinstance(data, list):
        return [copy_json(v) for v in data]
    return data


def _redesigned(study: Study, base: dict[str, Any], spec: SweepSpec, index: int) -> SampleResult:
    values = spec.values(index)
    data = copy_json(base)
    try:
        for path, v in values.items():
            set_path(data, path, v, where=f"sweep.vary.{path}")
        sample = Study(validate(StudySpec, data), study.path)
        rep = sample.report()
    except QuadctlError as exc:
        return SampleResult(index, values, False, "invalid", str(exc), (), LinearFigures())
    recovery = sample.simulate()
    runs = (
        _recovery_run(recovery, np.array(rep.study["hover"]["position"])),
        *tuple(_run_figures(s.nonlinear) for s in rep.steps),
    )
    failed = [r.name for r in rep.requirements if not r.passed]
    bad_step = next((s for s in rep.steps if s.status != "ok"), None)
    status = recovery.status if recovery.status != "ok" else ("ok" if bad_step is None else bad_step.status)
    bad_message = recovery.message if recovery.status != "ok" else (bad_step.message if bad_step else "")
    reason = "; ".join(failed) if failed else ("" if status == "ok" else bad_message)
    damping = min((m.damping for m in rep.modes), default=None)
    linear = _linear_figures(rep.verdict, rep.decay_rate_1_s, damping, rep.margins)
    return SampleResult(index, values, not failed and status == "ok", status, reason, runs, linear)


@dataclasses.dataclass(frozen=True, eq=False)
class _World:
    """A sample's world: its simulation options and the vehicle it flies."""

    spec: SimulationSpec
    plant: Quadrotor


@dataclasses.dataclass(frozen=True, eq=False)
class _Flown:
    """One flown run of a sample, reduced as it flies: how it ended, and its recovery figures or (a step)
    its :class:`~quadctl.analysis.verification.RecordedRun`, which needs the sample's analysis to be
    measured."""

    status: str
    message: str
    counts: dict[str, Any] | None
    recovery: RunFigures | None = None
    recorded: RecordedRun | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class _Chunk:
    """A chunk's samples ready to fly and analyse: their drawn values and each one's world."""

    indices: list[int]
    drawn: dict[int, dict[str, Any]]
    worlds: dict[int, _World]


def _chunk(setup: Setup, base: dict[str, Any], spec: SweepSpec, indices: Sequence[int]) -> _Chunk:
    drawn = {i: spec.values(i) for i in indices}
    return _Chunk(list(indices), drawn, _sample_worlds(setup, base, spec, drawn))


def _steps(setup: Setup) -> list[Step | None]:
    """A sample's runs: the recovery (None), then the study's steps."""
    return [None, *setup.steps]


def _world_only(
    study: Study, base: dict[str, Any], spec: SweepSpec, indices: list[int], recordings: Recordings
) -> list[SampleResult]:
    """The samples ``indices`` flown with the nominal design, after their analysis, in this thread (a law
    flown in Python, the MPC, one sample at a time)."""
    setup: Setup = study.setup
    chunk = _chunk(setup, base, spec, indices)
    steps = _steps(setup)
    one_at_a_time = isinstance(setup.design.controller, MPC)
    summaries = _summaries(setup, chunk.worlds)
    flown = _fly_worlds(setup, chunk.worlds, steps, recordings, one_at_a_time=one_at_a_time)
    return _chunk_results(setup, chunk, summaries, flown)


def evaluate_overlapped(
    payload: str, chunks: Sequence[Sequence[int]], recordings: Recordings | None = None
) -> Iterator[list[SampleResult]]:
    """:func:`evaluate_chunk` of each of ``chunks`` in turn (the same results), the flights a chunk ahead:
    while this thread analyses a chunk and then measures its runs, the next chunk's compiled flights fly
    in a second thread, so neither waits at each chunk's end for the other. The flights share one set of
    recording buffers: they fly one after another, and each batch is reduced where it flew
    (:func:`_steps_reduced`), so nothing this thread reads points into them. Laws flown in Python (the
    MPC) and redesigned samples go one chunk at a time, flown after their analysis. ``recordings``: the
    buffers (fresh by default)."""
    study, spec = _nominal(payload)
    setup: Setup = study.setup
    recordings = Recordings() if recordings is None else recordings
    if _redesigns(spec) or isinstance(setup.design.controller, MPC):
        for c in chunks:
            yield evaluate_chunk(payload, c, recordings, overlap=False)
        return
    base = study.document()
    steps = _steps(setup)
    with ThreadPoolExecutor(max_workers=1) as pool:

        def fly(k: int) -> tuple[_Chunk, Future[dict[tuple[int, int], _Flown]]]:
            chunk = _chunk(setup, base, spec, chunks[k])
            return chunk, pool.submit(_fly_worlds, setup, chunk.worlds, steps, recordings, one_at_a_time=False)

        ahead = fly(0) if chunks else None
        for k in range(len(chunks)):
            assert ahead is not None
            chunk, flying = ahead
            # Queued behind this chunk's flights.
            ahead = fly(k + 1) if k + 1 < len(chunks) else None
            summaries = _summaries(setup, chunk.worlds)
            yield _chunk_results(setup, chunk, summaries, flying.result())


def _chunk_results(
    setup: Setup, chunk: _Chunk, summaries: dict[int, _Analysis | str], flown: dict[tuple[int, int], _Flown]
) -> list[SampleResult]:
    """Each sample's result from its analysis and its flown runs (or why it cannot be analysed), in index
    order."""
    steps = _steps(setup)
    out = []
    for i in chunk.indices:
        summary = summaries[i]
        if isinstance(summary, str):
            out.append(SampleResult(i, chunk.drawn[i], False, "invalid", summary, (), LinearFigures()))
        else:
            runs = [flown[(i, k)] for k in range(len(steps))]
            out.append(_sample_result(setup, i, chunk.drawn[i], summary, runs, steps))
    return out


def _sample_worlds(
    setup: Setup, base: dict[str, Any], spec: SweepSpec, drawn: dict[int, dict[str, Any]]
) -> dict[int, _World]:
    """Each sample's world: its drawn values set into the study's ``simulation``, validated, and the
    vehicle it flies (one it can hover in).

    Raises
    ------
    ConfigError
        For the first sample whose draw is not a world (:func:`draw_error`): the user's error, not a
        failed sample. This is the sweep's check of every world draw, made where the world is built.
    """
    worlds: dict[int, _World] = {}
    for i, values in drawn.items():
        doc = {"simulation": copy_json(base["simulation"])}
        for path, v in values.items():
            set_path(doc, path, v, where=f"sweep.vary.{path}")
        try:
            sim_spec = validate(SimulationSpec, doc["simulation"], prefix=("simulation",))
            worlds[i] = _World(sim_spec, flown_plant(setup.plant, sim_spec.mismatch))
        except ConfigError as exc:
            raise draw_error(spec, i, values, exc) from None
    return worlds


def draw_error(spec: SweepSpec, index: int, values: dict[str, Any], exc: ConfigError) -> ConfigError:
    """Sample ``index``'s draw ``values`` refused with ``exc``, as the sweep reports it: under
    ``sweep.vary.<path>`` of the field it drew, naming the sample and its value (and, for a normal, how to
    bound it), or that the path names no study field."""
    path = next((p for p in values if exc.path.startswith(p.split("[", 1)[0])), next(iter(values)))
    if exc.kind in ("unknown", "missing"):
        return ConfigError(f"sweep.vary.{path}", f"names no study field ({exc})")
    dist = spec.vary[path]
    bounded = not isinstance(dist, str) and dist.normal is not None
    hint = "; bound the distribution (normal: {mean, std, low, high})" if bounded else ""
    return ConfigError(
        f"sweep.vary.{path}", f"sample {index} draws {values[path]!r}, which is not valid there ({exc}){hint}"
    )


@dataclasses.dataclass(frozen=True, eq=False)
class _Analysis:
    """A sample's one analysis: its loop's summary, the rest point under its world's bias (12,), and each
    step's linear tail after a run that flies to its end at ``end`` [s] (None: an unstable loop)."""

    summary: LoopSummary
    rest: np.ndarray
    end: float
    tails: tuple[np.ndarray | None, ...]

    def tail(self, setup: Setup, k: int, end: float) -> np.ndarray | None:
        """Step ``k``'s tail after a run that ended at ``end`` [s]: the one computed ahead for a run flown
        to its end, or (a run that ended early) computed now."""
        if end == self.end:
            return self.tails[k]
        return _tail(setup, self.summary, setup.steps[k], end)


def _tail(setup: Setup, summary: LoopSummary, step: Step, end: float) -> np.ndarray | None:
    if not summary.stable:
        return None
    return linear_tail(summary.loop, step.index, step_reference(setup, step)[2], end)


def _summaries(setup: Setup, worlds: dict[int, _World]) -> dict[int, _Analysis | str]:
    """The one analysis of the law on each world (as `quadctl report` judges it), or why it cannot be
    analysed; with each step's tail after a full run, while the runs fly (:func:`_world_only`)."""
    out: dict[int, _Analysis | str] = {}
    for i, w in worlds.items():
        try:
            summary = loop_summary(
                setup,
                w.plant,
                delay_steps=w.spec.delay_steps,
                physics_rate_hz=w.spec.physics_rate_hz,
                grid_points=SWEEP_GRID,
                cascade=setup.requirements.cascade is not None,
            )
            rest = summary.rest_point(setup, w.plant, w.spec.disturbances)
        except QuadctlError as exc:
            out[i] = str(exc)
            continue
        end = last_sample_time(setup.duration, w.spec.options())
        out[i] = _Analysis(summary, rest, end, tuple(_tail(setup, summary, s, end) for s in setup.steps))
    return out


def _fly_worlds(
    setup: Setup, worlds: dict[int, _World], steps: list[Step | None], recordings: Recordings, *, one_at_a_time: bool
) -> dict[tuple[int, int], _Flown]:
    """Every run of every world, ``(sample, run)`` to its :class:`_Flown`: batched per group of samples that
    share their simulation options, or (``one_at_a_time``: a law with per-run solver state, the MPC) each
    sample alone with the noise stream its batch run would have had, its fallbacks counted per run."""
    eq = setup.equilibrium
    flown: dict[tuple[int, int], _Flown] = {}
    groups: dict[str, list[int]] = {}
    for i, w in worlds.items():
        groups.setdefault(w.spec.options().model_dump_json(), []).append(i)
    for members in groups.values():
        world = [worlds[i] for i in members]
        options = world[0].spec.options()
        offsets = np.stack([w.spec.initial_offset.vector() for w in world])
        for k, step in enumerate(steps):
            starts = eq.x + offsets if step is None else np.tile(eq.x, (len(world), 1))
            pos, yaw = (np.array(eq.position, dtype=float), eq.yaw) if step is None else step_reference(setup, step)[:2]
            if one_at_a_time:
                for i, w, x0 in zip(members, world, starts, strict=True):
                    opts = options.model_copy(update={"run_index": i})
                    sim = simulate(
                        w.plant, setup.design.with_reference(pos, yaw), x0, setup.duration, opts, reference=pos
                    )
                    flown[(i, k)] = _reduced(setup, step, pos, sim)
                continue
            law, vehicles = setup.design.with_reference(pos, yaw), [w.plant.vehicle for w in world]
            if step is None:
                # A recovery is judged by its figures alone: nothing of it is recorded.
                figures = simulate_batch_figures(
                    setup.plant, law, starts, setup.duration, options, vehicles=vehicles, reference=pos,
                    run_indices=members,
                )  # fmt: skip
                flown.update(_recoveries(figures, pos, members))
                continue
            batch = simulate_batch(
                setup.plant, law, starts, setup.duration, options, vehicles=vehicles, reference=pos,
                run_indices=members, recordings=recordings,
            )  # fmt: skip
            flown.update(_steps_reduced(setup, step, batch, members, k))
    return flown


def _reduced(setup: Setup, step: Step | None, pos: np.ndarray, sim: SimResult) -> _Flown:
    """One run flown alone reduced to a :class:`_Flown` (``pos``: the position it flew to [m])."""
    end = (sim.status, sim.message, mpc_counts(sim.controller_info))
    if step is None:
        return _Flown(*end, recovery=_recovery_run(sim, pos))
    return _Flown(*end, recorded=recorded_run(sim, step.index, float(setup.equilibrium.x[step.index])))


def _recoveries(figures: BatchFigures, pos: np.ndarray, members: list[int]) -> dict[tuple[int, int], _Flown]:
    """Each recovery run ``j`` of a batch (sample ``members[j]``, run 0) as a :class:`_Flown`: its figures,
    reduced as it flew (``pos``: where it flew to [m])."""
    out = {}
    for j, i in enumerate(members):
        # A batch's runs carry no controller info (BatchResult.run gives each an empty one).
        fig = _recovery_figures(
            figures.final_position[j], pos, figures.peak_tilt[j], figures.peak_thrust[j], figures.limit_fraction[j]
        )
        out[(i, 0)] = _Flown(figures.status[j], figures.message[j], None, recovery=fig)
    return out


def _steps_reduced(
    setup: Setup, step: Step, batch: BatchResult, members: list[int], k: int
) -> dict[tuple[int, int], _Flown]:
    """Each run ``j`` of a step's ``batch`` (sample ``members[j]``, run ``k``) reduced to a :class:`_Flown`
    from its valid samples: its axis in a compiled pass (:meth:`~quadctl.sim.result.BatchResult.axis`)
    and its figures as reduced in flight, since this runs in the flying thread, which must not wait for
    the GIL per run. The batch's buffers are the next batch's."""
    f = batch.figures
    ys = batch.axis(step.index, float(setup.equilibrium.x[step.index]))
    out = {}
    for j, i in enumerate(members):
        n = int(batch.n_valid[j])
        tilt = float(np.degrees(f.peak_tilt[j]))
        run = RecordedRun(batch.t[:n], ys[j, :n], tilt, float(f.peak_thrust[j]), float(f.limit_fraction[j]))
        out[(i, k)] = _Flown(batch.status[j], batch.message[j], None, recorded=run)
    return out


def _sample_result(
    setup: Setup, i: int, values: dict[str, Any], analysis: _Analysis, flown: list[_Flown], steps: list[Step | None]
) -> SampleResult:
    """Sample ``i``'s result: its runs measured against its loop (rest point, tail), its requirements."""
    loop, rest = analysis.summary, analysis.rest
    outcomes, runs = [], []
    for k, (step, run) in enumerate(zip(steps, flown, strict=True)):
        fig = None
        if run.recorded is not None and step is not None:
            size = step_reference(setup, step)[2]
            rec = run.recorded
            tail = analysis.tail(setup, k - 1, float(rec.t[-1]))
            fig = rec.figures(size, size + float(rest[step.index]), tail) if len(rec.t) >= 2 else None
        outcomes.append(RunOutcome("recovery" if step is None else step.axis, run.status, fig, run.counts))
        runs.append(run.recovery if run.recovery is not None else _run_figures(fig))
    v, rate, damping, margins = loop.verdict, loop.decay_rate_1_s, loop.min_damping, loop.margins
    judged = loop.judged_margins
    reqs = check_requirements(setup.requirements, damping, judged, outcomes[1:], v, loop.cascade, outcomes[0])
    failed = [r.name for r in reqs if not r.passed]
    bad = next((k for k, o in enumerate(outcomes) if o.status != "ok"), None)
    if v != "stable" and "closed loop" not in " ".join(failed):
        failed.append(f"closed loop {v}")
    status = "ok" if bad is None else outcomes[bad].status
    reason = "; ".join(failed) if failed else ("" if bad is None else flown[bad].message)
    success = not failed and bad is None
    return SampleResult(i, values, success, status, reason, tuple(runs), _linear_figures(v, rate, damping, margins))


# -- executors -----------------------------------------------------------------------------------------------
