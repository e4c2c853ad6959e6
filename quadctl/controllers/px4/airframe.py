"""The vehicle a PX4 parameter set describes, where it describes one: PX4's SIH simulation vehicle
(``SIH_*``) with the allocator geometry (``CA_ROTOR*``)."""

from __future__ import annotations

import math
from typing import Any

from quadctl.controllers.px4.params import PX4Params
from quadctl.controllers.px4.tune import thrust_signal
from quadctl.errors import ConfigError
from quadctl.vehicle import preset_names

__all__ = ["vehicle_from_params"]


def _positive(p: PX4Params, name: str, why: str = "") -> float:
    """The value of ``name``, refused by name unless it is a positive finite number."""
    value = p.get(name)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(p.where(name), "must be > 0" + (f": {why}" if why else ""), value)
    return float(value)


def vehicle_from_params(p: PX4Params, how: str = "name the study's vehicle") -> dict[str, Any]:
    """A vehicle mapping derived from a tune (for ``px4 import`` without a vehicle).

    Mass and inertia are not part of a tune: they come from PX4's SIH simulation parameters
    (``SIH_MASS``, ``SIH_IXX/IYY/IZZ``). The rest is derived from the tune where SIH does not give it:
    the rotor geometry and spin directions from ``CA_ROTOR*`` (else SIH's arm lengths, quad X); the
    maximum rotor thrust from ``SIH_T_MAX``, else from the hover thrust (``MPC_THR_HOVER`` through the
    ``THR_MDL_FAC`` curve holds the weight); the moment ratio from ``SIH_Q_MAX / SIH_T_MAX``, else
    ``|CA_ROTOR0_KM|``; the motor lag from ``SIH_T_TAU``, else none.

    ``how`` says, in the error, how to give a vehicle instead.

    Raises
    ------
    ConfigError
        Naming the first mass or inertia parameter missing.
    """
    for name in ("SIH_MASS", "SIH_IXX", "SIH_IYY", "SIH_IZZ"):
        if not p.given(name):
            raise ConfigError(
                p.where(name),
                "a tune does not say the vehicle's mass and inertia, and these parameters have no SIH_* simulation "
                f"vehicle: {how} (a preset: {', '.join(preset_names())}; or a vehicle YAML, e.g. from "
                "`quadctl identify LOG --mass M -o vehicle.yaml` on a log with gyro and motor topics at >= 200 Hz)",
            )
    mass = p.get("SIH_MASS")
    for name in ("SIH_MASS", "SIH_IXX", "SIH_IYY", "SIH_IZZ"):
        _positive(p, name)
    if p.given("CA_ROTOR_COUNT"):
        # Checked before a rotor is read: a count of 2e9 would otherwise read 2e9 rotors' parameters.
        count = p.get("CA_ROTOR_COUNT")
        if not (float(count).is_integer() and 1 <= count <= 12):
            raise ConfigError(p.where("CA_ROTOR_COUNT"), "must be a whole number of rotors in [1, 12]", count)
        n = int(count)
        pos = [[p.get(f"CA_ROTOR{i}_PX"), -p.get(f"CA_ROTOR{i}_PY"), -p.get(f"CA_ROTOR{i}_PZ")] for i in range(n)]
        signs = [-1 if p.get(f"CA_ROTOR{i}_KM") > 0 else 1 for i in range(n)]
        rotors: dict[str, Any] = {"layout": "custom", "positions": pos, "yaw_signs": signs}
    else:
        n = 4
        rotors = {"layout": "x", "arm_length": math.hypot(p.get("SIH_L_ROLL"), p.get("SIH_L_PITCH"))}
    derived = []
    if p.given("SIH_T_MAX"):
        t_max = _positive(p, "SIH_T_MAX")
    else:
        hover = p.get("MPC_THR_HOVER")
        s = float(thrust_signal(hover, p.get("THR_MDL_FAC"))) if 0 < hover < 1 else 0.0
        t_max = mass * 9.81 / (n * s * s) if s * s > 0 else math.inf
        if not (0 < hover < 1 and math.isfinite(t_max)):
            # A normalised thrust: at 1 or beyond the vehicle cannot hover, at 0 its rotors are infinitely strong.
            raise ConfigError(
                p.where("MPC_THR_HOVER"),
                "must be a normalised hover thrust in (0, 1): the maximum rotor thrust is derived from it "
                "(or give SIH_T_MAX)",
                hover,
            )
        derived.append(f"maximum thrust {t_max:.4g} N from MPC_THR_HOVER")
    if p.given("SIH_Q_MAX"):
        gamma = p.get("SIH_Q_MAX") / t_max
    else:
        gamma = abs(p.get("CA_ROTOR0_KM"))
        derived.append(f"moment ratio {gamma:g} m from CA_ROTOR0_KM")
    w_max = 1000.0  # SIH gives thrust, not speed; as the px4-quadx preset, the speed scale is a free choice.
    source = f"derived from the PX4 parameters in {p.source} (rotor speed scale {w_max:g} rad/s assumed"
    sources = {
        "mass": "SIH_MASS",
        "inertia": "SIH_IXX, SIH_IYY, SIH_IZZ",
        "k_thrust": "SIH_T_MAX" if p.given("SIH_T_MAX") else "MPC_THR_HOVER",
        "k_moment": "SIH_Q_MAX" if p.given("SIH_Q_MAX") else "CA_ROTOR0_KM",
        "rotor_speed": "SIH_T_MAX" if p.given("SIH_T_MAX") else "MPC_THR_HOVER",
        "motor_time_constant": "SIH_T_TAU",
        "rotors": "CA_ROTOR*" if p.given("CA_ROTOR_COUNT") else "SIH_L_ROLL, SIH_L_PITCH",
    }
    vehicle = {
        "name": "px4-sih",
        "source": source + "".join(f"; {d}" for d in derived) + ")",
        "mass": mass,
        "inertia": [p.get("SIH_IXX"), p.get("SIH_IYY"), p.get("SIH_IZZ")],
        "k_thrust": t_max / w_max**2,
        "k_moment": gamma * t_max / w_max**2,
        "rotor_speed": {"min": 0.0, "max": w_max},
        "motor_time_constant": p.get("SIH_T_TAU") if p.given("SIH_T_TAU") else 0.0,
        "rotors": rotors,
    }
    _check_derived(vehicle, sources, p)
    return vehicle


def _check_derived(vehicle: dict[str, Any], sources: dict[str, str], p: PX4Params) -> None:
    """Validate the derived vehicle here, so a fault is named by the parameter it comes from (not by
    ``vehicle.k_thrust``, a field the user never wrote)."""
    from quadctl.vehicle import load_vehicle

    try:
        load_vehicle(vehicle, path="vehicle")
    except ConfigError as exc:
        field = exc.path.removeprefix("vehicle.").split(".")[0].split("[")[0]
        if field not in sources:
            raise
        raise ConfigError(p.where(sources[field]), f"gives a vehicle that is not one: {exc}") from None
