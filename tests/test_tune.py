"""quadctl tune: the global search finds designs, cannot pass by changing the test, stays inside its bounds."""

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


DEFAULT = str(ROOT / "quadctl" / "studies" / "default.yaml")
FAST = "requirements.max_settling_time_s=1.1"  # the default settles in 1.193 s
POS = "controller.bryson.max_state.position[0]"
VEL = "controller.bryson.max_state.velocity[0]"


@pytest.mark.slow
def test_the_global_search_finds_the_design_a_local_search_missed(tmp_path: Path) -> None:
    # Issue: Powell from the nominal point ended at (0.1918, 0.9965), 1.13 s, FAIL. A 9 x 9 log grid over the
    # box has one passing cell on this study (0.141, 0.707: 1.083 s), so the feasible set is small.
    out = tmp_path / "tuned.yaml"
    args = ["tune", DEFAULT, "--set", FAST, "--tune", f"{POS}:0.02:1.0", "--tune", f"{VEL}:0.1:5.0", "--out", str(out)]
    res = runner.invoke(app, args)  # the default budget, 200
    assert res.exit_code == 0, res.output
    assert "space-filling points (scrambled Halton, seed 0)" in " ".join(res.output.split())
    import quadctl

    after = quadctl.load_study(out, overrides=[FAST]).report()
    assert after.passed
    ms = yaml.safe_load(out.read_text())["controller"]["bryson"]["max_state"]
    assert 0.02 <= ms["position"][0] <= 1.0 and 0.1 <= ms["velocity"][0] <= 5.0


def test_a_box_with_no_passing_design_is_exit_1_with_the_best_point_inside_it(tmp_path: Path) -> None:
    # Slow positions only (0.8-1 m of position error per unit weight): nothing settles in 1.1 s.
    out = tmp_path / "tuned.yaml"
    args = ["tune", DEFAULT, "--set", FAST, "--tune", f"{POS}:0.8:1.0", "--budget", "12", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 1, res.output
    value = yaml.safe_load(out.read_text())["controller"]["bryson"]["max_state"]["position"][0]
    assert 0.8 <= value <= 1.0
    assert "the local searches hit the budget before converging" in " ".join(res.output.split())


def test_tied_fields_move_together_and_the_study_keeps_its_comments(tmp_path: Path) -> None:
    study = tmp_path / "study.yaml"
    study.write_text(Path(DEFAULT).read_text())
    out = tmp_path / "tuned.yaml"
    tied = f"{POS},position[1]:0.05:0.5"
    res = runner.invoke(app, ["tune", str(study), "--tune", tied, "--budget", "6", "--out", str(out)])
    assert res.exit_code in (0, 1), res.output
    pos = yaml.safe_load(out.read_text())["controller"]["bryson"]["max_state"]["position"]
    assert pos[0] == pos[1] and 0.05 <= pos[0] <= 0.5 and pos[2] == 0.2
    before, after = study.read_text().splitlines(), out.read_text().splitlines()[1:]  # line 1: the tune note
    changed = [(a, b) for a, b in zip(before, after, strict=True) if a != b]
    assert len(changed) == 1 and "position:" in changed[0][0] and changed[0][1].endswith("# m")
    assert [ln for ln in before if ln.lstrip().startswith("#")] == [ln for ln in after if ln.lstrip().startswith("#")]


def test_tune_reports_progress_and_sweeps_on_the_process_pool() -> None:
    import quadctl
    from quadctl.explore.tune import parse_tune_field, tune

    sweep = "sweep={samples: 2, seed: 1, vary: {simulation.mismatch.mass_scale: {uniform: {low: 0.95, high: 1.05}}}}"
    st = quadctl.load_study(IDEAL, overrides=[sweep])
    seen: list[tuple[int, int]] = []
    res = tune(
        st,
        [parse_tune_field(f"{POS}:0.1:0.3", st)],
        budget=3,
        over_sweep=True,
        progress=lambda done, total: seen.append((done, total)),
        sweep_options={"executor": "process", "workers": 2},
    )
    assert seen and seen[-1] == (res.evaluations, 3)
    assert 0.1 <= res.values[POS] <= 0.3


def test_a_box_where_no_candidate_can_be_analysed_is_exit_2_naming_the_field() -> None:
    """Issue 30, item 5: ``--tune 'controller.rate_hz:-100:-10'`` was a TypeError, exit 3."""
    from pathlib import Path

    from typer.testing import CliRunner

    from quadctl.cli import app

    study = Path(__file__).resolve().parents[1] / "configs" / "tuning" / "slow_lqr.yaml"
    res = CliRunner().invoke(app, ["tune", str(study), "--tune", "controller.rate_hz:-100:-10", "--budget", "3"])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert "no candidate could be analysed" in err and "controller.rate_hz in [-100, -10]" in err and "\n" not in err
