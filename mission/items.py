"""A path as MAVLink mission items in WGS-84, and back: what .plan, .waypoints and upload share.

The items are the ones each autopilot's mission engine executes (docs/flying.md,
"Mission items"):

- **PX4**: ``NAV_TAKEOFF`` to the start, then per row ``NAV_WAYPOINT`` (param1 hold s,
  param2 acceptance radius m, ``acceptance_radius_m``; param4 yaw as a compass bearing),
  and after a capture row ``IMAGE_START_CAPTURE`` (one image). PX4 runs a DO item once
  the waypoint before it is reached and its hold has elapsed, so the image is taken at
  the pose, after the hold.
- **ArduPilot Copter**: it ignores NAV_WAYPOINT's yaw, so every waypoint is preceded by
  ``CONDITION_YAW`` (absolute bearing). ArduPilot runs the DO/condition items that
  follow a NAV item when that NAV item is complete (hold included), as the next NAV item
  starts (AP_Mission::advance_current_nav_cmd; seen on ArduCopter 4.7 SITL: "Mission: 8
  WP" then "Mission: 7 DigiCamCtrl"), a condition holding back the DO items after it.
  So the yaw for a row goes before its waypoint (it is turned on the way there). A
  capture row is then: waypoint (hold), CONDITION_YAW again, ``DO_DIGICAM_CONTROL``
  (shoot), and the same waypoint once more as the next NAV item, held for the time the
  whole turn from the previous row takes: the vehicle stays at the pose while the yaw
  condition completes and the camera fires (on a short leg the turn outlasts the hold).

A path that pitches the camera gets a gimbal item before every capture row's items:
after the previous row's items, so both autopilots turn the gimbal while flying there
(PX4 runs the DO items after a waypoint once it is done; ArduPilot as the next NAV item
starts). PX4: ``DO_GIMBAL_MANAGER_PITCHYAW`` (pitch from the horizon, yaw 0 in the
vehicle frame), after one ``DO_GIMBAL_MANAGER_CONFIGURE`` (-2, -2: the autopilot itself
takes primary control; its gimbal manager obeys PITCHYAW only from the controller, and in
a mission the navigator sends it). ArduPilot: ``DO_MOUNT_CONTROL`` (mode 2), which
AP_Mission keeps as float degrees; it would keep PITCHYAW's pitch as whole degrees.
Reading back, a gimbal item sets the pitch of the next camera item.

Both end with ``NAV_LAND`` at the last row when the vehicle config says ``land``.
Altitudes are relative to home (``GLOBAL_RELATIVE_ALT``), home being the take-off point
(``mission.frames.Alignment.for_path``). The command and frame numbers are MAVLink's
(common.xml), which these file formats store.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from mission.config import VehicleConfig
from mission.errors import InputError
from mission.frames import Alignment, wrap_pi
from mission.georef import Georef
from mission.path import MissionPath, PathRow

AUTOPILOTS = ("px4", "ardupilot")


class Command(IntEnum):
    """The MAV_CMD numbers used here."""

    NAV_WAYPOINT = 16
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    CONDITION_YAW = 115
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONTROL = 205
    DO_GIMBAL_MANAGER_PITCHYAW = 1000
    DO_GIMBAL_MANAGER_CONFIGURE = 1001
    IMAGE_START_CAPTURE = 2000


class Frame(IntEnum):
    """The MAV_FRAME numbers used here."""

    GLOBAL = 0  # altitude above mean sea level (or the georef's datum)
    MISSION = 2  # no coordinates (DO items)
    GLOBAL_RELATIVE_ALT = 3  # altitude above home


# A waypoint this close to the previous row is the same pose (ArduPilot's stay).
SAME_POSE_M = 1e-3
NAV_COMMANDS = frozenset({Command.NAV_WAYPOINT, Command.NAV_TAKEOFF, Command.NAV_LAND,
                          Command.NAV_RETURN_TO_LAUNCH})
CAMERA_COMMANDS = frozenset({Command.IMAGE_START_CAPTURE, Command.DO_DIGICAM_CONTROL})
GIMBAL_COMMANDS = frozenset({Command.DO_GIMBAL_MANAGER_PITCHYAW, Command.DO_MOUNT_CONTROL,
                             Command.DO_GIMBAL_MANAGER_CONFIGURE})
GIMBAL_PITCH_LOCK = 8  # GIMBAL_MANAGER_FLAGS_PITCH_LOCK: pitch from the horizon
MOUNT_MODE_MAVLINK_TARGETING = 2


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission item: params 1-7 as in MAV_CMD (5-7 are lat_deg, lon_deg, alt_m for
    NAV items); NaN where a param is unset."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]
    autocontinue: bool = True

    @property
    def lla(self) -> tuple[float, float, float]:
        """``(lat_deg, lon_deg, alt_m)`` of a NAV item."""
        return (self.params[4], self.params[5], self.params[6])


@dataclass(frozen=True, slots=True)
class MissionPlan:
    """A whole mission in WGS-84: home (the take-off point), items, and the geofence."""

    home_lla: tuple[float, float, float]
    items: tuple[MissionItem, ...]
    autopilot: str
    altitude_datum: str = "amsl"
    fence_latlon: tuple[tuple[float, float], ...] = ()
    cruise_speed_m_s: float = 1.0
    capture_tolerances_m: tuple[float | None, ...] = ()
    """path.csv's ``tolerance_m`` of each capture (camera item) in order; () if none has
    one. No MAVLink item holds it: the ``.plan`` keeps it beside the camera item."""


def _bearing_deg(georef: Georef, yaw_rad: float) -> float:
    return float(math.degrees(georef.bearing_rad(yaw_rad))) % 360.0


def _waypoint(lla: np.ndarray, rel_alt_m: float, hold_s: float, radius_m: float,
              yaw_deg: float) -> MissionItem:
    return MissionItem(Command.NAV_WAYPOINT, Frame.GLOBAL_RELATIVE_ALT,
                       (hold_s, radius_m, 0.0, yaw_deg, float(lla[0]), float(lla[1]),
                        rel_alt_m))


def _yaw_item(yaw_deg: float, rate_deg_s: float) -> MissionItem:
    # param3 0: the shortest way; param4 0: an absolute bearing.
    return MissionItem(Command.CONDITION_YAW, Frame.MISSION,
                       (yaw_deg, rate_deg_s, 0.0, 0.0, 0.0, 0.0, 0.0))


def _camera_item(autopilot: str, image_index: int) -> MissionItem:
    if autopilot == "px4":
        # param1 0: all cameras; param2 0 s interval; param3 1 image; param4 sequence number.
        return MissionItem(Command.IMAGE_START_CAPTURE, Frame.MISSION,
                           (0.0, 0.0, 1.0, float(image_index + 1), math.nan, math.nan,
                            math.nan))
    # params 1-4 session/zoom/focus unchanged (0); param5 1: shoot; param6 command id.
    return MissionItem(Command.DO_DIGICAM_CONTROL, Frame.MISSION,
                       (0.0, 0.0, 0.0, 0.0, 1.0, float(image_index + 1), 0.0))


def _gimbal_item(autopilot: str, pitch_rad: float) -> MissionItem:
    if autopilot == "px4":
        # param1 pitch (deg, up), param2 yaw 0 in the vehicle frame, rates 0 (an angle),
        # param5 flags, param7 all gimbals.
        return MissionItem(Command.DO_GIMBAL_MANAGER_PITCHYAW, Frame.MISSION,
                           (math.degrees(pitch_rad), 0.0, 0.0, 0.0, float(GIMBAL_PITCH_LOCK),
                            0.0, 0.0))
    # ArduPilot keeps a mission's PITCHYAW pitch as an int8 of whole degrees
    # (AP_Mission.h, gimbal_manager_pitchyaw_Command), DO_MOUNT_CONTROL's as a float.
    return MissionItem(Command.DO_MOUNT_CONTROL, Frame.MISSION,
                       (math.degrees(pitch_rad), 0.0, 0.0, 0.0, 0.0, 0.0,
                        float(MOUNT_MODE_MAVLINK_TARGETING)))


def _gimbal_control_item() -> MissionItem:
    # PX4 obeys PITCHYAW only from the sender in primary control; in a mission the
    # sender is the autopilot's navigator, and -2 is "the autopilot itself" there.
    return MissionItem(Command.DO_GIMBAL_MANAGER_CONFIGURE, Frame.MISSION,
                       (-2.0, -2.0, -1.0, -1.0, 0.0, 0.0, 0.0))


def acceptance_radius_m(vehicle: VehicleConfig, autopilot: str) -> float:
    """NAV_WAYPOINT's param2: how close the vehicle must come for the autopilot to call
    a waypoint reached and start its hold (then the camera item).

    PX4 (``MissionBlock::is_mission_item_reached_or_completed``) takes param2 for a
    multicopter when it is > 0 (else NAV_ACC_RAD), compares it with the horizontal
    distance of its position estimate, and latches the first sample inside. The estimate
    of a hovering PX4 wanders about 0.2 m (``expected_hover_error_m``): a radius below
    that is met only when the wander happens to pass the point. So PX4 gets the radius
    offboard mode arrives within, the larger of ``settle_position_m`` and
    ``expected_hover_error_m``; the hold that follows lets the vehicle settle on the
    pose. ArduPilot ignores param2 (WPNAV_RADIUS, set to ``settle_position_m``): its
    items carry that value, for a file to say what the vehicle does."""
    if autopilot == "px4":
        return max(vehicle.settle_position_m, vehicle.expected_hover_error_m)
    return vehicle.settle_position_m


def build_mission(path: MissionPath, vehicle: VehicleConfig, georef: Georef, autopilot: str,
                  fence_m: tuple[np.ndarray, np.ndarray] | None = None) -> MissionPlan:
    """The mission items that fly ``path`` (cloud frame) on ``autopilot``.

    ``fence_m`` is the flight volume's (min, max) corners in the cloud frame; the fence is
    its horizontal rectangle grown by ``vehicle.geofence_margin_m``.
    """
    if autopilot not in AUTOPILOTS:
        raise ValueError(f"unknown autopilot {autopilot!r}")
    rows = path.rows
    home_m = Alignment.for_path(rows[0].position_m, vehicle.takeoff_height_m, vehicle.origin_m,
                                vehicle.heading_rad).origin_m
    lla = georef.to_wgs84(np.array([home_m] + [r.position_m for r in rows]))
    home, lla = lla[0], lla[1:]
    rel = lla[:, 2] - home[2]
    radius = acceptance_radius_m(vehicle, autopilot)
    rate_deg_s = math.degrees(vehicle.max_yaw_rate_rad_s)
    px4 = autopilot == "px4"
    first_yaw = _bearing_deg(georef, rows[0].yaw_rad)
    # param4 of a take-off is its yaw on PX4; ArduPilot Copter ignores it (files keep it).
    # a path that pitches the camera points the gimbal before every capture: turned
    # while the vehicle flies there (the item runs when the previous row is done)
    pointed = any(rows[i].pitch_rad != 0.0 for i in path.captures)
    takeoff = MissionItem(Command.NAV_TAKEOFF, Frame.GLOBAL_RELATIVE_ALT,
                          (0.0, 0.0, 0.0, first_yaw, float(lla[0, 0]), float(lla[0, 1]),
                           float(rel[0])))
    items = [takeoff]
    if pointed and px4:
        items.append(_gimbal_control_item())
    if pointed and rows[0].capture:
        items.append(_gimbal_item(autopilot, rows[0].pitch_rad))  # runs once the take-off is done
    images = 0
    for i, row in enumerate(rows):
        yaw = _bearing_deg(georef, row.yaw_rad)
        if i > 0:
            if pointed and row.capture:
                items.append(_gimbal_item(autopilot, row.pitch_rad))
            if not px4:
                items.append(_yaw_item(yaw, rate_deg_s))
            items.append(_waypoint(lla[i], float(rel[i]), row.hold_s, radius,
                                   yaw if px4 else math.nan))
        if row.capture:
            if not px4:
                items.append(_yaw_item(yaw, rate_deg_s))
            items.append(_camera_item(autopilot, images))
            if not px4:
                previous = rows[i - 1].yaw_rad if i > 0 else row.yaw_rad
                turn_s = abs(wrap_pi(row.yaw_rad - previous)) / vehicle.max_yaw_rate_rad_s
                items.append(_waypoint(lla[i], float(rel[i]), math.ceil(turn_s + 0.5), radius,
                                       math.nan))
            images += 1
    if vehicle.end_action == "land":
        items.append(MissionItem(Command.NAV_LAND, Frame.GLOBAL_RELATIVE_ALT,
                                 (0.0, 0.0, 0.0, math.nan, float(lla[-1, 0]),
                                  float(lla[-1, 1]), 0.0)))
    fence: tuple[tuple[float, float], ...] = ()
    if fence_m is not None:
        lo = np.asarray(fence_m[0], dtype=float) - vehicle.geofence_margin_m
        hi = np.asarray(fence_m[1], dtype=float) + vehicle.geofence_margin_m
        corners = np.array([[lo[0], lo[1], home_m[2]], [hi[0], lo[1], home_m[2]],
                            [hi[0], hi[1], home_m[2]], [lo[0], hi[1], home_m[2]]])
        fence = tuple((float(a), float(b)) for a, b, _ in georef.to_wgs84(corners))
    tolerances = tuple(rows[i].tolerance_m for i in path.captures)
    return MissionPlan(home_lla=(float(home[0]), float(home[1]), float(home[2])),
                       items=tuple(items), autopilot=autopilot,
                       altitude_datum=georef.altitude_datum, fence_latlon=fence,
                       cruise_speed_m_s=vehicle.max_speed_h_m_s,
                       capture_tolerances_m=tolerances if any(
                           t is not None for t in tolerances) else ())


# --------------------------------------------------------------------------- and back

_NAMES = {16: "NAV_WAYPOINT", 20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND", 22: "NAV_TAKEOFF",
          115: "CONDITION_YAW", 203: "DO_DIGICAM_CONTROL", 2000: "IMAGE_START_CAPTURE",
          19: "NAV_LOITER_TIME", 177: "DO_JUMP", 178: "DO_CHANGE_SPEED", 195: "DO_SET_ROI_LOCATION",
          201: "DO_SET_ROI", 205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST",
          214: "DO_SET_CAM_TRIGG_INTERVAL", 1000: "DO_GIMBAL_MANAGER_PITCHYAW",
          1001: "DO_GIMBAL_MANAGER_CONFIGURE"}


def command_name(command: int) -> str:
    """``178 (DO_CHANGE_SPEED)`` for messages."""
    name = _NAMES.get(int(command))
    return f"{command} ({name})" if name else str(command)


def _unsupported(source: str, where: str, why: str) -> InputError:
    supported = ", ".join(command_name(c) for c in sorted(NAV_COMMANDS | CAMERA_COMMANDS
                                                           | GIMBAL_COMMANDS
                                                           | {Command.CONDITION_YAW}))
    return InputError(f"{source}: {where}: {why} (supported: {supported})")


def mission_path(plan: MissionPlan, georef: Georef, source: str,
                 labels: tuple[str, ...] | None = None) -> MissionPath:
    """The path (cloud frame) that ``plan``'s items fly; the inverse of ``build_mission``.

    Items outside the supported set, or used in ways a path cannot say (interval
    capture, relative yaw, a camera before any waypoint), are an ``InputError`` naming
    ``source`` and the item (``labels[i]``, default ``item i + 1``).
    """
    rows: list[list] = []  # [xyz, yaw, hold, capture, pitch, tolerance]
    tolerances = iter(plan.capture_tolerances_m)
    home_alt = plan.home_lla[2]
    pending_yaw: float | None = None  # ArduPilot's CONDITION_YAW, for the next waypoint
    pending_pitch = 0.0  # the gimbal item's pitch, for the next camera item
    after_camera = False  # ArduPilot: the waypoint after a camera item is the same pose
    for i, item in enumerate(plan.items):
        where = labels[i] if labels is not None else f"item {i + 1}"
        command, p = int(item.command), item.params
        if command in (Command.NAV_LAND, Command.NAV_RETURN_TO_LAUNCH):
            continue
        if command in (Command.NAV_WAYPOINT, Command.NAV_TAKEOFF):
            if item.frame == Frame.GLOBAL_RELATIVE_ALT:
                alt = home_alt + p[6]
            elif item.frame == Frame.GLOBAL:
                alt = p[6]
            else:
                raise _unsupported(source, where, f"command {command_name(command)} in frame "
                                   f"{item.frame} (only 0, absolute, and 3, relative to home)")
            if not all(math.isfinite(v) for v in (p[4], p[5], alt)):
                raise InputError(f"{source}: {where}: {command_name(command)} has no position")
            xyz = georef.from_wgs84(np.array([[p[4], p[5], alt]]))[0]
            yaw = (float(georef.yaw_from_bearing(math.radians(p[3])))
                   if math.isfinite(p[3]) else pending_yaw)
            pending_yaw = None
            if (after_camera and command == Command.NAV_WAYPOINT
                    and np.linalg.norm(xyz - rows[-1][0]) < SAME_POSE_M):
                after_camera = False
                continue  # ArduPilot's stay at the pose while the camera fires
            after_camera = False
            hold = p[0] if command == Command.NAV_WAYPOINT and math.isfinite(p[0]) else 0.0
            if yaw is None:
                yaw = rows[-1][1] if rows else 0.0
            rows.append([xyz, yaw, hold, False, 0.0, None])
        elif command == Command.CONDITION_YAW:
            if p[3] != 0:
                raise _unsupported(source, where, "CONDITION_YAW relative to the current yaw")
            pending_yaw = float(georef.yaw_from_bearing(math.radians(p[0])))
        elif command in CAMERA_COMMANDS:
            if command == Command.IMAGE_START_CAPTURE and p[2] != 1:
                raise _unsupported(source, where, f"IMAGE_START_CAPTURE of {p[2]:g} images "
                                   "(a path takes one image per pose)")
            if command == Command.DO_DIGICAM_CONTROL and p[4] != 1:
                raise _unsupported(source, where, "DO_DIGICAM_CONTROL without shoot (param5 1)")
            if not rows:
                raise InputError(f"{source}: {where}: a camera item before any waypoint")
            rows[-1][3] = True
            rows[-1][4] = pending_pitch
            rows[-1][5] = next(tolerances, None)
            after_camera = True
            pending_yaw = None
        elif command == Command.DO_GIMBAL_MANAGER_PITCHYAW:
            if not math.isfinite(p[0]) or (int(p[4]) & GIMBAL_PITCH_LOCK) == 0:
                raise _unsupported(source, where, "DO_GIMBAL_MANAGER_PITCHYAW without a pitch "
                                   "from the horizon (param1, flag PITCH_LOCK)")
            pending_pitch = math.radians(p[0])
        elif command == Command.DO_MOUNT_CONTROL:
            # mode 2, MAVLink targeting (ArduPilot stores no mode: it reads back as 0)
            if p[6] not in (0, MOUNT_MODE_MAVLINK_TARGETING) or not math.isfinite(p[0]):
                raise _unsupported(source, where, "DO_MOUNT_CONTROL not in mode 2 (MAVLink "
                                   "targeting) with a pitch in param1")
            pending_pitch = math.radians(p[0])
        elif command == Command.DO_GIMBAL_MANAGER_CONFIGURE:
            continue  # who controls the gimbal; the path does not say
        else:
            raise _unsupported(source, where, f"command {command_name(command)} is not "
                               "supported")
    if not rows:
        raise InputError(f"{source}: no waypoints")
    return MissionPath(tuple(PathRow(float(xyz[0]), float(xyz[1]), float(xyz[2]), float(yaw),
                                     float(hold), bool(capture), tolerance_m=tolerance,
                                     pitch_rad=float(pitch) if capture else 0.0)
                             for xyz, yaw, hold, capture, pitch, tolerance in rows), source)
