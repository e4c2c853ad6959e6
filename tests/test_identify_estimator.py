"""The identification's estimators on synthetic flights whose truth is known (tests/synthetic_flight.py): the
inertia where the unexplained part lives in the rates or in the torques, and the intervals' coverage over
flights that differ in their excitation and their noise."""

from __future__ import annotations

import re

import numpy as np
import pytest

from quadctl.identify.fit import identify
from tests.synthetic_flight import GEOMETRY, K_THRUST, TRUTH, W_MAX, fly

pytestmark = pytest.mark.slow

#: The command that holds the synthetic vehicle's weight on its curve F = k (w_max c)^2.
HOVER_COMMAND = float(np.sqrt(TRUTH["mass"] * 9.81 / 4 / K_THRUST) / W_MAX)


def _said(warnings: tuple[str, ...], axis: str) -> dict[str, float]:
    """The least-squares slopes and the fit's R^2 that the warnings give for ``axis`` ("Ixx" or "Iyy")."""
    (line,) = [w for w in warnings if w.startswith(axis + ":")]
    ls, other = re.findall(r"gives ([0-9.e+-]+) and the other direction ([0-9.e+-]+)", line)[0]
    r2 = re.findall(r"R\^2 = ([0-9.]+)", line)[0]
    return {"least_squares": float(ls), "other": float(other), "r2": float(r2)}


@pytest.mark.parametrize(
    ("where", "seed", "noise"),
    [
        # 45 deg/s of white noise in the logged rates (vibration that passes the gyro filter): R^2 0.83 / 0.70.
        ("rates", 3, {"gyro_noise_deg": 45.0}),
        # 8e-4 N m of broadband body torque (turbulence) the vehicle feels and the model does not: R^2 0.74 / 0.73.
        ("torques", 1, {"turbulence": 8e-4}),
    ],
)
def test_the_inertia_is_found_wherever_the_unexplained_part_lives(where: str, seed: int, noise: dict) -> None:
    """The real fit's R^2 is about 0.75; a synthetic flight with that much unexplained, once in each place.
    Instrumental variables: within 5 % of the truth with the interval covering it (measured: Ixx -0.9 %,
    Iyy +1.7 % with rate noise; +3.8 %, +2.8 % with turbulence). Least squares of the torque on the angular
    acceleration, the fit before, is biased low by either (measured -16 % / -30 % with rate noise, -30 % / -31 %
    with turbulence), and the other direction is -5 % with turbulence."""
    r = identify([fly(seed, **noise).log], TRUTH["mass"], GEOMETRY, izz=TRUTH["inertia"][2], bootstrap=100)
    for ax, name in enumerate(("Ixx", "Iyy")):
        truth = TRUTH["inertia"][ax]
        e = r.inertia[ax]
        said = _said(r.warnings, name)
        assert 0.6 < said["r2"] < 0.9, said  # as unexplained as the real flights
        assert e.value == pytest.approx(truth, rel=0.05), (name, e)
        assert e.ci95[0] <= truth <= e.ci95[1], (name, e)
        assert said["least_squares"] < 0.95 * truth, said


def test_each_interval_covers_the_truth_over_flights_that_differ() -> None:
    """Twelve flights, each with its own excitation (the controller's sensor noise scaled by 0.7-1.3, which
    moves every axis differently), gyro noise (0-45 deg/s) and turbulence (0-6e-4 N m): each parameter's 95 %
    interval covers the truth in at least 80 % of them (measured: Ixx 11 of 12, every other parameter 12)."""
    names = ("motor_time_constant", "inertia_xx", "inertia_yy", "yaw_moment_per_thrust", "hover_command")
    truth = (TRUTH["tau"], TRUTH["inertia"][0], TRUTH["inertia"][1], TRUTH["kappa"], HOVER_COMMAND)
    covered = np.zeros(len(names), dtype=int)
    n = 12
    for seed in range(n):
        rng = np.random.default_rng(1000 + seed)
        noise = {
            "gyro_noise_deg": float(rng.uniform(0.0, 45.0)),
            "turbulence": float(rng.uniform(0.0, 6e-4)),
            "excitation": float(rng.uniform(0.7, 1.3)),
        }
        r = identify([fly(seed, **noise).log], TRUTH["mass"], GEOMETRY, izz=TRUTH["inertia"][2], bootstrap=100,
                     seed=seed)  # fmt: skip
        assert r.yaw_moment_per_thrust is not None
        est = (r.motor_time_constant, r.inertia[0], r.inertia[1], r.yaw_moment_per_thrust, r.hover_command)
        covered += [e.ci95[0] <= t <= e.ci95[1] for e, t in zip(est, truth, strict=True)]
    assert all(covered >= 0.8 * n), dict(zip(names, covered.tolist(), strict=True))


def test_the_yaw_ratio_is_found_beside_the_rotors_reaction() -> None:
    """Rotors of 1e-8 kg m^2 that lag their commands turn the body as they speed up (``s_i J_r w_i'``). Fitted
    without that term the yaw ratio came out 8.2 % low (measured, seed 1, before the term was modelled); with
    it, the ratio within 5 % and inside its interval, and ``J_r dw/dc`` = 1e-8 x 3000 rad/s within 5 %
    (measured: within 0.1 % and +0.3 %)."""
    r = identify([fly(1, rotor_inertia=1e-8).log], TRUTH["mass"], GEOMETRY, izz=TRUTH["inertia"][2], bootstrap=100)
    k = r.yaw_moment_per_thrust
    assert k is not None and r.rotor_reaction is not None
    assert k.value == pytest.approx(TRUTH["kappa"], rel=0.05) and k.ci95[0] <= TRUTH["kappa"] <= k.ci95[1]
    truth = 1e-8 * W_MAX
    assert r.rotor_reaction.value == pytest.approx(truth, rel=0.05)
    assert r.rotor_reaction.ci95[0] <= truth <= r.rotor_reaction.ci95[1]
    # Without rotor inertia the term is nothing (measured 1e-7 against the 3e-5 above).
    still = identify([fly(1).log], TRUTH["mass"], GEOMETRY, izz=TRUTH["inertia"][2], bootstrap=100)
    assert still.rotor_reaction is not None and abs(still.rotor_reaction.value) < 0.01 * truth
