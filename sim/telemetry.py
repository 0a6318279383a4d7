"""Builds each telemetry message from the vehicle's estimated state.

Clients see the estimate (true pose plus optional noise) in every message; the true pose
goes only to the state log. Position messages stop while the estimate is invalid (before
it is ready and during a GPS glitch), as PX4 and ArduPilot stop publishing them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.autopilot import Autopilot
from sim.clock import SimClock
from sim.config import Home
from sim.estimate import HoverWander
from sim.kinematics import Battery, Multicopter
from sim.wire import mavlink

EARTH_RADIUS_M = 6378137.0
M = mavlink

SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_BATTERY)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
EKF_FLAGS_OK = 0x33F
"""EKF_STATUS_REPORT / ESTIMATOR_STATUS flags of the real ArduPilot SITL once it uses GPS:
attitude, velocities, relative and absolute position, predicted positions."""
EKF_FLAGS_NO_POSITION = 0xA7
"""Its flags before: attitude, velocities, vertical position, constant-position mode."""
ACCURACY_FLOOR_M = 0.05
VERTICAL_ACCURACY_SHARE = 0.25


@dataclass(frozen=True, slots=True)
class GlobalPoint:
    """A point as MAVLink carries it: degE7 and millimetres."""

    lat_e7: int
    lon_e7: int
    alt_msl_mm: int
    rel_alt_mm: int


def ned_to_global(home: Home, north_m: float, east_m: float, down_m: float) -> GlobalPoint:
    """Flat-earth conversion around home (fine over a few hundred metres)."""
    lat = home.lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = home.lon_deg + math.degrees(
        east_m / (EARTH_RADIUS_M * math.cos(math.radians(home.lat_deg))))
    return GlobalPoint(int(round(lat * 1e7)), int(round(lon * 1e7)),
                       int(round((home.alt_m - down_m) * 1000.0)), int(round(-down_m * 1000.0)))


def yaw_quaternion(yaw_rad: float) -> list[float]:
    """(w, x, y, z) of a level attitude with heading yaw_rad."""
    return [math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)]


class Telemetry:
    """One emitter per message id, all sent from the autopilot component."""

    def __init__(self, mav: mavlink.MAVLink, clock: SimClock, autopilot: Autopilot,
                 vehicle: Multicopter, battery: Battery, home: Home,
                 hover: HoverWander, gps_early_s: float = 0.0) -> None:
        self.mav = mav
        self.clock = clock
        self.ap = autopilot
        self.vehicle = vehicle
        self.battery = battery
        self.home = home
        self.hover = hover
        self.gps_early_s = gps_early_s
        """ArduPilot at boot: SYS_STATUS calls GPS healthy this long before EKF_STATUS_REPORT
        has an absolute position (the real SITL: about 31 s)."""

    def emitters(self) -> dict[int, object]:
        """msg id -> zero-argument sender (for the scheduler and REQUEST_MESSAGE)."""
        own = ({M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.estimator_status}
               if self.ap.flavour == "px4"
               else {M.MAVLINK_MSG_ID_EKF_STATUS_REPORT: self.ekf_status_report})
        return own | {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }

    def estimated_position(self) -> tuple[float, float, float]:
        """True position plus the estimate's error (metres, NED; sim/estimate.py)."""
        p = self.vehicle.pos
        if self.hover.active:
            n = self.hover.estimate_error(self.clock.now_s())
            return float(p[0] + n[0]), float(p[1] + n[1]), min(float(p[2] + n[2]), 0.0)
        return float(p[0]), float(p[1]), float(p[2])

    def estimated_velocity(self) -> np.ndarray:
        """(3,) true velocity plus the estimate's velocity error (m/s, NED)."""
        if self.hover.active:
            return self.vehicle.vel + self.hover.velocity_error(self.clock.now_s())
        return self.vehicle.vel

    def gps_healthy(self) -> bool:
        """SYS_STATUS's GPS bit: the estimate's validity, or earlier by gps_early_s."""
        if self.ap.estimate_ok():
            return True
        t = self.clock.now_s()
        return (self.gps_early_s > 0 and t >= self.ap.timing.estimate_ready_s - self.gps_early_s
                and not any(w.contains(t) for w in self.ap.timing.gps_glitches))

    def estimator_status(self) -> None:
        """PX4's ESTIMATOR_STATUS: position flags and the estimator's own accuracy (m)."""
        ok = self.ap.estimate_ok()
        flags = EKF_FLAGS_OK if ok else EKF_FLAGS_NO_POSITION
        acc = max(self.hover.model.accuracy_m, ACCURACY_FLOOR_M)
        self.mav.estimator_status_send(int(self.clock.now_s() * 1e6), flags, 0.1, 0.1, 0.1,
                                       0.1, 0.1, 0.1, acc if ok else 999.0,
                                       acc * VERTICAL_ACCURACY_SHARE if ok else 999.0)

    def ekf_status_report(self) -> None:
        """ArduPilot's EKF_STATUS_REPORT: absolute position only once the estimate is ok."""
        ok = self.ap.estimate_ok()
        variance = min(1.0, (max(self.hover.model.accuracy_m, ACCURACY_FLOOR_M) / 1.0) ** 2)
        self.mav.ekf_status_report_send(EKF_FLAGS_OK if ok else EKF_FLAGS_NO_POSITION,
                                        0.01, 0.01, variance if ok else 1.0, 0.01, 0.01)

    def heartbeat(self) -> None:
        """1 Hz from compid 1: type quadrotor, the flavour's autopilot id and custom mode."""
        ap = self.ap
        self.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, ap.autopilot_type, ap.base_mode(),
                                ap.custom_mode(), ap.system_status())

    def sys_status(self) -> None:
        """Sensor health (GPS bit follows the estimate) and the battery fallback."""
        ok = self.ap.estimate_ok()
        health = SENSORS if self.gps_healthy() else SENSORS & ~M.MAV_SYS_STATUS_SENSOR_GPS
        health |= M.MAV_SYS_STATUS_GEOFENCE  # healthy = not breached (MAVProxy reads this)
        if ok and not self.ap.armed:
            health |= PREARM
        present = SENSORS | PREARM
        b = self.battery
        self.mav.sys_status_send(present, present, health, 250,
                                 int(b.voltage_v() * 1000), int(b.current_a * 100), b.percent(),
                                 0, 0, 0, 0, 0, 0)

    def battery_status(self) -> None:
        """Pack voltage as four cells, current and remaining percent."""
        b = self.battery
        cell_mv = int(b.voltage_v() * 1000 / 4)
        voltages = [cell_mv] * 4 + [65535] * 6
        self.mav.battery_status_send(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                                     2500, voltages, int(b.current_a * 100), -1, -1, b.percent())

    def local_position_ned(self) -> None:
        """Estimated position and true velocity, local NED from home."""
        if not self.ap.estimate_ok():
            return
        n, e, d = self.estimated_position()
        v = self.estimated_velocity()
        self.mav.local_position_ned_send(self.clock.time_boot_ms(), n, e, d,
                                         float(v[0]), float(v[1]), float(v[2]))

    def global_position_int(self) -> None:
        """Estimated position as lat/lon/alt around the configured home."""
        if not self.ap.estimate_ok():
            return
        n, e, d = self.estimated_position()
        g = ned_to_global(self.home, n, e, d)
        v = self.estimated_velocity()
        hdg = int(round(math.degrees(self.vehicle.yaw_rad) % 360.0 * 100)) % 36000
        self.mav.global_position_int_send(self.clock.time_boot_ms(), g.lat_e7, g.lon_e7,
                                          g.alt_msl_mm, g.rel_alt_mm, int(v[0] * 100),
                                          int(v[1] * 100), int(v[2] * 100), hdg)

    def attitude(self) -> None:
        """Level attitude with the current heading and yaw rate."""
        v = self.vehicle
        self.mav.attitude_send(self.clock.time_boot_ms(), 0.0, 0.0, v.yaw_rad, 0.0, 0.0,
                               v.yaw_rate_rad_s)

    def extended_sys_state(self) -> None:
        """Landed state (ground, takeoff, air, landing)."""
        self.mav.extended_sys_state_send(M.MAV_VTOL_STATE_UNDEFINED, self.ap.landed_state())

    def gps_raw_int(self) -> None:
        """3D fix once the estimate is ready, no fix before and in a glitch."""
        ok = self.ap.estimate_ok()
        n, e, d = self.estimated_position()
        g = ned_to_global(self.home, n, e, d)
        v = self.vehicle.vel
        speed_cm_s = int(math.hypot(float(v[0]), float(v[1])) * 100)
        self.mav.gps_raw_int_send(int(self.clock.now_s() * 1e6),
                                  M.GPS_FIX_TYPE_3D_FIX if ok else M.GPS_FIX_TYPE_NO_FIX,
                                  g.lat_e7 if ok else 0, g.lon_e7 if ok else 0,
                                  g.alt_msl_mm if ok else 0, 80 if ok else 9999,
                                  120 if ok else 9999, speed_cm_s, 65535, 14 if ok else 3)

    def home_position(self) -> None:
        """Home, once the first position fix exists."""
        if not self.ap.estimate_ok() and self.clock.now_s() < self.ap.timing.estimate_ready_s:
            return  # no home before the first position fix
        g = ned_to_global(self.home, 0.0, 0.0, 0.0)
        self.mav.home_position_send(g.lat_e7, g.lon_e7, g.alt_msl_mm, 0.0, 0.0, 0.0,
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                    int(self.clock.now_s() * 1e6))

    def vfr_hud(self) -> None:
        """Speeds, heading, altitude and climb rate for ground-station HUDs."""
        v = self.vehicle
        ground = math.hypot(float(v.vel[0]), float(v.vel[1]))
        hdg = int(math.degrees(v.yaw_rad) % 360.0)
        self.mav.vfr_hud_send(ground, ground, hdg, 50 if self.ap.armed else 0,
                              self.home.alt_m - float(v.pos[2]), -float(v.vel[2]))

    def autopilot_version(self) -> None:
        """Sent on request only: capabilities decide MAVSDK's and QGC's protocol choices."""
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        if self.ap.flavour == "px4":
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            version = (1 << 24) | (15 << 16) | (0 << 8) | 255
        else:
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            version = (4 << 24) | (6 << 16) | (0 << 8) | 255
        self.mav.autopilot_version_send(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                        0x26AC, 0x0011, 0x5349_4D00_0000_0001)
