"""What a sweep may vary, checked before any work; --only's printed commands reproduce the sample."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from quadctl.cli import app
from quadctl.config import default_study_path

runner = CliRunner()


def _study(tmp_path: Path, vary: dict[str, object], samples: int = 20) -> Path:
    data = yaml.safe_load(default_study_path().read_text())
    data["sweep"] = {"samples": samples, "seed": 1, "vary": vary}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize(
    ("vary", "words"),
    [
        # Was silently ignored ("PASS 20/20", exit 0).
        ({"requirements.min_damping": {"uniform": {"low": 0.9, "high": 0.99}}}, "is not a field a sweep varies"),
        # Marked every sample invalid and printed "PASS: 0 of 20", exit 0.
        ({"steps[0].size": {"uniform": {"low": 0.1, "high": 1.0}}}, "is not a field a sweep varies"),
        ({"simulation.duration": {"uniform": {"low": 1.0, "high": 2.0}}}, "is not a field a sweep varies"),
        # Sample 0 draws a valid mass scale; a later sample draws a negative one.
        ({"simulation.mismatch.mass_scale": {"normal": {"mean": 0.3, "std": 0.5}}}, "which is not valid there"),
    ],
)
def test_fields_outside_the_world_and_invalid_draws_are_exit_2_before_any_work(
    tmp_path: Path, vary: dict[str, object], words: str
) -> None:
    res = runner.invoke(app, ["sweep", str(_study(tmp_path, vary))])
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "\n" not in line and f"sweep.vary.{next(iter(vary))}" in line and words in line, line
    if "not valid there" in words:
        assert "sample " in line and "sample 0 " not in line  # the first invalid sample is named


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--workers", "0"], "--workers: must be a whole number from 1 to 1024"),
        (["--workers", "-3"], "--workers: must be a whole number from 1 to 1024"),
        (["--workers", "100000"], "--workers: must be a whole number from 1 to 1024"),
        (["--chunk-size", "0"], "--chunk-size: must be a whole number from 1"),
    ],
)
def test_nonsense_worker_and_chunk_counts_are_exit_2(tmp_path: Path, args: list[str], words: str) -> None:
    study = _study(tmp_path, {"simulation.mismatch.mass_scale": {"uniform": {"low": 0.95, "high": 1.05}}}, 4)
    res = runner.invoke(app, ["sweep", str(study), "--executor", "process", *args])
    assert res.exit_code == 2 and words in res.stderr, res.output


def test_workers_are_bounded_by_cpus_and_samples(tmp_path: Path) -> None:
    import os

    study = _study(tmp_path, {"simulation.mismatch.mass_scale": {"uniform": {"low": 0.95, "high": 1.05}}}, 2)
    res = runner.invoke(app, ["sweep", str(study), "--executor", "process", "--workers", "64", "--format", "json"])
    assert res.exit_code in (0, 1), res.output
    assert json.loads(res.stdout)["executor"]["workers"] == min(2, os.cpu_count() or 1)


def test_only_prints_commands_that_reproduce_the_samples_verdict(tmp_path: Path) -> None:
    # The study has no initial_offset: the printed --set 'simulation.initial_offset.position[0]=...' used to fail
    # ("'0' is not an index of a list of 0").
    vary = {
        "simulation.initial_offset.position[0]": {"uniform": {"low": -0.5, "high": 0.5}},
        "simulation.mismatch.mass_scale": {"normal": {"mean": 1.0, "std": 0.05}},
    }
    study = _study(tmp_path, vary)
    one = runner.invoke(app, ["sweep", str(study), "--only", "3", "--format", "json"])
    assert one.exit_code in (0, 1), one.output
    sample = json.loads(one.stdout)
    text = runner.invoke(app, ["sweep", str(study), "--only", "3"]).stdout
    command = next(line for line in text.splitlines() if line.startswith("its steps as a single study:"))
    args = shlex.split(command.split(":", 1)[1])[2:]  # after "quadctl report"
    rep = runner.invoke(app, ["report", *args, "--format", "json"])
    assert rep.exit_code in (0, 1), rep.output
    report = json.loads(rep.stdout)
    assert report["verdict"] == sample["linear"]["verdict"]
    pm = min(m["phase_margin_deg"] for m in report["margins"].values())
    assert pm == pytest.approx(sample["linear"]["phase_margin_deg"], abs=1e-6)
    assert report["passed"] == sample["success"]  # this sample's recovery is fine, so the two agree
