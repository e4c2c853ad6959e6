"""No input is lost: an output that is one of the command's inputs is refused, and a failed write leaves
the old file intact."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadctl.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


@pytest.fixture
def study(tmp_path: Path) -> Path:
    p = tmp_path / "study.yaml"
    shutil.copy(ROOT / "configs" / "teaching" / "ideal_motor_lqr.yaml", p)
    return p


@pytest.mark.parametrize(
    "args",
    [
        ["export", "{s}", "--to", "yaml", "-o", "{s}"],
        ["tune", "{s}", "--tune", "controller.bryson.max_state.position[0]", "--budget", "3", "--out", "{s}"],
    ],
)
def test_an_output_that_is_the_commands_own_study_is_refused(study: Path, args: list[str]) -> None:
    before = study.read_bytes()
    res = runner.invoke(app, [a.replace("{s}", str(study)) for a in args])
    assert res.exit_code == 2, res.output
    assert "one of this command's inputs" in res.stderr and "\n" not in res.stderr.strip()
    assert study.read_bytes() == before


def test_the_px4_export_cannot_overwrite_the_studys_own_parameter_file(tmp_path: Path) -> None:
    for name in ("px4_default.yaml", "px4_default.params"):
        shutil.copy(ROOT / "configs" / "px4" / name, tmp_path / name)
    params = tmp_path / "px4_default.params"
    before = params.read_bytes()
    res = runner.invoke(app, ["export", str(tmp_path / "px4_default.yaml"), "--to", "px4", "-o", str(params)])
    assert res.exit_code == 2, res.output
    assert params.read_bytes() == before


def test_a_failed_write_leaves_the_old_file_whole_and_says_so_in_one_line(tmp_path: Path) -> None:
    """A file-size limit stands in for a full disk: the 2 KB header cannot be written, the old one stays."""
    keep = tmp_path / "keep.h"
    keep.write_text("/* the good old header */\n" * 40)
    before = keep.read_bytes()
    code = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (200, 200))\n"
        "from quadctl.cli import main\n"
        f"sys.argv = ['quadctl', 'export', '--to', 'c-header', '-o', {str(keep)!r}]\n"
        "main()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith("error: --output") and "unchanged" in line and "Traceback" not in proc.stderr
    assert keep.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.h"]  # no temporary file left behind


def test_replacing_an_existing_output_is_said(tmp_path: Path) -> None:
    out = tmp_path / "gains.yaml"
    first = CliRunner().invoke(app, ["export", "--to", "yaml", "-o", str(out)])
    assert first.exit_code == 0 and f"wrote {out}" in first.stderr and "replaced" not in first.stderr
    again = CliRunner().invoke(app, ["export", "--to", "yaml", "-o", str(out)])
    assert again.exit_code == 0 and f"wrote {out} (replaced the file that was there)" in again.stderr
