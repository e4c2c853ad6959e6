"""The quadctl CLI: report formats and exit codes, simulate/step/compare/schema, malformed studies."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from quadctl.cli import app
from quadctl.config import default_study_path

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
DEFAULT = yaml.safe_load(default_study_path().read_text())


def cli(*args: str) -> object:
    return runner.invoke(app, list(args))


def test_report_json_contract() -> None:
    res = cli("report", "--format", "json")
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert set(d) >= {
        "stable",
        "verdict",
        "open_loop",
        "closed_loop",
        "margins",
        "steps",
        "requirements",
        "study",
        "quadctl_version",
    }
    assert d["stable"] is True and d["verdict"] == "stable"
    assert set(d["open_loop"]) >= {"eigenvalues", "controllable"}
    assert set(d["closed_loop"]) >= {
        "domain",
        "rate_hz",
        "eigenvalues",
        "decay_rate_1_s",
        "spectral_radius",
        "spectral_abscissa",
        "marginal_band_1_s",
        "modes",
    }
    assert {"participation"} <= set(d["closed_loop"]["modes"][0])
    for ch in d["margins"].values():
        assert set(ch) >= {
            "gain_margin_db",
            "gain_margin_lower_db",
            "gain_margin_upper_db",
            "crossings",
            "phase_margin_deg",
            "delay_margin_s",
            "disk_margin",
            "disk_gain_margin_db",
            "disk_phase_margin_deg",
        }
    for s in d["steps"]:
        assert set(s) >= {"axis", "size", "status", "nonlinear", "linear"}
    for r in d["requirements"]:
        assert set(r) >= {"name", "limit", "value", "passed"}
    assert d["study"]["vehicle"]["name"] == "crazyflie"


def test_report_text_and_markdown() -> None:
    res = cli("report")
    assert res.exit_code == 0
    assert res.stdout.startswith("PASS: stable (sampled at 500 Hz")
    md = cli("report", "--format", "markdown")
    assert md.exit_code == 0 and "### Requirements" in md.stdout and "| min_damping |" in md.stdout


def test_report_failing_study_exit_1() -> None:
    res = cli("report", str(ROOT / "configs" / "failing" / "negative_kd.yaml"), "--format", "json")
    assert res.exit_code == 1
    d = json.loads(res.stdout)
    assert d["verdict"] == "unstable" and d["steps"][0]["status"] == "diverged"


def test_set_override() -> None:
    res = cli("report", "--format", "json", "--set", "requirements.min_phase_margin_deg=89", "--set", "steps=[]")
    assert res.exit_code == 1
    d = json.loads(res.stdout)
    assert d["steps"] == [] and not next(r for r in d["requirements"] if r["name"] == "min_phase_margin_deg")["passed"]


def test_plots(tmp_path: Path) -> None:
    res = cli("report", "--plots", str(tmp_path / "figs"), "--format", "json", "--set", "steps=[{axis: x, size: 0.3}]")
    assert res.exit_code == 0, res.output
    names = {p.name for p in (tmp_path / "figs").iterdir()}
    assert names == {"poles.png", "step_1_x.png", "bode_u1.png", "bode_Mx.png", "bode_My.png", "bode_Mz.png"}
    assert all((tmp_path / "figs" / n).stat().st_size > 10_000 for n in names)


def test_simulate_exports(tmp_path: Path) -> None:
    study = tmp_path / "s.yaml"
    data = {**DEFAULT, "simulation": {**DEFAULT["simulation"], "initial_offset": {"position": [0.3, 0, 0]}}}
    study.write_text(yaml.safe_dump(data))
    res = cli(
        "simulate",
        str(study),
        "--csv",
        str(tmp_path / "r.csv"),
        "--npz",
        str(tmp_path / "r.npz"),
        "--plot",
        str(tmp_path / "r.png"),
    )
    assert res.exit_code == 0, res.output
    assert "status: ok" in res.stdout
    z = np.load(tmp_path / "r.npz")
    assert abs(z["x"][-1, 0]) < 0.01 and z["x"][0, 0] == pytest.approx(0.3)
    assert (tmp_path / "r.png").stat().st_size > 10_000
    assert np.loadtxt(tmp_path / "r.csv", delimiter=",").shape[0] == len(z["t"])


def test_step_and_compare() -> None:
    path = str(default_study_path())
    res = cli("step", path, "--axis", "z", "--size", "0.2", "--format", "json")
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    assert s["axis"] == "z" and s["status"] == "ok" and s["nonlinear"]["rise_time"] > 0
    res = cli("compare", path, str(ROOT / "configs" / "crazyflie_pd_cascade.yaml"), "--format", "json")
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [r["controller"] for r in rows] == ["lqr", "pd_cascade"]
    assert all(r["verdict"] == "stable" and r["min_phase_margin_deg"] > 30 for r in rows)
    txt = cli("compare", path, str(ROOT / "configs" / "failing" / "kd_zero.yaml"))
    assert txt.exit_code == 1 and "unstable" in txt.stdout


def test_schema() -> None:
    res = cli("schema")
    assert res.exit_code == 0
    schema = json.loads(res.stdout)
    assert schema["title"] == "quadctl study"
    assert {"vehicle", "controller", "simulation", "steps", "requirements"} <= set(schema["properties"])
    assert "LQRSpec" in schema["$defs"] and "MPCSpec" in schema["$defs"]


def _write(tmp_path: Path, name: str, text: str) -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _with(**changes: object) -> str:
    data = json.loads(json.dumps(DEFAULT))
    for key, value in changes.items():
        node = data
        parts = key.split("__")
        for part in parts[:-1]:
            node = node[part]
        if value is KeyError:
            del node[parts[-1]]
        else:
            node[parts[-1]] = value
    return yaml.safe_dump(data)


MALFORMED = [
    ("empty", "", "file is empty"),
    ("list", "- vehicle: crazyflie\n", "must be a mapping"),
    ("python_tag", "vehicle: !!python/object/apply:os.system ['echo pwned']\n", "invalid YAML"),
    ("broken_yaml", "vehicle: [crazyflie\n", "invalid YAML"),
    ("no_vehicle", _with(vehicle=KeyError), "vehicle: required"),
    ("no_controller", _with(controller=KeyError), "controller: required"),
    ("unknown_top", _with(requirments={"min_damping": 0.5}), "did you mean 'requirements'"),
    ("unknown_controller_key", _with(controller__gains=1), "controller.gains: unknown key"),
    ("bad_type", _with(controller__type="pid"), "controller.type"),
    ("negative_weight", _with(controller__bryson__max_input=[0.1, -1, 1, 1]), "controller.bryson.max_input[1]"),
    ("nan_weight", _with(controller__bryson__max_input=[0.1, float("nan"), 1, 1]), "controller.bryson.max_input[1]"),
    ("wrong_type_rate", _with(controller__rate_hz="fast"), "controller.rate_hz"),
    ("negative_rate", _with(controller__rate_hz=-500), "controller.rate_hz"),
    ("bad_vehicle_preset", _with(vehicle="crazyfly"), "did you mean 'crazyflie'"),
    ("missing_vehicle_file", _with(vehicle="no/such/vehicle.yaml"), "file not found"),
    ("inline_vehicle_bad", _with(vehicle={"name": "x", "mass": -1}), "vehicle.mass"),
    ("bad_hover", _with(hover={"position": [0, 0]}), "hover.position"),
    ("bad_step_axis", _with(steps=[{"axis": "w", "size": 1}]), "steps[0].axis"),
    ("zero_step", _with(steps=[{"axis": "x", "size": 0}]), "steps[0]"),
    ("negative_duration", _with(simulation={"duration": -1}), "simulation.duration"),
    ("bad_requirement", _with(requirements={"min_damping": 2}), "requirements.min_damping"),
    ("unknown_requirement", _with(requirements={"max_settling": 2}), "requirements.max_settling"),
    (
        "bad_disturbance",
        _with(simulation={"disturbances": [{"kind": "gust", "vector": [1, 0, 0]}]}),
        "simulation.disturbances[0].kind",
    ),
    (
        "delay_without_rate",
        _with(controller__rate_hz=KeyError, controller__design_model="rigid_body"),
        "simulation.delay_steps",
    ),
    ("lag_design_without_rate", _with(controller__rate_hz=KeyError), "lag_augmented is a discrete design"),
    ("observer_too_fast", _with(controller__observer_bandwidth_hz=300), "observer_bandwidth_hz must be below half"),
    (
        "observer_without_lag_design",
        _with(controller__design_model="rigid_body", controller__observer_bandwidth_hz=30),
        "observer_bandwidth_hz belongs to design_model lag_augmented",
    ),
    ("lag_design_on_ideal_motors", _with(vehicle="crazyflie_rotorpy"), "controller.design_model"),
    ("rate_not_divisor", _with(controller__rate_hz=300), "controller.rate_hz"),
    ("mismatch_negative", _with(simulation={"mismatch": {"mass_scale": 0}}), "simulation.mismatch.mass_scale"),
]


@pytest.mark.parametrize(("name", "text", "words"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_study_exit_2_one_line(tmp_path: Path, name: str, text: str, words: str) -> None:
    res = runner.invoke(app, ["report", _write(tmp_path, f"{name}.yaml", text)])
    assert res.exit_code == 2, (res.output, res.exception)
    err = res.stderr.strip()
    assert err.count("\n") == 0, err
    assert words in err, err
    assert "Traceback" not in res.output


def test_bad_set_and_usage_exit_2() -> None:
    for args in (
        ["report", "--set", "controller.rate_hz"],
        ["report", "--set", "controller.rate_hz=abc"],
        ["report", "--format", "pdf"],
        ["report", "a.yaml", "b.yaml"],
        ["step", str(default_study_path()), "--axis", "w", "--size", "1"],
    ):
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert "Traceback" not in res.output


def test_real_subprocess_one_line_and_debug(tmp_path: Path) -> None:
    bad = _write(tmp_path, "bad.yaml", _with(controller__bryson__max_input=[0.1, -1, 1, 1]))
    proc = subprocess.run([sys.executable, "-m", "quadctl.cli", "report", bad], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("error: controller.bryson.max_input[1]") and proc.stderr.count("\n") == 1
    dbg = subprocess.run(
        [sys.executable, "-m", "quadctl.cli", "--debug", "report", bad], capture_output=True, text=True
    )
    assert dbg.returncode != 0 and "Traceback" in dbg.stderr


@pytest.mark.slow
def test_default_report_runs_from_any_folder(tmp_path: Path) -> None:
    # The bundled default study is package data: no checkout-relative paths. (The package is this checkout's
    # from any folder: the root conftest.py puts it on PYTHONPATH.)
    proc = subprocess.run(
        [sys.executable, "-m", "quadctl.cli", "report", "--format", "json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["verdict"] == "stable"


def test_a_yaw_step_can_be_given_in_degrees_as_in_the_yaml() -> None:
    from quadctl.config import default_study_path

    study = str(default_study_path())
    deg = runner.invoke(app, ["step", study, "--axis", "yaw", "--size-deg", "30", "--format", "json"])
    rad = runner.invoke(app, ["step", study, "--axis", "yaw", "--size", str(math.radians(30)), "--format", "json"])
    assert deg.exit_code == rad.exit_code == 0, deg.output
    assert json.loads(deg.stdout)["nonlinear"] == json.loads(rad.stdout)["nonlinear"]
    for args, words in (
        (["--axis", "x", "--size-deg", "30"], "--size-deg: is for the yaw axis"),
        (["--axis", "x"], "give exactly one of --size"),
        (["--axis", "yaw", "--size", "0.1", "--size-deg", "5"], "give exactly one of --size"),
    ):
        res = runner.invoke(app, ["step", study, *args])
        assert res.exit_code == 2 and words in res.stderr, res.output


def test_compare_flies_the_same_steps_on_every_study_and_names_what_failed() -> None:
    # Each study used to fly its own first step (x 0.5 m, z 0.3 m, x 1 m) side by side.
    studies = [str(default_study_path()), str(ROOT / "configs" / "crazyflie_lqi.yaml")]
    res = cli("compare", *studies, "--format", "json")
    rows = json.loads(res.stdout)
    keys = [sorted(k for k in r if k.endswith("settling_time_s")) for r in rows]
    assert (
        keys[0]
        == keys[1]
        == sorted(["x 0.5 m: settling_time_s", "z 0.5 m: settling_time_s", "yaw 30 deg: settling_time_s"])
    )  # fmt: skip  (the first study's)
    chosen = cli("compare", *studies, "--step", "x:0.2", "--step", "yaw:45", "--format", "json")
    rows = json.loads(chosen.stdout)
    assert all({"x 0.2 m: overshoot_pct", "yaw 45 deg: overshoot_pct"} <= set(r) for r in rows)
    strict = cli("compare", *studies, "--set", "requirements.max_settling_time_s=0.5", "--format", "json")
    assert strict.exit_code == 1
    assert all("max_settling_time_s" in r["failed"] for r in json.loads(strict.stdout))
    bad = cli("compare", *studies, "--step", "q:1")
    assert bad.exit_code == 2 and "--step" in bad.stderr


@pytest.mark.slow
def test_the_first_run_says_it_is_compiling_and_a_warm_run_says_nothing(tmp_path: Path) -> None:
    """Issue 34: a fresh environment's first `quadctl report` compiled for 27-35 s in silence. With an empty
    numba cache it now says so on stderr in one line; the next run, from the cache, prints nothing there."""
    import os

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    cmd = [sys.executable, "-c", "from quadctl.cli import main; main()", "report", "--format", "json"]
    cold = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert cold.returncode == 0, cold.stderr
    lines = [ln for ln in cold.stderr.splitlines() if ln.strip()]
    assert lines == ["compiling quadctl's numba kernels: once for this environment (about a minute), cached after"]
    assert json.loads(cold.stdout)["closed_loop"]
    warm = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert warm.returncode == 0 and warm.stderr == "", warm.stderr


def test_every_command_that_writes_a_file_takes_o_and_output() -> None:
    """One name for the same thing: -o / --output on every command that writes its result to a file (tune's and
    identify's old --out kept as an alias)."""
    import typer.main

    from quadctl.cli import app as cli_app

    group = typer.main.get_command(cli_app)
    writers = {"report": (), "export": (), "tune": ("--out",), "identify": ("--out",)}
    for name, aliases in writers.items():
        cmd = group.commands[name]  # type: ignore[attr-defined]
        (param,) = [p for p in cmd.params if "--output" in p.opts]
        assert "-o" in param.opts and all(a in param.opts for a in aliases), (name, param.opts)
    px4 = group.commands["px4"].commands["import"]  # type: ignore[attr-defined]
    assert any("-o" in p.opts and "--output" in p.opts for p in px4.params)


def test_step_and_compare_write_a_figure(tmp_path: Path) -> None:
    """``step --plot`` and ``compare --plot`` as ``simulate --plot``: the figure in the format its name says;
    a format matplotlib is not asked for is exit 2 before anything runs."""
    default = str(default_study_path())
    teaching = str(ROOT / "configs" / "teaching" / "ideal_motor_lqr.yaml")
    png = tmp_path / "step.png"
    res = cli("step", default, "--axis", "x", "--size", "0.2", "--plot", str(png))
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = tmp_path / "cmp.svg"
    res = cli("compare", default, teaching, "--step", "x:0.2", "--plot", str(svg))
    assert res.exit_code in (0, 1), res.output
    text = svg.read_text()
    assert text.lstrip().startswith("<?xml") and "default" in text and "ideal_motor_lqr" in text
    res = cli("step", default, "--axis", "x", "--size", "0.2", "--plot", str(tmp_path / "x.gif"))
    assert res.exit_code == 2 and "--plot" in res.output and not (tmp_path / "x.gif").exists()
