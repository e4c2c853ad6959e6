"""Synthetic flight logs from quadctl's own simulator, for the identification's estimator tests.

A vehicle that is not a Crazyflie (heavier, its own inertia, a 45 ms motor lag, yaw ratio 0.012 m) flown by
an LQR with seeded sensor noise, which keeps every axis excited. What the fit does not model is added on
purpose and seeded: white gyro noise in the logged rates (vibration that passes the gyro filter), a broadband
body torque (turbulence) the vehicle really feels, and a rotor-reaction torque about z.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import quadctl
from quadctl.identify.fit import Geometry
from quadctl.identify.logs import FlightLog
from quadctl.sim import Disturbance, simulate

K_THRUST = 3.0e-8
W_MAX = 3000.0
TRUTH = {"mass": 0.045, "inertia": (2.2e-5, 3.0e-5, 5.0e-5), "tau": 0.045, "kappa": 0.012}
POSITIONS = ((0.035, -0.035), (-0.035, -0.035), (-0.035, 0.035), (0.035, 0.035))
SIGNS = (-1, 1, -1, 1)
GEOMETRY = Geometry(positions=POSITIONS, yaw_signs=tuple(float(s) for s in SIGNS))


def vehicle() -> dict:
    """The synthetic vehicle as a study's ``vehicle`` section."""
    return {
        "name": "synthetic", "mass": TRUTH["mass"], "inertia": list(TRUTH["inertia"]), "k_thrust": K_THRUST,
        "k_moment": K_THRUST * TRUTH["kappa"], "rotor_speed": {"min": 0.0, "max": W_MAX},
        "motor_time_constant": TRUTH["tau"],
        "rotors": {"layout": "custom", "positions": [[x, y, 0] for x, y in POSITIONS], "yaw_signs": list(SIGNS)},
    }  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Flight:
    log: FlightLog
    #: The simulated rates and the logged ones (with the gyro noise) [rad/s], (k, 3).
    true_rates: np.ndarray


def _turbulence(rng: np.random.Generator, std: float, duration: float) -> list[Disturbance]:
    """A body torque of ``std`` [N m] per roll/pitch axis: 40 sines of random phase, 8-60 Hz (its
    correlation dies within ~25 ms, shorter than the fit's instrument lags)."""
    out = []
    for ax in range(2):
        freqs = rng.uniform(8.0, 60.0, 40)
        amp = std * np.sqrt(2.0 / len(freqs))
        for f, ph in zip(freqs, rng.uniform(0, 2 * np.pi, len(freqs)), strict=True):
            vec = [0.0, 0.0, 0.0]
            vec[ax] = amp
            out.append(Disturbance(kind="sine", target="torque", frame="body", vector=tuple(vec), freq_hz=float(f),
                                   phase=float(ph), start=0.0, end=duration))  # fmt: skip
    return out


def fly(
    seed: int,
    *,
    duration: float = 30.0,
    gyro_noise_deg: float = 0.0,
    turbulence: float = 0.0,
    excitation: float = 1.0,
    rotor_inertia: float = 0.0,
    path: str = "synthetic",
) -> Flight:
    """One seeded flight; ``excitation`` scales the controller's sensor noise (the flight's own excitation),
    ``gyro_noise_deg`` [deg/s] is white noise added to the logged rates, ``turbulence`` [N m] the std of the
    broadband body torque per roll/pitch axis, ``rotor_inertia`` [kg m^2] each rotor's, whose reaction torque
    ``s_i J_r w_i'`` turns the body about z as the lagging rotors speed up and slow down.

    quadctl's simulator has no rotor inertia: the reaction is added to the logged yaw rate by integrating its
    torque over ``Izz``, ``(J_r / Izz) sum_i s_i (w_i - w_i(0))``, exact for the yaw axis (the commands then
    flown are the recorded ones; the reaction does not feed back into them)."""
    rng = np.random.default_rng(seed)
    scale = excitation * rng.uniform(0.75, 1.0, 4)
    study = quadctl.load_study(
        {
            "vehicle": vehicle(),
            "hover": {"position": [0, 0, 1]},
            "controller": {
                "type": "lqr", "rate_hz": 1000, "input": "wrench",
                "bryson": {
                    "max_state": {"position": [0.3, 0.3, 0.3], "attitude_deg": [10, 10, 10], "velocity": [1, 1, 1],
                                  "body_rates": [2, 2, 2]},
                    "max_input": [0.2, 1e-3, 1e-3, 1e-3],
                },
            },
            "simulation": {
                "duration": duration, "physics_rate_hz": 1000,
                "noise": {
                    "std": {
                        "position": [0.01 * scale[0], 0.01 * scale[0], 0.15 * scale[1]],
                        "attitude": [0.1 * scale[2], 0.1 * scale[2], 0.25 * scale[2]],
                        "velocity": [0.02, 0.02, 0.4],
                        "body_rates": [2.5 * scale[3], 2.5 * scale[3], 5.0 * scale[3]],
                    },
                    "seed": int(seed),
                },
            },
        }
    )  # fmt: skip
    s = study.setup
    options = s.options
    if turbulence:
        options = options.model_copy(update={"disturbances": tuple(_turbulence(rng, turbulence, duration))})
    sim = simulate(s.flown_plant, s.design.with_reference(np.array([0.0, 0.0, 1.0]), 0.0), s.equilibrium.x,
                   s.duration, options)  # fmt: skip
    assert sim.status == "ok", sim.status
    # The logged command: the commanded rotor speed over full scale (F = k w^2 with the lag on w), so the
    # curve is c2 = k w_max^2 with c0 = c1 = 0.
    cmd = np.sqrt(np.clip(sim.thrust_cmd, 0, None) / K_THRUST) / W_MAX
    acc = sim.thrust.sum(axis=1) / TRUTH["mass"]
    rates = sim.x[:, 9:12].copy()
    if rotor_inertia:
        w = np.sqrt(np.clip(sim.thrust, 0, None) / K_THRUST)
        rates[:, 2] += rotor_inertia / TRUTH["inertia"][2] * ((w - w[0]) @ np.asarray(SIGNS, dtype=float))
    logged = rates + np.radians(gyro_noise_deg) * rng.standard_normal(rates.shape)
    zeros = np.zeros_like(acc)
    log = FlightLog(path=path, format="crazyflie-usd", t=sim.t + 10.0, gyro=logged,
                    specific_force=np.column_stack([zeros, zeros, acc]), commands=cmd)  # fmt: skip
    return Flight(log, rates)
