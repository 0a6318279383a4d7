"""A minimal pymavlink ground station for the simulator tests (not the project's link/).

Tests drive sim-vehicle with this plain client so each behaviour is checked against the
wire protocol itself. Times here are wall seconds unless a name says `sim`.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

PX4_OFFBOARD = (1, 6, 0)
PX4_HOLD = (1, 4, 3)
MASK_POS_YAW = 2552
EVENT_TYPES = frozenset({"COMMAND_ACK", "STATUSTEXT", "CAMERA_IMAGE_CAPTURED", "CAMERA_FEEDBACK",
                         "PARAM_VALUE", "MISSION_COUNT", "MISSION_ACK", "AUTOPILOT_VERSION"})
"""Messages worth keeping while waiting for another; streamed telemetry is not kept."""
RESTAMPED_TYPES = frozenset({"CAMERA_IMAGE_CAPTURED"})
"""Messages whose time_boot_ms is an event's time, not when they were sent (a resent
confirmation carries the shot's): not a reading of the vehicle's clock."""


class Gcs:
    """udpin on a free port; the simulator is started with udpout to it."""

    def __init__(self, port: int, source_system: int = 255, source_component: int = 190,
                 speedup: float = 1.0, mode: str = "udpin") -> None:
        self.port = port
        self.speedup = speedup
        self.m = mavutil.mavlink_connection(f"{mode}:127.0.0.1:{port}",
                                            source_system=source_system,
                                            source_component=source_component,
                                            dialect="ardupilotmega")
        self.lock = threading.Lock()
        self._stream_stop = threading.Event()
        self._stream: threading.Thread | None = None
        self.setpoint: tuple[float, float, float, float] | None = None
        self.statustexts: list[str] = []
        self.heartbeat_gcs_thread: threading.Thread | None = None
        self._closed = threading.Event()
        self.backlog: deque = deque(maxlen=300)
        self.vehicle_s = 0.0
        """The newest time_boot_ms seen, in seconds: the vehicle's clock as far as we know."""

    def close(self) -> None:
        """Stop streaming and close the socket."""
        self.stop_setpoints()
        self._closed.set()
        if self.heartbeat_gcs_thread is not None:
            self.heartbeat_gcs_thread.join(timeout=2)
        self.m.close()

    def wall_s(self, sim_s: float) -> float:
        """Wall seconds for a span of simulated seconds."""
        return sim_s / self.speedup

    def recv(self, types: list[str] | str | None, timeout_s: float,
             cond: Callable[[object], bool] | None = None, sim_timeout_s: float | None = None):
        """Next message of `types` (matching `cond`) within timeout_s wall seconds.

        Messages that do not match are kept in a short backlog, so a message that arrives
        while waiting for another one (an ack before its STATUSTEXT) is not lost. With
        `sim_timeout_s` the wait ends instead once a message stamped that many vehicle
        seconds after the newest stamp seen so far has arrived (timeout_s is then only the
        backstop for a silent vehicle): a starved host delays the answer and the stamps
        alike, and the simulator answers what it read before it sends later telemetry.
        """
        wanted = {types} if isinstance(types, str) else set(types) if types else None

        def ok(msg) -> bool:
            return (wanted is None or msg.get_type() in wanted) and (cond is None or cond(msg))

        for i, msg in enumerate(self.backlog):
            if ok(msg):
                del self.backlog[i]
                return msg
        deadline = time.monotonic() + timeout_s
        sim_deadline_s = None if sim_timeout_s is None else self.vehicle_s + sim_timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.m.recv_match(blocking=True, timeout=min(left, 0.2))
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            stamp_ms = getattr(msg, "time_boot_ms", None)
            if stamp_ms is not None and msg.get_type() not in RESTAMPED_TYPES:
                self.vehicle_s = max(self.vehicle_s, stamp_ms / 1000.0)
            if msg.get_type() == "STATUSTEXT":
                self.statustexts.append(msg.text)
            if ok(msg):
                return msg
            if msg.get_type() in EVENT_TYPES:
                self.backlog.append(msg)
            if sim_deadline_s is not None and self.vehicle_s >= sim_deadline_s:
                return None

    def saw_text(self, fragment: str, timeout_s: float) -> bool:
        """A STATUSTEXT containing `fragment` arrived already or arrives within timeout_s."""
        if any(fragment.lower() in t.lower() for t in self.statustexts):
            return True
        return self.recv("STATUSTEXT", timeout_s,
                         lambda m: fragment.lower() in m.text.lower()) is not None

    def wait_until_vehicle_s(self, t_s: float, timeout_s: float = 20.0) -> bool:
        """Until a message stamped at vehicle time `t_s` or later has arrived (the vehicle's
        clock as it sends it); False if the vehicle went silent for timeout_s wall seconds."""
        self.recv(None, timeout_s, lambda m: self.vehicle_s >= t_s
                  and m.get_type() not in EVENT_TYPES)
        return self.vehicle_s >= t_s

    def wait_heartbeat(self, timeout_s: float = 10.0):
        """The autopilot's heartbeat (compid 1); targets it afterwards."""
        hb = self.recv("HEARTBEAT", timeout_s, lambda m: m.get_srcComponent() == 1)
        if hb is not None:
            self.m.target_system, self.m.target_component = 1, 1
        return hb

    def send_heartbeat(self) -> None:
        """One GCS heartbeat."""
        with self.lock:
            self.m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                      0, 0, 0)

    def command(self, command: int, *params: float, target_component: int = 1,
                confirmation: int = 0) -> None:
        """Send COMMAND_LONG (missing params are 0)."""
        p = list(params) + [0.0] * (7 - len(params))
        with self.lock:
            self.m.mav.command_long_send(1, target_component, command, confirmation, *p)

    def ack(self, command: int, timeout_s: float = 2.0):
        """The next COMMAND_ACK for `command`."""
        return self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == command)

    def command_ack(self, command: int, *params: float, target_component: int = 1,
                    timeout_s: float = 2.0):
        """Send and wait for its ack (matched on the command field)."""
        self.command(command, *params, target_component=target_component)
        return self.ack(command, timeout_s)

    def set_mode_px4(self, base: int, main: int, sub: int):
        """DO_SET_MODE for PX4 and its ack."""
        return self.command_ack(mavlink.MAV_CMD_DO_SET_MODE, base, main, sub)

    def send_setpoint(self, n: float, e: float, d: float, yaw_rad: float,
                      mask: int = MASK_POS_YAW, frame: int = mavlink.MAV_FRAME_LOCAL_NED) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED."""
        with self.lock:
            self.m.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, n, e, d,
                                                          0, 0, 0, 0, 0, 0, yaw_rad, 0)

    def start_setpoints(self, n: float, e: float, d: float, yaw_rad: float,
                        rate_hz_sim: float = 20.0) -> None:
        """Stream the current setpoint at rate_hz_sim simulated Hz in a thread."""
        self.setpoint = (n, e, d, yaw_rad)
        if self._stream is not None:
            return
        self._stream_stop.clear()
        period = self.wall_s(1.0 / rate_hz_sim)

        def loop() -> None:
            while not self._stream_stop.is_set():
                sp = self.setpoint
                if sp is not None:
                    self.send_setpoint(*sp)
                time.sleep(period)

        self._stream = threading.Thread(target=loop, daemon=True)
        self._stream.start()

    def stop_setpoints(self) -> None:
        """Stop the setpoint thread."""
        self._stream_stop.set()
        if self._stream is not None:
            self._stream.join(timeout=2)
            self._stream = None

    def start_gcs_heartbeat(self) -> None:
        """1 Hz (simulated) GCS heartbeats in a thread until close()."""
        def loop() -> None:
            while not self._closed.is_set():
                self.send_heartbeat()
                self._closed.wait(self.wall_s(1.0))

        self.heartbeat_gcs_thread = threading.Thread(target=loop, daemon=True)
        self.heartbeat_gcs_thread.start()

    def wait_mode(self, custom_mode: int, timeout_s: float):
        """A heartbeat from compid 1 with this custom_mode."""
        return self.recv("HEARTBEAT", timeout_s,
                         lambda m: m.get_srcComponent() == 1 and m.custom_mode == custom_mode)

    def wait_armed(self, armed: bool, timeout_s: float):
        """A heartbeat from compid 1 showing armed (or disarmed)."""
        return self.recv("HEARTBEAT", timeout_s,
                         lambda m: m.get_srcComponent() == 1
                         and bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == armed)

    def wait_position(self, n: float, e: float, d: float, tol_m: float, timeout_s: float):
        """LOCAL_POSITION_NED within tol_m of (n, e, d)."""
        return self.recv("LOCAL_POSITION_NED", timeout_s,
                         lambda m: math.dist((m.x, m.y, m.z), (n, e, d)) <= tol_m)


def px4_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of a PX4 main/sub mode."""
    return (main << 16) | (sub << 24)
