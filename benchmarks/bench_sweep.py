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

Run: ``python benchmarks/bench_sweep.py [--samples N] [--one-run-samples N] [--rounds R] [--rss-samples N]
[--rss-duration S]``.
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
