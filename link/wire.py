"""The MAVLink wire: the one module in link/ that imports pymavlink.

It opens a connection string exactly as pymavlink and MAVProxy write it (``udpin:``,
``udpout:``, ``tcp:``, ``tcpin:``, or a serial device with its baud rate as
``/dev/ttyUSB0,57600``), pins MAVLink 2 and the ``ardupilotmega`` dialect, writes a
``.tlog`` of every message in and out (8-byte big-endian microsecond timestamp, then
the frame: the format MAVExplorer and QGroundControl open), shrugs off bytes that do
not parse, and once bound to a vehicle drops everything from another system or from a
component that is not the autopilot or a camera.

Nothing protocol-shaped leaves this module: the rest of link/ gets the small frozen
values below (``Heartbeat``, ``LocalPosition``, ``CommandAck``...) and names commands,
results and streams by this module's own enums.
"""

from __future__ import annotations

import enum
import hashlib
import math
import operator
import os
import select
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

os.environ["MAVLINK20"] = "1"
os.environ["MAVLINK_DIALECT"] = "ardupilotmega"

from pymavlink import mavutil  # noqa: E402  (must follow the environment above)

mavutil.set_dialect("ardupilotmega")
_mav = mavutil.mavlink

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER, what QGC and MAVSDK use as a GCS
AUTOPILOT_COMPONENT_ID = 1
CAMERA_COMPONENT_IDS = frozenset(range(100, 106))  # MAV_COMP_ID_CAMERA .. CAMERA6
GIMBAL_COMPONENT_IDS = frozenset({_mav.MAV_COMP_ID_GIMBAL, *range(_mav.MAV_COMP_ID_GIMBAL2,
                                                                   _mav.MAV_COMP_ID_GIMBAL6 + 1)})
_READ_POLL_S = 0.05  # the reader thread wakes this often to notice close() (not UDP)
_TLOG_FLUSH_S = 0.5
UDP_RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
"""Asked-for receive buffer of a UDP link (the kernel caps it at net.core.rmem_max). The
default 208 KiB holds about a hundred small datagrams on loopback; a client starved
for 0.1 s at 20x lost acks and confirmations there (732 datagrams dropped at receive
buffers in one dry run beside 10 busy loops), as if the link itself were lossy."""
_TLOG_STAMP = struct.Struct(">Q")  # a tlog record: microseconds, big-endian, then the frame


class Autopilot(enum.Enum):
    """Which flight stack a heartbeat says it is."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"
    OTHER = "other"


class Command(enum.IntEnum):
    """The commands the client sends (values are the MAVLink command ids)."""

    ARM_DISARM = _mav.MAV_CMD_COMPONENT_ARM_DISARM
    DO_SET_MODE = _mav.MAV_CMD_DO_SET_MODE
    NAV_TAKEOFF = _mav.MAV_CMD_NAV_TAKEOFF
    NAV_LAND = _mav.MAV_CMD_NAV_LAND
    SET_MESSAGE_INTERVAL = _mav.MAV_CMD_SET_MESSAGE_INTERVAL
    REQUEST_MESSAGE = _mav.MAV_CMD_REQUEST_MESSAGE
    IMAGE_START_CAPTURE = _mav.MAV_CMD_IMAGE_START_CAPTURE
    DO_DIGICAM_CONTROL = _mav.MAV_CMD_DO_DIGICAM_CONTROL
    MISSION_START = _mav.MAV_CMD_MISSION_START
    DO_MOUNT_CONTROL = _mav.MAV_CMD_DO_MOUNT_CONTROL
    DO_GIMBAL_MANAGER_PITCHYAW = _mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
    DO_GIMBAL_MANAGER_CONFIGURE = _mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE


class Result(enum.Enum):
    """COMMAND_ACK results, by name."""

    ACCEPTED = _mav.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = _mav.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = _mav.MAV_RESULT_DENIED
    UNSUPPORTED = _mav.MAV_RESULT_UNSUPPORTED
    FAILED = _mav.MAV_RESULT_FAILED
    IN_PROGRESS = _mav.MAV_RESULT_IN_PROGRESS
    CANCELLED = 6  # common.xml; absent from pymavlink 2.4.50's generated dialect
    OTHER = -1

    @classmethod
    def of(cls, value: int) -> Result:
        """The result named by ``value`` (OTHER for one we do not know)."""
        try:
            return cls(value)
        except ValueError:
            return cls.OTHER


class MissionResult(enum.Enum):
    """MISSION_ACK results (MAV_MISSION_RESULT), by name."""

    ACCEPTED = _mav.MAV_MISSION_ACCEPTED
    ERROR = _mav.MAV_MISSION_ERROR
    UNSUPPORTED_FRAME = _mav.MAV_MISSION_UNSUPPORTED_FRAME
    UNSUPPORTED = _mav.MAV_MISSION_UNSUPPORTED
    NO_SPACE = _mav.MAV_MISSION_NO_SPACE
    INVALID = _mav.MAV_MISSION_INVALID
    INVALID_PARAM1 = _mav.MAV_MISSION_INVALID_PARAM1
    INVALID_PARAM2 = _mav.MAV_MISSION_INVALID_PARAM2
    INVALID_PARAM3 = _mav.MAV_MISSION_INVALID_PARAM3
    INVALID_PARAM4 = _mav.MAV_MISSION_INVALID_PARAM4
    INVALID_PARAM5_X = _mav.MAV_MISSION_INVALID_PARAM5_X
    INVALID_PARAM6_Y = _mav.MAV_MISSION_INVALID_PARAM6_Y
    INVALID_PARAM7 = _mav.MAV_MISSION_INVALID_PARAM7
    INVALID_SEQUENCE = _mav.MAV_MISSION_INVALID_SEQUENCE
    DENIED = _mav.MAV_MISSION_DENIED
    OPERATION_CANCELLED = _mav.MAV_MISSION_OPERATION_CANCELLED
    OTHER = -1

    @classmethod
    def of(cls, value: int) -> MissionResult:
        """The result named by ``value`` (OTHER for one we do not know)."""
        try:
            return cls(value)
        except ValueError:
            return cls.OTHER


class Stream(enum.IntEnum):
    """Telemetry the client asks for with SET_MESSAGE_INTERVAL (values: message ids)."""

    HEARTBEAT = _mav.MAVLINK_MSG_ID_HEARTBEAT
    SYS_STATUS = _mav.MAVLINK_MSG_ID_SYS_STATUS
    LOCAL_POSITION = _mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    ATTITUDE = _mav.MAVLINK_MSG_ID_ATTITUDE
    EXTENDED_SYS_STATE = _mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
    BATTERY_STATUS = _mav.MAVLINK_MSG_ID_BATTERY_STATUS
    GPS_RAW = _mav.MAVLINK_MSG_ID_GPS_RAW_INT
    ESTIMATOR_STATUS = _mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS
    EKF_STATUS = _mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT
    CAMERA_IMAGE_CAPTURED = _mav.MAVLINK_MSG_ID_CAMERA_IMAGE_CAPTURED
    CAMERA_CAPTURE_STATUS = _mav.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS
    MISSION_CURRENT = _mav.MAVLINK_MSG_ID_MISSION_CURRENT
    GIMBAL_MANAGER_INFORMATION = _mav.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION
    GIMBAL_DEVICE_ATTITUDE_STATUS = _mav.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS
    # sent unasked by PX4's onboard link at up to 50 Hz, never read here (turned off)
    HIGHRES_IMU = _mav.MAVLINK_MSG_ID_HIGHRES_IMU
    ATTITUDE_QUATERNION = _mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
    GLOBAL_POSITION = _mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    ODOMETRY = _mav.MAVLINK_MSG_ID_ODOMETRY
    ALTITUDE = _mav.MAVLINK_MSG_ID_ALTITUDE
    DISTANCE_SENSOR = _mav.MAVLINK_MSG_ID_DISTANCE_SENSOR
    ATTITUDE_TARGET = _mav.MAVLINK_MSG_ID_ATTITUDE_TARGET
    POSITION_TARGET = _mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
    SERVO_OUTPUT = _mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
    VFR_HUD = _mav.MAVLINK_MSG_ID_VFR_HUD


class Landed(enum.Enum):
    """EXTENDED_SYS_STATE.landed_state, by name."""

    UNDEFINED = _mav.MAV_LANDED_STATE_UNDEFINED
    ON_GROUND = _mav.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = _mav.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = _mav.MAV_LANDED_STATE_TAKEOFF
    LANDING = _mav.MAV_LANDED_STATE_LANDING


# ------------------------------------------------------------------ received values


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """A heartbeat from some component."""

    system_id: int
    component_id: int
    autopilot: Autopilot
    is_vehicle: bool  # an autopilot, not a GCS, gimbal, camera, ADS-B or companion
    is_camera: bool
    custom_mode: int
    armed: bool


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """LOCAL_POSITION_NED: meters and m/s from the estimator's origin."""

    time_boot_s: float
    north_m: float
    east_m: float
    down_m: float
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE: radians, yaw clockwise from north."""

    time_boot_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class ClockSample:
    """Any other message carrying ``time_boot_ms``: a sample of the vehicle's clock."""

    time_boot_s: float


@dataclass(frozen=True, slots=True)
class LandedState:
    """EXTENDED_SYS_STATE."""

    landed: Landed


@dataclass(frozen=True, slots=True)
class Battery:
    """Battery charge (None where the vehicle does not know)."""

    percent: float | None
    voltage_v: float | None


@dataclass(frozen=True, slots=True)
class PositionEstimate:
    """Whether the vehicle's horizontal and vertical position estimate is usable."""

    valid: bool
    source: str  # which message said so
    accuracy_m: float | None = None  # 1-sigma horizontal accuracy, where the message has it


@dataclass(frozen=True, slots=True)
class ParamValue:
    """PARAM_VALUE as sent: ``value`` decodes it for the sender's integer encoding."""

    component_id: int
    name: str
    wire_value: float
    param_type: int

    def value(self, bytewise: bool) -> float:
        """The number (``bytewise``: PX4's encoding of integers; see ``decode_param``)."""
        return decode_param(self.wire_value, self.param_type, bytewise)


@dataclass(frozen=True, slots=True)
class StatusText:
    """STATUSTEXT: ``severity`` 0 (emergency) .. 7 (debug)."""

    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class CommandAck:
    """COMMAND_ACK from ``component_id``."""

    component_id: int
    command: int
    result: Result
    progress: int
    result_param2: int


@dataclass(frozen=True, slots=True)
class ImageCaptured:
    """A camera's confirmation of one image (CAMERA_IMAGE_CAPTURED or CAMERA_FEEDBACK).

    ``index`` counts images from 0 for CAMERA_IMAGE_CAPTURED; for ArduPilot's
    CAMERA_FEEDBACK it is ``img_idx``, counting from 1.
    """

    component_id: int
    index: int
    ok: bool
    time_boot_s: float | None
    source: str  # "camera_image_captured" or "camera_feedback"


@dataclass(frozen=True, slots=True)
class CaptureStatus:
    """CAMERA_CAPTURE_STATUS: how many images the camera holds (the next index)."""

    component_id: int
    image_count: int


@dataclass(frozen=True, slots=True)
class MissionRequest:
    """The vehicle asks for mission item ``seq`` (MISSION_REQUEST_INT or MISSION_REQUEST)."""

    seq: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionAck:
    """MISSION_ACK: the end of a transfer, or its refusal."""

    result: MissionResult
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionCount:
    """MISSION_COUNT: how many items the vehicle holds (the start of a download)."""

    count: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionItemIn:
    """A downloaded MISSION_ITEM_INT: params 1-7, with 5 and 6 in degrees for a frame
    with a position (the wire carries degE7)."""

    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float, float, float, float]
    autocontinue: bool


@dataclass(frozen=True, slots=True)
class MissionCurrent:
    """MISSION_CURRENT: the item the vehicle flies (or will fly) now."""

    seq: int
    total: int


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    """MISSION_ITEM_REACHED."""

    seq: int


@dataclass(frozen=True, slots=True)
class GimbalInfo:
    """GIMBAL_MANAGER_INFORMATION: a gimbal manager and the pitch range it reports (rad,
    positive up, 0 horizontal)."""

    component_id: int
    gimbal_device_id: int
    pitch_min_rad: float
    pitch_max_rad: float


@dataclass(frozen=True, slots=True)
class GimbalAttitude:
    """GIMBAL_DEVICE_ATTITUDE_STATUS: the gimbal's pitch (rad, positive up, from the
    horizon) as its quaternion says."""

    component_id: int
    gimbal_device_id: int
    pitch_rad: float


Event = (Heartbeat | LocalPosition | Attitude | ClockSample | LandedState | Battery
         | PositionEstimate | StatusText | CommandAck | ImageCaptured | CaptureStatus
         | ParamValue | MissionRequest | MissionAck | MissionCount | MissionItemIn
         | MissionCurrent | MissionItemReached | GimbalInfo | GimbalAttitude)


@dataclass(slots=True)
class WireStats:
    """Counters of what the wire saw (updated by the reader thread)."""

    received: int = 0
    sent: int = 0
    bad_data: int = 0
    foreign: int = 0  # from another system or an unexpected component


class WireError(OSError):
    """The connection could not be opened (the message says which and why)."""


def _spec_order_check(mav):
    """An incoming-signature check in the spec's order, for ``mav.check_signature``.

    pymavlink's own check stores a stream's timestamp *before* comparing the hash, so
    one forged packet with a huge timestamp would make every later genuine packet of
    that stream look replayed (notes section 5). Here the hash is checked first and only
    a correctly signed packet advances the stream.
    """
    unpack = struct.Struct("<IH").unpack

    def check(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        signing = mav.signing
        if hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6] != bytes(
                msgbuf[-6:]):
            return False
        tlow, thigh = unpack(bytes(msgbuf[-12:-6]))
        timestamp = tlow + (thigh << 32)
        stream = (msgbuf[-13], src_system, src_component)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # replayed
        if last is None and timestamp + _NEW_STREAM_MAX_BEHIND < signing.timestamp:
            return False  # a new stream more than a minute in the past
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        return True

    return check


_NEW_STREAM_MAX_BEHIND = 6_000_000
"""10 us units: a new signed stream may start at most a minute behind our time."""


def _split_baud(connection: str) -> tuple[str, int]:
    """``/dev/ttyUSB0,57600`` -> (device, baud); other strings keep the default baud."""
    device, _, baud = connection.partition(",")
    if baud:
        try:
            return device, int(baud)
        except ValueError:
            raise WireError(f"{connection}: baud rate {baud!r} is not a number") from None
    return connection, 115200


_ESTIMATOR_POS_OK = (_mav.ESTIMATOR_POS_HORIZ_ABS | _mav.ESTIMATOR_POS_VERT_ABS)
_ESTIMATOR_REL_OK = (_mav.ESTIMATOR_POS_HORIZ_REL | _mav.ESTIMATOR_POS_VERT_ABS)
_EKF_POS_OK = (_mav.EKF_POS_HORIZ_ABS | _mav.EKF_POS_VERT_ABS)
_EKF_REL_OK = (_mav.EKF_POS_HORIZ_REL | _mav.EKF_POS_VERT_ABS)
_SENSOR_GPS = _mav.MAV_SYS_STATUS_SENSOR_GPS


def _autopilot(value: int) -> Autopilot:
    if value == _mav.MAV_AUTOPILOT_PX4:
        return Autopilot.PX4
    if value == _mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return Autopilot.ARDUPILOT
    return Autopilot.OTHER


# Frames whose MISSION_ITEM_INT x, y are latitude and longitude in degE7.
_POSITION_FRAMES = frozenset({_mav.MAV_FRAME_GLOBAL, _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                              _mav.MAV_FRAME_GLOBAL_INT, _mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                              _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                              _mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT})
_NOT_CLOCK_SAMPLES = frozenset({"LOCAL_POSITION_NED", "ATTITUDE", "CAMERA_IMAGE_CAPTURED"})
"""LOCAL_POSITION_NED and ATTITUDE sample the clock themselves; see _decode."""


_INT_PARAM_TYPES = frozenset({_mav.MAV_PARAM_TYPE_UINT8, _mav.MAV_PARAM_TYPE_INT8,
                               _mav.MAV_PARAM_TYPE_UINT16, _mav.MAV_PARAM_TYPE_INT16,
                               _mav.MAV_PARAM_TYPE_UINT32, _mav.MAV_PARAM_TYPE_INT32})


def decode_param(wire_value: float, param_type: int, bytewise: bool) -> float:
    """A PARAM_VALUE's number: PX4 packs integers as the int's bytes in the float field
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), ArduPilot casts them to float."""
    if not bytewise or param_type not in _INT_PARAM_TYPES:
        return float(wire_value)
    raw = struct.pack("<f", wire_value)
    if param_type == _mav.MAV_PARAM_TYPE_UINT32:
        return float(struct.unpack("<I", raw)[0])
    return float(struct.unpack("<i", raw)[0])


# One function per hot message kind, its fields in (as ints and floats), its events out:
# ``_decode`` calls them with a pymavlink message's attributes and the reader's fast path
# (``_FAST_KINDS``) with the fields it unpacked, so the two paths cannot drift apart.


def _heartbeat_events(system_id: int, comp: int, type_: int, autopilot: int, base_mode: int,
                      custom_mode: int) -> list[Event]:
    is_camera = (type_ == _mav.MAV_TYPE_CAMERA or comp in CAMERA_COMPONENT_IDS)
    is_vehicle = (not is_camera and autopilot != _mav.MAV_AUTOPILOT_INVALID
                  and type_ not in (_mav.MAV_TYPE_GCS, _mav.MAV_TYPE_GIMBAL,
                                    _mav.MAV_TYPE_ADSB, _mav.MAV_TYPE_ONBOARD_CONTROLLER)
                  and comp != _mav.MAV_COMP_ID_GIMBAL)
    return [Heartbeat(system_id=system_id, component_id=comp,
                      autopilot=_autopilot(autopilot), is_vehicle=is_vehicle,
                      is_camera=is_camera, custom_mode=int(custom_mode),
                      armed=bool(base_mode & _mav.MAV_MODE_FLAG_SAFETY_ARMED))]


def _local_position_events(_system_id: int, _comp: int, time_boot_ms: int, x: float,
                           y: float, z: float, vx: float, vy: float,
                           vz: float) -> list[Event]:
    return [LocalPosition(time_boot_ms / 1000.0, x, y, z, vx, vy, vz)]


def _attitude_events(_system_id: int, _comp: int, time_boot_ms: int, roll: float,
                     pitch: float, yaw: float) -> list[Event]:
    return [Attitude(time_boot_ms / 1000.0, roll, pitch, yaw)]


def _landed_events(_system_id: int, _comp: int, landed_state: int) -> list[Event]:
    try:
        return [LandedState(Landed(landed_state))]
    except ValueError:
        return [LandedState(Landed.UNDEFINED)]


def _sys_status_events(_system_id: int, _comp: int, battery_remaining: int,
                       voltage_battery: int, sensors_present: int,
                       sensors_health: int) -> list[Event]:
    percent = None if battery_remaining < 0 else float(battery_remaining)
    voltage = None if voltage_battery == 0xFFFF else voltage_battery / 1000.0
    out: list[Event] = [Battery(percent, voltage)]
    if sensors_present & _SENSOR_GPS:
        out.append(PositionEstimate(bool(sensors_health & _SENSOR_GPS), "sys_status"))
    return out


def _battery_status_events(_system_id: int, _comp: int,
                           battery_remaining: int) -> list[Event]:
    return [Battery(None if battery_remaining < 0 else float(battery_remaining), None)]


def _estimator_events(_system_id: int, _comp: int, flags: int,
                      pos_horiz_accuracy: float) -> list[Event]:
    ok = ((flags & _ESTIMATOR_POS_OK) == _ESTIMATOR_POS_OK
          or (flags & _ESTIMATOR_REL_OK) == _ESTIMATOR_REL_OK)
    accuracy = float(pos_horiz_accuracy)
    return [PositionEstimate(ok, "estimator_status",
                             accuracy if math.isfinite(accuracy) and accuracy > 0 else None)]


def _ekf_events(_system_id: int, _comp: int, flags: int) -> list[Event]:
    ok = ((flags & _EKF_POS_OK) == _EKF_POS_OK or (flags & _EKF_REL_OK) == _EKF_REL_OK)
    return [PositionEstimate(ok, "ekf_status_report")]


def _command_ack_events(_system_id: int, comp: int, command: int, result: int,
                        progress: int | None, result_param2: int | None) -> list[Event]:
    return [CommandAck(component_id=comp, command=int(command), result=Result.of(int(result)),
                       progress=int(progress or 0), result_param2=int(result_param2 or 0))]


def _mission_current_events(_system_id: int, _comp: int, seq: int,
                            total: int | None) -> list[Event]:
    return [MissionCurrent(int(seq), int(total or 0))]


def _no_events(_system_id: int, _comp: int, *_fields: object) -> list[Event]:
    return []


def _decode(msg) -> list[Event]:
    """Turn one pymavlink message into the values link/ understands (maybe none).

    The hot kinds are built by the ``_*_events`` functions, which the reader's fast
    path (``_FastKind``) calls with the same fields straight from the frame."""
    kind = msg.get_type()
    comp = msg.get_srcComponent()
    if kind in _GIMBAL_MESSAGES:
        return _decode_gimbal(msg, kind, comp)
    out: list[Event] = []
    boot_ms = getattr(msg, "time_boot_ms", None)
    if kind == "HEARTBEAT":
        out = _heartbeat_events(msg.get_srcSystem(), comp, msg.type, msg.autopilot,
                                msg.base_mode, msg.custom_mode)
    elif kind == "LOCAL_POSITION_NED":
        out = _local_position_events(0, comp, msg.time_boot_ms, msg.x, msg.y, msg.z,
                                     msg.vx, msg.vy, msg.vz)
    elif kind == "ATTITUDE":
        out = _attitude_events(0, comp, msg.time_boot_ms, msg.roll, msg.pitch, msg.yaw)
    elif kind == "EXTENDED_SYS_STATE":
        out = _landed_events(0, comp, msg.landed_state)
    elif kind == "SYS_STATUS":
        out = _sys_status_events(0, comp, msg.battery_remaining, msg.voltage_battery,
                                 msg.onboard_control_sensors_present,
                                 msg.onboard_control_sensors_health)
    elif kind == "BATTERY_STATUS":
        out = _battery_status_events(0, comp, msg.battery_remaining)
    elif kind == "ESTIMATOR_STATUS":
        out = _estimator_events(0, comp, msg.flags, msg.pos_horiz_accuracy)
    elif kind == "EKF_STATUS_REPORT":
        out = _ekf_events(0, comp, msg.flags)
    elif kind == "STATUSTEXT":
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(
            "utf-8", "replace")
        out.append(StatusText(int(msg.severity), text.rstrip("\x00").strip()))
    elif kind == "COMMAND_ACK":
        out = _command_ack_events(0, comp, msg.command, msg.result,
                                  getattr(msg, "progress", 0), getattr(msg, "result_param2", 0))
    elif kind == "CAMERA_IMAGE_CAPTURED":
        out.append(ImageCaptured(component_id=comp, index=int(msg.image_index),
                                 ok=msg.capture_result == 1,
                                 time_boot_s=msg.time_boot_ms / 1000.0,
                                 source="camera_image_captured"))
    elif kind == "PARAM_VALUE":
        name = msg.param_id if isinstance(msg.param_id, str) else bytes(
            msg.param_id).decode("ascii", "replace")
        out.append(ParamValue(comp, name.rstrip("\x00"), float(msg.param_value),
                              int(msg.param_type)))
    elif kind == "CAMERA_CAPTURE_STATUS":
        out.append(CaptureStatus(component_id=comp, image_count=int(msg.image_count)))
    elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
        out.append(MissionRequest(int(msg.seq), int(getattr(msg, "mission_type", 0))))
    elif kind == "MISSION_ACK":
        out.append(MissionAck(MissionResult.of(int(msg.type)),
                              int(getattr(msg, "mission_type", 0))))
    elif kind == "MISSION_COUNT":
        out.append(MissionCount(int(msg.count), int(getattr(msg, "mission_type", 0))))
    elif kind == "MISSION_ITEM_INT":
        x, y = float(msg.x), float(msg.y)
        if msg.frame in _POSITION_FRAMES:
            x, y = x / 1e7, y / 1e7
        out.append(MissionItemIn(int(msg.seq), int(msg.frame), int(msg.command),
                                 (msg.param1, msg.param2, msg.param3, msg.param4, x, y,
                                  msg.z), bool(msg.autocontinue)))
    elif kind == "MISSION_CURRENT":
        out = _mission_current_events(0, comp, msg.seq, getattr(msg, "total", 0))
    elif kind == "MISSION_ITEM_REACHED":
        out.append(MissionItemReached(int(msg.seq)))
    elif kind == "CAMERA_FEEDBACK":
        out.append(ImageCaptured(component_id=comp, index=int(msg.img_idx), ok=True,
                                 time_boot_s=None, source="camera_feedback"))
    # CAMERA_IMAGE_CAPTURED's time_boot_ms is when the image was taken, and a re-sent one
    # (REQUEST_MESSAGE, a repeated sequence number) is old: as a clock sample it looked
    # like a reboot and threw the clock-rate estimate (and every deadline) off.
    if boot_ms is not None and kind not in _NOT_CLOCK_SAMPLES:
        out.append(ClockSample(boot_ms / 1000.0))
    return out


# ------------------------------------------------------------------ gimbal (issue 10)

_GIMBAL_MESSAGES = frozenset({"GIMBAL_MANAGER_INFORMATION", "GIMBAL_DEVICE_ATTITUDE_STATUS"})
"""Decoded by ``_decode_gimbal``, and never clock samples: a gimbal device of its own
(MAV_COMP_ID_GIMBAL) stamps them with its own boot time, not the autopilot's."""
GIMBAL_PITCH_LOCK = _mav.GIMBAL_MANAGER_FLAGS_PITCH_LOCK
"""GIMBAL_MANAGER_FLAGS bit: the pitch is relative to the horizon, not to the vehicle."""


def quaternion_pitch_rad(w: float, x: float, y: float, z: float) -> float:
    """The pitch of a rotation (FRD body in NED, Hamilton ``w, x, y, z``) in the ZYX
    (yaw, pitch, roll) Euler order MAVLink and both autopilots use: positive up.

    Independent of the yaw, so a quaternion whose yaw is in the vehicle frame (ArduPilot,
    GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME) or in the earth frame gives the same pitch.
    """
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-9:
        return math.nan
    s = 2.0 * (w * y - z * x) / (norm * norm)
    return math.asin(max(-1.0, min(1.0, s)))


def _decode_gimbal(msg, kind: str, comp: int) -> list[Event]:
    if kind == "GIMBAL_MANAGER_INFORMATION":
        lo, hi = float(msg.pitch_min), float(msg.pitch_max)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return []
        return [GimbalInfo(comp, int(msg.gimbal_device_id), lo, hi)]
    return _gimbal_attitude_events(0, comp, *msg.q, getattr(msg, "gimbal_device_id", 0))


def _gimbal_attitude_events(_system_id: int, comp: int, w: float, x: float, y: float,
                            z: float, gimbal_device_id: int | None) -> list[Event]:
    pitch = quaternion_pitch_rad(float(w), float(x), float(y), float(z))
    if not math.isfinite(pitch):
        return []  # NaN quaternion: the device does not know its attitude
    return [GimbalAttitude(comp, int(gimbal_device_id or 0), pitch)]


def gimbal_pitchyaw_params(pitch_rad: float, *, nan_unused: bool
                           ) -> tuple[float, float, float, float, float, float, float]:
    """MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: pitch (degrees on the wire) from the horizon,
    yaw 0 in the vehicle frame (the camera looks where the vehicle does), rates unused,
    all gimbals. ``nan_unused``: NaN in the unused rates as the spec says (PX4); ArduPilot
    takes 0 there (its SITL traps NaN; an angle with both rates 0 is still an angle)."""
    unused = math.nan if nan_unused else 0.0
    return (math.degrees(pitch_rad), 0.0, unused, unused, float(GIMBAL_PITCH_LOCK), 0.0, 0.0)


def gimbal_configure_params() -> tuple[float, float, float, float, float, float, float]:
    """MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: this client (our system and component ids,
    given explicitly: -2 means the sender on ArduPilot but the autopilot itself on PX4)
    takes primary control; secondary control unchanged; all gimbals."""
    return (float(GCS_SYSTEM_ID), float(GCS_COMPONENT_ID), -1.0, -1.0, 0.0, 0.0, 0.0)


def mount_control_params(pitch_rad: float
                         ) -> tuple[float, float, float, float, float, float, float]:
    """MAV_CMD_DO_MOUNT_CONTROL (the gimbal protocol v1 command both autopilots still
    take): pitch in degrees, roll and yaw 0, mode MAV_MOUNT_MODE_MAVLINK_TARGETING."""
    return (math.degrees(pitch_rad), 0.0, 0.0, 0.0, 0.0, 0.0,
            float(_mav.MAV_MOUNT_MODE_MAVLINK_TARGETING))


_ACCEL_IGNORE = (_mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
                 | _mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
                 | _mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
_MASK_POS_VEL_ACC_YAW = _mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE  # = 2048
_MASK_POS_VEL_YAW = _MASK_POS_VEL_ACC_YAW | _ACCEL_IGNORE  # = 2496
_MASK_POS_YAW = (_MASK_POS_VEL_YAW | _mav.POSITION_TARGET_TYPEMASK_VX_IGNORE
                 | _mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
                 | _mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE)  # = 2552


# ------------------------------------------------------------------ fast paths
#
# Most of what the client hears is a handful of fixed-layout telemetry messages, one
# unsigned MAVLink 2 frame per datagram, and most of what it sends is the setpoint
# stream. pymavlink builds a message object per frame (header object, field reordering,
# string scan) of which the client reads a few fields: the reader's 12 us per hot
# message on that path are 4.5 us on this one (benchmarks/bench_wire.py, with the
# events and the tlog record both make). These paths pack and unpack those frames
# with the dialect's own structs and crc_extras and give the same events, tlog bytes
# and counters. Anything else (signing, other messages, MAVLink 1, fragments) takes
# pymavlink's path.

_crc16 = _mav.mcrf4xx
"""fastcrc's CRC-16/MCRF4XX (the x25crc pymavlink uses), or None without fastcrc."""


def _frame_crc(checked: bytes, crc_extra_byte: bytes) -> int:
    """The X.25 checksum of ``checked`` (a frame from its length byte to the end of the
    payload), then the message's crc_extra: what ``x25crc`` gives in pymavlink's pack
    and decode."""
    if _crc16 is not None:
        return _crc16(checked + crc_extra_byte)
    return _mav.x25crc(bytearray(checked) + crc_extra_byte).crc


@dataclass(frozen=True, slots=True)
class _FastKind:
    """How the reader's fast path decodes one message id (see ``_fast_kind``)."""

    msgid: int
    crc_extra: bytes  # one byte
    size: int  # the full payload, extension fields included
    pad: bytes  # ``size`` zeros: a trimmed payload + pad unpacks as pymavlink's
    unpack_from: Callable[[bytes, int], tuple]
    pick: Callable[[tuple], tuple]  # the unpacked values ``build`` takes, in its order
    build: Callable[..., list[Event]]  # (system_id, component_id, *picked) -> events
    clock_slot: int | None  # time_boot_ms's index when it is a ClockSample (see _decode)


def _fast_kind(msg_class, build: Callable[..., list[Event]],
               fields: tuple[str, ...]) -> _FastKind:
    """The fast decoder of ``msg_class`` (a pymavlink dialect class): its struct, size
    and crc_extra as the dialect has them, and where each of ``fields`` (an array
    field: all its elements) sits in the unpacked tuple (the wire order,
    ``ordered_fieldnames``, arrays flattened as ``lengths`` says)."""
    slots: dict[str, list[int]] = {}
    at = 0
    for name, count in zip(msg_class.ordered_fieldnames, msg_class.lengths, strict=True):
        slots[name] = list(range(at, at + count))
        at += count
    unpacker = msg_class.unpacker
    if len(unpacker.unpack(bytes(unpacker.size))) != at:
        raise RuntimeError(f"{msg_class.msgname}: pymavlink's struct does not match its fields")
    picked = [i for name in fields for i in slots[name]]
    if not picked:
        pick: Callable[[tuple], tuple] = lambda values: ()  # noqa: E731
    elif len(picked) == 1:
        only = picked[0]
        pick = lambda values: (values[only],)  # noqa: E731
    else:
        pick = operator.itemgetter(*picked)
    clock = ("time_boot_ms" in slots and msg_class.msgname not in _NOT_CLOCK_SAMPLES
             and msg_class.msgname not in _GIMBAL_MESSAGES)
    return _FastKind(msgid=msg_class.id, crc_extra=bytes([msg_class.crc_extra]),
                     size=unpacker.size, pad=bytes(unpacker.size),
                     unpack_from=unpacker.unpack_from, pick=pick, build=build,
                     clock_slot=slots["time_boot_ms"][0] if clock else None)


_FAST_KINDS: dict[int, _FastKind] = {} if _mav.MAVLINK_IGNORE_CRC else {
    kind.msgid: kind for kind in (
        _fast_kind(_mav.MAVLink_heartbeat_message, _heartbeat_events,
                   ("type", "autopilot", "base_mode", "custom_mode")),
        _fast_kind(_mav.MAVLink_local_position_ned_message, _local_position_events,
                   ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz")),
        _fast_kind(_mav.MAVLink_attitude_message, _attitude_events,
                   ("time_boot_ms", "roll", "pitch", "yaw")),
        _fast_kind(_mav.MAVLink_extended_sys_state_message, _landed_events,
                   ("landed_state",)),
        _fast_kind(_mav.MAVLink_sys_status_message, _sys_status_events,
                   ("battery_remaining", "voltage_battery", "onboard_control_sensors_present",
                    "onboard_control_sensors_health")),
        _fast_kind(_mav.MAVLink_battery_status_message, _battery_status_events,
                   ("battery_remaining",)),
        _fast_kind(_mav.MAVLink_estimator_status_message, _estimator_events,
                   ("flags", "pos_horiz_accuracy")),
        _fast_kind(_mav.MAVLink_ekf_status_report_message, _ekf_events, ("flags",)),
        _fast_kind(_mav.MAVLink_command_ack_message, _command_ack_events,
                   ("command", "result", "progress", "result_param2")),
        _fast_kind(_mav.MAVLink_mission_current_message, _mission_current_events,
                   ("seq", "total")),
        _fast_kind(_mav.MAVLink_gimbal_device_attitude_status_message,
                   _gimbal_attitude_events, ("q", "gimbal_device_id")),
        # no values of their own; GIMBAL_MANAGER_STATUS is a clock sample
        _fast_kind(_mav.MAVLink_gimbal_manager_status_message, _no_events, ()),
        _fast_kind(_mav.MAVLink_home_position_message, _no_events, ()),
    )}
"""The reader's fast path, by message id: what PX4 streams (9,000 messages in a 200 s
flight), COMMAND_ACK, and two PX4 sends that the client only logs."""


def _fast_decode(kind: _FastKind, data: bytes) -> tuple | None:
    """``data``'s fields (one whole unsigned frame of ``kind``) unpacked in wire order,
    or None when its CRC is wrong. A trimmed payload is zero-extended and a longer one
    cut to the message's size, as ``MAVLink.decode`` does."""
    if _frame_crc(data[1:-2], kind.crc_extra) != data[-2] | data[-1] << 8:
        return None
    return kind.unpack_from(data[10:-2] + kind.pad, 0)


@dataclass(frozen=True, slots=True)
class _FastSend:
    """How ``Wire._send_payload`` packs one message id without pymavlink's objects."""

    msgid: int
    crc_extra: bytes  # one byte
    pack: Callable[..., bytes]  # the dialect's struct, fields in wire order
    wire_order: Callable[[tuple], tuple]  # encode()'s argument order -> wire order


def _fast_send(msg_class) -> _FastSend:
    """``msg_class``'s (a pymavlink dialect class) packer: its struct and crc_extra, and
    its fields reordered from ``fieldnames`` (its encode()'s arguments) to
    ``ordered_fieldnames`` (the payload). Fixed-length fields only."""
    if any(msg_class.array_lengths):
        raise RuntimeError(f"{msg_class.msgname}: arrays are not packed here")
    names = list(msg_class.fieldnames)
    return _FastSend(msgid=msg_class.id, crc_extra=bytes([msg_class.crc_extra]),
                     pack=msg_class.unpacker.pack,
                     wire_order=operator.itemgetter(
                         *(names.index(name) for name in msg_class.ordered_fieldnames)))


_SETPOINT: _FastSend | None = (_fast_send(_mav.MAVLink_set_position_target_local_ned_message)
                               if float(_mav.WIRE_PROTOCOL_VERSION) == 2.0 else None)
"""The setpoint stream's packer (None: MAVLink 1 pinned, pymavlink packs)."""
_V2_HEADER = struct.Struct("<BBBBBBBHB")  # MAVLink_header.pack: magic .. msgid high byte
_CRC = struct.Struct("<H")


class Wire:
    """One MAVLink connection to one vehicle, read by its own thread.

    ``listen(callback)`` registers a function called from the reader thread with each
    decoded value; callbacks must be quick and must not block. Sending is thread safe.
    Before ``bind`` every system is heard (to find the vehicle); after it only the
    bound system's autopilot and camera components are.
    """

    def __init__(self, connection: str, tlog_path: Path | None = None, *,
                 signing_key: bytes | None = None) -> None:
        device, baud = _split_baud(connection)
        try:
            self._conn = mavutil.mavlink_connection(
                device, baud=baud, source_system=GCS_SYSTEM_ID,
                source_component=GCS_COMPONENT_ID, dialect="ardupilotmega",
                autoreconnect=True)
        except (OSError, ValueError) as error:
            raise WireError(f"cannot open link {connection!r}: {error}") from None
        self.connection = connection
        self._conn.mav.robust_parsing = True
        self._send_lock = threading.Lock()
        self._tlog_lock = threading.Lock()
        self._tlog = open(tlog_path, "ab") if tlog_path is not None else None  # noqa: SIM115
        self._tlog_flushed = time.monotonic()
        # (callback, the event types it wants or None for all), and per event type the
        # callbacks that want it, built on first use (listen() clears it)
        self._listeners: list[tuple[Callable[[Event], None], tuple[type, ...] | None]] = []
        self._routes: dict[type, tuple[Callable[[Event], None], ...]] = {}
        self._idle_listeners: list[Callable[[], None]] = []
        self._bound: tuple[int, frozenset[int]] | None = None
        self._closed = threading.Event()
        # close() writes to this to end the reader's select() at once
        self._wake_r, self._wake_w = socket.socketpair()
        self.stats = WireStats()
        if signing_key is not None:
            self._conn.setup_signing(signing_key, sign_outgoing=True,
                                     allow_unsigned_callback=None)
            self._conn.mav.check_signature = _spec_order_check(self._conn.mav)
        # UDP: remember who sent each datagram, so that once bound only the vehicle's
        # address is heard and answered (pymavlink's udpin answers every sender)
        self._peer: tuple[str, int] | None = None
        self._last_addr: tuple[str, int] | None = None
        self._addr_of_system: dict[int, tuple[str, int]] = {}
        self._udp = isinstance(self._conn, mavutil.mavudp)
        if self._udp:
            self._conn.recv = self._recv_datagram
            self._conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF,
                                       UDP_RECEIVE_BUFFER_BYTES)
        self._reader = threading.Thread(target=self._read_loop, name="mavlink-reader",
                                        daemon=True)

    # -------------------------------------------------------------- lifecycle

    def start(self) -> None:
        """Start the reader thread."""
        self._reader.start()

    def close(self) -> None:
        """Stop reading, flush and close the tlog and the connection."""
        self._closed.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass
        if self._reader.is_alive():
            self._reader.join(timeout=2.0)
        self._wake_r.close()
        self._wake_w.close()
        with self._tlog_lock:
            if self._tlog is not None:
                self._tlog.flush()
                os.fsync(self._tlog.fileno())
                self._tlog.close()
                self._tlog = None
        try:
            self._conn.close()
        except OSError:
            pass

    def listen(self, callback: Callable[[Event], None],
               kinds: tuple[type, ...] | None = None) -> None:
        """Call ``callback(value)`` from the reader thread for every decoded value (with
        ``kinds``: only for values of those types; a listener for a few rare kinds is
        then not called for the 40 positions, attitudes and gimbal reports a second)."""
        self._listeners.append((callback, kinds))
        self._routes = {}

    def listen_idle(self, callback: Callable[[], None]) -> None:
        """Call ``callback()`` from the reader thread after each burst of messages (when
        no more is waiting on UDP; after every message on other links): a listener can
        wake its waiters once per burst instead of once per message."""
        self._idle_listeners.append(callback)

    def _idle(self) -> None:
        for callback in self._idle_listeners:
            callback()

    def bind(self, system_id: int, component_ids: frozenset[int]) -> None:
        """From now on hear only ``system_id``'s ``component_ids``.

        On UDP also only the address the vehicle spoke from: datagrams from any other
        address are dropped unparsed (a second vehicle, a rogue sender with the
        vehicle's ids, random bytes), and ours go to the vehicle alone.
        """
        self._bound = (system_id, frozenset(component_ids))
        if self._udp:
            self._peer = self._addr_of_system.get(system_id)
            if self._peer is not None and self._conn.udp_server:
                with self._send_lock:  # pymavlink's write iterates clients
                    self._conn.clients = {self._peer}
                    self._conn.clients_last_alive = {self._peer: time.time()}
        self._conn.target_system = system_id
        self._conn.target_component = AUTOPILOT_COMPONENT_ID

    def allow_component(self, component_id: int) -> None:
        """Also hear ``component_id`` of the bound system (a camera found later)."""
        if self._bound is not None:
            self._bound = (self._bound[0], self._bound[1] | {component_id})

    @property
    def bound_system(self) -> int | None:
        """The vehicle's system id once bound, else None."""
        return None if self._bound is None else self._bound[0]

    @property
    def peer(self) -> str | None:
        """The vehicle's UDP address once bound (``host:port``), else None."""
        return None if self._peer is None else f"{self._peer[0]}:{self._peer[1]}"

    # -------------------------------------------------------------- receiving

    def _recv_datagram(self, n: int | None = None) -> bytes:
        """mavudp.recv with the sender's address kept and, once bound, checked."""
        conn = self._conn
        try:
            data, addr = conn.port.recvfrom(65535)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b""
        except OSError:
            return b""
        if self._peer is not None and addr != self._peer:
            self.stats.foreign += 1
            return b""
        mav = conn.mav
        if addr != self._last_addr and mav.buf_len() > 0:
            # bytes left from another sender's datagram (a truncated frame, garbage)
            # must not swallow the start of this one, nor be credited to this sender
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = _mav.HEADER_LEN_V1 + 2
        self._last_addr = addr
        if conn.udp_server and self._peer is None:
            # under the send lock: pymavlink's write iterates this set in the sending
            # threads, and a set that grows meanwhile raises RuntimeError there
            with self._send_lock:
                conn.clients.add(addr)
                conn.clients_last_alive[addr] = time.time()
        return data

    def _read_loop(self) -> None:
        if self._udp:
            self._read_datagrams()
            return
        conn = self._conn
        while not self._closed.is_set():
            try:
                msg = conn.recv_match(blocking=True, timeout=_READ_POLL_S)
            except (OSError, ValueError, struct.error, IndexError, TypeError, KeyError,
                    _mav.MAVError):
                # corrupt bytes that slipped past the parser, a reset TCP socket...
                self.stats.bad_data += 1
                continue
            if msg is None:
                self._maybe_flush_tlog()
                continue
            self._handle(msg)
            self._idle()

    def _read_datagrams(self) -> None:
        """UDP: parse each datagram as it comes, block in select() in between.

        pymavlink's ``recv_match`` woke every 25 ms to look for ``close()`` and went
        through its own matching per message; here the wait is one select() on the
        socket and on the wake-up pipe ``close()`` writes to (the tlog is flushed at
        least every _TLOG_FLUSH_S meanwhile).
        """
        conn = self._conn
        mav = conn.mav
        signing = mav.signing
        fast_kinds = _FAST_KINDS
        watched = [conn.port, self._wake_r]
        while not self._closed.is_set():
            fast = None
            try:
                # one datagram (or the rest of the last) parsed; mavudp.recv_msg less its
                # post_message bookkeeping, of which the client needs only the link id
                data = self._recv_datagram()
                if (len(data) == _whole_frame_len(data) and mav.callback is None
                        and mav.buf_len() == 0):
                    if signing.secret_key is None:
                        fast = fast_kinds.get(data[7] | data[8] << 8 | data[9] << 16)
                    if fast is None:
                        msg = _decode_whole_frame(mav, data)
                    else:
                        values = _decode_fast_frame(mav, fast, data)
                elif not data and mav.buf_len() == 0:
                    msg = None  # nothing waiting, nothing buffered: what parse_char says
                else:
                    msg = mav.parse_char(data)
            except (OSError, ValueError, struct.error, IndexError, TypeError, KeyError,
                    _mav.MAVError):
                self.stats.bad_data += 1
                continue
            if fast is not None:
                self._handle_fast(fast, data, values)
                continue
            if msg is not None:
                if msg.get_signed():
                    self._adopt_link_id(msg)
                self._handle(msg)
                continue
            # nothing complete: no datagram waiting (or a partial frame, or a datagram
            # from a stranger); wait for the next one
            self._idle()
            self._maybe_flush_tlog()
            try:
                select.select(watched, [], [], _TLOG_FLUSH_S)
            except (OSError, ValueError):
                return  # closed under us

    def _adopt_link_id(self, msg) -> None:
        """Sign on the vehicle's link id once it signs with one (as pymavlink's
        post_message does for the bound vehicle's autopilot)."""
        conn = self._conn
        signing = conn.mav.signing
        if (signing.link_id == 0 and msg.get_link_id() != 0
                and conn.target_system == msg.get_srcSystem()
                and conn.target_component == msg.get_srcComponent()):
            signing.link_id = msg.get_link_id()

    def _handle(self, msg) -> None:
        """Count, log, filter, decode and dispatch one received message."""
        if msg.get_type() == "BAD_DATA":
            self.stats.bad_data += 1
            return
        if not self._admit(msg.get_msgbuf(), msg.get_srcSystem(), msg.get_srcComponent()):
            return
        try:
            events = _decode(msg)
        except (AttributeError, ValueError, TypeError, UnicodeDecodeError):
            self.stats.bad_data += 1
            return
        self._dispatch(events)

    def _handle_fast(self, kind: _FastKind, data: bytes, values: tuple | None) -> None:
        """``_handle`` for a frame the fast path unpacked (``values``; None: bad CRC)."""
        if values is None:
            self.stats.bad_data += 1
            return
        system_id, comp = data[5], data[6]
        if not self._admit(data, system_id, comp):
            return
        try:
            events = kind.build(system_id, comp, *kind.pick(values))
        except (AttributeError, ValueError, TypeError, UnicodeDecodeError):
            self.stats.bad_data += 1
            return
        if kind.clock_slot is not None:
            events.append(ClockSample(values[kind.clock_slot] / 1000.0))
        self._dispatch(events)

    def _admit(self, frame: bytes, system_id: int, comp: int) -> bool:
        """Count and log a good frame, learn its sender's address, and say whether it
        is from whom we listen to (else it is counted foreign)."""
        self.stats.received += 1
        self._write_tlog(frame)
        if self._udp and self._peer is None and self._last_addr is not None:
            self._addr_of_system.setdefault(system_id, self._last_addr)
        if self._bound is not None:
            bound_system, comps = self._bound
            if system_id != bound_system or comp not in comps:
                self.stats.foreign += 1
                return False
        return True

    def _dispatch(self, events: list[Event]) -> None:
        routes = self._routes
        for event in events:
            kind = type(event)
            callbacks = routes.get(kind)
            if callbacks is None:
                callbacks = routes[kind] = tuple(
                    callback for callback, kinds in self._listeners
                    if kinds is None or issubclass(kind, kinds))
            for callback in callbacks:
                callback(event)
        self._maybe_flush_tlog()

    # -------------------------------------------------------------- tlog

    def _write_tlog(self, buf: bytes) -> None:
        with self._tlog_lock:
            if self._tlog is None:
                return
            usec = int(time.time() * 1.0e6) & ~3
            self._tlog.write(_TLOG_STAMP.pack(usec) + buf)  # one call: the reader's hot path

    def _maybe_flush_tlog(self) -> None:
        now = time.monotonic()
        if now - self._tlog_flushed < _TLOG_FLUSH_S:
            return
        self._tlog_flushed = now
        with self._tlog_lock:
            if self._tlog is not None:
                self._tlog.flush()

    # -------------------------------------------------------------- sending

    def _send(self, msg) -> None:
        with self._send_lock:
            if self._closed.is_set():
                return
            try:
                self._conn.mav.send(msg)
            except OSError:
                return  # a serial/TCP hiccup: the caller's deadline deals with it
            self.stats.sent += 1
            self._write_tlog(msg.get_msgbuf())

    def send_heartbeat(self) -> None:
        """Our GCS heartbeat (type GCS, autopilot INVALID)."""
        self._send(self._conn.mav.heartbeat_encode(
            _mav.MAV_TYPE_GCS, _mav.MAV_AUTOPILOT_INVALID, 0, 0, _mav.MAV_STATE_ACTIVE))

    def send_position_target(self, time_boot_s: float, north_m: float, east_m: float,
                             down_m: float, yaw_rad: float,
                             velocity_m_s: tuple[float, float, float] | None = None,
                             accel_m_s2: tuple[float, float, float] | None = None) -> None:
        """SET_POSITION_TARGET_LOCAL_NED in local NED: position and yaw (mask 2552), with
        velocity feed-forward (2496) and acceleration too (2048) when given."""
        target = self.bound_system or 0
        mask = _MASK_POS_YAW
        vel = (0.0, 0.0, 0.0)
        acc = (0.0, 0.0, 0.0)
        if velocity_m_s is not None:
            mask, vel = _MASK_POS_VEL_YAW, velocity_m_s
            if accel_m_s2 is not None:
                mask, acc = _MASK_POS_VEL_ACC_YAW, accel_m_s2
        boot_ms = int(max(0.0, time_boot_s) * 1000) & 0xFFFFFFFF
        fields = (boot_ms, target, AUTOPILOT_COMPONENT_ID, _mav.MAV_FRAME_LOCAL_NED, mask,
                  north_m, east_m, down_m, *vel, *acc, yaw_rad, 0.0)
        mav = self._conn.mav
        if _SETPOINT is None or mav.signing.sign_outgoing or mav.send_callback is not None:
            self._send(mav.set_position_target_local_ned_encode(*fields))
            return
        self._send_payload(_SETPOINT, _SETPOINT.pack(*_SETPOINT.wire_order(fields)))

    def _send_payload(self, kind: _FastSend, payload: bytes) -> None:
        """``_send`` of a message packed here: the frame ``mav.send`` would write for
        ``payload`` (trailing zeros trimmed, our ids, the next sequence number, CRC), to
        the same file, with the same counters and tlog record. Unsigned links only."""
        trimmed = payload.rstrip(b"\x00") or payload[:1]  # pymavlink keeps one byte
        with self._send_lock:
            if self._closed.is_set():
                return
            mav = self._conn.mav
            seq = mav.seq
            body = _V2_HEADER.pack(_mav.PROTOCOL_MARKER_V2, len(trimmed), 0, 0, seq,
                                   mav.srcSystem, mav.srcComponent, kind.msgid & 0xFFFF,
                                   kind.msgid >> 16) + trimmed
            buf = body + _CRC.pack(_frame_crc(body[1:], kind.crc_extra))
            try:
                mav.file.write(buf)
            except OSError:
                return  # as _send: no sequence number used, nothing counted
            mav.seq = (seq + 1) % 256
            mav.total_packets_sent += 1
            mav.total_bytes_sent += len(buf)
            self.stats.sent += 1
            self._write_tlog(buf)

    def send_param_set(self, component_id: int, name: str, value: float,
                       integer: bool) -> None:
        """PARAM_SET of ``name`` as ArduPilot takes it (the value as a float; INT32 or
        REAL32 type); the answer is a ParamValue."""
        kind = _mav.MAV_PARAM_TYPE_INT32 if integer else _mav.MAV_PARAM_TYPE_REAL32
        self._send(self._conn.mav.param_set_encode(
            self.bound_system or 0, component_id, name.encode("ascii"), float(value), kind))

    def send_param_read(self, component_id: int, name: str) -> None:
        """PARAM_REQUEST_READ of ``name`` (by name: index -1); the answer is a ParamValue."""
        target = self.bound_system or 0
        self._send(self._conn.mav.param_request_read_encode(
            target, component_id, name.encode("ascii"), -1))

    def send_command(self, component_id: int, command: Command,
                     params: tuple[float, float, float, float, float, float, float],
                     confirmation: int = 0) -> None:
        """COMMAND_LONG to ``component_id`` of the bound system."""
        if len(params) != 7:
            raise ValueError(f"a command takes 7 parameters, got {len(params)}")
        target = self.bound_system or 0
        p = [float(v) for v in params]
        self._send(self._conn.mav.command_long_encode(
            target, component_id, int(command), min(confirmation, 255), *p))


    # -------------------------------------------------------------- mission protocol

    def send_mission_count(self, count: int) -> None:
        """MISSION_COUNT: the start of an upload of ``count`` items (0 clears)."""
        self._send(self._conn.mav.mission_count_encode(
            self.bound_system or 0, AUTOPILOT_COMPONENT_ID, count, _MISSION))

    def send_mission_item(self, seq: int, frame: int, command: int,
                          params: tuple[float, float, float, float, float, float, float],
                          autocontinue: bool = True) -> None:
        """MISSION_ITEM_INT ``seq``; params 5 and 6 are degrees in a frame with a position
        (sent as degE7), plain numbers otherwise."""
        p1, p2, p3, p4, p5, p6, p7 = (float(v) for v in params)
        if frame in _POSITION_FRAMES:
            x, y = int(round(p5 * 1e7)), int(round(p6 * 1e7))
        else:
            x = int(round(p5)) if math.isfinite(p5) else 0
            y = int(round(p6)) if math.isfinite(p6) else 0
        self._send(self._conn.mav.mission_item_int_encode(
            self.bound_system or 0, AUTOPILOT_COMPONENT_ID, seq, frame, command, 0,
            int(autocontinue), p1, p2, p3, p4, x, y, p7, _MISSION))

    def send_mission_request_list(self) -> None:
        """MISSION_REQUEST_LIST: the start of a download."""
        self._send(self._conn.mav.mission_request_list_encode(
            self.bound_system or 0, AUTOPILOT_COMPONENT_ID, _MISSION))

    def send_mission_request(self, seq: int) -> None:
        """MISSION_REQUEST_INT ``seq`` (download)."""
        self._send(self._conn.mav.mission_request_int_encode(
            self.bound_system or 0, AUTOPILOT_COMPONENT_ID, seq, _MISSION))

    def send_mission_ack(self, result: MissionResult = MissionResult.ACCEPTED) -> None:
        """MISSION_ACK: the end of a download."""
        self._send(self._conn.mav.mission_ack_encode(
            self.bound_system or 0, AUTOPILOT_COMPONENT_ID, result.value, _MISSION))

    def send_mission_set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT: fly ``seq`` next (the vehicle answers MISSION_CURRENT)."""
        self._send(self._conn.mav.mission_set_current_encode(
            self.bound_system or 0, AUTOPILOT_COMPONENT_ID, seq))

    def send_mission_clear(self) -> None:
        """MISSION_CLEAR_ALL."""
        self._send(self._conn.mav.mission_clear_all_encode(
            self.bound_system or 0, AUTOPILOT_COMPONENT_ID, _MISSION))


_MISSION = _mav.MAV_MISSION_TYPE_MISSION


def _whole_frame_len(data: bytes) -> int:
    """The length ``data`` has if it is exactly one unsigned MAVLink 2 frame (-1: it is
    not one: empty, MAVLink 1, signed, or with flags this client does not know)."""
    if len(data) < 12 or data[0] != _mav.PROTOCOL_MARKER_V2 or data[2] != 0:
        return -1
    return data[1] + 12


def _decode_whole_frame(mav, data: bytes):
    """What ``mav.parse_char(data)`` returns for one whole unsigned frame (``data`` as
    ``_whole_frame_len`` accepts), without its byte-wise buffering: the frame decoded at
    once (CRC, length and unsigned-on-a-signed-link checks are in ``decode``), a bad one
    returned as BAD_DATA as the robust parser does. 40 % of the reader's parse cost."""
    mav.total_bytes_received += len(data)
    try:
        msg = mav.decode(bytearray(data))
    except _mav.MAVError as reason:
        mav.total_receive_errors += 1
        return _mav.MAVLink_bad_data(bytearray(data), reason.message)
    mav.total_packets_received += 1
    return msg


def _decode_fast_frame(mav, kind: _FastKind, data: bytes) -> tuple | None:
    """``_decode_whole_frame`` for a frame of a fast-path ``kind``: the same counters
    on ``mav``, the fields unpacked (None: a bad CRC, which that returns as BAD_DATA)."""
    mav.total_bytes_received += len(data)
    values = _fast_decode(kind, data)
    if values is None:
        mav.total_receive_errors += 1
    else:
        mav.total_packets_received += 1
    return values
