"""`quadctl linearize` and the README Quickstart."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadctl.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def test_linearize_json() -> None:
    res = runner.invoke(
        app,
        [
            "linearize",
            "hummingbird",
            "--position",
            "0",
            "0",
            "1",
            "--yaw",
            "0.5",
            "--inputs",
            "wrench",
            "--format",
            "json",
        ],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["controllable"] is True and data["controllability_rank"] == 12
    assert len(data["A"]) == 12 and len(data["B"][0]) == 4
    assert data["equilibrium"]["x"][2] == 1.0 and data["equilibrium"]["x"][5] == 0.5
    assert {s["name"] for s in data["subsystems"]} == {"x-y-phi-theta", "z", "psi"}


def test_linearize_text() -> None:
    res = runner.invoke(app, ["linearize", "px4-quadx"])
    assert res.exit_code == 0, res.output
    assert "controllability rank: 12 of 12" in res.stdout
    assert "x-theta <- My" in res.stdout


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["linearize", "nosuchquad"], "unknown vehicle preset"),
        (["linearize", "missing.yaml"], "file not found"),
        (["linearize", "--yaw", "abc"], "yaw"),
        (["linearize", "--inputs", "torques"], "inputs"),
        (["linearize", "--position", "1", "2"], "position"),
    ],
)
def test_linearize_bad_arguments_exit_2(args: list[str], words: str) -> None:
    res = runner.invoke(app, args)
    assert res.exit_code == 2
    assert words in res.output
    assert "Traceback" not in res.output


def test_bad_vehicle_file_one_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\nmass: -1\n")
    proc = subprocess.run([sys.executable, "-m", "quadctl.cli", "linearize", str(p)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "vehicle.mass" in proc.stderr
    assert "Traceback" not in proc.stderr


def quickstart_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = text.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```(?:bash|sh|console)?\n(.*?)```", quick, re.S)
    return [ln.strip() for b in blocks for ln in b.splitlines() if ln.strip() and not ln.strip().startswith("#")]


def test_readme_quickstart_is_two_commands_and_ci_runs_them() -> None:
    cmds = quickstart_commands()
    assert len(cmds) == 2
    assert cmds[0].startswith("pip install . && quadctl ")
    assert cmds[1].startswith('pip install ".[test]" && ')
    ci = (ROOT / ".ci" / "run").read_text()
    assert "## Quickstart" in ci and 'bash -c "${CMDS[1]}"' in ci


def test_readme_main_job_runs() -> None:
    # The install half is exercised by .ci/run in a fresh venv; here run the job itself.
    job = quickstart_commands()[0].split("&&", 1)[1].strip()
    argv = shlex.split(job)
    assert argv[0] == "quadctl"
    proc = subprocess.run(
        [sys.executable, "-m", "quadctl.cli", *argv[1:]], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert proc.returncode == 0, proc.stderr


def test_top_level_api_is_exported() -> None:
    import quadctl

    for name in (
        "simulate",
        "simulate_batch",
        "load_study",
        "build_controller",
        "Quadrotor",
        "linearize",
        "load_vehicle",
        "SimResult",
        "StabilityReport",
        "initial_state",
        "Disturbance",
        "Mismatch",
    ):
        assert getattr(quadctl, name) is not None
    study = quadctl.load_study()
    res = quadctl.simulate(study.plant, study.build_controller(), study.equilibrium, 0.1)
    assert res.ok
