"""PX4 tunes as PX4 users have them: straight from flight logs, from older firmware, with stock loop rates.

The two ULogs are PX4 SITL flights (tests/data/px4-logs, BSD-3): IMU_GYRO_RATEMAX 800, IMU_INTEG_RATE 250,
EKF2_PREDICT_US 10000; one has the Gazebo Iris's allocator geometry (CA_ROTOR*), the other none.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app
from quadctl.controllers.px4.params import read_params

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "tests" / "data" / "px4-logs"
EVENTS = LOGS / "sample_px4_events.ulg"  # has CA_ROTOR* (Gazebo Iris airframe 10017)
TAGGED = LOGS / "sample_logging_tagged_and_default_params.ulg"  # no allocator geometry
runner = CliRunner()


def _pyulog_initial(path: Path) -> dict[str, float]:
    from pyulog import ULog

    return dict(ULog(str(path), [], False).initial_parameters)


@pytest.mark.parametrize(("log", "vehicle"), [(EVENTS, "iris"), (TAGGED, "px4-quadx")])
def test_import_straight_from_a_ulog_reports_the_multi_rate_verdict_with_the_logs_parameters(
    tmp_path: Path, log: Path, vehicle: str
) -> None:
    out = tmp_path / "study.yaml"
    res = runner.invoke(app, ["px4", "import", str(log), "--vehicle", vehicle, "-o", str(out)])
    assert res.exit_code == 0, res.output
    rep = runner.invoke(app, ["report", str(out), "--format", "json"])
    assert rep.exit_code in (0, 1), rep.output
    data = json.loads(rep.stdout)
    # Stock rates are not refused: the exact periodic model over 800/250/100 Hz's 20 ms decides.
    mr = data["multirate_loop"]
    assert mr["samples"] == 16 and math.isclose(mr["period_s"], 0.02)
    assert data["verdict"] == mr["verdict"] == "stable"
    # The physics rate was chosen for the 800 Hz rate loop (the study sets none that divides 1000 Hz).
    assert data["study"]["simulation"]["physics_rate_hz"] % 800 == 0
    ctrl = data["controller"]
    logged = _pyulog_initial(log)
    modelled = {k: v for k, v in logged.items() if k in ctrl["params"]}
    assert len(modelled) > 50
    assert all(ctrl["params"][k] == float(v) for k, v in modelled.items())
    assert all(ctrl["param_sources"][k] == "log" for k in modelled)
    assert ctrl["params_unmodelled"]["count"] == len(logged) - len(modelled)
    assert ctrl["params_changed_in_flight"] == []


def test_the_iris_tune_allocates_with_its_own_geometry_and_says_how_it_differs_from_the_model() -> None:
    rep = quadctl.load_study({"vehicle": "iris", "controller": {"type": "px4", "params": str(EVENTS)}}).report()
    note = rep.design.note or ""
    # PX4's CA_ROTOR0 (0.1515, 0.245) m FRD against the Gazebo model's rotor at (0.13, -0.22) m FLU.
    assert "CA_ROTOR* positions differ from the vehicle's rotors by up to 0.033 m" in note
    assert rep.verdict == "stable"


def test_legacy_velocity_gains_are_translated_as_px4_does_and_said(tmp_path: Path) -> None:
    # A 2017-era file: velocity gains in thrust per m/s (PX4 v1.11 moved to m/s^2 per m/s, x20).
    params = tmp_path / "old.params"
    required = "MC_ROLLRATE_P 0.15\nMC_PITCHRATE_P 0.15\nMC_YAWRATE_P 0.2\nMC_ROLL_P 6.5\nMC_PITCH_P 6.5\n"
    required += "MC_YAW_P 2.8\nMPC_XY_P 0.95\nMPC_Z_P 1.0\nMPC_THR_HOVER 0.5\nMC_DTERM_CUTOFF 25\n"
    params.write_text(required + "MPC_XY_VEL_P 0.09\nMPC_Z_VEL_P 0.2\n")
    p = read_params(params)
    assert math.isclose(p.get("MPC_XY_VEL_P_ACC"), 1.8) and math.isclose(p.get("MPC_Z_VEL_P_ACC"), 4.0)
    assert p.get("IMU_DGYRO_CUTOFF") == 25
    out = tmp_path / "old.yaml"
    assert runner.invoke(app, ["px4", "import", str(params), "--vehicle", "px4-quadx", "-o", str(out)]).exit_code == 0
    res = runner.invoke(app, ["report", str(out)])
    assert res.exit_code in (0, 1), res.output
    flat = " ".join(res.stdout.split())
    assert (
        "MPC_XY_VEL_P 0.09 -> MPC_XY_VEL_P_ACC 1.8 (x20)" in flat
        and "MPC_Z_VEL_P 0.2 -> MPC_Z_VEL_P_ACC 4 (x20)" in flat
    )
    data = json.loads(runner.invoke(app, ["report", str(out), "--format", "json"]).stdout)
    assert data["controller"]["param_sources"]["MPC_XY_VEL_P_ACC"].startswith("converted: MPC_XY_VEL_P 0.09")


def test_a_px4_study_without_simulation_runs_at_a_physics_rate_it_chooses(tmp_path: Path) -> None:
    study = tmp_path / "s.yaml"
    study.write_text(
        yaml.safe_dump({"controller": {"type": "px4", "params": str(ROOT / "configs/px4/px4_default.params")}})
    )
    res = runner.invoke(app, ["report", str(study), "--format", "json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["study"]["simulation"]["physics_rate_hz"] == 1200  # 3 x PX4's 400 Hz
    # A physics rate the user sets that the rate loop does not divide: the field they set, and the fix.
    bad = runner.invoke(app, ["report", str(study), "--set", "simulation.physics_rate_hz=1000"])
    assert bad.exit_code == 2
    line = bad.stderr.strip()
    assert "\n" not in line and "simulation.physics_rate_hz" in line and "IMU_GYRO_RATEMAX" in line and "1200" in line


def test_a_tune_without_a_vehicle_or_sih_parameters_names_the_way_to_give_one() -> None:
    res = runner.invoke(app, ["px4", "import", str(TAGGED)])
    assert res.exit_code == 2
    line = res.stderr.strip()
    assert "\n" not in line and "--vehicle" in line and "iris" in line and "quadctl identify" in line


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ({"MAV_TYPE": 22}, "MAV_TYPE 22 is a VTOL: analysed as a multicopter in hover only"),
        ({"MAV_TYPE": 1}, "MAV_TYPE 1 is not a multicopter"),
        ({"MC_AIRMODE": 1}, "MC_AIRMODE 1 (air mode on): not modelled"),
        ({"IMU_INTEG_RATE": 1000}, "IMU_INTEG_RATE asks for 1000 Hz, faster than the rate loop's 400 Hz"),
    ],
)
def test_what_the_hover_analysis_does_not_cover_is_stated(extra: dict[str, float], words: str) -> None:
    params = {**read_params(ROOT / "configs/px4/px4_default.params").values, **extra}
    rep = quadctl.load_study({"vehicle": "px4-quadx", "controller": {"type": "px4", "params": params}}).report()
    assert words in (rep.design.note or "")


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ("MC_ROLLRATE_P 0_15", "must be a decimal number"),  # Python's float() would read 15
        ("IMU_GYRO_RATEMAX 1e9", "IMU_GYRO_RATEMAX: must be >= 50 and <= 8000"),
        ("EKF2_PREDICT_US 1e9", "EKF2_PREDICT_US: must be >= 125 and <= 200000"),
        ("IMU_INTEG_RATE 0", "IMU_INTEG_RATE: must be >= 10"),
    ],
)
def test_bad_numbers_and_rates_are_exit_2_naming_the_parameter(tmp_path: Path, line: str, words: str) -> None:
    text = (ROOT / "configs/px4/px4_default.params").read_text()
    name = line.split()[0]
    kept = "".join(row for row in text.splitlines(keepends=True) if f"\t{name}\t" not in row)
    params = tmp_path / "t.params"
    params.write_text(kept + line + "\n")
    res = runner.invoke(app, ["px4", "import", str(params), "--vehicle", "px4-quadx"])
    assert res.exit_code == 2, res.output
    assert words in res.stderr and "\n" not in res.stderr.strip(), res.stderr


def test_a_set_into_a_missing_section_leaves_its_defaults_to_be_chosen() -> None:
    # --set simulation.duration=3 on a study without simulation: the physics rate is still chosen for the
    # 800 Hz rate loop (it is not filled in as the schema's 1000 Hz, which 800 Hz does not divide).
    study = {"vehicle": "iris", "controller": {"type": "px4", "params": str(EVENTS)}}
    st = quadctl.load_study(study, overrides=["simulation.duration=3"])
    assert st.setup.options.physics_rate_hz == 1600 and st.setup.duration == 3


def _px4_law(params: dict[str, float]) -> Any:
    return quadctl.load_study({"vehicle": "iris", "controller": {"type": "px4", "params": params}}).setup.design


def test_rotors_are_matched_by_direction_whatever_their_numbering() -> None:
    values = dict(read_params(EVENTS).values)
    swapped = dict(values)
    for key in ("PX", "PY", "PZ", "KM"):
        r0, r1 = f"CA_ROTOR0_{key}", f"CA_ROTOR1_{key}"
        swapped[r0], swapped[r1] = values[r1], values[r0]
    a, b = _px4_law(values).controller, _px4_law(swapped).controller
    assert a.tune.rotor_order[:2] == b.tune.rotor_order[1::-1]
    assert np.allclose(a.tune.mix, b.tune.mix)  # the same allocation, in the vehicle's rotor order
    turned = {**values, "CA_ROTOR0_PX": 0.0, "CA_ROTOR0_PY": 0.3}  # 31 deg or more from every Iris rotor
    with pytest.raises(quadctl.ConfigError, match="CA_ROTOR0_PX"):
        _px4_law(turned)


def test_the_px4_report_groups_deadbeat_poles_folds_registers_and_scales_the_pole_map() -> None:
    from quadctl import report as render
    from quadctl.analysis.modes import DEADBEAT
    from quadctl.plots import pole_figure

    rep = quadctl.load_study({"vehicle": "iris", "controller": {"type": "px4", "params": str(EVENTS)}}).report()
    tables = dict(render.report_tables(rep))
    modes_title = next(t for t in tables if t.startswith("Closed-loop modes"))
    rows = tables[modes_title][4].cells  # the "mode" column
    beat = [m for m in rep.modes if abs(m.eigenvalue) < DEADBEAT]
    assert beat and rows.count("deadbeat") == 1 and rows[-1] == "deadbeat"
    assert len(rows) == len(rep.modes) - len(beat) + 1  # no deadbeat pole is listed as a motion mode
    gain_title = next(t for t in tables if t.startswith("Gain K"))
    states = tables[gain_title][0].cells
    assert states[-1].endswith("filter and hold registers (largest |K|)")
    assert not any("_lp" in s or "hold_" in s or "_prev_" in s for s in states[:-1])
    fig = pole_figure(rep)
    xlim = fig.axes[0].get_xlim()
    dt = rep.loop.dt
    assert dt is not None and -xlim[0] <= 1.3 * 1.05 * 0.25 * np.pi / dt  # the plant's band, not 1e4 rad/s
    assert any("off-scale" in t.get_text() for t in fig.axes[0].get_legend().get_texts())
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_an_unchanged_value_logged_again_is_no_change_in_flight_and_a_change_is_said_once() -> None:
    """Issue 30, item 5: "changed in flight: MPC_Z_VEL_MAX_DN 1 -> 1 at 0.0 s, MPC_Z_VEL_MAX_DN 1 -> 1 at
    0.0 s" listed an unchanged value, twice."""
    from types import SimpleNamespace

    from quadctl.controllers.px4.params import _changes

    log = SimpleNamespace(
        start_timestamp=1_000_000,
        changed_parameters=[
            (1_000_000, "MPC_Z_VEL_MAX_DN", 1.0), (1_000_000, "MPC_Z_VEL_MAX_DN", 1.0),
            (3_000_000, "MC_ROLL_P", 7.0), (3_000_000, "MC_ROLL_P", 7.0), (5_000_000, "MC_ROLL_P", 6.5),
            (5_000_000, "NOT_A_PX4_GAIN", 3.0),
        ],
    )  # fmt: skip
    assert _changes({"MPC_Z_VEL_MAX_DN": 1.0, "MC_ROLL_P": 6.5}, log) == (
        "MC_ROLL_P 6.5 -> 7 at 2.0 s",
        "MC_ROLL_P 7 -> 6.5 at 4.0 s",
    )


def test_a_few_corrupted_bytes_in_unused_motor_slots_do_not_make_a_quad_twelve_motors() -> None:
    """Issue 30, item 5: one finite sample in an unused (NaN) slot counted it as a motor."""
    import numpy as np

    from quadctl.identify.logs import motor_count

    k = 5000
    data = {f"control[{i}]": np.full(k, 0.4) for i in range(4)}
    for i in range(4, 12):
        col = np.full(k, np.nan)
        col[[17, 900, 4321]] = 3.7e-12  # bytes that decode as numbers
        data[f"control[{i}]"] = col
    assert motor_count(data) == 4
    data["control[2]"][:100] = np.nan  # a motor that starts late is still a motor
    assert motor_count(data) == 4
    assert motor_count({f"control[{i}]": np.full(k, 0.5) for i in range(12)}) == 12


def _with_a_repeated_parameter(src: Path, dst: Path) -> str:
    """A copy of the ULog ``src`` whose first initial parameter is set twice; returns its name."""
    data = src.read_bytes()
    off = 16
    while True:
        size, kind = int.from_bytes(data[off : off + 2], "little"), data[off + 2]
        if kind == ord("P"):
            msg = data[off : off + 3 + size]
            dst.write_bytes(data[: off + 3 + size] + msg + data[off + 3 + size :])
            body = msg[3:]
            return body[1 : 1 + body[0]].decode().split(" ", 1)[1]
        off += 3 + size


def test_a_ulog_that_repeats_an_initial_parameter_is_refused_naming_it(tmp_path: Path) -> None:
    """Issue 30, item 5: pyulog keeps the last value silently; a .params file refuses a repeat."""
    from typer.testing import CliRunner

    from quadctl.cli import app

    log = tmp_path / "repeat.ulg"
    name = _with_a_repeated_parameter(
        Path(__file__).resolve().parent / "data" / "px4-logs" / "sample_px4_events.ulg", log
    )
    res = CliRunner().invoke(app, ["px4", "import", str(log), "--vehicle", "px4-quadx"])
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert f"the log's initial parameters repeat {name}" in err and "\n" not in err
