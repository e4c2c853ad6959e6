"""Export a designed controller as data (YAML / JSON, readable back as ``controller: {type: static}``)
or as a C header for an out-of-tree flight controller (for example a Crazyflie app-layer controller).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from quadctl.analysis.stability import StabilityReport
from quadctl.controllers.lag import LagAugmentedLQR
from quadctl.controllers.static import gain_record
from quadctl.errors import ConfigError
from quadctl.states import STATE_NAMES, UNITS
from quadctl.study import Study

__all__ = ["gain_data", "to_yaml", "to_json", "c_header", "margin_summary"]


def margin_summary(report: StabilityReport) -> dict[str, Any]:
    """Per plant-input channel: both-sided gain margins [dB], phase margin [deg], delay [s], disk alpha."""
    return {
        m.channel: {
            "gain_margin_lower_db": m.gain_margin_lower_db,
            "gain_margin_upper_db": m.gain_margin_upper_db,
            "phase_margin_deg": m.phase_margin_deg,
            "delay_margin_s": m.delay_margin_s,
            "disk_margin": m.disk_margin,
        }
        for m in report.margins
    }


def _anti_windup(study: Study) -> bool:
    c = study.spec.controller
    return bool(getattr(c, "anti_windup", c.type in ("pd_cascade", "px4")))


def gain_data(study: Study, report: StabilityReport | None = None) -> dict[str, Any]:
    """The study's designed law as a gain file's content (see :class:`~quadctl.controllers.static.GainFile`)."""
    from quadctl import __version__

    s = study.setup
    rep = study.report() if report is None else report
    feedback, held = None, None
    law = s.design.controller
    if isinstance(law, LagAugmentedLQR):
        # The observer is fed what the rotors gave; only the LQI's integrators hold at a limit.
        feedback = law.design.law_matrices()[2]
        held = list(range(law.design.integral_slice.start, law.design.integral_slice.stop))
    return gain_record(
        study=s.name,
        version=__version__,
        kind=s.design.kind,
        linear=s.design.linear,
        equilibrium=s.equilibrium,
        plant=s.plant,
        anti_windup=_anti_windup(study),
        verdict=("PASS" if rep.passed else "FAIL") + f": {rep.verdict}",
        margins=margin_summary(rep),
        note=s.design.note,
        feedback=feedback,
        held=held,
    )


def _plain(obj: Any) -> Any:
    """JSON/YAML-safe copy: non-finite floats become None (YAML and JSON readers disagree on them)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_yaml(data: dict[str, Any]) -> str:
    """YAML text of a gain file (floats written exactly: YAML re-reads them bit for bit)."""
    import yaml

    head = "# quadctl gain file: read back with  controller: {type: static, gain_file: <this file>}\n"
    return head + yaml.safe_dump(_plain(data), sort_keys=False, width=120)


def to_json(data: dict[str, Any]) -> str:
    """JSON text of a gain file."""
    return json.dumps(_plain(data), indent=2) + "\n"


def _c_float(v: float) -> str:
    """A C float literal with 9 significant digits (a float round-trips exactly)."""
    text = f"{v:.9g}"
    return (text if any(c in text for c in ".e") else text + ".0") + "f"


def _c_array(values: np.ndarray) -> str:
    """A C initialiser of float literals."""
    if values.ndim == 1:
        return "{" + ", ".join(_c_float(float(v)) for v in values) + "}"
    return "{\n" + ",\n".join("    " + _c_array(row) for row in values) + "\n}"


def _c_comment(text: str) -> str:
    """``text`` safe inside a C block comment: printable ASCII only (a newline, a backslash-newline splice
    or a non-ASCII byte cannot end the line), no comment delimiters, no trigraphs (``??/`` is a backslash)."""
    out = "".join(c if 32 <= ord(c) < 127 else "?" for c in text).replace("\\", "/")
    while "*/" in out or "/*" in out:
        out = out.replace("*/", "* /").replace("/*", "/ *")
    while "??" in out:
        out = out.replace("??", "? ?")
    return out


_C_FEEDBACK = "            for (int j = 0; j < QUADCTL_N_INPUTS; j++) acc += QUADCTL_E[i][j] * g[j];"


def c_header(data: dict[str, Any], guard: str = "QUADCTL_GAINS_H") -> str:
    """A C99 header with the law as ``static const float`` arrays and a ``static inline`` step function.

    Raises
    ------
    ConfigError
        For a continuous-time design with integrators (its integrators need a sample period).
    """
    K = np.asarray(data["K"], dtype=float)
    m = K.shape[0]
    n = len(data["equilibrium"]["thrusts"])
    rate = data["rate_hz"]
    integ = data["integrators"]
    q = 0 if integ is None else len(integ["names"])
    if q and rate is None:
        raise ConfigError(
            "controller.rate_hz",
            "a continuous-time design with integrator states cannot be exported to C; design it at a rate",
        )
    Minv = np.asarray(data["mixer_inverse"], dtype=float) if data["input"] == "wrench" else np.eye(n)
    M = np.asarray(data["mixer"], dtype=float) if data["input"] == "wrench" else np.eye(n)
    E = None if integ is None or integ.get("E") is None else np.asarray(integ["E"], dtype=float)
    held = [True] * q if integ is None or integ.get("held") is None else [i in integ["held"] for i in range(q)]
    x_ref = np.zeros(12)
    x_ref[0:3] = data["equilibrium"]["position"]
    x_ref[5] = data["equilibrium"]["yaw"]
    margins = data.get("margins") or {}
    mlines = []
    for ch, mg in margins.items():

        def f(v: Any, spec: str) -> str:
            return "none (no limit)" if v is None else format(v, spec)

        mlines.append(
            f" *   {ch}: GM- {f(mg['gain_margin_lower_db'], '+.1f')}, GM+ {f(mg['gain_margin_upper_db'], '+.1f')} dB, "
            f"PM {f(mg['phase_margin_deg'], '.1f')} deg, delay {f(mg['delay_margin_s'], '.3g')} s, "
            f"disk {f(mg['disk_margin'], '.3g')}"
        )
    units = ", ".join(f"{s} [{u}]" for s, u in zip(STATE_NAMES, UNITS, strict=True))
    exported = {
        "mpc": "the MPC's unconstrained linear law: its constraints, QP solver and fallbacks are not in this header",
        "px4": "the PX4 cascade linearised at hover at its rate-loop rate, not PX4's nonlinear code",
        "pd_cascade": "the cascade linearised at hover (the small-angle law; its limits are not in this header)",
    }.get(data["controller"], "the designed linear law, exactly")
    channel = "wrench [u1 N, Mx, My, Mz N m]" if data["input"] == "wrench" else f"rotor thrusts [N] x {n}"
    law = "du = -K (x - x_ref) + C xi" if q else "du = -K (x - x_ref)"
    lines = [
        "/*",
        f" * Controller exported by quadctl {data['quadctl_version']} from study '{_c_comment(data['study'])}'.",
        f" * Design: {data['controller']}, {channel}, "
        + (f"sampled at {rate:g} Hz (call quadctl_step once per sample)." if rate else "continuous-time gains."),
        f" * Exported: {exported}.",
        f" * Report: {_c_comment(str(data.get('verdict')))}. Margins, loop broken at each plant input:",
        *mlines,
        " *",
        f" * State x (12, in this order): {units}.",
        " *   World frame z up, Z-X-Y Euler angles (R = Rz(psi) Rx(phi) Ry(theta)), body rates in the body",
        " *   frame (x forward, y left, z up). Convert from NED/FRD before calling.",
        f" * Law: {law}, with the yaw error wrapped to [-pi, pi);",
        " *   F = clip(QUADCTL_MIXER_INV (QUADCTL_U_REF + du), QUADCTL_THRUST_MIN, QUADCTL_THRUST_MAX)",
        *(
            [
                " *   xi <- A xi + B (x - x_ref) after each sample"
                + (", held while a rotor saturates (anti-windup)." if data["anti_windup"] else ".")
            ]
            if q
            else []
        ),
        " * Rotor thrusts F [N] in the vehicle's rotor order; the ESC / motor map is the flight stack's.",
        " */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#include <math.h>",
        "",
        "#define QUADCTL_N_STATES 12",
        f"#define QUADCTL_N_INPUTS {m}",
        f"#define QUADCTL_N_ROTORS {n}",
        f"#define QUADCTL_N_INTEGRATORS {q}",
        f"#define QUADCTL_RATE_HZ {_c_float(float(rate or 0.0))} /* 0: continuous-time design */",
        "",
        f"/* Gain K, row-major {m} x 12: du = -K (x - x_ref). */",
        f"static const float QUADCTL_K[{m}][12] = {_c_array(K)};",
        "/* Equilibrium: state set-point (hover position [m], yaw [rad]), inputs and rotor thrusts at hover. */",
        f"static const float QUADCTL_X_REF[12] = {_c_array(x_ref)};",
        f"static const float QUADCTL_U_REF[{m}] = {_c_array(np.asarray(data['equilibrium']['inputs'], dtype=float))};",
        "static const float QUADCTL_HOVER_THRUSTS"
        f"[{n}] = {_c_array(np.asarray(data['equilibrium']['thrusts'], dtype=float))};",
        f"/* Input map: rotor thrusts = QUADCTL_MIXER_INV @ u ({n} x {m}; the inverse mixer for the wrench). */",
        f"static const float QUADCTL_MIXER_INV[{n}][{m}] = {_c_array(Minv)};",
        f"static const float QUADCTL_THRUST_MIN[{n}] = {_c_array(np.asarray(data['thrust_min'], dtype=float))};",
        f"static const float QUADCTL_THRUST_MAX[{n}] = {_c_array(np.asarray(data['thrust_max'], dtype=float))};",
    ]
    if q:
        lines += [
            f"/* Controller states ({', '.join(integ['names'])}): xi <- A xi + B (x - x_ref); du += C xi. */",
            f"static const float QUADCTL_A[{q}][{q}] = {_c_array(np.asarray(integ['A'], dtype=float))};",
            f"static const float QUADCTL_B[{q}][12] = {_c_array(np.asarray(integ['B'], dtype=float))};",
            f"static const float QUADCTL_C[{m}][{q}] = {_c_array(np.asarray(integ['C'], dtype=float))};",
            "/* The states anti-windup holds while a rotor saturates (1), and those it never holds (0). */",
            f"static const int QUADCTL_HELD[{q}] = {{{', '.join('1' if h else '0' for h in held)}}};",
        ]
        if E is not None:
            lines += [
                "/* What the rotors gave, fed back: xi += E M (F_clipped - F); 0 inside the limits. */",
                f"static const float QUADCTL_E[{q}][{m}] = {_c_array(E)};",
                f"static const float QUADCTL_MIXER[{m}][{n}] = {_c_array(M)};",
            ]
    lines += [
        "",
        f"typedef struct {{ float xi[{max(q, 1)}]; }} quadctl_state_t;",
        "",
        "static inline void quadctl_reset(quadctl_state_t *s)",
        "{",
        f"    for (int i = 0; i < {max(q, 1)}; i++) s->xi[i] = 0.0f;",
        "}",
        "",
        "/* One sample: x (12) -> rotor thrusts f (QUADCTL_N_ROTORS) [N], flying to pos_ref [m] and yaw_ref [rad]. */",
        "static inline void quadctl_step(quadctl_state_t *s, const float x[12], const float pos_ref[3],",
        "                                float yaw_ref, float f[QUADCTL_N_ROTORS])",
        "{",
        "    float e[12], u[QUADCTL_N_INPUTS], fu[QUADCTL_N_ROTORS];",
        "    int saturated = 0;",
        "    for (int i = 0; i < 12; i++) e[i] = x[i] - QUADCTL_X_REF[i];",
        "    for (int i = 0; i < 3; i++) e[i] = x[i] - pos_ref[i];",
        "    e[5] = x[5] - yaw_ref;",
        "    e[5] = e[5] - 6.28318531f * floorf((e[5] + 3.14159265f) / 6.28318531f);",
        "    for (int j = 0; j < QUADCTL_N_INPUTS; j++) {",
        "        float acc = QUADCTL_U_REF[j];",
        "        for (int i = 0; i < 12; i++) acc -= QUADCTL_K[j][i] * e[i];",
    ]
    if q:
        lines += ["        for (int i = 0; i < QUADCTL_N_INTEGRATORS; i++) acc += QUADCTL_C[j][i] * s->xi[i];"]
    lines += [
        "        u[j] = acc;",
        "    }",
        "    for (int k = 0; k < QUADCTL_N_ROTORS; k++) {",
        "        float fk = 0.0f;",
        "        for (int j = 0; j < QUADCTL_N_INPUTS; j++) fk += QUADCTL_MIXER_INV[k][j] * u[j];",
        "        fu[k] = fk;",
        "        if (fk < QUADCTL_THRUST_MIN[k]) { fk = QUADCTL_THRUST_MIN[k]; saturated = 1; }",
        "        if (fk > QUADCTL_THRUST_MAX[k]) { fk = QUADCTL_THRUST_MAX[k]; saturated = 1; }",
        "        f[k] = fk;",
        "    }",
    ]
    if q:
        hold = "saturated && QUADCTL_HELD[i]" if data["anti_windup"] else "0"
        lines += [
            "    {",
            "        float nxt[QUADCTL_N_INTEGRATORS];",
        ]
        if E is not None:
            lines += [
                "        float g[QUADCTL_N_INPUTS];",
                "        for (int j = 0; j < QUADCTL_N_INPUTS; j++) {",
                "            float acc = 0.0f;",
                "            for (int k = 0; k < QUADCTL_N_ROTORS; k++) acc += QUADCTL_MIXER[j][k] * (f[k] - fu[k]);",
                "            g[j] = acc;",
                "        }",
            ]
        lines += [
            "        for (int i = 0; i < QUADCTL_N_INTEGRATORS; i++) {",
            "            float acc = 0.0f;",
            "            for (int l = 0; l < QUADCTL_N_INTEGRATORS; l++) acc += QUADCTL_A[i][l] * s->xi[l];",
            "            for (int l = 0; l < 12; l++) acc += QUADCTL_B[i][l] * e[l];",
            *(
                ["            for (int j = 0; j < QUADCTL_N_INPUTS; j++) acc += QUADCTL_E[i][j] * g[j];"]
                if E is not None
                else []
            ),
            f"            nxt[i] = ({hold}) ? s->xi[i] : acc;",
            "        }",
            "        for (int i = 0; i < QUADCTL_N_INTEGRATORS; i++) s->xi[i] = nxt[i];",
            "    }",
        ]
    else:
        lines += ["    (void)s;"]
    lines += ["    (void)saturated;", "    (void)fu;"]
    lines += ["}", "", f"#endif /* {guard} */", ""]
    return "\n".join(lines)
