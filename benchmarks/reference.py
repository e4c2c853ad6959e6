"""The fixed reference workload the in-process report is timed against, in the same run.

Timings on this machine vary ~2x between days, so an absolute target means little; a ratio to a fixed
job run alongside does. The job is the analysis a user would write in numpy without quadctl, on a loop
the size of the default study's (24 states, 4 channels, sampled at 500 Hz), with a fixed seed: the
eigen-decomposition, the dense frequency response of every channel at 2000 frequencies (one batched
``numpy.linalg.solve``), and a 5 s linear step response sample by sample. It touches no quadctl code,
so it measures the machine only.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["reference_workload", "time_reference"]

N_STATES, N_CHANNELS, N_FREQ, DT, STEPS = 24, 4, 2000, 0.002, 2500


def reference_workload(seed: int = 0) -> float:
    """Run the job once; a number derived from its results (so nothing is optimised away)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N_STATES, N_STATES)) * (0.9 / np.sqrt(N_STATES))
    B = rng.normal(size=(N_STATES, N_CHANNELS))
    C = rng.normal(size=(N_CHANNELS, N_STATES))
    ev, V = np.linalg.eig(A)
    w = np.logspace(-2, np.log10(np.pi / DT), N_FREQ)
    z = np.exp(1j * w * DT)
    M = z[:, None, None] * np.eye(N_STATES) - A
    X = np.linalg.solve(M, np.broadcast_to(B, (N_FREQ, N_STATES, N_CHANNELS)))
    L = np.einsum("ij,fjk->fik", C, X)
    x = np.zeros(N_STATES)
    x[0] = 1.0
    y = np.empty(STEPS)
    for k in range(STEPS):
        x = A @ x
        y[k] = x[0]
    return float(np.abs(L).sum() + np.abs(ev).sum() + np.abs(V).sum() + y.sum())


def time_reference(repeat: int) -> list[float]:
    """Wall times [s] of ``repeat`` runs of :func:`reference_workload` (after one untimed run)."""
    reference_workload()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        reference_workload()
        out.append(time.perf_counter() - t0)
    return out


if __name__ == "__main__":
    ts = time_reference(10)
    print(f"reference workload: median {sorted(ts)[len(ts) // 2]:.4f} s, best {min(ts):.4f} s")
