"""The MPC's exact solve on an active set (quadctl/controllers/mpc_qp.py): the set carried from one step
to the next, its corrections, and the rows' stage map that carries it."""

from __future__ import annotations

import numpy as np
import pytest

import quadctl
from quadctl.controllers import build_controller
from quadctl.controllers.active_set import ActiveSet, solve_on_active_set
from quadctl.controllers.mpc import CARRIED, UNCONSTRAINED, reference_solution
from quadctl.sim import initial_state, simulate

Q12 = [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
R4 = [10, 1e4, 1e4, 1e4]
PROBLEMS = {
    "rigid-body": ("crazyflie_rotorpy", {}),
    "lag-aware": ("crazyflie", {"design_model": "lag_augmented", "R": [10, 3.0e5, 3.0e5, 1.0e5]}),
}


def _mpc(name: str, **over: object):
    vehicle, extra = PROBLEMS[name]
    plant = quadctl.Quadrotor(quadctl.load_vehicle(vehicle))
    spec = {"type": "mpc", "Q": Q12, "R": R4, "rate_hz": 100, "horizon": 20, "max_tilt_deg": 10.0, **extra, **over}
    return plant, build_controller(spec, plant, plant.hover((0, 0, 1)))


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_steps_on_the_carried_active_set_give_the_qps_exact_first_move(name: str) -> None:
    plant, mpc = _mpc(name)
    eq = mpc.equilibrium
    run = simulate(plant, mpc, initial_state(eq, position=(-1.0, 0, 0)), 2.0)
    assert run.status == "ok"
    carried = [i for i, s in enumerate(run.info) if s.status == CARRIED]
    bound = [i for i, s in enumerate(run.info) if s.status != UNCONSTRAINED]
    # The tilt bound holds over the step's first second: most of those steps reuse the last one's set.
    assert len(carried) >= len(bound) // 2 > 0, (len(carried), len(bound))
    # Flown again on the run's own states (recorded at 1 kHz, the MPC at 100 Hz), each carried step's first
    # move against the QP solved from scratch to 1e-12.
    states = run.x[::10][: len(run.info)]
    _, mpc = _mpc(name)  # a fresh OSQP too: reset() keeps its adapted step size, so its answers could differ
    worst = 0.0
    for k, x in enumerate(states):
        dx = mpc._prediction_state(mpc.error(x))
        mpc.compute(0.0, x)
        assert (mpc.info().status == CARRIED) == (k in carried)
        if k in carried:
            ref = reference_solution(mpc.qp, dx)
            assert ref is not None and mpc._plan is not None
            move = mpc._plan[0]
            worst = max(worst, float(np.max(np.abs(move - ref[:4]) / np.maximum(np.abs(ref[:4]), 1e-3))))
    assert worst < 1e-5, worst


def test_a_wrong_guess_is_corrected_or_refused() -> None:
    _, mpc = _mpc("rigid-body")
    qp = mpc.cqp.qp
    dx = mpc.error(initial_state(mpc.equilibrium, position=(-1.0, 0, 0)))
    l, u = qp.bounds(dx)
    q = qp.G @ dx + qp.h
    empty = ActiveSet.empty()
    # From the empty set (the unconstrained optimum, infeasible here) the corrections find the optimum...
    found = solve_on_active_set(mpc._kkt, q, l, u, empty, changes=32)
    assert found is not None
    w, active = found
    assert active.rows.size > 0
    ref = reference_solution(qp, dx)
    assert ref is not None
    np.testing.assert_allclose(w, ref, atol=1e-6 * np.abs(ref).max())
    # ...and with no correction allowed the wrong guess is refused, never returned as a solution.
    assert solve_on_active_set(mpc._kkt, q, l, u, empty, changes=0) is None
    # The found set itself passes as it stands.
    again = solve_on_active_set(mpc._kkt, q, l, u, active, changes=0)
    assert again is not None and np.array_equal(again[0], w)


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_each_row_carries_to_the_same_constraint_one_stage_earlier(name: str) -> None:
    _, mpc = _mpc(name, soft={"weight": 1e3})
    qp = mpc.qp
    m, N = qp.n_inputs, qp.horizon
    nu = m * N
    later = np.nonzero(qp.earlier >= 0)[0]
    assert later.size > 0 and np.all(qp.earlier[later] < later)
    n_first = int(np.sum(qp.earlier < 0)) - qp.n_slack
    assert n_first * N == qp.A.shape[0] - qp.n_slack  # every staged block has one first stage of N
    # A row one stage on acts on the inputs one stage later: the earlier row's coefficients on the inputs of
    # stage j are the later row's on stage j + 1 (the prediction is time-invariant), slacks alike, bounds alike.
    A = qp.A
    for r in later:
        e = qp.earlier[r]
        np.testing.assert_allclose(A[r, m:nu], A[e, : nu - m], atol=1e-12 * max(1.0, np.abs(A[r]).max()))
        np.testing.assert_allclose(A[r, nu:], A[e, nu:])
        assert qp.l0[r] == qp.l0[e] and qp.u0[r] == qp.u0[e]
