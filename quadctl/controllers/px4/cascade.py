"""PX4's multicopter cascade, as PX4 runs it, from a PX4 parameter set.

Each stage follows PX4's own source (PX4-Autopilot; the file is named at each stage):

* position P -> velocity PID in acceleration units, D on the filtered velocity derivative
  (``src/modules/mc_pos_control/PositionControl/PositionControl.cpp``, ``_positionControl``,
  ``_velocityControl``; derivative low-pass ``MPC_VELD_LP`` in ``MulticopterPositionControl.cpp``);
* acceleration -> thrust vector with the hover thrust ``MPC_THR_HOVER`` and the tilt limit
  ``MPC_TILTMAX_AIR`` (``_accelerationControl``; ``ControlMath::thrustToAttitude``), vertical thrust
  first with a horizontal margin, tracking anti-windup on x/y (``_velocityControl``);
* attitude P on the quaternion error with the reduced (tilt-first) attitude and the yaw weight
  ``MC_YAW_WEIGHT`` (``src/modules/mc_att_control/AttitudeControl/AttitudeControl.cpp``, ``update``
  and ``setProportionalGain``), rate limits ``MC_*RATE_MAX``;
* body-rate PID ``K (P e + I int(e) - D d(omega)/dt) + FF rate_sp`` with the I-term factor and the
  integrator limits (``src/lib/rate_control/rate_control.cpp``; ``K`` multiplies P, I, D only:
  ``MulticopterRateControl::parameters_updated``); gyro low-pass ``IMU_GYRO_CUTOFF`` and D-term
  low-pass ``IMU_DGYRO_CUTOFF`` as PX4's second-order ``LowPassFilter2p``
  (``src/lib/mathlib/math/filter/LowPassFilter2p.hpp``, ``vehicle_angular_velocity``), yaw torque
  low-pass ``MC_YAW_TQ_CUTOFF`` (first-order ``AlphaFilter``);
* normalised torque and thrust -> rotors through the allocator's pseudo-inverse of the effectiveness
  matrix ``moment = CT (p x a) - CT KM a``, ``thrust = CT a`` (``ActuatorEffectivenessRotors.cpp``),
  normalised as ``ControlAllocationPseudoInverse::updateControlAllocationMatrixScale`` does, then the
  thrust curve ``rel_thrust = THR_MDL_FAC s^2 + (1 - THR_MDL_FAC) s`` inverted (mixer module).

Frames: PX4 works in NED / FRD; this module works in quadctl's world (z up) and body (FLU) frames.
The two differ by a half turn about x, under which every stage above is covariant (per-axis gains
with PX4's symmetric signs), so the law is the same; only the allocator is built in FRD from the
``CA_ROTOR*`` parameters, with torque ``(tx, -ty, -tz)`` and thrust ``(0, 0, -T)`` passed to it.

What is not modelled (so the report can say so): PX4's velocity notch/low-pass (``MPC_VEL_*``),
sequential desaturation and air-mode in the allocator (rotor commands are clipped to [0, 1] and the
rate integrators hold while any is clipped, for PX4's per-axis saturation flags), the hover-thrust
estimator (runs start from trim, as after it has converged), and uORB latency between the modules.
The ESC is taken as linear in rotor speed from the vehicle's minimum to maximum speed, so the
physical rotor thrust is ``k_thrust w^2``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np

from quadctl.controllers.base import ControllerBase, LawMaps, LinearController, Loops, PositionYawSetPoint
from quadctl.controllers.cascade_law import CascadeMaps
from quadctl.controllers.compiled import LAW_PX4, CompiledLaw
from quadctl.controllers.compiled_px4 import REGISTERS, VECTORS, pack
from quadctl.controllers.filters import alpha, lowpass2, lowpass2_coefficients
from quadctl.controllers.px4.params import read_params
from quadctl.controllers.px4.tune import PX4Tune, sih_differences, thrust_curve_at, thrust_signal
from quadctl.controllers.schedule import MAX_PERIOD, Schedule
from quadctl.controllers.spec import PX4Spec
from quadctl.errors import ConfigError, DesignError
from quadctl.plant import Equilibrium, Quadrotor
from quadctl.rotations import cross3, euler_to_rotmat, quat_multiply, rotmat_to_quat, stack_last

# Schedule and MAX_PERIOD (schedule.py), LawMaps and Loops (base.py) are re-exported where they were first.
__all__ = ["PX4Cascade", "LawMaps", "Loops", "Schedule", "MAX_PERIOD"]


@dataclasses.dataclass(frozen=True)
class _Layout:
    """Slices of the controller-state vector."""

    vint: slice
    vprev: slice
    vdf: slice
    g1: slice
    g2: slice
    wprev: slice
    d1: slice
    d2: slice
    rint: slice
    ytq: slice
    hold_thr: slice
    hold_rsp: slice
    size: int

    @staticmethod
    def build() -> _Layout:
        out, at = {}, 0
        for name, size in REGISTERS:
            out[name] = slice(at, at + size)
            at += size
        return _Layout(**out, size=at)


_L = _Layout.build()
_STATE_NAMES = (
    *(f"vel_int_{a}" for a in "xyz"),
    *(f"vel_prev_{a}" for a in "xyz"),
    *(f"vel_dot_lp_{a}" for a in "xyz"),
    *(f"gyro_lp1_{a}" for a in "pqr"),
    *(f"gyro_lp2_{a}" for a in "pqr"),
    *(f"rate_prev_{a}" for a in "pqr"),
    *(f"dgyro_lp1_{a}" for a in "pqr"),
    *(f"dgyro_lp2_{a}" for a in "pqr"),
    *(f"rate_int_{a}" for a in "pqr"),
    "torque_lp_r",
    *(f"hold_thrust_{a}" for a in "xyz"),
    *(f"hold_rate_sp_{a}" for a in "pqr"),
)


def _shortest_arc(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Quaternion rotating unit ``src`` onto unit ``dst`` (matrix ``Quaternion(src, dst)``), shape (..., 4)."""
    cr = cross3(src, dst)
    w = np.sum(src * dst, axis=-1) + 1.0
    q = stack_last([w, cr[..., 0], cr[..., 1], cr[..., 2]])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _canonical(q: np.ndarray) -> np.ndarray:
    return np.where(q[..., :1] < 0, -q, q)


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


class PX4Cascade(CascadeMaps, PositionYawSetPoint, ControllerBase):
    """PX4's cascade as a controller (single state or a batch), from a PX4 parameter set.

    Parameters
    ----------
    plant : Quadrotor
        The vehicle it flies (mass and rotor limits are read; PX4 itself knows neither).
    equilibrium : Equilibrium
        Hover point: initial position and yaw set-point; the integrators start at its trim.
    spec : PX4Spec
    base_dir : Path, optional
        Folder a relative parameter-file path resolves against.
    """

    input: Literal["thrusts"] = "thrusts"

    def __init__(
        self,
        plant: Quadrotor,
        equilibrium: Equilibrium,
        spec: PX4Spec,
        *,
        path: str = "controller",
        base_dir: Path | None = None,
    ) -> None:
        self.plant, self.spec, self.equilibrium = plant, spec, equilibrium
        self._state_size = _L.size
        self.params = read_params(spec.params, base_dir)
        tune = PX4Tune.from_params(self.params, plant.vehicle, spec.rate_hz)
        self.tune = tune
        v = plant.vehicle
        gyro_hz, att_hz, pos_hz = tune.rates_hz
        self.rate_hz = gyro_hz
        self._dt = 1.0 / gyro_hz
        try:
            self.schedule = Schedule.build(gyro_hz, att_hz, pos_hz)
        except ValueError as exc:
            raise ConfigError(
                self.params.where("EKF2_PREDICT_US"),
                f"with IMU_GYRO_RATEMAX {gyro_hz:g} Hz and IMU_INTEG_RATE {att_hz:g} Hz the loops' common period is "
                f"{exc.args[0]} rate-loop samples, more than the {MAX_PERIOD} the exact periodic model is built over",
                self.params.get("EKF2_PREDICT_US"),
            ) from None
        self._g = v.gravity
        self._gyro = lowpass2_coefficients(gyro_hz, tune.gyro_cutoff)
        self._dgyro = lowpass2_coefficients(gyro_hz, tune.dgyro_cutoff)
        self._ytq = alpha(gyro_hz, tune.yaw_tq_cutoff)
        # PX4's velocity-derivative filter takes the measured dt of each position-loop run.
        self._veld_at = tuple(alpha(gyro_hz / n, tune.veld_cutoff) for n in self.schedule.pos_steps)
        self._veld_lin = alpha(gyro_hz, tune.veld_cutoff)
        self._k = v.k_thrust
        self._wmin, self._wmax = v.rotor_speed_min, v.rotor_speed_max
        self._fmin, self._fmax = v.thrust_min, v.thrust_max
        self._init_reference(equilibrium)
        # Trim: the rotor commands that give the hover thrusts, and the integrator values that hold them.
        self._u_hover, self._slope = thrust_curve_at(v, equilibrium.thrusts, tune.thr_mdl_fac)
        c, *_ = np.linalg.lstsq(tune.mix, self._u_hover, rcond=None)
        notes = list(tune.notes)
        if np.max(np.abs(tune.mix @ c - self._u_hover)) > 1e-9:
            raise DesignError("px4", "the allocator cannot reach the vehicle's hover thrusts (CA_ROTOR* geometry)")
        tau_flu = np.array([c[0], -c[1], -c[2]])
        thrust_n = -c[5]
        # PX4's hover-thrust estimator (MPC_USE_HTE) replaces MPC_THR_HOVER by the hover thrust it measures:
        # with it, runs start as after it has converged; without it, the velocity integrator holds the offset.
        self._thr_hover = thrust_n if tune.use_hte else tune.thr_hover
        self._trim = np.zeros(_L.size)
        self._trim[_L.rint] = tau_flu
        self._trim[_L.vint.start + 2] = self._g * (thrust_n / self._thr_hover - 1.0)
        self._trim[_L.hold_thr.start + 2] = thrust_n
        # x/y tracking anti-windup compares a_sp with thr_xy g / T_hover: with T_hover off trim it acts in
        # the linear range too (a factor 1 - T_trim / T_hover on the x/y integrator input).
        self._arw_lin = (2.0 / tune.vel_p[0]) * (1.0 - thrust_n / self._thr_hover)
        if abs(thrust_n - tune.thr_hover) > 0.05:
            how = (
                "PX4's hover-thrust estimator (MPC_USE_HTE) is taken as converged there"
                if tune.use_hte
                else "MPC_USE_HTE = 0: the vertical velocity integrator starts at the offset (trim)"
            )
            notes.append(
                f"MPC_THR_HOVER {tune.thr_hover:g}, but this vehicle hovers at normalised thrust {thrust_n:.3f}: {how}"
            )
        notes += sih_differences(self.params, v)
        if np.any(np.abs(tau_flu) > tune.int_lim + 1e-12):
            notes.append(
                f"the hover needs rate-integrator torques {np.round(tau_flu, 4).tolist()} beyond MC_*R_INT_LIM "
                f"{tune.int_lim.tolist()}: PX4 cannot hold this trim (centre-of-mass offset)"
            )
        if tune.vel_i[2] == 0 and abs(self._trim[_L.vint.start + 2]) > 0:
            notes.append("MPC_Z_VEL_I_ACC = 0: the hover offset is held by the trimmed integrator, which never moves")
        self.notes = tuple(notes)
        self.reset()

    # -- run-time (CascadeMaps: compute, reset) -------------------------------------------------

    def controller_state(self) -> dict[str, np.ndarray]:
        """The run-time state by name (copies; empty before the first sample): the velocity and rate
        integrators, the filters' registers, and the outer loops' held outputs (``hold_thr``: the
        normalised thrust vector, ``hold_rsp``: the rate set-point [rad/s]) between their samples. These
        are the Python law's (:meth:`compute`); a compiled flight keeps its registers in the simulator."""
        if self._z is None:
            return {}
        return {f.name: self._z[..., getattr(_L, f.name)].copy() for f in dataclasses.fields(_L) if f.name != "size"}

    def _initial_registers(self, x: np.ndarray) -> np.ndarray:
        """The registers at the first sample: the trim, the previous samples and the filters at ``x``."""
        z = np.broadcast_to(self._trim, (*x.shape[:-1], _L.size)).copy()
        z[..., _L.vprev] = x[..., 6:9]
        z[..., _L.wprev] = x[..., 9:12]
        if self._gyro is not None:  # LowPassFilter2p::reset to the first sample
            b0, b1, b2, _, _ = self._gyro
            z[..., _L.g1] = z[..., _L.g2] = x[..., 9:12] / (b0 + b1 + b2)
        return z

    def compiled_law(self) -> CompiledLaw:
        """The flown law for the simulator's compiled loop (:mod:`quadctl.controllers.compiled_px4`): the
        same stages as the Python step (``_step``) with every loop closed, to round-off."""
        T, sch = self.tune, self.schedule
        n = self.plant.n_inputs
        header: dict[str, float] = {"n": n, "period": sch.period, "dt": self._dt, "g": self._g}
        header |= {"thr_hover": self._thr_hover, "ytq_on": self._ytq is not None, "ytq_alpha": self._ytq or 0.0}
        for on, prefix, coeffs in (("gyro_on", "g", self._gyro), ("dgyro_on", "d", self._dgyro)):
            header[on] = coeffs is not None
            names = (f"{prefix}{c}" for c in ("b0", "b1", "b2", "a1", "a2"))
            header |= dict(zip(names, coeffs or (0.0,) * 5, strict=True))
        for name in ("tilt_max", "thr_min", "thr_max", "thr_xy_margin", "yaw_weight", "thr_mdl_fac"):
            header[name] = getattr(T, name)
        header |= {"vel_max_xy": T.vel_max_xy, "vel_up": T.vel_up, "vel_down": T.vel_down}
        header |= dict(zip(("ref_x", "ref_y", "ref_z", "ref_yaw"), self._ref, strict=True))
        vectors = {k: getattr(T, k) for k in VECTORS}
        each = np.ones(n)
        rotors = {
            "fmin": self._fmin * each, "fmax": self._fmax * each, "k_thrust": self._k * each,
            "w_min": self._wmin * each, "w_max": self._wmax * each,
        }  # fmt: skip
        veld = np.array([-1.0 if a is None else a for a in self._veld_at])
        schedule = (np.array(sch.att_run), np.array(sch.pos_run), np.array(sch.pos_steps), veld)
        return CompiledLaw(LAW_PX4, pack(header, vectors, self._trim, rotors, T.mix, schedule))

    # -- the law ---------------------------------------------------------------------------------

    def _step(
        self,
        z: np.ndarray,
        x: np.ndarray,
        *,
        lin: bool,
        phase: int | None,
        loops: Loops,
        inject: tuple[str, int] | None = None,
        w: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """One rate-loop sample: ``(next state, rotor thrusts [N], tapped signal)``.

        ``phase``: the sample's place in the :attr:`schedule` (whether the position and attitude loops
        run at it, else their last outputs are held, and the position loop's ``dt``). ``phase=None``
        (linear mode only) gives the single-rate model: every loop runs, the outer loops' integrators
        and derivatives stepped at the rate-loop period.

        ``lin`` evaluates the law's exact linearisation at trim instead (``z`` and ``x`` are then
        deviations and the thrusts are thrust deviations); ``loops`` opens the outer loops (``rate``:
        rate set-point zero, ``attitude``: attitude set-point level); ``inject = (signal, axis)``
        breaks the loop at that signal: the tap returns its computed value and ``w`` replaces it.
        """
        T = self.tune
        g = self._g
        zn = z.copy()
        tap: np.ndarray | None = None

        def cut(name: str, value: np.ndarray) -> np.ndarray:
            nonlocal tap
            if inject is None or inject[0] != name:
                return value
            i = inject[1]
            tap = value[..., i].copy()
            value = value.copy()
            value[..., i] = 0.0 if w is None else w
            return value

        # ---- position and velocity loops (PositionControl.cpp) ----
        sch = self.schedule
        run_pos = phase is None or sch.pos_run[phase]
        run_att = phase is None or sch.att_run[phase]
        if loops == "all" and run_pos:
            dt_p = self._dt if phase is None else self._dt * sch.pos_steps[phase]
            alpha = self._veld_lin if phase is None else self._veld_at[phase]
            e_pos = (0.0 if lin else self._ref[0:3]) - x[..., 0:3]
            vel_sp = T.pos_p * e_pos
            if not lin:
                h = np.hypot(vel_sp[..., 0], vel_sp[..., 1])
                s = np.minimum(1.0, T.vel_max_xy / np.maximum(h, 1e-300))
                vel_sp = np.concatenate(
                    [vel_sp[..., 0:2] * s[..., None], np.clip(vel_sp[..., 2:3], -T.vel_down, T.vel_up)], axis=-1
                )
            v = x[..., 6:9]
            raw = (v - z[..., _L.vprev]) / dt_p
            vdf = z[..., _L.vdf] + alpha * (raw - z[..., _L.vdf]) if alpha is not None else raw
            zn[..., _L.vprev] = v
            zn[..., _L.vdf] = vdf
            e_v = vel_sp - v
            acc = cut("acc_sp", T.vel_p * e_v + z[..., _L.vint] - T.vel_d * vdf)
            if lin:
                thr = np.concatenate([acc[..., 0:2] / g, (self._thr_hover / g) * acc[..., 2:3]], axis=-1)
                e_v = np.concatenate([e_v[..., 0:2] - self._arw_lin * acc[..., 0:2], e_v[..., 2:3]], axis=-1)
            else:
                thr, e_v = self._thrust_vector(acc, e_v)
            zn[..., _L.vint] = z[..., _L.vint] + T.vel_i * e_v * dt_p
            if not lin:
                zn[..., _L.vint.start + 2] = np.clip(zn[..., _L.vint.start + 2], -g, g)
            zn[..., _L.hold_thr] = thr
        elif loops == "all":
            thr = z[..., _L.hold_thr]
        else:  # outer loops open: level attitude, hover thrust
            thr = np.zeros((*x.shape[:-1], 3)) if lin else np.broadcast_to(self._trim[_L.hold_thr], (*x.shape[:-1], 3))

        # ---- attitude loop (AttitudeControl.cpp) ----
        if loops in ("all", "attitude") and run_att:
            if lin:
                psi0 = self.equilibrium.yaw
                c0, s0 = math.cos(psi0), math.sin(psi0)
                # thr[..., :2] holds the desired horizontal acceleration over g, in the world frame.
                phi_d = thr[..., 0] * s0 - thr[..., 1] * c0
                theta_d = thr[..., 0] * c0 + thr[..., 1] * s0
                e_att = stack_last([phi_d - x[..., 3], theta_d - x[..., 4], -x[..., 5]])
                rate_sp = T.att_p * e_att
            else:
                rate_sp = self._attitude(x, thr)
            rate_sp = cut("rate_sp", rate_sp)
            zn[..., _L.hold_rsp] = rate_sp
        elif loops in ("all", "attitude"):
            rate_sp = z[..., _L.hold_rsp]
        else:
            rate_sp = cut("rate_sp", np.zeros((*x.shape[:-1], 3)))

        # ---- rate loop (rate_control.cpp, vehicle_angular_velocity) ----
        w_raw = x[..., 9:12]
        w_f = lowpass2(self._gyro, w_raw, z, zn, _L.g1, _L.g2)
        acc_raw = (w_raw - z[..., _L.wprev]) / self._dt
        zn[..., _L.wprev] = w_raw
        acc_f = lowpass2(self._dgyro, acc_raw, z, zn, _L.d1, _L.d2)
        e_r = rate_sp - w_f
        tau = T.rate_p * e_r + z[..., _L.rint] - T.rate_d * acc_f + T.rate_ff * rate_sp
        if self._ytq is not None:
            y = z[..., _L.ytq.start] + self._ytq * (tau[..., 2] - z[..., _L.ytq.start])
            zn[..., _L.ytq.start] = y
            tau = np.concatenate([tau[..., 0:2], y[..., None]], axis=-1)
        tau = cut("torque", tau)

        # ---- allocation (ControlAllocationPseudoInverse, thrust curve) ----
        tn = thr[..., 2] if lin or loops != "all" else np.linalg.norm(thr, axis=-1)
        ctrl = stack_last([tau[..., 0], -tau[..., 1], -tau[..., 2], np.zeros_like(tn), np.zeros_like(tn), -tn])
        u = ctrl @ T.mix.T
        if lin:
            f = u * self._slope
            zn[..., _L.rint] = z[..., _L.rint] + T.rate_i * e_r * self._dt
            return zn, f, tap
        u_c = np.clip(u, 0.0, 1.0)
        sig = thrust_signal(u_c, T.thr_mdl_fac)
        wr = self._wmin + sig * (self._wmax - self._wmin)
        f = np.clip(self._k * wr * wr, self._fmin, self._fmax)
        free = ~np.any(u_c != u, axis=-1)  # hold the rate integrators while the allocator clips
        i_factor = np.maximum(0.0, 1.0 - (e_r / math.radians(400.0)) ** 2)
        r_int = np.clip(z[..., _L.rint] + i_factor * T.rate_i * e_r * self._dt, -T.int_lim, T.int_lim)
        zn[..., _L.rint] = np.where(free[..., None], r_int, z[..., _L.rint])
        return zn, f, tap

    def _thrust_vector(self, acc: np.ndarray, e_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``_accelerationControl`` and the thrust saturation of ``_velocityControl`` (world z up)."""
        T, g = self.tune, self._g
        b3 = np.concatenate([acc[..., 0:2], np.full((*acc.shape[:-1], 1), g)], axis=-1)
        b3 = b3 / np.linalg.norm(b3, axis=-1, keepdims=True)
        # ControlMath::limitTilt: rotate towards vertical so the tilt is at most tilt_max.
        cos_t = b3[..., 2]
        over = cos_t < math.cos(T.tilt_max)
        if np.any(over):
            h = np.linalg.norm(b3[..., 0:2], axis=-1, keepdims=True)
            lim = np.concatenate(
                [b3[..., 0:2] / np.maximum(h, 1e-300) * math.sin(T.tilt_max), np.full_like(h, math.cos(T.tilt_max))],
                axis=-1,
            )
            b3 = np.where(over[..., None], lim, b3)
        collective = self._thr_hover * (1.0 + acc[..., 2] / g) / b3[..., 2]
        collective = np.maximum(collective, T.thr_min)
        thr = b3 * collective[..., None]
        e_v = e_v.copy()
        low = (thr[..., 2] <= T.thr_min) & (e_v[..., 2] <= 0)
        high = (thr[..., 2] >= T.thr_max) & (e_v[..., 2] >= 0)
        e_v[..., 2] = np.where(low | high, 0.0, e_v[..., 2])
        xy = np.linalg.norm(thr[..., 0:2], axis=-1)
        z_max = np.sqrt(T.thr_max**2 - np.minimum(xy, T.thr_xy_margin) ** 2)
        tz = np.minimum(thr[..., 2], z_max)
        xy_max = np.sqrt(np.maximum(T.thr_max**2 - tz**2, 0.0))
        s = np.where(xy > xy_max, xy_max / np.maximum(xy, 1e-300), 1.0)
        thr = np.concatenate([thr[..., 0:2] * s[..., None], tz[..., None]], axis=-1)
        acc_lim = thr[..., 0:2] * (g / self._thr_hover)
        e_v[..., 0:2] = e_v[..., 0:2] - (2.0 / T.vel_p[0]) * (acc[..., 0:2] - acc_lim)
        return thr, e_v

    def _attitude(self, x: np.ndarray, thr: np.ndarray) -> np.ndarray:
        """``AttitudeControl::update``: rate set-point [rad/s] from the thrust vector and the yaw set-point."""
        T = self.tune
        R = euler_to_rotmat(x[..., 3], x[..., 4], x[..., 5])
        q = rotmat_to_quat(R)
        b3 = thr / np.maximum(np.linalg.norm(thr, axis=-1, keepdims=True), 1e-300)
        psi = self._ref[3]
        y_c = np.broadcast_to(np.array([-math.sin(psi), math.cos(psi), 0.0]), b3.shape)
        b1 = cross3(y_c, b3)
        b1 = b1 / np.linalg.norm(b1, axis=-1, keepdims=True)
        b2 = cross3(b3, b1)
        qd = rotmat_to_quat(np.stack([b1, b2, b3], axis=-1))
        e_z, e_zd = R[..., :, 2], b3
        qd_red = quat_multiply(_shortest_arc(e_z, e_zd), q)
        flip = (np.abs(qd_red[..., 1]) > 1 - 1e-5) | (np.abs(qd_red[..., 2]) > 1 - 1e-5)
        qd_red = np.where(flip[..., None], qd, qd_red)
        q_mix = _canonical(quat_multiply(_conj(qd_red), qd))
        c0 = np.clip(q_mix[..., 0], -1.0, 1.0)
        c3 = np.clip(q_mix[..., 3], -1.0, 1.0)
        zero = np.zeros_like(c0)
        yaw_q = stack_last([np.cos(T.yaw_weight * np.arccos(c0)), zero, zero, np.sin(T.yaw_weight * np.arcsin(c3))])
        qd_w = quat_multiply(qd_red, yaw_q)
        qe = _canonical(quat_multiply(_conj(q), qd_w))
        eq = 2.0 * qe[..., 1:4]
        gain = T.att_p.copy()
        if T.yaw_weight > 1e-4:
            gain[2] = gain[2] / T.yaw_weight
        return np.clip(eq * gain, -T.rate_max, T.rate_max)

    # -- linearisation (CascadeMaps: linear_maps, live_states, phases) ------------------------

    def linear_controller(self) -> LinearController:
        """Exact linearisation at hover, every loop at the rate-loop rate (see :attr:`analysis_note`)."""
        m = self.linear_maps()
        k = self.live_states()
        names = tuple(_STATE_NAMES[i] for i in k)
        return LinearController(m.Ac[np.ix_(k, k)], m.Bc[k], m.Cc[:, k], m.Dc, self._dt, "thrusts", names)

    def linear_gain(self) -> np.ndarray:
        """``[-Dc, -Cc]`` of :meth:`linear_controller` (rotor-thrust channel)."""
        return self.linear_controller().gain

    def details(self) -> dict[str, Any]:
        """The parameters as used, for the report's ``controller`` section (PX4 names and units).

        ``params``: every modelled parameter's value; ``param_sources``: where each came from (the file
        or log, a conversion from an older name, or PX4's default); ``params_converted``,
        ``params_changed_in_flight``; ``params_unmodelled``: the count and the families of the rest.
        """
        p = self.params
        return {
            "param_file": p.source,
            "params": p.used(),
            "param_sources": p.sources(),
            "params_converted": list(p.conversions.values()),
            "params_changed_in_flight": list(p.changed_in_flight),
            "params_unmodelled": {"count": len(p.unknown), "families": p.unknown_families()},
        }

    def params_line(self) -> str:
        """One line on the parameters used: how many from the source, PX4 defaults, converted; the rest."""
        p = self.params
        src = p.sources()
        given = sum(1 for v in src.values() if v == p.origin)
        default = sum(1 for v in src.values() if v == "PX4 default")
        parts = [f"PX4 parameters ({p.origin} {p.source}): {len(src)} used, {given} from the {p.origin}"]
        parts.append(f"{default} PX4 defaults")
        if p.conversions:
            parts.append(f"{len(p.conversions)} converted from older names ({'; '.join(p.conversions.values())})")
        if p.changed_in_flight:
            parts.append(f"changed in flight (initial values used): {', '.join(p.changed_in_flight)}")
        line = ", ".join(parts)
        warning = p.warning()
        return f"{line}; {warning}" if warning else line

    @property
    def analysis_note(self) -> str:
        """What the linear analysis covers for this tune."""
        gyro, att, pos = self.tune.rates_hz
        if gyro == att == pos:
            rates = f"every loop at {gyro:g} Hz (controller.rate_hz)"
        else:
            rates = (
                f"PX4 runs the rate loop at {gyro:g} Hz, attitude at {att:g} Hz and position at {pos:g} Hz: the "
                "nonlinear runs and the verdict's multi-rate check are multi-rate, as PX4; the modes, margins "
                f"and linear steps use every loop at {gyro:g} Hz (an approximation)"
            )
        parts = [
            f"PX4 cascade from {self.params.source}: {rates}",
            "margins at the rotor inputs and inside the cascade (rate, attitude, velocity loops)",
            "not modelled: velocity notch/low-pass, allocator desaturation and air-mode (commands clipped), "
            "uORB latency",
            *self.notes,
        ]
        return "; ".join(parts)
