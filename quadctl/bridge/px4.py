"""PX4 both ways: a study's cascade as the PX4 parameters that reproduce it, and a PX4 tune as a study.

Export maps quadctl's split cascade (``w_des = kp_att e_att``, ``u2 = I (rate_p e_w + rate_i int e_w)``,
position ``a = kp e - kd v``) onto PX4's (see :mod:`quadctl.controllers.px4`) exactly at the
linear level:

* ``MPC_XY_P = kp / kd`` and ``MPC_XY_VEL_P_ACC = kd`` (PX4 forms ``kd (kp/kd e - v)``); the same for z;
* ``MC_ROLL_P = kp_att``; ``MC_ROLLRATE_P = I_xx rate_p / G_roll`` with ``G`` the physical torque per
  unit of PX4's normalised torque through the allocator and the thrust curve (``THR_MDL_FAC = 1``);
* ``MPC_THR_HOVER = m g / G_thrust`` so that PX4's ``T = T_hover (1 + a_z / g)`` is ``m (g + a_z)``;
* every filter, D-term and feed-forward off, the loop rates equal to the design's rate.

What PX4's structure cannot hold (different x and y gains, an integral on the position error,
gyroscopic compensation, an acceleration limit) is said, and the nearest PX4 values written. A
full-state law (LQR, LQI, MPC) is first reduced to the nearest split cascade: the gains of its four
decoupled hover chains (x-theta, y-phi, z, psi), cross-chain gains dropped, with both designs'
margins reported side by side.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from quadctl.analysis.stability import StabilityReport
from quadctl.controllers.pd_cascade import PDCascade
from quadctl.controllers.px4 import PX4Cascade, allocation_matrix, thrust_curve_at, vehicle_allocator
from quadctl.controllers.px4.airframe import vehicle_from_params
from quadctl.controllers.px4.params import DEFAULTS, PX4Params, format_qgc, read_params
from quadctl.controllers.spec import PDCascadeSpec
from quadctl.errors import ConfigError
from quadctl.study import Study, load_study
from quadctl.vehicle import Vehicle, load_vehicle, preset_names

__all__ = [
    "PX4Export",
    "export_px4",
    "nearest_cascade",
    "cascade_params",
    "import_study",
    "vehicle_from_params",
    "CASCADE_GATE",
    "CASCADE_GATE_SOURCE",
]

#: The gate ``px4 import`` puts on every loop of the cascade: the stability margins of MIL-F-9490D
#: (flight control systems, 3.1.3.6.1, table III: 6 dB gain and 45 degrees phase margin for loop modes
#: below the first structural mode), a flight-control standard's own numbers rather than quadctl's.
CASCADE_GATE = {"min_phase_margin_deg": 45.0, "min_gain_margin_db": 6.0}
CASCADE_GATE_SOURCE = "MIL-F-9490D 3.1.3.6.1 (6 dB gain margin, 45 deg phase margin)"

#: PX4's largest allowed tilt limit (MPC_TILTMAX_AIR) [deg].
_TILT_MAX_DEG = 89.0


@dataclasses.dataclass(frozen=True)
class PX4Export:
    """A study exported as PX4 parameters.

    Attributes
    ----------
    params : dict of str to float
        In the order written.
    exact : bool
        Whether PX4's cascade reproduces the study's linear loop exactly.
    notes : tuple of str
        What could not be carried over, and what was chosen instead.
    cascade : dict or None
        The nearest split cascade (``controller:`` mapping) when the study was not a cascade.
    original, nearest : StabilityReport or None
        The study's report and the nearest cascade's, for the side-by-side margins.
    px4 : StabilityReport or None
        When PX4's loop is not the study's: the exported parameters flown as a PX4 tune on the study's
        vehicle, steps and requirements.
    """

    params: dict[str, float]
    exact: bool
    notes: tuple[str, ...]
    cascade: dict[str, Any] | None = None
    original: StabilityReport | None = None
    nearest: StabilityReport | None = None
    px4: StabilityReport | None = None

    def differences(self) -> list[str]:
        """What changes from the study to the exported PX4 tune, measured: margins and each step's metrics."""
        a, b = self.original, self.px4
        if a is None or b is None:
            return []

        def worst_pm(r: StabilityReport) -> str:
            pms = [m.phase_margin_deg for m in r.margins if m.phase_margin_deg is not None]
            return f"{min(pms):.3g} deg" if pms else "none"

        def metric(r: StabilityReport, i: int, key: str, unit: str) -> str:
            f = r.steps[i].nonlinear if i < len(r.steps) else None
            v = None if f is None else getattr(f.metrics, key)
            return "not settled" if v is None else f"{v:.3g}{unit}"

        head = f"verdict {a.verdict} -> {b.verdict}, decay rate {a.decay_rate_1_s:.4g} -> {b.decay_rate_1_s:.4g} 1/s"
        if a.design.linear.input == b.design.linear.input:
            head += f"; worst plant-input PM {worst_pm(a)} -> {worst_pm(b)}"
        else:  # per-wrench-channel against per-rotor margins would compare different break points
            head += f" (margins at other plant inputs: {a.design.linear.input} vs {b.design.linear.input})"
        out = [head]
        for i, st in enumerate(a.steps):
            out.append(
                f"{st.step.axis} step: settling {metric(a, i, 'settling_time', ' s')} -> "
                f"{metric(b, i, 'settling_time', ' s')}, overshoot {metric(a, i, 'overshoot', ' %')} -> "
                f"{metric(b, i, 'overshoot', ' %')}"
            )
        return out

    def text(self, study_name: str, version: str) -> str:
        """The QGroundControl parameter file."""
        head = [
            f"PX4 parameters exported by quadctl {version} from study '{study_name}'.",
            "They reproduce the study's linear (hover) loop exactly."
            if self.exact
            else "They do NOT reproduce the study's linear loop exactly; see the notes.",
            *(f"note: {n}" for n in self.notes),
            *(f"study -> this tune, flown in quadctl: {d}" for d in self.differences()),
        ]
        return format_qgc(self.params, header="\n".join(head))


def _allocator_gain(vehicle: Vehicle, thrusts: np.ndarray) -> np.ndarray:
    """Physical wrench ``[u1, Mx, My, Mz]`` per unit of PX4's normalised ``[collective thrust, roll, pitch, yaw
    torque (FLU)]``, 4 x 4 (diagonal for a symmetric vehicle)."""
    pos, ct, km = vehicle_allocator(vehicle)
    mix = allocation_matrix(pos, ct, km)
    _, slope = thrust_curve_at(vehicle, thrusts, 1.0)
    flip = np.zeros((6, 4))
    flip[5, 0], flip[0, 1], flip[1, 2], flip[2, 3] = -1.0, 1.0, -1.0, -1.0  # to PX4's FRD [torque, thrust]
    return vehicle.mixer @ np.diag(slope) @ mix @ flip


#: What a quadctl design does not choose and PX4 needs: filters, limits, the yaw weight. Exported from
#: the base tune (``--base``) or at PX4's defaults; ``filters="off"`` switches the filters off instead.
KEPT = (
    "IMU_GYRO_CUTOFF",
    "IMU_DGYRO_CUTOFF",
    "MC_YAW_TQ_CUTOFF",
    "MPC_VELD_LP",
    "MC_ROLLRATE_MAX",
    "MC_PITCHRATE_MAX",
    "MC_YAWRATE_MAX",
    "MC_RR_INT_LIM",
    "MC_PR_INT_LIM",
    "MC_YR_INT_LIM",
    "MC_YAW_WEIGHT",
)
_FILTERS = ("IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF", "MC_YAW_TQ_CUTOFF", "MPC_VELD_LP")


def cascade_params(
    spec: PDCascadeSpec,
    vehicle: Vehicle,
    thrusts: np.ndarray,
    *,
    base: PX4Params | None = None,
    filters: str = "keep",
) -> tuple[dict[str, float], list[str], list[str]]:
    """PX4 parameters of a PD cascade on ``vehicle`` (hover ``thrusts`` [N]).

    The design's gains map exactly; what it does not choose (:data:`KEPT`: filters, rate and integrator
    limits, the yaw weight) is taken from ``base`` (a PX4 tune) or PX4's defaults. ``filters="off"``
    writes the filters off, so PX4's linear loop is the study's exactly (a loop for simulation: a real
    gyro needs its filters).

    Returns ``(params, inexact, notes)``: what makes PX4's linear loop differ from the study's, and
    what differs only away from hover (limits, nonlinear compensations).
    """
    notes: list[str] = []
    inexact: list[str] = []
    if spec.position is None or spec.attitude is None:
        raise ConfigError("controller.design", "export the built cascade's spec (its placed gains), not the design")
    kp, kd = spec.position.pd()
    ki = np.asarray(spec.position.ki, dtype=float)
    if np.any(kd <= 0):
        raise ConfigError("controller.position.kd", "PX4's velocity loop needs kd > 0 on every axis", kd.tolist())
    # A Riccati solution of a symmetric vehicle agrees on x and y only to round-off (1.2e-12 seen with
    # scipy 1.17): 1e-9 tells that from a real difference.
    if not (math.isclose(kp[0], kp[1], rel_tol=1e-9) and math.isclose(kd[0], kd[1], rel_tol=1e-9)):
        inexact.append(f"PX4 has one x/y gain: x ({kp[0]:g}, {kd[0]:g}) and y ({kp[1]:g}, {kd[1]:g}) averaged")
    kp_xy, kd_xy, ki_xy = float(np.mean(kp[:2])), float(np.mean(kd[:2])), float(np.mean(ki[:2]))

    def vel_gains(kp_: float, kd_: float, ki_: float, axis: str) -> tuple[float, float, float]:
        # PX4: a = Pv (Pp e - v) + Iv int(Pp e - v) = (Pv Pp + Iv) e - Pv v + Iv Pp int(e) (+ a constant).
        if ki_ <= 0:
            return kp_ / kd_, kd_, 0.0
        disc = kp_ * kp_ - 4 * kd_ * ki_
        if disc < 0:
            inexact.append(f"{axis}: ki {ki_:g} has no PX4 velocity-integrator equivalent (kp^2 < 4 kd ki); dropped")
            return kp_ / kd_, kd_, 0.0
        pp = (kp_ + math.sqrt(disc)) / (2 * kd_)
        inexact.append(
            f"{axis}: the position-error integral is carried as PX4's velocity-error integral: the same closed-loop "
            "poles in continuous time, but the integrator integrates another signal (a step's zeros differ) and "
            "the sampled integrators differ at O(dt); the step metrics of both are compared below"
        )
        return pp, kd_, kp_ - kd_ * pp

    xy_p, xy_vp, xy_vi = vel_gains(kp_xy, kd_xy, ki_xy, "x/y")
    z_p, z_vp, z_vi = vel_gains(float(kp[2]), float(kd[2]), float(ki[2]), "z")
    att = spec.attitude
    kp_att, kd_att = att.pd()
    if att.mode == "split":
        att_p = np.asarray(att.kp, dtype=float)
        rate_p = np.asarray(att.rate_p, dtype=float)
        rate_i = np.asarray(att.rate_i, dtype=float)
        rate_d = np.asarray(att.rate_d, dtype=float)
        if np.any(rate_d > 0):
            inexact.append(
                "PX4 takes its rate D from the gyro's derivative low-passed by IMU_DGYRO_CUTOFF; the study "
                "differentiates the low-passed gyro"
            )
    else:
        if np.any(kd_att <= 0):
            raise ConfigError("controller.attitude.kd", "PX4's rate loop needs kd > 0 on every axis", kd_att.tolist())
        att_p, rate_p, rate_i = kp_att / kd_att, kd_att, np.zeros(3)
        rate_d = np.zeros(3)
    G = _allocator_gain(vehicle, thrusts)
    off = G - np.diag(np.diag(G))
    if np.max(np.abs(off)) > 1e-9 * np.max(np.abs(G)):
        inexact.append("the allocator couples the axes on this vehicle: per-axis rate gains are approximate")
    inertia = vehicle.inertia
    if np.max(np.abs(inertia - np.diag(np.diag(inertia)))) > 0:
        inexact.append("the inertia has products of inertia: u2 = I alpha couples the axes; diagonal used")
    I_d = np.diag(inertia)
    hover = vehicle.mass * vehicle.gravity / G[0, 0]
    if not 0 < hover < 1:
        raise ConfigError("vehicle", f"the vehicle hovers outside PX4's thrust range (MPC_THR_HOVER {hover:.3g})")
    if spec.gyroscopic_compensation:
        notes.append("gyroscopic_compensation has no PX4 equivalent (hover-linear loop unchanged)")
    if not spec.tilt_compensation:
        notes.append(
            "PX4 always divides the collective thrust by the tilt cosine (tilt_compensation; linear loop unchanged)"
        )
    if spec.max_acceleration is not None:
        notes.append("max_acceleration has no PX4 equivalent; PX4 limits the velocity set-point instead")
    if spec.rate_hz is None:
        rate = 400.0
        inexact.append("continuous-time design: exported at PX4's 400 Hz rate loop (PX4 runs sampled)")
    else:
        rate = float(spec.rate_hz)
    rpy = ("ROLL", "PITCH", "YAW")
    p: dict[str, float] = {}
    for i, ax in enumerate(rpy):
        p[f"MC_{ax}RATE_P"] = float(I_d[i] * rate_p[i] / G[1 + i, 1 + i])
        p[f"MC_{ax}RATE_I"] = float(I_d[i] * rate_i[i] / G[1 + i, 1 + i])
        p[f"MC_{ax}RATE_D"] = float(I_d[i] * rate_d[i] / G[1 + i, 1 + i])
        p[f"MC_{ax}RATE_FF"] = 0.0
        p[f"MC_{ax}RATE_K"] = 1.0
    kept = {name: (base.get(name) if base is not None else DEFAULTS[name][0]) for name in KEPT}
    if filters == "off":
        kept.update({name: 0.0 for name in _FILTERS})
    if spec.gyro_cutoff_hz is not None:  # the study's own gyro filter is PX4's LowPassFilter2p
        kept["IMU_GYRO_CUTOFF"] = float(spec.gyro_cutoff_hz)
    p.update({name: kept[name] for name in ("MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM", "MC_YAW_TQ_CUTOFF")})
    p.update({"MC_ROLL_P": float(att_p[0]), "MC_PITCH_P": float(att_p[1]), "MC_YAW_P": float(att_p[2])})
    p["MC_YAW_WEIGHT"] = kept["MC_YAW_WEIGHT"]
    p.update({f"MC_{ax}RATE_MAX": kept[f"MC_{ax}RATE_MAX"] for ax in rpy})
    p.update({"MPC_XY_P": xy_p, "MPC_Z_P": z_p, "MPC_XY_VEL_P_ACC": xy_vp, "MPC_XY_VEL_I_ACC": xy_vi})
    p.update({"MPC_XY_VEL_D_ACC": 0.0, "MPC_Z_VEL_P_ACC": z_vp, "MPC_Z_VEL_I_ACC": z_vi, "MPC_Z_VEL_D_ACC": 0.0})
    p["MPC_THR_HOVER"] = float(hover)
    tilt = base.get("MPC_TILTMAX_AIR") if base is not None else DEFAULTS["MPC_TILTMAX_AIR"][0]
    p["MPC_TILTMAX_AIR"] = tilt if spec.max_tilt_deg is None else min(float(spec.max_tilt_deg), _TILT_MAX_DEG)
    p.update({"IMU_GYRO_CUTOFF": kept["IMU_GYRO_CUTOFF"], "IMU_DGYRO_CUTOFF": kept["IMU_DGYRO_CUTOFF"]})
    p["MPC_VELD_LP"] = kept["MPC_VELD_LP"]
    p.update({"IMU_GYRO_RATEMAX": rate, "IMU_INTEG_RATE": rate, "EKF2_PREDICT_US": 1e6 / rate})
    p["THR_MDL_FAC"] = 1.0
    pos, ct, km = vehicle_allocator(vehicle)
    p["CA_ROTOR_COUNT"] = float(vehicle.n_rotors)
    for i in range(vehicle.n_rotors):
        p[f"CA_ROTOR{i}_PX"], p[f"CA_ROTOR{i}_PY"], p[f"CA_ROTOR{i}_PZ"] = (float(c) for c in pos[i])
        p[f"CA_ROTOR{i}_CT"], p[f"CA_ROTOR{i}_KM"] = float(ct[i]), float(km[i])
    origin = f"from the base tune {base.source}" if base is not None else "at PX4's defaults"
    own = ("IMU_GYRO_CUTOFF",) if spec.gyro_cutoff_hz is not None else ()  # the study's, not a difference
    on = [
        f"{n} {kept[n]:g} Hz"
        for n in ("IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF", "MC_YAW_TQ_CUTOFF")
        if kept[n] > 0 and n not in own
    ]
    if on:
        inexact.append(
            f"filters kept {origin} ({', '.join(on)}): the study has none, so PX4's loop differs from it (the "
            "exported tune's own figures are compared below); --filters off writes them off for an exact loop"
        )
    else:
        notes.append(
            "the gyro, D-term and yaw-torque filters are OFF (IMU_GYRO_CUTOFF 0, IMU_DGYRO_CUTOFF 0, "
            "MC_YAW_TQ_CUTOFF 0): the exact loop, for simulation; a real gyro needs them"
        )
    rate_max = "/".join(f"{kept['MC_' + ax + 'RATE_MAX']:g}" for ax in rpy)
    int_lim = "/".join(f"{kept[n]:g}" for n in ("MC_RR_INT_LIM", "MC_PR_INT_LIM", "MC_YR_INT_LIM"))
    notes.append(
        f"not part of the linear loop, kept {origin}: rate limits {rate_max} deg/s, integrator limits "
        f"{int_lim}, MC_YAW_WEIGHT "
        f"{kept['MC_YAW_WEIGHT']:g}, tilt limit {p['MPC_TILTMAX_AIR']:g} deg; the ESC is taken as linear in rotor "
        "speed (THR_MDL_FAC 1)"
    )
    if base is not None:
        changed = [
            f"{n} {base.get(n):g} -> {v:g}"
            for n, v in p.items()
            if n in base.values and not math.isclose(base.get(n), v, rel_tol=1e-9, abs_tol=1e-12)
        ]
        notes.append(f"changed from the base tune: {', '.join(changed) if changed else 'nothing'}")
    return p, inexact, notes


def nearest_cascade(study: Study) -> tuple[dict[str, Any], list[str], bool]:
    """The split cascade nearest to a full-state law: its hover chains' gains; and whether it is the law.

    A hover LQR with diagonal weights at yaw 0 is block-diagonal over the four chains, so its nearest
    cascade is the same law (cross-chain gains at round-off).

    Raises
    ------
    ConfigError
        When the law is not at yaw 0 or a chain gain has the wrong sign for a cascade.
    """
    s = study.setup
    if abs(s.equilibrium.yaw) > 1e-12:
        raise ConfigError(
            "hover.yaw_deg", "the nearest cascade is read from the hover chains at yaw 0", s.equilibrium.yaw
        )
    K = s.design.gain[:, :12]
    if s.design.linear.input == "thrusts":
        K = s.vehicle.mixer @ K
    m, g = s.vehicle.mass, s.vehicle.gravity
    inertia = np.diag(s.vehicle.inertia)
    X, Y, Z, PHI, THETA, PSI, VX, VY, VZ, P, Q, R = range(12)
    chains = {
        "z": (K[0, Z] / m, K[0, VZ] / m),
        "pitch": (K[2, THETA] / K[2, Q], K[2, Q] / inertia[1]),
        "roll": (K[1, PHI] / K[1, P], K[1, P] / inertia[0]),
        "yaw": (K[3, PSI] / K[3, R], K[3, R] / inertia[2]),
        "x": (g * K[2, X] / K[2, THETA], g * K[2, VX] / K[2, THETA]),
        "y": (-g * K[1, Y] / K[1, PHI], -g * K[1, VY] / K[1, PHI]),
    }
    for name, (a, b) in chains.items():
        if not (a > 0 and b > 0):
            raise ConfigError("controller", f"the {name} chain's gains ({a:.3g}, {b:.3g}) do not form a cascade")
    keep = np.zeros_like(K, dtype=bool)
    keep[0, [Z, VZ]] = True
    keep[1, [Y, PHI, VY, P]] = True
    keep[2, [X, THETA, VX, Q]] = True
    keep[3, [PSI, R]] = True
    dropped = float(np.max(np.abs(K[~keep]) / np.max(np.abs(K), axis=1, keepdims=True).repeat(12, 1)[~keep]))
    spec: dict[str, Any] = {
        "type": "pd_cascade",
        **({} if s.design.linear.dt is None else {"rate_hz": 1.0 / s.design.linear.dt}),
        "position": {
            "kp": [chains["x"][0], chains["y"][0], chains["z"][0]],
            "kd": [chains["x"][1], chains["y"][1], chains["z"][1]],
        },
        "attitude": {
            "mode": "split",
            "kp": [chains["roll"][0], chains["pitch"][0], chains["yaw"][0]],
            "rate_p": [chains["roll"][1], chains["pitch"][1], chains["yaw"][1]],
        },
        "tilt_compensation": True,
    }
    same = dropped < 1e-9 and s.design.linear.n_states == 0
    notes = [
        f"a {s.design.kind} full-state gain is not a cascade in general: exported the nearest split cascade, from "
        f"the gains of its hover chains (largest cross-chain gain dropped: {dropped:.2g} of its row's largest"
        + ("; this one is block-diagonal, so the cascade is the same law)" if same else ")")
    ]
    if s.design.linear.n_states:
        names = ", ".join(s.design.linear.state_names)
        notes.append(f"the {s.design.kind}'s own states ({names}) are not carried over")
    return spec, notes, same


def export_px4(study: Study, *, base: PX4Params | None = None, filters: str = "keep") -> PX4Export:
    """The study's controller as PX4 parameters (a cascade directly; any other law through its nearest cascade).

    ``base``: a PX4 tune whose filters and limits are kept (else PX4's defaults); ``filters="off"``
    writes the filters off (the exact loop). When PX4's loop is not the study's, the exported tune is
    flown in quadctl as a PX4 study on the same vehicle, steps and requirements (:attr:`PX4Export.px4`),
    so what changes is measured, not guessed.
    """
    if filters not in ("keep", "off"):
        raise ConfigError("--filters", "must be keep or off", filters)
    s = study.setup
    law = s.design.controller
    if isinstance(law, PX4Cascade):
        # Already a PX4 tune (a file, or an inline mapping a `quadctl tune` run has changed): write it out.
        return PX4Export(dict(law.params.values), True, (f"the study's own PX4 parameters ({law.params.source})",))
    if isinstance(law, PDCascade):  # its spec with the gains (a design's placed ones)
        params, inexact, notes = cascade_params(law.spec, s.vehicle, s.equilibrium.thrusts, base=base, filters=filters)
        ex = PX4Export(params, not inexact, tuple(inexact + notes))
    else:
        cascade, notes, same = nearest_cascade(study)
        near = load_study({**study.data, "controller": cascade})
        near.path = study.path
        params, inexact, more = cascade_params(
            PDCascadeSpec.model_validate(cascade), s.vehicle, s.equilibrium.thrusts, base=base, filters=filters
        )
        ex = PX4Export(
            params, same and not inexact, tuple(notes + inexact + more), cascade, study.report(), near.report()
        )
    if ex.exact:
        return ex
    flown = load_study({**study.data, "controller": {"type": "px4", "params": dict(params)}})
    flown.path = study.path
    original = ex.original if ex.original is not None else study.report()
    return dataclasses.replace(ex, original=original, px4=flown.report())


def import_study(
    params_path: str, vehicle: str | None = None, *, rate_hz: float | None = None, out: str | None = None
) -> tuple[dict[str, Any], PX4Params]:
    """A study (plain data) that analyses the PX4 tune in ``params_path`` on ``vehicle``.

    The parameter path in the study is relative to ``out``'s folder when ``out`` is given. The study is
    validated and resolved before it is returned, so a bad tune fails here, naming the parameter.
    """
    p = read_params(params_path)
    if vehicle is None:
        veh: Any = vehicle_from_params(p, "give --vehicle")
    elif vehicle in preset_names():
        veh = vehicle
    else:
        veh = str(Path(vehicle).resolve())
        load_vehicle(veh)
    base = Path(out).resolve().parent if out else None
    ppath = str(Path(params_path).resolve())
    if base is not None:
        ppath = os.path.relpath(ppath, base)
        if not isinstance(veh, dict) and veh not in preset_names():
            veh = os.path.relpath(veh, base)
    data: dict[str, Any] = {
        "name": Path(params_path).stem,
        "description": f"PX4 tune {Path(params_path).name}, imported by quadctl px4 import",
        "vehicle": veh,
        "controller": {"type": "px4", "params": ppath, **({} if rate_hz is None else {"rate_hz": rate_hz})},
        "simulation": {"duration": 8.0},  # the physics rate is chosen for the rate loop (quadctl.study)
        "steps": [{"axis": "x", "size": 1.0}, {"axis": "z", "size": 1.0}, {"axis": "yaw", "size_deg": 30.0}],
        "requirements": {"cascade": {loop: dict(CASCADE_GATE) for loop in ("rate", "attitude", "velocity")}},
    }
    st = load_study(dict(data))
    st.path = None if base is None else base / "study.yaml"
    _ = st.setup  # design now: a bad tune fails here
    return data, p
