"""The margins' compiled pass over a grid: its shortcuts give, to the last bit, what exact evaluations give."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadctl.analysis import margins as M

SPECIAL = [math.nan, complex(math.inf, 0.0), complex(-math.inf, 1.0), -1.0, 1e200 + 1e200j, 1e-200, 0.0, 1.0]


def _near_ties(kind: int, rng: np.random.Generator, n: int = 3000) -> np.ndarray:
    """L at ``n`` points whose |S|, |T| or |S - T| / 2 (``kind``) differ by a few rounding errors: 2, 1.5 and
    2 to 1e-15, on the circle in L where each is constant, at random angles."""
    theta = rng.uniform(0.0, 2.0 * math.pi, n)
    jitter = 1.0 + rng.integers(-3, 4, n) * 2.2e-16
    if kind == M._S_MAG:  # |1 + L| = 0.5
        return -1.0 + 0.5 * jitter * np.exp(1j * theta)
    # A constant |q| = |T| (T = L / (1 + L), so L = T / (1 - T)), or |(1 - L) / (1 + L)| (L = (1 - q) / (1 + q)).
    q = (1.5 if kind == M._T_MAG else 4.0) * jitter * np.exp(1j * theta)
    return q / (1.0 - q) if kind == M._T_MAG else (1.0 - q) / (1.0 + q)


def _exact_pass(kind: int, Lw: np.ndarray) -> tuple[float, int]:
    """The pass the margins made before: every point evaluated, NaN counted as 0, the first of equal ones."""
    best, k = -1.0, 0
    for i, z in enumerate(Lw.tolist()):
        v = M._exact(kind, complex(z))
        v = 0.0 if v != v else v
        if v > best:
            best, k = v, i
    return best, k


@pytest.mark.parametrize("kind", [M._S_MAG, M._T_MAG, M._HALF_ST], ids=["S", "T", "half S - T"])
def test_the_grid_maximum_is_the_exact_passes_to_the_last_bit(kind: int) -> None:
    rng = np.random.default_rng(2)
    ties = _near_ties(kind, rng)
    # The squares alone pick another of the near-equal points: the exact values must decide.
    squares = np.array([M._square(kind, complex(z)) for z in ties.tolist()])
    assert int(np.nanargmax(squares)) != _exact_pass(kind, ties)[1]
    cases = {
        "near ties": ties,
        "with special values": np.concatenate([ties[:500], np.array(SPECIAL, dtype=complex), ties[500:]]),
        "special values alone": np.array(SPECIAL, dtype=complex),
        "none finite": np.array([math.nan, complex(math.inf, 0.0), math.nan], dtype=complex),
        "a loop": 3.0 / ((1j * np.logspace(-2, 2, 801)) * (1j * np.logspace(-2, 2, 801) + 1.0) ** 2),
    }
    for name, Lw in cases.items():
        got = M._grid_max(kind, np.ascontiguousarray(Lw, dtype=complex))
        want = _exact_pass(kind, Lw)
        assert got[1] == want[1], name
        assert got[0] == want[0] or (math.isnan(got[0]) and math.isnan(want[0])), name


def test_the_side_of_the_unit_circle_is_the_hypots_next_to_it() -> None:
    rng = np.random.default_rng(3)
    theta = rng.uniform(0.0, 2.0 * math.pi, 4000)
    radius = 1.0 + rng.integers(-6, 7, 4000) * 1.1e-16
    Lw = [*(radius * np.exp(1j * theta)).tolist(), *SPECIAL, 1.0 + 1e-9, 1.0 - 1e-9]
    for z in Lw:
        want = M._sign(abs(complex(z)) - 1.0)
        got = M._gain_side(complex(z))
        assert got == want or (math.isnan(got) and math.isnan(want)), z


def test_a_frequency_grid_handed_out_is_the_caller_s_own() -> None:
    """The grids are made once per rate and size; a caller that writes into one does not change the next."""
    from quadctl.analysis.freqresp import frequency_grid

    first = frequency_grid(0.002, 800)
    want = np.logspace(-4, math.log10(0.9999 * math.pi / 0.002), 800)
    np.testing.assert_array_equal(first, want)
    first[:] = 0.0
    np.testing.assert_array_equal(frequency_grid(0.002, 800), want)
    np.testing.assert_array_equal(frequency_grid(None, 24), np.logspace(-4, 4, 24))
