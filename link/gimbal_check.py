"""Before arming: can this vehicle point the camera where the path needs it?

A path whose captures pitch the camera needs a gimbal that reaches every pitch; flown
level it would take other images than planned, so neither a vehicle without a gimbal
nor a pitch outside the gimbal's reported range is flown (``--force`` does not change
that). A path that never pitches the camera needs no gimbal (one the vehicle has is
pointed level: ``link.preflight.check_gimbal``). Pure: the flight asks
the vehicle (``link.gimbal``), this decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mission.path import MissionPath

RANGE_SLACK_RAD = math.radians(0.01)
"""A planned pitch this far past a limit still counts as inside (float32 on the wire)."""

FIX = {"px4": "PX4: set MNT_MODE_IN 4 and MNT_MODE_OUT (0 servo, 2 MAVLink gimbal) and "
              "reboot",
       "ardupilot": "ArduPilot: set MNT1_TYPE (1 servo, 6 MAVLink...) and a SERVOn_FUNCTION "
                    "7 (mount tilt) and reboot"}


@dataclass(frozen=True, slots=True)
class GimbalVerdict:
    """``ok``; ``needed``: the path pitches the camera; ``message`` says why not ok."""

    ok: bool
    needed: bool
    message: str = ""


def pitched_captures(path: MissionPath) -> tuple[int, ...]:
    """Capture rows whose camera pitch is not 0 (the ones a gimbal must point)."""
    return tuple(i for i in path.captures if path.rows[i].pitch_rad != 0.0)


def judge(path: MissionPath, autopilot: str,
          pitch_range_rad: tuple[float, float] | None) -> GimbalVerdict:
    """Decide from the path and the gimbal's reported pitch range (None: no gimbal)."""
    pitched = pitched_captures(path)
    if not pitched:
        return GimbalVerdict(True, False)
    first = pitched[0]
    first_deg = math.degrees(path.rows[first].pitch_rad)
    if pitch_range_rad is None:
        return GimbalVerdict(False, True, (
            f"{path.source}: row {first}: pitch {first_deg:.1f} deg ({len(pitched)} captures "
            "pitch the camera), but the vehicle reports no gimbal (no "
            f"GIMBAL_MANAGER_INFORMATION); {FIX.get(autopilot, FIX['px4'])}, or plan with "
            "gimbal_pitch_min_deg = gimbal_pitch_max_deg = 0"))
    lo, hi = pitch_range_rad
    outside = [i for i in path.captures
               if not lo - RANGE_SLACK_RAD <= path.rows[i].pitch_rad <= hi + RANGE_SLACK_RAD]
    if outside:
        row = outside[0]
        return GimbalVerdict(False, True, (
            f"{path.source}: row {row}: pitch {math.degrees(path.rows[row].pitch_rad):.1f} deg "
            f"is outside the gimbal's reported range {math.degrees(lo):.1f} .. "
            f"{math.degrees(hi):.1f} deg ({len(outside)} captures outside); plan with "
            "gimbal_pitch_min_deg / gimbal_pitch_max_deg within it"))
    return GimbalVerdict(True, True)
