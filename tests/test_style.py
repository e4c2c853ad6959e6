"""The code base stays ruff clean (lint and format) and type-checks under mypy."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("args", [["check", "."], ["format", "--check", "."]])
def test_ruff(args: list[str]) -> None:
    ruff = shutil.which("ruff")
    assert ruff, "ruff is part of the test extra"
    proc = subprocess.run([ruff, *args], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.slow
def test_mypy_holds_the_package() -> None:
    """Type checks on the package, as configured in pyproject.toml ([tool.mypy])."""
    mypy = shutil.which("mypy")
    assert mypy, "mypy is part of the test extra"
    proc = subprocess.run([mypy], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_no_test_or_notebook_asserts_on_wall_clock_time() -> None:
    """Issue 30, item 6: speed is measured in benchmarks; .ci/run runs the same check as its own step."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("check_wall_clock", ROOT / "scripts" / "check_wall_clock.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main([]) == 0
    # The check sees each way a wall-clock assertion is written.
    caught = [
        "import time\nt0 = time.perf_counter()\nassert time.perf_counter() - t0 < 5\n",
        "from time import perf_counter\nt0 = perf_counter()\nelapsed = perf_counter() - t0\nassert elapsed < 10\n",
        "import time\nstart = time.time()\nx = 1\nassert time.time() - start < 1, 'slow'\n",
    ]
    for src in caught:
        assert mod.offences(src, "t.py"), src
    assert not mod.offences("import time\nt0 = time.perf_counter()\nassert 1 + 1 == 2\n", "t.py")


@pytest.mark.slow
def test_every_test_the_slow_list_names_exists() -> None:
    """tests/slow.txt marks tests slow by node id: a renamed or removed test must leave it too, or the quick
    set would silently grow back."""
    import sys

    from conftest import measured_slow

    out = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-o", "addopts=", "-p", "no:cacheprovider", "tests"],
        capture_output=True, text=True, check=False, cwd=ROOT,
    )  # fmt: skip
    collected = {line for line in out.stdout.splitlines() if "::" in line}
    assert collected, out.stderr
    assert sorted(measured_slow() - collected) == []
