"""Suite-wide collection rules (this file sits at the root so that they reach notebooks/ as well as tests/)."""

from __future__ import annotations

from pathlib import Path

import pytest

#: The tests measured slow (tests/slow.txt: seconds, node id).
SLOW_LIST = Path(__file__).resolve().parent / "tests" / "slow.txt"


def measured_slow() -> set[str]:
    """The node ids tests/slow.txt lists."""
    lines = SLOW_LIST.read_text(encoding="utf-8").splitlines()
    return {line.split()[1] for line in lines if line.strip() and not line.startswith("#")}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Marks ``slow`` the notebooks (executed by nbmake, seconds each) and the tests tests/slow.txt lists, so
    that ``pytest -m "not slow"`` is the quick set (a hook in tests/conftest.py never saw the notebooks: a
    conftest reaches only the folder it sits in)."""
    slow = measured_slow()
    for item in items:
        if item.nodeid.endswith(".ipynb") or ".ipynb::" in item.nodeid or item.nodeid in slow:
            item.add_marker(pytest.mark.slow)
