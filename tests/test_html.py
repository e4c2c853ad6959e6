"""The HTML report: self-contained, and it renders in a real browser (headless Chromium)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from quadctl.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("html") / "report.html"
    res = runner.invoke(app, ["report", "--format", "html", "-o", str(out)])
    assert res.exit_code == 0, res.output
    return out


def test_the_page_is_self_contained(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "<script" not in text.lower()
    # Nothing to fetch: no stylesheet, image or font from elsewhere (SVG namespace URIs are names, not fetches).
    assert not re.search(r"""(src|href)\s*=\s*["']https?:""", text)
    assert "<link" not in text.lower() and "@import" not in text
    assert text.count("<svg") == 8  # poles, three steps, four Bode plots
    for title in ("Requirements", "Closed-loop modes", "Margins", "Steps", "Gain K"):
        assert title in text
    assert "PASS: stable" in text


def _browser() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def _render(page: Path, shot: Path, *, unfold: bool) -> dict[str, Any]:
    """Open ``page`` in headless Chromium, screenshot it whole, and measure it (skips without a browser)."""
    exe = _browser()
    if exe is None:
        pytest.skip("no Chromium on this machine (.ci/run installs the OS package where it can)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is part of the test extra")
    errors: list[str] = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=exe,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run"],
        )  # fmt: skip
        try:
            tab = browser.new_page(viewport={"width": 1280, "height": 900})
            tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            tab.on("pageerror", lambda e: errors.append(str(e)))
            tab.on("requestfailed", lambda r: errors.append(f"request failed: {r.url}"))
            tab.goto(page.as_uri(), wait_until="load")
            height = tab.evaluate("document.documentElement.scrollHeight")
            toc = tab.eval_on_selector_all("nav.toc a", "els => els.map(e => e.getAttribute('href'))")
            targets = [tab.locator(h).count() for h in toc]
            if unfold:
                tab.evaluate("document.querySelectorAll('details').forEach(d => d.open = true)")
            sizes = tab.eval_on_selector_all(
                "figure svg",
                "els => els.map(e => { const r = e.getBoundingClientRect(); return [r.width, r.height]; })",
            )
            tab.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    return {"errors": errors, "height": height, "toc": toc, "targets": targets, "sizes": sizes}


def test_the_page_renders_in_headless_chromium(page: Path, tmp_path: Path) -> None:
    shot = tmp_path / "report.png"
    seen = _render(page, shot, unfold=True)
    assert seen["errors"] == []
    sizes = seen["sizes"]
    assert len(sizes) == 8 and all(w > 100 and h > 100 for w, h in sizes), sizes
    assert shot.stat().st_size > 10_000


@pytest.mark.slow
def test_the_px4_report_has_a_table_of_contents_and_folds_its_long_sections(tmp_path: Path) -> None:
    # The stock PX4 tune on the Gazebo Iris, straight from the SITL log: 16 Bode plots, 40 filter registers.
    root = Path(__file__).resolve().parents[1]
    study = tmp_path / "iris.yaml"
    log = root / "tests" / "data" / "px4-logs" / "sample_px4_events.ulg"
    assert runner.invoke(app, ["px4", "import", str(log), "--vehicle", "iris", "-o", str(study)]).exit_code == 0
    out = tmp_path / "px4.html"
    res = runner.invoke(app, ["report", str(study), "--format", "html", "-o", str(out)])
    assert res.exit_code in (0, 1), res.output
    text = out.read_text(encoding="utf-8")
    assert '<nav class="toc">' in text and "<script" not in text.lower()
    shot = tmp_path / "px4.png"
    seen = _render(out, shot, unfold=False)
    assert seen["errors"] == []
    # Every section is in the contents and every link lands on its section.
    assert len(seen["toc"]) == text.count("<section ") >= 8 and all(n == 1 for n in seen["targets"]), seen
    assert "#fig-bode" in seen["toc"] and "#fig-pole" in seen["toc"]
    # Folded by default: the Bode plots and the gain table. The page was 21,000 px before they folded.
    folded = [s for s in text.split("<section ") if "<details open>" not in s[:200]][1:]
    assert any("Bode" in s[:300] for s in folded) and any("Gain K" in s[:300] for s in folded)
    assert seen["height"] < 12_000, seen["height"]
    assert shot.stat().st_size > 10_000
