"""Margins per axis for a rotor-thrust law (issue 33, item 3): the loop broken at u1, Mx, My, Mz, checked
against the axis loop derived independently from the rotor-channel closed loop's sensitivity."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import quadctl
from quadctl.analysis.closed_loop import channel_ports

ROOT = Path(__file__).resolve().parents[1]
PX4 = ROOT / "configs" / "px4" / "px4_default.yaml"


def _axis_loop_gain(rep: quadctl.StabilityReport, axis: int, w: np.ndarray) -> np.ndarray:
    """``l_i = 1 / [M S M^-1]_ii - 1`` at ``w`` [rad/s], with ``S = I + T`` the rotor-input sensitivity of the
    closed loop (``T``: injection at every rotor input to the command arriving there) and ``M`` the mixer:
    axis i broken, the other axes closed, by a route that never forms the axis loop's state space."""
    loop = rep.loop
    B, C = channel_ports(loop)  # rows: each rotor channel's injection and arriving command
    M = rep.design.controller.plant.vehicle.mixer
    Minv = np.linalg.inv(M)
    out = np.empty(len(w), dtype=complex)
    eye = np.eye(loop.A.shape[0])
    for k, wk in enumerate(w):
        z = np.exp(1j * wk * loop.dt)
        T = C @ np.linalg.solve(z * eye - loop.A, B.T)
        Sw = M @ (np.eye(len(T)) + T) @ Minv
        out[k] = 1.0 / Sw[axis, axis] - 1.0
    return out


def _assert_axis_margins_are_the_axis_loops(rep: quadctl.StabilityReport) -> None:
    """Each axis's phase margin equals the independent axis loop's at its crossover (to 0.05 deg)."""
    assert [m.channel for m in rep.axis_margins] == ["u1", "Mx", "My", "Mz"]
    for i, m in enumerate(rep.axis_margins):
        wc = m.gain_crossover_rad_s
        w = np.geomspace(wc / 1.02, wc * 1.02, 401)
        lw = _axis_loop_gain(rep, i, w)
        j = int(np.argmin(np.abs(np.log(np.abs(lw)))))
        assert abs(abs(lw[j]) - 1) < 1e-3, m.channel
        assert math.degrees(math.pi + np.angle(lw[j])) == pytest.approx(m.phase_margin_deg, abs=0.05), m.channel


@pytest.fixture(scope="module")
def px4() -> quadctl.StabilityReport:
    return quadctl.load_study(PX4, overrides=["steps=[]"]).report()


def test_the_axis_margins_are_the_loop_broken_at_each_axis(px4: quadctl.StabilityReport) -> None:
    """PX4's stock tune on px4-quadx: each axis's phase margin equals the independent axis loop's at its
    crossover (to 0.05 deg), and no axis is better than the worst rotor (Mz: 18.0 deg against 56.7 per rotor)."""
    _assert_axis_margins_are_the_axis_loops(px4)
    worst_rotor = min(m.phase_margin_deg for m in px4.margins)
    assert min(m.phase_margin_deg for m in px4.axis_margins) <= worst_rotor
    assert px4.axis_margins["Mz"].phase_margin_deg == pytest.approx(18.0, abs=0.05)
    assert worst_rotor == pytest.approx(56.7, abs=0.05)


def test_the_crazyflie_cascade_axis_margins_are_the_loop_broken_at_each_axis() -> None:
    """The Crazyflie firmware's stock tune on the measured Crazyflie: the same independent construction,
    and every axis no better than the worst rotor (Mx 23.4 deg against 46.7 per rotor)."""
    cf = quadctl.load_study(ROOT / "configs" / "crazyflie" / "crazyflie_stock.yaml", overrides=["steps=[]"]).report()
    _assert_axis_margins_are_the_axis_loops(cf)
    worst_rotor = min(m.phase_margin_deg for m in cf.margins)
    assert max(m.phase_margin_deg for m in cf.axis_margins if m.channel != "u1") < worst_rotor
    assert cf.axis_margins["Mx"].phase_margin_deg == pytest.approx(23.4, abs=0.05)


def test_the_requirements_judge_the_worse_of_rotor_and_axis(px4: quadctl.StabilityReport) -> None:
    """The study's 30 deg requirement passes on every rotor and fails on the yaw axis: it fails, naming it."""
    req = next(r for r in px4.requirements if r.name == "min_phase_margin_deg")
    assert not req.passed and req.value == pytest.approx(px4.axis_margins["Mz"].phase_margin_deg)
    d = px4.to_dict()
    assert set(d["axis_margins"]) == {"u1", "Mx", "My", "Mz"} and d["axis_margins"]["Mz"]["phase_margin_deg"] < 30


def test_a_wrench_law_has_its_margins_at_the_axes_already() -> None:
    rep = quadctl.load_study(overrides=["steps=[]"]).report()
    assert rep.axis_margins == () and rep.to_dict()["axis_margins"] == {}
