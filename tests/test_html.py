"""The HTML report: self-contained, and it renders in a real browser (headless Chromium)."""

from __future__ import annotations

import re
import shutil
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadctl.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("html") / "report.html"
    t0 = time.perf_counter()
    res = runner.invoke(app, ["report", "--format", "html", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert time.perf_counter() - t0 < 30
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


def test_the_page_renders_in_headless_chromium(page: Path, tmp_path: Path) -> None:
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
            sizes = tab.eval_on_selector_all(
                "figure svg",
                "els => els.map(e => { const r = e.getBoundingClientRect(); return [r.width, r.height]; })",
            )
            shot = tmp_path / "report.png"
            tab.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    assert errors == []
    assert len(sizes) == 8 and all(w > 100 and h > 100 for w, h in sizes), sizes
    assert shot.stat().st_size > 10_000
