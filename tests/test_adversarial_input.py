"""An adversarial user's inputs: no false PASS, no traceback, bounded resources (and the fuzz of studies)."""

from __future__ import annotations

import copy
import json
import resource
import subprocess
import sys
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app
from quadctl.config import default_study_path, study_json_schema
from quadctl.controllers.base import ControllerBase, StateFeedback
from quadctl.sim import Bounds, SimOptions, initial_state, simulate, simulate_batch
from tests.conftest import asymmetric_vehicle

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()
DEFAULT = yaml.safe_load(default_study_path().read_text())


def cli(*args: str, env: dict[str, str] | None = None) -> Any:
    return runner.invoke(app, list(args), env=env)


def one_line_exit_2(res: Any, words: str) -> None:
    assert res.exit_code == 2, (res.output, res.exception)
    err = res.stderr.strip()
    assert err.count("\n") == 0 and err.startswith("error: "), err
    assert words in err, err
    assert "Traceback" not in res.output


# -- 1. no false PASS ----------------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_continuous_design_too_fast_for_the_physics_rate_fails() -> None:
    study = {"vehicle": "crazyflie_rotorpy", "controller": {"type": "lqr", "Q": [1] * 12, "R": [1] * 4}}
    study["steps"] = [{"axis": "z", "size": 0.5}]
    rep = quadctl.load_study(study).report()
    assert rep.exit_code == 1 and rep.verdict == "unstable"
    assert (
        rep.flown is not None and rep.flown.rate_hz == 1000 and rep.flown.spectral_radius == pytest.approx(69, rel=0.02)
    )
    # Rotor 1 alternates between its limits every sample: the run does not end ok.
    assert rep.steps[0].status == "saturated"
    flat = "controller={type: lqr, Q: [1,1,1,1,1,1,1,1,1,1,1,1], R: [1,1,1,1]}"
    res = cli("report", "--format", "json", "--set", flat, "--set", "simulation.delay_steps=0")
    assert res.exit_code == 1 and json.loads(res.stdout)["flown_loop"]["verdict"] == "unstable"
    assert json.loads(res.stdout)["margins"]["u1"]["gain_margin_db"] is None


def test_position_bound_is_the_growth_of_the_error_from_the_reference() -> None:
    res = cli(
        "simulate", str(ROOT / "configs" / "teaching" / "ideal_motor_cascade.yaml"), "--set",
        "simulation.initial_offset.position=[110,0,0]", "--set", "simulation.duration=30",
    )  # fmt: skip
    assert res.exit_code == 0, res.stdout
    assert "status: ok" in res.stdout
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))
    eq = cf.hover((0, 0, 1))
    away = simulate(cf, quadctl.controllers.ConstantThrusts(np.zeros(4)), eq, 2.0, bounds=Bounds(position=1.0))
    assert away.status == "diverged"  # falling: the error grows from 0 past 1 m


def test_batch_with_noise_equals_the_runs_flown_one_by_one() -> None:
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))
    eq = cf.hover((0, 0, 1))
    K = np.zeros((4, 12))
    K[0, 2], K[0, 8] = 0.5, 0.2
    K[1, 1], K[1, 3], K[1, 7], K[1, 9] = -2e-3, 3e-3, -1.4e-3, 3e-4
    K[2, 0], K[2, 4], K[2, 6], K[2, 10] = 2e-3, 3e-3, 1.4e-3, 3e-4
    K[3, 5], K[3, 11] = 2e-3, 3e-4
    ctrl = StateFeedback(cf, K, eq, rate_hz=500.0)
    X0 = np.stack([initial_state(eq, position=(0.1 * i, 0, 0)) for i in range(3)])
    opts = SimOptions(noise_std=1e-3, seed=3)
    batch = simulate_batch(cf, ctrl, X0, 1.0, opts)
    for i in range(3):
        one = simulate(cf, ctrl, X0[i], 1.0, opts, run_index=i)
        np.testing.assert_allclose(batch.run(i).x, one.x, atol=1e-12, rtol=0)


# -- 4. strict values ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        (["controller.rate_hz=true"], "controller.rate_hz: a boolean"),
        (["controller.Q=[1,1,1,1,1,1,1,1,1,1,1,true]"], "controller.Q: a boolean"),
        (["simulation.noise={std: {position: [0.01, 0.01, 0.01]}}"], "simulation.noise.seed: required"),
        (["simulation.mismatch={inertia_scale: -1}"], "simulation.mismatch.inertia_scale"),
        (["simulation.bounds={position: .nan}"], "simulation.bounds.position"),
        (["controller.type=[lqr]"], "controller.type"),
        (["controller.type={lqr: 1}"], "controller.type"),
        (["simulation.disturbances=[{kind: constant, vector: [1, 0, 0], start: 2, end: 1}]"],
         "simulation.disturbances[0].end: must be > start"),
        (["simulation.mismatch={mass_scale: 3}"], "simulation.mismatch.mass_scale: the flown vehicle cannot hover"),
        (["controller.Q={postion: [1, 1, 1]}"], "did you mean 'position'"),
        (["vehicle.inertia=[[1, 0, 0], [0, 1], [0, 0, 1]]"], "vehicle.inertia: must be 3 principal values or a 3x3"),
        (["controller.horizon=500", "controller.type=mpc"], "controller"),
        pytest.param(
            ["simulation.physics_rate_hz=1000000", "simulation.duration=3600"], "simulation.duration",
            marks=pytest.mark.slow,
        ),
    ],
)  # fmt: skip
def test_bad_values_are_one_line_errors(overrides: list[str], words: str) -> None:
    args = ["report"]
    for o in overrides:
        args += ["--set", o]
    one_line_exit_2(cli(*args), words)


def test_duplicate_keys_and_alias_bombs_are_refused(tmp_path: Path) -> None:
    dup = tmp_path / "dup.yaml"
    dup.write_text("vehicle: crazyflie\ncontroller: {type: lqr, rate_hz: 100, rate_hz: 200, Q: [1], R: [1]}\n")
    one_line_exit_2(cli("report", str(dup)), "controller.rate_hz: duplicate key")
    levels = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, 9):
        levels.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(levels) + "\nvehicle: {name: x, inertia: *a8}\ncontroller: {type: lqr}\n")
    tracemalloc.start()
    one_line_exit_2(cli("report", str(bomb)), "aliases")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # Refused before expansion: 9^9 aliased lists would be gigabytes; the refusal takes a few MB.
    assert peak < 50e6, peak
    selfref = tmp_path / "self.yaml"
    selfref.write_text("vehicle: &v [*v]\ncontroller: {type: lqr}\n")
    one_line_exit_2(cli("report", str(selfref)), "refers to itself")


def test_a_malformed_controller_output_ends_controller_error() -> None:
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))

    class Square(ControllerBase):
        rate_hz = 100.0

        def compute(self, t: float, x: np.ndarray) -> np.ndarray:
            return np.full((2, 2), cf.vehicle.hover_thrusts[0])

    res = simulate(cf, Square(), cf.hover((0, 0, 1)), 0.2)
    assert res.status == "controller_error" and "shape (2, 2)" in res.message


def test_empty_batches_and_durations_are_exact() -> None:
    cf = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie_rotorpy"))
    with pytest.raises(quadctl.ConfigError, match="at least one run"):
        simulate_batch(cf, np.zeros((4, 12)), np.zeros((0, 12)), 1.0)
    ctrl = quadctl.controllers.HoverFeedforward(cf, rate_hz=100.0)
    # 10.5 physics steps: the run ends at the next physics step (0.011 s) and says so; the last 100 Hz
    # controller sample is cut to that length instead of flown whole (0.02 s).
    res = simulate(cf, ctrl, cf.hover((0, 0, 1)), 0.0105)
    assert res.t[-1] == pytest.approx(0.011) and res.message == "completed 0.011 s"
    res = simulate(cf, ctrl, cf.hover((0, 0, 1)), 0.015)
    assert res.t[-1] == pytest.approx(0.015) and res.message == "completed 0.015 s"


# -- 6.-9. paths, output, diagnosis --------------------------------------------------------------------------


def test_output_paths_are_checked_before_the_work(tmp_path: Path) -> None:
    study = str(ROOT / "configs" / "crazyflie_lqr_robust.yaml")
    one_line_exit_2(cli("simulate", study, "--csv", "/nodir/x.csv"), "--csv")
    one_line_exit_2(cli("simulate", study, "--npz", "/nodir/x.npz"), "--npz")
    one_line_exit_2(cli("simulate", study, "--plot", str(tmp_path / "x.xyz")), "unsupported format")
    existing = tmp_path / "f.txt"
    existing.write_text("")
    one_line_exit_2(cli("report", "--plots", str(existing)), "--plots")


def test_usage_errors_are_one_line() -> None:
    from quadctl.cli import main

    for argv in (["report", "--format", "xml"], ["step", str(ROOT / "configs" / "crazyflie_lqi.yaml")],
                 ["linearize", "--position", "1", "2"]):  # fmt: skip
        proc = subprocess.run([sys.executable, "-m", "quadctl.cli", *argv], capture_output=True, text=True)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.strip().count("\n") == 0 and proc.stderr.startswith("error: "), proc.stderr
    assert callable(main)
    res = cli("linearize", "--position", "0", "0", "nan")
    one_line_exit_2(res, "hover.position")
    assert "np.float64" not in res.stderr


def test_geometry_and_presets_are_diagnosed_where_they_are_wrong() -> None:
    # Every rotor ahead of the centre of mass: no non-negative thrusts balance the pitch moment.
    ahead = asymmetric_vehicle(
        rotors={
            "layout": "custom",
            "positions": [[0.05, 0.03, 0], [0.07, -0.03, 0], [0.09, 0.03, 0], [0.03, -0.04, 0]],
            "yaw_signs": [1, -1, 1, -1],
        }
    )
    with pytest.raises(quadctl.ConfigError) as info:
        quadctl.load_vehicle(ahead)
    assert info.value.path == "vehicle.rotors.positions" and "non-negative" in info.value.message
    rep = quadctl.load_study(overrides=["vehicle.mass=0.032"])
    assert rep.vehicle.name == "crazyflie" and rep.vehicle.mass == 0.032


# -- 12. MPC fallbacks are visible ---------------------------------------------------------------------------


def test_mpc_fallbacks_are_reported_and_gate_the_report() -> None:
    res = cli(
        "report", str(ROOT / "configs" / "crazyflie_mpc.yaml"), "--format", "json", "--set", "controller.max_iter=1"
    )
    assert res.exit_code == 1
    d = json.loads(res.stdout)
    mpc = d["steps"][0]["mpc"]
    assert mpc["fallbacks"] > 0 and mpc["fallbacks"] == mpc["fallbacks_lqr"] + mpc["fallbacks_shifted_plan"]
    req = next(r for r in d["requirements"] if r["name"] == "max_mpc_fallback_fraction")
    assert req["passed"] is False and req["limit"] == 0.01
    assert "timing" in d["steps"][0] and "max_solve_time_s" in d["steps"][0]["timing"]
    sim = cli("simulate", str(ROOT / "configs" / "crazyflie_mpc.yaml"), "--set", "controller.max_iter=1")
    assert "fallbacks" in sim.stdout
    infeasible = cli(
        "simulate", str(ROOT / "configs" / "crazyflie_mpc.yaml"), "--set", "controller.max_tilt_deg=5",
        "--set", "controller.soft=null", "--set", "simulation.initial_offset.attitude_deg=[20,0,0]",
    )  # fmt: skip
    assert "infeasible" in infeasible.stdout and " 0 infeasible" not in infeasible.stdout
    timed = cli("report", str(ROOT / "configs" / "crazyflie_mpc.yaml"), "--set", "controller.time_limit_s=0.01")
    assert "machine's speed" in timed.stdout


@pytest.mark.slow
def test_a_long_delay_is_analysed_in_bounded_memory() -> None:
    """Work is bounded, not wall time (a loaded machine took 76 s where this one takes 10): the 420-state
    loop's report peaks at about 0.21 GB resident in its own process here, imports included; a dense array
    per frequency of the grid, or one of N^3, would exceed the bound many times over."""
    code = (
        "import resource, quadctl\n"
        "rep = quadctl.load_study(overrides=['simulation.delay_steps=100', 'steps=[]']).report()\n"
        "print(len(rep.eigenvalues), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    n, peak_kb = (int(v) for v in proc.stdout.split())
    # 12 rigid-body + 4 motor lags, and the lag-augmented law's 4 motor estimates and 100 x 4 commands in
    # flight (which are the loop's delay line: the simulator's copy of them is not held twice).
    assert n == 12 + 4 + 4 + 4 * 100
    assert peak_kb < 1_500_000, peak_kb


# -- property: generated and mutated studies -----------------------------------------------------------------

_SCHEMA_KEYS = sorted(study_json_schema()["properties"])
_LEAVES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.floats(-1e3, 1e3), max_size=14),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=3),
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


@st.composite
def mutated_studies(draw: st.DrawFn) -> bytes:
    doc = copy.deepcopy(DEFAULT)
    paths = _paths(doc)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(
            st.sampled_from(
                ["replace", "unknown_key", "deep", "alias", "drop", "control", "ragged", "underscore", "latin1"]
            )
        )
        path = draw(st.sampled_from(paths))
        if kind == "replace":
            _set(doc, path, draw(_LEAVES))
        elif kind == "unknown_key":
            parent = path[:-1]
            node = doc
            for p in parent:
                node = node[p]
            if isinstance(node, dict):
                node[draw(st.sampled_from(["postion", "rate", "Qq", "typ", "xyz"]))] = draw(_LEAVES)
        elif kind == "deep":
            nested: Any = draw(_LEAVES)
            for _ in range(draw(st.integers(5, 60))):
                nested = {"k": nested} if draw(st.booleans()) else [nested]
            _set(doc, path, nested)
        elif kind == "alias":
            _set(doc, path, "__ALIAS__")
        elif kind == "drop" and len(path) == 1 and path[0] in doc:
            del doc[path[0]]
        elif kind == "control":  # a raw control character (or NUL) in a value: the YAML reader refuses it
            _set(doc, path, "__CTRL__")
        elif kind == "ragged":  # a matrix whose rows differ in length, where a matrix or a vector is read
            doc["controller"] = {"type": "lqr", "rate_hz": 500, "Q": [[1.0, 2.0], [3.0]], "R": [1, 1, 1, 1]}
        elif kind == "underscore":  # a number written with underscores (YAML 1.1 read 0_15 as octal 13)
            _set(doc, path, "__UNDERSCORE__")
        elif kind == "latin1":  # a byte that is not UTF-8 (a Latin-1 e-acute)
            _set(doc, path, "__LATIN1__")
        paths = _paths(doc) or [(draw(st.sampled_from(_SCHEMA_KEYS)),)]
        if not paths:
            break
    text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=False)
    if "__ALIAS__" in text:  # a YAML alias to the study's anchored name (undefined when it comes first)
        text = text.replace("name: ", "name: &x ", 1).replace("__ALIAS__", "*x")
    text = text.replace("__UNDERSCORE__", draw(st.sampled_from(["0_15", "1_000", "1_0.5", "1:30"])))
    control = draw(st.sampled_from([b"\x00", b"\x01", b"\x07", b"\x1b", b"\x7f"]))
    return text.encode("utf-8").replace(b"__LATIN1__", b"caf\xe9").replace(b"__CTRL__", b"x" + control + b"y")


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=mutated_studies())
def test_generated_studies_end_in_0_1_or_2_never_a_traceback(
    tmp_path_factory: pytest.TempPathFactory, text: bytes
) -> None:
    path = tmp_path_factory.mktemp("gen") / "study.yaml"
    path.write_bytes(text)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    res = runner.invoke(app, ["report", str(path), "--format", "json"])
    assert res.exit_code in (0, 1, 2), (text, res.output, res.exception)
    assert not isinstance(res.exception, Exception) or isinstance(res.exception, SystemExit), (text, res.exception)
    if res.exit_code == 2:
        err = res.stderr.strip()
        assert err.count("\n") == 0 and err.startswith("error: "), err
        assert ":" in err[len("error: ") :], err  # names a field path
    growth_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert growth_kb < 1_000_000, growth_kb
