"""The Crazyflie firmware's PID cascade, as the firmware runs it, from its parameters.

Each stage follows bitcraze/crazyflie-firmware (2a18fc29; files named at each stage):

* ticks (``stabilizer.c``, ``controller_pid.c``, ``RATE_DO_EXECUTE``): the main loop at 1 kHz, the
  position and velocity PIDs at 100 Hz, the attitude and rate PIDs at 500 Hz, on the same ticks
  (tick 0 of every 10 runs all three, position first); the mixer's inputs are held between runs;
* gyro (``sensors_bmi088_bmp3xx.c``): a 2nd-order Butterworth low-pass at 80 Hz run on every 1 kHz
  sample (``lpf2p``, the same filter as PX4's ``LowPassFilter2p``);
* every PID (``pid.c``, ``pidUpdate``): ``kp e + kd d + ki integ + kff desired`` with the derivative on
  the measurement (``-(measured - prev) / dt``, low-passed only when its filter is on), the integral
  clamped to its limit before the gain, the output clamped to its output limit when it has one; the
  yaw angle's error and derivative wrapped to +/-180 deg;
* position -> velocity (``position_controller_pid.c``): in the yaw-aligned frame, velocity set-points
  limited to 1.1 x ``*VelMax``; velocity -> tilt [deg] limited to ``rLimit``/``pLimit`` (output limit 1.1 x
  them first) and the vertical velocity's output times ``thrustScale`` 1000 plus ``thrustBase``, floored at
  ``thrustMin``, no tilt compensation;
* attitude [deg] -> rate set-point [deg/s] -> rate PID in motor-command units, saturated to +/-32767
  (``attitude_pid_controller.c``);
* the legacy mixer, the motor-command model and thrust-priority capping (:mod:`.motors`).

Frames: the firmware's pitch is nose up (its "legacy" body frame) and its yaw output is negated before
the mixer; with those signs every stage is odd in its inputs, so the law is the same in quadctl's body
frame (x forward, y left, z up), where it is written here (roll, pitch, yaw as rotations about x, y, z).
The firmware's Euler angles are yaw-pitch-roll (Z-Y-X), read from the attitude as its estimator gives them.

Not modelled, and said in the report: the estimator (the state is the truth), the int16 and uint16
truncations (one command unit), arming, the thrust-zero reset and mode switching.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

import numpy as np

from quadctl.controllers.base import ControllerBase, LinearController, Loops, PositionYawSetPoint
from quadctl.controllers.cascade_law import CascadeMaps
from quadctl.controllers.compiled import LAW_CRAZYFLIE, CompiledLaw
from quadctl.controllers.compiled_crazyflie import GROUPS, PID_FIELDS, pack
from quadctl.controllers.crazyflie.motors import CMD_MAX, CommandModel, legacy_mixer
from quadctl.controllers.crazyflie.params import BUILD, CrazyflieParams, parse_params
from quadctl.controllers.filters import lowpass2, lowpass2_coefficients
from quadctl.controllers.schedule import Schedule
from quadctl.controllers.spec import CrazyflieSpec
from quadctl.errors import DesignError
from quadctl.plant import Equilibrium, Quadrotor
from quadctl.rotations import euler_to_rotmat

__all__ = ["CrazyflieCascade", "MAIN_HZ", "ATTITUDE_HZ", "POSITION_HZ"]

#: The firmware's loop rates [Hz] (``stabilizer_types.h``: RATE_MAIN_LOOP, ATTITUDE_RATE, POSITION_RATE).
MAIN_HZ, ATTITUDE_HZ, POSITION_HZ = 1000.0, 500.0, 100.0

_DEG = 180.0 / math.pi
_GROUPS = GROUPS
_SLICES = {name: slice(3 * i, 3 * i + 3) for i, name in enumerate(_GROUPS)}
_NZ = 3 * len(_GROUPS)
# Register names in the report (the rate and attitude registers per body axis, the outer loops' per
# yaw-frame axis; filter, previous-sample and hold registers are folded in the gain table).
_NAMES = {"g": "gyro_lp{}", "r": "rate_{}", "a": "att_{}", "v": "vel_{}", "p": "pos_{}"}
_KIND = {"int": "integ", "prev": "prev", "d1": "d_lp1", "d2": "d_lp2", "1": "1", "2": "2"}


def _register_names(group: str) -> tuple[str, ...]:
    if group == "hold_sp":
        return ("hold_sp_roll_deg", "hold_sp_pitch_deg", "hold_sp_thrust")
    if group == "hold_out":
        return ("hold_out_roll", "hold_out_pitch", "hold_out_yaw")
    stem = _NAMES[group[0]].format(_KIND[group[1:]])
    axes = {"g": ("p", "q", "r"), "r": ("roll", "pitch", "yaw"), "a": ("roll", "pitch", "yaw")}.get(group[0], "xyz")
    return tuple(f"{stem}_{a}" for a in axes)


_STATE_NAMES = tuple(n for g in _GROUPS for n in _register_names(g))


@dataclasses.dataclass(frozen=True)
class _PID:
    """One firmware PID per axis (three axes), in the firmware's units: gains (3,), limits (3,), its dt [s]
    and its D-term low-pass (coefficients per axis, or None when off)."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    kff: np.ndarray
    i_limit: np.ndarray
    out_limit: np.ndarray
    dt: float
    d_filter: tuple[np.ndarray, ...] | None
    wrap_z: bool = False

    def step(
        self, z: np.ndarray, zn: np.ndarray, regs: tuple[str, str, str, str], desired: np.ndarray,
        measured: np.ndarray, lin: bool,
    ) -> np.ndarray:  # fmt: skip
        """``pidUpdate`` on each axis: the output; the registers ``(integ, prev, d1, d2)`` written to ``zn``."""
        si, sp, s1, s2 = (_SLICES[r] for r in regs)
        err = desired - measured
        delta = z[..., sp] - measured
        if self.wrap_z and not lin:
            err = np.concatenate([err[..., :2], _wrap180(err[..., 2:3])], axis=-1)
            delta = np.concatenate([delta[..., :2], _wrap180(delta[..., 2:3])], axis=-1)
        deriv = delta / self.dt
        if self.d_filter is not None:
            deriv = lowpass2(self.d_filter, deriv, z, zn, s1, s2)  # type: ignore[arg-type]
        integ = z[..., si] + err * self.dt
        if not lin:
            integ = np.where(self.i_limit > 0, np.clip(integ, -self.i_limit, self.i_limit), integ)
        out = self.kp * err + self.kd * deriv + self.ki * integ + self.kff * desired
        if not lin:
            out = np.where(self.out_limit > 0, np.clip(out, -self.out_limit, self.out_limit), out)
        zn[..., si] = integ
        zn[..., sp] = measured
        return out


def _pid(
    p: CrazyflieParams,
    group: str,
    axes: tuple[str, str, str],
    kinds: tuple[str, str, str, str],
    i_limit: np.ndarray,
    out_limit: np.ndarray,
    rate_hz: float,
    d_filter: tuple[np.ndarray, ...] | None,
    wrap_z: bool = False,
) -> _PID:
    """One PID per axis from the parameters ``group.{axis}{kind}`` (kinds: kp, ki, kd, kff names)."""
    kp, ki, kd, kff = (np.array([p[f"{group}.{a}{k}"] for a in axes]) for k in kinds)
    return _PID(kp, ki, kd, kff, i_limit, out_limit, 1.0 / rate_hz, d_filter, wrap_z)


def _wrap180(a: np.ndarray) -> np.ndarray:
    return np.where(a > 180.0, a - 360.0, np.where(a < -180.0, a + 360.0, a))


def _lowpass(sample_hz: float, cutoffs: list[float], on: bool) -> tuple[np.ndarray, ...] | None:
    """Per-axis ``lpf2p`` coefficients as arrays (b0, b1, b2, a1, a2), or None when the filter is off."""
    if not on:
        return None
    per_axis = [lowpass2_coefficients(sample_hz, c) for c in cutoffs]
    if any(c is None for c in per_axis):
        return None
    return tuple(np.array(v) for v in zip(*per_axis, strict=True))


class CrazyflieCascade(CascadeMaps, PositionYawSetPoint, ControllerBase):
    """The Crazyflie firmware's PID cascade as a controller (single state or a batch).

    Parameters
    ----------
    plant : Quadrotor
        The vehicle it flies (an X quadrotor; its thrust curve converts motor commands).
    equilibrium : Equilibrium
        Hover point: the set-point; the integrators start at the trim that holds it.
    spec : CrazyflieSpec
    """

    input: Literal["thrusts"] = "thrusts"

    def __init__(self, plant: Quadrotor, equilibrium: Equilibrium, spec: CrazyflieSpec, *, path: str = "controller"):
        self.plant, self.spec, self.equilibrium = plant, spec, equilibrium
        self.params: CrazyflieParams = parse_params(spec.params, path=f"{path}.params")
        v = plant.vehicle
        self.mixer = legacy_mixer(v)
        self.command = CommandModel(spec.motor_command, v.command_curve, thrust_max=spec.thrust_max_n)
        self.rate_hz = MAIN_HZ
        self._dt = 1.0 / MAIN_HZ
        self.schedule = Schedule.build(MAIN_HZ, ATTITUDE_HZ, POSITION_HZ)
        self._state_size = _NZ
        self._gyro = lowpass2_coefficients(MAIN_HZ, BUILD["GYRO_LPF_CUTOFF_FREQ"][0])
        self._pids = {mode: self._build_pids(mode) for mode in ("firmware", "single")}
        self._fmin, self._fmax = v.thrust_min, v.thrust_max
        self._init_reference(equilibrium)
        self._cmd_hover, self._trim, self.notes = self._trim_state(equilibrium)
        self._slope = self.command.slope(self._cmd_hover)
        self.reset()

    # -- design ----------------------------------------------------------------------------------

    def _build_pids(self, mode: str) -> dict[str, _PID]:
        """The four PIDs with the firmware's dt (``firmware``), or every loop at the 500 Hz rate (``single``)."""
        p, b = self.params, {k: val[0] for k, val in BUILD.items()}
        pos_hz = POSITION_HZ if mode == "firmware" else ATTITUDE_HZ
        rpy = ("ROLL", "PITCH", "YAW")
        lim = np.full(3, b["DEFAULT_PID_INTEGRATION_LIMIT"])
        vel_out = [1.1 * p["posCtlPid.pLimit"], 1.1 * p["posCtlPid.rLimit"], CMD_MAX // 2 / b["thrustScale"]]
        pos_out = [1.1 * p["posCtlPid.xVelMax"], 1.1 * p["posCtlPid.yVelMax"], 1.1 * max(p["posCtlPid.zVelMax"], 0.5)]
        rate_cuts = [p["pid_rate.omxFiltCut"], p["pid_rate.omyFiltCut"], p["pid_rate.omzFiltCut"]]
        return {
            "rate": _pid(p, "pid_rate", ("roll", "pitch", "yaw"), ("_kp", "_ki", "_kd", "_kff"),
                         np.array([b[f"PID_{a}_RATE_INTEGRATION_LIMIT"] for a in rpy]), np.zeros(3), ATTITUDE_HZ,
                         _lowpass(ATTITUDE_HZ, rate_cuts, p["pid_rate.rateFiltEn"] == 1)),
            "attitude": _pid(p, "pid_attitude", ("roll", "pitch", "yaw"), ("_kp", "_ki", "_kd", "_kff"),
                             np.array([b[f"PID_{a}_INTEGRATION_LIMIT"] for a in rpy]), np.zeros(3), ATTITUDE_HZ,
                             _lowpass(ATTITUDE_HZ, [p["pid_attitude.attFiltCut"]] * 3,
                                      p["pid_attitude.attFiltEn"] == 1), wrap_z=True),
            "velocity": _pid(p, "velCtlPid", ("vx", "vy", "vz"), ("Kp", "Ki", "Kd", "KFF"), lim, np.array(vel_out),
                             pos_hz, _lowpass(pos_hz, [b["PID_VEL_XY_FILT_CUTOFF"]] * 2 + [b["PID_VEL_Z_FILT_CUTOFF"]],
                                              True)),
            "position": _pid(p, "posCtlPid", ("x", "y", "z"), ("Kp", "Ki", "Kd", "Kff"), lim, np.array(pos_out),
                             pos_hz, _lowpass(pos_hz, [b["PID_POS_XY_FILT_CUTOFF"]] * 2 + [b["PID_POS_Z_FILT_CUTOFF"]],
                                              True)),
        }  # fmt: skip

    def _trim_state(self, eq: Equilibrium) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """The hover's motor commands, the registers that hold them, and what the trim needs said."""
        p, pid = self.params, self._pids["firmware"]
        cmd = self.command.command_for(eq.thrusts)
        mix = np.linalg.solve(self.mixer, cmd)  # [T, roll, pitch, yaw] outputs at hover
        trim = np.zeros(_NZ)
        trim[_SLICES["hold_out"]] = mix[1:]
        notes: list[str] = []
        for i, axis in enumerate(("roll", "pitch", "yaw")):
            if abs(mix[1 + i]) < 1e-9:
                continue
            ki, lim = pid["rate"].ki[i], pid["rate"].i_limit[i]
            if ki <= 0 or abs(mix[1 + i] / ki) > lim:
                raise DesignError("crazyflie", f"the hover needs a {axis} output of {mix[1 + i]:.0f}, which the rate "
                                  f"integrator (pid_rate.{axis}_ki {ki:g}, limit {lim:g}) cannot hold")  # fmt: skip
            trim[_SLICES["rint"].start + i] = mix[1 + i] / ki
        base, scale = p["posCtlPid.thrustBase"], BUILD["thrustScale"][0]
        out_vz = (mix[0] - base) / scale
        trim[_SLICES["hold_sp"].start + 2] = mix[0]
        vel, pos = pid["velocity"], pid["position"]
        if vel.ki[2] > 0:
            trim[_SLICES["vint"].start + 2] = out_vz / vel.ki[2]
        elif pos.ki[2] > 0 and vel.kp[2] > 0:
            # The vertical velocity set-point the position integrator holds, so that kp_vz times it is the offset.
            trim[_SLICES["pint"].start + 2] = out_vz / vel.kp[2] / pos.ki[2]
        elif abs(out_vz) > 1e-9:
            raise DesignError(
                "crazyflie",
                f"the hover needs motor command {mix[0]:.0f} but posCtlPid.thrustBase is {base:g} and neither "
                "velCtlPid.vzKi nor posCtlPid.zKi is set to make up the difference",
            )
        if mix[0] < p["posCtlPid.thrustMin"]:
            notes.append(f"the hover command {mix[0]:.0f} is below posCtlPid.thrustMin {p['posCtlPid.thrustMin']:g}: "
                         "the firmware cannot hover this vehicle")  # fmt: skip
        if np.max(cmd) > CMD_MAX:
            raise DesignError("crazyflie", f"the hover needs motor commands {np.round(cmd).tolist()} above 65535")
        return cmd, trim, tuple(notes)

    # -- run-time (CascadeMaps: compute, reset) -------------------------------------------------

    def controller_state(self) -> dict[str, np.ndarray]:
        """The run-time registers by group (copies; empty before the first sample): the Python law's
        (:meth:`compute`); a compiled flight keeps its registers in the simulator."""
        if self._z is None:
            return {}
        return {g: self._z[..., s].copy() for g, s in _SLICES.items()}

    def _initial_registers(self, x: np.ndarray) -> np.ndarray:
        """The registers at the first sample: the trim, ``pidReset``'s previous measurements, the gyro
        filter reset to the first sample (``lpf2pReset``)."""
        z = np.broadcast_to(self._trim, (*x.shape[:-1], _NZ)).copy()
        att, w = _attitude_deg(x), x[..., 9:12] * _DEG
        b0, b1, b2, _, _ = self._gyro  # type: ignore[misc]
        z[..., _SLICES["g1"]] = z[..., _SLICES["g2"]] = w / (b0 + b1 + b2)
        z[..., _SLICES["rprev"]] = w
        z[..., _SLICES["aprev"]] = att
        z[..., _SLICES["vprev"]] = _yaw_frame(x[..., 6:9], att[..., 2] / _DEG)
        z[..., _SLICES["pprev"]] = _yaw_frame(x[..., 0:3], att[..., 2] / _DEG)
        return z

    def compiled_law(self) -> CompiledLaw:
        """The flown law for the simulator's compiled loop (:mod:`quadctl.controllers.compiled_crazyflie`):
        the same stages as the Python step (``_step``) at the firmware's ticks, every loop closed, to round-off."""
        p, cm, n = self.params, self.command, self.plant.n_inputs
        header: dict[str, float] = {"n": n, "period": self.schedule.period, "gyro_on": self._gyro is not None}
        header |= dict(zip(("gb0", "gb1", "gb2", "ga1", "ga2"), self._gyro or (0.0,) * 5, strict=True))
        header |= dict(zip(("ref_x", "ref_y", "ref_z", "ref_yaw"), self._ref, strict=True))
        header |= {"r_limit": p["posCtlPid.rLimit"], "p_limit": p["posCtlPid.pLimit"]}
        header |= {"thrust_base": p["posCtlPid.thrustBase"], "thrust_min": p["posCtlPid.thrustMin"]}
        header |= {"thrust_scale": BUILD["thrustScale"][0], "cmd_max": CMD_MAX, "pwm": cm.kind == "pwm"}
        header |= dict(zip(("c0", "c1", "c2"), cm.curve, strict=True))
        header |= {"cmd_thrust_min": cm.thrust_min, "cmd_thrust_max": cm.thrust_max}
        pids = {name: _pid_data(pid) for name, pid in self._pids["firmware"].items()}
        each = np.ones(n)
        sch = self.schedule
        schedule = (np.array(sch.att_run), np.array(sch.pos_run))
        params = pack(header, pids, self._trim, self.mixer, self._fmin * each, self._fmax * each, schedule)
        return CompiledLaw(LAW_CRAZYFLIE, params)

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
        """One main-loop tick (``phase`` of the 10-tick schedule), or (``phase=None``, linear only) one
        sample of the single-rate model: every loop at 500 Hz, the gyro filter run twice on the sample.

        As :meth:`quadctl.controllers.px4.PX4Cascade._step`: ``lin`` gives the exact linearisation at
        trim (deviations in, thrust deviations out), ``loops`` opens the outer loops, ``inject`` breaks the
        loop at a signal (``acc_sp``: the velocity PIDs' outputs; ``rate_sp``; ``torque``: the rate PIDs'
        outputs) and returns its computed value as the tap.
        """
        zn = z.copy()
        tap: np.ndarray | None = None
        pid = self._pids["single" if phase is None else "firmware"]

        def cut(name: str, value: np.ndarray) -> np.ndarray:
            nonlocal tap
            if inject is None or inject[0] != name:
                return value
            tap = value[..., inject[1]].copy()
            value = value.copy()
            value[..., inject[1]] = 0.0 if w is None else w
            return value

        att = x[..., 3:6] * _DEG if lin else _attitude_deg(x)
        gyro = self._gyro_filter(z, zn, x[..., 9:12] * _DEG, twice=phase is None)
        run_pos = phase is None or self.schedule.pos_run[phase]
        run_att = phase is None or self.schedule.att_run[phase]
        if loops == "all" and run_pos:
            sp = self._position(z, zn, x, att, pid, lin, cut)
        elif loops == "all":
            sp = z[..., _SLICES["hold_sp"]]
        else:  # outer loops open: level, hover thrust
            shape = (*x.shape[:-1], 3)
            sp = np.zeros(shape) if lin else np.broadcast_to(self._trim[_SLICES["hold_sp"]], shape)
        if run_att:
            if loops == "rate":
                rate_sp = np.zeros((*x.shape[:-1], 3))
            else:
                yaw_sp = np.full((*x.shape[:-1], 1), 0.0 if lin else self._ref[3] * _DEG)
                desired = np.concatenate([sp[..., 0:2], yaw_sp], axis=-1)
                rate_sp = pid["attitude"].step(z, zn, ("aint", "aprev", "ad1", "ad2"), desired, att, lin)
            rate_sp = cut("rate_sp", rate_sp)
            out = pid["rate"].step(z, zn, ("rint", "rprev", "rd1", "rd2"), rate_sp, gyro, lin)
            if not lin:
                out = np.clip(out, -32767.0, 32767.0)  # saturateSignedInt16
            out = cut("torque", out)
            zn[..., _SLICES["hold_out"]] = out
        else:
            out = z[..., _SLICES["hold_out"]]
        cmd = np.concatenate([sp[..., 2:3], out], axis=-1) @ self.mixer.T
        if lin:
            return zn, cmd * self._slope, tap
        return zn, np.clip(self.command.thrusts(cmd), self._fmin, self._fmax), tap

    def _gyro_filter(self, z: np.ndarray, zn: np.ndarray, w_deg: np.ndarray, *, twice: bool) -> np.ndarray:
        g1, g2 = _SLICES["g1"], _SLICES["g2"]
        if not twice:
            return lowpass2(self._gyro, w_deg, z, zn, g1, g2)
        mid = zn.copy()
        lowpass2(self._gyro, w_deg, z, mid, g1, g2)
        return lowpass2(self._gyro, w_deg, mid, zn, g1, g2)

    def _position(self, z: np.ndarray, zn: np.ndarray, x: np.ndarray, att: np.ndarray, pid: dict[str, _PID],
                  lin: bool, cut: Any) -> np.ndarray:  # fmt: skip
        """``positionController`` + ``velocityController``: ``[roll_d, pitch_d]`` [deg] and the thrust command."""
        p = self.params
        yaw = np.full(x.shape[:-1], self.equilibrium.yaw) if lin else att[..., 2] / _DEG
        ref = np.zeros(3) if lin else self._ref[0:3]
        pos_sp = _yaw_frame(np.broadcast_to(ref, x[..., 0:3].shape), yaw)
        vel_sp = pid["position"].step(z, zn, ("pint", "pprev", "pd1", "pd2"), pos_sp, _yaw_frame(x[..., 0:3], yaw), lin)
        out = pid["velocity"].step(z, zn, ("vint", "vprev", "vd1", "vd2"), vel_sp, _yaw_frame(x[..., 6:9], yaw), lin)
        out = cut("acc_sp", out)
        # attitude.pitch = -out_vx (nose up) is +out_vx nose down; attitude.roll = -out_vy.
        tilt = np.stack([-out[..., 1], out[..., 0]], axis=-1)
        thrust = out[..., 2:3] * BUILD["thrustScale"][0]
        if not lin:
            lim = np.array([p["posCtlPid.rLimit"], p["posCtlPid.pLimit"]])
            tilt = np.clip(tilt, -lim, lim)
            thrust = np.clip(np.maximum(thrust + p["posCtlPid.thrustBase"], p["posCtlPid.thrustMin"]), 0.0, CMD_MAX)
        sp = np.concatenate([tilt, thrust], axis=-1)
        zn[..., _SLICES["hold_sp"]] = sp
        return sp

    # -- linearisation -------------------------------------------------------------------------

    def break_period(self, loops: Loops) -> int:
        """Main-loop ticks between two runs of the loops ``loops`` closes: the period over which a signal
        broken there is held, so that the loop lifted over it is exactly time-invariant (2 with the
        position loop open, 10 with it closed)."""
        return self.schedule.period if loops == "all" else round(MAIN_HZ / ATTITUDE_HZ)

    def linear_controller(self) -> LinearController:
        """The single-rate model at 500 Hz (see :attr:`analysis_note`): every loop at the rate loop's rate."""
        m = self.linear_maps()
        k = self.live_states()
        names = tuple(_STATE_NAMES[i] for i in k)
        return LinearController(m.Ac[np.ix_(k, k)], m.Bc[k], m.Cc[:, k], m.Dc, 1.0 / ATTITUDE_HZ, "thrusts", names)

    def linear_gain(self) -> np.ndarray:
        """``[-Dc, -Cc]`` of :meth:`linear_controller` (rotor-thrust channel)."""
        return self.linear_controller().gain

    def details(self) -> dict[str, Any]:
        """The parameters as used (firmware names and units), where each came from, the build constants
        and the command conversion, for the report's ``controller`` section."""
        p = self.params
        return {
            "params": dict(p.values),
            "param_sources": p.sources(),
            "params_changed_from_stock": p.changed(),
            "build_constants": {k: {"value": v, "source": s} for k, (v, s) in BUILD.items()},
            "motor_command": self.spec.motor_command,
            "conversion": self.command.describe(float(np.mean(self._cmd_hover))),
        }

    def params_line(self) -> str:
        """One line on the parameters: how many given, how many stock, which differ from stock."""
        p = self.params
        changed = p.changed()
        line = f"Crazyflie parameters: {len(p.values)} used, {len(p.given)} from the {p.origin}, " \
               f"{len(p.values) - len(p.given)} stock (bitcraze/crazyflie-firmware 2a18fc29)"  # fmt: skip
        if changed:
            line += "; changed from stock: " + ", ".join(f"{n} {v:g}" for n, v in changed.items())
        return f"{line}; {self.command.describe(float(np.mean(self._cmd_hover)))}"

    @property
    def analysis_note(self) -> str:
        """What the linear analysis covers."""
        return "; ".join([
            "Crazyflie PID cascade (bitcraze/crazyflie-firmware 2a18fc29): flown as the firmware runs it (1 kHz "
            "ticks, attitude and rate at 500 Hz, position at 100 Hz, gyro low-pass at 1 kHz)",
            "the cascade's own loops are analysed exactly (lifted over the ticks between their runs) and the "
            "verdict's multi-rate check is exact; the modes, the margins at the rotors and at the axes and the "
            "linear steps use every loop at 500 Hz with the gyro filter run twice on each 500 Hz sample (an "
            "approximation: about 1.3 deg less phase at the rate loop's crossover than the firmware)",
            "not modelled: the estimator, int16/uint16 truncation, arming and mode switches",
            *self.notes,
        ])  # fmt: skip


def _pid_data(pid: _PID) -> dict[str, np.ndarray | float]:
    """One PID as :func:`quadctl.controllers.compiled_crazyflie.pack` takes it."""
    data: dict[str, np.ndarray | float] = {k: getattr(pid, k) for k in PID_FIELDS}
    flt = np.zeros((3, 6))
    if pid.d_filter is not None:
        flt[:, 0] = 1.0
        flt[:, 1:] = np.column_stack(pid.d_filter)
    return data | {"dt": pid.dt, "wrap": float(pid.wrap_z), "filter": flt}


def _attitude_deg(x: np.ndarray) -> np.ndarray:
    """The firmware's Euler angles (yaw-pitch-roll) [deg] of quadctl's Z-X-Y state, in quadctl's signs."""
    R = euler_to_rotmat(x[..., 3], x[..., 4], x[..., 5])
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1) * _DEG


def _yaw_frame(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """World (x, y, z) in the yaw-aligned frame, as ``positionController`` rotates position and velocity."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([v[..., 0] * c + v[..., 1] * s, -v[..., 0] * s + v[..., 1] * c, v[..., 2]], axis=-1)
