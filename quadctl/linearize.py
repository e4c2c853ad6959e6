"""Linearisation about an equilibrium: :class:`LinearModel` and :func:`linearize`.

``method="analytic"`` uses the plant's hand-derived Jacobian; ``"numeric"`` is an
independent check by central differences on the nonlinear dynamics.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, InputKind, PlanarQuadrotor, Quadrotor, input_kind

if TYPE_CHECKING:
    import control

__all__ = ["LinearModel", "Subsystem", "linearize", "numeric_jacobian", "controllability_rank", "zoh"]


def numeric_jacobian(f: Any, x: np.ndarray, u: np.ndarray, *, rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobians of ``f(x, u)``.

    The error is O(h^2) truncation plus O(eps/h) rounding; with ``h = 1e-6
    max(1, |x_j|)`` both stay near 1e-10 relative for the quadrotor.

    Returns
    -------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)

    def columns(z: np.ndarray, g: Any) -> np.ndarray:
        cols = []
        for j in range(len(z)):
            h = rel_step * max(1.0, abs(z[j]))
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            cols.append((g(zp) - g(zm)) / (2 * h))
        return np.column_stack(cols)

    A = columns(x, lambda z: f(z, u))
    B = columns(u, lambda z: f(x, z))
    return A, B


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Ad, Bd)`` of ``(A, B)`` over ``dt`` [s] (exact matrix exponential)."""
    import scipy.linalg  # scipy.linalg costs ~0.2 s to import; most callers never discretise

    n, m = B.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = A * dt
    blk[:n, n:] = B * dt
    E = scipy.linalg.expm(blk)
    return E[:n, :n], E[:n, n:]


def controllability_rank(A: np.ndarray, B: np.ndarray) -> int:
    """Rank of ``[B, AB, ..., A^(n-1) B]``, with a tolerance scaled to its columns.

    Columns are normalised first: the quadrotor's B mixes 1/m and 1/I entries
    that differ by five orders of magnitude.
    """
    n = A.shape[0]
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    C = np.hstack(blocks)
    norms = np.linalg.norm(C, axis=0)
    C = C[:, norms > 0] / norms[norms > 0]
    if C.size == 0:
        return 0
    return int(np.linalg.matrix_rank(C, tol=1e-9 * max(C.shape)))


@dataclasses.dataclass(frozen=True, eq=False)
class Subsystem:
    """A decoupled block of a linear model: the states and inputs that only talk to each other."""

    name: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    A: np.ndarray
    B: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class LinearModel:
    """``dx/dt = A dx + B du`` (or ``dx[k+1] = A dx[k] + B du[k]`` when ``dt`` is set) about an equilibrium.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    state_names, input_names : tuple of str
    equilibrium : Equilibrium
    inputs : {"thrusts", "wrench"}
    dt : float or None
        Sample period [s] of a discretised model; None when continuous.
    mixer : ndarray, shape (4, n), optional
        The vehicle's mixer, for models with thrust inputs.
    mixer_inv : ndarray, shape (n, 4), optional
        Its pseudo-inverse (the vehicle's own, numpy's ``pinv`` bit for bit).
    """

    A: np.ndarray
    B: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    equilibrium: Equilibrium
    inputs: InputKind
    dt: float | None = None
    mixer: np.ndarray | None = None
    mixer_inv: np.ndarray | None = None

    def wrench_map(self) -> np.ndarray:
        """``mixer^+`` (n, 4): thrusts from a wrench, the vehicle's when known (ValueError without a mixer)."""
        if self.mixer is None:
            raise ValueError("the model has no mixer")
        return np.linalg.pinv(self.mixer) if self.mixer_inv is None else self.mixer_inv

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def is_discrete(self) -> bool:
        return self.dt is not None

    @property
    def controllability_rank(self) -> int:
        """Rank of the controllability matrix (12 at hover, 6 for the planar model)."""
        return controllability_rank(self.A, self.B)

    @property
    def controllable(self) -> bool:
        return self.controllability_rank == self.n_states

    def eigenvalues(self) -> np.ndarray:
        """Open-loop eigenvalues, sorted by real part then imaginary part."""
        ev = np.linalg.eigvals(self.A)
        return ev[np.lexsort((ev.imag, ev.real))]

    def to_statespace(self) -> control.StateSpace:
        """python-control ``StateSpace`` with named states and inputs (outputs = full state)."""
        import control

        n = self.n_states
        return control.ss(
            self.A,
            self.B,
            np.eye(n),
            np.zeros((n, self.n_inputs)),
            dt=0 if self.dt is None else self.dt,
            states=list(self.state_names),
            inputs=list(self.input_names),
            outputs=list(self.state_names),
        )

    def augmented(self, A: np.ndarray, B: np.ndarray, names: Sequence[str]) -> LinearModel:
        """This model's inputs driving ``(A, B)`` over its states followed by ``names`` (a design model
        that carries more states: error integrators, motor states, commands in flight)."""
        A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
        state_names = (*self.state_names, *names)
        if A.shape != (len(state_names), len(state_names)) or B.shape != (len(state_names), self.n_inputs):
            raise ValueError(f"(A, B) of shapes {A.shape}, {B.shape} do not fit {len(state_names)} states")
        return dataclasses.replace(self, A=A, B=B, state_names=state_names)

    def discretize(self, rate_hz: float) -> LinearModel:
        """Zero-order-hold discretisation at ``rate_hz`` [Hz] (exact matrix exponential)."""
        if self.dt is not None:
            raise ValueError("model is already discrete")
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError("rate_hz", "must be > 0", rate_hz)
        dt = 1.0 / rate_hz
        Ad, Bd = zoh(self.A, self.B, dt)
        return dataclasses.replace(self, A=Ad, B=Bd, dt=dt)

    def subsystems(self, tol: float = 1e-9) -> list[Subsystem]:
        """Split into decoupled blocks (connected components of the A/B coupling graph).

        For thrust inputs every rotor drives several states, so the split is
        computed on the equivalent wrench inputs ``B @ mixer^-1``. At yaw 0 on a
        principal-axis vehicle this gives the four hover chains x-theta,
        y-phi, z and psi; at yaw != 0 the lateral chains are coupled (both x
        and y respond to phi and theta), giving one x-y-phi-theta block.
        """
        B = self.B
        names_in = self.input_names
        if self.inputs == "thrusts" and self.mixer is not None:
            # B_wrench = B_thrusts @ mixer^+ is exact because mixer @ mixer^+ = I (full row rank).
            B = self.B @ self.wrench_map()
            names_in = ("u1", "Mx", "My", "Mz")
        n, m = self.n_states, self.n_inputs
        parent = list(range(n + m))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        def union(i: int, j: int) -> None:
            parent[find(i)] = find(j)

        scale_a = max(np.abs(self.A).max(), 1.0)
        for i, j in zip(*np.nonzero(np.abs(self.A) > tol * scale_a), strict=True):
            union(int(i), int(j))
        scale_b = max(np.abs(B).max(), 1.0)
        for i, j in zip(*np.nonzero(np.abs(B) > tol * scale_b), strict=True):
            union(int(i), n + int(j))
        groups: dict[int, list[int]] = {}
        for k in range(n + m):
            groups.setdefault(find(k), []).append(k)
        out = []
        for members in groups.values():
            s_idx = [k for k in members if k < n]
            i_idx = [k - n for k in members if k >= n]
            if not s_idx:
                continue
            config = [
                self.state_names[k] for k in s_idx if self.state_names[k] in ("x", "y", "z", "phi", "theta", "psi")
            ]
            name = "-".join(config) if config else "-".join(self.state_names[k] for k in s_idx)
            out.append(
                Subsystem(
                    name=name,
                    states=tuple(self.state_names[k] for k in s_idx),
                    inputs=tuple(names_in[k] for k in i_idx),
                    A=self.A[np.ix_(s_idx, s_idx)],
                    B=B[np.ix_(s_idx, i_idx)],
                )
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON-ready)."""
        ev = self.eigenvalues()
        return {
            "states": list(self.state_names),
            "inputs": list(self.input_names),
            "input_kind": self.inputs,
            "dt": self.dt,
            "equilibrium": {
                "x": self.equilibrium.x.tolist(),
                "thrusts": self.equilibrium.thrusts.tolist(),
                "wrench": self.equilibrium.wrench.tolist(),
            },
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
            "controllability_rank": self.controllability_rank,
            "controllable": self.controllable,
            "subsystems": [
                {"name": s.name, "states": list(s.states), "inputs": list(s.inputs)} for s in self.subsystems()
            ],
        }


def linearize(
    plant: Quadrotor | PlanarQuadrotor,
    equilibrium: Equilibrium | None = None,
    *,
    inputs: InputKind = "thrusts",
    method: Literal["analytic", "numeric"] = "analytic",
) -> LinearModel:
    """Linearise ``plant`` about ``equilibrium`` (default: hover at the origin, yaw 0).

    Parameters
    ----------
    plant : Quadrotor or PlanarQuadrotor
    equilibrium : Equilibrium, optional
    inputs : {"thrusts", "wrench"}
        Rotor thrusts ``F_i`` [N] or the virtual inputs ``[u1, Mx, My, Mz]``
        (the planar model always uses ``[u1, u2]``).
    method : {"analytic", "numeric"}

    Returns
    -------
    LinearModel
    """
    inputs = input_kind(inputs)
    if method not in ("analytic", "numeric"):
        raise ConfigError("method", "must be 'analytic' or 'numeric'", method)
    if isinstance(plant, PlanarQuadrotor):
        inputs = "wrench"
    eq = plant.hover() if equilibrium is None else equilibrium
    u = eq.inputs(inputs)
    if method == "analytic":
        A, B = plant.jacobian(eq.x, u, inputs)
    else:
        A, B = numeric_jacobian(lambda x, uu: plant.f(x, uu, inputs), eq.x, u)
    return LinearModel(
        A=A,
        B=B,
        state_names=tuple(plant.state_names),
        input_names=plant.input_names(inputs),
        equilibrium=eq,
        inputs=inputs,
        mixer=plant.vehicle.mixer if isinstance(plant, Quadrotor) else None,
        mixer_inv=plant.vehicle.mixer_inv if isinstance(plant, Quadrotor) else None,
    )
