"""End-to-end wall time of ``quadctl report`` on the bundled default study, from a shell.

Each run is a fresh process (interpreter start, imports, design, analysis, three nonlinear
steps, rendering), as a user or a CI job sees it. Target: <= 2 s on this 2-core machine.

Run: ``python benchmarks/bench_cli.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time

from rich.console import Console
from rich.table import Table


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    exe = shutil.which("quadctl")
    base = [exe] if exe else [sys.executable, "-m", "quadctl.cli"]
    table = Table(title="quadctl report, default study, fresh process per run (wall clock)")
    for col in ("command", "best [s]", "median [s]", "worst [s]", "target"):
        table.add_column(col)
    subprocess.run([*base, "report", "--format", "json"], capture_output=True, check=False)  # warm the caches
    for fmt in ("text", "json", "markdown"):
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            proc = subprocess.run([*base, "report", "--format", fmt], capture_output=True, text=True, check=False)
            times.append(time.perf_counter() - t0)
            if proc.returncode != 0:
                raise SystemExit(f"quadctl report failed ({proc.returncode}): {proc.stderr}")
        table.add_row(
            f"quadctl report --format {fmt}",
            f"{min(times):.2f}",
            f"{statistics.median(times):.2f}",
            f"{max(times):.2f}",
            "<= 2 s",
        )
    Console(width=120).print(table)


if __name__ == "__main__":
    main()
