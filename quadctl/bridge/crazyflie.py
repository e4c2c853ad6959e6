"""The Crazyflie both ways: a firmware parameter list as a study, and a study's PID cascade as parameters.

A parameter list is what cfclient or a cflib script saves: ``group.name value`` lines (``#`` comments,
blank lines; ``group.name = value`` and ``group.name: value`` are read too), or a JSON or YAML mapping
of the same names, flat (``{"pid_rate.roll_kp": 250}``) or by group (``{"pid_rate": {"roll_kp": 250}}``).
Names of the groups the PID controller reads (:data:`~quadctl.controllers.crazyflie.params.GROUP_SOURCES`)
must be ones quadctl models; names of other groups (a full dump holds the estimator's, the LEDs', ...)
are set aside and counted, and ``stabilizer.controller`` is checked to be the PID controller.
"""

from __future__ import annotations

import difflib
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quadctl.controllers.crazyflie import DEFAULTS, CrazyflieCascade, parse_params
from quadctl.controllers.crazyflie.params import GROUP_SOURCES, CrazyflieParams
from quadctl.errors import ConfigError
from quadctl.study import Study, load_study
from quadctl.vehicle import load_vehicle, preset_names

__all__ = ["export_crazyflie", "import_study", "read_param_list", "WORKBENCH_GATE"]

#: The gate ``crazyflie import`` puts on the study and on every loop of the cascade (quadctl's own
#: margins: PM 45 deg, GM 6 dB, delay margin 10 ms).
WORKBENCH_GATE = {"min_phase_margin_deg": 45.0, "min_gain_margin_db": 6.0, "min_delay_margin_s": 0.01}

#: ``stabilizer.controller`` values (src/modules/interface/controller/controller.h, ControllerType).
_CONTROLLERS = {0: "auto (PID)", 1: "PID", 2: "Mellinger", 3: "INDI", 4: "Brescianini", 5: "Lee"}


def _flatten(data: Any, where: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        kind = type(data).__name__
        raise ConfigError(where, "must be a mapping of group.name: value (or group: {name: value})", kind)
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            for name, v in value.items():
                out[f"{key}.{name}"] = v
        else:
            out[str(key)] = value
    return out


_LINE = re.compile(r"^([A-Za-z_]\w*\.\w+)\s*(?:[=:]\s*|\s+)(\S+)$")


def _lines(text: str, where: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _LINE.match(line)
        if m is None:
            raise ConfigError(f"{where}:{n}", "expected 'group.name value'", raw.strip())
        out[m.group(1)] = m.group(2)
    return out


def read_param_list(path: str) -> dict[str, Any]:
    """Every ``group.name: value`` of a parameter list (text, JSON or YAML), values as written.

    Raises
    ------
    ConfigError
        An unreadable file or a malformed line, naming the file (and line).
    """
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, f"cannot read the parameter list ({exc.__class__.__name__})") from None
    suffix = p.suffix.lower()
    if suffix == ".json":
        try:
            return _flatten(json.loads(text), path)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path}:{exc.lineno}", f"not JSON: {exc.msg}") from None
    if suffix in (".yaml", ".yml"):
        import yaml

        try:
            return _flatten(yaml.safe_load(text), path)
        except yaml.YAMLError as exc:
            raise ConfigError(path, f"not YAML: {str(exc).splitlines()[0]}") from None
    return _lines(text, path)


def _pid_params(raw: dict[str, Any], where: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the PID controller's parameters, the rest); every unknown name of the PID groups in one error."""
    pid = {k: v for k, v in raw.items() if k.split(".", 1)[0] in GROUP_SOURCES}
    rest = {k: v for k, v in raw.items() if k not in pid}
    unknown = [k for k in pid if k not in DEFAULTS]
    if unknown:
        named = []
        for k in unknown:
            close = difflib.get_close_matches(k, list(DEFAULTS), n=1)
            named.append(f"{k} (did you mean {close[0]}?)" if close else k)
        raise ConfigError(where, f"not modelled Crazyflie PID parameters: {', '.join(named)}")
    kind = rest.get("stabilizer.controller")
    if kind is not None:
        try:
            number = int(float(kind))
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: stabilizer.controller", "must be a number", kind) from None
        if number not in (0, 1):
            raise ConfigError(
                f"{where}: stabilizer.controller",
                f"is {number} ({_CONTROLLERS.get(number, 'unknown')}): these parameters are not flown by the PID "
                "cascade",
                kind,
            )
    return pid, rest


def import_study(
    path: str, vehicle: str | None = None, *, out: str | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """A study (plain data) that analyses the parameter list ``path`` as the firmware's PID cascade on
    ``vehicle`` (default: the measured ``crazyflie``), validated and designed, and the list's parameters
    of other groups (set aside)."""
    raw = read_param_list(path)
    pid, rest = _pid_params(raw, path)
    params = parse_params(pid, origin=Path(path).name, path=f"{path}:")
    veh: Any = vehicle or "crazyflie"
    if veh not in preset_names():
        veh = str(Path(veh).resolve())
        load_vehicle(veh)
        if out:
            veh = os.path.relpath(veh, Path(out).resolve().parent)
    data: dict[str, Any] = {
        "name": Path(path).stem,
        "description": f"Crazyflie parameters {Path(path).name}, imported by quadctl crazyflie import",
        "vehicle": veh,
        "controller": {"type": "crazyflie", "params": {k: params[k] for k in sorted(params.given)}},
        "simulation": {"duration": 6.0},
        "steps": [{"axis": "x", "size": 0.5}, {"axis": "z", "size": 0.3}, {"axis": "yaw", "size_deg": 30.0}],
        "requirements": {
            **WORKBENCH_GATE,
            "cascade": {loop: dict(WORKBENCH_GATE) for loop in ("rate", "attitude", "velocity")},
        },
    }
    st = load_study(dict(data))
    if out:
        st.path = Path(out).resolve()
    _ = st.setup  # design now: a bad set fails here
    return data, rest


def _value(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def export_crazyflie(study: Study, fmt: str = "text") -> str:
    """The firmware parameters of a study's ``type: crazyflie`` controller: every modelled parameter, as
    ``group.name value`` lines (``fmt="text"``, for cfclient or a cflib script), JSON or YAML.

    Raises
    ------
    ConfigError
        When the study's controller is not the Crazyflie cascade: a state-feedback law (LQR, LQI, MPC) or a
        quadctl cascade has no expression in the stock firmware's PID loops.
    """
    law = study.setup.design.controller
    if not isinstance(law, CrazyflieCascade):
        kind = study.spec.controller.type
        why = (
            "a full-state law, which the Crazyflie's stock PID cascade cannot express"
            if kind in ("lqr", "lqi", "mpc", "static")
            else "another cascade, whose loops quadctl does not map onto the firmware's"
        )
        raise ConfigError(
            "--to crazyflie",
            f"the study's controller is {kind}, {why}: --to crazyflie writes a type: crazyflie study's parameters; "
            "write this design as firmware code with --to c-header",
        )
    p: CrazyflieParams = law.params
    values = {k: float(v) for k, v in p.values.items()}
    if fmt == "json":
        return json.dumps(values, indent=2) + "\n"
    if fmt == "yaml":
        import yaml

        return yaml.safe_dump(values, sort_keys=False)
    head = [
        f"# Crazyflie PID-cascade parameters of study '{study.spec.name}' (quadctl export --to crazyflie)",
        f"# motor_command: {study.spec.controller.motor_command} (the firmware build must match: "  # type: ignore[union-attr]
        "CONFIG_ENABLE_THRUST_BAT_COMPENSATED for thrust_fraction)",
        f"# changed from stock: {', '.join(sorted(p.changed())) or 'none'}",
    ]
    return "\n".join([*head, *(f"{k} {_value(v)}" for k, v in values.items())]) + "\n"
