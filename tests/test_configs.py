"""Every shipped study gives the verdict and exit code that configs/README.md states for it."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from quadctl.cli import app

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
runner = CliRunner()
_ROW = re.compile(
    r"^\| `(?P<path>[^`]+)` \| `(?P<vehicle>[^`]+)` \| (?P<lag>[0-9.]+)(?: \(flown (?P<flown>[0-9.]+)\))? \| "
    r"(?P<what>.+?) \| (?P<verdict>stable|marginal|unstable) \| (?P<exit>[012]) \|$"
)


def _rows() -> dict[str, re.Match[str]]:
    rows = {}
    for line in (CONFIGS / "README.md").read_text(encoding="utf-8").splitlines():
        m = _ROW.match(line.strip())
        if m:
            rows[m["path"]] = m
    return rows


def _table() -> dict[str, tuple[str, int]]:
    return {path: (m["verdict"], int(m["exit"])) for path, m in _rows().items()}


TABLE = _table()
# The Crazyflie LQR study is the bundled default (`quadctl report` with no study); the table lists it
# by its path inside the package, relative to configs/.
BUNDLED = "../quadctl/studies/default.yaml"
STUDIES = sorted(
    [BUNDLED, *(p.relative_to(CONFIGS).as_posix() for p in CONFIGS.rglob("*.yaml") if p.parent.name != "vehicles")]
)


def test_the_table_lists_every_shipped_study() -> None:
    assert set(TABLE) == set(STUDIES)


@pytest.mark.parametrize("study", STUDIES)
def test_the_table_says_the_vehicle_each_study_flies_and_its_motor_lag(study: str) -> None:
    """configs/README.md's vehicle and motor-lag columns are the study's own (and the flown lag where the
    study's mismatch changes it)."""
    import quadctl
    from quadctl.vehicle import load_vehicle

    row = _rows()[study]
    st = quadctl.load_study(CONFIGS / study)
    v = load_vehicle(st.spec.vehicle, base_dir=st.base_dir)
    assert row["vehicle"] == v.name
    assert float(row["lag"]) == pytest.approx(1e3 * v.motor_time_constant, abs=0.05)
    mm = st.spec.simulation.mismatch
    flown = None if mm is None else mm.motor_time_constant
    if row["flown"] is None:
        assert flown is None or flown == v.motor_time_constant
    else:
        assert flown is not None and float(row["flown"]) == pytest.approx(1e3 * flown, abs=0.05)


@pytest.mark.parametrize("study", STUDIES)
def test_a_study_on_ideal_motors_says_so_in_its_first_line(study: str) -> None:
    """Ideal motors are no real Crazyflie: a study that flies them is about them, and its first line says so."""
    import quadctl

    st = quadctl.load_study(CONFIGS / study)
    if st.spec.vehicle != "crazyflie_rotorpy":
        return
    first = (CONFIGS / study).read_text().splitlines()[0].lower()
    assert first.startswith("#") and ("ideal motors" in first or "ideal-motor" in first), first


@pytest.mark.parametrize("study", STUDIES)
def test_shipped_study_verdict_and_exit_code(study: str) -> None:
    verdict, code = TABLE[study]
    res = runner.invoke(app, ["report", str(CONFIGS / study), "--format", "json"])
    assert res.exit_code == code, res.output[-500:]
    assert json.loads(res.stdout)["verdict"] == verdict


def _strings(node: Any, path: str = "") -> list[tuple[str, str]]:
    if isinstance(node, dict):
        return [x for k, v in node.items() for x in _strings(v, f"{path}.{k}" if path else str(k))]
    if isinstance(node, list):
        return [x for i, v in enumerate(node) for x in _strings(v, f"{path}[{i}]")]
    return [(path, node)] if isinstance(node, str) else []


@pytest.mark.parametrize("study", [*STUDIES, "vehicles/hexa.yaml"])
def test_numbers_read_as_numbers_under_yaml_1_1(study: str) -> None:
    # PyYAML is a YAML 1.1 loader: there `1.0e4` (no sign in the exponent) is a string.
    data = yaml.safe_load((CONFIGS / study).read_text(encoding="utf-8"))
    for path, text in _strings(data):
        try:
            float(text)
        except ValueError:
            continue
        pytest.fail(f"{study}: {path} = {text!r} reads as a string under YAML 1.1")


@pytest.mark.parametrize(("change", "path", "kind"), [
    ({"controller": {"type": "lqr", "Q": [1] * 12, "R": [1] * 4, "rate_hz": 100, "Qx": 1}}, "controller.Qx", "unknown"),
    ({"simulation": {"duration": -1.0}}, "simulation.duration", "invalid"),
    ({"simulation": {"mismatch": {"mass_scale": 0}}}, "simulation.mismatch.mass_scale", "invalid"),
    ({"vehicle": "without mass"}, "vehicle.mass", "missing"),
    ({"vehicle": None}, "vehicle", "missing"),
])  # fmt: skip
def test_a_config_error_says_what_kind_of_mistake_it_is(change: dict[str, Any], path: str, kind: str) -> None:
    """Callers react to ``ConfigError.kind`` (the sweep tells a misspelt field from a bad draw by it), never
    to the message's words; a record validated inside the document keeps its kind and gets the full path."""
    import quadctl

    data = yaml.safe_load((ROOT / "quadctl" / "studies" / "default.yaml").read_text())
    for key, value in change.items():
        if value is None:
            data.pop(key)
        elif value == "without mass":
            data[key] = {k: v for k, v in quadctl.load_vehicle("crazyflie").to_dict().items() if k != "mass"}
        elif isinstance(value, dict) and isinstance(data.get(key), dict) and key != "controller":
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    with pytest.raises(quadctl.ConfigError) as info:
        quadctl.load_study(data)
    assert (info.value.path, info.value.kind) == (path, kind), str(info.value)
