"""The flight stacks' cascades compiled (quadctl/controllers/compiled_px4.py, compiled_crazyflie.py) fly as
their Python steps do, to round-off, on every branch the variants below reach."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import quadctl
from quadctl.controllers.compiled import (
    LAW_CRAZYFLIE,
    LAW_PX4,
    LAW_SCRATCH,
    LAW_WORK,
    OBSERVER_STATES,
    STATE_LEN,
    observer_rows,
)
from quadctl.controllers.compiled_crazyflie import STATE_NEEDED as CRAZYFLIE_STATE
from quadctl.controllers.compiled_px4 import STATE_NEEDED as PX4_STATE
from quadctl.controllers.crazyflie import CrazyflieCascade
from quadctl.controllers.px4 import PX4Cascade
from quadctl.controllers.px4.params import parse_params
from quadctl.controllers.spec import CrazyflieSpec, PX4Spec
from quadctl.sim import SimOptions, initial_state, simulate

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PARAMS = ROOT / "configs" / "px4" / "px4_default.params"

# Each set moves a law onto other branches. PX4: an uneven 800/250 Hz schedule (runs every 3 or 4
# samples), every filter off, a thrust curve, no hover-thrust estimator off its trim, no yaw weight;
# tight velocity and tilt limits so the saturations act. Crazyflie: the rate and attitude D filters on,
# feed-forward, PWM commands, tight tilt and velocity limits.
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "px4-default": ("px4", {}),
    "px4-uneven-filters-off-curve": ("px4", {
        "IMU_GYRO_RATEMAX": 800, "IMU_INTEG_RATE": 250, "MPC_VELD_LP": 0, "IMU_GYRO_CUTOFF": 0,
        "IMU_DGYRO_CUTOFF": 0, "MC_YAW_TQ_CUTOFF": 0, "THR_MDL_FAC": 0.3, "MPC_USE_HTE": 0,
        "MPC_THR_HOVER": 0.4, "MC_YAW_WEIGHT": 0,
    }),
    "px4-limits": ("px4", {
        "MPC_XY_VEL_MAX": 1.5, "MPC_TILTMAX_AIR": 20, "MPC_Z_VEL_MAX_UP": 0.5, "MC_ROLLRATE_MAX": 90,
    }),
    "crazyflie-stock": ("crazyflie", {}),
    "crazyflie-filters-ff-pwm": ("crazyflie", {
        "motor_command": "pwm",
        "params": {"pid_rate.rateFiltEn": 1, "pid_attitude.attFiltEn": 1, "pid_rate.roll_kff": 5.0,
                   "velCtlPid.vxKFF": 1.0, "posCtlPid.zKi": 0.0},
    }),
    "crazyflie-limits": ("crazyflie", {
        "params": {"posCtlPid.rLimit": 8.0, "posCtlPid.pLimit": 8.0, "posCtlPid.xVelMax": 0.3,
                   "posCtlPid.zVelMax": 0.3},
    }),
}  # fmt: skip


def _law(name: str) -> tuple[quadctl.Quadrotor, PX4Cascade | CrazyflieCascade, float]:
    """The plant, the law and the kick's size [m] (the Crazyflie flies smaller steps)."""
    stack, given = VARIANTS[name]
    if stack == "px4":
        plant = quadctl.Quadrotor(quadctl.load_vehicle("px4-quadx"))
        params = {**parse_params(DEFAULT_PARAMS.read_text()).values, **given}
        return plant, PX4Cascade(plant, plant.hover((0, 0, 1)), PX4Spec(type="px4", params=params)), 1.0
    plant = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    return plant, CrazyflieCascade(plant, plant.hover((0, 0, 1)), CrazyflieSpec(type="crazyflie", **given)), 0.3


@pytest.mark.parametrize("name", list(VARIANTS))
def test_the_compiled_cascade_flies_the_python_laws_trajectory(name: str) -> None:
    plant, law, size = _law(name)
    eq = law.equilibrium
    # A large kick: metres off, tilted 0.6 rad and yawed, spinning; with noise, a delay and a gust, so the
    # rotors saturate and the integrators and limits act.
    x0 = initial_state(
        eq, position=(3.0 * size, -2.0 * size, -0.5 * size), attitude=(0.6, -0.3, 1.0), rates=(4.0, 0.0, -2.0)
    )
    opts = SimOptions(
        physics_rate_hz=4000,
        noise_std=tuple([1e-3] * 6 + [1e-2] * 6),
        seed=5,
        delay_steps=1,
        disturbances=(quadctl.Disturbance("pulse", "force", (0.2 * plant.vehicle.mass, 0, 0), start=0.5, end=1.0),),
    )
    fast = simulate(plant, law, x0, 3.0, opts)
    slow = simulate(plant, law, x0, 3.0, opts, compiled=False)
    assert fast.status == slow.status == "ok"
    assert fast.saturation_fraction > 0
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.thrust_cmd, slow.thrust_cmd, rtol=0, atol=1e-9 * plant.vehicle.mass)
    # The kick is one the law recovers from: flown on (compiled only), the vehicle is back at its set-point.
    back = simulate(plant, law, x0, 15.0, opts)
    assert back.status == "ok" and np.linalg.norm(back.x[-1, 0:3] - eq.position) < 0.1


@pytest.mark.parametrize("name", ["px4-default", "crazyflie-stock"])
def test_the_compiled_law_moves_with_the_set_point(name: str) -> None:
    plant, law, size = _law(name)
    target = np.array([size, 0.5 * size, 1.0 + 0.5 * size])
    moved = law.with_reference(target, 0.4)
    run = simulate(plant, moved, law.equilibrium.x, 12.0, physics_rate_hz=4000)
    assert run.status == "ok"
    assert np.linalg.norm(run.x[-1, 0:3] - target) < 0.02 and abs(run.x[-1, 5] - 0.4) < 0.02


def test_the_compiled_laws_fit_the_simulators_state_and_scratch() -> None:
    assert STATE_LEN >= max(PX4_STATE, CRAZYFLIE_STATE)
    assert LAW_SCRATCH >= 50  # px4_step's scratch (the Crazyflie's needs 15 + n)
    # The observer law's z = [s, e] before LAW_WORK, its padded product rows after it, for any rotor count.
    assert OBSERVER_STATES + 12 <= LAW_WORK
    for n in range(1, 13):
        assert all(LAW_WORK + observer_rows(n, q) <= LAW_SCRATCH + n for q in range(OBSERVER_STATES + 1))
    for name, kind in (("px4-default", LAW_PX4), ("crazyflie-stock", LAW_CRAZYFLIE)):
        _, law, _ = _law(name)
        assert law.compiled_law().kind == kind
