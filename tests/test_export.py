"""Exports: frozen gains read back as ``type: static``, and the C header compiled and run against quadctl."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.bridge.export import c_header, gain_data
from quadctl.cli import app
from quadctl.sim import initial_state

ROOT = Path(__file__).resolve().parents[1]
# The rigid-body LQR on ideal motors (the old default study).
IDEAL = str(ROOT / "configs" / "teaching" / "ideal_motor_lqr.yaml")
runner = CliRunner()
CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on this machine")


def _export(tmp_path: Path, study: str | None, to: str, suffix: str, *sets: str) -> Path:
    out = tmp_path / f"gains{suffix}"
    args = ["export", *([study] if study else []), "--to", to, "-o", str(out)]
    for s in sets:
        args += ["--set", s]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.parametrize(("to", "suffix"), [("yaml", ".yaml"), ("json", ".json")])
@pytest.mark.parametrize("study", [IDEAL, str(ROOT / "configs" / "crazyflie_lqi.yaml")], ids=["ideal", "lqi"])
def test_frozen_gains_reload_as_the_same_design(tmp_path: Path, to: str, suffix: str, study: str | None) -> None:
    gains = _export(tmp_path, study, to, suffix)
    if to == "json":
        json.loads(gains.read_text())
    original = quadctl.load_study(study)
    frozen = quadctl.load_study({**original.data, "controller": {"type": "static", "gain_file": str(gains)}})
    a, b = original.report(), frozen.report()
    assert np.array_equal(a.eigenvalues, b.eigenvalues)
    assert a.verdict == b.verdict and a.passed == b.passed
    for ma, mb in zip(a.margins, b.margins, strict=True):
        assert ma.phase_margin_deg == pytest.approx(mb.phase_margin_deg, abs=1e-12)
    # The nonlinear flights: the same law, sample for sample.
    for sa, sb in zip(a.steps, b.steps, strict=True):
        fa, fb = sa.nonlinear, sb.nonlinear
        assert fa is not None and fb is not None
        assert fa.metrics.settling_time == pytest.approx(fb.metrics.settling_time, abs=1e-12)
        assert fa.metrics.overshoot == pytest.approx(fb.metrics.overshoot, abs=1e-9)
    assert "frozen" in (b.design.note or "")


def test_the_lag_augmented_law_freezes_to_its_linear_form_sample_for_sample(tmp_path: Path) -> None:
    """The default (lag-augmented) law exported: the same loop exactly, and the same commands sample for
    sample while no rotor is at a limit (the flown law feeds its observer the command the rotors were
    given, the frozen linear form the unclipped one: they part only where a rotor saturates)."""
    gains = _export(tmp_path, None, "yaml", ".yaml")
    original = quadctl.load_study()
    frozen = quadctl.load_study({**original.data, "controller": {"type": "static", "gain_file": str(gains)}})
    a, b = original.report(), frozen.report()
    assert np.array_equal(a.eigenvalues, b.eigenvalues) and a.passed == b.passed
    for ma, mb in zip(a.margins, b.margins, strict=True):
        assert ma.phase_margin_deg == pytest.approx(mb.phase_margin_deg, abs=1e-12)
    eq = original.equilibrium
    la = original.setup.design.with_reference(np.array(eq.position), eq.yaw)
    lb = frozen.setup.design.with_reference(np.array(eq.position), eq.yaw)
    run = original.simulate(x0=initial_state(eq, position=(0.1, -0.1, 0.05), attitude=(0.05, 0, 0)), duration=1.0)
    X = run.x[::2]
    fa = np.array([la.compute(k / 500, x) for k, x in enumerate(X)])
    fb = np.array([lb.compute(k / 500, x) for k, x in enumerate(X)])
    v = original.vehicle
    assert np.all(fa > v.thrust_min) and np.all(fa < v.thrust_max)
    np.testing.assert_allclose(fa, fb, rtol=1e-12, atol=1e-15)


def test_static_study_names_a_missing_gain_file(tmp_path: Path) -> None:
    study = {"vehicle": "crazyflie_rotorpy", "controller": {"type": "static", "gain_file": "nope.yaml"}}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(study))
    res = runner.invoke(app, ["report", str(tmp_path / "s.yaml")])
    assert res.exit_code == 2 and "controller.gain_file" in res.output and res.output.count("\n") == 1


def test_continuous_design_with_integrators_has_no_c_header() -> None:
    res = runner.invoke(
        app,
        [
            "export",
            str(ROOT / "configs" / "crazyflie_lqi.yaml"),
            "--to",
            "c-header",
            "--set",
            "controller.rate_hz=null",
            "--set",
            "controller.design_model=rigid_body",
            "--set",
            "simulation.delay_steps=0",
        ],
    )
    assert res.exit_code == 2 and "controller.rate_hz" in res.output


_MAIN = r"""
#include <stdio.h>
#include "gains.h"
int main(void)
{
    quadctl_state_t s;
    float x[12], f[QUADCTL_N_ROTORS], pos[3];
    float yaw;
    quadctl_reset(&s);
    if (scanf("%f %f %f %f", &pos[0], &pos[1], &pos[2], &yaw) != 4) return 1;
    while (1) {
        for (int i = 0; i < 12; i++) if (scanf("%f", &x[i]) != 1) return 0;
        quadctl_step(&s, x, pos, yaw, f);
        for (int k = 0; k < QUADCTL_N_ROTORS; k++) printf("%.9g ", f[k]);
        printf("\n");
    }
}
"""


@needs_cc
@pytest.mark.parametrize("study", [IDEAL, None, str(ROOT / "configs" / "crazyflie_lqi.yaml")])
def test_c_header_compiles_and_computes_quadctls_thrusts(tmp_path: Path, study: str | None) -> None:
    st = quadctl.load_study(study)
    header = tmp_path / "gains.h"
    text_h = c_header(gain_data(st))
    header.write_text(text_h)
    # The comment block names the study, the version, the verdict and each channel's margins.
    assert f"from study '{st.spec.name}'" in text_h and f"quadctl {quadctl.__version__}" in text_h
    assert "Report: PASS: stable" in text_h and all(f" *   {c}: GM-" in text_h for c in ("u1", "Mx", "My", "Mz"))
    assert "static const float QUADCTL_K[4][12]" in text_h and "QUADCTL_MIXER_INV[4][4]" in text_h
    assert CC is not None
    syntax = subprocess.run(
        [CC, "-std=c99", "-Wall", "-Werror", "-fsyntax-only", "-x", "c", str(header)], capture_output=True, text=True
    )
    assert syntax.returncode == 0, syntax.stderr
    (tmp_path / "main.c").write_text(_MAIN)
    exe = tmp_path / "main"
    build = subprocess.run(
        [CC, "-std=c99", "-Wall", "-Werror", "-O2", "-o", str(exe), str(tmp_path / "main.c"), "-lm"],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
    rng = np.random.default_rng(7)
    eq = st.setup.equilibrium
    # 100 states near hover (inside the rotor limits, so the comparison is of the law, not of a clip).
    dx = rng.normal(0.0, 1.0, (100, 12)) * np.array([0.02] * 3 + [0.02] * 3 + [0.05] * 3 + [0.1] * 3)
    if st.setup.design.linear.n_states and "motor_estimate1" in st.setup.design.linear.state_names:
        # A lag-aware law (the default, the LQI) observes its motors from the change of the state over a
        # sample: give it a flight (from a small offset), not states that jump at random between samples.
        run = st.simulate(x0=eq.x + 0.1 * dx[0], duration=0.2)
        dx = run.x[:: int(1000 / 500)][:100] - eq.x
    X = (eq.x + dx).astype(np.float32).astype(float)
    ref = np.array([*eq.position, eq.yaw], dtype=np.float32).astype(float)
    text = " ".join(f"{v:.9g}" for v in ref) + "\n" + "\n".join(" ".join(f"{v:.9g}" for v in row) for row in X)
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    c_out = np.array([[float(v) for v in line.split()] for line in run.stdout.strip().splitlines()])
    law = st.setup.design.with_reference(np.array(eq.position), eq.yaw)
    rate = law.rate_hz or 1000.0
    py_out = np.array([law.compute(k / rate, x) for k, x in enumerate(X)])
    assert c_out.shape == py_out.shape == (100, st.vehicle.n_rotors)
    assert np.all(py_out > st.vehicle.thrust_min) and np.all(py_out < st.vehicle.thrust_max)
    rel = np.abs(c_out - py_out) / np.abs(py_out)
    print(f"max relative difference C vs quadctl: {rel.max():.2e}")
    assert rel.max() < 1e-6, rel.max()


def test_px4_export_of_a_px4_tune_writes_its_parameters(tmp_path: Path) -> None:
    out = _export(tmp_path, str(ROOT / "configs" / "px4" / "px4_default.yaml"), "px4", ".params")
    from quadctl.controllers.px4.params import parse_params

    again = parse_params(out.read_text())
    original = parse_params((ROOT / "configs" / "px4" / "px4_default.params").read_text())
    assert again.values == original.values


def test_export_checks_the_output_suffix(tmp_path: Path) -> None:
    res = runner.invoke(app, ["export", "--to", "c-header", "-o", str(tmp_path / "gains.txt")])
    assert res.exit_code == 2 and "--output" in res.output


def test_a_frozen_law_keeps_its_own_inverse_mixer(tmp_path: Path) -> None:
    # The flight code allocates with the mixer it was exported with: on a vehicle whose mixer differs, the
    # law is analysed in rotor thrusts through the file's inverse mixer (here 1 % off), not redesigned.
    st = quadctl.load_study(ROOT / "configs" / "crazyflie_lqr_robust.yaml")
    data = gain_data(st)
    data["mixer_inverse"] = (1.01 * np.asarray(data["mixer_inverse"])).tolist()
    path = tmp_path / "g.yaml"
    path.write_text(yaml.safe_dump(data))
    frozen = quadctl.load_study({**st.data, "controller": {"type": "static", "gain_file": str(path)}})
    law = frozen.setup.design.linear
    assert law.input == "thrusts"
    assert np.allclose(-law.Dc, 1.01 * st.vehicle.mixer_inv @ st.setup.design.linear.gain[:, :12])
    assert "mixer differs" in (frozen.setup.design.note or "")
    assert frozen.report().verdict == "stable"


@needs_cc
@pytest.mark.parametrize(
    "name",
    [
        "evil\\\n/ #include <stdlib.h>\nint injected(void) { return 1; } /*",  # backslash-newline splices the line
        "a */ int injected(void) { return 1; } /* b",  # closes the comment
        "trigraph ??/\nint injected(void) { return 1; }",  # ??/ is a backslash under -trigraphs
        "nested /* comment",  # -Wcomment under -Werror
    ],
)
def test_a_study_name_cannot_become_c_code(tmp_path: Path, name: str) -> None:
    st = quadctl.load_study(IDEAL, overrides=[f"name={json.dumps(name)}"])
    header = tmp_path / "gains.h"
    header.write_text(c_header(gain_data(st)))
    assert CC is not None
    main = tmp_path / "main.c"
    main.write_text('#include "gains.h"\nint injected(void);\nint main(void) { return injected(); }\n')
    obj = subprocess.run(
        [CC, "-std=c99", "-trigraphs", "-Wall", "-Werror", "-fsyntax-only", "-x", "c", str(header)],
        capture_output=True,
        text=True,
    )
    assert obj.returncode == 0, obj.stderr
    # The header defines no symbol called injected: linking a program that calls it fails.
    link = subprocess.run(
        [CC, "-std=c99", "-trigraphs", "-o", str(tmp_path / "m"), str(main), "-lm"], capture_output=True, text=True
    )
    assert link.returncode != 0 and "injected" in link.stderr


def test_markdown_holds_no_raw_html_or_link_from_the_study_name() -> None:
    from quadctl.report import to_markdown

    name = "x\n<script>alert(1)</script> [click](javascript:alert(1)) <img src=x onerror=alert(1)>"
    md = to_markdown(quadctl.load_study(IDEAL, overrides=[f"name={json.dumps(name)}"]).report())
    first = md.splitlines()[0]
    assert first.startswith("## quadctl stability report: x ")  # one line: the newline did not start a new block
    assert "<script" not in md and "<img" not in md and "](javascript:" not in md
    assert "&lt;script&gt;" in first and "\\[click\\]\\(javascript:alert\\(1\\)\\)" in first
