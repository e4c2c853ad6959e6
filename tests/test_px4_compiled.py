"""PX4's cascade compiled (quadctl/controllers/compiled_px4.py) flies as its Python step does, to round-off."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import quadctl
from quadctl.controllers.compiled import LAW_WORK, OBSERVER_STATES, STATE_LEN
from quadctl.controllers.compiled_px4 import SIZE, STATE_NEEDED
from quadctl.controllers.px4 import PX4Cascade
from quadctl.controllers.px4.params import parse_params
from quadctl.controllers.spec import PX4Spec
from quadctl.sim import SimOptions, initial_state, simulate

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PARAMS = ROOT / "configs" / "px4" / "px4_default.params"

# Each set moves the law onto other branches: an uneven 800/250 Hz schedule (runs every 3 or 4 samples),
# every filter off, a thrust curve, no hover-thrust estimator off its trim, no yaw weight; tight velocity
# and tilt limits so the saturations act.
VARIANTS = {
    "default": {},
    "uneven-filters-off-curve": {
        "IMU_GYRO_RATEMAX": 800, "IMU_INTEG_RATE": 250, "MPC_VELD_LP": 0, "IMU_GYRO_CUTOFF": 0,
        "IMU_DGYRO_CUTOFF": 0, "MC_YAW_TQ_CUTOFF": 0, "THR_MDL_FAC": 0.3, "MPC_USE_HTE": 0,
        "MPC_THR_HOVER": 0.4, "MC_YAW_WEIGHT": 0,
    },
    "limits": {"MPC_XY_VEL_MAX": 1.5, "MPC_TILTMAX_AIR": 20, "MPC_Z_VEL_MAX_UP": 0.5, "MC_ROLLRATE_MAX": 90},
}  # fmt: skip


def _law(overrides: dict[str, float]) -> tuple[quadctl.Quadrotor, PX4Cascade]:
    plant = quadctl.Quadrotor(quadctl.load_vehicle("px4-quadx"))
    params = {**parse_params(DEFAULT_PARAMS.read_text()).values, **overrides}
    return plant, PX4Cascade(plant, plant.hover((0, 0, 1)), PX4Spec(type="px4", params=params))


@pytest.mark.parametrize("name", list(VARIANTS))
def test_the_compiled_px4_law_flies_the_python_laws_trajectory(name: str) -> None:
    plant, law = _law(VARIANTS[name])
    eq = law.equilibrium
    # A large kick: 3 m off, tilted 0.6 rad and yawed, spinning; with noise, a delay and a gust, so the
    # rotors saturate and the rate integrators hold.
    x0 = initial_state(eq, position=(3.0, -2.0, -0.5), attitude=(0.6, -0.3, 1.0), rates=(4.0, 0.0, -2.0))
    opts = SimOptions(
        physics_rate_hz=4000,
        noise_std=tuple([1e-3] * 6 + [1e-2] * 6),
        seed=5,
        delay_steps=1,
        disturbances=(quadctl.Disturbance("pulse", "force", (0.5, 0, 0), start=0.5, end=1.0),),
    )
    fast = simulate(plant, law, x0, 3.0, opts)
    slow = simulate(plant, law, x0, 3.0, opts, compiled=False)
    assert fast.status == slow.status == "ok"
    assert fast.saturation_fraction > 0
    np.testing.assert_allclose(fast.x, slow.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.thrust_cmd, slow.thrust_cmd, rtol=0, atol=1e-9)
    # The kick is one the law recovers from: flown on (compiled only), the vehicle is back at its set-point.
    back = simulate(plant, law, x0, 15.0, opts)
    assert back.status == "ok" and np.linalg.norm(back.x[-1, 0:3] - eq.position) < 0.1


def test_the_compiled_law_moves_with_the_set_point_and_fits_the_state_vector() -> None:
    plant, law = _law({})
    moved = law.with_reference(np.array([1.0, 0.5, 1.5]), 0.4)
    run = simulate(plant, moved, law.equilibrium.x, 6.0, physics_rate_hz=2000)
    assert run.status == "ok"
    assert np.linalg.norm(run.x[-1, 0:3] - [1.0, 0.5, 1.5]) < 0.05 and abs(run.x[-1, 5] - 0.4) < 0.02
    assert STATE_LEN >= STATE_NEEDED and SIZE == len(law.linear_maps().Ac)
    assert LAW_WORK + OBSERVER_STATES >= 50  # px4_step's scratch
