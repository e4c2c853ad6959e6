"""Wall time of the analysis: ``quadctl report`` from a shell, in-process, and the imports it rests on.

Rows, all in the same run on the same machine (timings here vary ~2x between days, so only
figures from one run are compared; the shell rows run in interleaved rounds, each command once a round,
so that a slow spell of a few minutes hits them alike):

* ``quadctl report`` on the bundled default study, a fresh process per run (interpreter start,
  imports, design, analysis, three nonlinear steps, rendering), as a user or a CI job sees it;
* ``quadctl report --format html -o FILE``: the same plus every figure as inline SVG (target
  <= 3 s end to end);
* ``python -c "import control"``: the peer, python-control's import alone (target: the whole
  report is faster than this);
* ``python -c "import quadctl"`` (target <= 0.3 s of import inside the process, printed too);
* ``quadctl.load_study().report()`` in-process, warm: what a tuner or a sweep pays per design, against
  the fixed numpy reference workload (``benchmarks/reference.py``) timed in the same run (target: the
  report <= 1.0x the reference);
* with ``--cold``: the first run as a new user has it. A wheel is built from a copy of the source as a
  fresh clone has it (its build compiles the default report's kernels into the package) and installed
  into a fresh virtual environment; there the first
  ``quadctl report`` is timed against the first ``python -c "import control"`` of the same environment,
  and the first ``quadctl report`` with an empty ``NUMBA_CACHE_DIR`` (numba then compiles every kernel;
  the status line says so).

Every command runs with Python's bytecode cache on (``PYTHONDONTWRITEBYTECODE`` removed from its
environment, as on a user's machine; this sandbox sets it, and then every process compiles every module
it imports from source: ``import control`` 3.4-3.8 s instead of about 1 s).

Run: ``python benchmarks/bench_cli.py [--repeat N] [--cold]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference import time_reference

ROOT = Path(__file__).resolve().parents[1]


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _times(cmd: list[str], repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=ENV)
        out.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr}")
    return out


def _interleaved(cmds: dict[str, list[str]], repeat: int) -> dict[str, list[float]]:
    """Each command's wall times over ``repeat`` rounds, every round running each command once in turn:
    this machine's speed drifts by up to 2x within minutes, and a row timed all at once could sit in a
    slow spell its peer missed (one run here: the text report's median 1.82 s against its best 1.10 s)."""
    out: dict[str, list[float]] = {name: [] for name in cmds}
    for _ in range(repeat):
        for name, cmd in cmds.items():
            out[name] += _times(cmd, 1)
    return out


#: What a fresh clone does not have: a checkout's compiled kernels would be copied into the wheel, and its
#: build would then find them and compile nothing (13.8 s instead of 55 s here).
_NOT_IN_A_CLONE = shutil.ignore_patterns(
    ".git", "_kernels", "__pycache__", "build", "dist", "*.egg-info", ".*_cache", ".hypothesis", ".venv", ".ci-venv"
)


def _cold_rows() -> list[tuple[str, list[float], str]]:
    """First runs in a fresh virtual environment with quadctl installed from a wheel built here, from the
    source as a fresh clone has it."""
    with tempfile.TemporaryDirectory() as tmp:
        wheels, venv, source = Path(tmp) / "wheels", Path(tmp) / "venv", Path(tmp) / "source"
        shutil.copytree(ROOT, source, ignore=_NOT_IN_A_CLONE)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "-q", "-w", str(wheels)],
                       check=True, capture_output=True, env=ENV)  # fmt: skip
        build = time.perf_counter() - t0
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=ENV)
        py = str(venv / "bin" / "python")
        wheel = next(wheels.glob("quadctl-*.whl"))
        subprocess.run([py, "-m", "pip", "install", "-q", str(wheel)], check=True, capture_output=True, env=ENV)
        exe = str(venv / "bin" / "quadctl")
        first = _times([exe, "report"], 1)
        second = _times([exe, "report"], 1)
        control = _times([py, "-c", "import control"], 1)
        empty = Path(tmp) / "nbcache"
        env_cmd = ["env", f"NUMBA_CACHE_DIR={empty}", exe, "report"]
        compiling = _times(env_cmd, 1)
    return [
        ("pip wheel . (builds and compiles the kernels)", [build], "once per release"),
        ("first quadctl report after pip install", first, "<= 3 s"),
        ("second quadctl report", second, ""),
        ('first python -c "import control" there', control, "peer"),
        ("first quadctl report, empty NUMBA_CACHE_DIR", compiling, "compiles; says so"),
    ]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cold", action="store_true", help="also the first run from a fresh install (builds a wheel)")
    args = ap.parse_args()
    exe = shutil.which("quadctl")
    base = [exe] if exe else [sys.executable, "-m", "quadctl.cli"]
    subprocess.run([*base, "report", "--format", "json"], capture_output=True, check=False, env=ENV)  # warm caches
    with tempfile.TemporaryDirectory() as tmp:
        page = str(Path(tmp) / "report.html")
        shell = {
            "quadctl report --format text": [*base, "report", "--format", "text"],
            "quadctl report --format json": [*base, "report", "--format", "json"],
            "quadctl report --format html -o FILE": [*base, "report", "--format", "html", "-o", page],
            'python -c "import control"': [sys.executable, "-c", "import control"],
            'python -c "import quadctl"': [sys.executable, "-c", "import quadctl"],
        }
        walls = _interleaved(shell, args.repeat)
    notes = {"quadctl report --format html -o FILE": "<= 3 s", 'python -c "import control"': "peer"}
    rows: list[tuple[str, list[float], str]] = [(name, walls[name], notes.get(name, "")) for name in shell]
    probe = "import time; t = time.perf_counter(); import quadctl; print(time.perf_counter() - t)"
    inside = [
        float(subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, env=ENV).stdout)
        for _ in range(args.repeat)
    ]
    rows.append(("import quadctl (inside the process)", inside, "<= 0.3 s"))

    import quadctl

    quadctl.load_study().report()  # compiled kernels loaded, caches warm
    warm = []
    for _ in range(max(args.repeat, 10)):
        t0 = time.perf_counter()
        quadctl.load_study().report()
        warm.append(time.perf_counter() - t0)
    rows.append(("quadctl.load_study().report() in-process, warm", warm, "<= 1.0x reference"))
    reference = time_reference(max(args.repeat, 10))
    rows.append(("reference workload (benchmarks/reference.py)", reference, "peer"))
    if args.cold:
        rows.extend(_cold_rows())

    table = Table(title="Analysis wall time, default study (same run for every row)")
    for col in ("what", "best [s]", "median [s]", "worst [s]", "target / note"):
        table.add_column(col)
    for name, t, note in rows:
        table.add_row(name, f"{min(t):.3f}", f"{statistics.median(t):.3f}", f"{max(t):.3f}", note)
    Console(width=120).print(table)
    report = statistics.median(rows[0][1])
    control = statistics.median(rows[3][1])
    # Each round's own ratio too: its two runs are seconds apart.
    per_round = sorted(r / c for r, c in zip(rows[0][1], rows[3][1], strict=True))
    print(
        f"quadctl report / import control (medians): {report / control:.2f} "
        f"(round by round: {per_round[0]:.2f}-{per_round[-1]:.2f}, median {statistics.median(per_round):.2f})"
    )
    ratio = statistics.median(warm) / statistics.median(reference)
    print(f"in-process report / reference workload (medians): {ratio:.2f}")


if __name__ == "__main__":
    main()
