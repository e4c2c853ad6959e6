"""Nonlinear closed-loop simulation: :func:`simulate` and :func:`simulate_batch`.

The plant is integrated at ``physics_rate_hz`` (fixed-step RK4 in compiled
code, or scipy's adaptive RK45/DOP853 for reference runs) on a unit quaternion,
so no attitude is singular; the controller is sampled at its own ``rate_hz``
with a zero-order hold. Actuators live here, not in the controller: rotor
thrust saturation from the speed limits, first-order motor lag on rotor speed,
a computation delay of whole controller samples and seeded sensor noise.

Every run ends with a status: ``ok``, ``diverged`` (non-finite or beyond the
configured bounds), ``crashed`` (below the ground plane) or
``controller_error`` (the controller returned non-finite thrusts; the rotors
never saw them).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from quadctl.controllers.base import Controller, StateFeedback
from quadctl.errors import ConfigError
from quadctl.plant import Equilibrium, Quadrotor, quat_state_to_state, state_to_quat_state
from quadctl.sim import kernel
from quadctl.sim.disturbances import Disturbance, encode
from quadctl.sim.result import STATUSES, BatchResult, SimResult
from quadctl.vehicle import Vehicle

__all__ = [
    "simulate",
    "simulate_batch",
    "initial_state",
    "Mismatch",
    "Bounds",
    "Disturbance",
    "SimResult",
    "BatchResult",
]


@dataclasses.dataclass(frozen=True)
class Mismatch:
    """Parameter mismatch: the simulator flies the vehicle scaled by these factors.

    The controller keeps the nominal design; this is how robustness to a
    heavier payload or a worn propeller is studied.
    """

    mass_scale: float = 1.0
    inertia_scale: float | tuple[float, float, float] = 1.0
    k_thrust_scale: float = 1.0
    k_moment_scale: float = 1.0
    motor_time_constant: float | None = None

    def apply(self, vehicle: Vehicle) -> Vehicle:
        """The perturbed vehicle."""
        for name in ("mass_scale", "k_thrust_scale", "k_moment_scale"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ConfigError(f"mismatch.{name}", "must be > 0", val)
        return vehicle.perturbed(
            mass_scale=self.mass_scale,
            inertia_scale=self.inertia_scale,
            k_thrust_scale=self.k_thrust_scale,
            k_moment_scale=self.k_moment_scale,
            motor_time_constant=self.motor_time_constant,
        )


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Limits beyond which a run is declared ``diverged``; optional ground plane for ``crashed``.

    Attributes
    ----------
    position : float
        Max distance from the initial position [m].
    velocity : float
        Max speed [m/s].
    rate : float
        Max body-rate norm [rad/s].
    ground_z : float or None
        Ground height [m]; ``None`` = no ground.
    """

    position: float = 100.0
    velocity: float = 100.0
    rate: float = 200.0
    ground_z: float | None = None


def initial_state(
    equilibrium: Equilibrium | np.ndarray,
    *,
    position: Sequence[float] = (0, 0, 0),
    attitude: Sequence[float] = (0, 0, 0),
    velocity: Sequence[float] = (0, 0, 0),
    rates: Sequence[float] = (0, 0, 0),
) -> np.ndarray:
    """12-state = equilibrium plus offsets [m, rad (phi, theta, psi), m/s, rad/s] (the initial kick)."""
    x = np.array(equilibrium.x if isinstance(equilibrium, Equilibrium) else equilibrium, dtype=float)
    x[0:3] += position
    x[3:6] += attitude
    x[6:9] += velocity
    x[9:12] += rates
    return x


def _substeps(physics_rate_hz: float, rate_hz: float | None, what: str = "controller.rate_hz") -> int:
    if not (math.isfinite(physics_rate_hz) and physics_rate_hz > 0):
        raise ConfigError("simulation.physics_rate_hz", "must be > 0", physics_rate_hz)
    if rate_hz is None:
        return 1
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= physics_rate_hz):
        raise ConfigError(what, f"must be in (0, physics_rate_hz = {physics_rate_hz:g}]", rate_hz)
    ratio = physics_rate_hz / rate_hz
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(
            what,
            f"physics_rate_hz = {physics_rate_hz:g} must be a whole multiple of this rate",
            rate_hz,
        )
    return round(ratio)


def _as_controller(plant: Quadrotor, controller: Any) -> Any:
    if isinstance(controller, Controller) or hasattr(controller, "compute"):
        return controller
    K = np.asarray(controller, dtype=float)
    if K.ndim == 2:
        return StateFeedback(plant, K, input="wrench" if K.shape[0] == 4 else "thrusts")
    raise ConfigError("controller", "expected a Controller or a gain matrix K", type(controller).__name__)


def _x0_array(x0: Any, n_runs: int | None) -> np.ndarray:
    X = np.array(x0.x if isinstance(x0, Equilibrium) else x0, dtype=float)
    if n_runs is None:
        if X.shape != (12,):
            raise ConfigError("x0", "must be a 12-state or an Equilibrium", X.shape)
        X = X[None]
    elif X.ndim != 2 or X.shape[1] != 12:
        raise ConfigError("x0s", "must have shape (runs, 12)", X.shape)
    if not np.all(np.isfinite(X)):
        raise ConfigError("x0", "must be finite")
    return X


def _run(
    plants: Sequence[Quadrotor],
    controller: Any,
    X0: np.ndarray,
    duration: float,
    *,
    physics_rate_hz: float,
    method: str,
    rtol: float,
    atol: float,
    output_rate_hz: float | None,
    disturbances: Sequence[Disturbance],
    delay_steps: int,
    noise_std: Any,
    seed: int | np.random.Generator | None,
    bounds: Bounds,
    batched: bool,
) -> tuple[dict[str, Any], list[dict[str, Any]], np.ndarray]:
    N = X0.shape[0]
    n = plants[0].n_inputs
    if not (math.isfinite(duration) and duration > 0):
        raise ConfigError("simulation.duration", "must be > 0 [s]", duration)
    if method not in ("rk4", "rk45", "dop853"):
        raise ConfigError("simulation.method", "must be 'rk4', 'rk45' or 'dop853'", method)
    if int(delay_steps) != delay_steps or delay_steps < 0:
        raise ConfigError("simulation.delay_steps", "must be a whole number of controller samples >= 0", delay_steps)
    rate = getattr(controller, "rate_hz", None)
    sub = _substeps(physics_rate_hz, rate)
    dt = 1.0 / physics_rate_hz
    n_ctrl = math.ceil(duration * physics_rate_hz / sub - 1e-9)
    total = n_ctrl * sub
    stride = 1 if output_rate_hz is None else _substeps(physics_rate_hz, output_rate_hz, "simulation.output_rate_hz")
    K = total // stride + 1
    std = np.zeros(12) if noise_std is None else np.broadcast_to(np.asarray(noise_std, dtype=float), (12,))
    if np.any(std < 0) or not np.all(np.isfinite(std)):
        raise ConfigError("simulation.noise_std", "must be finite and >= 0", list(std))
    if std.any() and seed is None:
        raise ConfigError("simulation.seed", "sensor noise needs an explicit seed (an int or a numpy Generator)")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    P = np.stack([kernel.pack_params(p.vehicle) for p in plants])
    D = encode(disturbances)
    ground = bounds.ground_z
    S = state_to_quat_state(X0)
    Q0 = S[:, 3:7].copy()
    if ground is not None and np.any(S[:, 2] < ground):
        raise ConfigError("x0", f"starts below the ground plane z = {ground} m")
    # One row per run: the position bound is measured from that run's own start.
    head = [
        bounds.position,
        bounds.velocity,
        bounds.rate,
        -np.inf if ground is None else ground,
        0.0 if ground is None else 1.0,
    ]
    limits = np.column_stack([np.tile(head, (N, 1)), X0[:, 0:3]])
    fmin = np.stack([p.vehicle.thrust_min for p in plants])
    fmax = np.stack([p.vehicle.thrust_max for p in plants])
    kF = P[:, 2:3]
    status = np.zeros(N, dtype=np.int64)
    event_t = np.full(N, np.nan)
    X = X0.copy()
    rec = {
        "x": np.zeros((N, K, 12)),
        "q": np.zeros((N, K, 4)),
        "w": np.zeros((N, K, n)),
        "f": np.zeros((N, K, n)),
        "cmd": np.zeros((N, K, n)),
    }

    if hasattr(controller, "reset"):
        controller.reset()
    info: list[dict[str, Any]] = []
    info_t = np.arange(n_ctrl) * sub * dt
    queue: list[np.ndarray] = []
    W = None
    noisy = bool(std.any())
    has_info = hasattr(controller, "info")
    delay = int(delay_steps)
    for c in range(n_ctrl):
        t = c * sub * dt
        meas = X + rng.standard_normal(X.shape) * std if noisy else X
        raw = controller.compute(t, meas if batched else meas[0])
        cmd = np.asarray(raw, dtype=float)
        if cmd.size != N * n:
            raise ConfigError("controller", f"compute() must return {n} rotor thrusts per state", cmd.shape)
        cmd = cmd.reshape(N, n)
        if has_info:
            info.append(controller.info())
        if not np.isfinite(cmd).all():
            # The rotors never see a non-finite command: that run ends here with its own status.
            bad = ~np.isfinite(cmd).all(axis=1) & (status == 0)
            event_t[bad] = t
            status[bad] = kernel.STATUS_CONTROLLER
            cmd = np.where(np.isfinite(cmd), cmd, 0.0)
        if W is None:
            # Motors start in steady state at the first command (a vehicle already flying), so a
            # lagged run does not begin with a spurious spin-up transient.
            W = np.sqrt(np.clip(cmd, fmin, fmax) / kF)
            rec["w"][:, 0] = W
            rec["f"][:, 0] = kF * W**2
            rec["cmd"][:, 0] = cmd
            queue = [cmd.copy() for _ in range(delay)]
        if delay:
            queue.append(cmd)
            cmd = queue.pop(0)
        if method == "rk4":
            kernel.advance(
                S,
                W,
                cmd,
                t,
                dt,
                sub,
                P,
                D,
                limits,
                status,
                event_t,
                X,
                rec["x"],
                rec["q"],
                rec["w"],
                rec["f"],
                rec["cmd"],
                c * sub,
                stride,
            )
        else:
            _advance_adaptive(
                S, W, cmd, t, dt, sub, P, D, limits, status, event_t, X, rec, c * sub, stride, method, rtol, atol
            )
        if status.all():
            break
    rec["x"][:, 0] = X0
    rec["q"][:, 0] = Q0
    return (
        {
            "rec": rec,
            "status": status,
            "event_t": event_t,
            "K": K,
            "stride": stride,
            "dt": dt,
            "fmin": fmin,
            "fmax": fmax,
            "P": P,
            "total": total,
        },
        info,
        info_t,
    )


def _advance_adaptive(S, W, cmd, t0, dt, sub, P, D, limits, status, event_t, X, rec, k0, stride, method, rtol, atol):
    """Reference integration of one controller interval with scipy (single run, same model and motor law)."""
    from scipy.integrate import solve_ivp

    p = P[0]
    kF, wmin, wmax, tau = p[2], p[3], p[4], p[5]
    wc = np.sqrt(np.clip(cmd[0], kF * wmin**2, kF * wmax**2) / kF)
    w0 = W[0].copy()
    out = np.empty(13)

    def f(t: float, s: np.ndarray) -> np.ndarray:
        w = wc if tau <= 0 else wc + (w0 - wc) * np.exp(-(t - t0) / tau)
        kernel.derivative(s, kF * w**2, t, p, D, out)
        return out.copy()

    t_end = t0 + sub * dt
    t_eval = t0 + np.arange(1, sub + 1) * dt
    sol = solve_ivp(f, (t0, t_end), S[0], method=method.upper(), rtol=rtol, atol=atol, t_eval=t_eval)
    for k in range(sub):
        s = sol.y[:, k].copy()
        s[3:7] /= np.linalg.norm(s[3:7])
        w = wc if tau <= 0 else wc + (w0 - wc) * np.exp(-(t_eval[k] - t0) / tau)
        g = k0 + k + 1
        if g % stride == 0:
            r = g // stride
            rec["x"][0, r] = quat_state_to_state(s)
            rec["q"][0, r] = s[3:7]
            rec["w"][0, r] = w
            rec["f"][0, r] = kF * w**2
            rec["cmd"][0, r] = cmd[0]
        lim = limits[0]
        if (
            not np.all(np.isfinite(s))
            or np.linalg.norm(s[0:3] - lim[5:8]) > lim[0]
            or np.linalg.norm(s[7:10]) > lim[1]
            or np.linalg.norm(s[10:13]) > lim[2]
        ):
            status[0], event_t[0] = kernel.STATUS_DIVERGED, t_eval[k]
            break
        if lim[4] != 0.0 and s[2] < lim[3]:
            status[0], event_t[0] = kernel.STATUS_CRASHED, t_eval[k]
            break
    S[0] = s
    W[0] = w
    X[0] = quat_state_to_state(s)


def _valid_samples(status: np.ndarray, event_t: np.ndarray, step_t: float, K: int) -> np.ndarray:
    """Recorded samples that are real, per run: up to the end event (divergence or crash is recorded at
    the step it happened; a controller error stops the run before the sample that asked for it)."""
    n = np.full(len(status), K)
    for i in np.nonzero(status)[0]:
        if status[i] == kernel.STATUS_CONTROLLER:
            n[i] = math.floor(event_t[i] / step_t + 1e-9) + 1
        else:
            n[i] = math.ceil(event_t[i] / step_t - 1e-9) + 1
    return np.clip(n, 1, K)


def _messages(status: np.ndarray, event_t: np.ndarray, bounds: Bounds, duration: float) -> list[str]:
    out = []
    for st, te in zip(status, event_t, strict=True):
        if st == 0:
            out.append(f"completed {duration:g} s")
        elif st == 1:
            out.append(
                f"diverged at t = {te:.4g} s: state non-finite or beyond bounds (|dp| > {bounds.position:g} m, "
                f"|v| > {bounds.velocity:g} m/s or |w| > {bounds.rate:g} rad/s)"
            )
        elif st == 2:
            out.append(f"crashed at t = {te:.4g} s: below the ground plane z = {bounds.ground_z:g} m")
        else:
            out.append(
                f"controller returned non-finite thrusts at t = {te:.4g} s; run stopped, rotors kept "
                "the last valid command"
            )
    return out


def _plant_for(plant: Quadrotor, mismatch: Mismatch | None) -> Quadrotor:
    return plant if mismatch is None else Quadrotor(mismatch.apply(plant.vehicle))


def simulate(
    plant: Quadrotor,
    controller: Controller | np.ndarray,
    x0: np.ndarray | Equilibrium,
    duration: float,
    *,
    physics_rate_hz: float = 1000.0,
    method: str = "rk4",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    output_rate_hz: float | None = None,
    disturbances: Sequence[Disturbance] = (),
    delay_steps: int = 0,
    noise_std: float | Sequence[float] | None = None,
    seed: int | np.random.Generator | None = None,
    mismatch: Mismatch | None = None,
    bounds: Bounds | None = None,
) -> SimResult:
    """Fly ``controller`` on ``plant`` from ``x0`` for ``duration`` seconds.

    Parameters
    ----------
    plant : Quadrotor
        The vehicle that flies (use ``mismatch`` to fly a perturbed copy of it).
    controller : Controller or ndarray
        A controller, or a gain K (4 x 12 wrench or n x 12 thrusts) about hover.
    x0 : ndarray, shape (12,), or Equilibrium
        Initial 12-state; see :func:`initial_state` for offsets.
    duration : float
        [s].
    physics_rate_hz : float
        Integration rate; a whole multiple of the controller's rate.
    method : {"rk4", "rk45", "dop853"}
        Fixed-step RK4 (default) or scipy's adaptive integrators with ``rtol``/``atol``
        (reference runs; the controller is still sampled at its rate).
    output_rate_hz : float, optional
        Recording rate (a divisor of the physics rate); default the physics rate.
    disturbances : sequence of Disturbance
    delay_steps : int
        Computation delay in controller samples (the command computed at sample k acts from k + delay).
    noise_std : float or (12,) floats
        Standard deviation of white noise on the state the controller sees [SI units].
    seed : int or numpy.random.Generator
        Source of that noise (same seed, same run).
    mismatch : Mismatch, optional
    bounds : Bounds, optional

    Returns
    -------
    SimResult
    """
    bounds = Bounds() if bounds is None else bounds
    flown = _plant_for(plant, mismatch)
    ctrl = _as_controller(plant, controller)
    X0 = _x0_array(x0, None)
    out, info, info_t = _run(
        [flown],
        ctrl,
        X0,
        duration,
        physics_rate_hz=physics_rate_hz,
        method=method,
        rtol=rtol,
        atol=atol,
        output_rate_hz=output_rate_hz,
        disturbances=disturbances,
        delay_steps=delay_steps,
        noise_std=noise_std,
        seed=seed,
        bounds=bounds,
        batched=False,
    )
    rec, status, event_t = out["rec"], out["status"], out["event_t"]
    k = int(_valid_samples(status, event_t, out["stride"] * out["dt"], out["K"])[0])
    t = np.arange(k) * out["stride"] * out["dt"]
    if status[0] not in (kernel.STATUS_OK, kernel.STATUS_CONTROLLER):
        t[-1] = event_t[0]  # the last sample is the state at the moment the run ended
    thrust = rec["f"][0, :k]
    msg = _messages(status, event_t, bounds, duration)[0]
    n_info = len(info) if status[0] == 0 else int(np.searchsorted(info_t, event_t[0], side="right"))
    return SimResult(
        t=t[:k],
        x=rec["x"][0, :k],
        quat=rec["q"][0, :k],
        thrust_cmd=rec["cmd"][0, :k],
        thrust=thrust,
        wrench=thrust @ flown.vehicle.mixer.T,
        rotor_speed=rec["w"][0, :k],
        thrust_min=out["fmin"][0],
        thrust_max=out["fmax"][0],
        status=STATUSES[status[0]],
        message=msg,
        info=tuple(info[:n_info]),
        info_t=info_t[:n_info],
    )


def simulate_batch(
    plant: Quadrotor,
    controller_or_gain: Any,
    x0s: np.ndarray,
    duration: float,
    *,
    vehicles: Sequence[Vehicle] | None = None,
    physics_rate_hz: float = 1000.0,
    output_rate_hz: float | None = None,
    disturbances: Sequence[Disturbance] = (),
    delay_steps: int = 0,
    noise_std: float | Sequence[float] | None = None,
    seed: int | np.random.Generator | None = None,
    bounds: Bounds | None = None,
) -> BatchResult:
    """Fly N runs in one vectorised pass (RK4): N initial conditions and/or N perturbed vehicles.

    The controller must accept a batch of states ``(N, 12)`` (the linear
    state-feedback controllers do), or be given as a gain matrix. The result
    equals N sequential :func:`simulate` calls.

    Parameters
    ----------
    plant : Quadrotor
        Nominal vehicle (flown by every run unless ``vehicles`` is given).
    controller_or_gain : Controller or ndarray
    x0s : ndarray, shape (N, 12) or (12,)
        Initial states (one is broadcast to every vehicle).
    vehicles : sequence of Vehicle, optional
        One flown vehicle per run (same rotor count as ``plant``).

    Returns
    -------
    BatchResult
        ``x`` has shape (runs, samples, 12).
    """
    bounds = Bounds() if bounds is None else bounds
    ctrl = _as_controller(plant, controller_or_gain)
    X0 = np.asarray(x0s, dtype=float)
    if vehicles is not None:
        if X0.ndim == 1:
            X0 = np.broadcast_to(X0, (len(vehicles), 12)).copy()
        if len(vehicles) != len(X0):
            raise ConfigError("vehicles", f"need one vehicle per initial state ({len(X0)})", len(vehicles))
        plants = [Quadrotor(v) for v in vehicles]
        if any(p.n_inputs != plant.n_inputs for p in plants):
            raise ConfigError("vehicles", "every vehicle must have the nominal rotor count", plant.n_inputs)
    else:
        plants = [plant] * len(np.atleast_2d(X0))
    X0 = _x0_array(np.atleast_2d(X0), len(plants))
    out, _, _ = _run(
        plants,
        ctrl,
        X0,
        duration,
        physics_rate_hz=physics_rate_hz,
        method="rk4",
        rtol=0,
        atol=0,
        output_rate_hz=output_rate_hz,
        disturbances=disturbances,
        delay_steps=delay_steps,
        noise_std=noise_std,
        seed=seed,
        bounds=bounds,
        batched=True,
    )
    rec, status, event_t = out["rec"], out["status"], out["event_t"]
    K, step_t = out["K"], out["stride"] * out["dt"]
    n_valid = _valid_samples(status, event_t, step_t, K)
    for i in np.nonzero(status)[0]:
        # Hold the last real sample so the arrays never carry zeros or NaN past the end of a run.
        for key in rec:
            rec[key][i, n_valid[i] :] = rec[key][i, n_valid[i] - 1]
    mixers = np.stack([p.vehicle.mixer for p in plants])
    return BatchResult(
        t=np.arange(K) * step_t,
        x=rec["x"],
        quat=rec["q"],
        thrust_cmd=rec["cmd"],
        thrust=rec["f"],
        rotor_speed=rec["w"],
        thrust_min=out["fmin"],
        thrust_max=out["fmax"],
        mixer=mixers,
        status=tuple(STATUSES[s] for s in status),
        message=tuple(_messages(status, event_t, bounds, duration)),
        n_valid=n_valid,
    )
