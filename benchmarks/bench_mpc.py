"""MPC step-time benchmark (issue: controllers).

Two problems, each against its peers in the same run. The rigid-body one: Crazyflie (the RotorPy
model, ideal motors), 12 states, 4 inputs, horizon N = 20 at 100 Hz, rotor-thrust and 10 deg tilt
constraints, OSQP eps 1e-4. The lag-aware one (``design_model: lag_augmented``, as in
configs/crazyflie_mpc.yaml): the measured Crazyflie (72 ms motor lag), the prediction model carrying
the four motor states (16 states), the commanded and the predicted motor thrusts bounded, the
motor state from the observer. Where no constraint binds the MPC checks its unconstrained
optimum and solves no QP; the table gives both regimes (steps with and without a QP) and the
fraction that needed one. quadctl's MPC flies a 1 m step in the simulator and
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
from quadctl.controllers.mpc import CARRIED, UNCONSTRAINED, reference_solution
from quadctl.sim import initial_state, simulate

Q12 = [10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1]
R4 = [10, 1e4, 1e4, 1e4]
N, RATE, TILT = 20, 100.0, 10.0


def _problem(mpc):
    """The MPC's prediction model, weights, thrust map and deviation bounds (shared by the peers)."""
    eq = mpc.equilibrium
    lo, hi = mpc._fmin - eq.thrusts, mpc._fmax - eq.thrusts
    pm = mpc.prediction
    return pm.Ad, pm.Bd, mpc.Q, mpc.R, mpc.P, mpc._to_thrusts, lo, hi


def deviations(mpc, states: np.ndarray) -> np.ndarray:
    """The initial state of each QP, as the MPC forms it flying ``states`` one after the other (the
    12-state error; with the motors in the model, also the observer's motor estimate and the commands
    in flight): what the peers are given, so that every solver solves the same QPs."""
    mpc._fresh()  # a fresh OSQP as well: reset() keeps its adapted step size
    out = []
    for x in states:
        out.append(mpc._prediction_state(mpc.error(x)))
        mpc.compute(0.0, x)
    return np.array(out)


def sparse_osqp(mpc, dxs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step times of OSQP on the sparse (non-condensed) formulation of the same MPC, at the QPs'
    initial states ``dxs`` (:func:`deviations`)."""
    import osqp

    Ad, Bd, Q, R, P, Minv, lo, hi = _problem(mpc)
    n, m = Bd.shape
    tilt = math.radians(TILT)
    motors = mpc.prediction.motors
    Hx = sp.block_diag([sp.kron(sp.eye(N - 1), Q), P])
    H = 2 * sp.block_diag([Hx, sp.kron(sp.eye(N), R)], format="csc")
    Ax = sp.kron(sp.eye(N), -sp.eye(n)) + sp.kron(sp.eye(N, k=-1), Ad)
    Aeq = sp.hstack([Ax, sp.kron(sp.eye(N), Bd)])
    sel = np.zeros((2, n))
    sel[0, 3] = sel[1, 4] = 1
    blocks = [
        sp.hstack([sp.csc_matrix((N * Minv.shape[0], N * n)), sp.kron(sp.eye(N), Minv)]),
        sp.hstack([sp.kron(sp.eye(N), sel), sp.csc_matrix((2 * N, N * m))]),
    ]
    lin = [np.tile(lo, N), np.full(2 * N, -tilt)]
    uin = [np.tile(hi, N), np.full(2 * N, tilt)]
    if motors is not None:
        # The predicted motor thrusts, x_1 .. x_N, within the rotor limits too.
        C = motors(Minv)
        blocks.append(sp.hstack([sp.kron(sp.eye(N), C), sp.csc_matrix((N * C.shape[0], N * m))]))
        lin.append(np.tile(lo, N))
        uin.append(np.tile(hi, N))
    A = sp.vstack([Aeq, *blocks], format="csc")
    lin, uin = np.concatenate(lin), np.concatenate(uin)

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
    times, moves = [], []
    for dx in dxs:
        t0 = time.perf_counter()
        lb, ub = bounds(dx)
        prob.update(l=lb, u=ub)
        res = prob.solve(raise_error=False)
        du = res.x[N * n : N * n + m]
        np.clip(mpc._f_ref + Minv @ du, mpc._fmin, mpc._fmax)
        times.append(time.perf_counter() - t0)
        moves.append(du.copy())
    return np.array(times), np.array(moves)


def cvxpy_times(mpc, dxs: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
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
    times, moves = [], []
    for dx in dxs:
        t0 = time.perf_counter()
        x0.value = dx
        prob.solve(solver=cp.OSQP, warm_start=True, eps_abs=1e-4, eps_rel=1e-4)
        if U.value is None:  # infeasible: no move
            times.append(time.perf_counter() - t0)
            moves.append(np.full(m, np.nan))
            continue
        np.clip(mpc._f_ref + Minv @ U.value[0], mpc._fmin, mpc._fmax)
        times.append(time.perf_counter() - t0)
        moves.append(np.array(U.value[0]))
    return np.array(times), np.array(moves)


def control_optimal_times(mpc, dxs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    times, moves = [], []
    for dx in dxs:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # it prints a summary per solve
            res = opt.solve_optimal_trajectory(sys, timepts, dx, cost, cons, terminal_cost=term)
        times.append(time.perf_counter() - t0)
        moves.append(np.asarray(res.inputs)[:, 0])
    return np.array(times), np.array(moves)


def ours(mpc, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """quadctl's MPC on the same states, warm-started from one to the next as in flight."""
    mpc._fresh()  # a fresh OSQP as well: reset() keeps its adapted step size
    times, moves = [], []
    for x in states:
        t0 = time.perf_counter()
        mpc.compute(0.0, x)
        times.append(time.perf_counter() - t0)
        moves.append(mpc._plan[0].copy() if mpc.info().fallback == "none" else np.full(4, np.nan))
    return np.array(times), np.array(moves)


def exact_moves(mpc, dxs: np.ndarray) -> np.ndarray:
    """Reference first moves: the input-space QP solved from scratch by OSQP to 1e-12 (NaN where the
    QP is infeasible: a hard tilt bound the state is already far beyond)."""
    out = []
    for dx in dxs:
        z = reference_solution(mpc.qp, dx)
        out.append(np.full(4, np.nan) if z is None else z[:4])
    return np.array(out)


def first_move_error(moves: np.ndarray, exact: np.ndarray, span: np.ndarray) -> float:
    """Worst per-channel error of the first wrench move [%]: |du - du*| / max(|du*|, 1e-3 span).

    ``span`` is each wrench channel's authority (the mixer over the rotor thrust range); a channel
    below 0.1 % of its authority counts as zero, where a relative error means nothing.
    """
    ok = np.isfinite(exact).all(axis=1)
    err = np.abs(moves[ok] - exact[ok]) / np.maximum(np.abs(exact[ok]), 1e-3 * span)
    return float(np.nanmax(np.where(np.isfinite(err), err, np.inf)) * 100)


def accuracy_states(eq) -> np.ndarray:
    """Offsets from 1e-3 to 1 (m, rad) along position, attitude and mixed directions."""
    dirs = np.array([[1, 0, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0], [1, -1, 1, 0, 0, 0], [0, 0, 0, 1, 0, 0],
                     [0, 0, 0, 1, -1, 1], [1, 1, 1, 1, 1, 1], [-1, 0.5, 0, 0, 0.3, 0]], dtype=float)  # fmt: skip
    out = []
    for off in (1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0):
        for d in dirs:
            x = eq.x.copy()
            x[:6] += off * d
            out.append(x)
    return np.array(out)


def problem(title: str, vehicle: str, extra: dict, peers: bool) -> float | None:
    """One problem's table and regime lines; returns quadctl's median step time over sparse OSQP's."""
    plant = quadctl.Quadrotor(quadctl.load_vehicle(vehicle))
    eq = plant.hover((0, 0, 1))
    spec = {"type": "mpc", "Q": Q12, "R": R4, "rate_hz": RATE, "horizon": N, "max_tilt_deg": TILT, **extra}
    mpc = build_controller(spec, plant, eq)
    run = simulate(plant, mpc, initial_state(eq, position=(-1.0, 0, 0)), 3.0)
    iters = np.array([i.iterations for i in run.info])
    ctrl_states = run.x[:: int(1000 / RATE)][: len(run.info)]
    acc_states = accuracy_states(eq)
    run_dx, acc_dx = deviations(mpc, ctrl_states), deviations(mpc, acc_states)
    v = plant.vehicle
    span = np.abs(v.mixer) @ (v.thrust_max - v.thrust_min)
    exact_run, exact_acc = exact_moves(mpc, run_dx), exact_moves(mpc, acc_dx)
    n_infeasible = int((~np.isfinite(exact_acc).all(axis=1)).sum())
    run_fallbacks = sum(i.fallback != "none" for i in run.info)
    solvers = [
        ("quadctl MPC (condensed, closed-loop form, OSQP)", lambda st, dx: ours(mpc, st)),
        ("OSQP sparse formulation, warm start", lambda st, dx: sparse_osqp(mpc, dx)),
    ]
    if peers:
        solvers.append(("cvxpy with parameters (OSQP)", lambda st, dx: cvxpy_times(mpc, dx)))
    table = Table(
        title=f"{title}: N = {N}, thrust + {TILT:g} deg tilt constraints, eps 1e-4; times on the "
        f"{len(ctrl_states)} states of a 1 m step, first-move error on those and on {len(acc_states)} offsets "
        f"1e-3 .. 1 (m, rad) ({n_infeasible} infeasible under the hard tilt bound, left out)"
    )
    for col in ("solver", "median ms", "p95 ms", "max ms", "err 1 m step [%]", "err offsets [%]", "note"):
        table.add_column(col, justify="left" if col in ("solver", "note") else "right")
    # A constraint binds where the unconstrained optimum fails a constraint: OSQP solves, or the last
    # step's active set carried on does.
    qp_steps = np.array([i.status != UNCONSTRAINED for i in run.info])
    carried = np.array([i.status == CARRIED for i in run.info])
    peer_t: np.ndarray | None = None
    for name, solve in solvers:
        res_run, res_acc = solve(ctrl_states, run_dx), solve(acc_states, acc_dx)
        if res_run is None or res_acc is None:
            table.add_row(name, "-", "-", "-", "-", "-", "not installed")
            continue
        (t, mv), (_, mv_acc) = res_run, res_acc
        note = ""
        if name.startswith("quadctl"):
            note = f"QP on {100 * qp_steps.mean():.0f} % of steps"
            if qp_steps.any():
                osqp_steps = qp_steps & ~carried
                note += f" ({100 * carried[qp_steps].mean():.0f} % of them on the carried active set"
                if osqp_steps.any():
                    note += f", OSQP's median {int(np.median(iters[osqp_steps]))} iterations"
                note += ")"
            ours_t = t
        elif name.startswith("OSQP sparse"):
            peer_t = t
        table.add_row(
            name,
            f"{np.median(t) * 1e3:.3f}",
            f"{np.percentile(t, 95) * 1e3:.3f}",
            f"{t.max() * 1e3:.3f}",
            f"{first_move_error(mv, exact_run, span):.3g}",
            f"{first_move_error(mv_acc, exact_acc, span):.3g}",
            note,
        )
    if peers:
        t, mv = control_optimal_times(mpc, run_dx[:3])
        table.add_row(
            "control.optimal.solve_optimal_trajectory",
            f"{np.median(t) * 1e3:.3f}",
            f"{np.percentile(t, 95) * 1e3:.3f}",
            f"{t.max() * 1e3:.3f}",
            f"{first_move_error(mv, exact_run[:3], span):.3g}",
            "-",
            "3 steps",
        )
    Console(width=170).print(table)
    ratio_all = None
    if peer_t is not None:
        # The same states in each regime: where quadctl solved no QP (no constraint binds) and where it did.
        for label, sel in (("no constraint binds", ~qp_steps), ("a constraint binds", qp_steps)):
            if sel.any():
                ratio = np.median(ours_t[sel]) / np.median(peer_t[sel])
                print(
                    f"{label} ({int(sel.sum())} steps): quadctl median {np.median(ours_t[sel]) * 1e3:.3f} ms, "
                    f"sparse OSQP {np.median(peer_t[sel]) * 1e3:.3f} ms: {ratio:.3f}x"
                )
        ratio_all = float(np.median(ours_t) / np.median(peer_t))
        print(f"all steps: {ratio_all:.3f}x sparse OSQP (median step time)")
    print(
        f"quadctl run: status {run.status}, max tilt {math.degrees(run.max_tilt):.3f} deg, "
        f"fallbacks {run_fallbacks}; target: first-move error <= 0.5 % on the offsets. Error = "
        "|du - du*| / max(|du*|, 1e-3 x channel authority), worst channel and state."
    )
    return ratio_all


def main() -> None:
    problem("MPC step, rigid body: Crazyflie (RotorPy, ideal motors)", "crazyflie_rotorpy", {}, peers=True)
    print()
    ratio = problem(
        "MPC step, lag-aware: the measured Crazyflie (72 ms motor lag, 16 prediction states, motor thrusts bounded)",
        "crazyflie",
        {"design_model": "lag_augmented", "R": [10, 3.0e5, 3.0e5, 1.0e5]},
        peers=False,
    )
    if ratio is not None:
        print(f"lag-aware problem: {ratio:.3f}x sparse OSQP overall (goal <= 0.15x)")


if __name__ == "__main__":
    main()
