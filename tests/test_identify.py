"""Identification from flight logs: the real Crazyflie logs, a synthetic
log written in the uSD format from quadctl's own simulator, and bad logs."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app
from quadctl.identify.fit import Geometry, Window, identify
from quadctl.identify.logs import G0, read_log
from quadctl.sim import simulate

DATA = Path(__file__).resolve().parent / "data"
LOGS = [DATA / "crazyflie-flights" / n for n in ("log10", "log15", "log16")]
runner = CliRunner()
MASS = 0.027  # kg, the logs' README


@pytest.fixture(scope="module")
def real() -> object:
    return identify([read_log(p) for p in LOGS], MASS)


def test_the_real_logs_give_the_published_vehicle(real: object) -> None:
    r = real
    # Published (Eschmann, Albani, Loianno 2024, the logs' notebook): T_m = 0.072 s. The inertia is not held
    # to an outside value (the references disagree by 50 %, see the README): the flights must agree with
    # each other instead (test_each_flight_left_out_...).
    assert r.motor_time_constant.value == pytest.approx(0.072, rel=0.15)
    assert r.motor_time_constant.ci95[0] <= 0.072 <= r.motor_time_constant.ci95[1]
    # The check that does not depend on the accelerometer's scale: the curve gives m g / 4 per motor at
    # the hover command measured in the data.
    f = float(r.thrust(r.hover_command.value))
    assert f == pytest.approx(MASS * G0 / 4, rel=0.06)
    assert 0.58 < r.hover_command.value < 0.66  # 0.59-0.64 by flight (the data's README)
    for e in (r.motor_time_constant, *r.thrust_curve, *r.inertia, r.yaw_moment_per_thrust, r.hover_command):
        assert e.ci95[0] <= e.value <= e.ci95[1]
    # The published yaw figure sits in the bracket of the two regression directions.
    assert 0.004 < r.yaw_moment_per_thrust.value < 0.01
    # Each inertia is said with the arm it is relative to, and each axis with both least-squares directions.
    said = {w.split(":")[0]: w for w in r.warnings if w.startswith(("Ixx:", "Iyy:", "yaw moment per thrust:"))}
    assert "0.028 m from the x axis" in said["Ixx"] and "0.028 m from the y axis" in said["Iyy"]
    assert all("least squares" in w and "the other direction" in w for w in said.values()) and len(said) == 3
    v = r.validation
    assert v["held_out_s"] > 10 and v["thrust_nrmse"] < 0.5 and v["angular_acceleration_nrmse"][1] < 0.6
    # Per motor: within 10 % of the common curve (measured 0.93-1.03), each interval about its point; resampling
    # whole flights widens them (measured widths 0.10-0.16, against 0.07 for blocks alone).
    assert len(r.motor_scale) == 4
    for e in r.motor_scale:
        assert 0.9 < e.value < 1.1 and e.ci95[0] <= e.value <= e.ci95[1] and e.ci95[1] - e.ci95[0] < 0.2


@pytest.mark.slow
def test_each_flight_left_out_gives_an_inertia_inside_the_three_flight_interval(real: object) -> None:
    """The interval resamples whole flights: fitting any two of the three logs lands inside it (measured:
    Ixx 1.041 / 0.914 / 0.949e-5 and Iyy 1.099 / 0.842 / 1.013e-5 against [0.779, 1.095] and [0.723, 1.150]);
    a block-only bootstrap gave Iyy [1.001, 1.128], which the pair log10 + log16 (0.84e-5) misses. The pair
    without yaw excitation still gives roll and pitch, and says that yaw is not identifiable from it."""
    logs = {p.name: read_log(p) for p in LOGS}
    for out in logs:
        pair = identify([lg for name, lg in logs.items() if name != out], MASS, bootstrap=20)
        for ax in range(2):
            lo, hi = real.inertia[ax].ci95
            assert lo <= pair.inertia[ax].value <= hi, (out, ax, pair.inertia[ax].value, (lo, hi))
        if out == "log16":
            assert pair.yaw_moment_per_thrust is None
            assert any("yaw moment per thrust is not identified" in w for w in pair.warnings)
            assert pair.validation["angular_acceleration_nrmse"][2] is None
            with pytest.raises(quadctl.ConfigError, match="yaw"):
                from quadctl.identify.vehicle import vehicle_document

                vehicle_document(pair, "pair")
    # Only log16 excites yaw: its interval cannot carry a flight-to-flight spread, and the output says so.
    assert any(w.startswith("yaw: only") and "log16" in w for w in real.warnings)


def test_intervals_shrink_with_more_data(real: object) -> None:
    logs = [read_log(p) for p in LOGS]
    half = [Window(w.log, w.start, w.start + 0.5 * (w.end - w.start)) for w in real.windows]
    less = identify(logs, MASS, windows=half)

    def width(e: object) -> float:
        return e.ci95[1] - e.ci95[0]

    # The lag is pinned within each flight: half of each flight widens its interval. The inertia's is set by
    # the spread between flights, which halving each does not change (test_each_flight_left_out_...).
    assert width(real.motor_time_constant) < width(less.motor_time_constant)


def _usd(path: Path, t: np.ndarray, acc_g: np.ndarray, gyro_deg: np.ndarray, motors: np.ndarray) -> None:
    """Write a uSD log (version 2, one event) in the format the Crazyflie deck writes."""
    names = [*(f"acc.{a}" for a in "xyz"), *(f"gyro.{a}" for a in "xyz"), *(f"motor.m{i + 1}" for i in range(4))]
    head = bytes([0xBC]) + struct.pack("<HH", 2, 1) + struct.pack("<H", 0xFFFF) + b"fixedFrequency\0"
    head += struct.pack("<H", len(names))
    head += b"".join(f"{n}({'f' if i < 6 else 'I'})".encode() + b"\0" for i, n in enumerate(names))
    rec = np.dtype([("id", "<u2"), ("ts", "<u8"), ("f", "<f4", 6), ("m", "<u4", 4)])
    body = np.zeros(len(t), dtype=rec)
    body["id"] = 0xFFFF
    body["ts"] = np.round(t * 1e6).astype(np.uint64)
    body["f"] = np.column_stack([acc_g, gyro_deg])
    body["m"] = np.clip(np.round(motors * 65536), 0, 65535).astype(np.uint32)
    data = head + body.tobytes()
    path.write_bytes(data + struct.pack("<I", zlib.crc32(data) & 0xFFFFFFFF))


@pytest.fixture(scope="module")
def synthetic() -> dict:
    """One 30 s flight of a vehicle that is not a Crazyflie, from quadctl's own simulator: its truth, its base
    vehicle, and what a log records (time, body z specific force, rates, commands)."""
    # A vehicle that is not a Crazyflie: heavier, another inertia, a 45 ms lag, yaw ratio 0.012 m.
    truth = {"mass": 0.045, "inertia": [2.2e-5, 3.0e-5, 5.0e-5], "tau": 0.045, "kappa": 0.012}
    k = 3.0e-8
    w_max = 3000.0
    geo = ((0.035, -0.035), (-0.035, -0.035), (-0.035, 0.035), (0.035, 0.035))
    signs = (-1, 1, -1, 1)
    vehicle = {
        "name": "synthetic", "mass": truth["mass"], "inertia": truth["inertia"], "k_thrust": k,
        "k_moment": k * truth["kappa"], "rotor_speed": {"min": 0.0, "max": w_max},
        "motor_time_constant": truth["tau"],
        "rotors": {"layout": "custom", "positions": [[x, y, 0] for x, y in geo], "yaw_signs": list(signs)},
    }  # fmt: skip
    # quadctl's simulator: the LQR flown with seeded sensor noise, which keeps every axis excited.
    study = quadctl.load_study(
        {
            "vehicle": vehicle,
            "hover": {"position": [0, 0, 1]},
            "controller": {
                "type": "lqr",
                "rate_hz": 1000,
                "input": "wrench",
                "bryson": {
                    "max_state": {
                        "position": [0.3, 0.3, 0.3],
                        "attitude_deg": [10, 10, 10],
                        "velocity": [1, 1, 1],
                        "body_rates": [2, 2, 2],
                    },
                    "max_input": [0.2, 1e-3, 1e-3, 1e-3],
                },
            },
            "simulation": {
                "duration": 30.0,
                "physics_rate_hz": 1000,
                "noise": {
                    "std": {
                        "position": [0.01, 0.01, 0.15],
                        "attitude": [0.1, 0.1, 0.25],
                        "velocity": [0.02, 0.02, 0.4],
                        "body_rates": [2.5, 2.5, 5.0],
                    },
                    "seed": 5,
                },
            },
        }
    )
    s = study.setup
    sim = simulate(s.flown_plant, s.design.with_reference(np.array([0.0, 0.0, 1.0]), 0.0), s.equilibrium.x,
                   s.duration, s.options)  # fmt: skip
    assert sim.status == "ok"
    # The logged command: the commanded rotor speed over full scale (F = k w^2 with the lag on w), so the
    # curve is c2 = k w_max^2 with c0 = c1 = 0.
    cmd = np.sqrt(np.clip(sim.thrust_cmd, 0, None) / k) / w_max
    acc = sim.thrust.sum(axis=1) / truth["mass"]  # body z specific force [m/s^2]
    t = sim.t + 10.0
    return {"truth": truth, "vehicle": vehicle, "t": t, "acc": acc, "gyro": sim.x[:, 9:12], "cmd": cmd, "k": k,
            "w_max": w_max}  # fmt: skip


def test_a_synthetic_log_of_known_parameters_is_recovered(tmp_path: Path, synthetic: dict) -> None:
    names = ("truth", "vehicle", "t", "acc", "cmd", "k", "w_max")
    truth, vehicle, t, acc, cmd, k, w_max = (synthetic[n] for n in names)
    log = tmp_path / "synthetic.usd"
    _usd(log, t, np.column_stack([np.zeros_like(acc), np.zeros_like(acc), acc / G0]),
         np.degrees(synthetic["gyro"]), cmd)  # fmt: skip
    res = runner.invoke(
        app,
        ["identify", str(log), "--vehicle", str(_write_vehicle(tmp_path, vehicle)), "--izz", str(truth["inertia"][2]),
         "--format", "json", "--no-progress"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["motor_time_constant"] == pytest.approx(truth["tau"], rel=0.10)
    assert d["inertia"][0] == pytest.approx(truth["inertia"][0], rel=0.10)
    assert d["inertia"][1] == pytest.approx(truth["inertia"][1], rel=0.10)
    assert d["yaw_moment_per_thrust"] == pytest.approx(truth["kappa"], rel=0.15)
    # quadctl's simulator flies identical motors: every per-motor scale is 1 within 5 %.
    np.testing.assert_allclose(d["thrust_curves_per_motor"]["scale"], 1.0, atol=0.05)
    c0, c1, c2 = d["thrust_curve"]["coefficients"]
    hover = truth["mass"] * 9.81 / 4
    c_h = d["hover_command"]
    assert c_h == pytest.approx(np.sqrt(hover / k) / w_max, rel=0.10)
    # Within +-15 % of the hover command, where this flight keeps its thrust, the curve is the simulator's
    # k w_max^2 c^2; the three coefficients alone are not identified by it (correlated: see their intervals).
    c = np.linspace(0.85 * c_h, 1.15 * c_h, 5)
    np.testing.assert_allclose(c0 + c1 * c + c2 * c**2, k * w_max**2 * c**2, rtol=0.10)
    # The right model beats the baseline that knows nothing of the commands on every held-out figure.
    val = d["validation"]
    assert set(val["baseline"]) == {"thrust_nrmse", "angular_acceleration_nrmse", "replay_rate_nrmse"}
    assert val["thrust_nrmse"] < val["baseline"]["thrust_nrmse"]
    assert all(m < b for m, b in zip(val["replay_rate_nrmse"], val["baseline"]["replay_rate_nrmse"], strict=True))
    assert not [w for w in d["warnings"] if w.startswith("validation:")]


def _flight_log(synthetic: dict, cmd: np.ndarray, t: np.ndarray | None = None, acc: np.ndarray | None = None,
                gyro: np.ndarray | None = None) -> object:  # fmt: skip
    from quadctl.identify.logs import FlightLog

    a = synthetic["acc"] if acc is None else acc
    zeros = np.zeros_like(a)
    return FlightLog("synthetic", "crazyflie-usd", synthetic["t"] if t is None else t,
                     synthetic["gyro"] if gyro is None else gyro, np.column_stack([zeros, zeros, a]), cmd)  # fmt: skip


def test_a_logging_offset_of_one_sample_stays_inside_the_lag_interval(synthetic: dict) -> None:
    """The simulator's row k holds the command that the thrust of row k answers (held over the step to it), the
    fit's own convention: as recorded T_m comes out exact (0.04500 s against 0.045, measured); with each command
    logged a sample early it comes out low. Either way the interval holds the truth: the fit is repeated with
    the commands a sample earlier and later, says what each gives (they bracket the point), and the interval is
    the union of the intervals under each offset (the bootstrap's, moved to each offset's lag)."""
    import re

    from quadctl.identify.fit import Geometry

    geometry = Geometry.of_vehicle(quadctl.load_vehicle(synthetic["vehicle"]))
    truth = synthetic["truth"]
    c = synthetic["cmd"]
    for cmd in (c, np.concatenate([c[1:], c[-1:]])):
        r = identify([_flight_log(synthetic, cmd)], truth["mass"], geometry, izz=truth["inertia"][2], bootstrap=50)
        e = r.motor_time_constant
        assert e.ci95[0] <= truth["tau"] <= e.ci95[1], e
        (said,) = [w for w in r.warnings if "sample before or after its command" in w]
        lo, hi = (float(x) for x in re.findall(r"give ([0-9.e-]+) / ([0-9.e-]+) s", said)[0])
        # The warning rounds to 4 digits.
        assert lo < e.value < hi and e.ci95[0] <= lo * (1 + 1e-4) and hi * (1 - 1e-4) <= e.ci95[1]


def test_a_stretch_on_the_ground_with_the_motors_on_is_cut_until_lift_off(synthetic: dict) -> None:
    """Prepend 3 s on the ground to the synthetic flight: motors spinning below hover, the accelerometer at g
    (the contact force), the rates still: the fit starts at lift-off and says what it cut. On log16 of the real
    flights the same rule cuts 31.85-31.96 s and 44.50-44.81 s."""
    n, off = 3000, 500  # 0.5 s with the motors off, then 2.5 s spinning on the ground
    t0 = synthetic["t"][0] - 1e-3 * np.arange(n, 0, -1)
    ground_cmd = np.full((n, 4), 0.9 * float(np.median(synthetic["cmd"])))
    ground_cmd[:off] = 0.0
    cmd = np.concatenate([ground_cmd, synthetic["cmd"]])
    acc = np.concatenate([np.full(n, G0), np.full(300, G0 + 1.0), synthetic["acc"][300:]])  # lift-off climb
    gyro = np.concatenate([np.zeros((n, 3)), synthetic["gyro"]])
    lg = _flight_log(synthetic, cmd, np.concatenate([t0, synthetic["t"]]), acc, gyro)
    from quadctl.identify.fit import _airborne

    spans, notes = _airborne(lg)
    assert spans[0][0] == pytest.approx(synthetic["t"][0], abs=0.02)
    assert len(notes) == 1 and "still on the ground" in notes[0]
    real = [w for w in identify([read_log(LOGS[2])], MASS, bootstrap=10).warnings if w.startswith("windows:")]
    assert len(real) == 2 and "31.85-31.96 s cut" in real[0] and "44.50-44.81 s cut" in real[1]


def test_a_model_that_does_not_beat_its_baseline_says_so_and_strict_fails(real: object) -> None:
    """The real flights' 0.25 s roll and pitch replays (NRMSE 1.95 / 1.38) are worse than holding the rate
    (0.65 / 1.23): the JSON's baseline has the same keys, the warnings say it, --strict exits 1. The yaw replay,
    with the rotors' reaction in the model, beats it (0.16 against 0.69; 0.80 without the reaction), and
    nothing is said of it."""
    val = real.validation
    base = val["baseline"]
    assert set(base) == {k for k in val if k.endswith("_nrmse")}
    assert val["replay_rate_nrmse"][0] == pytest.approx(1.95, abs=0.01)
    assert base["replay_rate_nrmse"][0] == pytest.approx(0.652, abs=0.01)
    assert base["replay_rate_nrmse"][1] == pytest.approx(1.23, abs=0.01)
    said = [w for w in real.warnings if w.startswith("validation:")]
    assert any("roll replayed rate" in w for w in said) and any("pitch replayed rate" in w for w in said)
    assert val["replay_rate_nrmse"][2] < 0.5 * base["replay_rate_nrmse"][2]
    assert not any("yaw" in w for w in said)
    logs = [str(p) for p in LOGS]
    assert runner.invoke(app, ["identify", *logs, "--no-progress", "--bootstrap", "10"]).exit_code == 0
    assert runner.invoke(app, ["identify", *logs, "--no-progress", "--bootstrap", "10", "--strict"]).exit_code == 1


def _write_vehicle(folder: Path, vehicle: dict) -> Path:
    import yaml

    p = folder / "base.yaml"
    p.write_text(yaml.safe_dump(vehicle))
    return p


def test_the_identified_vehicle_file_reads_back_and_flies_what_was_identified(real: object, tmp_path: Path) -> None:
    from quadctl.identify.vehicle import vehicle_yaml

    p = tmp_path / "cf.yaml"
    p.write_text(vehicle_yaml(real, "crazyflie-identified"))
    v = quadctl.load_vehicle(p)
    assert v.motor_time_constant == real.motor_time_constant.value
    assert v.inertia[0, 0] == real.inertia[0].value
    assert v.thrust_max[0] == pytest.approx(float(real.thrust(1.0)), rel=1e-12)
    assert v.thrust_min[0] == pytest.approx(float(real.thrust(0.0)), rel=1e-12)
    assert v.k_moment / v.k_thrust == pytest.approx(real.yaw_moment_per_thrust.value, rel=1e-12)
    assert "motor time constant" in p.read_text() and "log10" in p.read_text()


@pytest.mark.parametrize(
    ("make", "expect"),
    [
        (lambda p: p.write_bytes(np.random.default_rng(1).bytes(5000)), "not a flight log"),
        (lambda p: p.write_bytes(LOGS[0].read_bytes()[:100000]), "CRC mismatch"),
        (None, "no such file"),
        ("no-motors", "no motor commands"),
        (lambda p: p.write_bytes((DATA / "px4-logs" / "sample_px4_events.ulg").read_bytes()), "logged at 50 Hz"),
        (
            lambda p: p.write_bytes((DATA / "px4-logs" / "sample_px4_events.ulg").read_bytes()[:3000]),
            "no body-rate topic",
        ),
    ],
    ids=["random-bytes", "truncated", "missing", "no-motor-data", "ulog-slow-topics", "ulog-without-topics"],
)
def test_bad_logs_are_one_line_exit_2(tmp_path: Path, make: object, expect: str) -> None:
    p = tmp_path / "bad.log"
    if make == "no-motors":
        t = np.arange(2000) / 1000.0
        names = [*(f"acc.{a}" for a in "xyz"), *(f"gyro.{a}" for a in "xyz")]
        head = bytes([0xBC]) + struct.pack("<HHH", 2, 1, 7) + b"imu\0" + struct.pack("<H", 6)
        head += b"".join(f"{n}(f)".encode() + b"\0" for n in names)
        rec = b"".join(struct.pack("<HQ6f", 7, int(x * 1e6), 0, 0, 1, 0, 0, 0) for x in t)
        data = head + rec
        p.write_bytes(data + struct.pack("<I", zlib.crc32(data) & 0xFFFFFFFF))
    elif callable(make):
        make(p)
    res = runner.invoke(app, ["identify", str(p), "--no-progress"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(p) in lines[0] and expect in lines[0], res.output
    assert "Traceback" not in res.output


def test_geometry_maps_rotor_thrusts_to_body_torque() -> None:
    # r x F b3 = (y F, -x F, 0): rotor 1 at (+x, -y) gives roll -y... = -0.1 and pitch -x = -0.1 per newton.
    g = Geometry(((0.1, -0.1), (-0.1, -0.1), (-0.1, 0.1), (0.1, 0.1)), (-1, 1, -1, 1))
    M = g.torque_maps()
    np.testing.assert_allclose(M[:, 0], [-0.1, -0.1, -1.0])
    np.testing.assert_allclose(M @ np.ones(4), [0, 0, 0], atol=1e-15)


def test_a_base_vehicle_that_numbers_its_rotors_otherwise_is_refused_by_name() -> None:
    """crazyflie_rotorpy numbers its X rotors from front left, the logs from front right: the torque
    its geometry predicts has the wrong sign, and the fit says so instead of writing a negative inertia."""
    logs = [str(p) for p in LOGS]
    res = runner.invoke(
        app, ["identify", *logs, "--vehicle", "crazyflie_rotorpy", "--mass", "0.027", "--bootstrap", "10"]
    )
    assert res.exit_code == 2
    line = res.output.strip()
    assert "\n" not in line and "--vehicle" in line and "roll torque of the wrong sign" in line


def test_plots_draw_the_fit_the_lag_the_torque_and_the_replay(tmp_path: Path) -> None:
    out = tmp_path / "figs"
    out.mkdir()
    res = runner.invoke(app, ["identify", *map(str, LOGS), "--plots", str(out), "--bootstrap", "20", "--no-progress"])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in out.iterdir())
    assert names == ["identify_lag.png", "identify_replay.png", "identify_thrust_fit.png", "identify_torque.png"]
    assert all((out / n).stat().st_size > 10_000 for n in names)
    onto_file = runner.invoke(app, ["identify", str(LOGS[0]), "--plots", str(out / "identify_lag.png")])
    assert onto_file.exit_code == 2 and "--plots" in onto_file.output


def test_the_lag_scan_has_its_minimum_at_the_identified_time_constant(real) -> None:
    d = real.diagnostics
    best = d.lag_grid[int(np.argmin(d.lag_sse))]
    lo, hi = real.motor_time_constant.ci95
    # The grid's best point is a neighbour of the refined minimum (geometric grid, 7 % apart).
    assert lo / 1.08 <= best <= hi * 1.08


def test_a_window_is_log_start_end_and_a_bad_one_is_exit_2_naming_it() -> None:
    """``--window LOG:START:END`` (a path with a colon keeps it); malformed or empty stretches are refused
    by name before any log is read, and a stretch of a log not given is refused too."""
    w = Window.parse("/data/c:f/log10:2.5:7")
    assert (w.log, w.start, w.end) == ("/data/c:f/log10", 2.5, 7.0)
    assert Geometry.of_vehicle(quadctl.load_vehicle("crazyflie")).torque_maps().shape == (3, 4)
    runner = CliRunner()
    for text, words in (("log10:a:3", "START and END in seconds"), ("log10:3:2", "0 <= START < END"),
                        ("log10:-1:2", "0 <= START < END")):  # fmt: skip
        res = runner.invoke(app, ["identify", str(LOGS[0]), "--window", text, "--bootstrap", "10", "--no-progress"])
        assert res.exit_code == 2 and "--window" in res.output and words in res.output, res.output
    other = f"{LOGS[1]}:1:2"
    res = runner.invoke(app, ["identify", str(LOGS[0]), "--window", other, "--bootstrap", "10", "--no-progress"])
    assert res.exit_code == 2 and "is not one of the logs given" in res.output, res.output


def test_validate_on_a_flight_the_fit_never_saw(tmp_path: Path) -> None:
    """--validate: the fit uses every block of log10 and log16, the validation is the roll flight log15,
    named in validation.logs, with its baseline; a validation flight that is a fitted one is refused."""
    fit = [str(LOGS[0]), str(LOGS[2])]
    res = runner.invoke(
        app,
        ["identify", *fit, "--validate", str(LOGS[1]), "--format", "json", "--no-progress", "--bootstrap", "10"],
    )
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    val = d["validation"]
    assert val["logs"] == [str(LOGS[1])] and d["logs"] == fit
    assert {w["log"] for w in d["windows"]} == set(fit)
    assert val["held_out_s"] > 30 and set(val["baseline"]) == {"thrust_nrmse", "angular_acceleration_nrmse",
                                                                 "replay_rate_nrmse"}  # fmt: skip
    assert val["thrust_nrmse"] < val["baseline"]["thrust_nrmse"]  # log15's thrust is predicted from log10, log16
    copy = tmp_path / "log10-again"
    copy.write_bytes(LOGS[0].read_bytes())
    again = runner.invoke(app, ["identify", *fit, "--validate", str(copy), "--no-progress", "--bootstrap", "10"])
    assert again.exit_code == 2 and "the same flight as" in again.output and str(copy) in again.output
