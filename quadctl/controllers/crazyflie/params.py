"""The Crazyflie firmware's PID-cascade parameters: their names, stock values and where they come from.

Names are the firmware's own ``group.name`` (as cfclient, cflib and the firmware's ``param`` system
show them). Stock values are those of bitcraze/crazyflie-firmware at 2a18fc29 (the file of each
group is named in :data:`GROUP_SOURCES`; paths in that repository). Angles are in degrees, rates in
deg/s, the rate loop's output in motor-command units (the 16-bit range), the vertical velocity
loop's output in thousandths of a motor command (``thrustScale`` 1000), as the firmware computes.

The integral limits and the position/velocity D-filter are compile-time constants of the firmware
(``PID_*_INTEGRATION_LIMIT``, ``DEFAULT_PID_INTEGRATION_LIMIT``, ``PID_*_FILT_*``), not parameters:
they are :data:`BUILD` here, and the report lists them beside the parameters.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from typing import Any

from quadctl.errors import ConfigError

__all__ = ["BUILD", "DEFAULTS", "GROUP_SOURCES", "CrazyflieParams", "parse_params"]

_PLATFORM = "src/platform/interface/platform_defaults_cf2.h"
_ATTITUDE = "src/modules/src/controller/attitude_pid_controller.c"
_POSITION = "src/modules/src/controller/position_controller_pid.c"
_DEFAULTS_H = "src/platform/interface/platform_defaults.h"

#: Where each group's parameters are declared (``PARAM_GROUP_START``) and its stock values defined.
GROUP_SOURCES = {
    "pid_rate": f"{_ATTITUDE} (values: {_PLATFORM}, {_DEFAULTS_H})",
    "pid_attitude": f"{_ATTITUDE} (values: {_PLATFORM}, {_DEFAULTS_H})",
    "velCtlPid": f"{_POSITION} (values: {_PLATFORM})",
    "posCtlPid": f"{_POSITION} (values: {_PLATFORM})",
}


def _pid(group: str, axis: str, kp: float, ki: float, kd: float, ff: str = "kff") -> dict[str, float]:
    cap = group in ("velCtlPid", "posCtlPid")
    names = ("Kp", "Ki", "Kd", "KFF" if group == "velCtlPid" else "Kff") if cap else ("_kp", "_ki", "_kd", "_" + ff)
    return {f"{group}.{axis}{n}": v for n, v in zip(names, (kp, ki, kd, 0.0), strict=True)}


#: Every modelled parameter and its stock value (bitcraze/crazyflie-firmware 2a18fc29).
DEFAULTS: dict[str, float] = {
    **_pid("pid_rate", "roll", 250.0, 500.0, 2.5),
    **_pid("pid_rate", "pitch", 250.0, 500.0, 2.5),
    **_pid("pid_rate", "yaw", 120.0, 16.7, 0.0),
    "pid_rate.rateFiltEn": 0.0,
    "pid_rate.omxFiltCut": 30.0,
    "pid_rate.omyFiltCut": 30.0,
    "pid_rate.omzFiltCut": 30.0,
    **_pid("pid_attitude", "roll", 6.0, 3.0, 0.0),
    **_pid("pid_attitude", "pitch", 6.0, 3.0, 0.0),
    **_pid("pid_attitude", "yaw", 6.0, 1.0, 0.35),
    "pid_attitude.attFiltEn": 0.0,
    "pid_attitude.attFiltCut": 15.0,
    "pid_attitude.yawMaxDelta": 0.0,
    **_pid("velCtlPid", "vx", 25.0, 1.0, 0.0),
    **_pid("velCtlPid", "vy", 25.0, 1.0, 0.0),
    **_pid("velCtlPid", "vz", 25.0, 15.0, 0.0),
    **_pid("posCtlPid", "x", 2.0, 0.0, 0.0),
    **_pid("posCtlPid", "y", 2.0, 0.0, 0.0),
    **_pid("posCtlPid", "z", 2.0, 0.5, 0.0),
    "posCtlPid.thrustBase": 36000.0,
    "posCtlPid.thrustMin": 20000.0,
    "posCtlPid.rLimit": 20.0,
    "posCtlPid.pLimit": 20.0,
    "posCtlPid.xVelMax": 1.0,
    "posCtlPid.yVelMax": 1.0,
    "posCtlPid.zVelMax": 1.0,
}

#: Compile-time constants of the firmware's PID controller (not parameters), with their sources.
BUILD: dict[str, tuple[float, str]] = {
    "PID_ROLL_RATE_INTEGRATION_LIMIT": (33.3, _PLATFORM),
    "PID_PITCH_RATE_INTEGRATION_LIMIT": (33.3, _PLATFORM),
    "PID_YAW_RATE_INTEGRATION_LIMIT": (166.7, _PLATFORM),
    "PID_ROLL_INTEGRATION_LIMIT": (20.0, _PLATFORM),
    "PID_PITCH_INTEGRATION_LIMIT": (20.0, _PLATFORM),
    "PID_YAW_INTEGRATION_LIMIT": (360.0, _PLATFORM),
    "DEFAULT_PID_INTEGRATION_LIMIT": (5000.0, "src/utils/interface/pid.h (position and velocity PIDs)"),
    "PID_VEL_XY_FILT_CUTOFF": (20.0, f"{_DEFAULTS_H} (D-term low-pass, on by default)"),
    "PID_VEL_Z_FILT_CUTOFF": (20.0, f"{_DEFAULTS_H} (D-term low-pass, on by default)"),
    "PID_POS_XY_FILT_CUTOFF": (20.0, f"{_DEFAULTS_H} (D-term low-pass, on by default)"),
    "PID_POS_Z_FILT_CUTOFF": (20.0, f"{_DEFAULTS_H} (D-term low-pass, on by default)"),
    "GYRO_LPF_CUTOFF_FREQ": (80.0, "src/hal/src/sensors_bmi088_bmp3xx.c (2nd-order, run at 1 kHz)"),
    "thrustScale": (1000.0, _POSITION),
}

_FLAGS = ("pid_rate.rateFiltEn", "pid_attitude.attFiltEn")
_UINT16 = ("posCtlPid.thrustBase", "posCtlPid.thrustMin")
_POSITIVE = (
    "pid_rate.omxFiltCut",
    "pid_rate.omyFiltCut",
    "pid_rate.omzFiltCut",
    "pid_attitude.attFiltCut",
    "posCtlPid.rLimit",
    "posCtlPid.pLimit",
    "posCtlPid.xVelMax",
    "posCtlPid.yVelMax",
    "posCtlPid.zVelMax",
)


def _check(name: str, value: Any, where: str) -> float:
    """One value as the firmware's type would hold it, or a ConfigError naming it and the allowed range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            v = float(str(value).strip())
        except ValueError:
            raise ConfigError(where, "must be a number", value) from None
    else:
        v = float(value)
    if not math.isfinite(v):
        raise ConfigError(where, "must be a finite number", value)
    if name in _FLAGS and v not in (0.0, 1.0):
        raise ConfigError(where, "must be 0 or 1 (a flag)", value)
    if name in _UINT16 and not (0 <= v <= 65535 and v == int(v)):
        raise ConfigError(where, "must be a whole number in [0, 65535] (a uint16 motor command)", value)
    if name in _POSITIVE and v <= 0:
        raise ConfigError(where, "must be > 0", value)
    if name.endswith("FiltCut") and v >= 250.0:
        # lpf2p at the 500 Hz attitude rate: a cut-off at or above Nyquist is no low-pass.
        raise ConfigError(where, "must be below 250 Hz (the filter runs at 500 Hz)", value)
    if name not in _FLAGS + _UINT16 + _POSITIVE and v < 0:
        raise ConfigError(where, "must be >= 0 (the firmware's gains and limits are not negative)", value)
    return v


@dataclasses.dataclass(frozen=True)
class CrazyflieParams:
    """A full parameter set: every modelled parameter's value and where it came from.

    Attributes
    ----------
    values : dict of str to float
        Every name of :data:`DEFAULTS`.
    given : frozenset of str
        The names the source set (the rest are stock).
    origin : str
        What the given values came from (``study``, a file name).
    """

    values: dict[str, float]
    given: frozenset[str]
    origin: str

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def sources(self) -> dict[str, str]:
        """Each parameter's source: the origin, or the stock value and the firmware file defining it."""
        out = {}
        for name in self.values:
            if name in self.given:
                out[name] = self.origin
            else:
                out[name] = f"stock ({GROUP_SOURCES[name.split('.')[0]]})"
        return out

    def changed(self) -> dict[str, float]:
        """The parameters that differ from stock."""
        return {n: v for n, v in self.values.items() if v != DEFAULTS[n]}


def parse_params(
    data: Mapping[str, Any] | None, origin: str = "study", path: str = "controller.params"
) -> CrazyflieParams:
    """A parameter set from ``{group.name: value}`` (the rest stock). ``path`` names where the values are
    (``controller.params``; a file as ``FILE:``), prefixed to each parameter's name in an error.

    Raises
    ------
    ConfigError
        An unknown name (with the nearest firmware name) or a bad value, naming it.
    """
    values = dict(DEFAULTS)
    given = set()

    def at(key: str) -> str:
        return f"{path} {key}" if path.endswith(":") else f"{path}.{key}"

    for name, value in (data or {}).items():
        key = str(name)
        if key not in DEFAULTS:
            close = difflib.get_close_matches(key, list(DEFAULTS), n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ConfigError(
                at(key), f"{hint}not a modelled Crazyflie PID-controller parameter (groups "
                f"{', '.join(GROUP_SOURCES)})", value,
            )  # fmt: skip
        values[key] = _check(key, value, at(key))
        given.add(key)
    if values["posCtlPid.thrustMin"] > values["posCtlPid.thrustBase"]:
        raise ConfigError(
            at("posCtlPid.thrustMin"), f"must be <= posCtlPid.thrustBase ({values['posCtlPid.thrustBase']:g})",
            values["posCtlPid.thrustMin"],
        )  # fmt: skip
    return CrazyflieParams(values, frozenset(given), origin)
