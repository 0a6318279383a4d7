"""The gimbal as each autopilot exposes it on the wire (docs/simulator.md, "Gimbal").

PX4 (MNT_MODE_IN 4, MAVLink gimbal protocol v2): the gimbal manager runs in the autopilot
(compid 1). With ``--px4-gimbal mavlink`` (MNT_MODE_OUT 2, what a user of a MAVLink gimbal
sets) the device is its own component, MAV_COMP_ID_GIMBAL 154, with a MAV_TYPE_GIMBAL
heartbeat, reporting its measured attitude in GIMBAL_DEVICE_ATTITUDE_STATUS at
``report_hz``. With ``--px4-gimbal aux`` (MNT_MODE_OUT 0, servos on AUX outputs, the
configuration measured on the real SITL) the autopilot is the device too and reports the
servo command (1 Hz, flags 30), not where the gimbal is. DO_GIMBAL_MANAGER_PITCHYAW is
DENIED until the sender took primary control with DO_GIMBAL_MANAGER_CONFIGURE; angles are
not checked against limits. Without a gimbal module no gimbal command is acked at all.

ArduPilot (MNT1_TYPE 1, a servo mount, SERVO9_FUNCTION 7 tilt): the mount is inside the
autopilot; nothing is streamed until requested; commands are accepted from anyone and
clamped to MNT1_PITCH_MIN/MAX; the report is the servo command (open loop) and the tilt-only
mount has no yaw. It boots in RC targeting with centred sticks: pitch in the middle of its
range. Without a mount every gimbal command is FAILED.

Pitch is positive up in every message; commands carry degrees, messages radians.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from sim.gimbal import GimbalDevice, GimbalSpec, euler_quaternion, wrap_pi
from sim.wire import mavlink

M = mavlink
GIMBAL_COMPID = M.MAV_COMP_ID_GIMBAL  # 154
PITCHYAW = M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW  # 1000
CONFIGURE = M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE  # 1001
MOUNT_CONTROL = M.MAV_CMD_DO_MOUNT_CONTROL  # 205
MOUNT_CONFIGURE = M.MAV_CMD_DO_MOUNT_CONFIGURE  # 204
GIMBAL_COMMANDS = frozenset({PITCHYAW, CONFIGURE, MOUNT_CONTROL, MOUNT_CONFIGURE})
MSG_MANAGER_INFO = M.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION  # 280
MSG_MANAGER_STATUS = M.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS  # 281
MSG_DEVICE_INFO = M.MAVLINK_MSG_ID_GIMBAL_DEVICE_INFORMATION  # 283
MSG_ATTITUDE = M.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS  # 285
GIMBAL_MESSAGES = frozenset({MSG_MANAGER_INFO, MSG_MANAGER_STATUS, MSG_DEVICE_INFO,
                             MSG_ATTITUDE, M.MAVLINK_MSG_ID_MOUNT_STATUS,
                             M.MAVLINK_MSG_ID_MOUNT_ORIENTATION})
YAW_LOCK = M.GIMBAL_MANAGER_FLAGS_YAW_LOCK  # 16, same bit in the device flags
NEUTRAL = M.GIMBAL_MANAGER_FLAGS_NEUTRAL
RETRACT = M.GIMBAL_MANAGER_FLAGS_RETRACT
ROLL_PITCH_LOCK = M.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | M.GIMBAL_DEVICE_FLAGS_PITCH_LOCK  # 12
PX4_AUX_FLAGS = ROLL_PITCH_LOCK | NEUTRAL | YAW_LOCK  # 30, always (output_rc.cpp)
PX4_MANAGER_CAPS = 132530  # HAS_NEUTRAL, ROLL_LOCK, PITCH axis/lock, YAW axis/lock, POINT_GLOBAL
ARDUPILOT_MANAGER_CAPS = 205027  # as the real SITL with MNT1_TYPE 1
DEVICE_CAPS = (M.GIMBAL_DEVICE_CAP_FLAGS_HAS_NEUTRAL | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_ROLL_LOCK
               | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_AXIS
               | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_PITCH_LOCK
               | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_AXIS | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_FOLLOW
               | M.GIMBAL_DEVICE_CAP_FLAGS_HAS_YAW_LOCK)
AP_ROLL_LIMIT_RAD = math.radians(30.0)  # MNT1_ROLL_MIN/MAX defaults
MOUNT_MODE_RETRACT, MOUNT_MODE_NEUTRAL, MOUNT_MODE_MAVLINK, MOUNT_MODE_RC = 0, 1, 2, 3
NAN = float("nan")

Sender = Callable[[], None]


def _finite(x: float) -> bool:
    return math.isfinite(x)


def _nothing() -> None:
    """The real autopilot accepts the request and sends nothing (no gimbal)."""


class GimbalManager:
    """Gimbal commands, messages and the device component of one flavour."""

    def __init__(self, flavour: str, spec: GimbalSpec, rng: np.random.Generator,
                 mav_ap: M.MAVLink, mav_device: M.MAVLink | None, now_s: Callable[[], float],
                 vehicle_yaw_rad: Callable[[], float], event: Callable[..., None]) -> None:
        self.flavour = flavour
        self.spec = spec
        self.mav_ap = mav_ap
        self.mav_dev = mav_device
        self.now_s = now_s
        self.vehicle_yaw_rad = vehicle_yaw_rad
        self._event = event
        self.present = spec.present
        start = 0.0 if flavour == "px4" else self._rc_centre_rad()
        self.device = GimbalDevice(spec, rng, start, has_yaw=flavour == "px4")
        self.primary = (0, 0)
        self._report: tuple[float, float] | None = (start, 0.0)
        """Servo-type report (PX4 aux, ArduPilot): the last commanded angles; None: report
        the device's true attitude (ArduPilot rate mode integrates the target)."""
        self._report_lock = False
        self.next_heartbeat_s = 0.0
        self._measured_s: float | None = None  # sim time of the device's last step
        self._next_report_s = 0.0

    # ----- configuration ------------------------------------------------------------------
    @property
    def device_component(self) -> bool:
        """A separate gimbal device component (PX4 with MNT_MODE_OUT 2)."""
        return (self.present and self.flavour == "px4" and self.spec.px4_output == "mavlink"
                and self.mav_dev is not None)

    @property
    def device_id(self) -> int:
        """gimbal_device_id the manager names: the device's compid, or 1 (autopilot is
        the device)."""
        return GIMBAL_COMPID if self.device_component else 1

    def _rc_centre_rad(self) -> float:
        return (self.spec.pitch_min_rad + self.spec.pitch_max_rad) / 2.0

    def params(self) -> list[tuple[str, float, bool]]:
        """(name, value, is_int) rows the flavour's parameter list shows for its gimbal."""
        s = self.spec
        if self.flavour == "px4":
            return [("MNT_MODE_IN", 4 if self.present else -1, True),
                    ("MNT_MODE_OUT", 2 if s.px4_output == "mavlink" else 0, True),
                    ("MNT_MAV_COMPID", GIMBAL_COMPID, True)]
        return [("MNT1_TYPE", 1 if self.present else 0, True),
                ("MNT1_PITCH_MIN", round(math.degrees(s.pitch_min_rad), 3), False),
                ("MNT1_PITCH_MAX", round(math.degrees(s.pitch_max_rad), 3), False),
                ("SERVO9_FUNCTION", 7 if self.present else 0, True)]

    # ----- routing ------------------------------------------------------------------------
    def route(self, command: int, target_component: int) -> str | None:
        """Who answers a command addressed to `target_component`: "device" (the PX4 gimbal
        component), "autopilot", "failed" (acked FAILED), "silent" (never acked) or None
        (not a gimbal matter)."""
        if target_component == GIMBAL_COMPID:
            if self.device_component:
                return "device"
            if command not in GIMBAL_COMMANDS:
                return None
            if self.flavour == "px4":
                return "failed" if self.present else None  # acked FAILED by compid 1 (SITL)
            return "autopilot"  # ArduPilot ran it for compid 154 on the real SITL
        if command in GIMBAL_COMMANDS and target_component in (0, 1):
            if self.flavour == "px4" and not self.present:
                return "silent"  # commander leaves these to the gimbal module
            return "autopilot"
        return None

    def device_command(self, command: int, params: Sequence[float]) -> tuple[int, Sender | None]:
        """Commands addressed to the PX4 gimbal device (compid 154)."""
        if command == M.MAV_CMD_REQUEST_MESSAGE and _finite(params[0]):
            if int(params[0]) == MSG_DEVICE_INFO:
                return M.MAV_RESULT_ACCEPTED, self.device_information
            if int(params[0]) == MSG_ATTITUDE:
                return M.MAV_RESULT_ACCEPTED, self.device_attitude_status
        return M.MAV_RESULT_UNSUPPORTED, None

    def command(self, command: int, params: Sequence[float], src: tuple[int, int]) -> int:
        """A gimbal command for the autopilot: its MAV_RESULT."""
        if not self.present:
            return M.MAV_RESULT_FAILED  # ArduPilot without a mount (PX4's is never acked)
        if self.flavour == "px4":
            if command == PITCHYAW and src != self.primary:
                self._event("gimbal_denied", src=f"{src[0]}/{src[1]}",
                            primary=f"{self.primary[0]}/{self.primary[1]}")
                return M.MAV_RESULT_DENIED
            result = self._px4(command, params, src)
        else:
            result = self._ardupilot(command, params, src)
        if result == M.MAV_RESULT_ACCEPTED:
            d = self.device
            self._event("gimbal_command", command=command,
                        target_pitch_rad=round(d.target_pitch_rad, 5),
                        target_yaw_rad=round(d.target_yaw_rad, 5),
                        stalls=d.stall_pitch_rad is not None)
        return result

    def mission_command(self, command: int, params: Sequence[float]) -> int:
        """A gimbal item run by the mission engine: the autopilot itself is the sender.
        PX4's navigator takes gimbal control before a DO_MOUNT_CONTROL item
        (mission_block.cpp); a DO_GIMBAL_MANAGER_PITCHYAW item needs a CONFIGURE item."""
        me = (1, 1)
        if self.flavour == "px4" and command == MOUNT_CONTROL and self.present:
            self.primary = me
        return self.command(command, params, me)

    def landing(self) -> None:
        """PX4's navigator on a landing (Land::on_activation, a mission's land item): take
        control, set the gimbal neutral, release control. So a client that had control
        has lost it and must configure again."""
        if self.flavour != "px4" or not self.present:
            return
        me = (1, 1)
        self.primary = me
        self.command(PITCHYAW, (0, 0, NAN, NAN, NEUTRAL, 0, 0), me)
        self._configure((-3, -3, -1, -1), me)
        self._event("gimbal_neutral_on_landing")

    def _configure(self, params: Sequence[float], src: tuple[int, int]) -> None:
        new = list(self.primary)
        for i, (p, mine) in enumerate(zip(params[:2], src, strict=True)):
            if not _finite(p):
                continue
            v = int(round(p))
            if 0 <= v <= 255:
                new[i] = v
            elif v == -2:
                new[i] = 1  # "set itself": the autopilot, sysid 1 / compid 1
            elif v == -3 and self.primary[i] == mine:
                new[i] = 0  # release control if in control
        self.primary = (new[0], new[1])

    def _point_deg(self, pitch_deg: float, yaw_deg: float, yaw_lock: bool) -> None:
        pitch, yaw = math.radians(pitch_deg), math.radians(yaw_deg)
        self.device.point(pitch, yaw, yaw_lock, self.vehicle_yaw_rad())
        if self.flavour == "px4":
            self._report = (pitch, yaw)  # AUX: the raw command, neither clamped nor wrapped
        else:
            self._report = (self.spec.clamp_pitch(pitch), 0.0)  # tilt-only servo
        self._report_lock = yaw_lock

    def _px4(self, command: int, p: Sequence[float], src: tuple[int, int]) -> int:
        if command == CONFIGURE:
            self._configure(p, src)
        elif command == PITCHYAW:
            flags = int(p[4]) if _finite(p[4]) else 0
            if flags & RETRACT:
                # acked and ignored, as PX4 1.15 does ("not implemented in ControlData",
                # input_mavlink.cpp): the gimbal stays where it points
                return M.MAV_RESULT_ACCEPTED
            if flags & NEUTRAL:
                self._point_deg(0.0, 0.0, False)
            else:  # NaN angles count as 0; rates are overwritten by the angle each update
                self._point_deg(p[0] if _finite(p[0]) else 0.0, p[1] if _finite(p[1]) else 0.0,
                                bool(flags & YAW_LOCK))
        elif command == MOUNT_CONTROL:
            mode = int(p[6]) if _finite(p[6]) else -1
            if mode in (MOUNT_MODE_RETRACT, MOUNT_MODE_NEUTRAL):
                self._point_deg(0.0, 0.0, False)
            elif mode == MOUNT_MODE_MAVLINK:
                yaw = p[2] if _finite(p[2]) else 0.0
                self._point_deg(p[0] if _finite(p[0]) else 0.0, yaw - 360.0 if yaw > 180 else yaw,
                                False)
        return M.MAV_RESULT_ACCEPTED  # DO_MOUNT_CONFIGURE: frames only, ACCEPTED

    def _ardupilot(self, command: int, p: Sequence[float], src: tuple[int, int]) -> int:
        if command in (PITCHYAW, CONFIGURE) and not (_finite(p[6]) and int(p[6]) in (0, 1)):
            return M.MAV_RESULT_FAILED  # no such gimbal device id
        if command == CONFIGURE:
            self._configure(p, src)
            return M.MAV_RESULT_ACCEPTED
        if command == PITCHYAW:
            flags = int(p[4]) if _finite(p[4]) else 0
            if flags & (RETRACT | NEUTRAL):
                self._point_deg(0.0, 0.0, False)
            elif _finite(p[0]) and _finite(p[1]):
                self._point_deg(p[0], p[1], bool(flags & YAW_LOCK))
            elif _finite(p[2]) and _finite(p[3]):
                self.device.rate(math.radians(p[2]), math.radians(p[3]))
                self._report = None
            elif not any(_finite(x) for x in p[:4]):
                self._report_lock = bool(flags & YAW_LOCK)
            else:
                return M.MAV_RESULT_FAILED
            return M.MAV_RESULT_ACCEPTED
        mode = int(p[6] if command == MOUNT_CONTROL else p[0]) if _finite(
            p[6] if command == MOUNT_CONTROL else p[0]) else -1
        if mode in (MOUNT_MODE_RETRACT, MOUNT_MODE_NEUTRAL):
            self._point_deg(0.0, 0.0, False)
        elif mode == MOUNT_MODE_RC:
            self._point_deg(math.degrees(self._rc_centre_rad()), 0.0, False)
        elif mode == MOUNT_MODE_MAVLINK and command == MOUNT_CONTROL:
            self._point_deg(p[0] if _finite(p[0]) else 0.0, p[2] if _finite(p[2]) else 0.0,
                            False)
        return M.MAV_RESULT_ACCEPTED

    def set_pitchyaw_message(self, msg: M.MAVLink_message) -> None:
        """GIMBAL_MANAGER_SET_PITCHYAW (radians): ArduPilot obeys it, PX4 1.15 ignores it."""
        if self.flavour != "ardupilot" or not self.present or msg.gimbal_device_id not in (0, 1):
            return
        if msg.flags & (RETRACT | NEUTRAL):
            self._point_deg(0.0, 0.0, False)
        elif _finite(msg.pitch) and _finite(msg.yaw) and not (
                _finite(msg.pitch_rate) and _finite(msg.yaw_rate)):
            self._point_deg(math.degrees(msg.pitch), math.degrees(msg.yaw),
                            bool(msg.flags & YAW_LOCK))
        elif _finite(msg.pitch_rate) and _finite(msg.yaw_rate):
            self.device.rate(msg.pitch_rate, msg.yaw_rate)
            self._report = None
        self._event("gimbal_set_pitchyaw", pitch_rad=msg.pitch, yaw_rad=msg.yaw)

    # ----- messages from the autopilot ------------------------------------------------------
    def request_message(self, msg_id: int) -> tuple[int, Sender | None] | None:
        """REQUEST_MESSAGE to the autopilot for a gimbal message; None: not a gimbal one."""
        if msg_id not in GIMBAL_MESSAGES:
            return None
        if self.flavour == "px4":
            own = {MSG_MANAGER_INFO: self.manager_information,
                   MSG_MANAGER_STATUS: self.manager_status}
            if not self.device_component:
                own[MSG_ATTITUDE] = self.attitude_status
            sender = own.get(msg_id) if self.present else None
            return (M.MAV_RESULT_DENIED, None) if sender is None else (
                M.MAV_RESULT_ACCEPTED, sender)
        if msg_id in (MSG_MANAGER_INFO, MSG_MANAGER_STATUS, MSG_ATTITUDE):
            return M.MAV_RESULT_ACCEPTED, self.emitters()[msg_id]
        return M.MAV_RESULT_FAILED, None

    def emitters(self) -> dict[int, Sender]:
        """Gimbal messages SET_MESSAGE_INTERVAL can stream from the autopilot (a message the
        real one accepts an interval for but never sends is a sender that sends nothing)."""
        if self.flavour == "px4":
            out: dict[int, Sender] = {MSG_ATTITUDE: _nothing}
            if self.present:
                out[MSG_MANAGER_STATUS] = self.manager_status
                if not self.device_component:
                    out[MSG_ATTITUDE] = self.attitude_status
            return out
        if not self.present:
            return {MSG_MANAGER_INFO: _nothing, MSG_MANAGER_STATUS: _nothing,
                    MSG_ATTITUDE: _nothing}
        return {MSG_MANAGER_INFO: self.manager_information,
                MSG_MANAGER_STATUS: self.manager_status, MSG_ATTITUDE: self.attitude_status}

    def default_hz(self) -> dict[int, float]:
        """What the flavour streams unasked (PX4 only; ArduPilot waits to be asked)."""
        if self.flavour != "px4" or not self.present:
            return {}
        out = {MSG_MANAGER_STATUS: 0.5}
        if not self.device_component:
            out[MSG_ATTITUDE] = 1.0
        return out

    def _ms(self) -> int:
        return int(self.now_s() * 1000) & 0xFFFFFFFF

    def manager_information(self) -> None:
        """GIMBAL_MANAGER_INFORMATION: PX4 reports +-90 deg pitch whatever the device says
        (seen on the real SITL, also with a device of -90..+30) and its boot-time copy."""
        if self.flavour == "px4":
            self.mav_ap.gimbal_manager_information_send(
                0, PX4_MANAGER_CAPS, self.device_id, 0.0, 0.0, -math.pi / 2, math.pi / 2,
                -math.pi, math.pi)
        else:
            self.mav_ap.gimbal_manager_information_send(
                self._ms(), ARDUPILOT_MANAGER_CAPS, 1, -AP_ROLL_LIMIT_RAD, AP_ROLL_LIMIT_RAD,
                self.spec.pitch_min_rad, self.spec.pitch_max_rad, -math.pi, math.pi)

    def _device_flags(self) -> int:
        lock = self.device.yaw_lock
        return ROLL_PITCH_LOCK | (YAW_LOCK if lock else M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)

    def manager_status(self) -> None:
        """GIMBAL_MANAGER_STATUS: flags, the device it manages, who is in control."""
        if self.flavour == "px4":
            flags = self._device_flags() if self.device_component else PX4_AUX_FLAGS
        else:
            flags = ROLL_PITCH_LOCK | (YAW_LOCK if self._report_lock else 0)
        self.mav_ap.gimbal_manager_status_send(self._ms(), flags, self.device_id,
                                               self.primary[0], self.primary[1], 0, 0)

    def _servo_angles(self) -> tuple[float, float]:
        if self._report is None:
            return self.device.pitch_rad, self.device.yaw_rad
        return self._report

    def attitude_status(self) -> None:
        """GIMBAL_DEVICE_ATTITUDE_STATUS from the autopilot (PX4 aux, ArduPilot): the servo
        command, not a measurement."""
        pitch, yaw = self._servo_angles()
        q = euler_quaternion(pitch, yaw)
        if self.flavour == "px4":
            self.mav_ap.gimbal_device_attitude_status_send(0, 0, self._ms(), PX4_AUX_FLAGS, q,
                                                           0.0, 0.0, 0.0, 0, 0.0, 0.0, 0)
        else:
            flags = (ROLL_PITCH_LOCK | M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
                     | (YAW_LOCK if self._report_lock else 0))
            self.mav_ap.gimbal_device_attitude_status_send(0, 0, self._ms(), flags, q, NAN, NAN,
                                                           NAN, 0, NAN, NAN, 1)

    # ----- the PX4 gimbal device component --------------------------------------------------
    def device_attitude_status(self) -> None:
        """The MAVLink gimbal device's measured attitude (gimbal_device_id 0: it is the
        device itself); yaw relative to the vehicle unless locked to north."""
        if self.mav_dev is None:
            return
        d = self.device
        heading = self.vehicle_yaw_rad()
        yaw = wrap_pi(d.yaw_rad + heading) if d.yaw_lock else d.yaw_rad
        # stamped with the step the attitude belongs to, not the clock read later: a loaded
        # host between the two made a reported rate 25 % off (test_sim_gimbal, one CI run)
        measured_s = self.now_s() if self._measured_s is None else self._measured_s
        measured_ms = int(measured_s * 1000) & 0xFFFFFFFF
        self.mav_dev.gimbal_device_attitude_status_send(
            0, 0, measured_ms, self._device_flags(), euler_quaternion(d.pitch_rad, yaw), 0.0,
            d.pitch_rate_rad_s, d.yaw_rate_rad_s, 0, heading, NAN, 0)

    def device_information(self) -> None:
        """GIMBAL_DEVICE_INFORMATION of the device component (its real limits)."""
        if self.mav_dev is None:
            return
        s = self.spec
        self.mav_dev.gimbal_device_information_send(
            self._ms(), b"uav-capture", b"sim-gimbal", b"", 1, 1, 0, DEVICE_CAPS, 0, 0.0, 0.0,
            s.pitch_min_rad, s.pitch_max_rad, -math.pi, math.pi, 0, 0)

    def update(self, now_s: float, dt_s: float) -> None:
        """Move the gimbal; the device component's heartbeat (1 Hz) and reports."""
        self.device.step(dt_s, self.vehicle_yaw_rad())
        self._measured_s = now_s  # the device stamps its report with its measurement's time
        if not self.device_component or self.mav_dev is None:
            return
        if now_s >= self.next_heartbeat_s:
            self.mav_dev.heartbeat_send(M.MAV_TYPE_GIMBAL, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                        M.MAV_STATE_ACTIVE)
            self.next_heartbeat_s = max(self.next_heartbeat_s + 1.0, now_s)
        if self.spec.report_hz > 0 and now_s >= self._next_report_s:
            self.device_attitude_status()
            self._next_report_s = max(self._next_report_s + 1.0 / self.spec.report_hz, now_s)

    def next_due_s(self) -> float:
        """When the device component sends next (inf without one)."""
        if not self.device_component:
            return math.inf
        return min(self.next_heartbeat_s, self._next_report_s)

    def truth(self) -> tuple[float, float] | None:
        """(pitch, yaw relative to the vehicle) the gimbal really has, rad; None if absent."""
        if not self.present:
            return None
        return self.device.pitch_rad, self.device.yaw_rad
