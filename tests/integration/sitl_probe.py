"""A plain pymavlink ground station that asks a vehicle questions on the vehicle's clock:
the same probe for a real SITL and for sim-vehicle, so their answers can be compared
(tests/integration/test_sitl_vs_stub.py) and measured (benchmarks/measure_sitl.py).

Every COMMAND_LONG sends 0 in unused parameters (NaN kills ArduPilot's SITL).
"""

from __future__ import annotations

import os
import struct
import time
from typing import Protocol

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

MASK_POS_YAW = 2552
CAMERA_PARAMS = {"ardupilot": ("CAM1_TYPE",), "px4": ("TRIG_MODE", "TRIG_INTERFACE")}
"""The parameters that say whether each autopilot has a camera (either needs a reboot)."""


class Vehicle(Protocol):
    """What the probe needs to know of a vehicle (tests.integration.sitl.Sitl has it)."""

    autopilot: str
    link: str
    system_id: int

    def wall_s(self, sim_s: float) -> float:
        """Wall seconds for simulated seconds."""


class Probe:
    """A plain GCS socket on the SITL's client port; times on the vehicle's clock."""

    def __init__(self, sitl: Vehicle) -> None:
        self.sitl = sitl
        self.m = mavutil.mavlink_connection(sitl.link, source_system=255, source_component=190,
                                            dialect="ardupilotmega")
        self.sysid = sitl.system_id
        self.boot_ms = 0
        self.log: list[tuple[float, object]] = []  # (vehicle s, message) of interest
        self.setpoint: tuple[float, float, float] | None = None
        self._next_hb = 0.0
        self._next_sp = 0.0

    def start(self) -> None:
        """Ask for ATTITUDE at 10 Hz: its time_boot_ms is the clock every wait runs on
        (ArduPilot streams nothing unasked)."""
        deadline = time.monotonic() + 15.0  # the vehicle speaks first (udpin learns its address)
        while time.monotonic() < deadline and not any(
                m.get_type() == "HEARTBEAT" for _, m in self.log):
            self.pump(0.1)
        self.m.mav.heartbeat_send(6, 8, 0, 0, 0)
        self.m.mav.command_long_send(self.sysid, 1, 511, 0, 30, 100_000, 0, 0, 0, 0, 0)
        self.pump(self.sitl.wall_s(2.0))

    def pump(self, wall_s: float) -> None:
        """Receive for wall_s, sending GCS heartbeats and the current setpoint (20 Hz sim)."""
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= self._next_hb:
                self.m.mav.heartbeat_send(6, 8, 0, 0, 0)
                self._next_hb = now + self.sitl.wall_s(1.0)
            if self.setpoint is not None and now >= self._next_sp:
                n, e, d = self.setpoint
                self.m.mav.set_position_target_local_ned_send(
                    self.boot_ms, self.sysid, 1, 1, MASK_POS_YAW, n, e, d, 0, 0, 0, 0, 0, 0,
                    0.0, 0)
                self._next_sp = now + self.sitl.wall_s(0.05)
            msg = self.m.recv_match(blocking=True, timeout=0.01)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if hasattr(msg, "time_boot_ms") and msg.get_srcComponent() == 1:
                self.boot_ms = max(self.boot_ms, int(msg.time_boot_ms))
            self.log.append((self.boot_ms / 1000.0, msg))

    def sim_wait(self, sim_s: float) -> None:
        """Pump until the vehicle's clock advanced sim_s."""
        end = self.boot_ms / 1000.0 + sim_s
        wall_end = time.monotonic() + 3 * self.sitl.wall_s(sim_s) + 5.0
        while self.boot_ms / 1000.0 < end and time.monotonic() < wall_end:
            self.pump(0.05)

    def command(self, command: int, *params: float, component: int = 1):
        """COMMAND_LONG (unused params 0, never NaN) and its ack within 2 sim s, or None."""
        p = [*params, *[0.0] * (7 - len(params))]
        start = len(self.log)
        self.m.mav.command_long_send(self.sysid, component, command, 0, *p)
        end = self.boot_ms / 1000.0 + 2.0
        wall_end = time.monotonic() + 3 * self.sitl.wall_s(2.0) + 5.0
        while self.boot_ms / 1000.0 < end and time.monotonic() < wall_end:
            self.pump(0.05)
            for _, msg in self.log[start:]:
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    return msg.result
        return None

    def interval(self, message_id: int, hz: float) -> None:
        """SET_MESSAGE_INTERVAL."""
        self.command(511, message_id, 1e6 / hz)

    def param(self, name: str) -> float | None:
        """PARAM_REQUEST_READ by name; the value as the autopilot encodes it."""
        start = len(self.log)
        self.m.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        self.pump(self.sitl.wall_s(2.0))
        for _, msg in self.log[start:]:
            if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                if msg.param_type <= 6 and self.sitl.autopilot == "px4":  # byte-wise int
                    return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
                return msg.param_value
        return None

    def since(self, t_s: float, kind: str) -> list[tuple[float, object]]:
        """Logged messages of `kind` from compid 1 after vehicle time t_s."""
        return [(t, m) for t, m in self.log if t >= t_s and m.get_type() == kind]


def camera_answers(probe: Probe) -> dict[str, object]:
    """Acks of the two camera commands and what confirms them within 3 sim s."""
    out: dict[str, object] = {p: probe.param(p) for p in CAMERA_PARAMS[probe.sitl.autopilot]}
    t0 = probe.boot_ms / 1000.0
    out["IMAGE_START_CAPTURE"] = probe.command(2000, 0, 0, 1, 0)
    out["DO_DIGICAM_CONTROL"] = probe.command(203, 0, 0, 0, 0, 1, 0, 0)
    probe.sim_wait(3.0)
    kinds = {m.get_type() for _, m in probe.log[-2000:] if _ >= t0}
    out["confirmations"] = sorted(kinds & {"CAMERA_IMAGE_CAPTURED", "CAMERA_FEEDBACK"})
    return out


