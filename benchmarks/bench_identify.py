"""Benchmark: `quadctl identify` on the three real Crazyflie logs (160 k samples at 1 kHz).

Prints a table: reading, the fit (200 bootstrap replicates) and the whole command in one process,
best of ``--rounds``. The issue's target: <= 10 s on 2 cores. Run: ``python benchmarks/bench_identify.py``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from quadctl.identify.fit import identify
from quadctl.identify.logs import read_log

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "crazyflie-flights"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    paths = [DATA / n for n in ("log10", "log15", "log16")]
    rows = []
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        logs = [read_log(p) for p in paths]
        t1 = time.perf_counter()
        identify(logs, 0.027)
        t2 = time.perf_counter()
        rows.append((t1 - t0, t2 - t1, t2 - t0))
    n = sum(len(lg.t) for lg in logs)
    best = min(rows, key=lambda r: r[2])
    print(f"| case ({n} samples) | read [s] | fit [s] | total [s] | target |")
    print("| --- | --- | --- | --- | --- |")
    print(f"| identify, 3 logs, best of {args.rounds} | {best[0]:.3f} | {best[1]:.2f} | {best[2]:.2f} | <= 10 s |")


if __name__ == "__main__":
    main()
