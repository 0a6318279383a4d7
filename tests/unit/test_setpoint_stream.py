"""The setpoint stream's two rates: a motion at ``rate_hz``, a fixed target at
``hold_rate_hz``, switched at once by ``follow`` and ``hold``.

A real Wire sends to a socket standing where the vehicle would; the clock has heard no
vehicle, so it is the wall clock (rate 1) and the setpoints' ``time_boot_ms`` are wall
milliseconds since it started. ``receiver``: tests/unit/conftest.py.
"""

from __future__ import annotations

import socket
import statistics
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from link import wire
from link.offboard import Setpoint, SetpointStream
from link.telemetry import VehicleClockEstimate
from mission.frames import NedSetpoint

SPAN_S = 1.0
"""Wall seconds of each phase (at 20 Hz and 10 Hz: 20 and 10 setpoints)."""


def _received(sock: socket.socket) -> list[tuple[float, float]]:
    """(time_boot s, north m) of every setpoint waiting on ``sock``."""
    parser = mav.MAVLink(None)
    out = []
    sock.settimeout(0.0)
    while True:
        try:
            data = sock.recv(65535)
        except BlockingIOError:
            break
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                out.append((msg.time_boot_ms / 1000.0, msg.x))
    return out


def test_a_fixed_target_is_sent_at_the_hold_rate_a_motion_at_the_full_rate(
        receiver: socket.socket, tmp_path: Path) -> None:
    link = wire.Wire(f"udpout:127.0.0.1:{receiver.getsockname()[1]}", tmp_path / "t.tlog")
    stream = SetpointStream(link, VehicleClockEstimate(), 20.0, "velocity", hold_rate_hz=10.0)
    try:
        stream.hold(NedSetpoint(1.0, 0.0, -2.0, 0.0))
        stream.start()
        time.sleep(SPAN_S)
        held = _received(receiver)
        stream.follow(lambda t: Setpoint(NedSetpoint(2.0 + t, 0.0, -2.0, 0.0),
                                         (1.0, 0.0, 0.0)))
        time.sleep(SPAN_S)
        moving = [s for s in _received(receiver) if s[1] >= 2.0]
        stream.hold(NedSetpoint(5.0, 0.0, -2.0, 0.0))
        time.sleep(SPAN_S)
        held_again = [s for s in _received(receiver) if s[1] == 5.0]
    finally:
        stream.stop()
        link.close()

    def period(setpoints: list[tuple[float, float]]) -> float:
        times = [t for t, _ in setpoints]
        return statistics.median(b - a for a, b in zip(times, times[1:], strict=False))

    assert all(north == 1.0 for _, north in held)
    assert 8 <= len(held) <= 12 and period(held) == pytest.approx(0.1, abs=0.01)
    assert 17 <= len(moving) <= 22 and period(moving) == pytest.approx(0.05, abs=0.01)
    assert 8 <= len(held_again) <= 12 and period(held_again) == pytest.approx(0.1, abs=0.01)


def test_one_rate_when_no_hold_rate_is_given(receiver: socket.socket, tmp_path: Path) -> None:
    link = wire.Wire(f"udpout:127.0.0.1:{receiver.getsockname()[1]}", tmp_path / "t.tlog")
    stream = SetpointStream(link, VehicleClockEstimate(), 20.0)
    assert stream.hold_period_s == stream.period_s == 0.05
    link.close()
    with pytest.raises(ValueError, match="setpoint rate"):
        SetpointStream(link, VehicleClockEstimate(), 20.0, hold_rate_hz=0.0)
