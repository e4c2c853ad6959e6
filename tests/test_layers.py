"""The rooms of quadctl import one way (DESIGN.md): no module imports from a room above its own.

Every import is read from the source (module level, inside functions, and under TYPE_CHECKING alike), so a
lazy import cannot hide an upward dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "quadctl"

# DESIGN.md's order, lowest first: errors -> vehicle -> rotations -> plant -> linearize (with the resolvent a
# design and the margins both solve) -> controllers/ ->
# sim/ -> analysis/ -> study -> (explore/, bridge/, identify/) -> report, plots -> cli (with _warm, the
# build's compile ahead, which runs studies as the CLI does). The foundations (errors, validation, files,
# states, tables, the numba shim, named records) sit under everything.
LAYERS: list[tuple[str, ...]] = [
    (
        "quadctl.errors",
        "quadctl._numba",
        "quadctl._notice",
        "quadctl.validation",
        "quadctl.files",
        "quadctl.states",
        "quadctl.tables",
        "quadctl.named",
    ),
    ("quadctl.vehicle", "quadctl.rotations", "quadctl.distributions"),
    ("quadctl.plant",),
    ("quadctl.linearize", "quadctl.resolvent", "quadctl.metrics"),
    ("quadctl.controllers",),
    ("quadctl.sim",),
    ("quadctl.analysis",),
    ("quadctl.config", "quadctl.study"),
    ("quadctl.explore", "quadctl.bridge", "quadctl.identify", "quadctl.montecarlo", "quadctl.roa", "quadctl.tuning"),
    ("quadctl.report", "quadctl.summaries", "quadctl.plots", "quadctl.report_html"),
    ("quadctl.cli", "quadctl._warm"),
]


def _rank(module: str) -> int:
    best = None
    for rank, rooms in enumerate(LAYERS):
        for room in rooms:
            if (module == room or module.startswith(room + ".")) and (best is None or len(room) > best[1]):
                best = (rank, len(room))
    assert best is not None, f"{module} is in no room of LAYERS: add it where DESIGN.md puts it"
    return best[0]


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(source: str) -> list[tuple[int, str, tuple[str, ...]]]:
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.startswith("quadctl"):
            out.append((node.lineno, node.module, tuple(a.name for a in node.names)))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name, ()) for a in node.names if a.name.startswith("quadctl")]
    return out


def _upward(mod: str, source: str) -> list[str]:
    here = _rank(mod)
    found = []
    for line, target, names in _imports(source):
        # ``from quadctl import __version__`` reads the version only; any other name is a room.
        rooms = [f"quadctl.{n}" for n in names if n != "__version__"] if target == "quadctl" else [target]
        found += [f"{mod}:{line} imports {r}" for r in rooms if _rank(r) > here]
    return found


def test_no_module_imports_from_a_room_above_its_own() -> None:
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        mod = _module(path)
        if mod != "quadctl":  # the package's public names gather every room
            upward += _upward(mod, path.read_text(encoding="utf-8"))
    assert not upward, "\n".join(upward)


def test_the_check_sees_an_upward_import_however_it_is_written() -> None:
    lazy = "def f():\n    from quadctl.study import load_study\n"
    guarded = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import quadctl.cli\n"
    assert _upward("quadctl.plant", lazy) == ["quadctl.plant:2 imports quadctl.study"]
    assert _upward("quadctl.sim.loop", guarded) == ["quadctl.sim.loop:3 imports quadctl.cli"]
    assert _upward("quadctl.analysis.margins", "from quadctl import report\n") == [
        "quadctl.analysis.margins:1 imports quadctl.report"
    ]
    assert _upward("quadctl.study", "from quadctl import __version__\nfrom quadctl.plant import Quadrotor\n") == []
