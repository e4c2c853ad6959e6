"""Suite-wide rules (this file sits at the root so that they reach notebooks/ as well as tests/): the package
under test is this checkout's, the slow mark, and the kernels compiled once before the workers start."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent

#: The tests measured slow (tests/slow.txt: seconds, node id).
SLOW_LIST = ROOT / "tests" / "slow.txt"


def measured_slow() -> set[str]:
    """The node ids tests/slow.txt lists."""
    lines = SLOW_LIST.read_text(encoding="utf-8").splitlines()
    return {line.split(None, 1)[1].strip() for line in lines if line.strip() and not line.startswith("#")}


#: Every node id this session collected, before ``-m``/``-k`` deselect any (read by tests/test_style.py).
COLLECTED = pytest.StashKey[frozenset[str]]()


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Marks ``slow`` the notebooks (executed by nbmake, seconds each) and the tests tests/slow.txt lists, so
    that ``pytest -m "not slow"`` is the quick set (a hook in tests/conftest.py never saw the notebooks: a
    conftest reaches only the folder it sits in)."""
    config.stash[COLLECTED] = frozenset(item.nodeid for item in items)
    slow = measured_slow()
    for item in items:
        if item.nodeid.endswith(".ipynb") or ".ipynb::" in item.nodeid or item.nodeid in slow:
            item.add_marker(pytest.mark.slow)


def pytest_configure(config: pytest.Config) -> None:
    """Every process the suite starts imports this checkout's quadctl: a notebook's kernel runs in
    notebooks/ and a subprocess test may run elsewhere, where ``import quadctl`` would find the installed
    package instead (another checkout's, for an editable install of it, which then compiled its own kernels
    beside the suite: notebook 01 took 36 s where it takes 8)."""
    path = os.environ.get("PYTHONPATH", "")
    if str(ROOT) not in path.split(os.pathsep):
        os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), path) if p)


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the kernels once, before xdist's workers start (``quadctl._warm``): each worker would otherwise
    compile the same kernels at once, and a subprocess a test starts before they were cached again. Nothing
    when they are cached; a failure here is left to the tests that need the kernels to report."""
    if hasattr(session.config, "workerinput") or session.config.option.collectonly:
        return
    subprocess.run([sys.executable, "-m", "quadctl._warm"], cwd=ROOT, check=False)
