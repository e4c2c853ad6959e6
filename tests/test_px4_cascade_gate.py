"""Gates on the cascade's own loops (``requirements.cascade``): report, sweep and tune all check them.

The stock PX4 tune (configs/px4/px4_default.params) on the px4-quadx vehicle: its yaw attitude loop has
PM 37.1 deg and GM +5.8 dB (measured), the other loops 50 deg / 11 dB or more.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app
from quadctl.controllers.px4.params import read_params

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "configs" / "px4" / "px4_default.yaml"
GATE = "requirements.cascade={attitude: {min_gain_margin_db: 6}}"
# The stock tune's yaw axis has PM 18.0 deg broken at the mixer's input (tests/test_axis_margins.py), below the
# shipped study's 30 deg: the gate tests set that requirement where the axis meets it, so the gate is what fails.
AXIS_PM = "requirements.min_phase_margin_deg=15"
runner = CliRunner()


@pytest.mark.slow
def test_a_gate_the_stock_yaw_attitude_loop_misses_fails_the_report_in_every_format(tmp_path: Path) -> None:
    rep = quadctl.load_study(STUDY, overrides=[GATE, AXIS_PM]).report()
    req = next(r for r in rep.requirements if r.name == "cascade.attitude.min_gain_margin_db")
    assert not req.passed and req.value == pytest.approx(5.8, abs=0.05) and req.reason == "yaw, gain increase"
    assert all(r.passed for r in rep.requirements if r is not req)  # the gate alone fails the shipped study
    assert rep.exit_code == 1
    # Only roll and pitch gated: the same loop passes (+11.4 dB).
    from quadctl.analysis.requirements import check_requirements
    from quadctl.analysis.setup import Requirements

    lim = Requirements(cascade={"attitude": {"min_gain_margin_db": 6, "axes": ["roll", "pitch"]}})
    (rp,) = check_requirements(lim, None, rep.margins, (), rep.verdict, rep.cascade)
    assert rp.passed and rp.value == pytest.approx(11.38, abs=0.01)
    assert rp.reason in ("roll, gain increase", "pitch, gain increase")  # equal to round-off on this quad X
    import io

    from rich.console import Console

    from quadctl import report as render
    from quadctl.report_html import to_html

    buf = io.StringIO()
    render.print_text(rep, Console(file=buf, width=200))
    for text in (buf.getvalue(), render.to_markdown(rep), to_html(rep)):
        assert "cascade.attitude.min_gain_margin_db" in text
    row = next(r for r in json.loads(render.to_json(rep))["requirements"] if r["name"] == req.name)
    assert row["passed"] is False and row["limit"] == 6.0 and row["value"] == pytest.approx(5.8, abs=0.05)
    res = runner.invoke(
        app, ["report", str(STUDY), "--set", GATE, "--set", AXIS_PM, "--format", "json", "-o", str(tmp_path / "r.json")]
    )
    assert res.exit_code == 1, res.output


def test_the_gate_fails_every_sample_of_a_sweep() -> None:
    sweep = "sweep={samples: 3, seed: 1, vary: {simulation.mismatch.mass_scale: {uniform: {low: 0.98, high: 1.02}}}}"
    res = quadctl.sweep(quadctl.load_study(STUDY, overrides=[GATE, AXIS_PM, sweep]))
    assert res.n_samples == 3 and res.success_rate == 0.0
    # The gate is what fails each sample: its runs are fine and nothing else is named.
    assert all(s.reason == "cascade.attitude.min_gain_margin_db" and s.status == "ok" for s in res.samples)


def test_tune_meets_the_gate_by_moving_the_yaw_gain(tmp_path: Path) -> None:
    study = tmp_path / "s.yaml"
    data = yaml.safe_load(STUDY.read_text())
    data["controller"]["params"] = dict(read_params(ROOT / "configs/px4/px4_default.params").values)
    data["requirements"] = {"cascade": {"attitude": {"min_gain_margin_db": 6.5}}}
    data["steps"] = [{"axis": "yaw", "size_deg": 30.0}]  # what the yaw gain moves; one step keeps it quick
    data["simulation"]["duration"] = 4.0
    study.write_text(yaml.safe_dump(data, sort_keys=False))
    assert quadctl.load_study(study).report().exit_code == 1
    out = tmp_path / "tuned.yaml"
    args = ["tune", str(study), "--tune", "controller.params.MC_YAW_P:0.5:2.8", "--budget", "8", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    after = quadctl.load_study(out).report()
    req = next(r for r in after.requirements if r.name == "cascade.attitude.min_gain_margin_db")
    assert req.passed and req.value is not None and req.value >= 6.5
    assert quadctl.load_study(out).spec.controller.params["MC_YAW_P"] < 2.8


def test_a_gate_on_a_controller_without_cascade_loops_is_exit_2() -> None:
    res = runner.invoke(app, ["report", "--set", GATE])
    assert res.exit_code == 2
    assert "requirements.cascade" in res.stderr and "\n" not in res.stderr.strip()


def test_an_axis_that_is_not_the_loops_is_exit_2() -> None:
    res = runner.invoke(app, ["report", str(STUDY), "--set", "requirements.cascade={velocity: {axes: [yaw]}}"])
    assert res.exit_code == 2
    assert "velocity.axes" in res.stderr and "x, y, z" in res.stderr
