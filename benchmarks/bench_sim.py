"""Simulator speed benchmark (issue: nonlinear closed-loop simulator).

Measures, in one run on this machine:

1. one 10 s hover recovery, LQR at 500 Hz, RK4 physics at 1 kHz (target >= 100x real time);
2. a batch of 1,000 initial conditions x 5 s at 1 kHz (target >= 1e6 vehicle-steps per second);
3. the peer: RotorPy (pip install rotorpy) flying its SE3 controller on its Crazyflie for 10 s
   at its default 100 Hz, when it is installed.

Run: ``python benchmarks/bench_sim.py`` (add ``--repeat N`` for more timing repeats).
"""

from __future__ import annotations

import argparse
import time

import control
import numpy as np
from rich.console import Console
from rich.table import Table

import quadctl
from quadctl.controllers.base import StateFeedback
from quadctl.sim import initial_state, simulate, simulate_batch


def _lqr(plant: quadctl.Quadrotor, eq: quadctl.Equilibrium) -> np.ndarray:
    lin = quadctl.linearize(plant, eq, inputs="wrench")
    Q = np.diag([10, 10, 10, 1, 1, 1, 1, 1, 1, 0.1, 0.1, 0.1])
    R = np.diag([10, 1e4, 1e4, 1e4])
    return control.lqr(lin.A, lin.B, Q, R)[0]


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def rotorpy_hover(seconds: float) -> float | None:
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.environments import Environment
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None
    init = {
        "x": np.array([0.5, 0.0, 0.0]),
        "v": np.zeros(3),
        "q": np.array([0, 0, 0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, 1788.53),
    }
    env = Environment(
        vehicle=Multirotor(quad_params, initial_state=init),
        controller=SE3Control(quad_params),
        trajectory=HoverTraj(),
        sim_rate=100,
    )
    t0 = time.perf_counter()
    env.run(t_final=seconds, plot=False, animate_bool=False, verbose=False)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    plant = quadctl.Quadrotor(quadctl.load_vehicle("crazyflie"))
    eq = plant.hover((0, 0, 1))
    ctrl = StateFeedback(plant, _lqr(plant, eq), eq, rate_hz=500.0)
    x0 = initial_state(eq, position=(0.5, 0, 0), attitude=(0.1, 0, 0))
    simulate(plant, ctrl, x0, 0.1)  # compile / load the cached kernel outside the timing
    single = best_of(lambda: simulate(plant, ctrl, x0, 10.0), args.repeat)
    rng = np.random.default_rng(0)
    X0 = np.tile(x0, (1000, 1))
    X0[:, 0:3] += rng.normal(scale=0.3, size=(1000, 3))
    batch = best_of(lambda: simulate_batch(plant, ctrl, X0, 5.0, output_rate_hz=100.0), max(1, args.repeat // 2))
    peer = rotorpy_hover(10.0)

    table = Table(title="quadctl simulator speed (wall clock, best of repeats)")
    for col in ("case", "wall [s]", "simulated s / wall s", "vehicle-steps / s", "target"):
        table.add_column(col, justify="right" if col != "case" else "left")
    table.add_row(
        "quadctl: 10 s hover recovery, LQR 500 Hz, RK4 1 kHz",
        f"{single:.4f}",
        f"{10 / single:.0f}x",
        f"{10_000 / single:,.0f}",
        ">= 100x",
    )
    table.add_row(
        "quadctl: batch 1000 runs x 5 s, RK4 1 kHz",
        f"{batch:.3f}",
        f"{5000 / batch:.0f}x",
        f"{1000 * 5000 / batch:,.0f}",
        ">= 1,000,000 / s",
    )
    if peer is None:
        table.add_row("RotorPy 10 s hover, SE3 at 100 Hz", "not installed", "-", "-", "peer")
    else:
        table.add_row(
            "RotorPy 10 s hover, SE3 at 100 Hz", f"{peer:.3f}", f"{10 / peer:.1f}x", f"{1000 / peer:,.0f}", "peer"
        )
    Console(width=150).print(table)


if __name__ == "__main__":
    main()
