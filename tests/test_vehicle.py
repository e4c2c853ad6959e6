"""Vehicle schema, derived quantities and mixer conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import quadctl
from quadctl import ConfigError
from tests.conftest import asymmetric_vehicle


def test_presets_load_with_sources(preset: str) -> None:
    v = quadctl.load_vehicle(preset)
    assert v.name == preset
    assert v.spec.source  # every preset names where its numbers come from
    assert v.thrust_to_weight > 1.0
    np.testing.assert_allclose(v.mixer @ v.hover_thrusts, [v.weight, 0, 0, 0], rtol=1e-14, atol=1e-14 * v.weight)
    np.testing.assert_allclose(v.thrust_from_speed(v.hover_speeds), v.hover_thrusts, rtol=1e-14)


def test_crazyflie_rotorpy_numbers() -> None:
    # RotorPy crazyflie_params.py: m = 0.03 kg, k_thrust = 2.3e-8, w_max = 2500 rad/s.
    v = quadctl.load_vehicle("crazyflie_rotorpy")
    assert v.thrust_max[0] == pytest.approx(2.3e-8 * 2500**2)
    assert v.hover_thrusts[0] == pytest.approx(0.03 * 9.81 / 4)
    assert v.thrust_to_weight == pytest.approx(4 * 2.3e-8 * 2500**2 / (0.03 * 9.81))


def test_plus_mixer_is_the_seeds_matrix() -> None:
    # Seeds (001, "the mixer"): u = [[1,1,1,1],[0,L,0,-L],[-L,0,L,0],[g,-g,g,-g]] F.
    v = quadctl.load_vehicle(asymmetric_vehicle())
    L, g = 0.17, 1e-7 / 5e-6
    expected = np.array([[1, 1, 1, 1], [0, L, 0, -L], [-L, 0, L, 0], [g, -g, g, -g]])
    np.testing.assert_allclose(v.mixer, expected, atol=1e-16)
    np.testing.assert_allclose(v.mixer @ v.mixer_inv, np.eye(4), atol=1e-12)


def test_x_mixer_signs() -> None:
    v = quadctl.load_vehicle("crazyflie_rotorpy")
    L = 0.043 / math.sqrt(2)
    # Rotor 1 at (+L, +L): more thrust on it rolls right-wing-down? r x F b3 = (y F, -x F, 0).
    np.testing.assert_allclose(v.rotor_positions[0], [L, L, 0], atol=1e-15)
    np.testing.assert_allclose(v.rotor_positions[1], [-L, L, 0], atol=1e-15)
    e1 = np.array([1.0, 0, 0, 0])
    w = v.mixer @ e1
    assert w[0] == 1.0 and w[1] > 0 and w[2] < 0 and w[3] > 0
    # Equal thrusts: pure thrust, no torque.
    np.testing.assert_allclose(v.mixer @ np.full(4, 0.1), [0.4, 0, 0, 0], atol=1e-16)
    np.testing.assert_allclose(v.mixer @ v.mixer_inv, np.eye(4), atol=1e-12)


def test_custom_hexarotor_pseudo_inverse() -> None:
    ang = np.arange(6) * np.pi / 3
    pos = np.column_stack([0.2 * np.cos(ang), 0.2 * np.sin(ang), np.zeros(6)]).tolist()
    v = quadctl.load_vehicle(
        asymmetric_vehicle(rotors={"layout": "custom", "positions": pos, "yaw_signs": [1, -1, 1, -1, 1, -1]})
    )
    assert v.mixer.shape == (4, 6)
    np.testing.assert_allclose(v.mixer @ v.mixer_inv, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(v.hover_thrusts, np.full(6, v.weight / 6), rtol=1e-12)
    # Yaw sign +1: drag moment +k_moment w^2 about b3.
    assert v.mixer[3, 0] == pytest.approx(1e-7 / 5e-6)
    # The pseudo-inverse comes from the rank test's SVD; it is numpy's pinv, bit for bit.
    np.testing.assert_array_equal(v.mixer_inv, np.linalg.pinv(v.mixer))
    for preset in quadctl.preset_names():
        w = quadctl.load_vehicle(preset)
        np.testing.assert_array_equal(w.mixer_inv, np.linalg.pinv(w.mixer))


def test_full_inertia_tensor_accepted() -> None:
    I = [[2e-3, 1e-4, 0], [1e-4, 3e-3, 0], [0, 0, 4.5e-3]]
    v = quadctl.load_vehicle(asymmetric_vehicle(inertia=I))
    np.testing.assert_allclose(v.inertia, I)
    np.testing.assert_allclose(v.inertia @ v.inertia_inv, np.eye(3), atol=1e-12)


def test_yaml_file_and_round_trip(tmp_path) -> None:
    import yaml

    p = tmp_path / "v.yaml"
    p.write_text(yaml.safe_dump(quadctl.load_vehicle("hummingbird").to_dict()))
    v = quadctl.load_vehicle(p)
    assert v.mass == 0.5 and v.n_rotors == 4


BAD = [
    ({"mass": -1.0}, "vehicle.mass", "must be > 0"),
    ({"mass": 0.0}, "vehicle.mass", "must be > 0"),
    ({"mass": float("nan")}, "vehicle.mass", "finite"),
    ({"mass": "heavy"}, "vehicle.mass", "number"),
    ({"inertia": [1e-3, 2e-3]}, "vehicle.inertia", "3 principal values"),
    ({"inertia": [1e-3, -2e-3, 3e-3]}, "vehicle.inertia", "> 0"),
    ({"inertia": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}, "vehicle.inertia", "positive definite"),
    ({"inertia": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]}, "vehicle.inertia", "symmetric"),
    ({"rotor_speed": {"min": 100.0, "max": 50.0}}, "vehicle.rotor_speed", "max must be > min"),
    ({"rotor_speed": {"min": 0.0, "max": 100.0}}, "vehicle.rotor_speed.max", "too low to hover"),
    ({"rotor_speed": {"min": 0.0}}, "vehicle.rotor_speed.max", "missing"),
    ({"k_moment": 0.0}, "vehicle.rotors", "mixer is singular"),
    ({"k_thrust": -1e-6}, "vehicle.k_thrust", "must be > 0"),
    ({"masss": 0.5}, "vehicle.masss", "did you mean 'mass'"),
    ({"rotors": {"layout": "y", "arm_length": 0.1}}, "vehicle.rotors.layout", "plus"),
    ({"rotors": {"layout": "x"}}, "vehicle.rotors", "arm_length is required"),
    (
        {"rotors": {"layout": "custom", "positions": [[0.1, 0, 0]] * 4, "yaw_signs": [1, -1, 1, -1]}},
        "vehicle.rotors",
        "mixer is singular",
    ),
    (
        {"rotors": {"layout": "custom", "positions": [[0.1, 0, 0]] * 4, "yaw_signs": [1, -1, 2, -1]}},
        "vehicle.rotors.yaw_signs[2]",
        "1",
    ),
    ({"motor_time_constant": -0.01}, "vehicle.motor_time_constant", ">= 0"),
    ({"gravity": float("inf")}, "vehicle.gravity", "finite"),
]


@pytest.mark.parametrize(("change", "path", "words"), BAD)
def test_bad_vehicle_gives_config_error_with_path(change: dict, path: str, words: str) -> None:
    data = quadctl.load_vehicle("crazyflie").to_dict()
    for key, value in change.items():
        if key == "rotor_speed" and "max" not in value:
            data[key] = value
        else:
            data[key] = value
    with pytest.raises(ConfigError) as info:
        quadctl.load_vehicle(data)
    assert info.value.path == path, str(info.value)
    assert words in str(info.value)


def test_bad_vehicle_files(tmp_path) -> None:
    cases = {
        "empty.yaml": "",
        "list.yaml": "- 1\n- 2\n",
        "broken.yaml": "mass: [1, 2\n",
        "tag.yaml": "mass: !!python/object/apply:os.system ['echo hi']\n",
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ConfigError):
            quadctl.load_vehicle(tmp_path / name)
    with pytest.raises(ConfigError, match="file not found"):
        quadctl.load_vehicle(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="did you mean 'crazyflie'"):
        quadctl.load_vehicle("crazyfly")


junk = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12,
)
keys = st.sampled_from(
    [
        "name",
        "mass",
        "inertia",
        "gravity",
        "k_thrust",
        "k_moment",
        "rotor_speed",
        "motor_time_constant",
        "rotors",
        "source",
        "bogus",
    ]
)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(st.dictionaries(keys, junk, max_size=8), st.booleans())
def test_random_junk_only_raises_config_error(data: dict, start_valid: bool) -> None:
    if start_valid:
        base = quadctl.load_vehicle("crazyflie").to_dict()
        base.update(data)
        data = base
    try:
        quadctl.load_vehicle(data)
    except ConfigError:
        pass


@settings(max_examples=100, deadline=None)
@given(junk)
def test_random_junk_top_level(data: object) -> None:
    try:
        quadctl.load_vehicle(data)  # type: ignore[arg-type]
    except ConfigError:
        pass


def test_a_perturbed_vehicle_is_the_vehicle_built_from_its_numbers() -> None:
    """A perturbed copy reuses its parent's mixer when the geometry and drag ratio are the same; every
    derived array equals a vehicle built from scratch, bit for bit, for each kind of perturbation."""
    import dataclasses

    from quadctl.vehicle import build_vehicle

    base = quadctl.load_vehicle("crazyflie")
    for kw in ({"mass_scale": 1.3}, {"inertia_scale": (1.2, 0.9, 1.1)}, {"k_thrust_scale": 1.1},
               {"k_moment_scale": 0.8}, {"k_thrust_scale": 1.1, "k_moment_scale": 1.1}):  # fmt: skip
        got = base.perturbed(**kw)
        want = build_vehicle(got.to_dict(), path="mismatch")
        for f in dataclasses.fields(want):
            a, b = getattr(got, f.name), getattr(want, f.name)
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b, err_msg=f"{kw} {f.name}")
            elif f.name != "spec":
                assert a == b, (kw, f.name)
    # The copy owns its arrays.
    assert not np.shares_memory(base.perturbed(mass_scale=1.1).mixer, base.mixer)


def test_a_perturbed_vehicle_is_derived_without_validating_a_document_again(monkeypatch: pytest.MonkeyPatch) -> None:
    """The copy is the validated spec with its numbers scaled (no dict round trip, no schema pass); what
    validation would have refused is refused by name here, and the hover check still runs."""
    import quadctl.vehicle as vehicle_mod

    base = quadctl.load_vehicle("crazyflie")

    def no_validation(*args: object, **kwargs: object) -> None:
        raise AssertionError("perturbed() validated a document again")

    monkeypatch.setattr(vehicle_mod, "validate", no_validation)
    got = base.perturbed(mass_scale=1.10375, motor_time_constant=0.0147)
    assert got.mass == base.mass * 1.10375 and got.motor_time_constant == 0.0147
    assert got.spec.rotors is base.spec.rotors and got.name == "crazyflie (perturbed)"
    for kw, field in (({"mass_scale": 0.0}, "mass_scale"), ({"inertia_scale": (1.0, -1.0, 1.0)}, "inertia_scale"),
                      ({"k_moment_scale": float("nan")}, "k_moment_scale"),
                      ({"motor_time_constant": -0.01}, "motor_time_constant")):  # fmt: skip
        with pytest.raises(ConfigError, match=f"mismatch.{field}"):
            base.perturbed(**kw)
    with pytest.raises(ConfigError, match=r"mismatch\.rotor_speed\.max: too low to hover"):
        base.perturbed(mass_scale=3.0)


def test_the_physics_model_takes_a_vehicle() -> None:
    """Loading is the vehicle module's job: a preset name given to the model still loads for a release,
    with a warning that says how to pass a Vehicle."""
    v = quadctl.load_vehicle("crazyflie")
    assert quadctl.Quadrotor(v).vehicle is v and quadctl.PlanarQuadrotor(v).vehicle is v
    for model in (quadctl.Quadrotor, quadctl.PlanarQuadrotor):
        with pytest.warns(DeprecationWarning, match=r"pass a Vehicle, \w+\(quadctl\.load_vehicle"):
            old = model("crazyflie")  # type: ignore[arg-type]
        assert old.vehicle.mass == v.mass
