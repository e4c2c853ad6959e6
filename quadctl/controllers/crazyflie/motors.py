"""From the Crazyflie cascade's outputs to rotor thrusts: the legacy mixer, the motor-command model, capping.

* Mixer (``power_distribution_quadrotor.c``, ``powerDistributionLegacy``): ``r = roll / 2``,
  ``p = pitch / 2``; ``m1 = T - r + p + Y``, ``m2 = T - r - p - Y``, ``m3 = T + r - p + Y``,
  ``m4 = T + r + p - Y`` (m1 front right, m2 back right, m3 back left, m4 front left; the firmware's
  pitch is nose up and ``Y = -yaw output``). In quadctl's body frame (x forward, y left, z up) with the
  roll, pitch and yaw outputs as torques about x, y, z, that is
  ``m_i = T + sign(y_i) roll / 2 - sign(x_i) pitch / 2 + s_i yaw`` for rotor ``i`` at ``(x_i, y_i)`` with
  yaw sign ``s_i``: the formula for any X quadrotor, the firmware's numbering being one of them.
* Capping (``powerDistributionCap``): thrust priority, every motor lowered by the highest's excess over
  65535, then floored at the idle thrust (0).
* The command's meaning (``motors.c``, ``motorsCompensateBatteryVoltage``): with battery compensation
  (``CONFIG_ENABLE_THRUST_BAT_COMPENSATED``, on by default since 2025) a motor command is a thrust
  fraction, ``F = cmd / 65535 * THRUST_MAX`` (below ``THRUST_MIN``: motor off), turned into the PWM
  that gives it at the battery's voltage (quadctl takes the compensation as exact on the vehicle's own
  curve); without it the command is the PWM duty and the thrust is the vehicle's curve of it
  (:attr:`~quadctl.vehicle.Vehicle.command_curve`). Capping acts on the PWM in both.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from quadctl.errors import DesignError
from quadctl.vehicle import Vehicle

__all__ = ["CMD_MAX", "CommandModel", "legacy_mixer"]

#: The motor command's full scale (``UINT16_MAX``).
CMD_MAX = 65535.0

#: ``THRUST_MIN``, ``THRUST_MAX`` [N per motor] of the Crazyflie 2.1(+) builds (``platform_defaults_cf2.h``).
THRUST_LIMITS_N = (0.012817578393224994, 0.12)

CommandKind = Literal["thrust_fraction", "pwm"]


def legacy_mixer(vehicle: Vehicle) -> np.ndarray:
    """The legacy mixer on ``vehicle``'s rotors, shape (4, 4): motor commands ``= M @ [T, roll, pitch, yaw]``.

    Raises
    ------
    DesignError
        When the vehicle is not an X quadrotor (four rotors off both body axes, diagonal pairs sharing a
        yaw sign): the firmware's mixer has no other layout.
    """
    pos, s = vehicle.rotor_positions, vehicle.yaw_signs
    x, y = pos[:, 0], pos[:, 1]
    x_layout = len(s) == 4 and bool(np.all(np.abs(x) > 1e-9) and np.all(np.abs(y) > 1e-9))
    if x_layout:
        quadrant = np.sign(x) * 2 + np.sign(y)
        diagonal = s * np.sign(x) * np.sign(y)  # equal on every rotor: diagonal pairs spin alike
        x_layout = len(set(quadrant.tolist())) == 4 and bool(np.all(diagonal == diagonal[0]))
    if not x_layout:
        raise DesignError(
            "crazyflie", f"the Crazyflie's legacy mixer needs an X quadrotor; vehicle '{vehicle.name}' has "
            f"{len(s)} rotors at {np.round(pos[:, :2], 4).tolist()} with yaw signs {s.astype(int).tolist()}",
        )  # fmt: skip
    return np.column_stack([np.ones(4), np.sign(y) / 2, -np.sign(x) / 2, s.astype(float)])


@dataclasses.dataclass(frozen=True)
class CommandModel:
    """What a motor command (0 .. 65535) makes: thrust per motor [N] through the vehicle's curve.

    Attributes
    ----------
    kind : {"thrust_fraction", "pwm"}
    curve : ndarray, shape (3,)
        The vehicle's ``F(c) = c0 + c1 c + c2 c^2`` [N] of the PWM duty ``c`` in [0, 1].
    thrust_min, thrust_max : float
        The firmware's ``THRUST_MIN``, ``THRUST_MAX`` [N] (thrust fraction only).
    """

    kind: CommandKind
    curve: np.ndarray
    thrust_min: float = THRUST_LIMITS_N[0]
    thrust_max: float = THRUST_LIMITS_N[1]

    def _duty(self, thrust: np.ndarray) -> np.ndarray:
        """The duty in [0, inf) whose thrust on the curve is ``thrust`` (the curve extended past 1)."""
        c0, c1, c2 = self.curve
        f = np.maximum(thrust, c0)
        if c2 == 0:
            return (f - c0) / c1
        return (-c1 + np.sqrt(np.maximum(c1 * c1 + 4 * c2 * (f - c0), 0.0))) / (2 * c2)

    def duty(self, cmd: np.ndarray) -> np.ndarray:
        """The PWM duty (0 .. 1 and beyond, uncapped) the firmware makes of uncapped motor commands."""
        cmd = np.asarray(cmd, dtype=float)
        if self.kind == "pwm":
            return np.maximum(cmd, 0.0) / CMD_MAX
        f = cmd / CMD_MAX * self.thrust_max
        return np.where(f < self.thrust_min, 0.0, self._duty(f))

    def thrusts(self, cmd: np.ndarray) -> np.ndarray:
        """Rotor thrusts [N] of uncapped motor commands (..., 4): capped with thrust priority, as the firmware."""
        d = self.duty(cmd)
        d = d - np.maximum(np.max(d, axis=-1, keepdims=True) - 1.0, 0.0)
        d = np.clip(d, 0.0, 1.0)
        c0, c1, c2 = self.curve
        return c0 + c1 * d + c2 * d * d

    def command_for(self, thrust: np.ndarray) -> np.ndarray:
        """The motor command giving ``thrust`` [N] (uncapped; the trim)."""
        thrust = np.asarray(thrust, dtype=float)
        if self.kind == "thrust_fraction":
            return thrust / self.thrust_max * CMD_MAX
        return self._duty(thrust) * CMD_MAX

    def slope(self, cmd: np.ndarray) -> np.ndarray:
        """dF/dcmd [N per command unit] at motor commands ``cmd`` (the linearisation's gain)."""
        if self.kind == "thrust_fraction":
            return np.full(np.shape(cmd), self.thrust_max / CMD_MAX)
        _, c1, c2 = self.curve
        return (c1 + 2 * c2 * np.asarray(cmd, dtype=float) / CMD_MAX) / CMD_MAX

    def describe(self, cmd_hover: float) -> str:
        """The conversion, in one line, at the hover command."""
        c0, c1, c2 = self.curve
        slope = float(self.slope(np.array(cmd_hover)))
        curve = f"F(c) = {c0:.4g} + {c1:.4g} c + {c2:.4g} c^2 N (c = PWM / 65535)"
        if self.kind == "pwm":
            how = f"motor command = PWM (no battery compensation), thrust on the vehicle's curve {curve}"
        else:
            how = (f"motor command = thrust fraction, F = cmd / 65535 x {self.thrust_max:g} N (battery "
                   f"compensation, taken as exact on the vehicle's curve {curve})")  # fmt: skip
        return f"{how}; hover at {cmd_hover:.0f} per motor, {slope * 1e6:.4g} mN per 1000 command units there"
