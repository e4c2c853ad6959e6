"""quadctl tune cannot pass by changing the test, and stays inside its bounds (issue: a design loop)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from quadctl.cli import app

ROOT = Path(__file__).resolve().parents[1]
IDEAL = str(ROOT / "configs" / "teaching" / "ideal_motor_lqr.yaml")
runner = CliRunner()


@pytest.mark.parametrize(
    "field",
    ["requirements.max_settling_time_s", "simulation.duration", "steps[0].size", "vehicle.mass",
     "simulation.mismatch.mass_scale:0.5:2"],
)  # fmt: skip
def test_tuning_the_test_instead_of_the_design_is_refused_naming_the_field(field: str) -> None:
    res = runner.invoke(app, ["tune", IDEAL, "--tune", field, "--budget", "5"])
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert "\n" not in line and f"--tune {field.split(':')[0]}" in line and "only design fields" in line


def test_the_tuned_value_stays_inside_its_bounds_when_the_start_is_outside(tmp_path: Path) -> None:
    # Issue: `--tune ...position[0]:3:10` on a passing study exited 0 and wrote the start, 0.1937.
    out = tmp_path / "tuned.yaml"
    res = runner.invoke(
        app,
        ["tune", IDEAL, "--tune", "controller.bryson.max_state.position[0]:3:10", "--budget", "10", "--out", str(out)],
    )
    assert res.exit_code in (0, 1), res.output
    value = yaml.safe_load(out.read_text())["controller"]["bryson"]["max_state"]["position"][0]
    assert 3 <= value <= 10
