"""The code base stays ruff clean (lint and format). mypy runs in CI as its own step (``.ci/run``), not in
the suite: a cold type check took 75 s of it, the same check CI runs again right after."""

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


def test_every_test_the_slow_list_names_exists(request: pytest.FixtureRequest) -> None:
    """tests/slow.txt marks tests slow by node id: a renamed or removed test must leave it too, or the quick
    set would silently grow back. The names are looked up in this session's collection before ``-m`` or
    ``-k`` deselected any (every xdist worker collects the whole suite); a file this session did not collect
    is collected in a subprocess."""
    import sys

    from conftest import COLLECTED, measured_slow

    listed = measured_slow()
    session = set(request.config.stash[COLLECTED])
    files = {nodeid.split("::", 1)[0] for nodeid in session}
    elsewhere = sorted({name.split("::", 1)[0] for name in listed} - files)
    collected = set(session)
    if elsewhere:
        out = subprocess.run(
            [sys.executable, "-m", "pytest", "--collect-only", "-q", "-o", "addopts=", "-p", "no:cacheprovider",
             *elsewhere],
            capture_output=True, text=True, check=False, cwd=ROOT,
        )  # fmt: skip
        collected |= {line for line in out.stdout.splitlines() if "::" in line}
    assert sorted(listed - collected) == [], out.stderr if elsewhere else ""


def test_a_process_the_suite_starts_anywhere_imports_this_checkout(tmp_path: Path) -> None:
    """A notebook's kernel (run in notebooks/) or a subprocess run from another folder tests this checkout's
    quadctl, not whichever one is installed (the root conftest.py puts the checkout on PYTHONPATH)."""
    import sys

    code = "import quadctl; print(quadctl.__file__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert Path(out.stdout.strip()).resolve() == ROOT / "quadctl" / "__init__.py"
