"""Fail on a test that asserts on wall-clock time: speed belongs in benchmarks (benchmarks/), and a
test may bound work (samples, states, memory), never seconds, which vary 2x between days here and
more on a loaded machine.

    python scripts/check_wall_clock.py [FILE_OR_FOLDER ...]      # default: tests/ and notebooks/

An ``assert`` is flagged when it reads a clock (``time.time``, ``perf_counter``, ``monotonic``,
``process_time``, their ``_ns`` forms, ``datetime.now``) or a name assigned from an expression that
does. Exit 1 naming each ``file:line``, else 0.
"""

from __future__ import annotations

import ast
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLOCKS = {"time", "perf_counter", "monotonic", "process_time", "time_ns", "perf_counter_ns", "monotonic_ns", "now"}


def _reads_clock(node: ast.AST, timed: set[str]) -> bool:
    for sub in ast.walk(node):
        if isinstance(sub, ast.Call):
            f = sub.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in CLOCKS:
                return True
        if isinstance(sub, ast.Name) and sub.id in timed:
            return True
    return False


def offences(source: str, name: str) -> list[str]:
    """``name:line`` of every assert on wall-clock time in ``source`` (Python)."""
    tree = ast.parse(source)
    timed: set[str] = set()
    # Names assigned from a clock, to a fixed point (t0 = perf_counter(); dt = perf_counter() - t0).
    changed = True
    while changed:
        changed = False
        for node in ast.walk(tree):
            if isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)) and node.value is not None:
                if _reads_clock(node.value, timed):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    for t in targets:
                        for n in ast.walk(t):
                            if isinstance(n, ast.Name) and n.id not in timed:
                                timed.add(n.id)
                                changed = True
    return [f"{name}:{n.lineno}" for n in ast.walk(tree) if isinstance(n, ast.Assert) and _reads_clock(n.test, timed)]


def _sources(path: Path) -> list[tuple[str, str]]:
    if path.suffix == ".ipynb":
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        code = ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]
        # IPython magics are not Python: blank them so the rest parses.
        text = "\n".join(ln if not ln.lstrip().startswith(("%", "!")) else "" for c in code for ln in c.splitlines())
        return [(text, str(path))]
    return [(path.read_text(encoding="utf-8"), str(path))]


def main(argv: list[str]) -> int:
    targets = [Path(a) for a in argv] or [ROOT / "tests", ROOT / "notebooks"]
    files = [f for t in targets for f in ([t] if t.is_file() else sorted([*t.rglob("*.py"), *t.rglob("*.ipynb")]))]
    found = [o for f in files for text, name in _sources(f) for o in offences(text, name)]
    for o in found:
        print(f"{o}: an assertion on wall-clock time (speed belongs in benchmarks/; bound work instead)")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
