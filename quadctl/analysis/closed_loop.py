"""The linearised closed loop: plant (+ motor lag) x controller (+ computation delay).

Continuous controllers give ``dx/dt = A_cl x``; sampled ones (``rate_hz``) the
sampled loop ``x[k+1] = A_cl x[k]`` with the plant (and motor lag) discretised by
zero-order hold and a k-sample computation delay as a shift register.
:func:`broken_loop` opens the loop at one plant input channel for the margins.

State order: plant 12-state, rotor-thrust lag states (one per rotor, when the
vehicle has a motor time constant), controller states (integrators), delay
registers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quadctl.controllers.base import LinearController
from quadctl.linearize import LinearModel, zoh

__all__ = ["ClosedLoop", "axis_loop", "closed_loop", "broken_loop", "channel_ports", "plant_with_lag", "assemble_loop"]


@dataclasses.dataclass(frozen=True, eq=False)
class ClosedLoop:
    """Pieces of the linear loop, and its closed-loop matrix.

    Attributes
    ----------
    A : ndarray
        Closed-loop matrix (continuous or sampled).
    dt : float or None
        Sample period [s] of a sampled loop.
    state_names : tuple of str
    Ap, Bp : ndarray
        Plant (with motor lag) in the loop's domain; input = rotor thrust commands (n).
    T : ndarray, shape (n, m)
        Controller channel -> rotor thrusts (mixer inverse for the wrench).
    ctrl : LinearController
    delay : int
        Computation delay [samples].
    channel_names : tuple of str
        Names of the controller's m input channels.
    """

    A: np.ndarray
    dt: float | None
    state_names: tuple[str, ...]
    Ap: np.ndarray
    Bp: np.ndarray
    T: np.ndarray
    ctrl: LinearController
    delay: int
    channel_names: tuple[str, ...]

    @property
    def n_plant(self) -> int:
        return self.Ap.shape[0]

    def eigen(self) -> tuple[np.ndarray, np.ndarray]:
        """Eigenvalues (sorted by real part, then imaginary) and eigenvectors (columns)."""
        ev, V = np.linalg.eig(self.A)
        order = np.lexsort((ev.imag, ev.real))
        return ev[order], V[:, order]

    def command(self, X: np.ndarray) -> np.ndarray:
        """Controller output deviation du (..., m) at closed-loop states X (..., N)."""
        npl, q = self.n_plant, self.ctrl.n_states
        return X[..., :12] @ self.ctrl.Dc.T + X[..., npl : npl + q] @ self.ctrl.Cc.T

    def applied(self, X: np.ndarray) -> np.ndarray:
        """Input deviation reaching the plant (..., m): the delayed command when there is a delay."""
        if self.delay == 0:
            return self.command(X)
        m = self.T.shape[1]
        return X[..., -m:]


def plant_with_lag(
    A: np.ndarray, B: np.ndarray, names: tuple[str, ...], tau: float
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """A continuous thrust-input plant ``(A, B)`` with one first-order motor lag per rotor appended.

    Parameters
    ----------
    A : ndarray, shape (k, k)
    B : ndarray, shape (k, n)
    names : tuple of str
        The k state names (``F{i}_lag`` are appended).
    tau : float
        Motor time constant [s]; 0 adds nothing.
    """
    n, k = B.shape[1], A.shape[0]
    if tau <= 0:
        return A, B, names
    # Linearised first-order motor: the applied thrust lags the command with time constant tau
    # (F = kF w^2 with w' = (w_c - w) / tau gives dF' = (dF_c - dF) / tau about hover).
    Ap = np.zeros((k + n, k + n))
    Ap[:k, :k] = A
    Ap[:k, k:] = B
    Ap[k:, k:] = -np.eye(n) / tau
    Bp = np.zeros((k + n, n))
    Bp[k:] = np.eye(n) / tau
    return Ap, Bp, names + tuple(f"F{i + 1}_lag" for i in range(n))


def _command_rows(
    npl: int, Cc: np.ndarray, Dc: np.ndarray, m: int, delay: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The selector ``S`` (s, npl) of the plant states the controller reads, and over the loop state
    (plant, controller, delay registers) the rows of the command ``u = Cc xi + Dc S xp`` and of the
    command arriving at the plant (the last delay register, or ``u`` itself), both (m, N)."""
    q, s = Cc.shape[1], Dc.shape[1]
    S = np.zeros((s, npl))
    S[:, :s] = np.eye(s)
    N = npl + q + delay * m
    cmd = np.zeros((m, N))
    cmd[:, :npl] = Dc @ S
    cmd[:, npl : npl + q] = Cc
    if delay == 0:
        return S, cmd, cmd
    arriving = np.zeros((m, N))
    arriving[:, N - m :] = np.eye(m)
    return S, cmd, arriving


def assemble_loop(
    Ap: np.ndarray,
    Bp: np.ndarray,
    T: np.ndarray,
    Ac: np.ndarray,
    Bc: np.ndarray,
    Cc: np.ndarray,
    Dc: np.ndarray,
    delay: int,
    *,
    cut: int | None = None,
    inject: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matrices ``(A, B, C)`` of plant (+ lag) x controller x ``delay``-sample command registers.

    The controller ``xi+ = Ac xi + Bc xs``, ``u = Cc xi + Dc xs`` reads the first ``s = Dc.shape[1]`` plant
    states ``xs``; its channel ``u`` (m) reaches the rotors through ``T`` (n x m). The loop may be opened
    at plant input channel ``cut`` (input ``w`` there, output the command arriving there), or inside the
    controller with ``inject = (Bw, Dw, Cy, Dy)``: ``w`` enters ``xi+`` through ``Bw`` and ``u`` through ``Dw``,
    and the output is the signal ``y = Cy xi + Dy xs`` computed at the break. Otherwise ``B`` and ``C`` are
    empty. State order: plant, controller, delay registers.
    """
    npl, q, m = Ap.shape[0], Ac.shape[0], T.shape[1]
    S, cmd, arriving = _command_rows(npl, Cc, Dc, m, delay)
    N = cmd.shape[1]
    P = np.eye(m)
    if cut is not None:
        P[cut, cut] = 0.0
    width = 0 if cut is None and inject is None else 1
    A = np.zeros((N, N))
    B = np.zeros((N, width))
    C = np.zeros((width, N))
    A[:npl] = Bp @ T @ P @ arriving
    A[:npl, :npl] += Ap
    A[npl : npl + q, :npl] = Bc @ S
    A[npl : npl + q, npl : npl + q] = Ac
    for j in range(delay):
        rows = slice(npl + q + j * m, npl + q + (j + 1) * m)
        if j == 0:
            A[rows] = cmd
        else:
            A[rows, npl + q + (j - 1) * m : npl + q + j * m] = np.eye(m)
    if cut is not None:
        B[:npl, 0] = Bp @ T[:, cut]
        C[0] = arriving[cut]
    elif inject is not None:
        Bw, Dw, Cy, Dy = inject
        if delay == 0:
            B[:npl, 0] = Bp @ T @ Dw[:, 0]
        else:
            B[npl + q : npl + q + m, 0] = Dw[:, 0]
        B[npl : npl + q, 0] = Bw[:, 0]
        C[0, :npl] = Dy[0] @ S
        C[0, npl : npl + q] = Cy[0]
    return A, B, C


def _assemble(
    Ap: np.ndarray, Bp: np.ndarray, T: np.ndarray, ctrl: LinearController, delay: int, cut: int | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loop of a :class:`LinearController` (see :func:`assemble_loop`)."""
    return assemble_loop(Ap, Bp, T, ctrl.Ac, ctrl.Bc, ctrl.Cc, ctrl.Dc, delay, cut=cut)


def closed_loop(
    lin: LinearModel,
    ctrl: LinearController,
    *,
    motor_time_constant: float = 0.0,
    delay_steps: int = 0,
    law_map: np.ndarray | None = None,
) -> ClosedLoop:
    """Closed-loop matrix of ``ctrl`` on the continuous thrust-input plant ``lin``.

    Parameters
    ----------
    lin : LinearModel
        Continuous hover linearisation with ``inputs="thrusts"``.
    ctrl : LinearController
        The controller's linearisation (sampled when ``ctrl.dt`` is set).
    motor_time_constant : float
        [s]; adds one first-order lag per rotor.
    delay_steps : int
        Computation delay in controller samples (sampled loops only).
    law_map : ndarray, shape (n, 4), optional
        How a wrench law turns its wrench into rotor thrusts: the mixer inverse of the vehicle it was
        designed for. ``lin``'s own by default, which is right only when ``lin`` is the design model: a
        flown vehicle whose mixer differs (another yaw moment per thrust) still receives the thrusts of
        the design's mixer inverse, and the loop must carry that mismatch rather than cancel it.
    """
    if lin.inputs != "thrusts" or lin.dt is not None:
        raise ValueError("closed_loop needs the continuous thrust-input linearisation")
    if delay_steps and ctrl.dt is None:
        raise ValueError("a computation delay needs a sampled controller")
    if ctrl.in_flight and ctrl.in_flight == delay_steps:
        # The law holds the commands in flight itself: its oldest is what the delay line delivers.
        ctrl, delay_steps = ctrl.applying_its_commands(), 0
    n = lin.B.shape[1]
    if lin.mixer is None:
        raise ValueError("closed_loop needs the 3-D model's linearisation (with its mixer)")
    if ctrl.input != "wrench":
        T = np.eye(n)
    elif law_map is None:
        T = lin.wrench_map()
    else:
        T = np.asarray(law_map, dtype=float)
        if T.shape != (n, 4):
            raise ValueError(f"law_map has shape {T.shape}; the vehicle's {n} rotors need ({n}, 4)")
    Ap, Bp, names = plant_with_lag(lin.A, lin.B, tuple(lin.state_names), motor_time_constant)
    if ctrl.dt is not None:
        Ap, Bp = zoh(Ap, Bp, ctrl.dt)
    A, _, _ = _assemble(Ap, Bp, T, ctrl, delay_steps, None)
    channels = ("u1", "Mx", "My", "Mz") if ctrl.input == "wrench" else tuple(f"F{i + 1}" for i in range(n))
    names = names + ctrl.state_names + tuple(f"delay{j + 1}_{c}" for j in range(delay_steps) for c in channels)
    return ClosedLoop(
        A=A, dt=ctrl.dt, state_names=names, Ap=Ap, Bp=Bp, T=T, ctrl=ctrl, delay=delay_steps, channel_names=channels
    )


def axis_loop(
    lin: LinearModel, ctrl: LinearController, *, motor_time_constant: float = 0.0, delay_steps: int = 0
) -> ClosedLoop | None:
    """A rotor-thrust law's loop seen at the axis channels (u1, Mx, My, Mz: the mixer's input), or None.

    A rotor's loop-at-a-time margin is not an axis's: breaking one rotor leaves the other three closed,
    which carry most of the axis. Here the law's rotor commands are taken as the wrench they make on the
    flown vehicle (its mixer ``M``) and handed back to the rotors by ``M^-1``: the same closed loop, broken
    per axis. None for a wrench law (its margins are at the axis channels already), a vehicle whose mixer is
    not square (a hexacopter's wrench does not fix its rotor thrusts), or a law that holds its own commands
    in flight (they are rotor thrusts).
    """
    M = lin.mixer
    if ctrl.input != "thrusts" or M is None or M.shape[0] != M.shape[1] or ctrl.in_flight:
        return None
    as_wrench = dataclasses.replace(ctrl, Cc=M @ ctrl.Cc, Dc=M @ ctrl.Dc, input="wrench")
    return closed_loop(
        lin, as_wrench, motor_time_constant=motor_time_constant, delay_steps=delay_steps, law_map=np.linalg.inv(M)
    )


def channel_ports(loop: ClosedLoop) -> tuple[np.ndarray, np.ndarray]:
    """Every channel's injection and output, without assembling its broken loop: rows ``i`` of the
    results (m, N) are ``B[:, 0]`` and ``C[0]`` of :func:`broken_loop` ``(loop, i)``, bit for bit.

    Opening a channel changes only ``A``; the injection (through ``Bp T``) and the command arriving at
    the break are those of the closed loop.
    """
    npl, m = loop.Ap.shape[0], loop.T.shape[1]
    _, _, arriving = _command_rows(npl, loop.ctrl.Cc, loop.ctrl.Dc, m, loop.delay)
    B = np.zeros_like(arriving)
    for i in range(m):
        B[i, :npl] = loop.Bp @ loop.T[:, i]
    return B, arriving


def broken_loop(loop: ClosedLoop, channel: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State-space (A, B, C) from an injection at plant input ``channel`` to the command arriving there.

    With the other channels closed, the loop transfer is ``L = -C (sI - A)^-1 B`` (or in z),
    in the negative-feedback convention of ``control.stability_margins``.
    """
    return _assemble(loop.Ap, loop.Bp, loop.T, loop.ctrl, loop.delay, channel)
