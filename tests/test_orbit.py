"""The compiled orbit of ``x[i] = E x[i - 1]`` is numpy's sample-by-sample product (the report's linear
predictions and tails are built on it)."""

from __future__ import annotations

import numpy as np
import pytest

from quadctl.analysis.orbit import orbit, orbit_of


@pytest.mark.parametrize("n", [1, 4, 24, 41])
def test_the_orbit_is_the_sequence_of_products(n: int) -> None:
    rng = np.random.default_rng(n)
    E = rng.normal(size=(n, n)) * (0.9 / np.sqrt(n))
    x0 = rng.normal(size=n)
    ref = np.empty((300, n))
    ref[0] = x0
    for i in range(1, 300):
        ref[i] = E @ ref[i - 1]
    got = orbit(E, x0, 300)
    assert got.shape == (300, n)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    np.testing.assert_allclose(orbit_of(E, x0, 299, n - 1), ref[1:, n - 1], rtol=0, atol=1e-13 * np.abs(ref).max())


def test_an_empty_orbit_and_a_diverging_one_end_without_error() -> None:
    assert orbit(np.eye(3), np.ones(3), 0).shape == (0, 3)
    y = orbit_of(np.eye(2) * 1e200, np.ones(2), 4, 0)
    assert y[0] == 1e200 and not np.isfinite(y[-1])  # as numpy: 0 * inf is nan
