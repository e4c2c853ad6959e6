"""A frozen design: the linear law a study designed, read back from its exported gain file.

``quadctl export STUDY --to yaml|json`` writes the designed controller as data (the
:class:`GainFile` schema below): the gain ``K`` over the 12-state, the controller's
own linear states (integrators) if it has any, the equilibrium, the rate, the mixer
and its inverse. ``controller: {type: static, gain_file: FILE}`` flies and analyses
that law without redesigning it::

    du = -K (x - x_ref) + C xi          xi+ = A xi + B (x - x_ref)    (sampled at rate_hz)
    F  = clip(M_inv (u_ref + du))      (M_inv = identity for the thrusts channel)

with the yaw error wrapped, and the integrators held while a rotor saturates when
``anti_windup`` is set (as LQI and the PD cascade do). A continuous design (no
rate) steps its integrators by forward Euler over the elapsed time, as
:class:`~quadctl.controllers.base.Integrator` does.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field

from quadctl.controllers.base import LinearController, StateFeedback
from quadctl.controllers.compiled import CompiledLaw
from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, Quadrotor
from quadctl.states import STATE_NAMES
from quadctl.validation import Matrix, StrictModel, load_yaml, validate

__all__ = ["GainFile", "StaticLaw", "GAIN_FORMAT", "read_gain_file", "gain_record"]

#: The ``format`` tag of a gain file (bumped if the layout ever changes).
GAIN_FORMAT = "quadctl-gains/1"


class GainEquilibrium(StrictModel):
    """Operating point of the frozen law."""

    position: tuple[float, float, float] = Field(description="[m]")
    yaw: float = Field(description="[rad]")
    inputs: list[float] = Field(description="u_ref in the law's channel [N, N m] or [N]")
    thrusts: list[float] = Field(description="hover rotor thrusts [N]")


class GainIntegrators(StrictModel):
    """The law's own linear states: ``xi+ = A xi + B dx`` (continuous: ``xi' = ...``), ``du += C xi``."""

    names: list[str]
    A: Matrix
    B: Matrix
    C: Matrix
    in_flight: int = Field(
        default=0, ge=0, le=100, description="the last in_flight x m states are the law's commands in flight"
    )
    E: Matrix | None = Field(
        default=None,
        description="q x m: the states also take E (g - du), g the command the rotors gave (after their limits) "
        "in the law's channel: an observer fed with what the rotors did (0 inside the limits)",
    )
    held: list[int] | None = Field(
        default=None, description="the states anti-windup holds while a rotor saturates (default: all)"
    )


class GainFile(StrictModel):
    """A designed controller as data (what ``quadctl export --to yaml|json`` writes)."""

    format: Literal["quadctl-gains/1"]
    study: str
    quadctl_version: str
    controller: str = Field(description="the study's controller.type")
    input: Literal["wrench", "thrusts"]
    rate_hz: float | None = Field(gt=0)
    states: list[str]
    units: list[str]
    equilibrium: GainEquilibrium
    K: Matrix
    integrators: GainIntegrators | None = None
    anti_windup: bool = False
    mixer: Matrix
    mixer_inverse: Matrix
    thrust_min: list[float]
    thrust_max: list[float]
    verdict: str | None = None
    margins: dict[str, Any] | None = None
    note: str | None = None


def read_gain_file(path: str | Path, base_dir: Path | None = None, where: str = "controller.gain_file") -> GainFile:
    """Read and validate a gain file (YAML or JSON, by content)."""
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.exists():
        raise ConfigError(where, "file not found", str(p))
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(where, f"not a readable JSON gain file ({exc})", str(p)) from None
    else:
        data = load_yaml(p)
    return validate(GainFile, data, prefix=(str(p),))


def _matrix(value: Matrix, shape: tuple[int, int], where: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ConfigError(where, f"must be a finite {shape[0]} x {shape[1]} matrix", list(arr.shape))
    return arr


class StaticLaw(StateFeedback):
    """The frozen linear law of a :class:`GainFile`, on the study's vehicle.

    Parameters
    ----------
    plant : Quadrotor
        The study's vehicle (its rotor limits clip the thrusts).
    gains : GainFile
    path : str
        Where errors point (``controller.gain_file``).
    """

    def __init__(self, plant: Quadrotor, gains: GainFile, *, path: str = "controller.gain_file") -> None:
        v = plant.vehicle
        n = v.n_rotors
        if gains.states != list(STATE_NAMES):
            raise ConfigError(f"{path}: states", f"must be the 12-state order {', '.join(STATE_NAMES)}", gains.states)
        if len(gains.equilibrium.thrusts) != n:
            raise ConfigError(
                f"{path}: equilibrium.thrusts",
                f"the file was written for {len(gains.equilibrium.thrusts)} rotors; the vehicle has {n}",
            )
        m = 4 if gains.input == "wrench" else n
        K = _matrix(gains.K, (m, 12), f"{path}: K")
        Minv = _matrix(gains.mixer_inverse, (n, 4), f"{path}: mixer_inverse")
        u_ref = np.asarray(gains.equilibrium.inputs, dtype=float)
        if u_ref.shape != (m,):
            raise ConfigError(f"{path}: equilibrium.inputs", f"needs {m} numbers for input '{gains.input}'", len(u_ref))
        notes = []
        channel = gains.input
        if channel == "wrench" and not np.allclose(Minv, v.mixer_inv, rtol=1e-9, atol=1e-12):
            # The frozen controller allocates with its own inverse mixer: analyse it in rotor thrusts.
            K, u_ref, channel = Minv @ K, Minv @ u_ref, "thrusts"
            notes.append("the file's mixer differs from this vehicle's: the law is analysed in rotor thrusts")
        # The set-point is the file's; u_ref (below) is the file's too, whatever this vehicle needs to hover.
        eq = plant.hover(gains.equilibrium.position, gains.equilibrium.yaw)
        super().__init__(plant, K, eq, input=channel, rate_hz=gains.rate_hz)
        self._u_ref = u_ref
        self._f_ref = self._to_thrusts @ u_ref
        self.gains = gains
        q = 0
        if gains.integrators is not None:
            q = len(gains.integrators.names)
            wq = f"{path}: integrators"
            self._Ac = _matrix(gains.integrators.A, (q, q), f"{wq}.A")
            self._Bc = _matrix(gains.integrators.B, (q, 12), f"{wq}.B")
            Cc = _matrix(gains.integrators.C, (len(gains.K), q), f"{wq}.C")
            self._Cc = Minv @ Cc if channel != gains.input else Cc
            self._names = tuple(gains.integrators.names)
            if gains.integrators.in_flight * Cc.shape[0] > q:
                raise ConfigError(
                    f"{wq}.in_flight", f"more commands in flight than the law's {q} states", gains.integrators.in_flight
                )
            # Analysed in rotor thrusts, the law's commands in flight stay in its own channel: they are not
            # the thrusts the delay line carries, so the loop keeps the simulator's copy.
            self._in_flight = gains.integrators.in_flight if channel == gains.input else 0
            # What the rotors gave, fed back: E (g - du) with g - du = M (F_sat - F) in the file's channel.
            E = gains.integrators.E
            self._E_thr: np.ndarray | None = None
            M = _matrix(gains.mixer, (4, n), f"{path}: mixer") if gains.input == "wrench" else np.eye(n)
            if E is not None:
                self._E_thr = _matrix(E, (q, len(gains.K)), f"{wq}.E") @ M
            held = list(range(q)) if gains.integrators.held is None else gains.integrators.held
            if any(not 0 <= i < q for i in held):
                raise ConfigError(f"{wq}.held", f"state indices must lie in [0, {q})", held)
            self._held = np.zeros(q, dtype=bool)
            self._held[held] = True
        else:
            self._in_flight = 0
            self._E_thr, self._held = None, np.zeros(0, dtype=bool)
            self._Ac, self._Bc, self._names = np.zeros((0, 0)), np.zeros((0, 12)), ()
            self._Cc = np.zeros((self.K.shape[0], 0))  # in the channel analysed (thrusts if converted)
        self.n_integrators = q
        self.anti_windup = gains.anti_windup
        self.notes = tuple(notes)
        self.reset()

    def reset(self) -> None:
        self._xi: np.ndarray | None = None
        self._t_prev: float | None = None
        self._pending: np.ndarray | None = None

    def _fresh(self) -> None:
        self.reset()

    def compiled_law(self) -> CompiledLaw | None:
        """Static gains run compiled; a law with its own states runs in Python."""
        return super().compiled_law() if self.n_integrators == 0 else None

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        if self.n_integrators == 0:
            return super().compute(t, x)
        x = np.asarray(x, dtype=float)
        e = self.error(x)
        shape = (*x.shape[:-1], self.n_integrators)
        if self._xi is None or self._xi.shape != shape:
            self._xi, self._t_prev, self._pending = np.zeros(shape), None, None
        if self.rate_hz is None and self._pending is not None and self._t_prev is not None:
            self._xi = self._xi + (t - self._t_prev) * self._pending
        u = self._u_ref - e @ self.K.T + self._xi @ self._Cc.T
        f = u @ self._to_thrusts.T
        sat = np.minimum(np.maximum(f, self._fmin), self._fmax)
        active = ~np.any(sat != f, axis=-1) if self.anti_windup else np.ones(x.shape[:-1], dtype=bool)
        step = self._xi @ self._Ac.T + e @ self._Bc.T
        if self._E_thr is not None:
            step = step + (sat - f) @ self._E_thr.T
        hold = ~active[..., None] & self._held
        if self.rate_hz is None:
            self._pending = np.where(hold, 0.0, step)
            self._t_prev = t
        else:
            self._xi = np.where(hold, self._xi, step)
        return sat

    def linear_controller(self) -> LinearController:
        """The frozen law exactly (``Dc = -K``; integrators as written)."""
        dt = None if self.rate_hz is None else 1.0 / self.rate_hz
        return LinearController(
            self._Ac, self._Bc, self._Cc, -self.K, dt, self.input, self._names, in_flight=self._in_flight
        )

    def linear_gain(self) -> np.ndarray:
        return self.linear_controller().gain


def gain_record(
    *,
    study: str,
    version: str,
    kind: str,
    linear: LinearController,
    equilibrium: Equilibrium,
    plant: Quadrotor,
    anti_windup: bool,
    verdict: str | None = None,
    margins: dict[str, Any] | None = None,
    note: str | None = None,
    feedback: np.ndarray | None = None,
    held: list[int] | None = None,
) -> dict[str, Any]:
    """The gain file's content for a designed law (plain data, in :class:`GainFile`'s layout);
    ``feedback`` and ``held``: the law's ``E`` and the states its anti-windup holds (see
    :class:`GainIntegrators`), when it has them."""
    from quadctl.states import UNITS

    v = plant.vehicle
    inputs = equilibrium.inputs(linear.input).astype(float)
    q = linear.n_states
    return {
        "format": GAIN_FORMAT,
        "study": study,
        "quadctl_version": version,
        "controller": kind,
        "input": linear.input,
        "rate_hz": None if linear.dt is None else 1.0 / linear.dt,
        "states": list(STATE_NAMES),
        "units": list(UNITS),
        "equilibrium": {
            "position": [float(c) for c in equilibrium.position],
            "yaw": float(equilibrium.yaw),
            "inputs": inputs.tolist(),
            "thrusts": equilibrium.thrusts.astype(float).tolist(),
        },
        "K": (-linear.Dc).tolist(),
        "integrators": None
        if q == 0
        else {
            "names": list(linear.state_names),
            "A": linear.Ac.tolist(),
            "B": linear.Bc.tolist(),
            "C": linear.Cc.tolist(),
            "in_flight": linear.in_flight,
            **({} if feedback is None else {"E": np.asarray(feedback, dtype=float).tolist()}),
            **({} if held is None else {"held": list(held)}),
        },
        "anti_windup": anti_windup,
        "mixer": v.mixer.tolist(),
        "mixer_inverse": v.mixer_inv.tolist(),
        "thrust_min": v.thrust_min.astype(float).tolist(),
        "thrust_max": v.thrust_max.astype(float).tolist(),
        "verdict": verdict,
        "margins": margins,
        "note": note,
    }
