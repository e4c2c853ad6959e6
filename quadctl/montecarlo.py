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

import csv
import dataclasses
import json
import logging
import math
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

from quadctl.analysis.margins import ChannelMargins
from quadctl.analysis.setup import Setup, Step
from quadctl.analysis.stability import check_requirements, json_safe
from quadctl.analysis.summary import LoopSummary, loop_summary
from quadctl.analysis.verification import StepFigures, mpc_counts, recorded_figures, step_reference
from quadctl.config import SimulationSpec, StudySpec, set_path
from quadctl.controllers.mpc import MPC
from quadctl.distributions import SweepSpec
from quadctl.errors import ConfigError, QuadctlError
from quadctl.metrics import limit_fraction
from quadctl.plant import Quadrotor
from quadctl.sim import simulate, simulate_batch
from quadctl.sim.loop import Recordings
from quadctl.sim.options import flown_plant
from quadctl.sim.result import tilt_angle
from quadctl.study import Study, absolute_paths, load_study
from quadctl.validation import validate

__all__ = ["SampleResult", "SweepResult", "sweep", "evaluate_chunk", "evaluate_chunks", "wilson", "Executor", "METRICS"]

Executor = Literal["local", "process", "dask"]
#: Per-run figures summarised by the sweep (the step's, or a recovery's).
METRICS = ("settling_time", "overshoot", "final_error", "peak_tilt_deg", "peak_thrust", "saturation")
_DESIGN_PREFIXES = ("vehicle", "controller", "hover")
_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
# Frequencies bracketing each sample's crossings (refined to round-off after): 2 % steps over 7 decades.
SWEEP_GRID = 800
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
    runs : tuple of dict
        Per run (step, or recovery): ``METRICS`` values (None where undefined).
    linear : dict
        ``verdict, decay_rate_1_s, min_damping, phase_margin_deg, gain_margin_db, delay_margin_s,
        disk_margin`` of the perturbed loop (worst channel).
    """

    index: int
    values: dict[str, Any]
    success: bool
    status: str
    reason: str
    runs: tuple[dict[str, float | None], ...]
    linear: dict[str, Any]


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
                    [s.runs[k][m] for s in self.samples if k < len(s.runs) and s.runs[k][m] is not None], dtype=float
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
            cand = [(float(s.linear[key]), s.index) for s in self.samples if s.linear.get(key) is not None]
            if not cand:
                out[key] = {"value": None, "index": None}
                continue
            value, index = min(cand, key=lambda c: abs(c[0]) if key == "gain_margin_db" else c[0])
            out[key] = {"value": value, "index": index}
        unstable = [s.index for s in self.samples if s.linear.get("verdict") not in (None, "stable")]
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
        lin = ["verdict", "decay_rate_1_s", "min_damping", "phase_margin_deg", "gain_margin_db", "delay_margin_s",
               "disk_margin"]  # fmt: skip
        runs = [f"{label}:{m}" for label in self.run_labels for m in METRICS]
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["index", *keys, "success", "status", "reason", *runs, *lin])
            for s in self.samples:
                cells = [
                    s.runs[k][m] if k < len(s.runs) else None for k in range(len(self.run_labels)) for m in METRICS
                ]
                w.writerow(
                    [s.index, *(s.values[k] for k in keys), s.success, s.status, s.reason, *cells,
                     *(s.linear.get(k) for k in lin)]
                )  # fmt: skip


# -- evaluation ----------------------------------------------------------------------------------------------


def _label(step: Step | None) -> str:
    if step is None:
        return "recovery"
    if step.size_deg is not None:
        return f"{step.axis} {step.size_deg:g} deg"
    return f"{step.axis} {step.value:g} {'rad' if step.axis == 'yaw' else 'm'}"


def _figures_dict(fig: StepFigures | None) -> dict[str, float | None]:
    if fig is None:
        return dict.fromkeys(METRICS)
    m = fig.metrics
    return {
        "settling_time": m.settling_time,
        "overshoot": m.overshoot,
        "final_error": m.steady_state_error,
        "peak_tilt_deg": fig.peak_tilt_deg,
        "peak_thrust": fig.peak_thrust,
        "saturation": fig.saturation,
    }


def _recovery_dict(run: Any, target: np.ndarray) -> dict[str, float | None]:
    """Figures of a recovery run: final distance to the target, peaks and saturation."""
    return _recovery_figures(run.x, run.quat, run.thrust, run.thrust_min, run.thrust_max, target)


def _recovery_figures(
    x: np.ndarray, quat: np.ndarray, thrust: np.ndarray, fmin: np.ndarray, fmax: np.ndarray, target: np.ndarray
) -> dict[str, float | None]:
    """:func:`_recovery_dict` of a run's recordings (states (k, 12), quaternions (k, 4), thrusts (k, n))."""
    figs: dict[str, float | None] = dict.fromkeys(METRICS)
    figs.update(
        final_error=float(np.linalg.norm(x[-1, 0:3] - target)),
        peak_tilt_deg=float(np.degrees(float(tilt_angle(quat).max()))),
        peak_thrust=float(thrust.max()),
        saturation=limit_fraction(thrust, fmin, fmax),
    )
    return figs


def _worst(margins: Sequence[ChannelMargins], attr: str) -> float | None:
    vals = [getattr(m, attr) for m in margins if getattr(m, attr) is not None]
    if not vals:
        return None
    return min(vals, key=abs) if attr == "gain_margin_db" else min(vals)


def _linear_summary(v: str, rate: float, damping: float | None, margins: Sequence[ChannelMargins]) -> dict[str, Any]:
    return {
        "verdict": v,
        "decay_rate_1_s": rate,
        "min_damping": damping,
        "phase_margin_deg": _worst(margins, "phase_margin_deg"),
        "gain_margin_db": _worst(margins, "gain_margin_db"),
        "delay_margin_s": _worst(margins, "delay_margin_s"),
        "disk_margin": _worst(margins, "disk_margin"),
    }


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
    base = study.spec.model_dump(mode="json", exclude_none=True)
    base["vehicle"] = study.vehicle.to_dict()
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


def _copy_json(data: Any) -> Any:
    """A copy of a JSON document (a ``model_dump(mode="json")``): its dicts and lists copied, its scalars
    (immutable) shared. ``copy.deepcopy`` does the same with a memo and per-object dispatch, at 3 to 5
    times the cost, twice per sample."""
    if isinstance(data, dict):
        return {k: _copy_json(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_copy_json(v) for v in data]
    return data


def _redesigned(study: Study, base: dict[str, Any], spec: SweepSpec, index: int) -> SampleResult:
    values = spec.values(index)
    data = _copy_json(base)
    try:
        for path, v in values.items():
            set_path(data, path, v, where=f"sweep.vary.{path}")
        sample = Study(validate(StudySpec, data), study.path)
        rep = sample.report()
    except QuadctlError as exc:
        return SampleResult(index, values, False, "invalid", str(exc), (), {})
    recovery = sample.simulate()
    runs = (
        _recovery_dict(recovery, np.array(rep.study["hover"]["position"])),
        *tuple(_figures_dict(s.nonlinear) for s in rep.steps),
    )
    failed = [r.name for r in rep.requirements if not r.passed]
    bad_step = next((s for s in rep.steps if s.status != "ok"), None)
    status = recovery.status if recovery.status != "ok" else ("ok" if bad_step is None else bad_step.status)
    bad_message = recovery.message if recovery.status != "ok" else (bad_step.message if bad_step else "")
    reason = "; ".join(failed) if failed else ("" if status == "ok" else bad_message)
    damping = min((m.damping for m in rep.modes), default=None)
    linear = _linear_summary(rep.verdict, rep.decay_rate_1_s, damping, rep.margins)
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
        sim_data = _copy_json(base["simulation"])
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
            )
            summaries[i] = (summary, summary.rest_point(setup, flown, sim_spec.disturbances))
        except QuadctlError as exc:
            worlds[i] = str(exc)
    steps: list[Step | None] = [None, *setup.steps]
    one_at_a_time = isinstance(setup.design.controller, MPC)
    # Flown runs, batched per group of samples that share their simulation options.
    figures: dict[tuple[int, int], dict[str, float | None]] = {}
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
                    run_status[(i, k)] = (batch.status[j], batch.message[j], mpc_counts({}))
                if step is None:
                    figures[(i, k)] = _recovery_figures(x, quat, thrust, fmin, fmax, pos)
                    fig_objs[(i, k)] = None
                else:
                    start = float(eq.x[idx])
                    final = size + float(summaries[i][1][idx])
                    _, fig_objs[(i, k)] = recorded_figures(t, x, quat, thrust, fmin, fmax, idx, start, size, final)
                    figures[(i, k)] = _figures_dict(fig_objs[(i, k)])
    out = []
    for i in indices:
        w = worlds[i]
        values = drawn[i]
        if isinstance(w, str):
            out.append(SampleResult(i, values, False, "invalid", w, (), {}))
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
        reqs = check_requirements(setup.requirements, damping, margins, outcomes[1:], v)
        failed = [r.name for r in reqs if not r.passed]
        bad = next((k for k, o in enumerate(outcomes) if o.status != "ok"), None)
        if v != "stable" and "closed loop" not in " ".join(failed):
            failed.append(f"closed loop {v}")
        status = "ok" if bad is None else outcomes[bad].status
        reason = "; ".join(failed) if failed else ("" if bad is None else run_status[(i, bad)][1])
        success = not failed and bad is None
        out.append(
            SampleResult(i, values, success, status, reason, tuple(runs), _linear_summary(v, rate, damping, margins))
        )
    return out


# -- executors -----------------------------------------------------------------------------------------------


def _run_local(payload: str, chunks: list[list[int]], tick: Callable[[int], None]) -> Iterator[list[SampleResult]]:
    recordings = Recordings()
    for c in chunks:
        res = evaluate_chunk(payload, c, recordings)
        tick(len(c))
        yield res


def _single_threaded_blas() -> None:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a dependency; without it the pool still works, slower
        return
    threadpool_limits(1)


def _tasks(chunks: list[list[int]], workers: int) -> list[list[list[int]]]:
    """Chunks grouped into about 16 tasks per worker: each task reuses its recording buffers over its
    chunks, and 16 keep the workers evenly loaded to the end."""
    per = max(1, math.ceil(len(chunks) / (16 * workers)))
    return [chunks[a : a + per] for a in range(0, len(chunks), per)]


def _run_process(
    payload: str, chunks: list[list[int]], workers: int, tick: Callable[[int], None]
) -> Iterator[list[SampleResult]]:
    from concurrent.futures import ProcessPoolExecutor

    # Single-threaded BLAS in the workers: two workers each spinning two BLAS threads on two cores only
    # get in each other's way (measured: 1.4x with, 1.0x without, on 2 cores).
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_single_threaded_blas)
    tasks = _tasks(chunks, workers)
    with pool:
        futures = [pool.submit(evaluate_chunks, payload, t) for t in tasks]
        for f, t in zip(futures, tasks, strict=True):
            res = f.result()
            tick(sum(len(c) for c in t))
            yield res


def _dask_worker_setup() -> None:
    """Run on each worker of a local cluster: only CRITICAL log messages (a heartbeat racing the
    shutdown logs a traceback on the user's terminal, dask/distributed#7192, and a task's failure
    reaches the client as the exception itself; LocalCluster's silence_logs sets only the nanny's
    logger), and single-threaded BLAS as in the process pool (a forked worker has its BLAS set up
    already, so the environment variables the cluster passes do not reach it)."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    _single_threaded_blas()


def _run_dask(
    payload: str, chunks: list[list[int]], scheduler: str | None, workers: int, tick: Callable[[int], None]
) -> Iterator[list[SampleResult]]:
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError("--executor", "dask needs the distributed extra: pip install 'quadctl[distributed]'") from exc
    cluster = None
    if scheduler is None:
        import dask

        # No dashboard, so nothing reads the workers' statistical profiler, which samples every
        # worker thread's stack each 10 ms: on this Python-heavy work it cost 25 % (13.7 s against
        # 9.8 s for 3000 samples on 2 workers). The nannies hand the workers the config they start with.
        # The workers start as the process pool's do, with the platform's default start method
        # (fork on Linux before Python 3.14) rather than Dask's spawn: a forked worker has this
        # process's imports and compiled kernels, so the cluster is up in 0.2 s against 1.2-2.2 s,
        # closes in 0.05 s against 0.5-1.4 s, and its first task ends 0.5-1 s sooner (measured with
        # 4000 samples on 2 workers; a worker spawned afresh also ran its tasks 5-20 % slower).
        config = {
            "distributed.worker.profile.enabled": False,
            "distributed.worker.multiprocessing-method": multiprocessing.get_all_start_methods()[0],
        }
        with dask.config.set(config):
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                env=dict.fromkeys(_BLAS_THREADS, "1"),
            )
        client = Client(cluster)
        client.run(_dask_worker_setup)
    else:
        try:
            client = Client(scheduler, timeout=10)
        except OSError as exc:
            raise ConfigError("--scheduler", f"cannot reach the Dask scheduler ({exc})", scheduler) from None
    try:
        # An existing cluster: as many tasks per thread it offers as the local pool gives a worker.
        tasks = _tasks(chunks, workers if scheduler is None else max(1, sum(client.nthreads().values())))
        futures = [client.submit(evaluate_chunks, payload, t, pure=False) for t in tasks]
        for f, t in zip(futures, tasks, strict=True):
            res = f.result()
            tick(sum(len(c) for c in t))
            yield res
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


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
        Samples per chunk (default: 256 in-process, else spread over the workers).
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
    if executor not in ("local", "process", "dask"):
        raise ConfigError("--executor", "must be local, process or dask", executor)
    data = absolute_paths(study.spec.model_dump(mode="json", exclude_none=True), study.base_dir)
    data["vehicle"] = study.vehicle.to_dict()
    data.pop("sweep", None)
    payload = json.dumps({"study": data, "sweep": spec.model_dump(mode="json")}, sort_keys=True)
    # The first sample's values are checked up front: a path that names no field is a user error.
    _check_paths(study, spec)
    indices = list(range(spec.samples)) if only is None else sorted(set(only))
    if only is not None and any(not 0 <= i < spec.samples for i in indices):
        raise ConfigError("--only", f"sample indices are 0 .. {spec.samples - 1}", list(only))
    n_workers = max(1, workers or (os.cpu_count() or 1))
    # Chunks bound the memory: a chunk records its runs whole (at most 1 kHz) before reducing them.
    size = chunk_size or (64 if executor == "local" else max(1, min(64, math.ceil(len(indices) / (4 * n_workers)))))
    if size < 1:
        raise ConfigError("--chunk-size", "must be >= 1", size)
    chunks = [indices[a : a + size] for a in range(0, len(indices), size)]
    done = [0]

    def tick(n: int) -> None:
        done[0] += n
        if progress is not None:
            progress(done[0], len(indices))

    t0 = time.perf_counter()
    if executor == "local":
        parts = _run_local(payload, chunks, tick)
    elif executor == "process":
        parts = _run_process(payload, chunks, n_workers, tick)
    else:
        parts = _run_dask(payload, chunks, scheduler, n_workers, tick)
    results = [r for part in parts for r in part]
    wall = time.perf_counter() - t0
    labels = ("recovery", *(_label(s) for s in study.setup.steps))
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


def _check_paths(study: Study, spec: SweepSpec) -> None:
    """Every ``sweep.vary`` path names a study field that takes the drawn value (checked on sample 0)."""
    base = study.spec.model_dump(mode="json", exclude_none=True)
    base["vehicle"] = study.vehicle.to_dict()
    base.pop("sweep", None)
    values = spec.values(0)
    for path, v in values.items():
        data = _copy_json(base)
        set_path(data, path, v, where=f"sweep.vary.{path}")
        try:
            validate(StudySpec, data)
        except ConfigError as exc:
            if "unknown key" in exc.message or "required field" in exc.message:
                raise ConfigError(f"sweep.vary.{path}", f"names no study field ({exc})") from None
            raise ConfigError(f"sweep.vary.{path}", f"the drawn value {v!r} is not valid there ({exc})") from None


def overrides_for(result: SampleResult) -> list[str]:
    """``--set`` overrides that reproduce a sample as a single study (``quadctl report``)."""
    return [f"{k}={json.dumps(v)}" for k, v in result.values.items()]
