"""Simulation results: :class:`SimResult` (one run) and :class:`BatchResult` (many)."""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import numpy as np

from quadctl._numba import released
from quadctl.controllers.info import ControllerInfo
from quadctl.files import write_bytes_atomic, write_text_atomic
from quadctl.metrics import StepMetrics, saturated_fraction, step_metrics
from quadctl.states import STATE_NAMES, YAW, signal, state_index

__all__ = ["SimResult", "BatchResult", "BatchFigures", "STATUSES", "tilt_angle"]

STATUSES = ("ok", "diverged", "crashed", "controller_error", "saturated")


def tilt_angle(q: np.ndarray) -> np.ndarray:
    """Tilt [rad] of unit quaternions ``q`` (..., 4) ``[w, x, y, z]``: the angle between body b3 and world a3."""
    # cos(tilt) = R[2, 2] = 1 - 2 (qx^2 + qy^2).
    return np.arccos(np.clip(1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2), -1.0, 1.0))


@dataclasses.dataclass(frozen=True, eq=False)
class SimResult:
    """One simulated run, sampled at the output rate.

    Attributes
    ----------
    t : ndarray, shape (k,)
        [s].
    x : ndarray, shape (k, 12)
        ``[x, y, z, phi, theta, psi, vx, vy, vz, p, q, r]`` (angles derived from the quaternion).
    quat : ndarray, shape (k, 4)
        Attitude quaternion ``[w, x, y, z]`` (the integrated attitude).
    thrust_cmd : ndarray, shape (k, n)
        Thrusts the controller asked for [N] (held value at each sample).
    thrust : ndarray, shape (k, n)
        Thrusts the rotors gave [N] (saturated, after motor lag).
    wrench : ndarray, shape (k, 4)
        ``mixer @ thrust`` [N, N m].
    rotor_speed : ndarray, shape (k, n)
        [rad/s].
    thrust_min, thrust_max : ndarray, shape (n,)
        Rotor limits of the flown vehicle [N].
    status : {"ok", "diverged", "crashed", "controller_error"}
    message : str
        What happened, and when.
    info : tuple of ControllerInfo
        The controller's ``info()`` after each of its samples (empty when it has none).
    info_t : ndarray
        Times of those samples [s].
    controller_info : ControllerInfo or None
        What the controller reported at the end of the run (e.g. LQI's ``integrator_held``; None when
        it reports nothing).
    """

    t: np.ndarray
    x: np.ndarray
    quat: np.ndarray
    thrust_cmd: np.ndarray
    thrust: np.ndarray
    wrench: np.ndarray
    rotor_speed: np.ndarray
    thrust_min: np.ndarray
    thrust_max: np.ndarray
    status: str
    message: str
    info: tuple[ControllerInfo, ...] = ()
    info_t: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    controller_info: ControllerInfo | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def tilt(self) -> np.ndarray:
        """Angle between body b3 and world a3 at each sample [rad]."""
        return tilt_angle(self.quat)

    @property
    def max_tilt(self) -> float:
        """[rad]."""
        return float(self.tilt.max())

    @property
    def saturation_fraction(self) -> float:
        """Fraction of samples where at least one rotor is at a thrust limit or was asked for it or beyond."""
        return float(saturated_fraction(self.thrust, self.thrust_cmd, self.thrust_min, self.thrust_max))

    def step_metrics(self, axis: str, reference: float) -> StepMetrics:
        """Step metrics of ``axis`` (x, y, z, yaw, roll, pitch or a state name) toward ``reference``."""
        return step_metrics(self.t, self.signal(state_index(axis)), reference)

    def signal(self, idx: int) -> np.ndarray:
        """State ``idx`` over time; the yaw is unwrapped so a step across +-pi stays continuous."""
        return signal(self.x, idx)

    def to_npz(self, path: str | Path) -> None:
        """Write every array (and status, message) to a NumPy ``.npz`` file, atomically (a full disk
        leaves any old file whole, as every other writer does)."""
        buf = io.BytesIO()
        np.savez(
            buf,
            t=self.t,
            x=self.x,
            quat=self.quat,
            thrust_cmd=self.thrust_cmd,
            thrust=self.thrust,
            wrench=self.wrench,
            rotor_speed=self.rotor_speed,
            status=self.status,
            message=self.message,
        )
        write_bytes_atomic(path, buf.getvalue(), "--npz")

    def __repr__(self) -> str:
        end = float(self.t[-1]) if len(self.t) else 0.0
        return f"<SimResult {len(self.t)} samples over {end:g} s, {self.thrust.shape[1]} rotors, {self.status}>"

    def to_csv(self, path: str | Path) -> None:
        """Write one row per sample: t, the 12 states, quaternion, commanded/applied thrusts, wrench, speeds."""
        n = self.thrust.shape[1]
        cols = (
            ["t", *STATE_NAMES, "qw", "qx", "qy", "qz"]
            + [f"F{i + 1}_cmd" for i in range(n)]
            + [f"F{i + 1}" for i in range(n)]
            + ["u1", "Mx", "My", "Mz"]
            + [f"w{i + 1}" for i in range(n)]
        )
        data = np.column_stack([self.t, self.x, self.quat, self.thrust_cmd, self.thrust, self.wrench, self.rotor_speed])
        header = f"status={self.status}: {self.message}\n" + ",".join(cols)
        buf = io.StringIO()
        np.savetxt(buf, data, delimiter=",", header=header, comments="# ", fmt="%.10g")
        write_text_atomic(path, buf.getvalue(), "--csv")


@dataclasses.dataclass(frozen=True, eq=False)
class BatchFigures:
    """What N runs flown together came to, over each run's valid samples, reduced in the compiled loop as
    it recorded them (:func:`~quadctl.sim.kernel.reduce_sample`): the figures a sweep reads off a run, the
    same bit for bit as its recording gives (``tests/test_sim.py``), with or without the recording kept.

    Attributes
    ----------
    status, message : tuple of str
        Per run, as :class:`BatchResult`'s.
    n_valid : ndarray of int, shape (N,)
        Recorded samples that are real.
    peak_tilt : ndarray, shape (N,)
        Largest tilt [rad] (:func:`tilt_angle`).
    peak_thrust : ndarray, shape (N,)
        Largest applied rotor thrust [N].
    limit_fraction : ndarray, shape (N,)
        Fraction of the samples with a rotor at a thrust limit (:func:`~quadctl.metrics.limit_fraction`).
    final_position : ndarray, shape (N, 3)
        Position at the last valid sample [m].
    """

    status: tuple[str, ...]
    message: tuple[str, ...]
    n_valid: np.ndarray
    peak_tilt: np.ndarray
    peak_thrust: np.ndarray
    limit_fraction: np.ndarray
    final_position: np.ndarray

    @classmethod
    def of(cls, tally: np.ndarray, status: tuple[str, ...], message: tuple[str, ...], n_valid: np.ndarray
           ) -> BatchFigures:  # fmt: skip
        """From the loop's tallies ``tally`` (N, TALLY_LEN) (:func:`~quadctl.sim.kernel.reduce_sample`)."""
        # The tilt's largest angle is the arccos of its smallest cosine (arccos decreases monotonically).
        return cls(
            status=status,
            message=message,
            n_valid=n_valid,
            peak_tilt=np.arccos(tally[:, 1]),
            peak_thrust=tally[:, 2].copy(),
            limit_fraction=tally[:, 3] / n_valid,
            final_position=tally[:, 4:7].copy(),
        )


@dataclasses.dataclass(frozen=True, eq=False)
class BatchResult:
    """N runs flown together. Arrays have a leading run axis; ``x`` is (runs, samples, 12).

    After a run ends early (diverged or crashed) its samples hold the last state;
    ``n_valid[i]`` says how many samples of run i are real. ``mixer`` is
    (runs, 4, n), one per flown vehicle. ``figures``: the runs' figures, reduced as they flew.
    """

    t: np.ndarray
    x: np.ndarray
    quat: np.ndarray
    thrust_cmd: np.ndarray
    thrust: np.ndarray
    rotor_speed: np.ndarray
    thrust_min: np.ndarray
    thrust_max: np.ndarray
    mixer: np.ndarray
    status: tuple[str, ...]
    message: tuple[str, ...]
    n_valid: np.ndarray
    figures: BatchFigures

    @property
    def n_runs(self) -> int:
        return self.x.shape[0]

    def run(self, i: int) -> SimResult:
        """Run i as a :class:`SimResult` (truncated to its valid samples)."""
        k = int(self.n_valid[i])
        thrust = self.thrust[i, :k]
        return SimResult(
            t=self.t[:k],
            x=self.x[i, :k],
            quat=self.quat[i, :k],
            thrust_cmd=self.thrust_cmd[i, :k],
            thrust=thrust,
            wrench=thrust @ self.mixer[i].T,
            rotor_speed=self.rotor_speed[i, :k],
            thrust_min=self.thrust_min[i],
            thrust_max=self.thrust_max[i],
            status=self.status[i],
            message=self.message[i],
        )

    @property
    def max_tilt(self) -> np.ndarray:
        """Per-run maximum tilt [rad], shape (runs,)."""
        return tilt_angle(self.quat).max(axis=1)

    def peaks(self) -> np.ndarray:
        """Per run, over its valid samples: peak tilt [rad], peak rotor thrust [N] and the fraction of
        samples with a rotor at a thrust limit (:func:`~quadctl.metrics.limit_fraction`), (runs, 3):
        :attr:`figures`, reduced as the runs flew. The same figures, bit for bit, as ``tilt_angle``'s
        maximum, ``thrust.max()`` and ``limit_fraction`` of each run (``tests/test_sim.py``).
        """
        f = self.figures
        return np.column_stack([f.peak_tilt, f.peak_thrust, f.limit_fraction])

    def axis(self, index: int, start: float) -> np.ndarray:
        """State ``index`` of every run less ``start``, (runs, samples), as :func:`~quadctl.states.signal`
        gives it (the yaw unwrapped); a copy, in one compiled pass for the other states (:meth:`peaks`)."""
        if index == YAW:
            return np.unwrap(self.x[:, :, index], axis=1) - start
        out = np.empty(self.x.shape[:2])
        _column(self.x, index, start, out)
        return out


@released
def _column(x: np.ndarray, index: int, start: float, out: np.ndarray) -> None:
    """``x[:, :, index] - start`` into ``out`` (N, K)."""
    for j in range(x.shape[0]):
        for k in range(x.shape[1]):
            out[j, k] = x[j, k, index] - start
