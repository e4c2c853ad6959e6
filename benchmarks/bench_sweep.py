"""Sweep and tuning throughput (issue: robustness and tuning), every row in one run.

The sweep: the bundled default study (Crazyflie, discrete LQR at 500 Hz, one-sample delay), 5 s runs at
1 kHz physics, mass (normal, 10 %) and roll offset (uniform, +-10 deg) varied; each sample flies a
recovery from its offset and the study's z step, and gets its perturbed loop's eigenvalues and margins.

Rows: the batch flight alone (the default study's law and delay, 64 vehicles from a 0.1 rad roll offset
for 5 s, the way a sweep's chunk flies: ns per vehicle-step, best of 7); in-process executor (a chunk's
flights in a second thread beside its analysis); process pool (2 workers); Dask LocalCluster (2 workers,
when ``distributed`` is installed); the same study without its step, so a sample is one 5 s run (the
issue's "10,000 samples x 5 s" read literally), in-process and on the pool, of ``--one-run-samples``
samples (10^4 flies the issue's sweep itself; fewer give the wall 10^4 would take at that rate); peak
RSS of an in-process sweep of ``--rss-samples`` samples (a fresh process); ``tune`` with a 200-evaluation
budget on the default study.

A one-run sample's time by stage in one process (``--stage-samples``: world, analysis, flight, result),
against the 3.0 ms of CPU a sample that 10^4 samples in 15 s on two workers allow.

Run: ``python benchmarks/bench_sweep.py [--samples N] [--one-run-samples N] [--rounds R] [--rss-samples N]
[--rss-duration S] [--stage-samples N]``.
With ``--rounds R`` the five sweep rows run R times, interleaved, and each row is its best round.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import numpy as np
from rich.console import Console
from rich.table import Table

import quadctl
from quadctl.explore.sweep import sweep
from quadctl.explore.tune import parse_tune_field, tune

SECTION = (
    "sweep={samples: %d, seed: 1, vary: {simulation.mismatch.mass_scale: {normal: {mean: 1.0, std: 0.1}}, "
    "'simulation.initial_offset.attitude_deg[0]': {uniform: {low: -10, high: 10}}}}"
)
OVERRIDES = ["steps=[{axis: z, size: 0.5}]"]


def study(samples: int, duration: float = 5.0, steps: bool = True) -> quadctl.Study:
    """The benchmark's study; ``steps=False``: no set-point steps, so a sample is one run (its recovery),
    and only the linear requirements (a step requirement fails with no step to measure)."""
    linear = (
        "requirements={min_damping: 0.5, min_phase_margin_deg: 45, min_gain_margin_db: 6, min_delay_margin_s: 0.01}"
    )
    flown = OVERRIDES if steps else ["steps=[]", linear]
    return quadctl.load_study(overrides=[*flown, f"simulation.duration={duration}", SECTION % samples])


def flight_ns_per_step(st: quadctl.Study, vehicles: int = 64, repeats: int = 7) -> float:
    """The compiled batch flight alone: ns per vehicle-step of ``vehicles`` runs of the study's design from
    a 0.1 rad roll offset, over its duration (best of ``repeats``, after one to load the kernel)."""
    from quadctl.sim import simulate_batch
    from quadctl.sim.loop import Recordings

    s = st.setup
    x0 = np.tile(s.equilibrium.x, (vehicles, 1))
    x0[:, 3] += 0.1
    # The recording buffers reused, as a sweep's chunks reuse them: fresh ones are 70 MB to zero each time.
    recordings = Recordings()
    walls = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        simulate_batch(s.plant, s.design.controller, x0, s.duration, s.options, recordings=recordings)
        walls.append(time.perf_counter() - t0)
    return 1e9 * min(walls[1:]) / (vehicles * round(s.duration * s.options.physics_rate_hz))


def steps_per_sample(st: quadctl.Study) -> int:
    # One run per sample (the recovery) and one per step, of duration x physics rate each.
    s = st.setup
    return (1 + len(s.steps)) * round(s.duration * s.options.physics_rate_hz)


def rss_probe(samples: int, duration: float) -> float:
    code = (
        "import resource, sys; sys.path.insert(0, 'benchmarks'); import bench_sweep as b; "
        f"from quadctl.explore.sweep import sweep; sweep(b.study({samples}, {duration})); "
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def stage_split(samples: int) -> dict[str, float]:
    """A one-run sample's time in one process by stage [ms a sample]: its world (the draw set into the study,
    validated, and its vehicle), its analysis (the loop's verdict, damping and margins), its flight and its
    result. The stages of ``quadctl.explore.samples._world_only`` called one after the other on the sweep's
    own chunks of ``samples`` samples, with one BLAS thread as a pool worker runs (best of two passes); the
    sweep's payload and chunks are taken from :func:`sweep` by standing in for its local executor."""
    import importlib

    from quadctl.explore import executors
    from quadctl.explore import samples as stages
    from quadctl.sim.loop import Recordings

    # The module, not the function quadctl.explore exports under its name.
    sweep_module = importlib.import_module("quadctl.explore.sweep")

    taken: dict[str, object] = {}

    def take(payload: str, chunks: list[list[int]], tick: object) -> list[object]:
        taken.update(payload=payload, chunks=chunks)
        return []

    local = sweep_module.run_local
    sweep_module.run_local = take  # type: ignore[assignment]
    try:
        sweep(study(samples, steps=False))
    finally:
        sweep_module.run_local = local
    nominal, spec = stages._nominal(str(taken["payload"]))
    setup, base, runs, recordings = nominal.setup, nominal.document(), stages._steps(nominal.setup), Recordings()
    best: dict[str, float] = {}
    with executors._single_threaded_blas():
        for _ in range(2):
            spent = dict.fromkeys(("world", "analysis", "flight", "result"), 0.0)
            for indices in taken["chunks"]:  # type: ignore[attr-defined]
                t0 = time.perf_counter()
                chunk = stages._chunk(setup, base, spec, indices)
                t1 = time.perf_counter()
                analysed = stages._summaries(setup, chunk.worlds)
                t2 = time.perf_counter()
                flown = stages._fly_worlds(setup, chunk.worlds, runs, recordings, one_at_a_time=False)
                t3 = time.perf_counter()
                stages._chunk_results(setup, chunk, analysed, flown)
                t4 = time.perf_counter()
                for k, dt in zip(spent, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                    spent[k] += dt
            if not best or sum(spent.values()) < sum(best.values()):
                best = spent
    return {k: 1e3 * v / samples for k, v in best.items()}


_ONE_RUN = "in-process, one run per sample (no steps: the recovery only)"
_ONE_RUN_POOL = "process pool, 2 workers, one run per sample"
_ONE_RUNS = (_ONE_RUN, _ONE_RUN_POOL)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--one-run-samples", type=int, default=None, help="samples of the one-run rows (--samples)")
    ap.add_argument("--rss-samples", type=int, default=20000)
    # Peak RSS is bounded by streaming chunks, not by run length: shorter runs make 100k samples affordable.
    ap.add_argument("--rounds", type=int, default=1, help="rounds of the sweep rows, interleaved")
    ap.add_argument("--rss-duration", type=float, default=5.0, help="run length of the RSS probe [s]")
    ap.add_argument("--stage-samples", type=int, default=640, help="samples of the per-stage split (0: none)")
    args = ap.parse_args()
    st = study(args.samples)
    one_runs = args.samples if args.one_run_samples is None else args.one_run_samples
    one_run = study(one_runs, steps=False)
    sweep(study(4))  # compiled kernels loaded
    flight = flight_ns_per_step(st)
    executors = (
        ("in-process (local)", {}),
        ("process pool, 2 workers", {"executor": "process", "workers": 2}),
        ("Dask LocalCluster, 2 workers", {"executor": "dask", "workers": 2}),
        (_ONE_RUN, {}),
        (_ONE_RUN_POOL, {"executor": "process", "workers": 2}),
    )
    # Rounds interleave the executors, so a slow spell of the machine (timings here drift by up to 2x
    # over minutes) hits them alike; each row gives its best round and the range over the rounds.
    walls: dict[str, list[float]] = {name: [] for name, _ in executors}
    notes: dict[str, str] = {}
    for _ in range(args.rounds):
        for name, kw in executors:
            try:
                t0 = time.perf_counter()
                res = sweep(one_run if name in _ONE_RUNS else st, **kw)
                walls[name].append(time.perf_counter() - t0)
                notes[name] = f"success {100 * res.success_rate:.1f} %"
            except quadctl.QuadctlError as exc:
                notes[name] = str(exc)
    best = {name: min(w) for name, w in walls.items() if w}
    rows = [("batch flight alone, 64 vehicles x 5 s", "-", "-", f"{1e3 / flight:.2f}", f"{flight:.0f} ns a step")]
    for name, _ in executors:
        if name not in best:
            rows.append((name, "-", "-", "-", notes[name]))
            continue
        w = best[name]
        n = one_runs if name in _ONE_RUNS else args.samples
        steps = n * steps_per_sample(one_run if name in _ONE_RUNS else st)
        spread = (
            f"best of {len(walls[name])}: {min(walls[name]):.1f}-{max(walls[name]):.1f} s; " if args.rounds > 1 else ""
        )
        ratio = "" if name in _ONE_RUNS else f"; {best['in-process (local)'] / w:.2f}x in-process"
        if name in _ONE_RUNS:
            # The 10^4 samples x 5 s, flown or at this rate: chunks stream, so the wall grows with the
            # samples (a shorter sweep's fixed costs, the pool's start among them, count five times over).
            took = f"{w:.1f} s" if n == 10_000 else f"at this rate {1e4 * w / n:.0f} s"
            ratio = f"; 10^4 samples: {took} (goal 15 s on the pool)"
        if name.startswith("Dask") and "process pool, 2 workers" in best:
            ratio += f", {100 * (w / best['process pool, 2 workers'] - 1):.0f} % behind the pool"
        rows.append((name, f"{w:.2f}", f"{n / w:.0f}", f"{steps / w / 1e6:.2f}", f"{spread}{notes[name]}{ratio}"))
    if args.stage_samples > 0:
        split = stage_split(args.stage_samples)
        parts = ", ".join(f"{k} {v:.2f}" for k, v in split.items())
        # 15 s for 10^4 samples on two workers is 3.0 ms of CPU a sample, at most.
        rows.append(
            (
                f"one-run sample by stage, one process ({args.stage_samples} samples)",
                "-",
                f"{1e3 / sum(split.values()):.0f}",
                "-",
                f"ms a sample: {parts}; total {sum(split.values()):.2f} (15 s on 2 workers: 3.0)",
            )
        )
    rss = rss_probe(args.rss_samples, args.rss_duration)
    what = f"peak RSS, in-process sweep of {args.rss_samples} samples x {args.rss_duration:g} s runs"
    rows.append((what, "-", "-", "-", f"{rss:.0f} MB"))
    default = quadctl.load_study()
    fields = [parse_tune_field(f, default) for f in ("controller.bryson.max_state.position[0]",
                                                      "controller.bryson.max_state.position[2]")]  # fmt: skip
    t0 = time.perf_counter()
    tuned = tune(default, fields, budget=200)
    wall = time.perf_counter() - t0
    rows.append(("tune, default study, budget 200", f"{wall:.2f}", "-", "-", f"{tuned.evaluations} evaluations"))
    title = f"Sweeps of {args.samples} samples x 2 runs (or 1) x 5 s at 1 kHz (+ linear analysis), and tune"
    table = Table(title=title)
    for col in ("case", "wall [s]", "samples/s", "M vehicle-steps/s", "note"):
        table.add_column(col)
    for r in rows:
        table.add_row(*r)
    Console(width=180).print(table)


if __name__ == "__main__":
    main()
