"""The shipped presets say where their numbers come from; the Crazyflie is the vehicle measured on real flights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app

ROOT = Path(__file__).resolve().parents[1]
LOGS = ROOT / "tests" / "data" / "crazyflie-flights"
PRESETS = ROOT / "quadctl" / "presets"


@pytest.mark.parametrize("name", quadctl.preset_names())
def test_every_preset_states_its_sources_and_whether_its_motor_lag_is_measured(name: str) -> None:
    text = (PRESETS / f"{name}.yaml").read_text(encoding="utf-8")
    header = "\n".join(line for line in text.splitlines() if line.startswith("#"))
    v = quadctl.load_vehicle(name)
    assert v.spec.source
    assert "source" in header.lower() or "identif" in header.lower(), name
    # The lag is stated: measured, taken from a source, or ideal by choice.
    assert any(w in header.lower() for w in ("motor lag", "motor response", "motor time constant", "t_tau")), name


#: The identification is least squares over ~1e5 samples through BLAS, whose summation order differs
#: between machines (another machine gave the inertia 2e-13 relative away): equal to 1e-9 relative,
#: far above that round-off and far below any figure the preset's header quotes (4 digits).
_ROUND_OFF = 1e-9


def _same(fresh: object, shipped: object, key: str) -> None:
    """Equal, numbers to ``_ROUND_OFF`` relative (strings, names and the structure exactly)."""
    if isinstance(fresh, dict) and isinstance(shipped, dict):
        assert fresh.keys() == shipped.keys(), key
        for k in fresh:
            _same(fresh[k], shipped[k], f"{key}.{k}")
    elif isinstance(fresh, list) and isinstance(shipped, list):
        assert len(fresh) == len(shipped), key
        for i, (a, b) in enumerate(zip(fresh, shipped, strict=True)):
            _same(a, b, f"{key}[{i}]")
    elif isinstance(fresh, float) or isinstance(shipped, float):
        assert fresh == pytest.approx(shipped, rel=_ROUND_OFF, abs=0.0), key
    else:
        assert fresh == shipped, key


def test_the_crazyflie_preset_is_what_quadctl_identify_gives_on_the_real_logs(tmp_path: Path) -> None:
    """Re-derive the preset with the command its header quotes: every number equal to its file."""
    out = tmp_path / "crazyflie.yaml"
    logs = [str(LOGS / n) for n in ("log10", "log15", "log16")]
    res = CliRunner().invoke(
        app, ["identify", *logs, "--mass", "0.027", "--name", "crazyflie", "-o", str(out), "--no-progress"]
    )
    assert res.exit_code == 0, res.output
    fresh = yaml.safe_load(out.read_text())
    shipped = yaml.safe_load((PRESETS / "crazyflie.yaml").read_text())
    keys = ("mass", "inertia", "k_thrust", "k_moment", "rotor_speed", "motor_time_constant", "thrust_curve", "rotors")
    keys += ("uncertainty",)
    for key in keys:
        _same(fresh[key], shipped[key], key)
    v = quadctl.load_vehicle("crazyflie")
    # Eschmann et al. (2024) measure T_m = 0.072 s on these flights.
    assert v.motor_time_constant == pytest.approx(0.072, rel=0.05)
    assert v.mass == 0.027
    # The thrust at the hover trim carries the weight (the curve is the identified one).
    np.testing.assert_allclose(v.mixer @ v.hover_thrusts, [v.weight, 0, 0, 0], atol=1e-12)


def test_the_old_crazyflie_numbers_are_kept_under_their_own_name() -> None:
    old = quadctl.load_vehicle("crazyflie_rotorpy")
    assert old.motor_time_constant == 0.0 and old.mass == 0.030  # RotorPy crazyflie_params.py
    assert "RotorPy" in old.spec.source


def test_a_preset_is_parsed_once_and_each_caller_gets_its_own_copy() -> None:
    """The parsed preset is kept for the process (a tuner built one vehicle per candidate, parsing the
    Crazyflie's file each time); editing the mapping one call returned changes neither the next call's nor
    the vehicle built from the name."""
    from quadctl.vehicle import vehicle_mapping

    first = vehicle_mapping("crazyflie")
    mass = first["mass"]
    first["mass"] = 2 * mass
    first["rotors"].clear()
    again = vehicle_mapping("crazyflie")
    assert again["mass"] == mass and again["rotors"]
    assert quadctl.load_vehicle("crazyflie").mass == mass
    assert yaml.safe_load((Path(quadctl.__file__).parent / "presets" / "crazyflie.yaml").read_text()) == again
