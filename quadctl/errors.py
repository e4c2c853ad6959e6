"""Exception hierarchy of quadctl.

Every error a user can cause derives from :class:`QuadctlError`, so the CLI can
turn it into one clear line and exit code 2 instead of a traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

__all__ = ["QuadctlError", "ConfigError", "DesignError", "SingularityError", "format_path"]


#: What a :class:`ConfigError` says is wrong.
ConfigErrorKind = Literal["invalid", "missing", "unknown"]


class QuadctlError(Exception):
    """Base class of every error raised on purpose by quadctl."""


def format_path(loc: Sequence[str | int]) -> str:
    """Render a field location as ``controller.Q.position[2]``.

    Parameters
    ----------
    loc : sequence of str or int
        Keys (str) and list indices (int), outermost first.
    """
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<root>"


class ConfigError(QuadctlError, ValueError):
    """A configuration value is missing, malformed or out of range.

    Parameters
    ----------
    path : str
        Dotted path of the offending field, e.g. ``rotor_speed.max``.
    message : str
        What was expected, e.g. ``must be > 0``.
    value : object, optional
        The offending value, repeated in the message.
    kind : {"invalid", "missing", "unknown"}
        What is wrong, for callers that react to it (never to the message's text): a value that is
        present but not allowed, a required field that is absent, or a key the schema does not know.
    """

    def __init__(self, path: str, message: str, value: object = ..., *, kind: ConfigErrorKind = "invalid") -> None:
        self.path = path
        self.kind: ConfigErrorKind = kind
        #: Location of the field inside the record that raised it (set by the validation layer).
        self.loc: tuple[str | int, ...] | None = None
        self.message = message
        self.value = value
        text = f"{path}: {message}"
        if value is not ...:
            text += f", got {value!r}"
        super().__init__(text)

    def __reduce__(self) -> tuple[Any, ...]:
        # Rebuilt from its fields where it crosses a process (a sweep's pool or Dask worker raises it):
        # the default rebuilds an exception from its one message, which this constructor does not take.
        return (_config_error, (self.path, self.message, self.value, self.kind, self.loc))


def _config_error(
    path: str, message: str, value: object, kind: ConfigErrorKind, loc: tuple[str | int, ...] | None
) -> ConfigError:
    err = ConfigError(path, message, value, kind=kind)
    err.loc = loc
    return err


class DesignError(QuadctlError):
    """A controller design cannot work (not stabilisable, Riccati failed, MPC infeasible).

    Parameters
    ----------
    stage : str
        Which step of the design failed, e.g. ``"riccati"``, ``"closed_loop"``,
        ``"mpc_terminal_cost"``, ``"mpc_feasibility"``.
    reason : str
        What went wrong and how to fix it.

    The underlying cause is chained with ``raise ... from exc``.
    """

    def __init__(self, stage: str, reason: str) -> None:
        self.stage = stage
        self.reason = reason
        super().__init__(reason)


class SingularityError(QuadctlError, ValueError):
    """A Z-X-Y Euler-angle map was evaluated at (or too near) cos(phi) = 0.

    Parameters
    ----------
    phi : float
        The roll angle closest to the singularity [rad].
    tolerance : float
        The ``|cos phi|`` threshold that was crossed.
    """

    def __init__(self, phi: float, tolerance: float) -> None:
        self.phi = phi
        self.tolerance = tolerance
        super().__init__(
            f"Z-X-Y Euler rates are undefined at roll phi = +-90 deg (phi = {phi:.6g} rad, |cos phi| < "
            f"{tolerance:g}); use the quaternion form of the dynamics"
        )
