"""A flown vehicle whose mixer differs from the design's: the law still turns its wrench into thrusts
with the design's mixer inverse, so the flown loop carries the mismatch (issue 30, item 1).

The reference loop below is assembled here from the equations: the flown vehicle's thrust-input
linearisation, its first-order motors, a zero-order hold at the law's rate, and the law's own state
(its motor-state observer and the command in flight) feeding the design's mixer inverse.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from typer.testing import CliRunner

import quadctl
from quadctl.cli import app
from quadctl.linearize import linearize
from tests.test_lag_design import _match

runner = CliRunner()


def _reference_loop(study: quadctl.Study, cut: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the sampled loop on the flown vehicle, opened at wrench channel ``cut``."""
    setup = study.setup
    flown = study.flown_plant
    lin = linearize(flown, flown.hover(setup.equilibrium.position, setup.equilibrium.yaw), inputs="thrusts")
    law = setup.design.linear
    assert law.in_flight == setup.options.delay_steps == 1 and law.input == "wrench"
    n = lin.B.shape[1]
    tau = flown.vehicle.motor_time_constant
    # Continuous plant with motors: dF/dt = (F_cmd - F) / tau.
    Ac = np.block([[lin.A, lin.B], [np.zeros((n, 12)), -np.eye(n) / tau]])
    Bc = np.vstack([np.zeros((12, n)), np.eye(n) / tau])
    dt = law.dt
    E = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((n, 12 + 2 * n))]]) * dt)
    Ad, Bd = E[: 12 + n, : 12 + n], E[: 12 + n, 12 + n :]
    T = study.plant.vehicle.mixer_inv  # the design vehicle's: what the law applies
    assert not np.allclose(T, flown.vehicle.mixer_inv)
    q, m = law.n_states, 4
    applied = np.zeros((m, q))
    applied[:, q - m :] = np.eye(m)  # the law's oldest command in flight reaches the rotors now
    P = np.eye(m)
    if cut is not None:
        P[cut, cut] = 0.0
    N = 12 + n + q
    A = np.zeros((N, N))
    A[: 12 + n, : 12 + n] = Ad
    A[: 12 + n, 12 + n :] = Bd @ T @ P @ applied
    A[12 + n :, :12] = law.Bc
    A[12 + n :, 12 + n :] = law.Ac
    B = np.zeros((N, 1))
    C = np.zeros((1, N))
    if cut is not None:
        B[: 12 + n, 0] = Bd @ T[:, cut]
        C[0, 12 + n :] = applied[cut]
    return A, B, C


def _margins(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float) -> tuple[float, float, float]:
    """Phase margin [deg], upper gain margin [dB] and delay margin [s] of ``L = -C (zI - A)^-1 B``,
    from a dense grid refined by root finding (every crossing, the binding one kept)."""

    def L(w: float) -> complex:
        z = np.exp(1j * w * dt)
        return complex(-(C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B))[0, 0])

    grid = np.geomspace(1e-2, np.pi / dt * (1 - 1e-9), 6000)
    vals = np.array([L(w) for w in grid])
    pm, dm, gm = np.inf, np.inf, np.inf
    mag = np.log(np.abs(vals))
    for i in np.flatnonzero(np.sign(mag[:-1]) != np.sign(mag[1:])):
        wc = scipy.optimize.brentq(lambda w: np.log(abs(L(w))), grid[i], grid[i + 1], xtol=1e-14)
        phase = np.degrees(np.angle(L(wc)))
        margin = 180.0 + phase if phase <= 0 else phase - 180.0
        pm = min(pm, abs(margin))
        dm = min(dm, np.radians(margin % 360.0) / wc)
    im = vals.imag
    for i in np.flatnonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (vals.real[:-1] < 0)):
        wp = scipy.optimize.brentq(lambda w: L(w).imag, grid[i], grid[i + 1], xtol=1e-14)
        g = abs(L(wp))
        if g < 1:
            gm = min(gm, -20 * np.log10(g))
    return pm, gm, dm


@pytest.mark.parametrize(("scale", "passes"), [(2.0, True), (15.0, False)])
def test_a_yaw_authority_mismatch_is_judged_on_the_loop_the_law_really_closes(scale: float, passes: bool) -> None:
    # The default study's steps are flown too: the verdict is the whole gate's.
    study = quadctl.load_study(overrides=[f"simulation.mismatch.k_moment_scale={scale}"])
    rep = study.report()
    A, _, _ = _reference_loop(study)
    law = study.controller
    pole = law.design.pole  # type: ignore[attr-defined]
    _match(rep.eigenvalues, np.linalg.eigvals(A), 1e-9, (pole, 0.0), 1e-4)
    mz = rep.margins[3]
    pm, gm, dm = _margins(*_reference_loop(study, cut=3), study.setup.design.linear.dt)
    assert mz.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert mz.gain_margin_upper_db == pytest.approx(gm, abs=1e-6)
    assert mz.delay_margin_s == pytest.approx(dm, rel=1e-6)
    assert rep.stable
    # The loop flown on the crazyflie preset re-derived 2026-12-21 (k_moment x2: 67.25 deg, 22.72 dB, 43.03 ms;
    # x15: 29.5 deg; the issue measured 22.32 dB and 27.5 deg on the preset two derivations before).
    if scale == 2.0:
        assert (pm, gm, dm) == pytest.approx((67.25, 22.72, 0.04303), abs=0.01)
    else:
        assert pm == pytest.approx(29.5, abs=0.1)
    assert rep.passed is passes
    linear = {"min_damping", "min_phase_margin_deg", "min_gain_margin_db", "min_delay_margin_s"}
    assert all(r.passed for r in rep.requirements if r.name in linear) is passes


def test_fifteen_times_the_yaw_authority_fails_the_gate_and_thirty_is_unstable() -> None:
    """Before the fix the report cancelled the mixer change: x15 was PASS (exit 0), x30 "stable"."""
    r15 = runner.invoke(app, ["report", "--set", "simulation.mismatch.k_moment_scale=15", "--format", "json"])
    assert r15.exit_code == 1, r15.output
    failed = {r["name"] for r in json.loads(r15.stdout)["requirements"] if not r["passed"]}
    assert {"min_damping", "min_phase_margin_deg", "min_gain_margin_db", "min_delay_margin_s"} <= failed
    study = quadctl.load_study(overrides=["simulation.mismatch.k_moment_scale=30", "steps=[]"])
    rep = study.report()
    assert rep.verdict == "unstable"
    assert np.abs(np.linalg.eigvals(_reference_loop(study)[0])).max() == pytest.approx(
        np.abs(rep.eigenvalues).max(), abs=1e-9
    )
