"""What a sweep may vary, and every draw checked (the first invalid one is exit 2); --only's printed
commands reproduce the sample."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from quadctl.cli import app
from quadctl.config import default_study_path

runner = CliRunner()


def _study(tmp_path: Path, vary: dict[str, object], samples: int = 20) -> Path:
    data = yaml.safe_load(default_study_path().read_text())
    data["sweep"] = {"samples": samples, "seed": 1, "vary": vary}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize(
    ("vary", "words"),
    [
        # Was silently ignored ("PASS 20/20", exit 0).
        ({"requirements.min_damping": {"uniform": {"low": 0.9, "high": 0.99}}}, "is not a field a sweep varies"),
        # Marked every sample invalid and printed "PASS: 0 of 20", exit 0.
        ({"steps[0].size": {"uniform": {"low": 0.1, "high": 1.0}}}, "is not a field a sweep varies"),
        ({"simulation.duration": {"uniform": {"low": 1.0, "high": 2.0}}}, "is not a field a sweep varies"),
        # Sample 0 draws a valid mass scale; a later sample draws a negative one.
        ({"simulation.mismatch.mass_scale": {"normal": {"mean": 0.3, "std": 0.5}}}, "which is not valid there"),
    ],
)
def test_fields_outside_the_world_and_invalid_draws_are_exit_2(
    tmp_path: Path, vary: dict[str, object], words: str
) -> None:
    res = runner.invoke(app, ["sweep", str(_study(tmp_path, vary))])
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "\n" not in line and f"sweep.vary.{next(iter(vary))}" in line and words in line, line
    if "not valid there" in words:
        assert "sample " in line and "sample 0 " not in line  # the first invalid sample is named


def test_a_world_draw_is_checked_where_its_world_is_built_on_every_executor(tmp_path: Path) -> None:
    """A world draw is checked where a worker builds the world (once per sample, not again up front):
    the first invalid sample ends the sweep with the same ConfigError in-process and on the pool, whose
    tasks after it are dropped; every earlier draw is one the vehicle can hover in."""
    import quadctl
    from quadctl.errors import ConfigError
    from quadctl.explore.sweep import sweep
    from quadctl.sim.options import Mismatch, flown_plant

    # A 25 % mass spread leaves about one draw in forty outside what the Crazyflie can hover at.
    vary = {"simulation.mismatch.mass_scale": {"normal": {"mean": 1.0, "std": 0.25}}}
    study = quadctl.load_study(_study(tmp_path, vary, samples=400))
    errors, done = [], []
    for kw in ({}, {"executor": "process", "workers": 2}):
        with pytest.raises(ConfigError) as info:
            sweep(study, progress=lambda d, n: done.append(d), **kw)
        errors.append(info.value)
    assert errors[0].path == errors[1].path == "sweep.vary.simulation.mismatch.mass_scale"
    assert str(errors[0]) == str(errors[1]) and "; bound the distribution" in str(errors[0])
    first = int(str(errors[0]).split("sample ", 1)[1].split(" ", 1)[0])
    assert 0 < first < 200 and max(done, default=0) < 400
    spec = study.spec.sweep
    assert spec is not None
    for i in range(first):
        flown_plant(study.setup.plant, Mismatch(mass_scale=spec.values(i)["simulation.mismatch.mass_scale"]))
    with pytest.raises(ConfigError):
        flown_plant(study.setup.plant, Mismatch(mass_scale=spec.values(first)["simulation.mismatch.mass_scale"]))


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--workers", "0"], "--workers: must be a whole number from 1 to 1024"),
        (["--workers", "-3"], "--workers: must be a whole number from 1 to 1024"),
        (["--workers", "100000"], "--workers: must be a whole number from 1 to 1024"),
        (["--chunk-size", "0"], "--chunk-size: must be a whole number from 1"),
    ],
)
def test_nonsense_worker_and_chunk_counts_are_exit_2(tmp_path: Path, args: list[str], words: str) -> None:
    study = _study(tmp_path, {"simulation.mismatch.mass_scale": {"uniform": {"low": 0.95, "high": 1.05}}}, 4)
    res = runner.invoke(app, ["sweep", str(study), "--executor", "process", *args])
    assert res.exit_code == 2 and words in res.stderr, res.output


def test_workers_are_bounded_by_cpus_and_samples(tmp_path: Path) -> None:
    import os

    study = _study(tmp_path, {"simulation.mismatch.mass_scale": {"uniform": {"low": 0.95, "high": 1.05}}}, 2)
    res = runner.invoke(app, ["sweep", str(study), "--executor", "process", "--workers", "64", "--format", "json"])
    assert res.exit_code in (0, 1), res.output
    assert json.loads(res.stdout)["executor"]["workers"] == min(2, os.cpu_count() or 1)


def test_only_prints_commands_that_reproduce_the_samples_verdict(tmp_path: Path) -> None:
    # The study has no initial_offset: the printed --set 'simulation.initial_offset.position[0]=...' used to fail
    # ("'0' is not an index of a list of 0").
    vary = {
        "simulation.initial_offset.position[0]": {"uniform": {"low": -0.5, "high": 0.5}},
        "simulation.mismatch.mass_scale": {"normal": {"mean": 1.0, "std": 0.05}},
    }
    study = _study(tmp_path, vary)
    one = runner.invoke(app, ["sweep", str(study), "--only", "3", "--format", "json"])
    assert one.exit_code in (0, 1), one.output
    sample = json.loads(one.stdout)
    text = runner.invoke(app, ["sweep", str(study), "--only", "3"]).stdout
    command = next(line for line in text.splitlines() if line.startswith("its steps as a single study:"))
    args = shlex.split(command.split(":", 1)[1])[2:]  # after "quadctl report"
    rep = runner.invoke(app, ["report", *args, "--format", "json"])
    assert rep.exit_code in (0, 1), rep.output
    report = json.loads(rep.stdout)
    assert report["verdict"] == sample["linear"]["verdict"]
    pm = min(m["phase_margin_deg"] for m in report["margins"].values())
    assert pm == pytest.approx(sample["linear"]["phase_margin_deg"], abs=1e-6)
    assert report["passed"] == sample["success"]  # this sample's recovery is fine, so the two agree


def test_a_truncated_normal_with_no_mass_inside_its_bounds_is_refused_not_a_constant() -> None:
    """Issue 30, item 5: it silently became the clamped mean on every sample."""
    from pathlib import Path

    from typer.testing import CliRunner

    from quadctl.cli import app

    root = Path(__file__).resolve().parents[1]
    vary = "{simulation.mismatch.mass_scale: {normal: {mean: 1.0, std: 0.01, low: 2.0, high: 3.0}}}"
    res = CliRunner().invoke(app, ["sweep", str(root / "configs" / "hummingbird_lqr.yaml"),
                                   "--set", f"sweep={{samples: 4, seed: 1, vary: {vary}}}"])  # fmt: skip
    assert res.exit_code == 2, res.output
    assert "simulation.mismatch.mass_scale.normal" in res.stderr and "probability 0 inside [2, 3]" in res.stderr


def test_a_thin_truncation_draws_inside_its_bounds_by_the_inverse_cdf() -> None:
    """Probability 3e-5 inside [1.4, 1.5] for N(1, 0.1): redrawing would almost never land; every draw
    is inside the bounds, from the same law (its mean is the truncated normal's)."""
    import numpy as np
    from scipy.stats import truncnorm

    from quadctl.distributions import Distribution

    d = Distribution.model_validate({"normal": {"mean": 1.0, "std": 0.1, "low": 1.4, "high": 1.5}})
    rng = np.random.default_rng(5)
    draws = np.array([d.draw(rng, "simulation.mismatch.mass_scale", 0) for _ in range(400)])
    assert draws.min() > 1.4 and draws.max() < 1.5
    expected = truncnorm.mean(4.0, 5.0, loc=1.0, scale=0.1)
    assert abs(draws.mean() - expected) < 4 * draws.std() / np.sqrt(len(draws))
