"""The mission protocol and the mission engine of both flavours (MAVLINK_NOTES section 6).

Transfer (mavlink.io services/mission): upload MISSION_COUNT -> MISSION_REQUEST_INT per
seq (re-requested after REQUEST_TIMEOUT_S, out-of-order items re-requested) -> MISSION_ACK;
download MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_ITEM_INT per request; COUNT 0
or MISSION_CLEAR_ALL clears; MISSION_SET_CURRENT or DO_SET_MISSION_CURRENT sets the
current item. Each item is checked as it arrives, as PX4 and ArduPilot do: an unknown
command is MAV_MISSION_UNSUPPORTED, a local frame MAV_MISSION_UNSUPPORTED_FRAME, and the
transfer ends there. PX4 uploads into a spare buffer, so its old mission survives a
failed upload; ArduPilot writes items as they come, so a failed upload leaves the items
received so far (the client must clear it). ArduPilot keeps home in seq 0: an uploaded
item 0 is replaced by home, a download returns home there, and the mission starts at 1.

Execution runs in PX4's MISSION or ArduPilot's AUTO mode while armed. PX4 runs items in
order: a NAV item until reached and its hold has passed, then the DO items after it.
ArduPilot runs the DO/condition items after a NAV item once that NAV item is complete,
as the next NAV item starts (AP_Mission::advance_current_nav_cmd), one after the other,
CONDITION_YAW holding back the next until the yaw is reached; the next NAV item's
completion drops what is still pending. Both send MISSION_ITEM_REACHED per NAV item and
MISSION_CURRENT on change (and as a stream, sim.streams). A lost link does not stop a mission (PX4's
NAV_DLL_ACT is 0; ArduPilot's GCS failsafe spares AUTO when FS_OPTIONS bit 1 is set).
Simplified: no WP_YAW_BEHAVIOR (a waypoint keeps the last commanded yaw), no DO_JUMP.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim.autopilot import Autopilot
from sim.camera import Camera
from sim.config import Home
from sim.gimbal_manager import GimbalManager
from sim.kinematics import Multicopter, Target, wrap_pi
from sim.telemetry import EARTH_RADIUS_M
from sim.wire import mavlink

M = mavlink
REQUEST_TIMEOUT_S = 0.5
"""Re-request an item not received after this long (PX4's timeout is similar)."""
REQUEST_TRIES = 10
"""Then the upload is abandoned with MAV_MISSION_OPERATION_CANCELLED."""
TAKEOFF_REACHED_M = 0.15
YAW_REACHED_RAD = math.radians(2.0)
PX4_YAW_ACCEPT_RAD = math.radians(12.0)
"""PX4's MIS_YAW_ERR default: a waypoint with a yaw is reached within this heading error."""

NAV = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
       M.MAV_CMD_NAV_RETURN_TO_LAUNCH}
CAMERA = {M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_DO_DIGICAM_CONTROL}
GIMBAL = {
    "px4": {M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
            M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE},
    "ardupilot": {M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW},
}
"""Gimbal items each mission engine runs (PX4 navigator, ArduPilot AP_Mission)."""
SUPPORTED = {
    "px4": NAV | CAMERA | GIMBAL["px4"] | {M.MAV_CMD_DO_CHANGE_SPEED},
    "ardupilot": NAV | CAMERA | GIMBAL["ardupilot"] | {M.MAV_CMD_CONDITION_YAW,
                                                       M.MAV_CMD_DO_CHANGE_SPEED},
}
GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
RELATIVE_FRAMES = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
FS_OPTIONS_CONTINUE_AUTO_ON_GCS_LOSS = 2


@dataclass(frozen=True, slots=True)
class Item:
    """One stored mission item, as MISSION_ITEM_INT carries it (x, y in degE7)."""

    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float
    autocontinue: int = 1


@dataclass(slots=True)
class _Upload:
    partner: tuple[int, int]
    count: int
    items: list[Item]
    last_request_s: float
    tries: int = 0


class MissionServer:
    """Mission storage, transfer and execution for one simulated autopilot."""

    commands = (M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_SET_MISSION_CURRENT)

    def __init__(self, flavour: str, mav: M.MAVLink, autopilot: Autopilot,
                 vehicle: Multicopter, camera: Camera, home: Home,
                 event: Callable[..., None], capacity: int = 0,
                 gimbal: GimbalManager | None = None,
                 estimate: Callable[[], tuple[float, float, float]] | None = None) -> None:
        """``estimate``: the position estimate (NED m) PX4's waypoints are judged on, as
        its navigator judges its own estimate; the true position without it. (The
        ArduPilot flavour keeps judging the true position, as it always has.)"""
        self.flavour = flavour
        self.estimate = estimate or (lambda: tuple(float(c) for c in vehicle.pos))
        self.gimbal = gimbal
        self.capacity = capacity  # items the vehicle can store (0: no limit)
        self.mav = mav
        self.ap = autopilot
        self.vehicle = vehicle
        self.camera = camera
        self.home = home
        self._event = event
        self.items: list[Item] = [self._home_item()] if flavour == "ardupilot" else []
        self.current = self._first()
        self._upload: _Upload | None = None
        self._sent_current = self.current
        self._started = -1  # index of the NAV item being flown
        self._reached_at_s: float | None = None
        self._dos: list[int] = []  # ArduPilot: DO items of the current NAV item, pending
        self._yaw_rad: float | None = None
        self.complete = False
        self.reached: list[int] = []

    # ------------------------------------------------------------------ storage

    def _first(self) -> int:
        return 1 if self.flavour == "ardupilot" else 0

    def has_mission(self) -> bool:
        """Something to fly (ArduPilot's home alone is no mission)."""
        return len(self.items) > self._first()

    def _home_item(self) -> Item:
        return Item(M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0),
                    int(round(self.home.lat_deg * 1e7)), int(round(self.home.lon_deg * 1e7)),
                    self.home.alt_m)

    def _check(self, item: Item) -> int:
        """MAV_MISSION_RESULT for one received item."""
        if item.command not in SUPPORTED[self.flavour]:
            return M.MAV_MISSION_UNSUPPORTED
        if item.command in NAV and item.command != M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if item.frame not in GLOBAL_FRAMES | RELATIVE_FRAMES:
                return M.MAV_MISSION_UNSUPPORTED_FRAME
            if abs(item.x) > 900_000_000:
                return M.MAV_MISSION_INVALID_PARAM5_X
            if abs(item.y) > 1_800_000_000:
                return M.MAV_MISSION_INVALID_PARAM6_Y
        return M.MAV_MISSION_ACCEPTED

    def _set_items(self, items: list[Item]) -> None:
        if self.flavour == "ardupilot":  # home stays in seq 0, even when cleared
            items = [self._home_item()] + items[1:]
        self.items = items
        self.current = self._first()
        self._started = -1
        self._dos = []
        self.complete = False
        self._event("mission_stored", count=len(items))

    # ------------------------------------------------------------------ protocol

    def handle(self, msg: M.MAVLink_message, now_s: float) -> bool:
        """Serve one mission-protocol message; False if ``msg`` is not one."""
        kind = msg.get_type()
        if not kind.startswith("MISSION_"):
            return False
        mission_type = getattr(msg, "mission_type", 0)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_ACK":
            return True  # the end of a download
        if mission_type != M.MAV_MISSION_TYPE_MISSION:
            if kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL", "MISSION_REQUEST_LIST"):
                self.mav.mission_ack_send(*src, M.MAV_MISSION_UNSUPPORTED, mission_type)
            return True
        if kind == "MISSION_COUNT":
            self._begin_upload(src, msg.count, now_s)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(src, msg, kind == "MISSION_ITEM_INT", now_s)
        elif kind == "MISSION_REQUEST_LIST":
            self.mav.mission_count_send(*src, len(self.items), mission_type)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._send_item(src, msg.seq)
        elif kind == "MISSION_CLEAR_ALL":
            if self.flavour == "ardupilot" and self._running():
                self.mav.mission_ack_send(*src, M.MAV_MISSION_ERROR, mission_type)
            else:
                self._set_items([])
                self.mav.mission_ack_send(*src, M.MAV_MISSION_ACCEPTED, mission_type)
        elif kind == "MISSION_SET_CURRENT":
            self.set_current(msg.seq)
        return True

    def _begin_upload(self, src: tuple[int, int], count: int, now_s: float) -> None:
        if count == 0:
            self._upload = None
            self._set_items([])
            self.mav.mission_ack_send(*src, M.MAV_MISSION_ACCEPTED, 0)
            return
        if self.capacity and count > self.capacity:
            self._event("mission_upload_refused", count=count, result=M.MAV_MISSION_NO_SPACE)
            self.mav.mission_ack_send(*src, M.MAV_MISSION_NO_SPACE, 0)
            return
        self._upload = _Upload(src, count, [], now_s)
        self._event("mission_upload", count=count)
        self.mav.mission_request_int_send(*src, 0, 0)

    def _item(self, src: tuple[int, int], msg: M.MAVLink_message, is_int: bool,
              now_s: float) -> None:
        up = self._upload
        if up is None or src != up.partner:
            return
        expected = len(up.items)
        if msg.seq != expected:
            # A duplicate or a skip: ask again for the one we need.
            self.mav.mission_request_int_send(*src, expected, 0)
            up.last_request_s = now_s
            return
        x, y = (msg.x, msg.y) if is_int else (int(round(msg.x * 1e7)), int(round(msg.y * 1e7)))
        item = Item(msg.frame, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4),
                    x, y, msg.z, msg.autocontinue)
        result = self._check(item)
        if result != M.MAV_MISSION_ACCEPTED:
            self._event("mission_upload_refused", seq=msg.seq, command=msg.command,
                        result=result)
            if self.flavour == "ardupilot":
                self._set_items(up.items)  # not atomic: what arrived stays
            self._upload = None
            self.mav.mission_ack_send(*src, result, 0)
            return
        up.items.append(item)
        up.tries = 0
        up.last_request_s = now_s
        if len(up.items) < up.count:
            self.mav.mission_request_int_send(*src, len(up.items), 0)
            return
        self._upload = None
        self._set_items(up.items)
        self.mav.mission_ack_send(*src, M.MAV_MISSION_ACCEPTED, 0)

    def _send_item(self, src: tuple[int, int], seq: int) -> None:
        if not 0 <= seq < len(self.items):
            self.mav.mission_ack_send(*src, M.MAV_MISSION_INVALID_SEQUENCE, 0)
            return
        it = self.items[seq]
        self.mav.mission_item_int_send(*src, seq, it.frame, it.command,
                                       int(seq == self.current), it.autocontinue, *it.params,
                                       it.x, it.y, it.z, 0)

    def command(self, command: int, params: tuple[float, ...]) -> int:
        """MAV_CMD_MISSION_START / DO_SET_MISSION_CURRENT: a MAV_RESULT."""
        if not self.has_mission():
            return M.MAV_RESULT_DENIED
        if command == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = int(params[0]) if math.isfinite(params[0]) else -1
            return M.MAV_RESULT_ACCEPTED if self.set_current(seq) else M.MAV_RESULT_DENIED
        first = int(params[0]) if math.isfinite(params[0]) and params[0] > 0 else None
        if first is not None:
            self.set_current(first)
        return M.MAV_RESULT_ACCEPTED if self.ap.start_mission() else M.MAV_RESULT_DENIED

    def set_current(self, seq: int) -> bool:
        """Fly ``seq`` next; False (and nothing changes) if there is no such item."""
        if not self._first() <= seq < len(self.items):
            return False
        self.current = seq
        self._started = -1
        self._dos = []
        self.complete = False
        self.send_current()
        return True

    def send_current(self) -> None:
        """MISSION_CURRENT (streamed, and sent whenever the current item changes)."""
        state = (M.MISSION_STATE_NO_MISSION if not self.has_mission() else
                 M.MISSION_STATE_COMPLETE if self.complete else
                 M.MISSION_STATE_ACTIVE if self._running() else M.MISSION_STATE_NOT_STARTED)
        self.mav.mission_current_send(self.current, len(self.items), state,
                                      int(self._running()))
        self._sent_current = self.current

    # ------------------------------------------------------------------ execution

    def _running(self) -> bool:
        return self.ap.armed and self.ap.mode in ("MISSION", "AUTO") and self.has_mission()

    def update(self, now_s: float) -> None:
        """Transfer timeouts, MISSION_CURRENT, and one step of the mission."""
        up = self._upload
        if up is not None and now_s - up.last_request_s >= REQUEST_TIMEOUT_S:
            up.tries += 1
            if up.tries > REQUEST_TRIES:
                self._upload = None
                self.mav.mission_ack_send(*up.partner, M.MAV_MISSION_OPERATION_CANCELLED, 0)
            else:
                self.mav.mission_request_int_send(*up.partner, len(up.items), 0)
                up.last_request_s = now_s
        if self._running() and not self.complete:
            self._step(now_s)
        if self.current != self._sent_current:
            self.send_current()

    def _target(self, it: Item, yaw_rad: float | None) -> Target:
        h = self.home
        north = math.radians(it.x / 1e7 - h.lat_deg) * EARTH_RADIUS_M
        east = (math.radians(it.y / 1e7 - h.lon_deg) * EARTH_RADIUS_M
                * math.cos(math.radians(h.lat_deg)))
        up = it.z if it.frame in RELATIVE_FRAMES else it.z - h.alt_m
        if it.x == 0 and it.y == 0:
            north, east = float(self.vehicle.pos[0]), float(self.vehicle.pos[1])
        return Target(north, east, min(-up, 0.0), yaw_rad)

    def _radius_m(self, it: Item) -> float:
        if self.flavour == "px4":
            return it.params[1] if it.params[1] > 0 else self.ap.params.get("NAV_ACC_RAD")
        return self.ap.params.get("WPNAV_RADIUS") / 100.0

    def _start_nav(self, index: int) -> None:
        it = self.items[index]
        self._started = index
        self._reached_at_s = None
        v = self.vehicle
        if it.command == M.MAV_CMD_NAV_LAND:
            self.ap.mission_land()
        elif it.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.ap.mission_rtl()
        else:
            yaw = self._yaw_rad
            if self.flavour == "px4" and math.isfinite(it.params[3]):
                yaw = wrap_pi(math.radians(it.params[3]))
            target = self._target(it, yaw)
            if it.command == M.MAV_CMD_NAV_TAKEOFF and v.on_ground:
                target = Target(float(v.pos[0]), float(v.pos[1]), target.down_m, yaw)
            v.set_target(target, restart_lag=it.command == M.MAV_CMD_NAV_TAKEOFF)
        self._event("mission_item", seq=index, command=it.command)
        if self.flavour == "ardupilot":  # the DO items after the NAV item just completed
            self._dos = []
            for j in range(index - 1, self._first() - 1, -1):
                if self.items[j].command in NAV:
                    break
                self._dos.insert(0, j)

    def _nav_done(self, it: Item, now_s: float) -> bool:
        v = self.vehicle
        if it.command in (M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return v.on_ground
        t = v.target
        if t is None:
            return False
        if it.command == M.MAV_CMD_NAV_TAKEOFF:
            return abs(float(v.pos[2]) - t.down_m) < TAKEOFF_REACHED_M
        if self._reached_at_s is None:
            if self.flavour == "px4":  # MissionBlock: its estimate, horizontally within
                n, e, d = self.estimate()  # the radius and within NAV_MC_ALT_RAD in height
                if (math.hypot(n - t.north_m, e - t.east_m) > self._radius_m(it)
                        or abs(d - t.down_m) > self.ap.params.get("NAV_MC_ALT_RAD")):
                    return False
            elif math.dist((float(v.pos[0]), float(v.pos[1]), float(v.pos[2])),
                           (t.north_m, t.east_m, t.down_m)) > self._radius_m(it):
                return False  # AC_WPNav: the 3D distance to the destination
            if (self.flavour == "px4" and t.yaw_rad is not None
                    and abs(wrap_pi(v.yaw_rad - t.yaw_rad)) > PX4_YAW_ACCEPT_RAD):
                return False  # PX4 waits for the heading too (MIS_YAW_ERR)
            self._reached_at_s = now_s
        hold_s = it.params[0] if math.isfinite(it.params[0]) else 0.0
        return now_s - self._reached_at_s >= hold_s

    def _do(self, index: int) -> bool:
        """Run a DO/condition item; True once it is finished."""
        it = self.items[index]
        if it.command == M.MAV_CMD_CONDITION_YAW:
            yaw = wrap_pi(math.radians(it.params[0]))
            if self._yaw_rad != yaw:
                self._yaw_rad = yaw
                t = self.vehicle.target
                if t is not None:
                    self.vehicle.set_target(Target(t.north_m, t.east_m, t.down_m, yaw, t.land))
            return abs(wrap_pi(self.vehicle.yaw_rad - yaw)) < YAW_REACHED_RAD
        params = (*it.params, float(it.x), float(it.y), it.z)
        if it.command in CAMERA:
            result, after = self.camera.command(it.command, params)
            self._event("mission_camera", seq=index, result=result)
            if after is not None:
                after()
        elif it.command in GIMBAL[self.flavour] and self.gimbal is not None:
            # At once, as any DO item: the next item does not wait for the gimbal to arrive.
            result = self.gimbal.mission_command(it.command, params)
            self._event("mission_gimbal", seq=index, result=result)
        return True

    def _step(self, now_s: float) -> None:
        if self.flavour == "ardupilot":
            self._step_ardupilot(now_s)
        else:
            self._step_px4(now_s)

    def _reached(self, index: int) -> None:
        self.reached.append(index)
        self.mav.mission_item_reached_send(index)

    def _advance(self, index: int) -> None:
        if index >= len(self.items):
            self.complete = True
            self._event("mission_complete")
            self.send_current()
            return
        self.current = index

    def _step_px4(self, now_s: float) -> None:
        while not self.complete:
            it = self.items[self.current]
            if it.command not in NAV:
                self._do(self.current)
                self._advance(self.current + 1)
                continue
            if self._started != self.current:
                self._start_nav(self.current)
            if not self._nav_done(it, now_s):
                return
            self._reached(self.current)
            self._advance(self.current + 1)

    def _step_ardupilot(self, now_s: float) -> None:
        while not self.complete:
            while self.current < len(self.items) and self.items[self.current].command not in NAV:
                self.current += 1  # set current on a DO item: ArduPilot flies the next NAV
            if self.current >= len(self.items):
                self._advance(self.current)
                return
            if self._started != self.current:
                self._start_nav(self.current)
            while self._dos and self._do(self._dos[0]):
                self._dos.pop(0)
            if not self._nav_done(self.items[self.current], now_s):
                return
            self._reached(self.current)
            self._advance(self.current + 1)
