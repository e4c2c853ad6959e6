"""The controller protocol the simulator talks to, and the simplest controllers.

A controller maps the measured 12-state to rotor thrusts [N]. ``rate_hz`` is
its sample rate (``None``: every physics step). The simulator applies the
rotor limits itself; a controller may saturate too (the state-feedback laws do,
so their output is what the rotors can give).

Controllers that are linear state feedback (LQR, LQI, PD cascade at hover)
also accept a batch of states ``(N, 12)``, which is what lets
:func:`quadctl.simulate_batch` run thousands of vehicles in one pass.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal, Protocol, TypeVar, runtime_checkable

import numpy as np

from quadctl.controllers.compiled import LAW_FEEDBACK, CompiledLaw, integrator_mode
from quadctl.controllers.info import ControllerInfo
from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, InputKind, Quadrotor, input_kind
from quadctl.states import YAW, wrap_angle

if TYPE_CHECKING:
    from quadctl.linearize import LinearModel

__all__ = [
    "Controller",
    "ControllerBase",
    "PositionYawSetPoint",
    "SetPointController",
    "ConstantThrusts",
    "HoverFeedforward",
    "Integrator",
    "LawMaps",
    "LinearController",
    "Loops",
    "StateFeedback",
    "as_controller",
]


@runtime_checkable
class Controller(Protocol):
    """What the simulator needs from a controller.

    Attributes
    ----------
    rate_hz : float or None
        Sample rate [Hz]; None = every physics step.
    """

    rate_hz: float | None

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        """Rotor thrusts [N], shape (n,) for x of shape (12,) (or (N, n) for (N, 12) where supported)."""
        ...

    def reset(self) -> None:
        """Forget internal state (integrators, warm starts) before a new run."""
        ...

    def info(self) -> ControllerInfo | None:
        """What the controller did since :meth:`reset` (counts, last solve) as a record; None when nothing
        to say."""
        ...

    def compiled_law(self) -> CompiledLaw | None:
        """The law as data for the simulator's compiled loop, or None to be called from Python."""
        ...


@runtime_checkable
class SetPointController(Controller, Protocol):
    """A designed controller the analysis can read and fly to other set-points without redesigning it."""

    def with_reference(
        self, position: Sequence[float] | np.ndarray | None = None, yaw: float | None = None
    ) -> Controller:
        """A reset copy flying to ``position`` [m] / ``yaw`` [rad]; the design is shared."""
        ...

    def linear_controller(self) -> LinearController:
        """The law's exact linearisation at hover (for the closed-loop analysis)."""
        ...

    def linear_gain(self) -> np.ndarray:
        """The gain over ``[dx, integrator states]`` in the law's input channel."""
        ...


class ControllerBase:
    """Defaults for the optional parts of :class:`Controller`: subclass it for a custom controller.

    A subclass sets ``rate_hz`` and implements :meth:`compute`.
    """

    rate_hz: float | None = None

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        return None

    def info(self) -> ControllerInfo | None:
        return None

    def compiled_law(self) -> CompiledLaw | None:
        return None

    def design_model(self) -> LinearModel | None:
        """The model the law's gain was computed on (its input channel, rate and any states it adds),
        or None for a law not computed on one (a tuned cascade)."""
        return None


_S = TypeVar("_S", bound="PositionYawSetPoint")


class PositionYawSetPoint:
    """The set-point of a cascade: position [m] and yaw [rad], ``_ref = [x, y, z, psi]``.

    ``with_reference`` gives a shallow copy with its own set-point and its own run-time state
    (:meth:`_fresh`), sharing the design.
    """

    _ref: np.ndarray

    def _init_reference(self, equilibrium: Equilibrium) -> None:
        self._ref = np.array([*equilibrium.position, equilibrium.yaw], dtype=float)

    def set_reference(self, position: Sequence[float] | np.ndarray | None = None, yaw: float | None = None) -> None:
        """Move the position [m] and/or yaw [rad] set-point."""
        if position is not None:
            self._ref[0:3] = np.asarray(position, dtype=float)
        if yaw is not None:
            self._ref[3] = float(yaw)

    def with_reference(self: _S, position: Sequence[float] | np.ndarray | None = None, yaw: float | None = None) -> _S:
        """A copy flying to another set-point, reset, sharing the design."""
        clone = copy.copy(self)
        clone._ref = self._ref.copy()
        clone._fresh()
        clone.set_reference(position, yaw)
        return clone

    def _fresh(self) -> None:
        """Give a shallow copy its own run-time state (called by :meth:`with_reference`)."""
        raise NotImplementedError


class ConstantThrusts(ControllerBase):
    """Open loop: the same rotor thrusts at every sample.

    Parameters
    ----------
    thrusts : array_like, shape (n,)
        [N].
    rate_hz : float, optional
    """

    def __init__(self, thrusts: Sequence[float] | np.ndarray, rate_hz: float | None = None) -> None:
        self.thrusts = np.asarray(thrusts, dtype=float).copy()
        self.rate_hz = rate_hz

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        if np.ndim(x) == 2:
            return np.broadcast_to(self.thrusts, (len(x), len(self.thrusts))).copy()
        return self.thrusts.copy()


class HoverFeedforward(ConstantThrusts):
    """Open loop: the nominal hover thrusts of the vehicle it was designed for (no feedback)."""

    def __init__(self, plant: Quadrotor, rate_hz: float | None = None) -> None:
        super().__init__(plant.vehicle.hover_thrusts, rate_hz)


class StateFeedback(ControllerBase):
    """Saturated linear state feedback about an equilibrium.

    ``u = u_ref - K (x - x_ref)`` in the chosen input channel, mapped to rotor
    thrusts through the mixer inverse (``input="wrench"``) and clipped at the
    rotor limits. Works on a single state (12,) or a batch (N, 12).

    Parameters
    ----------
    plant : Quadrotor
        The design model (nominal vehicle).
    K : ndarray, shape (m, 12)
        Gain; m = 4 for ``input="wrench"`` or n rotors for ``"thrusts"``.
    equilibrium : Equilibrium
        Operating point; its position and yaw are the initial set-point.
    input : {"wrench", "thrusts"}
    rate_hz : float, optional
    """

    def __init__(
        self,
        plant: Quadrotor,
        K: np.ndarray,
        equilibrium: Equilibrium | None = None,
        *,
        input: InputKind = "wrench",
        rate_hz: float | None = None,
    ) -> None:
        input = input_kind(input, "controller.input")
        eq = plant.hover() if equilibrium is None else equilibrium
        K = np.asarray(K, dtype=float)
        m = 4 if input == "wrench" else plant.n_inputs
        if K.shape != (m, 12) or not np.all(np.isfinite(K)):
            raise ConfigError("controller.K", f"gain must be a finite {m} x 12 matrix for input '{input}'", K.shape)
        self.plant = plant
        self.K = K
        self.input = input
        self.rate_hz = rate_hz
        self.equilibrium = eq
        self._u_ref = eq.inputs(input).astype(float)
        self._x_ref = eq.x.astype(float).copy()
        v = plant.vehicle
        # Thrusts = T_in @ u: mixer inverse for the wrench channel, identity for thrusts.
        self._to_thrusts = v.mixer_inv if input == "wrench" else np.eye(v.n_rotors)
        self._fmin, self._fmax = v.thrust_min, v.thrust_max
        # Thrust-space law F = F_ref - (x - x_ref) @ Kt^T, precomputed: this runs at every sample.
        self._Kt_T = (self._to_thrusts @ K).T.copy()
        self._f_ref = self._to_thrusts @ self._u_ref

    @property
    def x_ref(self) -> np.ndarray:
        """Current set-point state (12,)."""
        return self._x_ref.copy()

    def set_reference(self, position: Sequence[float] | np.ndarray | None = None, yaw: float | None = None) -> None:
        """Move the position [m] and/or yaw [rad] set-point (takes effect at the next sample)."""
        if position is not None:
            pos = np.asarray(position, dtype=float)
            if pos.shape != (3,) or not np.all(np.isfinite(pos)):
                raise ConfigError("reference.position", "must be 3 finite numbers [m]", position)
            self._x_ref[0:3] = pos
        if yaw is not None:
            if not np.isfinite(yaw):
                raise ConfigError("reference.yaw", "must be finite [rad]", yaw)
            self._x_ref[5] = float(yaw)

    def linear_gain(self) -> np.ndarray:
        """K (m x 12) about the equilibrium, in the channel :attr:`input`."""
        return self.K.copy()

    def linear_controller(self) -> LinearController:
        """The law as a :class:`LinearController` (static gain)."""
        return LinearController.static(self.K, None if self.rate_hz is None else 1.0 / self.rate_hz, self.input)

    def error(self, x: np.ndarray) -> np.ndarray:
        """``x - x_ref`` with the yaw error wrapped to [-pi, pi), shape like x."""
        e = x - self._x_ref
        e[..., YAW] = wrap_angle(e[..., YAW])
        return e

    def compute(self, t: float, x: np.ndarray) -> np.ndarray:
        f = self._f_ref - self.error(np.asarray(x, dtype=float)) @ self._Kt_T
        return np.minimum(np.maximum(f, self._fmin), self._fmax)

    def with_reference(
        self, position: Sequence[float] | np.ndarray | None = None, yaw: float | None = None
    ) -> StateFeedback:
        """A copy flying to another set-point, reset, sharing the design (nothing is redesigned)."""
        clone = copy.copy(self)
        clone._x_ref = self._x_ref.copy()
        clone._fresh()
        clone.set_reference(position, yaw)
        return clone

    def _fresh(self) -> None:
        """Give a shallow copy its own run-time state (integrators, solver); called by with_reference."""
        self.reset()

    def _feedback_law(self, Ki: np.ndarray | None, anti_windup: bool) -> CompiledLaw:
        n = self._Kt_T.shape[1]
        Kt = self._Kt_T.T
        ki = np.zeros((n, 4)) if Ki is None else np.asarray(Ki, dtype=float)
        head = [n, 0 if Ki is None else 4, integrator_mode(self.rate_hz), self.rate_hz or 0.0, float(anti_windup)]
        params = np.concatenate([head, self._x_ref, self._f_ref, self._fmin, self._fmax, Kt.ravel(), ki.ravel()])
        return CompiledLaw(LAW_FEEDBACK, params, counts_held=Ki is not None)

    def compiled_law(self) -> CompiledLaw | None:
        """``F = f_ref - Kt (x - x_ref)``, saturated (see :mod:`quadctl.controllers.compiled`)."""
        return self._feedback_law(None, False)


#: Which loops of a cascade are closed: the rate loop only, rate and attitude, or every loop.
Loops = Literal["rate", "attitude", "all"]


@dataclasses.dataclass(frozen=True, eq=False)
class LawMaps:
    """The cascade's linearisation at trim over its full state ``z`` (n_z registers), for one rate-loop
    sample: ``z+ = Ac z + Bc dx + Bw w``, the thrust deviation ``dF = Cc z + Dc dx + Dw w`` (n rotors), and
    the tap ``y = Cy z + Dy dx`` of the signal an injection ``w`` replaces (``Bw``, ``Dw``, ``Cy``, ``Dy``
    are zero-width without one).

    Shapes: ``Ac`` (n_z, n_z), ``Bc`` (n_z, 12), ``Cc`` (n, n_z), ``Dc`` (n, 12), ``Bw`` (n_z, 1 or 0),
    ``Dw`` (n, 1 or 0), ``Cy`` (1 or 0, n_z), ``Dy`` (1 or 0, 12).
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    Bw: np.ndarray
    Dw: np.ndarray
    Cy: np.ndarray
    Dy: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class LinearController:
    """A controller's exact linearisation about the equilibrium, for the stability analysis.

    ``du = Cc xi + Dc dx`` and ``xi' = Ac xi + Bc dx`` (continuous, ``dt is None``)
    or ``xi[k+1] = Ac xi[k] + Bc dx[k]`` (discrete at ``dt``), where ``dx = x - x_ref``
    is the 12-state deviation and ``du`` the input deviation in channel ``input``.
    Static feedback (LQR, PD without integrators) has no states: ``Dc = -K``.

    Attributes
    ----------
    Ac : ndarray, shape (q, q)
    Bc : ndarray, shape (q, 12)
    Cc : ndarray, shape (m, q)
    Dc : ndarray, shape (m, 12)
    dt : float or None
        Sample period [s].
    input : {"wrench", "thrusts"}
    state_names : tuple of str
        Names of the q controller states (integrators).
    in_flight : int
        The law's last ``in_flight * m`` states are its own commands in flight, oldest first, shifted
        in as each sample's command: a law that compensates a computation delay of that many samples
        (:mod:`quadctl.controllers.lag`). 0 for the others.
    """

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    dt: float | None
    input: InputKind
    state_names: tuple[str, ...] = ()
    in_flight: int = 0

    @staticmethod
    def static(K: np.ndarray, dt: float | None, input: InputKind) -> LinearController:
        """Static gain ``du = -K dx``."""
        m = K.shape[0]
        return LinearController(np.zeros((0, 0)), np.zeros((0, 12)), np.zeros((m, 0)), -np.asarray(K), dt, input)

    @property
    def n_states(self) -> int:
        return self.Ac.shape[0]

    def sampled(self, dt: float) -> LinearController:
        """This continuous law as the simulator runs it at a period ``dt`` [s]: the static part held,
        the integrators stepped by forward Euler (``xi[k+1] = xi[k] + dt (Ac xi[k] + Bc dx[k])``, as
        :class:`Integrator` does without a rate)."""
        if self.dt is not None:
            raise ValueError("already a sampled law")
        q = self.n_states
        return dataclasses.replace(self, Ac=np.eye(q) + dt * self.Ac, Bc=dt * self.Bc, dt=dt)

    def applying_its_commands(self) -> LinearController:
        """The same law read at the plant input of a loop with its computation delay: the output is the
        oldest command in flight (which the delay line would deliver now), so the loop needs no second
        copy of the commands (its modes at z = 0 would be defective and nothing else).

        Only for ``in_flight > 0`` and a loop whose delay is ``in_flight`` samples. Made once per law
        (every sweep sample closes the same law's loop)."""
        return self._applying

    @functools.cached_property
    def _applying(self) -> LinearController:
        m = self.Dc.shape[0]
        q = self.n_states
        C = np.zeros((m, q))
        C[:, q - m * self.in_flight : q - m * (self.in_flight - 1)] = np.eye(m)
        return dataclasses.replace(self, Cc=C, Dc=np.zeros_like(self.Dc), in_flight=0)

    @property
    def gain(self) -> np.ndarray:
        """``K = [-Dc, -Cc]`` over ``[dx, xi]`` (m x (12 + q))."""
        return np.hstack([-self.Dc, -self.Cc])


class Integrator:
    """Error integrator shared by the controllers with integral action.

    Discrete controllers (``rate_hz`` set) add ``dt * e`` after each sample;
    continuous ones (run at the physics rate) integrate the previous sample's
    error over the elapsed time. ``active`` (in :meth:`after`) masks out runs
    whose integration is frozen this sample (anti-windup). Handles a batch
    axis: the state takes the shape of the first error it sees.
    """

    def __init__(self, rate_hz: float | None) -> None:
        self.rate_hz = rate_hz
        self.reset()

    def reset(self) -> None:
        self.value: np.ndarray | None = None
        self._t_prev: float | None = None
        self._pending: np.ndarray | None = None

    def before(self, t: float, shape: tuple[int, ...]) -> np.ndarray:
        """The integral to use at time t (call once per sample, before :meth:`after`)."""
        if self.value is None or self.value.shape != shape:
            self.value = np.zeros(shape)
            self._t_prev = None
            self._pending = None
        if self.rate_hz is None and self._t_prev is not None and self._pending is not None:
            self.value = self.value + (t - self._t_prev) * self._pending
        return self.value

    def after(self, t: float, e: np.ndarray, active: np.ndarray | bool = True) -> None:
        """Record this sample's error ``e`` (masked by ``active``)."""
        de = e * (np.asarray(active)[..., None] if np.ndim(active) else float(active))
        if self.value is None:
            self.value = np.zeros_like(de)
        if self.rate_hz is not None:
            self.value = self.value + de / self.rate_hz
        else:
            self._pending = de
            self._t_prev = t


def as_controller(plant: Quadrotor, controller: Any) -> Controller:
    """A :class:`Controller` from a controller or a bare gain matrix K (4 x 12 wrench, n x 12 thrusts).

    Raises
    ------
    ConfigError
        When ``controller`` is neither (naming what a controller must provide).
    """
    if isinstance(controller, Controller):
        return controller
    if isinstance(controller, np.ndarray | list | tuple):
        K = np.asarray(controller, dtype=float)
        if K.ndim == 2:
            return StateFeedback(plant, K, input="wrench" if K.shape[0] == 4 else "thrusts")
    raise ConfigError(
        "controller",
        "expected a Controller (rate_hz, compute, reset, info, compiled_law: subclass ControllerBase) or a "
        "gain matrix K",
        type(controller).__name__,
    )
