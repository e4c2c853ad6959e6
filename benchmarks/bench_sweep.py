"""Sweep and tuning throughput (issue: robustness and tuning), every row in one run.

The sweep: the bundled default study (Crazyflie, discrete LQR at 500 Hz, one-sample delay), 5 s runs at
1 kHz physics, mass (normal, 10 %) and roll offset (uniform, +-10 deg) varied; each sample flies a
recovery from its offset and the study's z step, and gets its perturbed loop's eigenvalues and margins.

Rows: in-process executor; process pool (2 workers); Dask LocalCluster (2 workers, when
``distributed`` is installed); peak RSS of an in-process sweep of ``--rss-samples`` samples (a fresh
process); ``tune`` with a 200-evaluation budget on the default study.

Run: ``python benchmarks/bench_sweep.py [--samples N] [--rss-samples N] [--rss-duration S]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

from rich.console import Console
from rich.table import Table

import quadctl
from quadctl.montecarlo import sweep
from quadctl.tuning import parse_tune_field, tune

SECTION = (
    "sweep={samples: %d, seed: 1, vary: {simulation.mismatch.mass_scale: {normal: {mean: 1.0, std: 0.1}}, "
    "'simulation.initial_offset.attitude_deg[0]': {uniform: {low: -10, high: 10}}}}"
)
OVERRIDES = ["steps=[{axis: z, size: 0.5}]"]


def study(samples: int, duration: float = 5.0) -> quadctl.Study:
    return quadctl.load_study(overrides=[*OVERRIDES, f"simulation.duration={duration}", SECTION % samples])


def steps_per_sample(st: quadctl.Study) -> int:
    # Two runs (recovery and the z step) of duration x physics rate each.
    s = st.setup
    return 2 * round(s.duration * s.options.physics_rate_hz)


def rss_probe(samples: int, duration: float) -> float:
    code = (
        "import resource, sys; sys.path.insert(0, 'benchmarks'); import bench_sweep as b; "
        f"from quadctl.montecarlo import sweep; sweep(b.study({samples}, {duration})); "
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--rss-samples", type=int, default=20000)
    # Peak RSS is bounded by streaming chunks, not by run length: shorter runs make 100k samples affordable.
    ap.add_argument("--rss-duration", type=float, default=5.0, help="run length of the RSS probe [s]")
    args = ap.parse_args()
    st = study(args.samples)
    sweep(study(4))  # compiled kernels loaded
    rows = []
    for name, kw in (
        ("in-process (local)", {}),
        ("process pool, 2 workers", {"executor": "process", "workers": 2}),
        ("Dask LocalCluster, 2 workers", {"executor": "dask", "workers": 2}),
    ):
        try:
            t0 = time.perf_counter()
            res = sweep(st, **kw)
            wall = time.perf_counter() - t0
        except quadctl.QuadctlError as exc:
            rows.append((name, "-", "-", "-", str(exc)))
            continue
        steps = res.n_samples * steps_per_sample(st)
        rows.append(
            (name, f"{wall:.2f}", f"{res.n_samples / wall:.0f}", f"{steps / wall / 1e6:.2f}",
             f"success {100 * res.success_rate:.1f} %")
        )  # fmt: skip
    base = float(rows[0][1])
    rows = [(*r[:4], f"{r[4]}; {base / float(r[1]):.2f}x in-process" if r[1] != "-" else r[4]) for r in rows]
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
    table = Table(title=f"Sweeps of {args.samples} samples x 2 runs x 5 s at 1 kHz (+ linear analysis), and tune")
    for col in ("case", "wall [s]", "samples/s", "M vehicle-steps/s", "note"):
        table.add_column(col)
    for r in rows:
        table.add_row(*r)
    Console(width=150).print(table)


if __name__ == "__main__":
    main()
