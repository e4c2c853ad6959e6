"""``quadctl crazyflie import`` and ``quadctl export --to crazyflie`` (issue 33, item 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app

TUNE = {"pid_rate.roll_kd": 3.0, "velCtlPid.vxKp": 20.0, "posCtlPid.thrustBase": 37000, "pid_attitude.yaw_kd": 0.5}


def _run(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.output


def _eigenvalues(study: quadctl.Study) -> np.ndarray:
    ev = study.report().eigenvalues
    return ev[np.lexsort((ev.imag, ev.real))]


@pytest.mark.parametrize("suffix", [".txt", ".json", ".yaml"])
def test_exported_parameters_reimported_give_the_same_closed_loop(tmp_path: Path, suffix: str) -> None:
    src = tmp_path / "tuned.yaml"
    study = {"name": "tuned", "vehicle": "crazyflie", "controller": {"type": "crazyflie", "params": TUNE}, "steps": []}
    src.write_text(yaml.safe_dump(study))
    out = tmp_path / f"params{suffix}"
    code, text = _run("export", str(src), "--to", "crazyflie", "-o", str(out))
    assert code == 0, text
    back = tmp_path / "back.yaml"
    code, text = _run("crazyflie", "import", str(out), "-o", str(back))
    assert code == 0, text
    data = yaml.safe_load(back.read_text())
    assert data["controller"]["type"] == "crazyflie"
    # Every modelled parameter is written, so every one comes back from the file.
    assert len(data["controller"]["params"]) == len(quadctl.controllers.crazyflie.DEFAULTS)
    a = _eigenvalues(quadctl.load_study(src, overrides=["steps=[]"]))
    b = _eigenvalues(quadctl.load_study(back, overrides=["steps=[]"]))
    assert a.shape == b.shape
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


def test_the_text_list_reads_comments_separators_and_sets_aside_other_groups(tmp_path: Path) -> None:
    f = tmp_path / "dump.txt"
    f.write_text(
        "# cfclient dump\npid_rate.roll_kd 3.0\npid_rate.pitch_kd = 3\nled.bitmask: 0\nstabilizer.controller 1\n"
    )
    code, text = _run("crazyflie", "import", str(f))
    assert code == 0, text
    assert "set aside: 2 parameters of groups the PID cascade does not read (led, stabilizer)" in text
    body = yaml.safe_load(text[text.index("# Imported") :])
    assert body["controller"]["params"] == {"pid_rate.pitch_kd": 3.0, "pid_rate.roll_kd": 3.0}


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        (
            "a.txt",
            "pid_rate.roll_kpp 3\npid_rate.yaw_kq 1\n",
            "pid_rate.roll_kpp (did you mean pid_rate.roll_kp?), pid_rate.yaw_kq",
        ),
        ("b.txt", "pid_rate.roll_kp fast\n", "b.txt: pid_rate.roll_kp: must be a number"),
        ("c.txt", "garbage here now\n", "c.txt:1: expected 'group.name value'"),
        ("d.json", "{not json", "d.json:1: not JSON"),
        ("e.yaml", "pid_rate:\n  roll_kd: [1]\n", "e.yaml: pid_rate.roll_kd: must be a number"),
        ("f.txt", "stabilizer.controller 2\n", "is 2 (Mellinger)"),
        ("g.txt", "posCtlPid.thrustBase 70000\n", "must be a whole number in [0, 65535]"),
        ("h.json", "[1, 2]", "must be a mapping"),
    ],
)
def test_every_bad_input_is_exit_2_and_one_line(tmp_path: Path, name: str, content: str, words: str) -> None:
    f = tmp_path / name
    f.write_text(content)
    code, text = _run("crazyflie", "import", str(f))
    assert code == 2
    assert len(text.strip().splitlines()) == 1, text
    assert words in text


def test_a_missing_file_is_exit_2(tmp_path: Path) -> None:
    code, text = _run("crazyflie", "import", str(tmp_path / "none.txt"))
    assert code == 2 and "cannot read the parameter list" in text and len(text.strip().splitlines()) == 1


@pytest.mark.parametrize(("kind", "words"), [("lqr", "full-state law"), ("pd_cascade", "another cascade")])
def test_a_law_the_firmware_cannot_run_points_at_the_c_header(tmp_path: Path, kind: str, words: str) -> None:
    study = {
        "lqr": None,
        "pd_cascade": str(Path(__file__).resolve().parents[1] / "configs" / "crazyflie_pd_cascade.yaml"),
    }[kind]
    code, text = _run("export", *([study] if study else []), "--to", "crazyflie")
    assert code == 2 and words in text and "--to c-header" in text
    assert len(text.strip().splitlines()) == 1
