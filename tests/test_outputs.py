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


# Issue 30, item 4: every file a command reads is an input, not only the study and the logs.
LOGS = [ROOT / "tests" / "data" / "crazyflie-flights" / n for n in ("log10", "log15", "log16")]


def _refused(res: object, target: Path, before: bytes) -> None:
    assert res.exit_code == 2, res.output  # type: ignore[attr-defined]
    err = res.stderr.strip()  # type: ignore[attr-defined]
    assert "one of this command's inputs" in err and "\n" not in err and "Traceback" not in err
    assert str(target.name) in err
    assert target.read_bytes() == before


def _study_on_vehicle_file(tmp_path: Path) -> tuple[Path, Path]:
    vehicle = tmp_path / "hexa.yaml"
    shutil.copy(ROOT / "configs" / "vehicles" / "hexa.yaml", vehicle)
    study = tmp_path / "study.yaml"
    shutil.copy(ROOT / "configs" / "hexa_lqr.yaml", study)
    text = study.read_text()
    assert "vehicle: vehicles/hexa.yaml" in text
    study.write_text(text.replace("vehicle: vehicles/hexa.yaml", "vehicle: hexa.yaml"))
    return study, vehicle


def test_a_report_cannot_replace_the_px4_parameter_file_the_study_reads(tmp_path: Path) -> None:
    for name in ("px4_default.yaml", "px4_default.params"):
        shutil.copy(ROOT / "configs" / "px4" / name, tmp_path / name)
    params = tmp_path / "px4_default.params"
    out = tmp_path / "px4_default.txt"
    shutil.copy(params, out)  # the params file under a report's name is the same check by path
    before = params.read_bytes()
    res = runner.invoke(app, ["report", str(tmp_path / "px4_default.yaml"), "-o", str(params)])
    assert res.exit_code == 2 and params.read_bytes() == before


def test_a_json_report_cannot_replace_a_static_studys_gain_file(tmp_path: Path) -> None:
    gains = tmp_path / "gains.json"
    assert runner.invoke(app, ["export", "--to", "json", "-o", str(gains)]).exit_code == 0
    study = tmp_path / "static.yaml"
    study.write_text("vehicle: crazyflie\ncontroller: {type: static, gain_file: gains.json}\n")
    _refused(
        runner.invoke(app, ["report", str(study), "--format", "json", "-o", str(gains)]), gains, gains.read_bytes()
    )


@pytest.mark.parametrize("command", ["export", "tune"])
def test_export_and_tune_cannot_replace_the_studys_vehicle_file(tmp_path: Path, command: str) -> None:
    study, vehicle = _study_on_vehicle_file(tmp_path)
    before = vehicle.read_bytes()
    if command == "export":
        args = ["export", str(study), "--to", "yaml", "-o", str(vehicle)]
    else:
        args = ["tune", str(study), "--tune", "controller.bryson.max_state.position[0]", "--budget", "3",
                "--out", str(vehicle)]  # fmt: skip
    _refused(runner.invoke(app, args), vehicle, before)


def test_identify_cannot_replace_its_base_vehicle(tmp_path: Path) -> None:
    base = tmp_path / "base.yaml"
    shutil.copy(ROOT / "configs" / "vehicles" / "hexa.yaml", base)
    res = runner.invoke(app, ["identify", *map(str, LOGS), "--vehicle", str(base), "-o", str(base)])
    _refused(res, base, base.read_bytes())


def test_px4_import_cannot_replace_its_vehicle(tmp_path: Path) -> None:
    vehicle = tmp_path / "v.yaml"
    shutil.copy(ROOT / "configs" / "vehicles" / "hexa.yaml", vehicle)
    params = ROOT / "configs" / "px4" / "px4_default.params"
    res = runner.invoke(app, ["px4", "import", str(params), "--vehicle", str(vehicle), "-o", str(vehicle)])
    _refused(res, vehicle, vehicle.read_bytes())


def test_plots_cannot_replace_a_file_the_study_reads_under_a_figures_name(tmp_path: Path) -> None:
    gains = tmp_path / "poles.png"  # a gain file (JSON) under the pole map's name
    assert runner.invoke(app, ["export", "--to", "json", "-o", str(tmp_path / "g.json")]).exit_code == 0
    shutil.move(tmp_path / "g.json", gains)
    study = tmp_path / "static.yaml"
    study.write_text("vehicle: crazyflie\ncontroller: {type: static, gain_file: poles.png}\nsteps: []\n")
    before = gains.read_bytes()
    res = runner.invoke(app, ["report", str(study), "--plots", str(tmp_path)])
    assert res.exit_code == 2, res.output
    assert "--plots" in res.stderr and "poles.png" in res.stderr
    assert gains.read_bytes() == before


def test_simulate_npz_is_written_atomically(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A write that fails (a full disk, here an error from the temporary file) leaves the old file."""
    import tempfile

    out = tmp_path / "run.npz"
    out.write_bytes(b"the old run")

    def full(*a: object, **k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(tempfile, "mkstemp", full)
    res = runner.invoke(app, ["simulate", str(ROOT / "configs" / "hummingbird_lqr.yaml"), "--npz", str(out)])
    assert res.exit_code == 2, res.output
    assert "--npz" in res.stderr and "unchanged" in res.stderr
    assert out.read_bytes() == b"the old run"


@pytest.mark.parametrize("suffix", [".svg", ".pdf", ".png"])
def test_simulate_plot_writes_the_format_its_name_says(tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"run{suffix}"
    res = runner.invoke(app, ["simulate", str(ROOT / "configs" / "hummingbird_lqr.yaml"), "--plot", str(out)])
    assert res.exit_code in (0, 1), res.output
    head = out.read_bytes()[:64]
    magic = {".svg": b"<?xml", ".pdf": b"%PDF", ".png": b"\x89PNG"}[suffix]
    assert head.startswith(magic), head


@pytest.mark.parametrize("option", [["--name", ""], ["--izz", "-1e-5"]])
def test_identify_validates_the_vehicle_before_it_replaces_a_file(tmp_path: Path, option: list[str]) -> None:
    out = tmp_path / "cf.yaml"
    out.write_text("name: the good old vehicle\n")
    res = runner.invoke(app, ["identify", *map(str, LOGS), *option, "--bootstrap", "10", "-o", str(out)])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert out.read_text() == "name: the good old vehicle\n"


def test_a_log_name_with_a_line_break_stays_inside_its_comment() -> None:
    from quadctl.identify.vehicle import _comment

    line = f"#   {_comment('log10' + chr(10) + 'mass: 5')}"
    assert "\n" not in line and line.endswith("log10\\nmass: 5")


def test_tune_out_keeps_the_set_overrides_it_tuned_with(tmp_path: Path) -> None:
    """``tune --set X --out F`` tuned the study with X; F must be that study (before: the file as read,
    so tune said PASS and the written study failed)."""
    import quadctl

    study = tmp_path / "slow.yaml"
    shutil.copy(ROOT / "configs" / "tuning" / "slow_lqr.yaml", study)
    out = tmp_path / "tuned.yaml"
    res = runner.invoke(app, [
        "tune", str(study), "--set", "simulation.duration=3.0", "--set", "requirements.max_settling_time_s=2.5",
        "--tune", "controller.bryson.max_state.position[0]", "--budget", "4", "--out", str(out),
    ])  # fmt: skip
    assert res.exit_code in (0, 1), res.output
    written = quadctl.load_study(out)
    assert written.spec.simulation.duration == 3.0
    assert written.spec.requirements.max_settling_time_s == 2.5
