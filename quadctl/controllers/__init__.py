"""Controllers: the :class:`~quadctl.controllers.base.Controller` protocol and its implementations.

:func:`build_controller` turns the ``controller:`` section of a study into a
controller designed on the plant's hover linearisation.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from quadctl.controllers.base import (
    ConstantThrusts,
    Controller,
    HoverFeedforward,
    LinearController,
    SetPointController,
    StateFeedback,
)
from quadctl.controllers.spec import CrazyflieSpec, LQISpec, LQRSpec, MPCSpec, PDCascadeSpec, PX4Spec, StaticSpec
from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, Quadrotor
from quadctl.validation import StrictModel, validate

__all__ = [
    "ConstantThrusts",
    "Controller",
    "HoverFeedforward",
    "LinearController",
    "StateFeedback",
    "build_controller",
    "parse_controller_spec",
    "SPECS",
]

SPECS: dict[str, type[StrictModel]] = {
    "lqr": LQRSpec,
    "lqi": LQISpec,
    "pd_cascade": PDCascadeSpec,
    "mpc": MPCSpec,
    "px4": PX4Spec,
    "crazyflie": CrazyflieSpec,
    "static": StaticSpec,
}


def parse_controller_spec(data: Any, path: str = "controller") -> StrictModel:
    """Validate a ``controller:`` mapping into its typed spec (dispatching on ``type``)."""
    if isinstance(data, StrictModel) and type(data) in SPECS.values():
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(path, "expected a mapping with a 'type' key", type(data).__name__)
    kind = data.get("type")
    if kind not in SPECS:
        close = difflib.get_close_matches(str(kind), list(SPECS), n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise ConfigError(f"{path}.type", f"{hint}must be one of {', '.join(SPECS)}", kind)
    return validate(SPECS[kind], dict(data), prefix=tuple(path.split(".")))


def build_controller(
    spec: Any,
    plant: Quadrotor,
    equilibrium: Equilibrium | None = None,
    *,
    path: str = "controller",
    base_dir: Path | None = None,
    delay_steps: int = 0,
) -> SetPointController:
    """Design the controller described by ``spec`` (a mapping or a parsed spec) for ``plant`` at ``equilibrium``.

    ``base_dir`` is the folder a relative file named by the spec (a PX4 parameter file) resolves against.
    ``delay_steps`` is the computation delay the law will be flown with [controller samples]; a design
    that models it (``design_model: lag_augmented``) compensates it, the others ignore it.

    Raises
    ------
    ConfigError
        A bad setting, naming its field.
    DesignError
        A design that cannot work (e.g. Riccati without a stabilising solution).
    """
    # Each family imported where it is built: a study loads only its own (and its compiled laws).
    s = parse_controller_spec(spec, path)
    eq = plant.hover() if equilibrium is None else equilibrium
    if isinstance(s, PX4Spec):
        from quadctl.controllers.px4 import PX4Cascade

        return PX4Cascade(plant, eq, s, path=path, base_dir=base_dir)
    if isinstance(s, CrazyflieSpec):
        from quadctl.controllers.crazyflie import CrazyflieCascade

        if delay_steps:
            # The firmware reads the sensors and sets the motors within one tick: its delays are in the law.
            raise ConfigError(
                "simulation.delay_steps",
                "must be 0 for the Crazyflie cascade (the firmware's gyro filter and loop timing are modelled; "
                "a further computation delay is not)",
                delay_steps,
            )

        return CrazyflieCascade(plant, eq, s, path=path)
    if isinstance(s, StaticSpec):
        from quadctl.controllers.static import StaticLaw, read_gain_file

        return StaticLaw(plant, read_gain_file(s.gain_file, base_dir, f"{path}.gain_file"), path=f"{path}.gain_file")
    if isinstance(s, (LQRSpec, LQISpec)) and s.design_model == "lag_augmented":
        from quadctl.controllers.lag import LagAugmentedLQR

        return LagAugmentedLQR(plant, eq, s, delay_steps=delay_steps, path=path)
    if isinstance(s, (LQRSpec, LQISpec)):
        from quadctl.controllers.lqr import LQI, LQR

        return LQR(plant, eq, s, path=path) if isinstance(s, LQRSpec) else LQI(plant, eq, s, path=path)
    if isinstance(s, PDCascadeSpec):
        from quadctl.controllers.pd_cascade import build_cascade

        return build_cascade(plant, eq, s, path=path, delay_steps=delay_steps)
    assert isinstance(s, MPCSpec), type(s)
    if s.design_model == "lag_augmented":
        from quadctl.controllers.mpc_lag import LagAugmentedMPC

        return LagAugmentedMPC(plant, eq, s, delay_steps=delay_steps, path=path)
    from quadctl.controllers.mpc import MPC

    return MPC(plant, eq, s, path=path)
