"""One sweep sample's evaluation: its world flown with the nominal design (or a redesign), through the
one analysis (:func:`quadctl.analysis.summary.loop_summary`), reduced to figures in chunks."""

from __future__ import annotations

import json
from collections.abc import Sequence
from functools import lru_cache
from typing import Any, cast

import numpy as np

from quadctl.analysis.margins import ChannelMargins, worst_margin
from quadctl.analysis.requirements import check_requirements
from quadctl.analysis.setup import Setup, Step
from quadctl.analysis.summary import LoopSummary, loop_summary
from quadctl.analysis.verification import StepFigures, linear_tail, mpc_counts, recorded_figures, step_reference
from quadctl.config import SimulationSpec, StudySpec, set_path
from quadctl.controllers.mpc import MPC
from quadctl.distributions import SweepSpec
from quadctl.errors import QuadctlError
from quadctl.explore.results import LinearFigures, RunFigures, RunOutcome, SampleResult
from quadctl.metrics import limit_fraction
from quadctl.plant import Quadrotor
from quadctl.sim import simulate, simulate_batch
from quadctl.sim.loop import Recordings
from quadctl.sim.options import flown_plant
from quadctl.sim.result import tilt_angle
from quadctl.study import Study, load_study
from quadctl.validation import validate

__all__ = ["evaluate_chunk", "evaluate_chunks", "SWEEP_GRID", "copy_json", "run_label"]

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


def _recovery_run(run: Any, target: np.ndarray) -> RunFigures:
    """Figures of a recovery run: final distance to the target, peaks and saturation."""
    return _recovery_figures(run.x, run.quat, run.thrust, run.thrust_min, run.thrust_max, target)


def _recovery_figures(
    x: np.ndarray, quat: np.ndarray, thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray, target: np.ndarray
) -> RunFigures:
    """:func:`_recovery_run` of a run's recordings (states (k, 12), quaternions (k, 4), thrusts (k, n))."""
    return RunFigures(
        final_error=float(np.linalg.norm(x[-1, 0:3] - target)),
        peak_tilt_deg=float(np.degrees(float(tilt_angle(quat).max()))),
        peak_thrust=float(thrust.max()),
        saturation=limit_fraction(thrust, fmin, fmax),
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


def evaluate_chunk(payload: str, indices: Sequence[int], recordings: Recordings | None = None) -> list[SampleResult]:
    """Evaluate the samples ``indices`` of a sweep (``payload``: see :func:`sweep`). Top-level and pure
    in its arguments, so a process pool or a Dask worker can run it. ``recordings``: buffers the
    chunk's batch runs record into (reused by a caller that evaluates many chunks; the results do not
    depend on them)."""
    study, spec = _nominal(payload)
    base = study.document()
    redesign = any(p.split(".")[0].split("[")[0] in _DESIGN_PREFIXES for p in spec.vary)
    if redesign:
        return [_redesigned(study, base, spec, i) for i in indices]
    return _world_only(study, base, spec, list(indices), Recordings() if recordings is None else recordings)


def evaluate_chunks(payload: str, chunks: Sequence[Sequence[int]]) -> list[SampleResult]:
    """:func:`evaluate_chunk` of each of ``chunks`` in turn, their batch runs recording into the same
    buffers: the unit of work a pool or cluster worker is given (a chunk each would give every chunk
    fresh buffers)."""
    recordings = Recordings()
    return [r for c in chunks for r in evaluate_chunk(payload, c, recordings)]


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


def _world_only(
    study: Study, base: dict[str, Any], spec: SweepSpec, indices: list[int], recordings: Recordings
) -> list[SampleResult]:
    setup: Setup = study.setup
    eq = setup.equilibrium
    worlds: dict[int, tuple[SimulationSpec, Quadrotor] | str] = {}
    drawn = {i: spec.values(i) for i in indices}
    summaries: dict[int, tuple[LoopSummary, np.ndarray]] = {}
    for i in indices:
        sim_data = copy_json(base["simulation"])
        doc = {"simulation": sim_data}
        try:
            for path, v in drawn[i].items():
                set_path(doc, path, v, where=f"sweep.vary.{path}")
            sim_spec = validate(SimulationSpec, doc["simulation"], prefix=("simulation",))
            flown = flown_plant(setup.plant, sim_spec.mismatch)
            worlds[i] = (sim_spec, flown)
            # The one analysis of the law on this sample's world (as `quadctl report` judges it).
            summary = loop_summary(
                setup,
                flown,
                delay_steps=sim_spec.delay_steps,
                physics_rate_hz=sim_spec.physics_rate_hz,
                grid_points=SWEEP_GRID,
                cascade=setup.requirements.cascade is not None,
            )
            summaries[i] = (summary, summary.rest_point(setup, flown, sim_spec.disturbances))
        except QuadctlError as exc:
            worlds[i] = str(exc)
    steps: list[Step | None] = [None, *setup.steps]
    one_at_a_time = isinstance(setup.design.controller, MPC)
    # Flown runs, batched per group of samples that share their simulation options.
    figures: dict[tuple[int, int], RunFigures] = {}
    fig_objs: dict[tuple[int, int], StepFigures | None] = {}
    run_status: dict[tuple[int, int], tuple[str, str, dict[str, Any] | None]] = {}
    groups: dict[str, list[int]] = {}
    for i, w in worlds.items():
        if not isinstance(w, str):
            groups.setdefault(w[0].options().model_dump_json(), []).append(i)
    for members in groups.values():
        world = [cast(tuple[SimulationSpec, Quadrotor], worlds[i]) for i in members]
        options = world[0][0].options()
        vehicles = [w[1].vehicle for w in world]
        offsets = np.stack([w[0].initial_offset.vector() for w in world])
        for k, step in enumerate(steps):
            starts = eq.x + offsets if step is None else np.tile(eq.x, (len(world), 1))
            if step is None:
                pos, yaw = np.array(eq.position, dtype=float), eq.yaw
                idx, size = 0, 0.0
            else:
                pos, yaw, size = step_reference(setup, step)
                idx = step.index
            if one_at_a_time:
                # A law with per-run solver state (the MPC) flies each sample alone, with the noise stream
                # its batch run would have had; its fallbacks are counted per run.
                sims = [
                    simulate(
                        w[1],
                        setup.design.with_reference(pos, yaw),
                        starts[j],
                        setup.duration,
                        options.model_copy(update={"run_index": i}),
                        reference=pos,
                    )
                    for j, (i, w) in enumerate(zip(members, world, strict=True))
                ]
            else:
                ctrl = setup.design.with_reference(pos, yaw)
                batch = simulate_batch(
                    setup.plant, ctrl, starts, setup.duration, options, vehicles=vehicles, reference=pos,
                    run_indices=members, recordings=recordings,
                )  # fmt: skip
            for j, i in enumerate(members):
                # Each run's figures from its valid samples, read off the batch (a SimResult per run would
                # also compute the wrench at every sample, which nothing here reads).
                if one_at_a_time:
                    sim = sims[j]
                    t, x, quat, thrust = sim.t, sim.x, sim.quat, sim.thrust
                    fmin, fmax = sim.thrust_min, sim.thrust_max
                    run_status[(i, k)] = (sim.status, sim.message, mpc_counts(sim.controller_info))
                else:
                    n = int(batch.n_valid[j])
                    t, x, quat, thrust = batch.t[:n], batch.x[j, :n], batch.quat[j, :n], batch.thrust[j, :n]
                    fmin, fmax = batch.thrust_min[j], batch.thrust_max[j]
                    # A batch's runs carry no controller info (BatchResult.run gives each an empty one).
                    run_status[(i, k)] = (batch.status[j], batch.message[j], None)
                if step is None:
                    figures[(i, k)] = _recovery_figures(x, quat, thrust, fmin, fmax, pos)
                    fig_objs[(i, k)] = None
                else:
                    start = float(eq.x[idx])
                    final = size + float(summaries[i][1][idx])
                    loop_i = summaries[i][0]
                    tail = linear_tail(loop_i.loop, idx, size, float(t[-1])) if loop_i.stable else None
                    _, fig_objs[(i, k)] = recorded_figures(
                        t, x, quat, thrust, fmin, fmax, idx, start, size, final, tail
                    )
                    figures[(i, k)] = _run_figures(fig_objs[(i, k)])
    out = []
    for i in indices:
        w = worlds[i]
        values = drawn[i]
        if isinstance(w, str):
            out.append(SampleResult(i, values, False, "invalid", w, (), LinearFigures()))
            continue
        sim_spec, _ = w
        summary = summaries[i][0]
        v, rate, damping, margins = summary.verdict, summary.decay_rate_1_s, summary.min_damping, summary.margins
        outcomes = []
        runs = []
        for k, step in enumerate(steps):
            st, _msg, counts = run_status[(i, k)]
            outcomes.append(RunOutcome("recovery" if step is None else step.axis, st, fig_objs[(i, k)], counts))
            runs.append(figures[(i, k)])
        judged = summary.judged_margins
        reqs = check_requirements(setup.requirements, damping, judged, outcomes[1:], v, summary.cascade, outcomes[0])
        failed = [r.name for r in reqs if not r.passed]
        bad = next((k for k, o in enumerate(outcomes) if o.status != "ok"), None)
        if v != "stable" and "closed loop" not in " ".join(failed):
            failed.append(f"closed loop {v}")
        status = "ok" if bad is None else outcomes[bad].status
        reason = "; ".join(failed) if failed else ("" if bad is None else run_status[(i, bad)][1])
        success = not failed and bad is None
        out.append(
            SampleResult(i, values, success, status, reason, tuple(runs), _linear_figures(v, rate, damping, margins))
        )
    return out


# -- executors -----------------------------------------------------------------------------------------------
