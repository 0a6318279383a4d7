"""Parameters a ground station reads and writes, per flavour, with MAVLink's two encodings.

PX4 packs INT32 values byte-wise into PARAM_VALUE.param_value; ArduPilot casts them to float
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE vs _C_CAST in AUTOPILOT_VERSION). Some values
drive the simulated autopilot (takeoff altitude, offboard-loss timeout, disarm delays).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from sim.config import VehicleLimits
from sim.wire import mavlink

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True, slots=True)
class ParamValue:
    """One parameter as it goes on the wire (before encoding)."""

    name: str
    value: float
    param_type: int


def _px4_defaults(limits: VehicleLimits, trigger: bool) -> list[tuple[str, float, int]]:
    return [
        ("MAV_SYS_ID", 1, INT32),
        ("MAV_COMP_ID", 1, INT32),
        ("SYS_AUTOSTART", 4001, INT32),
        ("MIS_TAKEOFF_ALT", 2.5, REAL32),
        ("COM_OF_LOSS_T", 1.0, REAL32),
        ("COM_OBL_RC_ACT", 5, INT32),
        ("COM_RCL_EXCEPT", 4, INT32),
        ("COM_DISARM_PRFLT", 10.0, REAL32),
        ("COM_DISARM_LAND", 2.0, REAL32),
        ("COM_DL_LOSS_T", 10, INT32),
        ("NAV_DLL_ACT", 0, INT32),
        ("NAV_ACC_RAD", 2.0, REAL32),
        ("NAV_MC_ALT_RAD", 0.8, REAL32),  # a waypoint's height acceptance (multicopter)
        ("RTL_RETURN_ALT", 10.0, REAL32),
        ("MPC_XY_VEL_MAX", limits.max_speed_h_m_s, REAL32),
        ("MPC_Z_VEL_MAX_UP", limits.max_speed_v_m_s, REAL32),
        ("MPC_Z_VEL_MAX_DN", limits.max_speed_v_m_s, REAL32),
        ("MPC_ACC_HOR", limits.max_accel_m_s2, REAL32),
        ("MPC_YAWRAUTO_MAX", math.degrees(limits.max_yaw_rate_rad_s), REAL32),
        ("MPC_LAND_SPEED", 0.5, REAL32),
        # The real SITL's camera trigger: off at factory (TRIG_MODE 0, TRIG_INTERFACE 3 =
        # MAVLink); 4 (distance/command) with --px4-camera trigger. With the default MAVLink
        # camera component it stays off (a client finds the component instead).
        ("TRIG_MODE", 4 if trigger else 0, INT32),
        ("TRIG_INTERFACE", 3, INT32),
    ]


def _ardupilot_defaults(limits: VehicleLimits, camera: bool) -> list[tuple[str, float, int]]:
    return [
        ("SYSID_THISMAV", 1, INT32),
        ("SYSID_MYGCS", 255, INT32),
        ("FRAME_CLASS", 1, INT32),
        ("ARMING_CHECK", 1, INT32),
        ("DISARM_DELAY", 10, INT32),
        ("GUID_TIMEOUT", 3.0, REAL32),
        ("FS_GCS_ENABLE", 5, INT32),
        ("FS_GCS_TIMEOUT", 5.0, REAL32),
        ("PILOT_TKOFF_ALT", 0.0, REAL32),
        ("RTL_ALT", 1500, INT32),
        ("LAND_SPEED", 50, INT32),
        ("CAM1_TYPE", 1 if camera else 0, INT32),  # 1 servo/relay; 0 none (factory)
        ("WPNAV_SPEED", round(limits.max_speed_h_m_s * 100.0), REAL32),
        ("WPNAV_SPEED_UP", round(limits.max_speed_v_m_s * 100.0), REAL32),
        ("WPNAV_SPEED_DN", round(limits.max_speed_v_m_s * 100.0), REAL32),
        ("WPNAV_ACCEL", round(limits.max_accel_m_s2 * 100.0), REAL32),
        ("ATC_RATE_Y_MAX", math.degrees(limits.max_yaw_rate_rad_s), REAL32),
        ("WPNAV_RADIUS", 200.0, REAL32),  # cm: a mission waypoint counts as reached
        ("FS_OPTIONS", 0, INT32),  # bit 1 (2): continue AUTO on GCS failsafe
    ]


class ParamStore:
    """Ordered name -> value store; order gives param_index."""

    def __init__(self, flavour: str, limits: VehicleLimits, camera: bool = True,
                 trigger: bool = False,
                 extra: list[tuple[str, float, bool]] | None = None,
                 absent: tuple[str, ...] = (), read_only: tuple[str, ...] = ()) -> None:
        """``absent``: names this firmware lacks (an older build): not listed, a read or
        set of them goes unanswered, as both autopilots ignore a name they do not know.
        ``read_only``: names a PARAM_SET cannot change (``set_from_wire`` gives None; the
        vehicle answers with the unchanged value, as ArduPilot's "Param write denied")."""
        self.bytewise = flavour == "px4"
        rows = (_px4_defaults(limits, camera and trigger) if self.bytewise
                else _ardupilot_defaults(limits, camera))
        rows += [(name, value, INT32 if is_int else REAL32)
                 for name, value, is_int in extra or ()]  # e.g. the gimbal's (informational)
        rows = [row for row in rows if row[0] not in absent]
        self.read_only = frozenset(read_only)
        self._names = [name for name, _, _ in rows]
        self._values = {name: (float(value), ptype) for name, value, ptype in rows}

    def __len__(self) -> int:
        return len(self._names)

    def get(self, name: str) -> float:
        """Current value as a Python float (ints are exact)."""
        return self._values[name][0]

    def index_of(self, name: str) -> int:
        """param_index of `name`, or -1 if unknown."""
        try:
            return self._names.index(name)
        except ValueError:
            return -1

    def by_index(self, index: int) -> ParamValue | None:
        """The parameter at `index`, or None."""
        if 0 <= index < len(self._names):
            name = self._names[index]
            value, ptype = self._values[name]
            return ParamValue(name, value, ptype)
        return None

    def by_name(self, name: str) -> ParamValue | None:
        """The parameter called `name`, or None."""
        if name in self._values:
            value, ptype = self._values[name]
            return ParamValue(name, value, ptype)
        return None

    def encode(self, param: ParamValue) -> float:
        """The float that goes into PARAM_VALUE.param_value."""
        if param.param_type == INT32 and self.bytewise:
            return struct.unpack("<f", struct.pack("<i", int(param.value)))[0]
        return float(param.value)

    def set_from_wire(self, name: str, wire_value: float, wire_type: int) -> ParamValue | None:
        """Apply a PARAM_SET; None if the name is unknown or read-only, or the value is not
        usable."""
        if name not in self._values or name in self.read_only:
            return None
        _, ptype = self._values[name]
        if ptype == INT32:
            if self.bytewise and wire_type in (INT32, mavlink.MAV_PARAM_TYPE_UINT32,
                                               mavlink.MAV_PARAM_TYPE_INT16,
                                               mavlink.MAV_PARAM_TYPE_UINT8,
                                               mavlink.MAV_PARAM_TYPE_INT8,
                                               mavlink.MAV_PARAM_TYPE_UINT16):
                value = float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
            else:
                if not math.isfinite(wire_value):
                    return None
                value = float(round(wire_value))
        else:
            if not math.isfinite(wire_value):
                return None
            value = float(wire_value)
        self._values[name] = (value, ptype)
        return ParamValue(name, value, ptype)
