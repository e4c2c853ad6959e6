"""PX4 parameter files: reading them, the parameters quadctl models, and their PX4 defaults.

A parameter set comes from a QGroundControl parameter file (tab-separated
``vehicle-id component-id NAME VALUE type`` lines, ``#`` comments), a plain
``NAME VALUE`` list, a PX4 ULog flight log (its initial parameters; ``pyulog``,
the ``px4`` extra), or a mapping. Names quadctl does not model are kept aside
and summarised in one line; a missing required gain, a value that is not a
number, or a malformed line or log is a :class:`~quadctl.errors.ConfigError`
naming the parameter or the file.

Older firmware's names are translated as PX4 itself does on import
(``src/lib/parameters/param_translation.cpp``): the velocity gains of before
PX4 v1.11 (thrust per m/s, ``MPC_XY_VEL_P``) times 20 into acceleration units
(``MPC_XY_VEL_P_ACC``), and ``MC_DTERM_CUTOFF`` renamed ``IMU_DGYRO_CUTOFF``;
each translation is kept (:attr:`PX4Params.conversions`) for the report.

Defaults are PX4's own, from its parameter definitions (file named per group
below, paths in PX4-Autopilot). Angles and rates in PX4 parameters are in
degrees, filter cut-offs in Hz, gains as PX4 defines them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quadctl.errors import ConfigError

__all__ = [
    "PX4Params",
    "DEFAULTS",
    "REQUIRED",
    "LEGACY",
    "MULTICOPTER_TYPES",
    "VTOL_TYPES",
    "read_params",
    "parse_params",
    "format_qgc",
    "MAX_ROTORS",
]

#: What to install for ULogs, from PyPI and from a checkout (where "quadctl[px4]" would fetch quadctl from PyPI).
PYULOG_HINT = 'reading a PX4 ULog needs pyulog: pip install "quadctl[px4]" (in a checkout: pip install ".[px4]")'

#: PX4's control allocator supports up to 12 rotors (``NUM_ROTORS_MAX``, ActuatorEffectivenessRotors.hpp).
MAX_ROTORS = 12

_RATE = "src/modules/mc_rate_control/mc_rate_control_params.yaml"
_ATT = "src/modules/mc_att_control/mc_att_control_params.c"
_POS = "src/modules/mc_pos_control/multicopter_*_params.c"
_IMU = "src/modules/sensors/vehicle_angular_velocity/imu_gyro_parameters.c"
_SIH = "src/modules/simulation/simulator_sih/sih_params.c"
_CA = "src/modules/control_allocator/module.yaml"

#: Modelled parameters: name -> (PX4 default, unit / meaning, defining file in PX4-Autopilot).
DEFAULTS: dict[str, tuple[float, str, str]] = {
    # Rate loop: torque = K (P e + I int(e) - D d(omega)/dt) + FF rate_sp (MulticopterRateControl.cpp).
    "MC_ROLLRATE_P": (0.15, "normalised torque per rad/s", _RATE),
    "MC_ROLLRATE_I": (0.2, "normalised torque per rad", _RATE),
    "MC_ROLLRATE_D": (0.003, "normalised torque per rad/s^2", _RATE),
    "MC_ROLLRATE_FF": (0.0, "normalised torque per rad/s", _RATE),
    "MC_ROLLRATE_K": (1.0, "scales P, I, D", _RATE),
    "MC_RR_INT_LIM": (0.3, "normalised torque", _RATE),
    "MC_PITCHRATE_P": (0.15, "normalised torque per rad/s", _RATE),
    "MC_PITCHRATE_I": (0.2, "normalised torque per rad", _RATE),
    "MC_PITCHRATE_D": (0.003, "normalised torque per rad/s^2", _RATE),
    "MC_PITCHRATE_FF": (0.0, "normalised torque per rad/s", _RATE),
    "MC_PITCHRATE_K": (1.0, "scales P, I, D", _RATE),
    "MC_PR_INT_LIM": (0.3, "normalised torque", _RATE),
    "MC_YAWRATE_P": (0.2, "normalised torque per rad/s", _RATE),
    "MC_YAWRATE_I": (0.1, "normalised torque per rad", _RATE),
    "MC_YAWRATE_D": (0.0, "normalised torque per rad/s^2", _RATE),
    "MC_YAWRATE_FF": (0.0, "normalised torque per rad/s", _RATE),
    "MC_YAWRATE_K": (1.0, "scales P, I, D", _RATE),
    "MC_YR_INT_LIM": (0.3, "normalised torque", _RATE),
    "MC_YAW_TQ_CUTOFF": (2.0, "Hz, yaw torque low-pass (0 = off)", _RATE),
    # Attitude loop: rate_sp = P * 2 imag(q^-1 q_d) (AttitudeControl.cpp).
    "MC_ROLL_P": (6.5, "1/s", _ATT),
    "MC_PITCH_P": (6.5, "1/s", _ATT),
    "MC_YAW_P": (2.8, "1/s", _ATT),
    "MC_YAW_WEIGHT": (0.4, "yaw weight of the attitude error, 0..1", _ATT),
    "MC_ROLLRATE_MAX": (220.0, "deg/s", _ATT),
    "MC_PITCHRATE_MAX": (220.0, "deg/s", _ATT),
    "MC_YAWRATE_MAX": (200.0, "deg/s", _ATT),
    # Position and velocity loops (PositionControl.cpp), gains in acceleration units.
    "MPC_XY_P": (0.95, "1/s", _POS),
    "MPC_Z_P": (1.0, "1/s", _POS),
    "MPC_XY_VEL_P_ACC": (1.8, "m/s^2 per m/s", _POS),
    "MPC_XY_VEL_I_ACC": (0.4, "m/s^2 per m", _POS),
    "MPC_XY_VEL_D_ACC": (0.2, "m/s^2 per m/s^2", _POS),
    "MPC_Z_VEL_P_ACC": (4.0, "m/s^2 per m/s", _POS),
    "MPC_Z_VEL_I_ACC": (2.0, "m/s^2 per m", _POS),
    "MPC_Z_VEL_D_ACC": (0.0, "m/s^2 per m/s^2", _POS),
    "MPC_THR_HOVER": (0.5, "normalised collective thrust at hover", _POS),
    "MPC_USE_HTE": (1.0, "hover-thrust estimator on (1) or off (0)", _POS),
    "MPC_THR_MIN": (0.12, "normalised", _POS),
    "MPC_THR_MAX": (1.0, "normalised", _POS),
    "MPC_THR_XY_MARG": (0.3, "normalised horizontal thrust kept when vertical saturates", _POS),
    "MPC_TILTMAX_AIR": (45.0, "deg", _POS),
    "MPC_XY_VEL_MAX": (12.0, "m/s", _POS),
    "MPC_Z_VEL_MAX_UP": (3.0, "m/s", _POS),
    "MPC_Z_VEL_MAX_DN": (1.5, "m/s", _POS),
    "MPC_VELD_LP": (5.0, "Hz, low-pass of the velocity derivative", _POS),
    # Gyro filtering and loop rates.
    "IMU_GYRO_CUTOFF": (40.0, "Hz, 2nd-order low-pass of the rates (0 = off)", _IMU),
    "IMU_DGYRO_CUTOFF": (30.0, "Hz, 2nd-order low-pass of the rate derivative (0 = off)", _IMU),
    "IMU_GYRO_RATEMAX": (400.0, "Hz, rate-loop rate", _IMU),
    "IMU_INTEG_RATE": (
        200.0,
        "Hz, attitude published at this rate (attitude loop)",
        "src/modules/sensors/sensors_params.c",
    ),
    "EKF2_PREDICT_US": (10000.0, "us, estimator period (position loop)", "src/modules/ekf2/params_*.yaml"),
    # Thrust curve: rel_thrust = fac sig^2 + (1 - fac) sig (mixer_module).
    "THR_MDL_FAC": (0.0, "0 = linear, 1 = quadratic", "src/lib/mixer_module/params.c"),
    # Control allocator geometry (per rotor; see rotor_keys()).
    "CA_ROTOR_COUNT": (0.0, "rotors", _CA),
    # Simulation-in-hardware vehicle (used to derive a vehicle when none is given).
    "SIH_MASS": (1.0, "kg", _SIH),
    "SIH_IXX": (0.025, "kg m^2", _SIH),
    "SIH_IYY": (0.025, "kg m^2", _SIH),
    "SIH_IZZ": (0.030, "kg m^2", _SIH),
    "SIH_T_MAX": (5.0, "N per rotor", _SIH),
    "SIH_Q_MAX": (0.1, "N m per rotor", _SIH),
    "SIH_L_ROLL": (0.2, "m", _SIH),
    "SIH_L_PITCH": (0.2, "m", _SIH),
    "SIH_T_TAU": (0.05, "s", _SIH),
    # What the vehicle is (read to say what the analysis does not cover, not part of the law).
    "MAV_TYPE": (2.0, "MAVLink vehicle type (2 quad, 13 hexa, 14 octo, 19-25 VTOL)", "src/modules/mavlink"),
    "MC_AIRMODE": (0.0, "air mode (0 off, 1 roll/pitch, 2 roll/pitch/yaw)", _RATE),
}

#: MAVLink MAV_TYPE values of multicopters that hover on their rotors, and of VTOLs (MAV_TYPE enum, common.xml).
MULTICOPTER_TYPES = {2: "quadrotor", 3: "coaxial", 13: "hexarotor", 14: "octorotor", 15: "tricopter"}
VTOL_TYPES = range(19, 26)

#: Names older firmware used, translated as PX4's param_translation.cpp does: old name -> (new name, factor, when).
LEGACY = {
    **{
        f"MPC_{ax}_VEL_{k}": (f"MPC_{ax}_VEL_{k}_ACC", 20.0, "PX4 v1.11, 2020-04: thrust per m/s to m/s^2 per m/s")
        for ax in ("XY", "Z")
        for k in ("P", "I", "D")
    },
    "MC_DTERM_CUTOFF": ("IMU_DGYRO_CUTOFF", 1.0, "PX4 v1.11, 2020-03: renamed"),
}

#: Per-rotor allocator keys and their defaults (module.yaml): position [m, FRD], thrust and moment coefficients.
_ROTOR_KEYS = {"PX": 0.0, "PY": 0.0, "PZ": 0.0, "CT": 6.5, "KM": 0.05, "AX": 0.0, "AY": 0.0, "AZ": -1.0}
_ROTOR_RE = re.compile(r"^CA_ROTOR(\d+)_(PX|PY|PZ|CT|KM|AX|AY|AZ)$")

#: Gains with no safe default: a tune that leaves one out is not a tune.
REQUIRED = (
    "MC_ROLLRATE_P",
    "MC_PITCHRATE_P",
    "MC_YAWRATE_P",
    "MC_ROLL_P",
    "MC_PITCH_P",
    "MC_YAW_P",
    "MPC_XY_P",
    "MPC_Z_P",
    "MPC_XY_VEL_P_ACC",
    "MPC_Z_VEL_P_ACC",
    "MPC_THR_HOVER",
)


def _known(name: str) -> bool:
    return name in DEFAULTS or _ROTOR_RE.match(name) is not None


def _family(name: str) -> str:
    return name.split("_", 1)[0]


@dataclasses.dataclass(frozen=True)
class PX4Params:
    """A PX4 parameter set as read.

    Attributes
    ----------
    values : dict of str to float
        The modelled parameters that were given (PX4 units).
    unknown : tuple of str
        Names given that quadctl does not model (reported, not used).
    source : str
        Where they came from (a path or ``<mapping>``).
    origin : str
        What kind of source: ``file``, ``log`` (a ULog's initial parameters) or ``mapping``.
    conversions : dict of str to str
        New name -> how it was translated from an older firmware's parameter
        (``MPC_XY_VEL_P 0.09 -> MPC_XY_VEL_P_ACC 1.8 (x20, ...)``).
    changed_in_flight : tuple of str
        A log's parameters changed after the start (``NAME a -> b at t s``); the initial values are used.
    """

    values: dict[str, float]
    unknown: tuple[str, ...]
    source: str
    origin: str = "mapping"
    conversions: Mapping[str, str] = dataclasses.field(default_factory=dict)
    changed_in_flight: tuple[str, ...] = ()

    def get(self, name: str) -> float:
        """The value of ``name``: as given, else PX4's default (a rotor key's default for ``CA_ROTOR{i}_*``)."""
        if name in self.values:
            return self.values[name]
        m = _ROTOR_RE.match(name)
        if m is not None:
            return _ROTOR_KEYS[m.group(2)]
        return DEFAULTS[name][0]

    def given(self, name: str) -> bool:
        return name in self.values

    def where(self, name: str) -> str:
        """The path a message about ``name`` names."""
        return f"controller.params: {name}"

    def used(self) -> dict[str, float]:
        """Every parameter the cascade reads, as used: given, converted, or PX4's default (PX4 names and units).

        The ``CA_ROTOR{i}_*`` keys are listed for the rotors ``CA_ROTOR_COUNT`` declares.
        """
        out = {name: self.get(name) for name in DEFAULTS}
        if self.given("CA_ROTOR_COUNT"):
            for i in range(int(self.get("CA_ROTOR_COUNT"))):
                out.update({f"CA_ROTOR{i}_{k}": self.get(f"CA_ROTOR{i}_{k}") for k in _ROTOR_KEYS})
        return out

    def sources(self) -> dict[str, str]:
        """Where each value of :meth:`used` comes from: ``file``, ``log``, ``mapping``, ``converted from
        OLD`` or ``PX4 default``."""
        out = {}
        for name in self.used():
            if name in self.conversions:
                out[name] = "converted: " + self.conversions[name]
            else:
                out[name] = self.origin if name in self.values else "PX4 default"
        return out

    def unknown_families(self) -> dict[str, int]:
        """How many unmodelled names each family (the part before the first ``_``) has, by family name."""
        families: dict[str, int] = {}
        for name in self.unknown:
            families[_family(name)] = families.get(_family(name), 0) + 1
        return dict(sorted(families.items()))

    def warning(self) -> str | None:
        """One line summarising the names that are not modelled (their count and families), or None."""
        if not self.unknown:
            return None
        if len(self.unknown) <= 8:
            return f"{len(self.unknown)} parameter(s) not modelled by quadctl and ignored: {', '.join(self.unknown)}"
        top = sorted(self.unknown_families().items(), key=lambda kv: (-kv[1], kv[0]))
        shown = ", ".join(f"{f}_* {n}" for f, n in top[:8])
        more = f", +{len(top) - 8} more families" if len(top) > 8 else ""
        return f"{len(self.unknown)} parameter(s) not modelled by quadctl and ignored ({shown}{more})"


# A number as QGroundControl and PX4 write one: no underscores, no 'inf'/'nan' words, no hex.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


def _number(name: str, raw: Any, where: str) -> float:
    if isinstance(raw, bool):
        raise ConfigError(f"{where}: {name}", "must be a number, not a boolean", raw)
    if isinstance(raw, str) and not _NUMBER.fullmatch(raw.strip()):
        raise ConfigError(f"{where}: {name}", "must be a decimal number (like 0.15 or 1e-3)", raw)
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: {name}", "must be a number", raw) from None
    if not math.isfinite(value):
        raise ConfigError(f"{where}: {name}", "must be finite", raw)
    return value


def parse_params(
    data: Mapping[str, Any] | str,
    source: str = "<mapping>",
    *,
    origin: str | None = None,
    changed_in_flight: tuple[str, ...] = (),
) -> PX4Params:
    """Parse a parameter mapping, or the text of a QGC / ``NAME VALUE`` file (``origin``: what kind of
    source it is, default ``file`` for text and ``mapping`` otherwise).

    Raises
    ------
    ConfigError
        For a malformed line, a non-numeric value, a repeated name, or a missing required gain.
    """
    pairs: list[tuple[str, Any, str]] = []
    if isinstance(data, str):
        for lineno, line in enumerate(data.splitlines(), start=1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            fields = text.split("\t") if "\t" in text else text.replace(",", " ").split()
            fields = [f.strip() for f in fields if f.strip()]
            if len(fields) >= 5 and fields[0].isdigit() and fields[1].isdigit():
                name, raw = fields[2], fields[3]  # QGC: vehicle-id component-id NAME VALUE type
            elif len(fields) == 2:
                name, raw = fields
            else:
                raise ConfigError(
                    f"{source}:{lineno}",
                    "expected 'NAME VALUE' or QGroundControl's 'vehicle-id component-id NAME VALUE type'",
                    text,
                )
            pairs.append((name, raw, f"{source}:{lineno}"))
    elif isinstance(data, Mapping):
        pairs = [(str(k), v, source) for k, v in data.items()]
    else:
        raise ConfigError("controller.params", "expected a parameter file path or a NAME: VALUE mapping", data)
    values: dict[str, float] = {}
    unknown: list[str] = []
    conversions: dict[str, str] = {}
    seen: set[str] = set()
    for name, raw, where in pairs:
        if not re.fullmatch(r"[A-Za-z0-9_]{1,16}", name):
            raise ConfigError(where, "a PX4 parameter name is 1 to 16 letters, digits or '_'", name)
        if name in seen:
            raise ConfigError(f"{where}: {name}", "given twice")
        seen.add(name)
        if name in LEGACY:
            new, factor, why = LEGACY[name]
            old = _number(name, raw, where)
            if new in seen and new not in conversions:
                continue  # the current name was given too: it wins, as PX4 would keep it
            values[new] = old * factor
            times = "" if factor == 1 else f" (x{factor:g})"
            conversions[new] = f"{name} {old:g} -> {new} {old * factor:g}{times}, {why}"
            continue
        if not _known(name):
            unknown.append(name)
            continue
        conversions.pop(name, None)  # the current name after its legacy one: the current name wins
        values[name] = _number(name, raw, where)
    count = values.get("CA_ROTOR_COUNT")
    if count is not None and count == int(count):
        # Rotor keys past CA_ROTOR_COUNT are PX4's unused slots (a log holds all 12): not modelled.
        spare = [k for k in values if (m := _ROTOR_RE.match(k)) is not None and int(m.group(1)) >= count]
        unknown += spare
        for k in spare:
            del values[k]
    kind = origin or ("file" if isinstance(data, str) else "mapping")
    out = PX4Params(values, tuple(unknown), source, kind, conversions, changed_in_flight)
    for name in REQUIRED:
        if name not in values:
            raise ConfigError(
                out.where(name), f"required gain missing ({DEFAULTS[name][1]}; PX4 default {DEFAULTS[name][0]:g})"
            )
    return out


#: Largest parameter file read [bytes] (a ULog, read for its parameters only, has no limit).
MAX_PARAMS_BYTES = 4 << 20


def _is_ulog(path: Path) -> bool:
    with path.open("rb") as f:
        return f.read(len(_ULOG_MAGIC)) == _ULOG_MAGIC


# The first bytes of every ULog file ("ULog" and the format's magic), ulog_file_format in PX4's docs.
_ULOG_MAGIC = b"ULog\x01\x12\x35"


def _repeated_initial(path: Path) -> list[str]:
    """Names that the ULog's definitions section sets more than once (``P`` messages before the first
    subscription, ``A``: the initial parameters; later ``P`` messages are changes in flight).

    ULog layout (PX4's ulog_file_format): a 16-byte header, then messages of ``uint16 size, uint8 type``
    and ``size`` bytes; a parameter's body is ``uint8 key length``, the key ``"<type> <name>"``, the value.
    """
    data = path.read_bytes()
    off, seen, repeated = 16, set(), []
    while off + 3 <= len(data):
        size, kind = int.from_bytes(data[off : off + 2], "little"), data[off + 2]
        body = data[off + 3 : off + 3 + size]
        off += 3 + size
        if kind == ord("A") or len(body) < size:
            break
        if kind == ord("P") and body:
            key = body[1 : 1 + body[0]].decode("ascii", "replace")
            name = key.split(" ", 1)[-1]
            if name in seen and name not in repeated:
                repeated.append(name)
            seen.add(name)
    return repeated


def _read_ulog(path: Path) -> PX4Params:
    """The initial parameters of a ULog (and the ones changed in flight, listed)."""
    try:
        from pyulog import ULog
    except ImportError:
        raise ConfigError(str(path), PYULOG_HINT) from None
    try:
        log = ULog(str(path), [], False)  # no data messages: the header, definitions and parameters only
    except Exception as exc:  # pyulog raises bare exceptions of many kinds on a corrupt file
        why = " ".join(str(exc).split())[:160]
        raise ConfigError(str(path), f"not a readable ULog ({type(exc).__name__}: {why})") from None
    repeated = _repeated_initial(path)
    if repeated:
        # pyulog keeps the last of each; a parameter file refuses a repeat, and so does a log.
        shown = ", ".join(repeated[:8]) + (f", +{len(repeated) - 8} more" if len(repeated) > 8 else "")
        raise ConfigError(str(path), f"the log's initial parameters repeat {shown}: which value was flown is unknown")
    params = dict(log.initial_parameters)
    if not params:
        raise ConfigError(str(path), "the log holds no parameters (truncated, or logged without them)")
    return parse_params(params, str(path), origin="log", changed_in_flight=_changes(params, log))


def _changes(initial: Mapping[str, Any], log: Any) -> tuple[str, ...]:
    """The changes in flight of the parameters quadctl reads, in time order: a value that a logged
    change sets to what it already was is no change (PX4 logs a parameter again on every save), and a
    change logged twice is said once."""
    t0 = log.start_timestamp
    value_now = dict(initial)
    out: list[str] = []
    for t, name, value in sorted(log.changed_parameters, key=lambda c: c[0]):
        if not (_known(name) or name in LEGACY) or value_now.get(name) == value:
            continue
        line = f"{name} {value_now.get(name, float('nan')):g} -> {value:g} at {(t - t0) * 1e-6:.1f} s"
        value_now[name] = value
        if line not in out:
            out.append(line)
    return tuple(out)


def read_params(source: str | Path | Mapping[str, Any], base_dir: Path | None = None) -> PX4Params:
    """A parameter set from a file path (relative to ``base_dir``: a parameter file or a ULog) or a mapping."""
    if isinstance(source, Mapping):
        return parse_params(source, "controller.params")
    path = Path(source)
    if not path.is_absolute() and base_dir is not None:
        path = Path(os.path.normpath(base_dir / path))
    try:
        if _is_ulog(path):
            return _read_ulog(path)
        size = path.stat().st_size
        if size > MAX_PARAMS_BYTES:
            raise ConfigError(
                str(path),
                f"{size} bytes: larger than the {MAX_PARAMS_BYTES // 2**20} MiB a parameter file may be (PX4's ~1500 "
                "parameters fill about 60 KB)",
            )
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError("controller.params", f"cannot read the parameter file ({exc.strerror})", str(path)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            str(path),
            f"not a text parameter file: byte 0x{raw[exc.start]:02x} at offset {exc.start} is not UTF-8 "
            "(QGroundControl writes UTF-8 text)",
        ) from None
    return parse_params(text, str(path))


def _fmt(value: float) -> str:
    return f"{value:.9g}"


def format_qgc(values: Mapping[str, float], *, header: str = "", vehicle_id: int = 1, component_id: int = 1) -> str:
    """A QGroundControl parameter file (type 9 = float, 6 = int32 for counts)."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    lines.append("# Vehicle-Id Component-Id Name Value Type")
    for name, value in values.items():
        kind = 6 if name == "CA_ROTOR_COUNT" else 9
        text = str(int(value)) if kind == 6 else _fmt(value)
        lines.append(f"{vehicle_id}\t{component_id}\t{name}\t{text}\t{kind}")
    return "\n".join(lines) + "\n"
