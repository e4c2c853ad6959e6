"""MPC step-time benchmark (issue: controllers).

The problem: Crazyflie, 12 states, 4 inputs, horizon N = 20 at 100 Hz, rotor-thrust and
10 deg tilt constraints, OSQP eps 1e-4. quadctl's MPC flies a 1 m step in the simulator and
records the time of each ``compute()`` (bound/linear-term update + solve + mapping to thrusts).
The peers then solve the *same* QPs, at the same states, in the same run:

* OSQP on the sparse formulation (states and inputs as variables), warm-started;
* cvxpy with parameters (``pip install cvxpy``), OSQP backend;
* python-control's ``control.optimal`` (a handful of steps only: it takes seconds each).

Run: ``python benchmarks/bench_mpc.py`` (``pip install ".[bench]"`` for the peers).
"""

from __future__ import annotations

import contextlib
import io
import math
import time

import numpy as np
import scipy.sparse as sp
from rich.console import Console
from rich.table import Table

import quadctl
from quadctl.controllers import build_controller
from quadctl.sim import initial_state, simulate

Q12 = [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
R4 = [10, 1e4, 1e4, 1e4]
N, RATE, TILT = 20, 100.0, 10.0


def _problem(mpc):
    """The MPC's model, weights, thrust map and deviation bounds (shared by the peers)."""
    eq = mpc.equilibrium
    lo, hi = mpc._fmin - eq.thrusts, mpc._fmax - eq.thrusts
    return mpc.model.A, mpc.model.B, mpc.Q, mpc.R, mpc.P, mpc._to_thrusts, lo, hi


def sparse_osqp(mpc, states: np.ndarray) -> np.ndarray:
    """Per-step times of OSQP on the sparse (non-condensed) formulation of the same MPC."""
    import osqp

    Ad, Bd, Q, R, P, Minv, lo, hi = _problem(mpc)
    n, m = Bd.shape
    tilt = math.radians(TILT)
    Hx = sp.block_diag([sp.kron(sp.eye(N - 1), Q), P])
    H = 2 * sp.block_diag([Hx, sp.kron(sp.eye(N), R)], format="csc")
    Ax = sp.kron(sp.eye(N), -sp.eye(n)) + sp.kron(sp.eye(N, k=-1), Ad)
    Aeq = sp.hstack([Ax, sp.kron(sp.eye(N), Bd)])
    sel = np.zeros((2, n))
    sel[0, 3] = sel[1, 4] = 1
    Ain = sp.vstack(
        [
            sp.hstack([sp.csc_matrix((N * Minv.shape[0], N * n)), sp.kron(sp.eye(N), Minv)]),
            sp.hstack([sp.kron(sp.eye(N), sel), sp.csc_matrix((2 * N, N * m))]),
        ]
    )
    A = sp.vstack([Aeq, Ain], format="csc")
    lin = np.concatenate([np.tile(lo, N), np.full(2 * N, -tilt)])
    uin = np.concatenate([np.tile(hi, N), np.full(2 * N, tilt)])

    def bounds(dx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        beq = np.zeros(N * n)
        beq[:n] = -Ad @ dx
        return np.concatenate([beq, lin]), np.concatenate([beq, uin])

    prob = osqp.OSQP()
    l0, u0 = bounds(np.zeros(n))
    prob.setup(
        sp.triu(H, format="csc"),
        np.zeros(H.shape[0]),
        A,
        l0,
        u0,
        verbose=False,
        eps_abs=1e-4,
        eps_rel=1e-4,
        warm_starting=True,
        polishing=False,
        check_termination=5,
    )
    times = []
    for x in states:
        t0 = time.perf_counter()
        dx = mpc.error(x)
        lb, ub = bounds(dx)
        prob.update(l=lb, u=ub)
        res = prob.solve(raise_error=False)
        du = res.x[N * n : N * n + m]
        np.clip(mpc._f_ref + Minv @ du, mpc._fmin, mpc._fmax)
        times.append(time.perf_counter() - t0)
    return np.array(times)


def cvxpy_times(mpc, states: np.ndarray) -> np.ndarray | None:
    try:
        import cvxpy as cp
    except ImportError:
        return None
    Ad, Bd, Q, R, P, Minv, lo, hi = _problem(mpc)
    n, m = Bd.shape
    x0 = cp.Parameter(n)
    X = cp.Variable((N + 1, n))
    U = cp.Variable((N, m))
    tilt = math.radians(TILT)
    cost = cp.quad_form(X[N], P)
    cons = [X[0] == x0]
    for k in range(N):
        cost += cp.quad_form(X[k], Q) + cp.quad_form(U[k], R)
        cons += [X[k + 1] == Ad @ X[k] + Bd @ U[k], Minv @ U[k] >= lo, Minv @ U[k] <= hi, cp.abs(X[k + 1, 3:5]) <= tilt]
    prob = cp.Problem(cp.Minimize(cost), cons)
    times = []
    for x in states:
        t0 = time.perf_counter()
        x0.value = mpc.error(x)
        prob.solve(solver=cp.OSQP, warm_start=True, eps_abs=1e-4, eps_rel=1e-4)
        np.clip(mpc._f_ref + Minv @ U.value[0], mpc._fmin, mpc._fmax)
        times.append(time.perf_counter() - t0)
    return np.array(times)


def control_optimal_times(mpc, states: np.ndarray) -> np.ndarray:
    import control
    import control.optimal as opt

    sys = control.ss(mpc.model.A, mpc.model.B, np.eye(12), 0, dt=mpc.model.dt)
    cost = opt.quadratic_cost(sys, mpc.Q, mpc.R)
    term = opt.quadratic_cost(sys, mpc.P, None)
    *_, Minv, lo, hi = _problem(mpc)
    tilt = math.radians(TILT)
    sel = np.zeros((2, 16))
    sel[0, 3] = sel[1, 4] = 1
    cons = [
        opt.input_range_constraint(sys, -np.full(4, np.inf), np.full(4, np.inf)),
        (__import__("scipy").optimize.LinearConstraint, np.hstack([np.zeros((4, 12)), Minv]), lo, hi),
        (__import__("scipy").optimize.LinearConstraint, sel, -np.full(2, tilt), np.full(2, tilt)),
    ]
    timepts = np.arange(N + 1) * mpc.model.dt
    times = []
    for x in states:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # it prints a summary per solve
            opt.solve_optimal_trajectory(sys, timepts, mpc.error(x), cost, cons, terminal_cost=term)
        times.append(time.perf_counter() - t0)
    return np.array(times)


def main() -> None:
    plant = quadctl.Quadrotor("crazyflie")
    eq = plant.hover((0, 0, 1))
    spec = {"type": "mpc", "Q": Q12, "R": R4, "rate_hz": RATE, "horizon": N, "max_tilt_deg": TILT}
    mpc = build_controller(spec, plant, eq)
    run = simulate(plant, mpc, initial_state(eq, position=(-1.0, 0, 0)), 3.0)
    ours = np.array([i["step_time"] for i in run.info])
    iters = np.array([i["iterations"] for i in run.info])
    ctrl_states = run.x[:: int(1000 / RATE)][: len(ours)]
    rows = [("quadctl MPC (condensed OSQP, warm start)", ours, f"{int(np.median(iters))} median iterations")]
    rows.append(("OSQP sparse formulation, warm start", sparse_osqp(mpc, ctrl_states), ""))
    cv = cvxpy_times(mpc, ctrl_states)
    rows.append(("cvxpy with parameters (OSQP)", cv, "" if cv is not None else "not installed"))
    rows.append(("control.optimal.solve_optimal_trajectory", control_optimal_times(mpc, ctrl_states[:3]), "3 steps"))
    table = Table(
        title=f"MPC step time: Crazyflie, N = {N}, thrust + {TILT:g} deg tilt constraints, eps 1e-4 "
        f"({len(ours)} steps of a 1 m step, same states for every solver)"
    )
    for col in ("solver", "median ms", "p95 ms", "max ms", "note"):
        table.add_column(col, justify="left" if col in ("solver", "note") else "right")
    for name, t, note in rows:
        if t is None:
            table.add_row(name, "-", "-", "-", note)
        else:
            table.add_row(
                name, f"{np.median(t) * 1e3:.3f}", f"{np.percentile(t, 95) * 1e3:.3f}", f"{t.max() * 1e3:.3f}", note
            )
    Console(width=150).print(table)
    print(
        f"quadctl run: status {run.status}, max tilt {math.degrees(run.max_tilt):.3f} deg, "
        f"fallbacks {mpc.fallbacks}, target median <= 0.15 ms"
    )


if __name__ == "__main__":
    main()
