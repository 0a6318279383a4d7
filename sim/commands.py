"""COMMAND_LONG / COMMAND_INT: routing to a component, acks, de-duplication, NaN policy.

Every command addressed to us gets exactly one COMMAND_ACK per received copy, at once, from
the component that handled it. Clients resend when an ack is lost (MAVSDK with confirmation
0 every time, notes section 4), so a repeat of an accepted command with the same parameters
from the same sender within DEDUP_WINDOW_S is re-acked with the first result and not run
again. Refused commands changed nothing and are evaluated again when repeated. A
REQUEST_MESSAGE is answered every time (it changes nothing; a client asking again for a
camera's count wants the count now, as the real autopilots answer it).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from sim.autopilot import Autopilot
from sim.camera import Camera
from sim.gimbal_manager import GimbalManager
from sim.streams import StreamScheduler
from sim.wire import CAMERA_COMPID, SYSTEM_ID, mavlink

M = mavlink
DEDUP_WINDOW_S = 2.0
"""Simulated seconds; MAVSDK gives up after 4 sends 0.5 s apart (1.5 s)."""

ARDUPILOT_NAN_ALLOWED: dict[int, frozenset[int]] = {
    M.MAV_CMD_NAV_TAKEOFF: frozenset({4}),
    M.MAV_CMD_NAV_LAND: frozenset({4}),
    M.MAV_CMD_REQUEST_MESSAGE: frozenset(range(1, 8)),
    M.MAV_CMD_IMAGE_START_CAPTURE: frozenset({5, 6, 7}),
    M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: frozenset({1, 2, 3, 4}),  # angles or rates (SITL)
}
"""1-based params where the ArduPilot flavour accepts NaN; anywhere else it is refused."""


class VehicleAbort(Exception):
    """The simulated autopilot dies (ArduPilot SITL's floating-point trap, on request)."""


@dataclass(frozen=True, slots=True)
class CommandIn:
    """One received command, whichever message carried it."""

    src_system: int
    src_component: int
    target_component: int
    command: int
    params: tuple[float, float, float, float, float, float, float]
    is_int: bool


@dataclass(frozen=True, slots=True)
class RejectFaults:
    """Fault injection: refuse a share of commands (issue 6)."""

    probability: float = 0.0


def command_from_message(msg: M.MAVLink_message) -> CommandIn | None:
    """CommandIn from COMMAND_LONG or COMMAND_INT, None for anything else."""
    if msg.get_type() == "COMMAND_LONG":
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7)
        is_int = False
    elif msg.get_type() == "COMMAND_INT":
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                  msg.z)
        is_int = True
    else:
        return None
    return CommandIn(msg.get_srcSystem(), msg.get_srcComponent(), msg.target_component,
                     msg.command, tuple(float(p) for p in params), is_int)


def _params_key(params: Sequence[float]) -> bytes:
    return struct.pack("<7f", *params)  # NaN-safe equality


class CommandHandler:
    """Routes commands to the autopilot, the streams or the camera and acks them."""

    def __init__(self, autopilot: Autopilot, camera: Camera, streams: StreamScheduler,
                 emitters: dict[int, Callable[[], None]], mav_autopilot: M.MAVLink,
                 mav_camera: M.MAVLink | None, rng: np.random.Generator,
                 rejects: RejectFaults, nan_policy: str, event: Callable[..., None],
                 gimbal: GimbalManager | None = None,
                 mav_gimbal: M.MAVLink | None = None) -> None:
        self.ap = autopilot
        self.camera = camera
        self.gimbal = gimbal
        self.mav_gimbal = mav_gimbal
        self.streams = streams
        self.emitters = emitters
        self.mav_ap = mav_autopilot
        self.mav_cam = mav_camera
        self.rng = rng
        self.rejects = rejects
        self.nan_policy = nan_policy
        self._event = event
        self._recent: dict[tuple[int, int, int, int], tuple[bytes, float, int]] = {}
        self.mission = None  # sim.mission.MissionServer, set by the vehicle
        self.executed = 0
        self.duplicates = 0

    def handle(self, cmd: CommandIn, now_s: float) -> None:
        """Ack (and usually execute) one received command."""
        gimbal = (self.gimbal.route(cmd.command, cmd.target_component)
                  if self.gimbal is not None else None)
        if cmd.target_component not in (0, 1) and gimbal is None and not (
                cmd.target_component == CAMERA_COMPID and self.ap.flavour == "px4"):
            return  # not one of our components
        if gimbal == "silent" or self.camera.unanswered(cmd.command, cmd.target_component):
            self._event("command_unanswered", command=cmd.command,
                        target_component=cmd.target_component)
            return
        to_camera = (self.ap.flavour == "px4" and self.camera.handles(cmd.command)
                     and cmd.target_component in (0, CAMERA_COMPID) and gimbal is None)
        to_camera = to_camera or cmd.target_component == CAMERA_COMPID
        mav = self.mav_cam if to_camera and self.mav_cam is not None else self.mav_ap
        if gimbal == "device" and self.mav_gimbal is not None:
            mav = self.mav_gimbal
        key = (cmd.src_system, cmd.src_component, cmd.target_component, cmd.command)
        pkey = _params_key(cmd.params)
        seen = self._recent.get(key)
        if (seen is not None and seen[0] == pkey and now_s - seen[1] <= DEDUP_WINDOW_S
                and cmd.command != M.MAV_CMD_REQUEST_MESSAGE):
            self.duplicates += 1
            self._event("command_duplicate", command=cmd.command, result=seen[2])
            self._ack(mav, cmd, seen[2])
            return
        if self.rejects.probability > 0 and self.rng.random() < self.rejects.probability:
            result = (M.MAV_RESULT_TEMPORARILY_REJECTED if self.rng.random() < 0.5
                      else M.MAV_RESULT_DENIED)
            self._event("command_rejected_fault", command=cmd.command, result=result)
            self._ack(mav, cmd, result)
            return
        after: Callable[[], None] | None = None
        bad = self._nan_violation(cmd)
        if bad:
            text = f"NaN in param{bad} of command {cmd.command}: rejected"
            self.ap.say(M.MAV_SEVERITY_CRITICAL, text)
            if self.nan_policy == "abort":
                raise VehicleAbort(f"Floating point exception ({text})")
            result = M.MAV_RESULT_DENIED
        elif to_camera:
            result, after = self.camera_command(cmd)
        elif gimbal == "failed":
            result = M.MAV_RESULT_FAILED
        elif gimbal == "device" and self.gimbal is not None:
            result, after = self.gimbal.device_command(cmd.command, cmd.params)
        elif gimbal == "autopilot" and self.gimbal is not None:
            result = self.gimbal.command(cmd.command, cmd.params,
                                         (cmd.src_system, cmd.src_component))
        else:
            result, after = self.autopilot_command(cmd, now_s)
        self.executed += 1
        if result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS):
            # Only what ran is remembered: a refused command did nothing, so its retry is
            # evaluated afresh (OFFBOARD retried once the setpoints flow must succeed).
            self._recent[key] = (pkey, now_s, result)
        self._event("command", command=cmd.command, result=result,
                    src=f"{cmd.src_system}/{cmd.src_component}",
                    target_component=cmd.target_component, params=list(cmd.params))
        self._ack(mav, cmd, result)
        if after is not None:
            after()

    def _nan_violation(self, cmd: CommandIn) -> int:
        if self.ap.flavour != "ardupilot" or cmd.is_int:
            return 0
        allowed = ARDUPILOT_NAN_ALLOWED.get(cmd.command, frozenset())
        for i, p in enumerate(cmd.params, start=1):
            if not math.isfinite(p) and i not in allowed:
                return i
        return 0

    def _ack(self, mav: M.MAVLink, cmd: CommandIn, result: int) -> None:
        mav.command_ack_send(cmd.command, result, 0, 0, cmd.src_system, cmd.src_component)

    def camera_command(self, cmd: CommandIn) -> tuple[int, Callable[[], None] | None]:
        """Commands for the PX4-flavour camera component."""
        if cmd.command == M.MAV_CMD_REQUEST_MESSAGE:
            sender = self.camera.request_message(int(cmd.params[0]), cmd.params[1])
            if sender is None:
                return M.MAV_RESULT_UNSUPPORTED, None
            return M.MAV_RESULT_ACCEPTED, sender
        if self.camera.handles(cmd.command):
            return self.camera.command(cmd.command, cmd.params)
        return M.MAV_RESULT_UNSUPPORTED, None

    def autopilot_command(self, cmd: CommandIn, now_s: float
                          ) -> tuple[int, Callable[[], None] | None]:
        """Commands for compid 1."""
        c, p = cmd.command, cmd.params
        ap = self.ap
        if self.mission is not None and c in self.mission.commands:
            return self.mission.command(c, p), None
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return ap.arm_disarm(p), None
        if c == M.MAV_CMD_DO_SET_MODE:
            return ap.do_set_mode(p), None
        if c == M.MAV_CMD_NAV_TAKEOFF:
            return ap.nav_takeoff(p), None
        if c == M.MAV_CMD_NAV_LAND:
            return ap.nav_land(p), None
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.nav_rtl(p), None
        if c == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])):
                return M.MAV_RESULT_DENIED, None
            ok = self.streams.set_message_interval(int(p[0]), p[1], now_s)
            # PX4 answers a message it has no stream for with FAILED (PX4_ERROR in
            # MavlinkReceiver::set_message_interval; seen for MOUNT_STATUS), ArduPilot DENIED.
            refused = M.MAV_RESULT_FAILED if ap.flavour == "px4" else M.MAV_RESULT_DENIED
            return (M.MAV_RESULT_ACCEPTED if ok else refused), None
        if c == M.MAV_CMD_REQUEST_MESSAGE:
            if not math.isfinite(p[0]):
                return M.MAV_RESULT_DENIED, None
            msg_id = int(p[0])
            answer = self.gimbal.request_message(msg_id) if self.gimbal is not None else None
            if answer is not None:
                return answer
            sender = self.emitters.get(msg_id)
            if sender is None:
                sender = self.camera.request_message(msg_id, p[1])
            if sender is None:
                return M.MAV_RESULT_UNSUPPORTED, None
            return M.MAV_RESULT_ACCEPTED, sender
        if c == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return M.MAV_RESULT_ACCEPTED, self.emitters[M.MAVLINK_MSG_ID_AUTOPILOT_VERSION]
        if c == M.MAV_CMD_GET_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, self.emitters[M.MAVLINK_MSG_ID_HOME_POSITION]
        if self.camera.on_autopilot and self.camera.handles(c):
            return self.camera.command(c, p)
        return M.MAV_RESULT_UNSUPPORTED, None


def is_for_us(target_system: int) -> bool:
    """Broadcast or addressed to our system id."""
    return target_system in (0, SYSTEM_ID)
