"""Monte Carlo sweeps, region of attraction and tuning."""

from __future__ import annotations

import itertools
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app
from quadctl.explore.executors import BLAS_THREADS
from quadctl.explore.results import wilson
from quadctl.explore.roa import parse_axis, region_of_attraction
from quadctl.explore.sweep import sweep
from quadctl.explore.tune import parse_tune_field, tune

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
MASS = "simulation.mismatch.mass_scale"


def _study(vary: str, samples: int = 24, extra: tuple[str, ...] = ()) -> quadctl.Study:
    # The default study (LQR, no integral action) with a z-offset requirement: a heavier or lighter
    # vehicle hovers off its set-point in proportion to its mass error.
    return quadctl.load_study(
        overrides=[
            "steps=[{axis: z, size: 0.5}]",
            "requirements.max_steady_state_error=0.02",
            f"sweep={{samples: {samples}, seed: 7, vary: {{{vary}}}}}",
            *extra,
        ]
    )


def test_zero_spread_reproduces_the_nominal_report_exactly() -> None:
    study = _study(f"{MASS}: {{normal: {{mean: 1.0, std: 0.0}}}}", samples=3)
    rep = study.report()
    res = sweep(study)
    nominal = rep.steps[0]
    for s in res.samples:
        assert s.success
        run = s.runs[1]  # runs[0] is the recovery from the initial offset
        m = nominal.nonlinear.metrics
        assert run.settling_time == m.settling_time
        refs = {
            "overshoot": m.overshoot,
            "final_error": m.steady_state_error,
            "peak_tilt_deg": nominal.nonlinear.peak_tilt_deg,
            "peak_thrust": nominal.nonlinear.peak_thrust,
            "saturation": nominal.nonlinear.saturation,
        }
        for key, ref in refs.items():
            assert abs(getattr(run, key) - ref) <= 1e-12, key
        assert s.linear.phase_margin_deg == pytest.approx(min(c.phase_margin_deg for c in rep.margins), rel=1e-12)


def test_success_rate_falls_as_the_mass_spread_grows() -> None:
    rates = []
    for std in (0.0, 0.1, 0.2, 0.4):
        # Truncated at half the mass: a lighter Crazyflie cannot hover at its minimum thrust, a world the
        # sweep refuses up front (exit 2) rather than counts.
        res = sweep(_study(f"{MASS}: {{normal: {{mean: 1.0, std: {std}, low: 0.5}}}}", samples=40))
        rates.append(res.success_rate)
    assert rates[0] == 1.0
    assert all(a >= b for a, b in itertools.pairwise(rates)), rates
    assert rates[-1] < rates[1], rates
    # With integral action the same spread passes: LQI removes the offset a mass error leaves.
    lqi = quadctl.load_study(
        ROOT / "configs" / "crazyflie_lqi.yaml",
        overrides=[
            "requirements.max_steady_state_error=0.02",
            "sweep={samples: 20, seed: 7, vary: {" + MASS + ": {normal: {mean: 1.0, std: 0.2}}}}",
        ],
    )  # fmt: skip
    assert sweep(lqi).success_rate > rates[2]


def test_wilson_interval_matches_its_closed_form() -> None:
    # Wilson (1927): 8 of 10 at 95 % is [0.4902, 0.9433] (as in Agresti and Coull 1998, table 1 style).
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)


def _body(study: quadctl.Study, **kw: object) -> dict:
    """A sweep's JSON without what may differ between executors (``executor``, ``timing``)."""
    d = sweep(study, **kw).to_dict()
    d.pop("executor")
    d.pop("timing")
    return d


def test_same_seed_gives_identical_json_on_every_executor() -> None:
    pytest.importorskip("distributed")
    study = _study(f"{MASS}: {{normal: {{mean: 1.0, std: 0.15}}}}, simulation.delay_steps: {{choice: [0, 1, 2]}}",
                   samples=16)  # fmt: skip

    local = _body(study)
    assert _body(study, chunk_size=3) == local
    assert _body(study, executor="process", workers=2, chunk_size=5) == local
    assert _body(study, executor="dask", workers=2, chunk_size=4) == local  # a LocalCluster, started and closed here
    assert json.dumps(local, sort_keys=True) == json.dumps(_body(study, chunk_size=16), sort_keys=True)


def test_a_chunk_flown_beside_its_analysis_gives_what_one_flown_after_it_gives() -> None:
    """In-process, the chunks' compiled flights fly in a thread a chunk ahead of their analysis, and each
    step's linear tail is computed for a run that flies to its end; a pool worker flies after the
    analysis. The JSON is the same, also where runs end early (a velocity bound most steps break: their
    tails are computed again from where they ended), and with one sample a chunk (each chunk measured
    while the next flies into the same recording buffers)."""
    study = _study(f"{MASS}: {{normal: {{mean: 1.0, std: 0.3, low: 0.6, high: 1.4}}}}", samples=6,
                   extra=("simulation.duration=2", "simulation.bounds.velocity=0.9"))  # fmt: skip
    local = sweep(study)
    assert sum(s.status == "diverged" for s in local.samples) >= 3, [s.status for s in local.samples]
    assert any(s.status == "ok" for s in local.samples)
    pooled = sweep(study, executor="process", workers=2, chunk_size=2)
    assert repr(pooled.samples) == repr(local.samples)  # every figure of every run, to the last digit
    assert repr(sweep(study, chunk_size=1).samples) == repr(local.samples)


def test_a_local_dask_worker_is_set_up_like_a_pool_worker() -> None:
    """A LocalCluster worker forked from this process inherits its BLAS threads (the environment the
    cluster passes is read only by a fresh interpreter): the setup run on each worker makes BLAS
    single-threaded and the distributed logger quiet. Run in a fresh process, so that process's BLAS
    starts with its default thread count."""
    code = (
        "import logging, numpy; from threadpoolctl import threadpool_info;"
        "from quadctl.explore.executors import dask_worker_setup; dask_worker_setup();"
        "print(max(i['num_threads'] for i in threadpool_info()), logging.getLogger('distributed').level)"
    )
    env = {k: v for k, v in os.environ.items() if k not in BLAS_THREADS}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.split() == ["1", str(logging.CRITICAL)]


def test_a_worker_reusing_its_buffers_over_many_chunks_gives_the_same_json() -> None:
    """A pool worker evaluates several chunks per task with one set of recording buffers (the last
    chunk smaller than the others): the result is the in-process one."""
    from quadctl.explore.executors import split_tasks as _tasks

    study = _study(f"{MASS}: {{normal: {{mean: 1.0, std: 0.3}}}}", samples=43)
    # chunk_size 2: 22 chunks, the last of one sample, in tasks of two chunks.
    chunks = [list(range(a, min(43, a + 2))) for a in range(0, 43, 2)]
    assert [len(t) for t in _tasks(chunks, 1)] == [2] * 11 and len(chunks[-1]) == 1

    local = _body(study)
    assert 0 < local["success_rate"] < 1, "the spread must make some samples fail"
    assert _body(study, executor="process", workers=1, chunk_size=1) == local
    assert _body(study, executor="process", workers=1, chunk_size=2) == local


def test_one_sample_reruns_alone_exactly() -> None:
    study = _study(f"{MASS}: {{uniform: {{low: 0.7, high: 1.3}}}}", samples=12)
    full = sweep(study)
    one = sweep(study, only=[7])
    assert one.samples[0] == full.samples[7]
    section = "sweep={samples: 5, vary: {" + MASS + ": {uniform: {low: 0.9, high: 1.1}}}}"
    res = runner.invoke(
        app, ["sweep", str(ROOT / "configs" / "crazyflie_lqr_robust.yaml"), "--only", "3", "--set", section]
    )
    assert res.exit_code in (0, 1) and "quadctl report" in res.stdout and "--set" in res.stdout


def test_region_of_attraction_of_the_crazyflie_lqr() -> None:
    study = quadctl.load_study()  # the bundled Crazyflie LQR study
    res = region_of_attraction(study, parse_axis("tilt_deg:0:175:8", "--x"), parse_axis("rate_deg_s:0:3000:6", "--y"))
    assert res.recovered[0, :2].all()  # small tilt, no rate: recovers
    assert not res.recovered[0, -1]  # upside down: does not
    assert "saturated" in set(res.status.ravel())
    # The linear estimate is inside the simulated recover region (and far more conservative).
    assert res.lyapunov_inside.any() or res.lyapunov_level > 0
    assert np.all(res.recovered[res.lyapunov_inside])
    d = res.to_dict()
    assert {"x", "y", "recovered", "status"} <= set(d["cells"][0]) and len(d["boundary"]) == 8


def test_tune_turns_a_failing_study_into_a_passing_one(tmp_path: Path) -> None:
    path = ROOT / "configs" / "tuning" / "slow_lqr.yaml"
    study = quadctl.load_study(path)
    before = study.report()
    assert not before.passed and any(r.name == "max_settling_time_s" and not r.passed for r in before.requirements)
    fields = [parse_tune_field(f, study) for f in ("controller.bryson.max_state.position[0]",
                                                    "controller.bryson.max_state.position[2]")]  # fmt: skip
    res = tune(study, fields, budget=60)
    assert res.after.passed and res.evaluations <= 61
    out = res.write(tmp_path / "tuned.yaml")
    again = quadctl.load_study(out).report()
    assert again.passed
    assert [s.nonlinear.metrics.settling_time for s in again.steps] == [
        s.nonlinear.metrics.settling_time for s in res.after.steps
    ]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--set", "sweep={vary: {simulation.mismatch.mass_scale: {gaussian: {mean: 1}}}}"], "unknown key 'gaussian'"),
        (["--set", "sweep={vary: {simulation.mismatch.mass_scale: {normal: {mean: 1, std: -0.1}}}}"], "std"),
        (["--set", "sweep={vary: {simulation.mismatch.mass_scale: {uniform: {low: 2, high: 1}}}}"], "low must be"),
        (["--set", "sweep={vary: {simulation.mismatch.nothing: {uniform: {low: 1, high: 2}}}}"],
         "sweep.vary.simulation.mismatch.nothing"),
        (["--set", "sweep={samples: 0, vary: {simulation.delay_steps: {choice: [0]}}}"], "sweep.samples"),
        (["--set", "sweep={samples: 1000000000, vary: {simulation.delay_steps: {choice: [0]}}}"], "sweep.samples"),
        (["--set", "sweep={vary: {simulation.delay_steps: {choice: []}}}"], "choice"),
        (["--set", "sweep={vary: {simulation.delay_steps: {grid: {low: 0, high: 2, n: 0}}}}"], "n"),
    ],
)  # fmt: skip
def test_bad_sweep_input_is_one_line(args: list[str], words: str) -> None:
    res = runner.invoke(app, ["sweep", str(ROOT / "configs" / "crazyflie_lqr_robust.yaml"), *args])
    assert res.exit_code == 2, (res.output, res.exception)
    err = res.stderr.strip()
    assert err.count("\n") == 0 and words in err, err


def test_bad_roa_and_tune_input_is_one_line() -> None:
    study = str(ROOT / "configs" / "tuning" / "slow_lqr.yaml")
    for args, words in (
        (["roa", study, "--x", "tilt_deg:0:80:0", "--y", "rate_deg_s:0:1:2"], "empty"),
        (["roa", study, "--x", "spin:0:80:3", "--y", "rate_deg_s:0:1:2"], "unknown variable"),
        (["tune", study, "--tune", "controller.bryson.nothing[0]"], "--tune"),
        (["tune", study, "--tune", "controller.rate_hz:5:1"], "LOW < HIGH"),
        (["sweep", study], "sweep"),
    ):
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        assert res.stderr.strip().count("\n") == 0 and words in res.stderr, res.stderr


def test_a_noisy_sweep_does_not_depend_on_its_chunks() -> None:
    # crazyflie_lqr_robust.yaml flies with seeded sensor noise: each sample draws from its own stream.
    study = quadctl.load_study(
        ROOT / "configs" / "crazyflie_lqr_robust.yaml",
        overrides=["sweep={samples: 6, seed: 3, vary: {" + MASS + ": {uniform: {low: 1.0, high: 1.2}}}}"],
    )
    assert _body(study, chunk_size=6) == _body(study, chunk_size=2)
    assert sweep(study, only=[4]).samples[0] == sweep(study).samples[4]


def test_a_samples_document_is_its_own_copy() -> None:
    """Each sample sets its values into a copy of the study's document; the copy shares no dict or list
    with the original (or one sample's values would leak into the next)."""
    from quadctl.config import set_path
    from quadctl.explore.samples import copy_json as _copy_json

    base = quadctl.load_study().spec.model_dump(mode="json", exclude_none=True)
    doc = _copy_json(base)
    assert doc == base
    set_path(doc, "simulation.initial_offset.attitude_deg[0]", 12.0)
    set_path(doc, "controller.bryson.max_state.position[1]", 0.5)
    assert base == quadctl.load_study().spec.model_dump(mode="json", exclude_none=True)
    assert doc != base


def test_the_adaptive_boundary_is_within_one_grid_step_of_the_grids_in_fewer_runs() -> None:
    from quadctl.explore.roa import adaptive_boundary

    study = quadctl.load_study(None)
    x, y = parse_axis("roll_deg:0:60:7", "--x"), parse_axis("rate_deg_s:0:1500:31", "--y")
    grid = region_of_attraction(study, x, y)
    found = adaptive_boundary(study, x, y)
    step = (y.high - y.low) / (y.n - 1)
    assert found.resolution == step and found.runs < x.n * y.n / 3  # measured: 49 runs against 217
    for (gx, gy), (ax, ay) in zip(grid.boundary, found.boundary, strict=True):
        assert gx == ax
        assert (gy is None) == (ay is None)
        if gy is not None and ay is not None:
            assert abs(gy - ay) <= step, (gx, gy, ay)


def test_roll_pitch_and_a_combined_tilt_are_roa_variables() -> None:
    from quadctl.explore.roa import _offsets
    from quadctl.rotations import euler_to_rotmat

    assert parse_axis("tilt_deg:0:80:3", "--x").name == "roll_deg"  # the old name is an alias
    assert parse_axis("pitch_deg:0:80:3", "--x").name == "pitch_deg"
    d = _offsets("tilt_xy_deg", np.array([30.0]))[0]
    R = euler_to_rotmat(*d[3:6])
    assert np.degrees(np.arccos(R[2, 2])) == pytest.approx(30.0, abs=1e-12)  # the thrust axis tilts 30 deg
    # ... towards the diagonal between x and y: equal x and y components.
    assert abs(R[0, 2]) == pytest.approx(abs(R[1, 2]), abs=1e-12) and abs(R[0, 2]) > 0.3


def test_the_region_of_attraction_legend_covers_none_of_the_plot() -> None:
    """Issue 34: the legend (upper right, inside the axes) covered the boundary. It now sits below the axes:
    its box and the axes' do not meet, and every plotted cell and boundary point is inside the axes."""
    from quadctl.plots import roa_figure

    res = region_of_attraction(
        quadctl.load_study(), parse_axis("tilt_deg:0:175:4", "--x"), parse_axis("rate_deg_s:0:3000:3", "--y")
    )
    fig = roa_figure(res)
    fig.canvas.draw()
    ax = fig.axes[0]
    box, area = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert not box.overlaps(area), (box, area)
    assert len(ax.get_legend().get_texts()) >= 4  # recovered/failed kinds, boundary, estimate, nominal
    assert fig.bbox.contains(box.x0, box.y0) and fig.bbox.contains(box.x1, box.y1)  # on the page
