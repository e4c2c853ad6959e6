"""Nonlinear simulator: accuracy, singularity-free attitude, actuators, disturbances, status, batch."""

from __future__ import annotations

import control
import numpy as np
import pytest

import quadctl
from quadctl.controllers.base import ConstantThrusts, ControllerBase, HoverFeedforward, StateFeedback
from quadctl.plant import state_to_quat_state
from quadctl.rotations import euler_to_quat
from quadctl.sim import Bounds, Disturbance, Mismatch, initial_state, kernel, simulate, simulate_batch
from quadctl.sim.disturbances import encode, evaluate


@pytest.fixture(scope="module")
def cf() -> quadctl.Quadrotor:
    return quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))


def lqr_gain(plant: quadctl.Quadrotor, eq: quadctl.Equilibrium) -> np.ndarray:
    lin = quadctl.linearize(plant, eq, inputs="wrench")
    Q = np.diag([10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1])
    R = np.diag([10, 1e4, 1e4, 1e4])
    return control.lqr(lin.A, lin.B, Q, R)[0]


def moving_state() -> np.ndarray:
    # Tilted, rotating, moving.
    return np.array([0.1, -0.2, 1.0, 0.3, -0.2, 0.5, 0.5, -0.3, 0.2, 2.0, -1.5, 3.0])


def test_kernel_derivative_equals_plant(cf: quadctl.Quadrotor, rng: np.random.Generator) -> None:
    p = kernel.pack_params(cf.vehicle)
    out = np.empty(13)
    for _ in range(10):
        s = state_to_quat_state(np.concatenate([rng.normal(size=3), rng.uniform(-1, 1, 3), rng.normal(size=6)]))
        F = rng.uniform(0, 0.14, 4)
        f_world, tau_body = rng.normal(scale=0.1, size=3), rng.normal(scale=1e-4, size=3)
        D = encode(
            [
                Disturbance("constant", "force", tuple(f_world)),
                Disturbance("constant", "torque", tuple(tau_body), frame="body"),
            ]
        )
        kernel.derivative(s, F, 0.3, p, D, out)
        np.testing.assert_allclose(out, cf.dynamics_quat(s, F, force=f_world, torque=tau_body), rtol=1e-12, atol=1e-12)


def test_disturbance_profiles_agree_with_compiled() -> None:
    table = encode(
        [
            Disturbance("constant", "force", (1, 0, 0), start=0.2, end=0.6),
            Disturbance("ramp", "force", (0, 1, 0), start=0.1, end=0.5),
            Disturbance("sine", "torque", (0, 0, 1), freq_hz=2.0, phase=0.3),
            Disturbance("pulse", "force", (0, 0, 1), start=0.3, end=0.7),
        ]
    )
    for t in np.linspace(0, 1, 37):
        np.testing.assert_allclose(
            evaluate(table, t), [kernel.profile(table, k, t) for k in range(len(table))], atol=1e-15
        )
    assert evaluate(table, 0.3)[1] == pytest.approx(0.5)  # ramp halfway
    assert evaluate(table, 0.5)[3] == pytest.approx(1.0)  # gust peak at mid-window


def _open_loop(plant: quadctl.Quadrotor, rate: float, method: str = "rk4", rtol: float = 1e-10) -> np.ndarray:
    F = plant.vehicle.hover_thrusts * np.array([1.05, 0.97, 1.02, 0.99])
    res = simulate(
        plant,
        ConstantThrusts(F, rate_hz=10.0),
        moving_state(),
        1.0,
        physics_rate_hz=rate,
        method=method,
        rtol=rtol,
        atol=1e-13,
    )
    assert res.ok
    return res.x[-1]


def test_rk4_matches_dop853_and_converges_at_fourth_order(cf: quadctl.Quadrotor) -> None:
    ref = _open_loop(cf, 1000.0, "dop853", rtol=1e-10)
    x1 = _open_loop(cf, 1000.0)
    assert np.max(np.abs(x1[0:3] - ref[0:3])) < 1e-8  # m
    assert np.max(np.abs(x1[3:6] - ref[3:6])) < 1e-8  # rad
    tight = _open_loop(cf, 1000.0, "dop853", rtol=1e-13)
    x_coarse = _open_loop(cf, 250.0)
    x_fine = _open_loop(cf, 500.0)
    ratio = np.max(np.abs(x_coarse - tight)) / np.max(np.abs(x_fine - tight))
    assert 13.0 < ratio < 19.0, ratio  # 2^4 = 16 for a fourth-order method


def test_rk45_reference_runs(cf: quadctl.Quadrotor) -> None:
    ref = _open_loop(cf, 1000.0, "dop853", rtol=1e-10)
    np.testing.assert_allclose(_open_loop(cf, 1000.0, "rk45", rtol=1e-10), ref, atol=1e-7)


def test_roll_through_ninety_degrees(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 10))
    dist = [Disturbance("constant", "torque", (2e-5, 0, 0), frame="body")]
    res = simulate(cf, HoverFeedforward(cf), eq, 1.5, disturbances=dist)
    assert res.ok, res.message
    # Body roll angle about b1 = integral of p: passes 90 deg and beyond (a flip).
    assert res.x[:, 9].max() * 1.5 / 2 > np.pi / 2
    np.testing.assert_allclose(np.linalg.norm(res.quat, axis=1), 1.0, atol=1e-12)
    q_from_euler = euler_to_quat(res.x[:, 3], res.x[:, 4], res.x[:, 5])
    sign = np.sign(np.sum(q_from_euler * res.quat, axis=1))[:, None]
    np.testing.assert_allclose(q_from_euler * sign, res.quat, atol=1e-9)
    assert np.any(res.tilt > np.pi / 2)


class _Step(ControllerBase):
    """Thrust step at t_step (open loop)."""

    def __init__(self, f0: np.ndarray, f1: np.ndarray, t_step: float, rate_hz: float | None = None) -> None:
        self.f0, self.f1, self.t_step, self.rate_hz = f0, f1, t_step, rate_hz

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        return self.f1 if t >= self.t_step - 1e-12 else self.f0

    def reset(self) -> None:
        pass


def test_motor_lag_reaches_63_percent_in_one_time_constant() -> None:
    plant = quadctl.Quadrotor(quadctl.load_vehicle("hummingbird"))  # tau = 5 ms (RotorPy)
    v = plant.vehicle
    tau = v.motor_time_constant
    f0, f1 = v.hover_thrusts, v.hover_thrusts * 1.3
    res = simulate(plant, _Step(f0, f1, 0.1), plant.hover(), 0.2, physics_rate_hz=2000, output_rate_hz=2000)
    w0, w1 = np.sqrt(f0[0] / v.k_thrust), np.sqrt(f1[0] / v.k_thrust)
    k = round((0.1 + tau) * 2000)
    frac = (res.rotor_speed[k, 0] - w0) / (w1 - w0)
    assert frac == pytest.approx(1 - np.exp(-1), abs=1e-9)  # 63.2 %


def test_saturation_holds_whatever_the_controller_asks(cf: quadctl.Quadrotor) -> None:
    v = cf.vehicle

    class Wild(ControllerBase):
        rate_hz = 500.0

        def compute(self, t: float, x: np.ndarray) -> np.ndarray:
            return np.array([1e3, -1e3, 0.5 * v.thrust_max[0], np.inf])

        def reset(self) -> None:
            pass

    res = simulate(cf, Wild(), cf.hover((0, 0, 5)), 0.3)
    assert np.all(res.thrust <= v.thrust_max + 1e-15) and np.all(res.thrust >= v.thrust_min - 1e-15)
    assert res.status == "controller_error"  # inf is not a thrust
    assert "non-finite" in res.message

    class Nan(Wild):
        def compute(self, t: float, x: np.ndarray) -> np.ndarray:
            return np.full(4, np.nan) if t > 0.1 else v.hover_thrusts

    res = simulate(cf, Nan(), cf.hover((0, 0, 5)), 0.3)
    assert res.status == "controller_error" and "t = 0.102" in res.message
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.thrust))
    assert res.t[-1] == pytest.approx(0.102)

    class Big(Wild):
        def compute(self, t: float, x: np.ndarray) -> np.ndarray:
            return np.array([1e3, -1e3, 0.5 * v.thrust_max[0], 0.07])

    res = simulate(cf, Big(), cf.hover((0, 0, 5)), 0.05)
    # Always beyond the limits: the run flies to the end but does not count as ok (bounds.max_saturation).
    assert res.status == "saturated" and "saturated" in res.message
    np.testing.assert_allclose(res.thrust[-1], [v.thrust_max[0], v.thrust_min[0], 0.5 * v.thrust_max[0], 0.07])
    assert res.saturation_fraction == 1.0


def test_mass_mismatch_sinks_at_predicted_acceleration(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 10))
    res = simulate(cf, HoverFeedforward(cf), eq, 1.0, mismatch=Mismatch(mass_scale=1.2))
    a = cf.vehicle.gravity * (1 / 1.2 - 1)  # thrust m g on a 1.2 m body: z_dd = g / 1.2 - g
    np.testing.assert_allclose(res.x[:, 2], 10 + 0.5 * a * res.t**2, atol=1e-10)


def test_world_force_wind_and_body_torque(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 10))
    wind = Disturbance("constant", "force", (0.01, 0.0, 0.0), start=0.2)
    res = simulate(cf, HoverFeedforward(cf), eq, 0.6, disturbances=[wind])
    t = res.t
    expected = 0.5 * 0.01 / cf.vehicle.mass * np.clip(t - 0.2, 0, None) ** 2
    np.testing.assert_allclose(res.x[:, 0], expected, atol=1e-10)


def test_delay_shifts_the_command(cf: quadctl.Quadrotor) -> None:
    v = cf.vehicle
    ctrl = _Step(v.hover_thrusts, v.hover_thrusts * 1.1, 0.1, rate_hz=100.0)
    res0 = simulate(cf, ctrl, cf.hover(), 0.3)
    res2 = simulate(cf, ctrl, cf.hover(), 0.3, delay_steps=2)
    k0 = np.argmax(res0.thrust[:, 0] > v.hover_thrusts[0] * 1.05)
    k2 = np.argmax(res2.thrust[:, 0] > v.hover_thrusts[0] * 1.05)
    assert (k2 - k0) == 20  # 2 samples at 100 Hz = 20 physics steps at 1 kHz


def test_crash_and_divergence_status(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    res = simulate(cf, ConstantThrusts(np.zeros(4)), eq, 2.0, bounds=Bounds(ground_z=0.0))
    assert res.status == "crashed"
    t_hit = np.sqrt(2 * 1.0 / cf.vehicle.gravity)  # free fall from 1 m
    assert res.t[-1] == pytest.approx(t_hit, abs=2e-3) and "ground plane" in res.message
    # Positive feedback (a destabilising gain) runs away and is stopped at the bounds.
    K = -lqr_gain(cf, eq)
    res = simulate(
        cf,
        StateFeedback(cf, K, eq),
        initial_state(eq, attitude=(0.05, 0, 0)),
        5.0,
        bounds=Bounds(position=5.0, velocity=10.0, rate=50.0),
    )
    assert res.status == "diverged" and "diverged at t =" in res.message
    assert res.t[-1] < 5.0 and np.all(np.isfinite(res.x))


def test_lqr_hover_recovery_and_step_metrics(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    ctrl = StateFeedback(cf, lqr_gain(cf, eq), eq, rate_hz=500.0)
    res = simulate(cf, ctrl, initial_state(eq, position=(-0.3, 0, 0)), 8.0)
    assert res.ok
    m = res.step_metrics("x", 0.0)
    info = control.step_info(res.x[:, 0] - res.x[0, 0], T=res.t, yfinal=0.3)
    assert m.rise_time == pytest.approx(info["RiseTime"])
    assert m.settling_time == pytest.approx(info["SettlingTime"])
    assert m.overshoot == pytest.approx(info["Overshoot"])
    assert m.peak == pytest.approx(info["Peak"])
    assert abs(m.steady_state_error) < 1e-3


def test_batch_equals_sequential(cf: quadctl.Quadrotor, rng: np.random.Generator) -> None:
    eq = cf.hover((0, 0, 1))
    K = lqr_gain(cf, eq)
    ctrl = StateFeedback(cf, K, eq, rate_hz=500.0)
    X0 = np.stack(
        [initial_state(eq, position=rng.normal(scale=0.3, size=3), attitude=(0.1, -0.05, 0.2)) for _ in range(5)]
    )
    vehicles = [cf.vehicle.perturbed(mass_scale=s, inertia_scale=1.1) for s in (0.9, 1.0, 1.05, 1.1, 1.2)]
    batch = simulate_batch(cf, ctrl, X0, 2.0, vehicles=vehicles)
    assert batch.x.shape == (5, 2001, 12)
    for i in range(5):
        seq = simulate(quadctl.Quadrotor(vehicles[i]), ctrl, X0[i], 2.0)
        np.testing.assert_allclose(batch.x[i], seq.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.run(i).wrench, seq.wrench, atol=1e-12)
    # A raw gain works too.
    b2 = simulate_batch(cf, K, X0[:2] - 0 * X0[:2], 0.5)
    assert b2.x.shape[0] == 2


def test_noise_is_seeded(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    ctrl = StateFeedback(cf, lqr_gain(cf, eq), eq, rate_hz=500.0)
    std = [0.01] * 3 + [0.005] * 3 + [0.02] * 3 + [0.05] * 3
    a = simulate(cf, ctrl, eq, 1.0, noise_std=std, seed=7)
    b = simulate(cf, ctrl, eq, 1.0, noise_std=std, seed=7)
    c = simulate(cf, ctrl, eq, 1.0, noise_std=std, seed=8)
    np.testing.assert_array_equal(a.x, b.x)
    assert np.max(np.abs(a.x - c.x)) > 1e-6
    quiet = simulate(cf, ctrl, eq, 1.0)
    assert np.max(np.abs(quiet.x - eq.x)) < 1e-12


def test_batch_status_per_run(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    X0 = np.stack([eq.x, eq.x])
    X0[1, 2] = 0.2
    b = simulate_batch(cf, ConstantThrusts(np.zeros(4)), X0, 1.0, bounds=Bounds(ground_z=0.0))
    assert b.status == ("crashed", "crashed")
    assert b.n_valid[1] < b.n_valid[0]
    assert np.all(np.isfinite(b.x))


def test_export(cf: quadctl.Quadrotor, tmp_path) -> None:
    res = simulate(cf, HoverFeedforward(cf), cf.hover(), 0.05, output_rate_hz=100.0)
    assert len(res.t) == 6
    res.to_csv(tmp_path / "r.csv")
    data = np.loadtxt(tmp_path / "r.csv", delimiter=",")
    assert data.shape == (6, 1 + 12 + 4 + 4 + 4 + 4 + 4)
    res.to_npz(tmp_path / "r.npz")
    z = np.load(tmp_path / "r.npz")
    np.testing.assert_array_equal(z["x"], res.x)
    assert str(z["status"]) == "ok"


@pytest.mark.parametrize(
    ("kwargs", "path"),
    [
        ({"duration": -1.0}, "simulation.duration"),
        ({"physics_rate_hz": 0.0}, "simulation.physics_rate_hz"),
        ({"method": "euler"}, "simulation.method"),
        ({"delay_steps": -1}, "simulation.delay_steps"),
        ({"noise_std": -0.1}, "simulation.noise_std"),
    ],
)
def test_bad_simulation_settings(cf: quadctl.Quadrotor, kwargs: dict, path: str) -> None:
    args = {"duration": 1.0, **kwargs}
    with pytest.raises(quadctl.ConfigError) as info:
        simulate(cf, HoverFeedforward(cf), cf.hover(), **args)
    assert info.value.path == path


def test_controller_rate_must_divide_physics_rate(cf: quadctl.Quadrotor) -> None:
    with pytest.raises(quadctl.ConfigError, match="whole multiple"):
        simulate(cf, HoverFeedforward(cf, rate_hz=300.0), cf.hover(), 0.1)


def test_bounds_are_per_run_and_adaptive_runs_check_them(cf: quadctl.Quadrotor) -> None:
    eq = cf.hover((0, 0, 1))
    far = cf.hover((50, -40, 30))
    X0 = np.stack([eq.x, far.x])
    b = simulate_batch(cf, HoverFeedforward(cf), X0, 0.5, bounds=Bounds(position=1.0))
    assert b.status == ("ok", "ok")  # each run measured from its own start, not from the batch's
    res = simulate(
        cf, ConstantThrusts(np.zeros(4), rate_hz=100.0), eq, 2.0, method="dop853", bounds=Bounds(ground_z=0.0)
    )
    assert res.status == "crashed"
    assert res.t[-1] == pytest.approx(np.sqrt(2 / cf.vehicle.gravity), abs=2e-3)


def test_noise_needs_an_explicit_seed(cf: quadctl.Quadrotor) -> None:
    with pytest.raises(quadctl.ConfigError, match="explicit seed") as info:
        simulate(cf, HoverFeedforward(cf), cf.hover(), 0.1, noise_std=0.01)
    assert info.value.path == "simulation.seed"
    with pytest.raises(quadctl.ConfigError) as info:
        simulate(cf, HoverFeedforward(cf), cf.hover(), 0.1, output_rate_hz=300.0)
    assert info.value.path == "simulation.output_rate_hz"


@pytest.mark.parametrize("kind", ["lqi", "pd_cascade"])
def test_batch_equals_sequential_with_integrators(cf: quadctl.Quadrotor, kind: str, rng: np.random.Generator) -> None:
    from quadctl.controllers import build_controller

    eq = cf.hover((0, 0, 1))
    spec = {
        "lqi": {
            "type": "lqi",
            "rate_hz": 500,
            "Q": [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1],
            "R": [10, 1e4, 1e4, 1e4],
            "Qi": [5, 5, 20, 1],
        },
        "pd_cascade": {
            "type": "pd_cascade",
            "rate_hz": 500,
            "position": {"wn": [2, 2, 3], "zeta": [0.9, 0.9, 0.9], "ki": [0.2, 0.2, 0.5]},
            "attitude": {"mode": "split", "kp": [6, 6, 3], "rate_p": [40, 40, 20], "rate_i": [5, 5, 1]},
        },
    }[kind]
    ctrl = build_controller(spec, cf, eq)
    X0 = np.stack(
        [initial_state(eq, position=rng.normal(scale=0.4, size=3), attitude=(0.1, -0.1, 0.3)) for _ in range(4)]
    )
    vehicles = [cf.vehicle.perturbed(mass_scale=s) for s in (1.0, 1.1, 1.2, 0.95)]
    batch = simulate_batch(cf, ctrl, X0, 2.0, vehicles=vehicles)
    for i in range(4):
        seq = simulate(quadctl.Quadrotor(vehicles[i]), ctrl, X0[i], 2.0)
        np.testing.assert_allclose(batch.x[i], seq.x, rtol=0, atol=1e-12)


def test_saturation_counted_in_flight_equals_the_recordings(cf: quadctl.Quadrotor) -> None:
    """The RK4 paths count saturated samples while recording; the count is the recordings' own fraction."""
    from quadctl.metrics import saturated_fraction
    from quadctl.sim.loop import run
    from quadctl.sim.options import SimOptions

    eq = cf.hover((0, 0, 5))
    ctrl = StateFeedback(cf, lqr_gain(cf, eq), eq, rate_hz=500.0)
    # Offsets that drive the rotors into their limits for part of the run (none at hover).
    X0 = np.stack([initial_state(eq, position=(p, 0, 0), attitude=(0.5 * p, 0, 0)) for p in (0.0, 0.3, 1.0, 2.0)])
    for compiled in (True, False):
        opts = SimOptions(bounds=Bounds(max_saturation=1e-9), compiled=compiled)
        raw = run([cf] * 4, ctrl, X0, 1.0, opts, batched=True)
        expect = saturated_fraction(raw.rec["f"], raw.rec["cmd"], raw.fmin[:, None, :], raw.fmax[:, None, :])
        hit = raw.status == kernel.STATUS_SATURATED
        assert hit.any() and not hit.all(), raw.status
        assert np.all((expect > 0) & (expect < 1) | ~hit)
        np.testing.assert_array_equal(raw.saturation[hit], expect[hit])
        assert np.all(expect[~hit] == 0)


def test_limit_fraction_is_the_mean_of_the_limit_mask(rng: np.random.Generator) -> None:
    from quadctl.metrics import at_rotor_limit, limit_fraction

    fmin, fmax = np.array([0.0, 0.0, 0.1, 0.0]), np.full(4, 0.5)
    thrust = rng.uniform(0.0, 0.5, (999, 4))
    thrust[::7, 1] = 0.5  # at the top
    thrust[::11, 2] = 0.1 + 1e-12  # within 1e-9 of the bottom
    thrust[::13, 3] = 0.5 - 1e-9  # just outside the tolerance: not at the limit
    assert limit_fraction(thrust, fmin, fmax) == at_rotor_limit(thrust, fmin, fmax).mean() > 0.2


def test_batch_peaks_and_axis_equal_the_per_run_figures(cf: quadctl.Quadrotor) -> None:
    """A sweep reduces each batch in compiled passes (``BatchResult.peaks``, ``.axis``): the same figures,
    bit for bit, as each run's own arrays give (``tilt_angle``, ``thrust.max()``, ``limit_fraction``,
    ``signal``), over its valid samples only: a crashed run's held tail and an unwrapped yaw included."""
    from quadctl.metrics import limit_fraction
    from quadctl.sim.result import tilt_angle
    from quadctl.states import YAW, signal

    eq = cf.hover((0, 0, 1))
    ctrl = StateFeedback(cf, lqr_gain(cf, eq), eq, rate_hz=500.0)
    x0 = np.stack([initial_state(eq, attitude=(0.4, -0.2, 3.0)), initial_state(eq, position=(0.5, 0, 0)),
                   initial_state(eq, position=(0, 0, -0.5))])  # fmt: skip
    x0[2, 8] = -20.0  # thrown down at the ground: it crashes, its tail holds the last sample
    batch = simulate_batch(cf, ctrl, x0, 1.0, bounds=Bounds(ground_z=0.0))
    assert batch.status[2] == "crashed" and batch.n_valid[2] < batch.x.shape[1]
    peaks = batch.peaks()
    for j in range(batch.n_runs):
        n = int(batch.n_valid[j])
        th = batch.thrust[j, :n]
        fmin, fmax = batch.thrust_min[j], batch.thrust_max[j]
        expect = [tilt_angle(batch.quat[j, :n]).max(), th.max(), limit_fraction(th, fmin, fmax)]
        assert peaks[j].tolist() == [float(v) for v in expect], j
        for index in (0, 2, YAW):
            np.testing.assert_array_equal(batch.axis(index, 0.25)[j], signal(batch.x[j], index) - 0.25)
    assert peaks[0, 0] > 0.4 and peaks[0, 2] > 0.0  # a real tilt, recovered from at the thrust limits


@pytest.mark.parametrize("compiled", [True, False])
def test_a_batch_flown_for_its_figures_alone_gives_what_its_recording_gives(
    cf: quadctl.Quadrotor, compiled: bool
) -> None:
    """``simulate_batch_figures`` keeps no recording: each run's figures are tallied as it flies. They equal,
    bit for bit, what the recorded batch's arrays give over each run's valid samples (peak tilt, peak
    thrust, the fraction at a thrust limit, the last position), at a 2 kHz physics rate that records every
    second step, for a run that crashes between two recorded steps, one at the thrust limits and one that
    recovers, on the compiled law and on the Python path."""
    from quadctl.metrics import limit_fraction
    from quadctl.sim import simulate_batch_figures
    from quadctl.sim.result import tilt_angle

    eq = cf.hover((0, 0, 1))
    ctrl = StateFeedback(cf, lqr_gain(cf, eq), eq, rate_hz=500.0)
    x0 = np.stack([initial_state(eq, attitude=(0.4, -0.2, 3.0)), initial_state(eq, position=(0.5, 0, 0)),
                   initial_state(eq, position=(0, 0, -0.5))])  # fmt: skip
    x0[2, 8] = -20.0
    kw = dict(bounds=Bounds(ground_z=0.0), physics_rate_hz=2000.0, compiled=compiled)
    batch = simulate_batch(cf, ctrl, x0, 1.0, **kw)
    figures = simulate_batch_figures(cf, ctrl, x0, 1.0, **kw)
    assert batch.status == figures.status and batch.message == figures.message
    assert batch.status[2] == "crashed" and batch.n_valid[2] < batch.x.shape[1]
    np.testing.assert_array_equal(figures.n_valid, batch.n_valid)
    for j in range(batch.n_runs):
        n = int(batch.n_valid[j])
        th, fmin, fmax = batch.thrust[j, :n], batch.thrust_min[j], batch.thrust_max[j]
        expect = [tilt_angle(batch.quat[j, :n]).max(), th.max(), limit_fraction(th, fmin, fmax)]
        got = [figures.peak_tilt[j], figures.peak_thrust[j], figures.limit_fraction[j]]
        assert [float(v) for v in got] == [float(v) for v in expect], j
        assert figures.final_position[j].tolist() == batch.x[j, n - 1, 0:3].tolist(), j
    assert figures.limit_fraction[0] > 0.0 and figures.peak_tilt[0] > 0.4


def test_reused_recordings_equal_fresh_ones(cf: quadctl.Quadrotor) -> None:
    """Batches flown one after another into the same buffers give what fresh buffers give, also when a
    run ends early (its tail is the last real sample, not the earlier batch's) and on the Python path."""
    from quadctl.sim.loop import Recordings
    from quadctl.sim.options import SimOptions

    eq = cf.hover((0, 0, 1))
    ctrl = StateFeedback(cf, lqr_gain(cf, eq), eq, rate_hz=500.0)
    calm = np.stack([initial_state(eq, position=(p, 0, 0)) for p in (0.1, -0.2, 0.3, 0.0, 0.2)])
    # The second batch is smaller and its last run crashes at once (thrown down at the ground).
    rough = np.stack([initial_state(eq, attitude=(0.3, 0, 0)), initial_state(eq, position=(0, 0, -0.5))])
    rough[1, 8] = -20.0
    bounds = Bounds(ground_z=0.0)
    rec = Recordings()
    for compiled in (True, False):
        opts = SimOptions(bounds=bounds, compiled=compiled)
        first = simulate_batch(cf, ctrl, calm, 1.0, opts, recordings=rec)
        np.testing.assert_array_equal(first.x, simulate_batch(cf, ctrl, calm, 1.0, opts).x)
        reused = simulate_batch(cf, ctrl, rough, 1.0, opts, recordings=rec)
        fresh = simulate_batch(cf, ctrl, rough, 1.0, opts)
        assert reused.status == fresh.status and fresh.status[1] == "crashed"
        for name in ("x", "quat", "thrust", "thrust_cmd", "rotor_speed"):
            np.testing.assert_array_equal(getattr(reused, name), getattr(fresh, name), err_msg=name)
        # The buffers were reused, not reallocated: the result is a view of the first batch's arrays.
        assert np.shares_memory(reused.x, first.x)
