"""python-control interop: the report's loops as control.StateSpace, and the sensitivity peaks checked
against python-control's own evaluation of them."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import quadctl

ROOT = Path(__file__).resolve().parents[1]
STUDIES = {
    "default": None,
    "lqi": ROOT / "configs" / "crazyflie_lqi.yaml",
    "px4": ROOT / "configs" / "px4" / "px4_default.yaml",
}


def _response(sys_: object, w: np.ndarray, dt: float | None) -> np.ndarray:
    import control

    resp = control.frequency_response(sys_, w)  # python-control's own evaluation (e^{jw dt} when sampled)
    return np.asarray(resp.complex).reshape(-1)


@pytest.mark.parametrize("name", list(STUDIES))
def test_ms_equals_the_peak_of_s_that_python_control_evaluates(name: str) -> None:
    import control

    rep = quadctl.load_study(STUDIES[name]).report()
    channels, closed = quadctl.loops(rep)
    dt = rep.loop.dt
    assert closed.nstates == rep.loop.A.shape[0] and (closed.dt == dt if dt is not None else closed.dt == 0)
    nyquist = np.pi / dt if dt is not None else 1e4
    w = np.geomspace(1e-3, nyquist, 4000)
    for m in rep.margins:
        loops = channels[m.channel]
        assert m.sensitivity_peak is not None and m.complementary_peak is not None
        S = _response(loops.S, np.array([m.sensitivity_peak_rad_s]), dt)
        T = _response(loops.T, np.array([m.complementary_peak_rad_s]), dt)
        # At its frequency python-control's |S| is quadctl's Ms (to round-off) ...
        assert abs(S[0]) == pytest.approx(m.sensitivity_peak, rel=1e-9)
        assert abs(T[0]) == pytest.approx(m.complementary_peak, rel=1e-9)
        # ... and nowhere on a dense grid is it larger.
        assert np.abs(_response(loops.S, w, dt)).max() <= m.sensitivity_peak * (1 + 1e-9)
        assert np.abs(_response(loops.T, w, dt)).max() <= m.complementary_peak * (1 + 1e-9)
        # S and T are control.feedback of L: S + T = 1.
        L = _response(loops.L, w[:50], dt)
        assert np.allclose(_response(control.feedback(1, loops.L), w[:50], dt), 1 / (1 + L))


def test_a_sensitivity_requirement_is_checked_and_shown() -> None:
    rep = quadctl.load_study(None, overrides=["requirements.max_sensitivity_peak=1.1"]).report()
    req = next(r for r in rep.requirements if r.name == "max_sensitivity_peak")
    worst = max(rep.margins, key=lambda m: m.sensitivity_peak or 0.0)
    assert not req.passed and req.value == worst.sensitivity_peak and req.reason.startswith(worst.channel)
    assert quadctl.load_study(None, overrides=["requirements.max_sensitivity_peak=2"]).report().passed
    assert "sensitivity_peak" in rep.to_dict()["margins"]["Mx"]


def test_the_report_path_does_not_import_python_control() -> None:
    code = "import sys, quadctl; quadctl.load_study(None).report(); print('control' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("name", list(STUDIES))
def test_control_margin_on_the_loops_frd_gives_the_reports_margins(name: str) -> None:
    """python-control's own ``control.margin`` on each channel's ``L_frd`` gives the report's phase margin and
    binding gain margin (on the 16-39-state ``L`` itself it gives PM ~ 0 deg; ChannelLoops says why)."""
    import warnings

    import control

    rep = quadctl.load_study(STUDIES[name], overrides=["steps=[]"]).report()
    channels, _ = quadctl.loops(rep)
    for m in rep.margins:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # python-control's notes on FRD interpolation
            gm, pm, _, _ = control.margin(channels[m.channel].L_frd)
        assert pm == pytest.approx(m.phase_margin_deg, abs=0.01), m.channel
        if m.gain_margin_db is not None:
            assert 20 * np.log10(gm) == pytest.approx(m.gain_margin_db, abs=0.01), m.channel


def test_the_sensitivity_peaks_keep_their_rules_on_the_boundary_at_an_integrator_and_on_nan() -> None:
    """``sensitivity_peaks`` (one compiled pass): where ``L = -1`` on the grid both peaks are None at that
    frequency; an infinite L (an integrator's pole) counts as |S| = 0 and |T| = 1, a NaN as 0; the largest
    grid value is refined between its neighbours on the loop's own L (here ``L = 2 / (s + 1)``, whose |S|
    grows to the grid's end at 10 rad/s: sqrt(101 / 109) there, in closed form)."""
    from quadctl.analysis.freqresp import LoopResponse
    from quadctl.analysis.margins import sensitivity_peaks

    L = LoopResponse.of(np.array([[-1.0]]), np.array([[1.0]]), np.array([[2.0]]), np.zeros((1, 1)), None)
    w = np.array([0.1, 1.0, 10.0])
    on_boundary = np.array([-1.0 + 0j, complex(np.inf, 0.0), complex(np.nan, np.nan)])
    assert sensitivity_peaks(L, w, on_boundary) == ((None, 0.1), (None, 0.1))
    (ms, ws), (mt, wt) = sensitivity_peaks(L, w, np.array([complex(np.inf, 0.0), complex(np.nan, np.nan), 0.5]))
    assert (mt, wt) == (1.0, 0.1)  # T = 1 at the integrator beats the refined |T| = |2 / (jw + 3)| < 1
    assert ms == pytest.approx(math.sqrt(101 / 109), rel=1e-9) and ws == pytest.approx(10.0, rel=1e-6)
