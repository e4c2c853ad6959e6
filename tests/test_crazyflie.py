"""The Crazyflie firmware's PID cascade (``controller: {type: crazyflie}``, issue 33).

The cascade's loop margins are checked against a reference written here from the firmware's equations,
in the frequency domain, by a route that shares no code with the law: one body axis of the measured
Crazyflie (rigid body, first-order motor lag), the firmware's PIDs (``pid.c``: D on the measurement,
the integral including the current error) at 500 Hz with a zero-order hold, the 80 Hz gyro Butterworth
run at 1 kHz on the continuous rate (its even and odd samples by the polyphase split of its response),
and for the velocity loop the 500 Hz inner loops sampled and held at 100 Hz (the aliasing sum).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import quadctl
from quadctl.errors import ConfigError, DesignError

ROOT = Path(__file__).resolve().parents[1]
STOCK = ROOT / "configs" / "crazyflie" / "crazyflie_stock.yaml"
DEG = 180.0 / math.pi
# Stock gains, bitcraze/crazyflie-firmware 2a18fc29 src/platform/interface/platform_defaults_cf2.h.
RATE = (250.0, 500.0, 2.5)  # pid_rate.pitch_kp, _ki, _kd [command units per deg/s]
ATT = (6.0, 3.0, 0.0)  # pid_attitude.pitch_kp, _ki, _kd [deg/s per deg]
VEL = (25.0, 1.0, 0.0)  # velCtlPid.vxKp, vxKi, vxKd [deg per m/s]
POS = (2.0, 0.0, 0.0)  # posCtlPid.xKp, xKi, xKd [m/s per m]
THRUST_MAX = 0.12  # N per motor, platform_defaults_cf2.h (CONFIG_ENABLE_THRUST_BAT_COMPENSATED)


def _butterworth(fs: float, fc: float) -> tuple[float, ...]:
    """``lpf2pSetCutoffFreq`` (src/utils/src/filter.c): b0, b1, b2, a1, a2."""
    ohm = math.tan(math.pi / (fs / fc))
    c = 1.0 + 2.0 * math.cos(math.pi / 4) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    return b0, 2 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * math.cos(math.pi / 4) * ohm + ohm * ohm) / c


def _pid(gains: tuple[float, float, float], z: complex, dt: float) -> tuple[complex, complex]:
    """``pidUpdate`` as transfer functions: (on the error's P and I, on the measurement's P, I and D)."""
    kp, ki, kd = gains
    ki_z = ki * dt / (1 - 1 / z)  # integ += error dt, then used
    return kp + ki_z, kp + ki_z + kd * (1 - 1 / z) / dt


class _Axis:
    """The pitch / x chain of a vehicle: state [x, vx, theta, q, My] [m, m/s, rad, rad/s, N m], input the
    pitch output [command units] held for 2 ms, My lagging ``torque_per_unit`` times it by ``tau``."""

    def __init__(self, iyy: float, tau: float, torque_per_unit: float, g: float) -> None:
        A = np.zeros((5, 5))
        A[0, 1], A[1, 2], A[2, 3], A[3, 4] = 1.0, g, 1.0, 1.0 / iyy
        B = np.zeros((5, 1))
        if tau > 0:
            A[4, 4], B[4, 0] = -1.0 / tau, torque_per_unit / tau
        else:  # ideal motors: the torque is the command
            A[3, 4], A[4, 4] = 0.0, 0.0
            B[3, 0] = torque_per_unit / iyy
        self.step = self._zoh(A, B, 0.002)
        self.half = self._zoh(A, B, 0.001)
        self.gyro = _butterworth(1000.0, 80.0)

    @staticmethod
    def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        M = np.zeros((6, 6))
        M[:5, :5], M[:5, 5:] = A, B
        E = expm(M * dt)
        return E[:5, :5], E[:5, 5]

    def responses(self, z: complex) -> tuple[complex, complex, complex, complex]:
        """Per unit held input at 500 Hz: (x, vx, theta [deg], filtered gyro q [deg/s]) at the sample."""
        Phi, Gam = self.step
        Ph, Gh = self.half
        X = np.linalg.solve(z * np.eye(5) - Phi, Gam)  # state at sample k
        q_even, q_odd = X[3], (Ph @ X + Gh)[3]  # q at t_k and at t_k + 1 ms
        b0, b1, b2, a1, a2 = self.gyro
        zh = np.sqrt(z)

        def H(s: complex) -> complex:
            return (b0 + b1 / s + b2 / s**2) / (1 + a1 / s + a2 / s**2)

        # The filter's output at the even sample t_k: its even taps on q(t_k - 2 m ms), its odd ones on
        # q(t_k - (2 m + 1) ms), the odd sample of the previous period.
        even, odd = (H(zh) + H(-zh)) / 2, zh * (H(zh) - H(-zh)) / 2
        qf = (q_even * even + q_odd * odd / z) * DEG
        return X[0], X[1], X[2] * DEG, qf

    def rate_loop(self, z: complex) -> complex:
        _, _, _, qf = self.responses(z)
        return _pid(RATE, z, 0.002)[1] * qf

    def inner(self, z: complex) -> tuple[complex, complex, complex, complex, complex]:
        """Per unit rate set-point and per unit attitude set-point: the command and the states."""
        x, vx, th, qf = self.responses(z)
        r_ref, r_meas = _pid(RATE, z, 0.002)
        u_per_rsp = r_ref / (1 + r_meas * qf)
        a_ref, a_meas = _pid(ATT, z, 0.002)
        u_per_thd = r_ref * a_ref / (1 + r_ref * a_meas * th + r_meas * qf)
        return u_per_rsp, u_per_thd, x, vx, th

    def attitude_loop(self, z: complex) -> complex:
        u, _, _, _, th = self.inner(z)
        return _pid(ATT, z, 0.002)[1] * th * u

    def velocity_loop(self, w: float) -> complex:
        """At ``w`` [rad/s]: the inner loops at 500 Hz, their set-point held for 5 samples, sampled at 100 Hz."""
        xs = vs = 0j
        for m in range(5):
            z5 = np.exp(1j * (w * 0.01 + 2 * math.pi * m) / 5)
            _, u, x, vx, _ = self.inner(z5)
            hold = (1 - z5**-5) / (1 - 1 / z5)
            xs, vs = xs + x * u * hold / 5, vs + vx * u * hold / 5
        z = np.exp(1j * w * 0.01)
        v_ref, v_meas = _pid(VEL, z, 0.01)
        p_meas = _pid(POS, z, 0.01)[1]
        return v_ref * p_meas * xs + v_meas * vs


def _phase_margin(loop, w_lo: float, w_hi: float) -> tuple[float, float]:
    """(PM [deg], crossover [rad/s]) of ``loop(w)`` between ``w_lo`` and ``w_hi`` (one crossover there)."""
    w = np.geomspace(w_lo, w_hi, 4000)
    mag = np.array([abs(loop(x)) for x in w])
    i = int(np.nonzero(np.diff(np.sign(mag - 1)))[0][0])
    a, b = w[i], w[i + 1]
    for _ in range(60):  # bisection on |L| = 1
        c = math.sqrt(a * b)
        a, b = (c, b) if (abs(loop(c)) - 1) * (mag[i] - 1) > 0 else (a, c)
    wc = math.sqrt(a * b)
    return math.degrees(math.pi + np.angle(loop(wc))), wc


@pytest.fixture(scope="module")
def stock() -> quadctl.StabilityReport:
    return quadctl.load_study(STOCK, overrides=["steps=[]"]).report()


def _reference(vehicle: str, kind: str = "thrust_fraction") -> _Axis:
    v = quadctl.load_vehicle(vehicle)
    hover = v.hover_thrusts[0]
    if kind == "thrust_fraction":
        slope = THRUST_MAX / 65535
    else:  # the PWM duty on the vehicle's own curve, at the duty that hovers
        c0, c1, c2 = v.command_curve
        duty = (-c1 + math.sqrt(c1 * c1 + 4 * c2 * (hover - c0))) / (2 * c2)
        slope = (c1 + 2 * c2 * duty) / 65535
    # Legacy mixer: p = pitch / 2 on each motor, each 0.028 m from the y axis: My = 4 x 0.028 x slope / 2.
    arm = float(np.abs(v.rotor_positions[:, 0]).mean())
    return _Axis(v.inertia[1, 1], v.motor_time_constant, 4 * arm * slope / 2, v.gravity)


def _loop(rep: quadctl.StabilityReport, name: str):
    return next(c for c in rep.cascade if c.name == name)


def test_the_stock_tune_is_stable_on_the_measured_crazyflie(stock: quadctl.StabilityReport) -> None:
    assert stock.verdict == "stable"
    assert stock.multirate is not None and stock.multirate.verdict == "stable"
    assert all(c.verdict == "stable" for c in stock.cascade)


@pytest.mark.parametrize(
    ("loop", "band"),
    [("rate loop", (10.0, 300.0)), ("attitude loop", (1.0, 40.0)), ("velocity loop", (1.0, 20.0))],
)
def test_each_stock_loop_margin_equals_the_firmware_equations(
    stock: quadctl.StabilityReport, loop: str, band: tuple[float, float]
) -> None:
    """Pitch (rate, attitude) and x (velocity): the reported phase margin and crossover equal the reference's
    (the issue asks 1.5 deg; the two constructions agree to round-off of the crossover search)."""
    ref = _reference("crazyflie")
    fn = {
        "rate loop": lambda w: ref.rate_loop(np.exp(1j * w * 0.002)),
        "attitude loop": lambda w: ref.attitude_loop(np.exp(1j * w * 0.002)),
        "velocity loop": ref.velocity_loop,
    }[loop]
    pm, wc = _phase_margin(fn, *band)
    axis = "x" if loop == "velocity loop" else "pitch"
    m = next(m for m in _loop(stock, loop).margins if m.channel == axis)
    assert m.phase_margin_deg == pytest.approx(pm, abs=0.05), (loop, pm, wc)
    assert m.gain_crossover_rad_s == pytest.approx(wc, rel=1e-3)


def test_the_stock_rate_loop_figures(stock: quadctl.StabilityReport) -> None:
    """The figures the notebook and the README quote (thrust-fraction command, measured Crazyflie)."""
    roll = next(m for m in _loop(stock, "rate loop").margins if m.channel == "roll")
    assert roll.phase_margin_deg == pytest.approx(29.3, abs=0.05)
    assert roll.gain_crossover_rad_s == pytest.approx(43.9, abs=0.05)


def test_on_ideal_motors_the_rate_loop_gain_margin_is_small() -> None:
    """crazyflie_rotorpy (no motor lag): the stock D gain leaves the rate loop under 6 dB of gain margin."""
    study = {"vehicle": "crazyflie_rotorpy", "controller": {"type": "crazyflie"}, "steps": []}
    rep = quadctl.load_study(study).report()
    rate = _loop(rep, "rate loop")
    assert max(m.gain_margin_upper_db for m in rate.margins if m.channel in ("roll", "pitch")) < 6.0
    ref = _reference("crazyflie_rotorpy")
    w = np.geomspace(50.0, 1500.0, 6000)
    ph = np.unwrap([np.angle(ref.rate_loop(np.exp(1j * x * 0.002))) for x in w])
    i = int(np.nonzero(np.diff(np.sign(ph + math.pi)))[0][0])
    gm_ref = -20 * math.log10(abs(ref.rate_loop(np.exp(1j * w[i] * 0.002))))
    pitch = next(m for m in rate.margins if m.channel == "pitch")
    assert pitch.gain_margin_upper_db == pytest.approx(gm_ref, abs=0.05)


def test_the_command_model_changes_the_loop_gain() -> None:
    """PWM on the identified curve has more thrust per command unit at hover than the thrust fraction."""
    pwm = quadctl.load_study(
        {"vehicle": "crazyflie", "controller": {"type": "crazyflie", "motor_command": "pwm"}, "steps": []}
    ).report()
    ref = _reference("crazyflie", "pwm")
    pm, _ = _phase_margin(lambda w: ref.rate_loop(np.exp(1j * w * 0.002)), 10.0, 300.0)
    pitch = next(m for m in _loop(pwm, "rate loop").margins if m.channel == "pitch")
    assert pitch.phase_margin_deg == pytest.approx(pm, abs=0.05)
    assert pitch.gain_crossover_rad_s > 44.0


def test_axis_margins_are_never_better_than_the_worst_rotor(stock: quadctl.StabilityReport) -> None:
    assert [m.channel for m in stock.axis_margins] == ["u1", "Mx", "My", "Mz"]
    worst = min(m.phase_margin_deg for m in stock.margins)
    assert min(m.phase_margin_deg for m in stock.axis_margins) <= worst


def test_the_report_says_where_each_parameter_came_from() -> None:
    rep = quadctl.load_study(
        {"vehicle": "crazyflie", "controller": {"type": "crazyflie", "params": {"pid_rate.roll_kd": 3}}, "steps": []}
    ).report()
    d = rep.to_dict()["controller"]
    src = d["details"]["param_sources"] if "details" in d else d["param_sources"]
    assert src["pid_rate.roll_kd"] == "study"
    assert src["pid_rate.pitch_kd"].startswith("stock (src/modules/src/controller/attitude_pid_controller.c")


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"pid_rate.roll_kpp": 250}, "controller.params.pid_rate.roll_kpp"),
        ({"pid_rate.roll_kp": -1}, "controller.params.pid_rate.roll_kp"),
        ({"pid_rate.roll_kp": "fast"}, "controller.params.pid_rate.roll_kp"),
        ({"posCtlPid.thrustBase": 70000}, "controller.params.posCtlPid.thrustBase"),
        ({"pid_rate.rateFiltEn": 2}, "controller.params.pid_rate.rateFiltEn"),
        ({"pid_rate.omxFiltCut": 300}, "controller.params.pid_rate.omxFiltCut"),
    ],
)
def test_bad_parameters_name_the_field(params: dict, field: str) -> None:
    with pytest.raises(ConfigError) as e:
        quadctl.load_study({"vehicle": "crazyflie", "controller": {"type": "crazyflie", "params": params}}).report()
    assert e.value.path == field


def test_the_legacy_mixer_refuses_a_plus_layout() -> None:
    plus = quadctl.load_vehicle("crazyflie_rotorpy").to_dict()
    plus["rotors"] = {"layout": "plus", "arm_length": 0.046}
    with pytest.raises(DesignError, match="X quadrotor"):
        quadctl.load_study({"vehicle": plus, "controller": {"type": "crazyflie"}, "steps": []}).report()


def test_a_vehicle_the_firmware_cannot_lift_is_refused() -> None:
    """The Hummingbird's hover thrust is far above the Crazyflie build's THRUST_MAX of 0.12 N per motor."""
    with pytest.raises(DesignError, match="above 65535"):
        quadctl.load_study({"vehicle": "hummingbird", "controller": {"type": "crazyflie"}, "steps": []}).report()


@pytest.mark.parametrize("kind", ["thrust_fraction", "pwm"])
def test_the_law_starts_at_the_trim_that_holds_hover(kind: str) -> None:
    """From hover the flown firmware law holds it: with PWM commands thrustBase (36000) is below the hover
    command (41344 on the identified curve) and the vertical velocity integrator starts at the difference."""
    from quadctl.controllers.crazyflie import CrazyflieCascade, CrazyflieSpec

    plant = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    eq = plant.hover((0.0, 0.0, 1.0))
    law = CrazyflieCascade(plant, eq, CrazyflieSpec(type="crazyflie", motor_command=kind))
    res = quadctl.simulate(plant, law, eq, 1.0)
    assert res.status == "ok"
    # Round-off only: the trim is exact, so the state stays at hover (1e-9 m over 1 s of 1 kHz ticks).
    assert np.max(np.abs(res.x[:, :3] - eq.position)) < 1e-9
    np.testing.assert_allclose(res.thrust_cmd[-1], plant.vehicle.hover_thrusts, rtol=1e-9)


def test_the_flown_step_follows_the_linear_prediction() -> None:
    rep = quadctl.load_study(STOCK, overrides=["steps=[{axis: x, size: 0.5}]"]).report()
    (step,) = rep.steps
    assert step.status == "ok"
    nl, lin = step.nonlinear.metrics, step.linear.metrics
    assert nl.rise_time == pytest.approx(lin.rise_time, rel=0.02)
    assert nl.overshoot == pytest.approx(lin.overshoot, abs=1.0)


def _all_margins(rep: quadctl.StabilityReport) -> list[tuple[str, object]]:
    rows = [(f"{c.name} {m.channel}", m) for c in rep.cascade for m in c.margins]
    return (
        rows + [(f"axis {m.channel}", m) for m in rep.axis_margins] + [(f"rotor {m.channel}", m) for m in rep.margins]
    )


def test_the_tuned_parameters_meet_the_margins_on_every_loop_and_axis() -> None:
    """configs/crazyflie/crazyflie_tuned.yaml: PM >= 45 deg, GM >= 6 dB both sides, delay margin >= 10 ms on
    each cascade loop's every axis, each axis channel and each rotor of the measured Crazyflie.

    And no phase crossing at w = 0: every loop here keeps a multiple integrator, so L has a pole there and a
    fast form's L is round-off of either sign (rotors F2 and F4 reported "crossings" of -222.7 and -218.0 dB
    at |L| ~ 1e11, the rate loop's pitch and yaw their lower gain margins of -200.8 and -202.8 dB); the
    direct solve there gives |L| ~ 1e18."""
    rep = quadctl.load_study(ROOT / "configs" / "crazyflie" / "crazyflie_tuned.yaml", overrides=["steps=[]"]).report()
    assert rep.verdict == "stable" and rep.multirate is not None and rep.multirate.verdict == "stable"
    for name, m in _all_margins(rep):
        assert m.phase_margin_deg >= 45.0, name  # type: ignore[attr-defined]
        assert m.delay_margin_s >= 0.010, name  # type: ignore[attr-defined]
        for gm in (m.gain_margin_lower_db, m.gain_margin_upper_db):  # type: ignore[attr-defined]
            assert gm is None or abs(gm) >= 6.0, name
        assert all(c.frequency_rad_s > 0.0 for c in m.crossings), name  # type: ignore[attr-defined]


def test_tune_searches_the_firmware_parameters(tmp_path: Path) -> None:
    """From too little rate-loop D (crazyflie_tune.yaml fails), quadctl tune over pid_rate.roll_kd and
    pitch_kd together finds a value that passes, and writes it back under the firmware's names."""
    from quadctl.explore.tune import parse_tune_field, tune

    st = quadctl.load_study(
        ROOT / "configs" / "crazyflie" / "crazyflie_tune.yaml",
        overrides=["steps=[{axis: x, size: 0.3}]", "simulation.duration=3"],
    )
    assert st.report().exit_code == 1
    field = parse_tune_field("controller.params.pid_rate.roll_kd,pitch_kd:2:10", st)
    assert field.paths == ("controller.params.pid_rate.roll_kd", "controller.params.pid_rate.pitch_kd")
    res = tune(st, [field], budget=8)
    assert res.after.exit_code == 0
    kd = res.values["controller.params.pid_rate.roll_kd"]
    assert 2.0 <= kd <= 10.0 and res.values["controller.params.pid_rate.pitch_kd"] == kd
    out = tmp_path / "tuned.yaml"
    res.write(out)
    back = quadctl.load_study(out, overrides=["steps=[]"])
    assert back.spec.controller.params["pid_rate.roll_kd"] == pytest.approx(kd)  # type: ignore[union-attr]


def test_a_firmware_parameter_is_set_by_its_path_with_or_without_the_study_naming_it() -> None:
    """``--set controller.params.pid_rate.roll_kd=3``: on a study without params (created nested, read as the
    firmware name) and on one that lists it (set whole); a nested mapping is the same parameter."""
    bare = quadctl.load_study(STOCK, overrides=["controller.params.pid_rate.roll_kd=3", "steps=[]"])
    listed = quadctl.load_study(
        {"vehicle": "crazyflie", "controller": {"type": "crazyflie", "params": {"pid_rate.roll_kd": 2}}},
        overrides=["controller.params.pid_rate.roll_kd=3"],
    )
    nested = quadctl.load_study(
        {"vehicle": "crazyflie", "controller": {"type": "crazyflie", "params": {"pid_rate": {"roll_kd": 3}}}}
    )
    for st in (bare, listed, nested):
        assert st.spec.controller.params == {"pid_rate.roll_kd": 3}  # type: ignore[union-attr]
