"""The 12-state layout, written once: names, groups, step axes and the physical axis of every state.

State (DESIGN.md): ``[x, y, z, phi, theta, psi, vx, vy, vz, p, q, r]`` — world
position [m], Z-X-Y angles [rad], world velocity [m/s], body rates [rad/s].
Metrics, plots, modes, weights and noise levels all index states through this
module, so a convention (the yaw is an angle on the circle) lives in one place.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from quadctl.errors import ConfigError
from quadctl.validation import StrictModel

__all__ = [
    "STATE_NAMES",
    "UNITS",
    "WRENCH_NAMES",
    "GROUPS",
    "YAW",
    "StepAxis",
    "STEP_AXES",
    "state_index",
    "axis_of",
    "CONFIGURATION_STATES",
    "StateGroups",
    "wrap_angle",
    "signal",
]

STATE_NAMES: tuple[str, ...] = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "p", "q", "r")
#: SI unit of each of the 12 states.
UNITS: tuple[str, ...] = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s")
WRENCH_NAMES: tuple[str, ...] = ("u1", "Mx", "My", "Mz")
#: State index ranges of the named groups.
GROUPS: dict[str, slice] = {
    "position": slice(0, 3),
    "attitude": slice(3, 6),
    "velocity": slice(6, 9),
    "body_rates": slice(9, 12),
}
#: Index of the yaw angle, the one state that lives on the circle.
YAW = 5

#: Axes a set-point step can move.
StepAxis = Literal["x", "y", "z", "yaw"]
STEP_AXES: tuple[str, ...] = ("x", "y", "z", "yaw")
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2, "roll": 3, "pitch": 4, "yaw": 5, "phi": 3, "theta": 4, "psi": 5}

# Physical axis of every state a closed loop can carry (plant, integrators); anything else
# (motor lag, delay registers) is an actuator state.
_PHYSICAL_AXIS = {
    "x": "x",
    "vx": "x",
    "int_x": "x",
    "y": "y",
    "vy": "y",
    "int_y": "y",
    "z": "z",
    "vz": "z",
    "int_z": "z",
    "phi": "roll",
    "p": "roll",
    "int_p": "roll",
    "theta": "pitch",
    "q": "pitch",
    "int_q": "pitch",
    "psi": "yaw",
    "r": "yaw",
    "int_psi": "yaw",
    "int_r": "yaw",
}
_SUFFIX_AXIS = {"x": "x", "y": "y", "z": "z", "p": "roll", "q": "pitch", "r": "yaw"}
#: Configuration-like states (positions, angles, integrals): velocities are lambda times these.
CONFIGURATION_STATES = frozenset(
    {"x", "y", "z", "phi", "theta", "psi", "int_x", "int_y", "int_z", "int_psi", "int_p", "int_q", "int_r"}
)


def state_index(axis: str) -> int:
    """Index into the 12-state of a step axis, an attitude alias (roll/pitch/yaw) or a state name.

    Raises
    ------
    ConfigError
        For a name that is none of these.
    """
    if axis in _AXIS_INDEX:
        return _AXIS_INDEX[axis]
    if axis in STATE_NAMES:
        return STATE_NAMES.index(axis)
    raise ConfigError("axis", f"unknown axis; use one of {', '.join(_AXIS_INDEX)} or a state name", axis)


def axis_of(state: str) -> str:
    """Physical axis of a named state (x, y, z, roll, pitch, yaw), or ``"actuator"``."""
    if state in _PHYSICAL_AXIS:
        return _PHYSICAL_AXIS[state]
    # A controller's own states are named for the axis they act on (``vel_int_x``, ``rate_int_p``).
    return _SUFFIX_AXIS.get(state.rsplit("_", 1)[-1], "actuator") if "_" in state else "actuator"


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angle(s) wrapped to [-pi, pi) [rad]."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def signal(x: np.ndarray, idx: int) -> np.ndarray:
    """State ``idx`` over time from a trajectory ``x`` (k, 12); the yaw is unwrapped (continuous)."""
    y = np.asarray(x)[:, idx]
    return np.unwrap(y) if idx == YAW else y


NonNeg = Annotated[float, Field(ge=0)]
NonNeg3 = tuple[NonNeg, NonNeg, NonNeg]


class StateGroups(StrictModel):
    """Per-group values on the 12-state (weights, noise levels), each three numbers >= 0."""

    position: NonNeg3 = (0.0, 0.0, 0.0)
    attitude: NonNeg3 = (0.0, 0.0, 0.0)
    velocity: NonNeg3 = (0.0, 0.0, 0.0)
    body_rates: NonNeg3 = (0.0, 0.0, 0.0)

    def vector(self) -> np.ndarray:
        """The 12 values in state order, shape (12,)."""
        return np.concatenate([self.position, self.attitude, self.velocity, self.body_rates])
