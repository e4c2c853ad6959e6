"""Export to PX4 keeps what quadctl does not design (filters, limits) and measures what that changes."""

from __future__ import annotations

import math
from pathlib import Path

from typer.testing import CliRunner

import quadctl
from quadctl.bridge.px4 import KEPT, export_px4
from quadctl.cli import app
from quadctl.controllers.px4.params import DEFAULTS, parse_params, read_params

ROOT = Path(__file__).resolve().parents[1]
SPLIT = ROOT / "configs" / "px4_pd_split.yaml"
runner = CliRunner()


def test_the_filters_and_limits_are_px4s_defaults_never_zero_silently(tmp_path: Path) -> None:
    out = tmp_path / "t.params"
    res = runner.invoke(app, ["export", str(SPLIT), "--to", "px4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    written = parse_params(out.read_text()).values
    for name in KEPT:
        assert written[name] == DEFAULTS[name][0], name
    assert written["IMU_GYRO_CUTOFF"] == 40 and written["IMU_DGYRO_CUTOFF"] == 30
    assert "filters kept at PX4's defaults (IMU_GYRO_CUTOFF 40 Hz" in res.stderr
    assert "PX4's cascade does NOT reproduce the study's linear loop exactly" in res.stderr
    assert "study -> exported tune, flown in quadctl:" in res.stderr


def test_a_base_tunes_filters_and_limits_are_kept_and_every_change_from_it_listed(tmp_path: Path) -> None:
    base_path = ROOT / "tests" / "data" / "px4-logs" / "sample_px4_events.ulg"
    base = read_params(base_path)
    ex = export_px4(quadctl.load_study(SPLIT), base=base)
    for name in KEPT:
        assert ex.params[name] == base.get(name), name
    changed = next(n for n in ex.notes if n.startswith("changed from the base tune:"))
    # The design's gains replace the log's; each change is listed with both values.
    assert f"MC_ROLLRATE_P {base.get('MC_ROLLRATE_P'):g} -> {ex.params['MC_ROLLRATE_P']:g}" in changed
    assert "IMU_GYRO_CUTOFF" not in changed  # kept, so unchanged


def test_the_z_integral_difference_is_measured_with_both_step_responses() -> None:
    # The split cascade integrates the z position error; PX4 integrates the velocity error. The poles are the
    # same (decay rate 0.06249 1/s both), the step is not: measured 6.03 % overshoot and not settled in 10 s
    # for the study against 0 % and 2.58 s for the exported tune.
    ex = export_px4(quadctl.load_study(SPLIT), filters="off")
    assert ex.original is not None and ex.px4 is not None
    assert math.isclose(ex.original.decay_rate_1_s, ex.px4.decay_rate_1_s, rel_tol=1e-6)
    z = next(i for i, s in enumerate(ex.original.steps) if s.step.axis == "z")
    a, b = ex.original.steps[z].nonlinear, ex.px4.steps[z].nonlinear
    assert a is not None and b is not None
    assert a.metrics.overshoot > 5 and b.metrics.overshoot < 1
    assert a.metrics.settling_time is None and b.metrics.settling_time is not None
    line = next(d for d in ex.differences() if d.startswith("z step"))
    assert "settling not settled -> 2.58 s" in line and "overshoot 6.03 % -> 0 %" in line
    assert any("a step's zeros differ" in n for n in ex.notes)


def test_export_options_only_with_px4() -> None:
    res = runner.invoke(app, ["export", "--to", "yaml", "--filters", "off"])
    assert res.exit_code == 2 and "--filters" in res.stderr
    res = runner.invoke(app, ["export", str(SPLIT), "--to", "px4", "--filters", "maybe"])
    assert res.exit_code == 2 and "keep or off" in res.stderr
