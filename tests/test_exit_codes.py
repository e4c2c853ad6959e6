"""Exit codes a CI gate can trust: 0 pass, 1 the design fails, 2 bad input, 3 a quadctl bug (never a verdict)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
QUADCTL = [sys.executable, "-c", "from quadctl.cli import main; main()"]


def _run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*QUADCTL, *args], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)


@pytest.mark.parametrize(("study", "code"), [(None, 0), ("configs/tuning/slow_lqr.yaml", 1)])
def test_a_reader_that_closes_stdout_does_not_change_the_verdict(study: str | None, code: int) -> None:
    """`quadctl report | head -1`: the passing default still exits 0, the failing study 1."""
    proc = subprocess.Popen(
        [*QUADCTL, "report", *([study] if study else [])], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT
    )
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    proc.stdout.close()  # what head does after its line
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == code, err
    assert first.startswith(b"PASS" if code == 0 else b"FAIL")
    assert b"Traceback" not in err


def test_a_failing_step_read_by_a_reader_that_closes_early_is_still_exit_1() -> None:
    """Every command decides its exit code before it prints: `quadctl step ... | head -1` on a step that
    diverges is 1, as without the pipe."""
    proc = subprocess.Popen(
        [*QUADCTL, "step", "configs/failing/negative_kd.yaml", "--axis", "x", "--size", "0.5"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
    )  # fmt: skip
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == 1, err
    assert b"Traceback" not in err


def test_an_invocations_exit_code_and_debug_flag_do_not_leak_into_the_next(monkeypatch) -> None:
    """The state of a run lives on its click context: after a failing report (exit 1) and a --debug run in
    the same process, a command whose reader closes stdout exits 0, and a bad input is one line again."""
    from typer.testing import CliRunner

    import quadctl.cli as cli

    runner = CliRunner()
    assert runner.invoke(cli.app, ["report", "configs/tuning/slow_lqr.yaml", "--format", "json"]).exit_code == 1
    assert runner.invoke(cli.app, ["--debug", "schema"]).exit_code == 0

    def closed(*args: object, **kwargs: object) -> None:
        raise BrokenPipeError

    with monkeypatch.context() as m:
        m.setattr(cli.typer, "echo", closed)
        m.setattr(cli, "_quiet_stdout", lambda: None)  # the runner's stdout has no descriptor to redirect
        assert runner.invoke(cli.app, ["linearize", "--format", "json"]).exit_code == 0
    bad = runner.invoke(cli.app, ["report", "--set", "simulation.duration=-1"])
    assert bad.exit_code == 2
    assert bad.stderr.startswith("error: simulation.duration") and "Traceback" not in bad.output


def test_an_internal_error_is_exit_3_in_one_line_and_its_traceback_behind_debug(monkeypatch) -> None:
    from typer.testing import CliRunner

    import quadctl.study
    from quadctl.cli import app

    def broken(self: object) -> None:
        raise RuntimeError("something quadctl did not expect")

    monkeypatch.setattr(quadctl.study.Study, "report", broken)
    res = CliRunner().invoke(app, ["report"])
    assert res.exit_code == 3
    line = res.stderr.strip()
    assert "\n" not in line and line.startswith("internal error: RuntimeError: something quadctl did not expect")
    monkeypatch.setenv("QUADCTL_DEBUG", "1")
    debug = CliRunner().invoke(app, ["report"])
    assert isinstance(debug.exception, RuntimeError)  # raised, with its traceback, not mapped


def test_a_shipped_studys_px4_export_that_trips_is_not_read_as_a_failing_design() -> None:
    # Issue (hardening, round three) item 4: `export configs/hexa_lqr.yaml --to px4` gave a traceback, exit 1.
    res = _run("export", "configs/hexa_lqr.yaml", "--to", "px4")
    assert res.returncode in (0, 2, 3) and "Traceback" not in res.stderr, res.stderr


_BAD_INPUTS = [
    # (the study, the --set overrides, words of the one line); issue: hardening, round three, items 1, 3, 6.
    (None, ["controller.rate_hz=5\x01"], "invalid YAML"),
    (None, ["controller={type: lqr, rate_hz: 500, Q: [[1, 0], [1]], R: [1, 1, 1, 1]}"], "controller.Q"),
    (None, ["controller={type: lqr, rate_hz: 500, Q: [1,1,1,1,1,1,1,1,1,1,1,1], R: [[1, 0], [0]]}"], "controller.R"),
    ("configs/crazyflie_mpc.yaml", ["controller.terminal={P: [[1, 0], [0]]}"], "controller.terminal"),
    (None, ["vehicle.inertia=[[1.0e-5, 0, 0], [0, 1.0e-5], [0, 0, 2.0e-5]]"], "vehicle.inertia"),
    (None, ["steps=[{axis: yaw, size_deg: 360}]"], "whole turns"),
    (None, ["steps=[{axis: yaw, size_deg: 720}]"], "whole turns"),
    (None, ["steps=[{axis: yaw, size: 6.283185307179586}]"], "whole turns"),
]


@pytest.mark.parametrize(("study", "sets", "words"), _BAD_INPUTS)
def test_bad_input_is_exit_2_in_one_line_never_an_internal_error(
    study: str | None, sets: list[str], words: str
) -> None:
    from typer.testing import CliRunner

    from quadctl.cli import app

    args = ["report", *([str(ROOT / study)] if study else [])]
    for s in sets:
        args += ["--set", s]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "\n" not in line and line.startswith("error: ") and words in line, line


def test_a_nul_in_a_study_file_is_exit_2_naming_the_file(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from quadctl.cli import app

    bad = tmp_path / "nul.yaml"
    bad.write_bytes(b"vehicle: crazyflie\x00\ncontroller: {type: lqr, Q: [1], R: [1]}\n")
    res = CliRunner().invoke(app, ["report", str(bad)])
    assert res.exit_code == 2 and str(bad) in res.stderr and "invalid YAML" in res.stderr


def test_a_ragged_gain_file_is_exit_2_naming_the_field(tmp_path: Path) -> None:
    import yaml
    from typer.testing import CliRunner

    from quadctl.cli import app

    gains = tmp_path / "k.yaml"
    assert CliRunner().invoke(app, ["export", "--to", "yaml", "-o", str(gains)]).exit_code == 0
    data = yaml.safe_load(gains.read_text())
    data["K"][1] = data["K"][1][:5]
    gains.write_text(yaml.safe_dump(data))
    res = CliRunner().invoke(app, ["report", "--set", f"controller={{type: static, gain_file: {gains}}}"])
    assert res.exit_code == 2, res.output
    assert "K" in res.stderr and "\n" not in res.stderr.strip()


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"MC_ROLLRATE_P\t0.15\xe9\n", "not UTF-8"),  # Latin-1
        (bytes(range(256)), "not UTF-8"),  # binary
        (b"truncated", "the log holds no parameters"),  # a real .ulg cut after its header
        (b"corrupt", "not a readable ULog"),  # a real .ulg with bytes overwritten in its definitions
    ],
)
def test_a_parameter_file_that_is_not_text_is_exit_2_naming_it(tmp_path: Path, content: bytes, words: str) -> None:
    from typer.testing import CliRunner

    from quadctl.cli import app

    path = tmp_path / "bad.params"
    if content in (b"truncated", b"corrupt"):
        raw = bytearray((ROOT / "tests" / "data" / "px4-logs" / "sample_px4_events.ulg").read_bytes())
        if content == b"truncated":
            raw = raw[:5000]
        else:
            raw[200:260] = b"\xff" * 60
        content = bytes(raw)
    path.write_bytes(content)
    res = CliRunner().invoke(app, ["px4", "import", str(path), "--vehicle", "px4-quadx"])
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "\n" not in line and str(path) in line and words in line, line


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--executor", "dask", "--scheduler", "not a url"], "expected a Dask scheduler address like tcp://host:8786"),
        (["--executor", "dask", "--scheduler", "localhost:99999"], "expected a Dask scheduler address"),
        (["--scheduler", "tcp://127.0.0.1:8786"], "only with --executor dask"),
    ],
)
def test_a_bad_scheduler_address_is_exit_2_before_any_work(args: list[str], words: str) -> None:
    from typer.testing import CliRunner

    from quadctl.cli import app

    sweep = "sweep={samples: 2, seed: 1, vary: {simulation.mismatch.mass_scale: {uniform: {low: 0.9, high: 1.1}}}}"
    from quadctl.config import default_study_path

    res = CliRunner().invoke(app, ["sweep", str(default_study_path()), "--set", sweep, *args])
    assert res.exit_code == 2, res.output
    assert words in res.stderr and "\n" not in res.stderr.strip()


def test_the_shipped_hexa_study_exports_to_px4(tmp_path: Path) -> None:
    # Its LQR drives six rotors; the nearest cascade's margins are at the wrench channels: listed, not paired.
    from typer.testing import CliRunner

    from quadctl.cli import app
    from quadctl.controllers.px4.params import parse_params

    out = tmp_path / "hexa.params"
    res = CliRunner().invoke(app, ["export", str(ROOT / "configs" / "hexa_lqr.yaml"), "--to", "px4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert parse_params(out.read_text()).values["CA_ROTOR_COUNT"] == 6
    assert "broken at different plant inputs" in " ".join(res.stderr.split())


@pytest.mark.parametrize(
    ("name", "text", "words"),
    [
        # 6 MB of flat keys took a minute to parse and was refused as an alias bomb; now refused by size.
        ("big.yaml", "name: x\n" + "".join(f"k{i}: {i}\n" for i in range(400_000)), "larger than the 1 MiB"),
        ("big.params", "MC_ROLL_P 6.5\n" * 400_000, "larger than the 4 MiB a parameter file may be"),
    ],
)
def test_oversized_inputs_are_refused_up_front(tmp_path: Path, name: str, text: str, words: str) -> None:
    from typer.testing import CliRunner

    from quadctl.cli import app

    path = tmp_path / name
    path.write_text(text)
    args = ["report", str(path)] if name.endswith(".yaml") else ["px4", "import", str(path), "--vehicle", "px4-quadx"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    assert words in res.stderr and str(path) in res.stderr and "\n" not in res.stderr.strip()


def test_an_oversized_set_value_is_refused() -> None:
    from typer.testing import CliRunner

    from quadctl.cli import app

    res = CliRunner().invoke(app, ["report", "--set", "name=" + "x" * (1 << 21)])
    assert res.exit_code == 2 and "larger than the 1 MiB" in res.stderr


def test_the_memory_budget_is_the_whole_reports() -> None:
    # 60 steps of 200 s: each run fits the 2 GiB budget alone, the report keeps all 60 (2.5 GiB).
    from typer.testing import CliRunner

    from quadctl.cli import app

    steps = "[" + ", ".join("{axis: x, size: 0.1}" for _ in range(60)) + "]"
    res = CliRunner().invoke(app, ["report", "--set", f"steps={steps}", "--set", "simulation.duration=200"])
    assert res.exit_code == 2, res.output
    assert "60 run(s) x 200,001 samples needs 2.5 GiB, over the 2 GiB budget" in res.stderr


@pytest.mark.parametrize("value", ["0_15", "1:30", "1_000.5"])
def test_yaml_numbers_are_yaml_1_2s(value: str) -> None:
    # PyYAML's YAML 1.1 read 0_15 as the octal 13, 1:30 as 90 (base 60) and 1_000.5 as 1000.5.
    from typer.testing import CliRunner

    from quadctl.cli import app

    res = CliRunner().invoke(app, ["report", "--set", f"simulation.duration={value}"])
    assert res.exit_code == 2 and "simulation.duration" in res.stderr and value in res.stderr, res.output
    from quadctl.validation import parse_yaml

    assert parse_yaml("a: 1e3\nb: 010\nc: 0x1F\nd: .inf", "x") == {"a": 1000.0, "b": 10, "c": 31, "d": math.inf}


@pytest.mark.parametrize(("override", "code"), [([], 0), (["--set", "simulation.mismatch.k_moment_scale=15"], 1)])
def test_the_verdict_survives_a_closed_stdout(override: list[str], code: int) -> None:
    """Issue 30, item 5: ``quadctl report >&-`` made every verdict exit 3."""
    import subprocess
    import sys

    cmd = [sys.executable, "-c", "from quadctl.cli import main; main()", "report", "--format", "json", *override]
    import os

    # The child starts with its fd 1 closed, as a shell's ``>&-`` leaves it.
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=600,
                          preexec_fn=lambda: os.close(1))  # fmt: skip
    assert proc.returncode == code, proc.stderr
    assert "internal error" not in proc.stderr and "Traceback" not in proc.stderr


def test_the_same_field_in_two_tune_options_is_refused() -> None:
    from typer.testing import CliRunner

    from quadctl.cli import app

    res = CliRunner().invoke(app, [
        "tune", str(ROOT / "configs" / "tuning" / "slow_lqr.yaml"),
        "--tune", "controller.bryson.max_state.position[0]:0.1:1",
        "--tune", "controller.bryson.max_state.position[0]:0.2:2", "--budget", "2",
    ])  # fmt: skip
    assert res.exit_code == 2
    assert "the same field is given twice" in res.stderr and "position[0]" in res.stderr


def test_loops_takes_a_study_path_as_load_study_does() -> None:
    import quadctl

    channels, closed = quadctl.loops(str(ROOT / "configs" / "hummingbird_lqr.yaml"))
    assert list(channels) == ["u1", "Mx", "My", "Mz"]
    assert closed.nstates > 0


def test_a_runtime_warning_reaches_the_user_as_one_line_without_a_source_path(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 30, item 5: numpy's RuntimeWarnings reached stderr with quadctl's source paths."""
    import sys
    import warnings

    import quadctl.study
    from quadctl.cli import main

    original = quadctl.study.Study.report

    def report(self: quadctl.study.Study) -> object:
        warnings.warn("overflow encountered\n in matmul", RuntimeWarning, stacklevel=1)
        return original(self)

    monkeypatch.setattr(quadctl.study.Study, "report", report)
    monkeypatch.setattr(sys, "argv", ["quadctl", "report", "--set", "steps=[]", "--format", "json"])
    with pytest.raises(SystemExit):
        main()
    err = capsys.readouterr().err
    assert "warning: RuntimeWarning: overflow encountered in matmul" in err
    assert "quadctl/" not in err and ".py" not in err
