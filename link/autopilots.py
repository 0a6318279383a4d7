"""What differs between PX4 and ArduPilot Copter: mode numbers and command sequences.

PX4 packs its mode into ``custom_mode`` as ``main << 16 | sub << 24``
(``px4_custom_mode.h``); DO_SET_MODE takes (base flags, main, sub). ArduPilot's
``custom_mode`` is the Copter mode number; DO_SET_MODE takes (base flags, number). In
both, base flag 1 (custom mode enabled) must be set.

Control mode: PX4 OFFBOARD (position setpoints stream before the switch), ArduPilot
GUIDED (position targets are only processed there). Hold: PX4 AUTO.LOITER, ArduPilot
LOITER (GUIDED with a fixed target also holds). Land: PX4 AUTO.LAND, ArduPilot LAND.
"""

from __future__ import annotations

from dataclasses import dataclass

from link import wire
from link.commands import Commander, Params, params

_CUSTOM_MODE_ENABLED = 1.0  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_SAFETY_ARMED = 128.0  # MAV_MODE_FLAG_SAFETY_ARMED, MAVSDK ORs it in when armed


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@dataclass(frozen=True, slots=True)
class Flavour:
    """One autopilot's modes and habits."""

    name: str
    modes: dict[str, int]  # our name -> custom_mode
    control_mode: str  # where position setpoints are flown
    hold_mode: str
    land_mode: str
    stream_before_control: bool  # PX4: setpoints must flow before OFFBOARD
    arm_in_control_mode: bool  # PX4: switch to OFFBOARD, then arm; ArduPilot: GUIDED, arm
    takeoff_command: bool  # ArduPilot: NAV_TAKEOFF; PX4: climb on setpoints in OFFBOARD
    camera_on_autopilot: bool  # ArduPilot: the camera is a library of the autopilot

    def mode_name(self, custom_mode: int | None) -> str:
        """Our name for ``custom_mode`` (``UNKNOWN(n)`` when it is none of ours)."""
        if custom_mode is None:
            return "UNKNOWN"
        for name, value in self.modes.items():
            if value == custom_mode:
                return name
        return f"UNKNOWN({custom_mode})"

    def in_mode(self, custom_mode: int | None, name: str) -> bool:
        """Whether ``custom_mode`` is our mode ``name``."""
        return custom_mode is not None and custom_mode == self.modes[name]

    def set_mode_params(self, name: str, armed: bool) -> Params:
        """DO_SET_MODE parameters for mode ``name``."""
        value = self.modes[name]
        base = _CUSTOM_MODE_ENABLED + (_SAFETY_ARMED if armed else 0.0)
        if self.name == "px4":
            return params(base, (value >> 16) & 0xFF, (value >> 24) & 0xFF)
        return params(base, value)

    def set_mode(self, commander: Commander, name: str, armed: bool) -> None:
        """Command mode ``name`` (raises CommandDenied / LinkTimeout)."""
        commander.send(wire.Command.DO_SET_MODE, self.set_mode_params(name, armed))


PX4 = Flavour(
    name="px4",
    modes={"MANUAL": _px4(1), "ALTCTL": _px4(2), "POSCTL": _px4(3), "OFFBOARD": _px4(6),
           "STABILIZED": _px4(7), "ACRO": _px4(5), "READY": _px4(4, 1),
           "TAKEOFF": _px4(4, 2), "HOLD": _px4(4, 3), "MISSION": _px4(4, 4),
           "RTL": _px4(4, 5), "LAND": _px4(4, 6)},
    control_mode="OFFBOARD", hold_mode="HOLD", land_mode="LAND",
    stream_before_control=True, arm_in_control_mode=True, takeoff_command=False,
    camera_on_autopilot=False,
)

ARDUPILOT = Flavour(
    name="ardupilot",
    modes={"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
           "LAND": 9, "POSHOLD": 16, "BRAKE": 17, "GUIDED_NOGPS": 20, "SMART_RTL": 21},
    control_mode="GUIDED", hold_mode="LOITER", land_mode="LAND",
    stream_before_control=False, arm_in_control_mode=True, takeoff_command=True,
    camera_on_autopilot=True,
)


def flavour_for(autopilot: wire.Autopilot) -> Flavour | None:
    """The flavour of a heartbeat's autopilot, or None for one we do not fly."""
    if autopilot is wire.Autopilot.PX4:
        return PX4
    if autopilot is wire.Autopilot.ARDUPILOT:
        return ARDUPILOT
    return None


def arm_params(arm: bool) -> Params:
    """COMPONENT_ARM_DISARM: p1 1 arms, 0 disarms; never forced."""
    return params(1.0 if arm else 0.0)


def takeoff_params(height_m: float) -> Params:
    """NAV_TAKEOFF for ArduPilot: p7 = altitude above home in m, the rest 0."""
    return params(0, 0, 0, 0, 0, 0, height_m)
