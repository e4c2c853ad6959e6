"""Flight-log readers: the Crazyflie uSD-card binary log and PX4's ULog, into one :class:`FlightLog`.

Both readers give the same record: time, body rates, body specific force and the normalised motor
commands, on one clock. A log that cannot serve identification (unreadable, truncated, without motor
data, logged too slowly) raises :class:`LogError` naming the file and what is missing; the CLI turns it
into one line and exit code 2.

The uSD format (version 2; little-endian): byte ``0xBC``; uint16 version; uint16 number of event
types; per type: uint16 id, a NUL-terminated name, uint16 number of variables, each a NUL-terminated
``name(t)`` with ``t`` a Python :mod:`struct` type character; then records (uint16 id, uint64
timestamp [us], the packed variables) up to a CRC32 of everything before the last 4 bytes.
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from pathlib import Path

import numpy as np

from quadctl.errors import ConfigError

__all__ = [
    "FlightLog",
    "LogError",
    "check_clock",
    "read_log",
    "read_usd",
    "read_ulog",
    "G0",
    "CRAZYFLIE_COMMAND_FULL_SCALE",
]

#: Standard gravity [m/s^2]: the Crazyflie logs its accelerometer in g.
G0 = 9.80665
#: The Crazyflie's motor command is a uint16 PWM ratio; normalised by 65536 as the published fit does.
CRAZYFLIE_COMMAND_FULL_SCALE = 65536.0
#: Slowest sample rate identification can use [Hz]: a 72 ms motor lag needs samples well inside it.
MIN_RATE_HZ = 200.0
_USD_MAGIC = 0xBC
_ULOG_MAGIC = b"ULog\x01\x12\x35"


class LogError(ConfigError):
    """A flight log that cannot be read or cannot serve identification (``path`` is the file)."""

    def __init__(self, path: str | Path, message: str) -> None:
        super().__init__(str(path), message)


@dataclasses.dataclass(frozen=True, eq=False)
class FlightLog:
    """One flight's signals on one clock.

    Attributes
    ----------
    path : str
    format : {"crazyflie-usd", "px4-ulog"}
    t : ndarray, shape (k,)
        Time [s], the log's own clock.
    gyro : ndarray, shape (k, 3)
        Body rates [rad/s] in the log's body frame.
    specific_force : ndarray, shape (k, 3)
        Accelerometer: body specific force [m/s^2] (thrust / mass in hover).
    commands : ndarray, shape (k, n)
        Motor commands normalised to [0, 1].
    """

    path: str
    format: str
    t: np.ndarray
    gyro: np.ndarray
    specific_force: np.ndarray
    commands: np.ndarray

    @property
    def rate_hz(self) -> float:
        """Median sample rate [Hz]."""
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def n_motors(self) -> int:
        return int(self.commands.shape[1])

    def window(self, start: float, end: float) -> FlightLog:
        """The samples with ``start <= t < end`` [s]."""
        keep = (self.t >= start) & (self.t < end)
        return dataclasses.replace(
            self, t=self.t[keep], gyro=self.gyro[keep], specific_force=self.specific_force[keep],
            commands=self.commands[keep],
        )  # fmt: skip


def check_clock(path: str | Path, t: np.ndarray) -> None:
    """Refuse a clock ``t`` [s] that repeats or steps back (a reordered or corrupt log), naming where."""
    dt = np.diff(t)
    back = np.flatnonzero(~(dt > 0))
    if back.size:
        i = int(back[0])
        what = "repeats" if dt[i] == 0 else "steps back"
        raise LogError(
            path,
            f"its clock {what} at sample {i + 1} ({t[i]:.6g} s -> {t[i + 1]:.6g} s; {back.size} such "
            "samples): the log is reordered or corrupt",
        )


def read_log(path: str | Path) -> FlightLog:
    """Read a Crazyflie uSD log or a PX4 ULog, told apart by their first bytes."""
    p = Path(path)
    if not p.is_file():
        raise LogError(p, "no such file")
    with p.open("rb") as fh:
        head = fh.read(8)
    if head[:7] == _ULOG_MAGIC:
        return read_ulog(p)
    if head[:1] == bytes([_USD_MAGIC]):
        return read_usd(p)
    raise LogError(p, "not a flight log quadctl reads (neither a Crazyflie uSD log, byte 0xBC, nor a PX4 ULog)")


def _cstring(buf: bytes, off: int, p: Path) -> tuple[str, int]:
    end = buf.find(b"\0", off, len(buf) - 4)  # the last 4 bytes are the CRC, never part of a name
    if end < 0:
        raise LogError(p, f"truncated header (an unterminated name at byte {off})")
    try:
        return buf[off:end].decode("ascii"), end + 1
    except UnicodeDecodeError:
        raise LogError(p, f"corrupt header (a name that is not ASCII at byte {off})") from None


def read_usd(path: str | Path) -> FlightLog:
    """Read a Crazyflie uSD-card binary log (version 2) holding gyro, accelerometer and motor commands.

    Raises
    ------
    LogError
        A bad magic byte, version, header or CRC; a truncated record; no event with ``gyro.x/y/z``,
        ``acc.x/y/z`` and ``motor.m1`` ...; fewer than 100 samples or a rate below 200 Hz.
    """
    p = Path(path)
    buf = p.read_bytes()
    if len(buf) < 9 or buf[0] != _USD_MAGIC:
        raise LogError(p, "not a Crazyflie uSD log (no 0xBC magic byte)")
    crc = struct.unpack_from("<I", buf, len(buf) - 4)[0]
    if zlib.crc32(buf[:-4]) & 0xFFFFFFFF != crc:
        raise LogError(p, "CRC mismatch: the file is truncated or corrupt")
    version, n_types = struct.unpack_from("<HH", buf, 1)
    if version != 2:
        raise LogError(p, f"uSD log version {version}; quadctl reads version 2")
    off = 5
    types: dict[int, tuple[str, list[str], struct.Struct]] = {}
    for _ in range(n_types):
        if off + 2 > len(buf) - 4:
            raise LogError(p, "truncated header")
        (tid,) = struct.unpack_from("<H", buf, off)
        name, off = _cstring(buf, off + 2, p)
        (nv,) = struct.unpack_from("<H", buf, off)
        off += 2
        names, codes = [], ""
        for _ in range(nv):
            var, off = _cstring(buf, off, p)
            if len(var) < 4 or var[-3] != "(" or var[-1] != ")" or var[-2] not in "bBhHiIqQfd":
                raise LogError(p, f"event {name!r}: variable {var!r} is not name(type)")
            if var[:-3] in names:
                raise LogError(p, f"event {name!r} logs the variable {var[:-3]!r} twice")
            names.append(var[:-3])
            codes += var[-2]
        types[tid] = (name, names, struct.Struct("<" + codes))
    want = ("gyro.x", "gyro.y", "gyro.z", "acc.x", "acc.y", "acc.z")
    event = next((tid for tid, (_, names, _) in types.items() if all(w in names for w in want)), None)
    if event is None:
        raise LogError(p, "no event logs gyro.x/y/z and acc.x/y/z: nothing to identify from")
    ev_name, names, fmt = types[event]
    motors = sorted((v for v in names if v.startswith("motor.m")), key=lambda v: int(v[7:]) if v[7:].isdigit() else 0)
    if not motors:
        raise LogError(p, f"event {ev_name!r} logs no motor commands (motor.m1 ...): the motors cannot be identified")
    body = memoryview(buf)[off : len(buf) - 4]
    rec = np.dtype([("id", "<u2"), ("ts", "<u8"), ("v", np.void, fmt.size)])
    if len(types) == 1 and len(body) % rec.itemsize == 0:
        # One event type: every record has the same size, read in one pass.
        raw = np.frombuffer(body, dtype=rec)
        if np.any(raw["id"] != event):
            raise LogError(p, "a record with an unknown event id: the file is corrupt")
        ts = raw["ts"].astype(float)
        fields = np.frombuffer(raw["v"].tobytes(), dtype=_numpy_fields(names, fmt)).copy()
        values = {n: fields[n].astype(float) for n in names}
    else:
        values, ts = _records(p, body, types, event, names)
    k = ts.shape[0]
    if k < 100:
        raise LogError(p, f"only {k} samples of {ev_name!r}")
    t = ts * 1e-6
    check_clock(p, t)
    rate = 1.0 / float(np.median(np.diff(t)))
    if rate < MIN_RATE_HZ:
        raise LogError(p, f"{ev_name!r} is logged at {rate:.3g} Hz; identification needs >= {MIN_RATE_HZ:g} Hz")
    gyro = np.radians(np.column_stack([values[f"gyro.{a}"] for a in "xyz"]))
    acc = G0 * np.column_stack([values[f"acc.{a}"] for a in "xyz"])
    cmd = np.column_stack([values[m] for m in motors]) / CRAZYFLIE_COMMAND_FULL_SCALE
    return FlightLog(str(p), "crazyflie-usd", t, gyro, acc, cmd)


#: struct type characters (little-endian, standard sizes) as numpy type codes.
_NUMPY_CODES = {"b": "i1", "B": "u1", "h": "i2", "H": "u2", "i": "i4", "I": "u4", "q": "i8", "Q": "u8",
                "f": "f4", "d": "f8"}  # fmt: skip


def _numpy_fields(names: list[str], fmt: struct.Struct) -> np.dtype:
    """The numpy record type of one event's packed variables."""
    codes = fmt.format.lstrip("<")
    return np.dtype([(n, "<" + _NUMPY_CODES[c]) for n, c in zip(names, codes, strict=True)])


def _records(
    p: Path, body: memoryview, types: dict[int, tuple[str, list[str], struct.Struct]], event: int, names: list[str]
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The records of ``event`` in a log with several event types (each record's size from its type)."""
    rows: list[tuple[float, ...]] = []
    ts: list[int] = []
    off, n = 0, len(body)
    while off < n:
        if off + 10 > n:
            raise LogError(p, f"truncated record at byte {off}")
        tid, stamp = struct.unpack_from("<HQ", body, off)
        if tid not in types:
            raise LogError(p, f"a record with unknown event id {tid} at byte {off}: the file is corrupt")
        fmt = types[tid][2]
        if off + 10 + fmt.size > n:
            raise LogError(p, f"truncated record at byte {off}")
        if tid == event:
            rows.append(fmt.unpack_from(body, off + 10))
            ts.append(stamp)
        off += 10 + fmt.size
    arr = np.asarray(rows, dtype=float).reshape(-1, len(names))
    return {name: arr[:, j] for j, name in enumerate(names)}, np.asarray(ts, dtype=float)


def motor_count(data: dict[str, np.ndarray]) -> int:
    """How many of ``actuator_motors``' 12 ``control[i]`` slots the vehicle uses.

    PX4 fills an unused slot with NaN. A slot is a motor where it is finite in most samples: a few
    corrupted bytes that decode as numbers in an unused slot do not make a quad a 12-rotor vehicle
    (one finite sample anywhere did). The motors are the first slots, without a gap.
    """
    used = []
    for i in range(12):
        col = data.get(f"control[{i}]")
        used.append(col is not None and len(col) > 0 and float(np.mean(np.isfinite(col))) >= 0.5)
    return used.index(False) if False in used else 12


def read_ulog(path: str | Path) -> FlightLog:
    """Read a PX4 ULog: ``vehicle_angular_velocity`` (or ``sensor_combined``), ``vehicle_acceleration`` (or
    ``sensor_combined``) and ``actuator_motors``, resampled onto the rate topic's clock.

    Needs ``pyulog`` (``pip install "quadctl[px4]"``).

    Raises
    ------
    LogError
        Unreadable file; a missing topic; a topic logged below 200 Hz (most PX4 logs keep these at
        10-50 Hz: set ``SDLOG_PROFILE`` to high rate or system identification to log them fast).
    """
    p = Path(path)
    from quadctl.controllers.px4.params import PYULOG_HINT

    try:
        from pyulog import ULog
    except ImportError:
        raise LogError(p, PYULOG_HINT) from None
    try:
        ulog = ULog(str(p), ["vehicle_angular_velocity", "vehicle_acceleration", "sensor_combined", "actuator_motors"])
    except Exception as exc:  # pyulog raises bare exceptions of many kinds on a corrupt file
        raise LogError(p, f"not a readable ULog ({type(exc).__name__}: {str(exc)[:80]})") from None
    topics = {d.name: d for d in ulog.data_list if d.multi_id == 0}

    def pick(options: tuple[tuple[str, str], ...], what: str) -> tuple[np.ndarray, np.ndarray, str]:
        for topic, field in options:
            d = topics.get(topic)
            if d is not None and f"{field}[0]" in d.data:
                t = d.data["timestamp"] * 1e-6
                return t, np.column_stack([d.data[f"{field}[{i}]"] for i in range(3)]), topic
        names = " or ".join(f"{t}.{f}" for t, f in options)
        raise LogError(p, f"no {what} topic ({names}) in the log")

    def check_rate(t: np.ndarray, topic: str) -> None:
        if len(t) < 100:
            raise LogError(p, f"{topic}: only {len(t)} samples")
        check_clock(p, t)
        rate = 1.0 / float(np.median(np.diff(t)))
        if rate < MIN_RATE_HZ:
            raise LogError(
                p,
                f"{topic} is logged at {rate:.3g} Hz; identification needs >= {MIN_RATE_HZ:g} Hz (log it at "
                "full rate: SDLOG_PROFILE high rate or system identification)",
            )

    tg, gyro, gtopic = pick((("vehicle_angular_velocity", "xyz"), ("sensor_combined", "gyro_rad")), "body-rate")
    check_rate(tg, gtopic)
    ta, acc, atopic = pick((("vehicle_acceleration", "xyz"), ("sensor_combined", "accelerometer_m_s2")), "accel")
    check_rate(ta, atopic)
    motors = topics.get("actuator_motors")
    if motors is None or "control[0]" not in motors.data:
        raise LogError(p, "no actuator_motors topic in the log: the motors cannot be identified")
    tm = motors.data["timestamp"] * 1e-6
    check_rate(tm, "actuator_motors")
    n = motor_count(motors.data)
    if n == 0:
        raise LogError(p, "actuator_motors holds no motor with finite commands: the motors cannot be identified")
    cmd = np.column_stack([np.interp(tg, tm, np.nan_to_num(motors.data[f"control[{i}]"])) for i in range(n)])
    # PX4's ULog body frame is FRD (x forward, y right, z down): to quadctl's FLU by flipping y and z.
    flip = np.array([1.0, -1.0, -1.0])
    acc_g = np.column_stack([np.interp(tg, ta, acc[:, i]) for i in range(3)])
    return FlightLog(str(p), "px4-ulog", tg, gyro * flip, acc_g * flip, cmd)
