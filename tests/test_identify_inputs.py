"""Logs and options identification must refuse (issue 32, items 6 and 7): exit 2 with one line naming the
file (or option) and the fault, never exit 3, never a silently wrong vehicle."""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from quadctl.cli import app
from quadctl.identify.logs import G0, read_log

DATA = Path(__file__).resolve().parent / "data" / "crazyflie-flights"
LOG10 = DATA / "log10"
runner = CliRunner()
_NAMES = [*(f"acc.{a}" for a in "xyz"), *(f"gyro.{a}" for a in "xyz"), *(f"motor.m{i + 1}" for i in range(4))]


def _header(names: list[str] = _NAMES) -> bytes:
    head = bytes([0xBC]) + struct.pack("<HH", 2, 1) + struct.pack("<H", 0xFFFF) + b"fixedFrequency\0"
    head += struct.pack("<H", len(names))
    return head + b"".join(f"{n}({'I' if n.startswith('motor') else 'f'})".encode() + b"\0" for n in names)


def _write(path: Path, ts_us: np.ndarray, acc_g: np.ndarray, gyro_deg: np.ndarray, motors: np.ndarray) -> None:
    """A uSD log (version 2, one event) as the Crazyflie deck writes it; motors in units of full scale,
    written unclipped (up to the uint32 field) so that a log beyond full scale can be made."""
    rec = np.dtype([("id", "<u2"), ("ts", "<u8"), ("f", "<f4", 6), ("m", "<u4", 4)])
    body = np.zeros(len(ts_us), dtype=rec)
    body["id"] = 0xFFFF
    body["ts"] = ts_us
    body["f"] = np.column_stack([acc_g, gyro_deg])
    body["m"] = np.round(np.asarray(motors) * 65536).astype(np.uint32)
    data = _header() + body.tobytes()
    path.write_bytes(data + struct.pack("<I", zlib.crc32(data) & 0xFFFFFFFF))


def _samples(path: Path) -> dict[str, np.ndarray]:
    """A log's samples in the units the deck writes them."""
    lg = read_log(path)
    ts = np.round(lg.t * 1e6).astype(np.uint64)
    return {"ts": ts, "acc": lg.specific_force / G0, "gyro": np.degrees(lg.gyro), "m": lg.commands}


@pytest.fixture(scope="module")
def flight() -> dict[str, np.ndarray]:
    """log10 (26.3 to 76.3 s)."""
    return _samples(LOG10)


def _variant(flight: dict[str, np.ndarray], path: Path, change: Callable[[dict[str, np.ndarray]], None]) -> Path:
    d = {k: v.copy() for k, v in flight.items()}
    change(d)
    _write(path, d["ts"], d["acc"], d["gyro"], d["m"])
    return path


def _one_line(args: list[str], *words: str) -> str:
    res = runner.invoke(app, ["identify", *args, "--no-progress", "--bootstrap", "10"])
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in res.output, res.output
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def _shift(at: int, by_s: float) -> Callable[[dict[str, np.ndarray]], None]:
    def change(d: dict[str, np.ndarray]) -> None:
        d["ts"][at:] = (d["ts"][at:].astype(np.int64) + int(by_s * 1e6)).astype(np.uint64)

    return change


def _reverse(d: dict[str, np.ndarray]) -> None:
    d["ts"][20000:20200] = d["ts"][20000:20200][::-1]


def _repeat(d: dict[str, np.ndarray]) -> None:
    d["ts"][20001] = d["ts"][20000]


def _near_2_64(d: dict[str, np.ndarray]) -> None:
    d["ts"][:] = np.uint64(2**64 - 1) - np.arange(len(d["ts"]), dtype=np.uint64)[::-1]


def _nan(d: dict[str, np.ndarray]) -> None:
    d["gyro"][30000:30010, 0] = np.nan


def _dropout(d: dict[str, np.ndarray]) -> None:
    keep = (d["ts"] < 45_000_000) | (d["ts"] >= 45_500_000)
    for k in d:
        d[k] = d[k][keep]


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (_shift(30000, -3.0), ("clock steps back",)),
        (_reverse, ("clock steps back",)),
        (_repeat, ("clock repeats",)),
        (_near_2_64, ("clock repeats",)),
        (_dropout, ("logging dropout", "--window")),
        (_shift(30000, 1e4), ("1e+04 s logging dropout",)),
        (_shift(30000, 1e6), ("1e+06 s logging dropout",)),
        (_shift(30000, 1e9), ("1e+09 s logging dropout",)),
        (_nan, ("10 samples are not finite",)),
        (lambda d: d.update(m=d["m"] * 2.0), ("outside [0, 1]", "command scale")),
        (lambda d: d.update(m=np.full_like(d["m"], 0.6)), ("never change",)),
        (lambda d: d.update(m=0.9995 + 1e-4 * (np.arange(len(d["m"])) % 2)[:, None] * np.ones(4)), ("full scale in",)),
    ],
    ids=[
        "clock-back-3s", "200-reversed", "equal-stamps", "near-2^64", "0.5s-dropout", "gap-1e4s", "gap-1e6s",
        "gap-1e9s", "ten-nan", "beyond-full-scale", "constant-commands", "saturated",
    ],
)  # fmt: skip
def test_a_log_that_cannot_be_fitted_is_one_line_exit_2_naming_it(
    flight: dict[str, np.ndarray], tmp_path: Path, change: Callable[[dict[str, np.ndarray]], None], words: tuple
) -> None:
    p = _variant(flight, tmp_path / "bad.log", change)
    _one_line([str(p)], str(p), *words)


def test_a_dropout_outside_the_windows_given_is_no_fault(flight: dict[str, np.ndarray], tmp_path: Path) -> None:
    """The checks hold inside the stretches fitted: windows that avoid the dropout fit (exit 0)."""
    p = _variant(flight, tmp_path / "gap.log", _dropout)
    yaw = DATA / "log16"  # the yaw flight, for an identifiable yaw axis
    spans = [(p, 32.0, 44.5), (p, 46.0, 68.5), (yaw, 31.9, 38.8)]  # log10 is airborne from 31.9 to 68.6 s
    windows = [arg for log, a, b in spans for arg in ("--window", f"{log}:{a}:{b}")]
    res = runner.invoke(app, ["identify", str(p), str(yaw), *windows, "--bootstrap", "10", "--no-progress"])
    assert res.exit_code == 0, res.output
    line = _one_line([str(p), "--window", f"{p}:40:50"], "logging dropout")
    assert str(p) in line


def test_the_same_flight_given_twice_is_refused(tmp_path: Path) -> None:
    copy = tmp_path / "log10-copy"
    copy.write_bytes(LOG10.read_bytes())
    _one_line([str(LOG10), str(copy)], str(copy), "the same flight as", "halve the intervals")


@pytest.mark.parametrize(
    ("window", "words"),
    [
        ("27:29.5", ("motors are off",)),
        ("500:510", ("lies outside the log",)),
        ("50:1000", ("lies partly outside the log",)),
        ("40:41.5", ("shorter than the 2 s",)),
        ("40:42.5", ("too little to bound the estimates", "at least 8 blocks")),
        ("40:47", ("too little to bound the estimates",)),
    ],
)
def test_a_window_the_fit_cannot_use_is_refused_by_name(window: str, words: tuple) -> None:
    _one_line([str(LOG10), "--window", f"{LOG10}:{window}"], "--window", *words)


@pytest.mark.parametrize(("args", "words"), [(["--izz", "0"], ("--izz",)), (["--izz", "-1e-5"], ("--izz",)),
                                             (["--seed", "-1"], ("--seed", ">= 0"))])  # fmt: skip
def test_a_bad_option_is_refused_before_the_fit(args: list[str], words: tuple) -> None:
    _one_line([str(LOG10), *args], *words)


def test_a_header_the_reader_cannot_trust_is_refused(tmp_path: Path) -> None:
    """A variable named twice; a name whose end would lie in the CRC (its NUL only there)."""
    twice = tmp_path / "twice.log"
    data = _header([*_NAMES, "gyro.x"])
    twice.write_bytes(data + struct.pack("<I", zlib.crc32(data) & 0xFFFFFFFF))
    _one_line([str(twice)], str(twice), "'gyro.x' twice")
    # An unterminated last name, padded until the CRC itself holds a zero byte.
    base = _header()[:-1]
    for pad in range(4096):
        data = base + b"x" * pad
        crc = struct.pack("<I", zlib.crc32(data) & 0xFFFFFFFF)
        if 0 in crc:
            break
    inside = tmp_path / "crc.log"
    inside.write_bytes(data + crc)
    _one_line([str(inside)], str(inside), "unterminated name")


def test_a_base_vehicle_with_two_rotors_swapped_is_refused_as_a_numbering_fault(tmp_path: Path) -> None:
    """Rotors 2 and 4 swapped: the fit found Ixx 7.9e-9 (1000x too small) with an interval below zero and
    wrote it. Now: exit 2 naming --vehicle and the numbering."""
    v = yaml.safe_load((Path(__file__).resolve().parents[1] / "quadctl" / "presets" / "crazyflie.yaml").read_text())
    rotors = v["rotors"]
    if "positions" not in rotors:
        pytest.skip("the preset's rotor layout is not listed by position")
    pos = rotors["positions"]
    pos[1], pos[3] = pos[3], pos[1]
    v["rotors"] = {**rotors, "layout": "custom", "positions": pos}
    base = tmp_path / "swapped.yaml"
    base.write_text(yaml.safe_dump(v))
    logs = [str(DATA / n) for n in ("log10", "log15", "log16")]
    _one_line([*logs, "--vehicle", str(base)], "--vehicle", "numbering")


def test_without_a_vehicle_a_sign_fault_does_not_blame_vehicle(tmp_path: Path) -> None:
    """The roll flight's roll rate logged with the wrong sign, no --vehicle given: the message names the logs
    and the default geometry, not an option the user never gave."""
    d = _samples(DATA / "log15")
    d["gyro"][:, 0] = -d["gyro"][:, 0]
    p = tmp_path / "flipped.log"
    _write(p, d["ts"], d["acc"], d["gyro"], d["m"])
    line = _one_line([str(LOG10), str(p), str(DATA / "log16")], str(p), "default Crazyflie 2.1 geometry", "roll")
    assert not line.startswith("error: --vehicle")


def test_a_log_whose_z_axis_points_down_is_named_so(tmp_path: Path) -> None:
    """acc.z with its sign flipped: it was "no airborne stretch" (the lift-off never seen); now the line names
    the axis, and no option the user never gave."""
    d = _samples(LOG10)
    d["acc"][:, 2] = -d["acc"][:, 2]
    p = tmp_path / "down.log"
    _write(p, d["ts"], d["acc"], d["gyro"], d["m"])
    line = _one_line([str(p)], str(p), "z axis points down")
    assert "--vehicle" not in line


def test_without_pyulog_the_hint_works_from_a_checkout_too(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 34: the hint named "quadctl[px4]", which in a checkout fetches quadctl from PyPI."""
    import sys

    from quadctl.identify.logs import LogError, read_ulog

    monkeypatch.setitem(sys.modules, "pyulog", None)
    ulog = Path(__file__).resolve().parent / "data" / "px4-logs" / "sample_px4_events.ulg"
    with pytest.raises(LogError, match=r'pip install "quadctl\[px4\]" \(in a checkout: pip install "\.\[px4\]"\)'):
        read_ulog(ulog)


def _ulog_at_250_hz(tmp_path: Path, name: str, control: float) -> Path:
    """The sample PX4 log's rate, acceleration and motor topics stretched to 20 s at 250 Hz (the sample keeps
    them at 50 Hz, which identification refuses first), with motors 1-4 at ``control`` and the unused slots NaN,
    as PX4 logs them."""
    pytest.importorskip("pyulog")
    from pyulog import ULog

    src = Path(__file__).resolve().parent / "data" / "px4-logs" / "sample_px4_events.ulg"
    u = ULog(str(src), ["vehicle_angular_velocity", "vehicle_acceleration", "actuator_motors"])
    n = 5000
    ts = (int(u.data_list[0].data["timestamp"][0]) + 4000 * np.arange(n)).astype(np.uint64)
    for d in u.data_list:
        d.data = {k: ts if k == "timestamp" else np.resize(v, n).astype(v.dtype) for k, v in d.data.items()}
        if d.name == "actuator_motors":
            for i in range(12):
                key = f"control[{i}]"
                d.data[key] = np.full(n, control if i < 4 else np.nan, dtype=d.data[key].dtype)
    out = tmp_path / name
    u.write_ulog(str(out))
    return out


@pytest.mark.parametrize(
    ("control", "words"),
    [(float("nan"), ("no motor with finite commands",)), (1.0, ("full scale",))],
    ids=["all-nan", "all-saturated"],
)
def test_a_ulog_whose_motor_commands_cannot_serve_is_refused(tmp_path: Path, control: float, words: tuple) -> None:
    """PX4 fills an unused motor slot with NaN: a log whose every slot is NaN has no motor to identify, and one
    pinned at full scale has no thrust curve in it. Both exit 2 naming the file (they were exit 3)."""
    path = _ulog_at_250_hz(tmp_path, "motors.ulg", control)
    line = _one_line([str(path)], *words)
    assert "motors.ulg" in line
