"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest

import quadctl

PRESETS = quadctl.preset_names()


@pytest.fixture(params=PRESETS)
def preset(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def asymmetric_vehicle(**over: object) -> dict:
    """A custom vehicle with distinct principal moments (for rigid-body tests)."""
    data = {
        "name": "asym",
        "mass": 0.5,
        "inertia": [2.0e-3, 3.0e-3, 4.5e-3],
        "k_thrust": 5e-6,
        "k_moment": 1e-7,
        "rotor_speed": {"min": 0.0, "max": 1500.0},
        "rotors": {"layout": "plus", "arm_length": 0.17},
    }
    data.update(over)
    return data
