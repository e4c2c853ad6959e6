"""The MPC designed with the motors in the model (``type: mpc, design_model: lag_augmented``).

The rigid-body MPC predicts as if a commanded wrench were applied at once. On a vehicle whose rotors
lag (the Crazyflie 2.1: 72 ms) that prediction is wrong by the whole lag, and the loop it closes is
unstable. This MPC predicts with the model of :mod:`quadctl.controllers.lag`: the rigid body driven by
first-order motors, with the study's computation delay as commands in flight,

    ``[dx, w, u[k-d] .. u[k-1]]``, ``w' = (u - w) / T_m`` (zero-order hold at ``rate_hz``),

so the constraints hold on what the rotors can do: the commanded rotor thrusts at every step, and the
*motor* thrusts ``T w`` predicted over the horizon (a rotor reaches its limit after the lag). The
terminal cost is the lag-aware DARE's, so where no constraint binds the MPC's move is the lag-aware
DLQR's, and its loop is that LQR's loop exactly. The motor state ``w`` is not measured: it comes from the
LQR's reduced-order observer, fed with the thrusts the rotors were given; the commands in flight are
the law's own. Fallbacks (shifted plan, then the saturated lag-aware LQR) are those of
:class:`~quadctl.controllers.mpc.MPC`, counted and reported.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quadctl.controllers.base import LinearController
from quadctl.controllers.lag import LagDesign, _augmented_model, lag_design
from quadctl.controllers.mpc import MPC, PredictionModel
from quadctl.controllers.spec import MPCSpec, state_weight
from quadctl.linearize import LinearModel, linearize
from quadctl.plant import Equilibrium, Quadrotor

__all__ = ["LagAugmentedMPC"]


class LagAugmentedMPC(MPC):
    """Linear MPC on the lag- and delay-augmented hover model, with the motor-state observer (module
    docstring); single state only, as the rigid-body MPC.

    Parameters
    ----------
    plant : Quadrotor
        Design model; its ``motor_time_constant`` is the lag predicted with.
    equilibrium : Equilibrium
    spec : MPCSpec
        ``design_model: lag_augmented``.
    delay_steps : int
        Computation delay the prediction expects [samples] (the study's ``simulation.delay_steps``).
    """

    def __init__(
        self,
        plant: Quadrotor,
        equilibrium: Equilibrium,
        spec: MPCSpec,
        *,
        delay_steps: int = 0,
        path: str = "controller",
    ) -> None:
        self.delay = int(delay_steps)
        # The observer and the model's pieces are the lag-aware LQR's (its gains are replaced below).
        self._observer = lag_design(plant, equilibrium, spec, delay_steps=self.delay, path=path)
        super().__init__(plant, equilibrium, spec, path=path)
        m = self.qp.n_inputs
        K = self.K_full
        d = self.delay
        #: The law as the lag-aware LQR's form, with the MPC's unconstrained gain: its loop where no
        #: constraint binds (equal to the lag-aware DLQR's with the DARE terminal cost).
        self.design: LagDesign = dataclasses.replace(
            self._observer, Kx=K[:, :12], Kw=K[:, 12 : 12 + m], Kq=K[:, 12 + m : 12 + m + m * d]
        )
        self._from_thrusts = plant.vehicle.mixer if spec.input == "wrench" else np.eye(plant.vehicle.n_rotors)
        As, Bs, Es, _, _ = self.design.law_matrices()
        self._As, self._Bs, self._Es = As, Bs, Es
        self._s = np.zeros(As.shape[0])

    def _prediction_model(
        self, plant: Quadrotor, equilibrium: Equilibrium, spec: MPCSpec, path: str
    ) -> PredictionModel:
        lin = linearize(plant, equilibrium, inputs=spec.input)
        o = self._observer
        m = lin.B.shape[1]
        A, B, _, _ = _augmented_model(lin.A, lin.B, plant.vehicle.motor_time_constant, o.dt, self.delay, 0)
        Q = np.zeros(A.shape)
        Q[:12, :12] = state_weight(spec, path)

        def motors(to_thrusts: np.ndarray) -> np.ndarray:
            C = np.zeros((to_thrusts.shape[0], A.shape[0]))
            C[:, 12 : 12 + m] = to_thrusts
            return C

        return PredictionModel(A, B, Q, lin.discretize(spec.rate_hz), motors)

    def design_model(self) -> LinearModel | None:
        """The model over ``[dx, w, u in flight]`` the MPC predicts with (the lag-aware LQR's)."""
        return self.design.model

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "_As"):
            self._s = np.zeros(self._As.shape[0])

    def _prediction_state(self, e: np.ndarray) -> np.ndarray:
        """``[e, w^, u in flight]``: the observer's motor estimate ``w^ = z + L e`` and the commands in flight."""
        m = self.qp.n_inputs
        s = self._s
        return np.concatenate([e, s[:m] + self.design.L @ e, s[m:]])

    def _given(self, e: np.ndarray, thrusts: np.ndarray) -> None:
        """The observer and the commands in flight take the command the rotors were given."""
        g = self._from_thrusts @ (thrusts - self._f_ref)
        self._s = self._As @ self._s + self._Bs @ e + self._Es @ g

    def linear_controller(self) -> LinearController:
        """The MPC where no constraint binds, with its observer and commands in flight: the lag-aware
        LQR's linear form with the MPC's unconstrained gain."""
        return self.design.linear_controller(self.input)

    def linear_gain(self) -> np.ndarray:
        return self.linear_controller().gain
