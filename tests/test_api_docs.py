"""The API reference (docs/build_api.py, pdoc): built without warnings, an entry for every public name, and
no link or reference that points at nothing; the checker itself finds each kind of fault."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _builder() -> ModuleType:
    spec = importlib.util.spec_from_file_location("build_api", ROOT / "docs" / "build_api.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_the_readme_s_command_builds_the_reference_without_a_problem(tmp_path: Path, capsys) -> None:
    import quadctl

    api = _builder()
    assert api.main(["-o", str(tmp_path)]) == 0, capsys.readouterr().err
    page = (tmp_path / "quadctl.html").read_text(encoding="utf-8")
    for name in ("Setup.design_model", "Setup.input_model", "StabilityReport", "load_study", "loops"):
        assert f'id="{name}"' in page, name
    assert api.missing_names(tmp_path, list(quadctl.__all__)) == []
    # numpydoc sections are rendered, not left as underlined text.
    assert '<h6 id="parameters">Parameters</h6>' in page and "----------" not in page
    assert (tmp_path / "quadctl" / "controllers" / "spec.html").exists()
    assert not (tmp_path / "quadctl" / "montecarlo.html").exists()  # a deprecated alias is not documented
    assert 'pip install ".[docs]" && python docs/build_api.py' in (ROOT / "README.md").read_text()


def test_the_checker_names_a_missing_page_a_missing_anchor_and_an_unlinked_reference(tmp_path: Path) -> None:
    api = _builder()
    (tmp_path / "quadctl").mkdir()
    (tmp_path / "quadctl.html").write_text(
        '<section id="Setup"><a href="quadctl/sim.html#simulate">ok</a> <a href="#Setup">self</a>'
        '<a href="quadctl/gone.html">gone</a> <a href="#Nowhere">x</a> <a href="https://example.org/#y">web</a>'
        '<code><a href="#Setup">quadctl.Setup</a></code> <code>quadctl.analysis._private</code></section>'
    )
    (tmp_path / "quadctl" / "sim.html").write_text('<div id="simulate"></div><a href="../quadctl.html#Setup">up</a>')
    assert api.broken_links(tmp_path) == [
        "quadctl.html: quadctl/gone.html (no such page)",
        "quadctl.html: #Nowhere (no such anchor)",
    ]
    assert api.unresolved_references(tmp_path) == [
        "quadctl.html: quadctl.analysis._private (a reference to nothing the reference documents)"
    ]
    assert api.missing_names(tmp_path, ["Setup", "simulate"]) == ["simulate"]


def test_the_documented_modules_are_the_public_ones() -> None:
    mods = _builder().documented_modules()
    assert mods[0] == "quadctl" and "quadctl.controllers.lag" in mods and "quadctl.study" in mods
    assert not any(part.startswith("_") for m in mods for part in m.split("."))
    assert "quadctl.montecarlo" not in mods and "quadctl.controllers.px4_params" not in mods


def test_the_readme_s_first_study_in_python_runs_as_written(monkeypatch, capsys) -> None:
    """The README's ``## Python`` block, executed from the checkout's root as a user would paste it."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("\n## Python\n", 1)[1].split("```python\n", 1)[1].split("\n```", 1)[0]
    monkeypatch.chdir(ROOT)
    exec(compile(block, "README.md (## Python)", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "stable True"
    assert "lagged_u1" in out[-1] and "int_x" in out[-1]
