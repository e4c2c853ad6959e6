"""A PX4 tune on a vehicle: the gains, filters and rates of the cascade (:class:`PX4Tune`), the allocator
(``CA_ROTOR*``, ``ActuatorEffectivenessRotors.cpp``) and the ESC thrust curve (``THR_MDL_FAC``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from quadctl.controllers.px4.params import MAX_ROTORS, MULTICOPTER_TYPES, VTOL_TYPES, PX4Params
from quadctl.errors import ConfigError
from quadctl.vehicle import Vehicle

__all__ = ["PX4Tune", "allocation_matrix", "thrust_curve_at", "thrust_signal", "vehicle_allocator", "sih_differences"]


def thrust_signal(u: Any, fac: float) -> Any:
    """PX4's thrust-curve inverse: the signal ``s`` in [0, 1] with ``fac s^2 + (1 - fac) s = u`` (``THR_MDL_FAC``)."""
    if fac < 1e-9:
        return u
    return (-(1 - fac) + np.sqrt((1 - fac) ** 2 + 4 * fac * u)) / (2 * fac)


def allocation_matrix(positions_frd: np.ndarray, ct: np.ndarray, km: np.ndarray) -> np.ndarray:
    """PX4's normalised pseudo-inverse mix, shape (n, 6): actuators = mix @ [torque (FRD), thrust (FRD)].

    ``positions_frd`` (n, 3) [m]; rotor axes are (0, 0, -1) (upward thrust in FRD).
    """
    axis = np.array([0.0, 0.0, -1.0])
    n = len(ct)
    E = np.zeros((6, n))
    for i in range(n):
        E[0:3, i] = ct[i] * np.cross(positions_frd[i], axis) - ct[i] * km[i] * axis
        E[3:6, i] = ct[i] * axis
    mix = np.linalg.pinv(E)
    scale = np.ones(6)
    nz_roll = int(np.sum(np.abs(mix[:, 0]) > 1e-3))
    nz_pitch = int(np.sum(np.abs(mix[:, 1]) > 1e-3))
    roll = math.sqrt(float(mix[:, 0] @ mix[:, 0]) / (nz_roll / 2)) if nz_roll else 1.0
    pitch = math.sqrt(float(mix[:, 1] @ mix[:, 1]) / (nz_pitch / 2)) if nz_pitch else 1.0
    scale[0] = scale[1] = max(roll, pitch)
    scale[2] = float(mix[:, 2].max())
    scale[5] = 1.0
    for ax in (2, 1, 0):  # thrust z first, as PX4 iterates axis_idx = 2 .. 0
        col = np.abs(mix[:, 3 + ax])
        nz = int(np.sum(col > np.finfo(np.float32).eps))
        scale[3 + ax] = float(col.sum()) / nz if nz else scale[5]
    out = mix.copy()
    if scale[0] > 1e-7:
        out[:, 0] /= scale[0]
        out[:, 1] /= scale[1]
    if scale[2] > 1e-7:
        out[:, 2] /= scale[2]
    if scale[3] > 1e-7:
        out[:, 3:6] /= scale[3:6]
    out[np.abs(out) < 1e-3] = 0.0
    return out


def thrust_curve_at(vehicle: Vehicle, thrusts: np.ndarray, fac: float) -> tuple[np.ndarray, np.ndarray]:
    """PX4's normalised rotor command ``u`` giving ``thrusts`` [N], and ``dF/du`` there [N].

    The ESC is linear in rotor speed from the vehicle's minimum to maximum speed (signal ``s`` in
    [0, 1]), the rotor gives ``k_thrust w^2``, and PX4 maps its command through the thrust curve
    ``u = fac s^2 + (1 - fac) s`` (``THR_MDL_FAC``).
    """
    w = np.sqrt(np.asarray(thrusts, dtype=float) / vehicle.k_thrust)
    span = vehicle.rotor_speed_max - vehicle.rotor_speed_min
    s = (w - vehicle.rotor_speed_min) / span
    u = fac * s**2 + (1 - fac) * s
    return u, 2 * vehicle.k_thrust * w * span / (2 * fac * s + 1 - fac)


@dataclasses.dataclass(frozen=True, eq=False)
class PX4Tune:
    """A PX4 parameter set resolved into the numbers the cascade uses (SI units, quadctl axes x, y, z).

    Attributes
    ----------
    pos_p, vel_p, vel_i, vel_d : ndarray, shape (3,)
        Position P [1/s]; velocity PID in acceleration units.
    att_p : ndarray, shape (3,)
        Attitude P [1/s] (roll, pitch, yaw; the yaw weight's rescaling already undone, as PX4 does).
    yaw_weight : float
    rate_p, rate_i, rate_d, rate_ff, int_lim : ndarray, shape (3,)
        ``K``-scaled rate PID gains (normalised torque), feed-forward, integrator limits.
    rate_max : ndarray, shape (3,)
        [rad/s].
    thr_hover, thr_min, thr_max, thr_xy_margin, tilt_max : float
        Normalised thrusts; tilt [rad].
    use_hte : bool
        Whether PX4's hover-thrust estimator runs (it then replaces ``MPC_THR_HOVER`` in flight).
    vel_max_xy, vel_up, vel_down : float
        [m/s].
    rates_hz : tuple of float
        Rate, attitude and position loop rates [Hz].
    gyro_cutoff, dgyro_cutoff, yaw_tq_cutoff, veld_cutoff : float
        [Hz]; 0 = off.
    thr_mdl_fac : float
    mix : ndarray, shape (n, 6)
        Allocator mix, rows in the vehicle's rotor order.
    rotor_order : tuple of int
        Vehicle rotor index of each PX4 rotor (``CA_ROTOR{i}``).
    notes : tuple of str
        What the analysis should say about this tune.
    """

    pos_p: np.ndarray
    vel_p: np.ndarray
    vel_i: np.ndarray
    vel_d: np.ndarray
    att_p: np.ndarray
    yaw_weight: float
    rate_p: np.ndarray
    rate_i: np.ndarray
    rate_d: np.ndarray
    rate_ff: np.ndarray
    int_lim: np.ndarray
    rate_max: np.ndarray
    thr_hover: float
    use_hte: bool
    thr_min: float
    thr_max: float
    thr_xy_margin: float
    tilt_max: float
    vel_max_xy: float
    vel_up: float
    vel_down: float
    rates_hz: tuple[float, float, float]
    gyro_cutoff: float
    dgyro_cutoff: float
    yaw_tq_cutoff: float
    veld_cutoff: float
    thr_mdl_fac: float
    mix: np.ndarray
    rotor_order: tuple[int, ...]
    notes: tuple[str, ...]

    @staticmethod
    def from_params(p: PX4Params, vehicle: Vehicle, rate_hz: float | None = None) -> PX4Tune:
        """Resolve ``p`` for ``vehicle`` (rotor count and geometry checked against it).

        Raises
        ------
        ConfigError
            A value out of PX4's range, loop rates that do not divide, or a rotor geometry that
            disagrees with the vehicle, naming the parameter.
        """

        def get(name: str, lo: float | None = None, hi: float | None = None, *, open_lo: bool = False) -> float:
            v = p.get(name)
            bad_lo = lo is not None and (v <= lo if open_lo else v < lo)
            if bad_lo or (hi is not None and v > hi):
                lo_s = "" if lo is None else f"{'>' if open_lo else '>='} {lo:g}"
                hi_s = "" if hi is None else f"<= {hi:g}"
                raise ConfigError(p.where(name), f"must be {' and '.join(s for s in (lo_s, hi_s) if s)}", v)
            return v

        def axes(fmt: str, names: Sequence[str], lo: float | None = 0.0, *, open_lo: bool = False) -> np.ndarray:
            return np.array([get(fmt.format(n), lo, open_lo=open_lo) for n in names])

        rpy = ("ROLL", "PITCH", "YAW")
        k = axes("MC_{}RATE_K", rpy, 0.0, open_lo=True)
        yaw_w = get("MC_YAW_WEIGHT", 0.0, 1.0)
        att_p = np.array(
            [get("MC_ROLL_P", 0.0, open_lo=True), get("MC_PITCH_P", 0.0, open_lo=True), get("MC_YAW_P", 0.0)]
        )
        notes: list[str] = _vehicle_notes(p)
        if rate_hz is not None:
            rates = (rate_hz, rate_hz, rate_hz)
        else:
            # Bounds around PX4's own ranges (IMU_GYRO_RATEMAX 100-2000 Hz, IMU_INTEG_RATE 100-1000 Hz,
            # EKF2_PREDICT_US 1-20 ms), wide enough to ask what-if questions, narrow enough to build.
            gyro = get("IMU_GYRO_RATEMAX", 50.0, 8000.0)
            att = get("IMU_INTEG_RATE", 10.0, 8000.0)
            pos = 1e6 / get("EKF2_PREDICT_US", 125.0, 200000.0)
            for name, r in (("IMU_INTEG_RATE", att), ("EKF2_PREDICT_US", pos)):
                if r > gyro:
                    notes.append(
                        f"{name} asks for {r:g} Hz, faster than the rate loop's {gyro:g} Hz (IMU_GYRO_RATEMAX): "
                        "the rate loop uses one output per sample, so that loop runs at the rate-loop rate"
                    )
            rates = (gyro, min(att, gyro), min(pos, gyro))
        tilt = get("MPC_TILTMAX_AIR", 0.0, 90.0, open_lo=True)
        thr_min, thr_max = get("MPC_THR_MIN", 0.0, 1.0), get("MPC_THR_MAX", 0.0, 1.0, open_lo=True)
        if thr_min >= thr_max:
            raise ConfigError(p.where("MPC_THR_MIN"), f"must be below MPC_THR_MAX ({thr_max:g})", thr_min)
        hover = get("MPC_THR_HOVER", 0.0, 1.0, open_lo=True)
        mix, order, geo_notes = _allocator(p, vehicle)
        notes += geo_notes
        return PX4Tune(
            pos_p=np.array([get("MPC_XY_P", 0.0, open_lo=True)] * 2 + [get("MPC_Z_P", 0.0, open_lo=True)]),
            vel_p=np.array(
                [get("MPC_XY_VEL_P_ACC", 0.0, open_lo=True)] * 2 + [get("MPC_Z_VEL_P_ACC", 0.0, open_lo=True)]
            ),
            vel_i=np.array([get("MPC_XY_VEL_I_ACC", 0.0)] * 2 + [get("MPC_Z_VEL_I_ACC", 0.0)]),
            vel_d=np.array([get("MPC_XY_VEL_D_ACC", 0.0)] * 2 + [get("MPC_Z_VEL_D_ACC", 0.0)]),
            att_p=att_p,
            yaw_weight=yaw_w,
            rate_p=k * axes("MC_{}RATE_P", rpy),
            rate_i=k * axes("MC_{}RATE_I", rpy),
            rate_d=k * axes("MC_{}RATE_D", rpy),
            rate_ff=axes("MC_{}RATE_FF", rpy),
            int_lim=np.array([get("MC_RR_INT_LIM", 0.0), get("MC_PR_INT_LIM", 0.0), get("MC_YR_INT_LIM", 0.0)]),
            rate_max=np.radians(axes("MC_{}RATE_MAX", rpy, 0.0, open_lo=True)),
            thr_hover=hover,
            use_hte=bool(get("MPC_USE_HTE", 0.0, 1.0)),
            thr_min=thr_min,
            thr_max=thr_max,
            thr_xy_margin=get("MPC_THR_XY_MARG", 0.0, 1.0),
            tilt_max=math.radians(tilt),
            vel_max_xy=get("MPC_XY_VEL_MAX", 0.0, open_lo=True),
            vel_up=get("MPC_Z_VEL_MAX_UP", 0.0, open_lo=True),
            vel_down=get("MPC_Z_VEL_MAX_DN", 0.0, open_lo=True),
            rates_hz=rates,
            gyro_cutoff=get("IMU_GYRO_CUTOFF", 0.0),
            dgyro_cutoff=get("IMU_DGYRO_CUTOFF", 0.0),
            yaw_tq_cutoff=get("MC_YAW_TQ_CUTOFF", 0.0),
            veld_cutoff=get("MPC_VELD_LP", 0.0),
            thr_mdl_fac=get("THR_MDL_FAC", 0.0, 1.0),
            mix=mix,
            rotor_order=order,
            notes=tuple(notes),
        )


def _vehicle_notes(p: PX4Params) -> list[str]:
    """What the parameters say about the airframe that the hover analysis does not cover."""
    notes = []
    if p.given("MAV_TYPE"):
        kind = int(p.get("MAV_TYPE"))
        if kind in VTOL_TYPES:
            notes.append(
                f"MAV_TYPE {kind} is a VTOL: analysed as a multicopter in hover only (its fixed-wing flight, "
                "transitions and tilting rotors are not modelled)"
            )
        elif kind not in MULTICOPTER_TYPES:
            notes.append(f"MAV_TYPE {kind} is not a multicopter: the hover analysis may not apply to this airframe")
    if p.given("MC_AIRMODE") and p.get("MC_AIRMODE") != 0:
        notes.append(
            f"MC_AIRMODE {p.get('MC_AIRMODE'):g} (air mode on): not modelled; the allocator's commands are clipped "
            "(matters only when a rotor saturates)"
        )
    return notes


def vehicle_allocator(vehicle: Vehicle, ct: float = 6.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``CA_ROTOR*`` geometry for ``vehicle``: positions (FRD, [m]), CT, KM (FRD yaw torque is ``+CT KM``)."""
    pos_v = vehicle.rotor_positions
    pos = np.column_stack([pos_v[:, 0], -pos_v[:, 1], -pos_v[:, 2]])
    # quadctl's yaw sign s is about body z up; FRD z points down.
    return pos, np.full(vehicle.n_rotors, ct), -vehicle.yaw_signs * vehicle.gamma


def sih_differences(p: PX4Params, vehicle: Vehicle) -> list[str]:
    """Where a tune's SIH vehicle parameters (if any) disagree with the vehicle flown (more than 1 %)."""
    pairs = [
        ("SIH_MASS", vehicle.mass, "kg"),
        ("SIH_IXX", vehicle.inertia[0, 0], "kg m^2"),
        ("SIH_IYY", vehicle.inertia[1, 1], "kg m^2"),
        ("SIH_IZZ", vehicle.inertia[2, 2], "kg m^2"),
        ("SIH_T_MAX", float(np.max(vehicle.thrust_max)), "N"),
        ("SIH_T_TAU", vehicle.motor_time_constant, "s"),
    ]
    off = [
        f"{name} {p.get(name):g} vs {value:.4g} {unit}"
        for name, value, unit in pairs
        if p.given(name) and not math.isclose(p.get(name), value, rel_tol=0.01, abs_tol=1e-12)
    ]
    return [f"the parameters' SIH vehicle differs from the vehicle flown ({'; '.join(off)})"] if off else []


#: How far apart in direction a PX4 rotor and the vehicle's rotor it is matched to may be [deg].
_MATCH_DEG = 20.0


def _allocator(p: PX4Params, vehicle: Vehicle) -> tuple[np.ndarray, tuple[int, ...], list[str]]:
    """The allocator mix in the vehicle's rotor order, the PX4-to-vehicle rotor map, and notes."""
    n_v = vehicle.n_rotors
    pos_v = vehicle.rotor_positions
    gamma = vehicle.gamma
    notes: list[str] = []
    if not p.given("CA_ROTOR_COUNT"):
        notes.append("allocator geometry taken from the vehicle (no CA_ROTOR_COUNT in the parameters)")
        return allocation_matrix(*vehicle_allocator(vehicle)), tuple(range(n_v)), notes
    count = p.get("CA_ROTOR_COUNT")
    if count != int(count) or not 1 <= count <= MAX_ROTORS:
        raise ConfigError(p.where("CA_ROTOR_COUNT"), f"must be a whole number from 1 to {MAX_ROTORS}", count)
    n = int(count)
    if n != n_v:
        raise ConfigError(p.where("CA_ROTOR_COUNT"), f"{n} rotors, but the vehicle '{vehicle.name}' has {n_v}", n)
    pos = np.zeros((n, 3))
    ct, km = np.zeros(n), np.zeros(n)
    for i in range(n):
        for j, key in enumerate(("PX", "PY")):
            name = f"CA_ROTOR{i}_{key}"
            if not p.given(name):
                raise ConfigError(p.where(name), "required for each rotor when CA_ROTOR_COUNT is set")
            pos[i, j] = p.get(name)
        pos[i, 2] = p.get(f"CA_ROTOR{i}_PZ")
        axis = np.array([p.get(f"CA_ROTOR{i}_AX"), p.get(f"CA_ROTOR{i}_AY"), p.get(f"CA_ROTOR{i}_AZ")])
        if np.linalg.norm(axis) < 1e-9 or np.linalg.norm(axis / np.linalg.norm(axis) - [0, 0, -1]) > 1e-6:
            raise ConfigError(
                p.where(f"CA_ROTOR{i}_AZ"), "only upward rotor axes (0, 0, -1) are modelled", axis.tolist()
            )
        ct[i] = p.get(f"CA_ROTOR{i}_CT")
        if ct[i] <= 0:
            raise ConfigError(p.where(f"CA_ROTOR{i}_CT"), "must be > 0", ct[i])
        km[i] = p.get(f"CA_ROTOR{i}_KM")
    # Match each PX4 rotor to the vehicle rotor in the same direction from the centre (FRD y = -FLU y):
    # an airframe's allocator geometry is often measured differently from its model (the Gazebo Iris:
    # 0.1515/0.245 m in PX4's parameters, 0.13/0.22 m in its model), and PX4 allocates with its own.
    flu = np.column_stack([pos[:, 0], -pos[:, 1]])
    az_v = np.arctan2(pos_v[:, 1], pos_v[:, 0])
    order: list[int] = []
    worst = 0.0
    for i in range(n):
        d = np.abs(np.angle(np.exp(1j * (az_v - math.atan2(flu[i, 1], flu[i, 0])))))
        d[order] = np.inf  # each vehicle rotor is matched once
        # Among rotors in the same direction (a coaxial pair), the one spinning the same way.
        near = [k for k in np.argsort(d) if d[k] <= math.radians(_MATCH_DEG)]
        same = [k for k in near if km[i] == 0 or vehicle.yaw_signs[k] == -np.sign(km[i])]
        j = int((same or near or [int(np.argmin(d))])[0])
        if d[j] > math.radians(_MATCH_DEG):
            raise ConfigError(
                p.where(f"CA_ROTOR{i}_PX"),
                f"rotor at ({pos[i, 0]:g}, {pos[i, 1]:g}) m FRD matches no rotor of the vehicle '{vehicle.name}' "
                f"(none within {_MATCH_DEG:g} degrees of its direction)",
            )
        if km[i] != 0 and vehicle.yaw_signs[j] != -np.sign(km[i]):
            raise ConfigError(
                p.where(f"CA_ROTOR{i}_KM"),
                f"spins the other way from vehicle rotor {j + 1} (yaw sign {vehicle.yaw_signs[j]:+g})",
                km[i],
            )
        worst = max(worst, float(np.hypot(*(flu[i] - pos_v[j, :2]))))
        order.append(j)
    arm = float(np.max(np.hypot(pos_v[:, 0], pos_v[:, 1])))
    if worst > 0.05 * arm:
        notes.append(
            f"CA_ROTOR* positions differ from the vehicle's rotors by up to {worst:.3g} m ({100 * worst / arm:.0f} % "
            "of its arm): PX4 allocates with its parameters' geometry, the vehicle answers with its own (modelled)"
        )
    if gamma > 0 and np.any(np.abs(np.abs(km) - gamma) > 0.05 * gamma):
        notes.append(
            f"CA_ROTOR*_KM ({', '.join(f'{abs(k):g}' for k in km)}) differ from the vehicle's k_moment/k_thrust "
            f"({gamma:.4g} m): PX4 allocates yaw with its KM, the vehicle answers with its own (modelled)"
        )
    mix_px4 = allocation_matrix(pos, ct, km)
    mix = np.zeros_like(mix_px4)
    mix[order] = mix_px4
    return mix, tuple(order), notes
