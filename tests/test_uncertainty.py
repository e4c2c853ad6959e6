"""The design judged over the identified uncertainty: the box from the vehicle's ``uncertainty`` block, the worst
case of each margin and of the damping over it, the pass fraction and its scenario bound."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.analysis.summary import loop_summary
from quadctl.cli import app
from quadctl.config import default_study_path
from quadctl.explore.uncertainty import FIGURES, UncertaintyBox, figures, judged_report, scenario_bound

runner = CliRunner()


def _study(**over: object) -> dict:
    """The default study (the lag-aware LQR on the measured Crazyflie) without its flown steps, judged over the
    crazyflie preset's identified uncertainty."""
    data = yaml.safe_load(default_study_path().read_text())
    data["steps"] = []
    req = data["requirements"]
    data["requirements"] = {k: req[k] for k in ("min_damping", "min_phase_margin_deg", "min_gain_margin_db",
                                                "min_delay_margin_s")}  # fmt: skip
    data["uncertainty"] = {"from": "identification", "samples": 20}
    data.update(over)
    return data


@pytest.fixture(scope="module")
def judged() -> quadctl.StabilityReport:
    return judged_report(quadctl.load_study(_study()))


def _flown_on(values: dict[str, float]) -> dict[str, float]:
    """The figures ``quadctl report`` gives for the study flown (``simulation.mismatch``) on ``values``."""
    v = quadctl.load_vehicle("crazyflie").spec.identified_values()
    data = _study()
    del data["uncertainty"]
    data["simulation"]["mismatch"] = {
        "inertia_scale": [values["inertia_xx"] / v["inertia_xx"], values["inertia_yy"] / v["inertia_yy"],
                          values["inertia_zz"] / v["inertia_zz"]],
        "k_moment_scale": values["yaw_moment_per_thrust"] / v["yaw_moment_per_thrust"],
        "motor_time_constant": values["motor_time_constant"],
    }  # fmt: skip
    return figures(loop_summary(quadctl.load_study(data).setup))


def test_the_worst_case_is_no_better_than_any_corner_of_the_box(judged: quadctl.StabilityReport) -> None:
    """Each of the 32 corners flown as its own study (simulation.mismatch): none is worse than the worst case."""
    u = judged.uncertainty
    assert u is not None and u.box.names == ("motor_time_constant", "inertia_xx", "inertia_yy", "inertia_zz",
                                             "yaw_moment_per_thrust")  # fmt: skip
    corners = [dict(zip(u.box.names, np.where(np.array(c) > 0, u.box.high, u.box.low), strict=True))
               for c in itertools.product((0, 1), repeat=len(u.box.names))]  # fmt: skip
    worst_corner = {name: math.inf for name in FIGURES}
    for c in corners:
        fig = _flown_on(c)
        for name in FIGURES:
            worst_corner[name] = min(worst_corner[name], fig[name])
    for name in FIGURES:
        assert u.worst.values[name] <= worst_corner[name] + 1e-9 * abs(worst_corner[name]), name
    # Every point of the search is inside the box.
    for name in FIGURES:
        assert np.all((u.worst.at[name] >= 0) & (u.worst.at[name] <= 1)), name


def test_each_worst_case_is_the_report_of_the_study_flown_on_its_vehicle(judged: quadctl.StabilityReport) -> None:
    u = judged.uncertainty
    for name in FIGURES:
        flown = _flown_on(u.vehicle_at(name))
        assert flown[name] == pytest.approx(u.worst.values[name], rel=1e-9, abs=1e-12), name


def test_the_worst_case_is_in_the_verdict_and_the_json(judged: quadctl.StabilityReport) -> None:
    """The nominal design passes 45 deg (54.5 deg); over the box it still does (49.5 deg). Asking 52 deg passes
    the nominal and fails the worst case: the report fails, exit 1, naming the vehicle where it sits."""
    names = [r.name for r in judged.requirements]
    assert {"worst_case.min_phase_margin_deg", "worst_case.min_gain_margin_db", "worst_case.min_delay_margin_s",
            "worst_case.min_damping"} <= set(names)  # fmt: skip
    assert judged.passed
    d = json.loads(json.dumps(judged.to_dict()))["uncertainty"]
    assert set(d["worst_case"]) == {"phase_margin_deg", "gain_margin_lower_db", "gain_margin_upper_db",
                                    "delay_margin_s", "disk_margin", "min_damping"}  # fmt: skip
    assert d["worst_case"]["gain_margin_lower_db"] < 0  # a gain reduction, signed as the report's margins
    assert set(d["worst_vehicle"]["phase_margin_deg"]) == set(judged.uncertainty.box.names)
    assert d["samples"] == 20 and d["pass_fraction"] == 1.0 and "scenario bound" in d["statement"]
    strict = _study()
    strict["requirements"]["min_phase_margin_deg"] = 52
    rep = judged_report(quadctl.load_study(strict))
    by = {r.name: r for r in rep.requirements}
    assert by["min_phase_margin_deg"].passed and not by["worst_case.min_phase_margin_deg"].passed
    assert "T_m" not in by["worst_case.min_phase_margin_deg"].reason  # names the parameters by their keys
    assert "motor_time_constant 0.078" in by["worst_case.min_phase_margin_deg"].reason
    assert rep.exit_code == 1 and rep.uncertainty.failures > 0


def test_the_nominal_report_of_a_study_asking_for_uncertainty_cannot_pass_until_judged() -> None:
    """Study.report() flies one vehicle: a study that asks for the box fails there, saying what judges it."""
    rep = quadctl.load_study(_study()).report()
    assert rep.uncertainty is None and not rep.passed
    (pending,) = [r for r in rep.requirements if r.name == "uncertainty"]
    assert "judged_report" in pending.reason
    assert judged_report(quadctl.load_study(_study()), rep).passed


def test_the_scenario_bound() -> None:
    # 59 draws all passing: 1 - 0.05^(1/59) = 0.0495 (the classic N >= ln(beta) / ln(1 - eps) = 58.4).
    assert scenario_bound(0, 59, 0.95) == pytest.approx(1 - 0.05 ** (1 / 59)) and scenario_bound(0, 59, 0.95) < 0.05
    assert scenario_bound(0, 58, 0.95) > 0.05
    # With failures: the one-sided Clopper-Pearson bound, growing with them; all failing bounds nothing.
    b = [scenario_bound(k, 100, 0.95) for k in range(5)]
    assert all(x < y for x, y in itertools.pairwise(b)) and b[1] == pytest.approx(0.0466, abs=5e-4)
    assert scenario_bound(100, 100, 0.95) == 1.0


def test_an_uncertainty_the_vehicle_does_not_carry_or_with_a_mismatch_is_exit_2(tmp_path: Path) -> None:
    rotorpy = tmp_path / "a.yaml"
    ideal = _study(vehicle="crazyflie_rotorpy")
    ideal["controller"]["design_model"] = "rigid_body"
    rotorpy.write_text(yaml.safe_dump(ideal))
    res = runner.invoke(app, ["report", str(rotorpy)])
    assert res.exit_code == 2 and "uncertainty.from" in res.output and "no uncertainty block" in res.output
    both = tmp_path / "b.yaml"
    both.write_text(yaml.safe_dump(_study(simulation={"mismatch": {"mass_scale": 1.1}})))
    res = runner.invoke(app, ["report", str(both)])
    assert res.exit_code == 2 and "simulation.mismatch" in res.output
    bad = tmp_path / "c.yaml"
    bad.write_text(yaml.safe_dump(_study(uncertainty={"from": "guess"})))
    res = runner.invoke(app, ["report", str(bad)])
    assert res.exit_code == 2 and "uncertainty" in res.output


def test_a_vehicle_block_must_contain_its_own_vehicle() -> None:
    data = quadctl.load_vehicle("crazyflie").to_dict()
    data["uncertainty"]["intervals"]["motor_time_constant"] = [0.08, 0.09]
    with pytest.raises(quadctl.ConfigError, match=r"uncertainty.*motor_time_constant.*does not contain"):
        quadctl.load_vehicle(data)
    data["uncertainty"]["intervals"]["motor_time_constant"] = [0.07, 0.075]
    data["uncertainty"]["replicates"]["inertia_xx"] = data["uncertainty"]["replicates"]["inertia_xx"][:-1]
    with pytest.raises(quadctl.ConfigError, match="same number"):
        quadctl.load_vehicle(data)


def test_the_box_flies_the_nominal_vehicle_at_its_nominal_point() -> None:
    v = quadctl.load_vehicle("crazyflie")
    box = UncertaintyBox.of(v)
    flown = box.mismatch(box.nominal).apply(v)
    np.testing.assert_allclose(flown.inertia, v.inertia, rtol=1e-12)
    assert flown.motor_time_constant == v.motor_time_constant and flown.k_moment == pytest.approx(v.k_moment)


def test_a_sweep_draws_the_identified_vehicles_from_the_bootstrap_replicates(tmp_path: Path) -> None:
    """vary: {vehicle: identification}: each sample flies one joint replicate (as simulation.mismatch) with the
    nominal design; with the study's own mismatch, or 'identification' under another field, exit 2."""
    data = _study(uncertainty=None)
    del data["uncertainty"]
    data["simulation"]["initial_offset"] = {"position": [0.2, 0.0, 0.0]}
    data["sweep"] = {"samples": 6, "vary": {"vehicle": "identification"}}
    result = quadctl.sweep(quadctl.load_study(data))
    v = quadctl.load_vehicle("crazyflie")
    nominal, reps = v.spec.identified_values(), v.spec.uncertainty.replicates
    rows = {round(x, 12) for x in reps["inertia_xx"]}
    for sample in result.samples:
        m = sample.values["simulation.mismatch"]
        assert round(m["inertia_scale"][0] * nominal["inertia_xx"], 12) in rows
        k = [round(x, 12) for x in reps["inertia_xx"]].index(round(m["inertia_scale"][0] * nominal["inertia_xx"], 12))
        assert m["motor_time_constant"] == reps["motor_time_constant"][k]
        assert m["k_moment_scale"] * nominal["yaw_moment_per_thrust"] == pytest.approx(reps["yaw_moment_per_thrust"][k])
    assert result.success_rate == 1.0
    data["simulation"]["mismatch"] = {"mass_scale": 1.1}
    with pytest.raises(quadctl.ConfigError, match=r"sweep\.vary\.vehicle"):
        quadctl.sweep(quadctl.load_study(data))
    data["sweep"]["vary"] = {"controller.rate_hz": "identification"}
    with pytest.raises(quadctl.ConfigError, match="vehicle: identification"):
        quadctl.load_study(data)


def test_a_sweep_of_a_study_that_asks_for_uncertainty_judges_each_sample_on_its_own_vehicle() -> None:
    """A sample is one vehicle's verdict: the study's `uncertainty` (the report's question) does not fail it."""
    data = _study()
    data["simulation"]["initial_offset"] = {"position": [0.2, 0.0, 0.0]}
    data["sweep"] = {"samples": 3, "vary": {"controller.bryson.max_input[1]": {"uniform": {"low": 4e-4, "high": 6e-4}}}}
    result = quadctl.sweep(quadctl.load_study(data))
    assert result.success_rate == 1.0 and not any(s.reason for s in result.samples)
