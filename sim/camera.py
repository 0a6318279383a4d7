"""The camera, as each autopilot exposes it.

PX4 flavour: a MAVLink camera component (compid 100, MAV_TYPE_CAMERA heartbeat) that acks
IMAGE_START_CAPTURE and broadcasts CAMERA_IMAGE_CAPTURED. ArduPilot flavour: the autopilot
(compid 1) acks IMAGE_START_CAPTURE and DO_DIGICAM_CONTROL and confirms with
CAMERA_FEEDBACK (notes sections 3 and 9). A repeated sequence number takes no second photo:
it re-sends the confirmation of the photo already taken, so a client whose confirmation was
lost can retry safely.

PX4 with ``--px4-camera trigger`` is PX4's own camera_trigger instead, as the real SITL
with TRIG_MODE 4 / TRIG_INTERFACE 3: no camera component; the autopilot acks
DO_DIGICAM_CONTROL and confirms each shot with CAMERA_IMAGE_CAPTURED from compid 1
(image_index from 0), and IMAGE_START_CAPTURE to it is UNSUPPORTED.

With no camera (``--no-camera``) each flavour answers as its real SITL does with factory
parameters (docs/simulator.md): PX4 has no camera component and TRIG_MODE 0, so
IMAGE_START_CAPTURE to the autopilot is UNSUPPORTED and DO_DIGICAM_CONTROL gets no ack at
all; ArduPilot (CAM1_TYPE 0) acks IMAGE_START_CAPTURE FAILED and DO_DIGICAM_CONTROL
ACCEPTED, and no photograph is ever taken or confirmed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from sim.config import Home
from sim.telemetry import ned_to_global, yaw_quaternion
from sim.wire import CAMERA_COMPID, mavlink

M = mavlink
UTC_EPOCH_US = 1_735_689_600_000_000
"""time_utc of boot (2025-01-01); capture times are this plus simulated time."""


@dataclass(frozen=True, slots=True)
class Capture:
    """One photo: where the vehicle truly was and what the camera reported."""

    image_index: int
    seq: int | None
    t_s: float
    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float
    est_north_m: float
    est_east_m: float
    est_down_m: float
    result: int  # 1 taken, 0 failed
    confirmed: bool  # False: the confirmation was "lost" (fault injection)
    gimbal_pitch_rad: float | None = None  # true, positive up; None: no gimbal
    gimbal_yaw_rad: float | None = None  # true, relative to the vehicle's heading


PoseFn = Callable[[], tuple[tuple[float, float, float, float], tuple[float, float, float]]]
"""Returns ((true n, e, d, yaw), (estimated n, e, d))."""
GimbalFn = Callable[[], tuple[float, float] | None]
"""Returns the gimbal's true (pitch, relative yaw) in rad, or None without a gimbal."""


class Camera:
    """Single-shot capture with sequence de-duplication and optional failures."""

    def __init__(self, flavour: str, mav: M.MAVLink, now_s: Callable[[], float], home: Home,
                 pose: PoseFn, rng: np.random.Generator, fail_probability: float,
                 event: Callable[..., None], present: bool = True,
                 trigger: bool = False, gimbal: GimbalFn | None = None) -> None:
        self.flavour = flavour
        self.gimbal = gimbal
        self.present = present
        self.trigger = present and trigger and flavour == "px4"
        """PX4's camera_trigger module on the autopilot instead of a camera component."""
        self.mav = mav
        self.now_s = now_s
        self.home = home
        self.pose = pose
        self.rng = rng
        self.fail_probability = fail_probability
        self._event = event
        self.captures: list[Capture] = []
        self._by_seq: dict[int, Capture] = {}
        self.next_heartbeat_s = 0.0

    @property
    def component_id(self) -> int:
        """Who acks camera commands: the camera component (PX4) or the autopilot."""
        if self.flavour == "px4" and not self.trigger:
            return CAMERA_COMPID
        return M.MAV_COMP_ID_AUTOPILOT1

    @property
    def on_autopilot(self) -> bool:
        """The autopilot itself answers camera commands (ArduPilot, PX4's trigger)."""
        return self.flavour != "px4" or self.trigger

    def update(self, now_s: float) -> None:
        """PX4 flavour: the camera component's own 1 Hz heartbeat."""
        if (self.flavour == "px4" and self.present and not self.trigger
                and now_s >= self.next_heartbeat_s):
            self.mav.heartbeat_send(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                    M.MAV_STATE_ACTIVE)
            self.next_heartbeat_s = max(self.next_heartbeat_s + 1.0, now_s)

    def unanswered(self, command: int, target_component: int) -> bool:
        """A command the real PX4 never acks: anything for a camera component it does not
        have, and DO_DIGICAM_CONTROL when its camera trigger is off."""
        if self.flavour != "px4":
            return False
        if target_component == CAMERA_COMPID and (self.trigger or not self.present):
            return True
        return not self.present and command == M.MAV_CMD_DO_DIGICAM_CONTROL

    def handles(self, command: int) -> bool:
        """Commands this camera answers."""
        if self.flavour == "px4" and not self.present:
            return False
        if self.trigger:
            return command == M.MAV_CMD_DO_DIGICAM_CONTROL
        if self.flavour == "px4":
            return command in (M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE,
                               M.MAV_CMD_REQUEST_CAMERA_INFORMATION,
                               M.MAV_CMD_REQUEST_CAMERA_SETTINGS,
                               M.MAV_CMD_REQUEST_CAMERA_CAPTURE_STATUS)
        return command in (M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_IMAGE_STOP_CAPTURE,
                           M.MAV_CMD_DO_DIGICAM_CONTROL)

    def command(self, command: int, params: Sequence[float]) -> tuple[int, Callable[[], None]]:
        """(MAV_RESULT, what to send after the ack)."""
        nothing: Callable[[], None] = lambda: None  # noqa: E731
        if not self.present:  # ArduPilot with CAM1_TYPE 0: no backend to trigger
            failed = command == M.MAV_CMD_IMAGE_START_CAPTURE
            return (M.MAV_RESULT_FAILED if failed else M.MAV_RESULT_ACCEPTED), nothing
        if command == M.MAV_CMD_IMAGE_START_CAPTURE:
            camera_id = params[0] if math.isfinite(params[0]) else 0.0
            own_ids = (0, CAMERA_COMPID) if self.flavour == "px4" else (0, 1)
            if int(camera_id) not in own_ids:
                return M.MAV_RESULT_DENIED, nothing
            interval_s = params[1] if math.isfinite(params[1]) else 0.0
            total = params[2] if math.isfinite(params[2]) else 1.0
            if interval_s > 0 or total > 1:
                return M.MAV_RESULT_DENIED, nothing  # only single shots are simulated
            seq = int(params[3]) if math.isfinite(params[3]) and params[3] >= 1 else None
            return M.MAV_RESULT_ACCEPTED, lambda: self.shoot(seq)
        if command == M.MAV_CMD_DO_DIGICAM_CONTROL:
            if not (math.isfinite(params[4]) and params[4] != 0):
                return M.MAV_RESULT_ACCEPTED, nothing
            seq = int(params[6]) if math.isfinite(params[6]) and params[6] >= 1 else None
            return M.MAV_RESULT_ACCEPTED, lambda: self.shoot(seq)
        if command == M.MAV_CMD_IMAGE_STOP_CAPTURE:
            return M.MAV_RESULT_ACCEPTED, nothing
        if command == M.MAV_CMD_REQUEST_CAMERA_INFORMATION:
            return M.MAV_RESULT_ACCEPTED, self.camera_information
        if command == M.MAV_CMD_REQUEST_CAMERA_SETTINGS:
            return M.MAV_RESULT_ACCEPTED, self.camera_settings
        if command == M.MAV_CMD_REQUEST_CAMERA_CAPTURE_STATUS:
            return M.MAV_RESULT_ACCEPTED, self.capture_status
        return M.MAV_RESULT_UNSUPPORTED, nothing

    def request_message(self, msg_id: int, index: float) -> Callable[[], None] | None:
        """REQUEST_MESSAGE for camera messages; None if not ours.

        ArduPilot (4.7 SITL with CAM1_TYPE 1) answers CAMERA_CAPTURE_STATUS and resends
        its last CAMERA_FEEDBACK, not CAMERA_IMAGE_CAPTURED; PX4's camera trigger answers
        neither."""
        if not self.present or self.trigger:
            return None
        if self.flavour != "px4":
            if msg_id == M.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS:
                return self.capture_status
            taken = [c for c in self.captures if c.result == 1]
            if msg_id == M.MAVLINK_MSG_ID_CAMERA_FEEDBACK and taken:
                return lambda: self._confirm(taken[-1])
            return None
        if msg_id == M.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            return self.camera_information
        if msg_id == M.MAVLINK_MSG_ID_CAMERA_SETTINGS:
            return self.camera_settings
        if msg_id == M.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS:
            return self.capture_status
        if msg_id == M.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED:
            wanted = int(index) if math.isfinite(index) else -1
            taken = [c for c in self.captures if c.result == 1]
            # A negative index asks for the newest image; an index never taken gets nothing
            # (sending another image's confirmation would make a lost one look found).
            match = taken[-1:] if wanted < 0 else [c for c in taken if c.image_index == wanted]
            if not match:
                return lambda: None
            return lambda: self._confirm(match[0])
        return None

    def shoot(self, seq: int | None) -> None:
        """Take a photo now, unless this sequence number already took one."""
        if seq is not None and seq in self._by_seq:
            previous = self._by_seq[seq]
            self._event("capture_repeat", seq=seq, image_index=previous.image_index)
            self._confirm(previous)
            return
        (n, e, d, yaw), (en, ee, ed) = self.pose()
        fault = ""
        if self.fail_probability > 0 and self.rng.random() < self.fail_probability:
            fault = "failed" if self.rng.random() < 0.5 else "lost"
        taken = fault != "failed"
        index = sum(1 for c in self.captures if c.result == 1) if taken else -1
        if self.flavour != "px4" and taken:
            index += 1  # CAMERA_FEEDBACK.img_idx counts from 1
        g = self.gimbal() if self.gimbal is not None else None
        capture = Capture(index, seq, self.now_s(), n, e, d, yaw, en, ee, ed,
                          1 if taken else 0, fault == "",
                          None if g is None else round(g[0], 6),
                          None if g is None else round(g[1], 6))
        self.captures.append(capture)
        if taken and seq is not None:
            self._by_seq[seq] = capture
        self._event("capture", **asdict(capture))
        if fault == "lost":
            return
        if fault == "failed" and self.flavour != "px4":
            return  # ArduPilot sends feedback only for a trigger that happened
        self._confirm(capture)

    def _confirm(self, c: Capture) -> None:
        g = ned_to_global(self.home, c.est_north_m, c.est_east_m, c.est_down_m)
        if self.flavour == "px4":
            self.mav.camera_image_captured_send(
                int(c.t_s * 1000) & 0xFFFFFFFF, UTC_EPOCH_US + int(c.t_s * 1e6), 0, g.lat_e7,
                g.lon_e7, g.alt_msl_mm, g.rel_alt_mm, yaw_quaternion(c.yaw_rad), c.image_index,
                c.result, f"sim://image_{max(c.image_index, 0):05d}.jpg".encode())
        else:
            done = sum(1 for x in self.captures if x.result == 1)
            self.mav.camera_feedback_send(
                int(c.t_s * 1e6), 0, 0, c.image_index, g.lat_e7, g.lon_e7,
                g.alt_msl_mm / 1000.0, g.rel_alt_mm / 1000.0, 0.0, 0.0,
                math.degrees(c.yaw_rad) % 360.0, 0.0, M.CAMERA_FEEDBACK_PHOTO, done)

    def camera_information(self) -> None:
        """What MAVSDK and QGC ask a MAVLink camera first."""
        self.mav.camera_information_send(
            int(self.now_s() * 1000) & 0xFFFFFFFF, list(b"uav-capture".ljust(32, b"\0")),
            list(b"sim-camera".ljust(32, b"\0")), 1, 8.0, 13.2, 8.8, 5472, 3648, 0,
            M.CAMERA_CAP_FLAGS_CAPTURE_IMAGE, 0, b"")

    def camera_settings(self) -> None:
        """CAMERA_SETTINGS: always in image mode."""
        self.mav.camera_settings_send(int(self.now_s() * 1000) & 0xFFFFFFFF,
                                      M.CAMERA_MODE_IMAGE)

    def capture_status(self) -> None:
        """CAMERA_CAPTURE_STATUS with the number of photos taken."""
        count = sum(1 for c in self.captures if c.result == 1)
        self.mav.camera_capture_status_send(int(self.now_s() * 1000) & 0xFFFFFFFF, 0, 0, 0.0,
                                            0, 10000.0, count)
