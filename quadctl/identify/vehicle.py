"""The vehicle an identification gives: a vehicle YAML that :func:`quadctl.load_vehicle` reads.

quadctl's vehicle schema describes a rotor by ``F = k_thrust w^2`` between ``rotor_speed.min`` and
``.max`` with a first-order lag on ``w``. The identified rotor is ``F(c) = c0 + c1 c + c2 c^2`` on the
normalised command with the lag on ``c``. The file carries the equivalent that keeps what the analysis
and the simulator read: the thrust range ``[F(0), F(1)]`` exactly (``w`` is the command-equivalent speed
``w = W sqrt(F / F(1))`` with ``W = EQUIVALENT_MAX_SPEED``), the measured time constant, which about
hover is the same first-order lag on the thrust whether it acts on ``c`` or on ``w``, the yaw moment
per thrust as ``k_moment / k_thrust``, the inertia, mass and rotor geometry. Away from hover the lag
acts on ``sqrt(F)`` rather than on ``c``: the file says so. The identified curve, the intervals, the
logs and windows are in its header as provenance.
"""

from __future__ import annotations

import datetime as _dt
import math
from typing import Any

import numpy as np

from quadctl.errors import ConfigError
from quadctl.identify.fit import Identification
from quadctl.vehicle import UNCERTAIN_PARAMETERS

__all__ = ["vehicle_document", "vehicle_yaml", "EQUIVALENT_MAX_SPEED"]

#: The command-equivalent rotor speed at full command [rad/s] (a scale: nothing reads it but F = k w^2).
EQUIVALENT_MAX_SPEED = 1000.0


def vehicle_document(ident: Identification, name: str, gravity: float = 9.81) -> dict[str, Any]:
    """The vehicle mapping (the schema of :func:`quadctl.load_vehicle`) of an identification."""
    f_max = float(ident.thrust(1.0))
    f_min = float(ident.thrust(0.0))
    if not (f_max > 0 and f_max > f_min):
        raise ValueError(
            f"the identified thrust curve does not rise over the command range: F(0) {f_min}, F(1) {f_max}"
        )
    k = f_max / EQUIVALENT_MAX_SPEED**2
    w_min = EQUIVALENT_MAX_SPEED * math.sqrt(max(f_min, 0.0) / f_max)
    ixx, iyy, izz = (e.value for e in ident.inertia)
    if ident.yaw_moment_per_thrust is None:
        raise ConfigError("-o", "the logs do not identify the yaw moment per thrust (no flight excites yaw): a vehicle "
                          "file needs it; add a log that excites yaw")  # fmt: skip
    return {
        "name": name,
        "source": "quadctl identify on " + ", ".join(ident.logs),
        "mass": ident.mass,
        "inertia": [ixx, iyy, izz],
        "gravity": gravity,
        "k_thrust": k,
        "k_moment": k * ident.yaw_moment_per_thrust.value,
        "rotor_speed": {"min": w_min, "max": EQUIVALENT_MAX_SPEED},
        "motor_time_constant": ident.motor_time_constant.value,
        # The curve itself, for laws that command the motors in firmware units: exact at both ends of the
        # speed range above (F(0) = k w_min^2 when c0 >= 0, F(1) = k w_max^2).
        "thrust_curve": [float(e.value) for e in ident.thrust_curve],
        "rotors": {
            "layout": "custom",
            "positions": [[x, y, 0.0] for x, y in ident.geometry.positions],
            "yaw_signs": [int(s) for s in ident.geometry.yaw_signs],
        },
        "uncertainty": uncertainty_block(ident),
    }


def uncertainty_block(ident: Identification) -> dict[str, Any]:
    """The vehicle file's ``uncertainty`` (:class:`~quadctl.vehicle.UncertaintySpec`): each identified
    parameter's 95 % interval and the bootstrap replicates, those where every parameter has a value."""
    kappa = ident.yaw_moment_per_thrust
    assert kappa is not None  # vehicle_document refuses a fit without yaw first
    estimates = dict(zip(UNCERTAIN_PARAMETERS, (ident.motor_time_constant, *ident.inertia, kappa), strict=True))
    reps = np.column_stack([ident.replicates[n] for n in UNCERTAIN_PARAMETERS]) if ident.replicates else None
    block: dict[str, Any] = {
        "source": "quadctl identify: 95 % intervals of a bootstrap that resamples the flights, then their 1 s blocks",
        "confidence": 0.95,
        "intervals": {n: [float(e.ci95[0]), float(e.ci95[1])] for n, e in estimates.items()},
    }
    if reps is not None:
        keep = np.all(np.isfinite(reps) & (reps > 0), axis=1)
        block["replicates"] = {
            n: [float(f"{v:.6g}") for v in reps[keep, j]] for j, n in enumerate(UNCERTAIN_PARAMETERS)
        }
    return block


def vehicle_yaml(ident: Identification, name: str, date: _dt.date | None = None) -> str:
    """The vehicle file: provenance as a comment header, then :func:`vehicle_document` as YAML."""
    import yaml

    d = ident.to_dict()
    day = (date or _dt.datetime.now(_dt.timezone.utc).date()).isoformat()
    c = d["thrust_curve"]["coefficients"]
    ci = d["thrust_curve"]["coefficients_ci95"]

    def iv(v: float, lohi: list[float]) -> str:
        return f"{v:.4g} [{lohi[0]:.4g}, {lohi[1]:.4g}]"

    lines = [
        f"# Identified by quadctl identify on {day} from:",
        *[f"#   {_comment(p)}" for p in d["logs"]],
        "# Windows used [s]:",
        *[f"#   {_comment(w['log'])}: {w['start']:.2f} - {w['end']:.2f}" for w in d["windows"]],
        "# Estimates with 95 % intervals (a bootstrap over the flights, then their 1 s blocks):",
        f"#   motor time constant [s] (measured, first order on the normalised command): "
        f"{iv(d['motor_time_constant'], d['motor_time_constant_ci95'])}",
        f"#   thrust per motor F(c) = c0 + c1 c + c2 c^2 [N], c in [0, 1]: c0 {iv(c[0], ci[0])}, "
        f"c1 {iv(c[1], ci[1])}, c2 {iv(c[2], ci[2])}",
        f"#   Ixx, Iyy [kg m^2]: {iv(d['inertia'][0], d['inertia_ci95'][0])}, "
        f"{iv(d['inertia'][1], d['inertia_ci95'][1])}",
        f"#   Izz [kg m^2]: {iv(d['inertia'][2], d['inertia_ci95'][2])} ({d['izz_source']})",
        f"#   yaw moment per thrust [m]: {iv(d['yaw_moment_per_thrust'], d['yaw_moment_per_thrust_ci95'])}, fitted "
        "beside the rotors' reaction to their speed-up,",
        f"#   J_r dw/dc [N m s]: {iv(d['rotor_reaction'], d['rotor_reaction_ci95'])} (not flown: quadctl's rotors "
        "have no inertia)",
        f"#   hover command: {iv(d['hover_command'], d['hover_command_ci95'])}",
        "#   each motor's thrust over the common curve: "
        + ", ".join(
            f"m{i + 1} {iv(v, c)}"
            for i, (v, c) in enumerate(
                zip(d["thrust_curves_per_motor"]["scale"], d["thrust_curves_per_motor"]["scale_ci95"], strict=True)
            )
        )
        + " (this file flies the common curve on every rotor)",
        "# Mass and rotor geometry: given. k_thrust and rotor_speed are the command-equivalent of the curve",
        "# (w = 1000 sqrt(F / F(1)) rad/s): the thrust range is the curve's exactly and the lag about hover the",
        "# measured one; away from hover quadctl lags sqrt(F), the vehicle lags the command.",
    ]
    # Lists of numbers in flow style: the replicates are hundreds of numbers per parameter.
    body = yaml.safe_dump(vehicle_document(ident, name), sort_keys=False, default_flow_style=None)
    return "\n".join(lines) + "\n" + body


def _comment(text: str) -> str:
    """``text`` safe inside one YAML comment line: a line break in a file name would end the comment and
    make the rest live YAML (a log named "a\nmass: 5" would set the mass)."""
    return text.encode("unicode_escape").decode("ascii")
