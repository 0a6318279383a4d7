"""The gimbal itself: a pitch (and yaw) axis that moves at a limited rate inside its limits.

This is the physical part, the same for both flavours; how each autopilot commands it and
reports it is sim/gimbal_manager.py. Pitch is relative to the horizon (the gimbal stabilises
it), positive up; yaw is relative to the vehicle's heading unless a command locked it to
north (then the device keeps turning to hold the earth-frame yaw as the vehicle turns).

``--gimbal-fail P`` is a seeded stall: with probability P an accepted pointing command is
acked but the gimbal stops part of the way (between 20 % and 80 % of the move) and stays
there until the next command. A refusal is what ``--reject-commands`` already does; the
failure a client cannot see in the ack is the one that spoils photographs, so that is the
one simulated. A retry (a new command) can succeed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PX4_OUTPUTS = ("mavlink", "aux")


@dataclass(frozen=True, slots=True)
class GimbalSpec:
    """What the command line decides about the gimbal."""

    present: bool = True
    pitch_min_rad: float = -math.pi / 2
    pitch_max_rad: float = math.radians(30.0)
    rate_rad_s: float = math.radians(90.0)
    report_hz: float = 10.0
    """GIMBAL_DEVICE_ATTITUDE_STATUS rate of PX4's MAVLink gimbal device (compid 154)."""
    fail_probability: float = 0.0
    px4_output: str = "mavlink"
    """PX4 MNT_MODE_OUT: "mavlink" (2, a MAVLink gimbal device) or "aux" (0, servos)."""

    def clamp_pitch(self, pitch_rad: float) -> float:
        """The pitch the mechanics can reach."""
        return min(max(pitch_rad, self.pitch_min_rad), self.pitch_max_rad)


def wrap_pi(angle_rad: float) -> float:
    """Angle in [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def euler_quaternion(pitch_rad: float, yaw_rad: float, roll_rad: float = 0.0) -> list[float]:
    """[w, x, y, z] of the ZYX Euler angles, as PX4's matrix::Quatf(Eulerf) and ArduPilot's
    Quaternion::from_euler build it."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


class GimbalDevice:
    """Pitch/yaw axes with a rate limit, limits and the seeded stall fault."""

    def __init__(self, spec: GimbalSpec, rng: np.random.Generator, pitch_rad: float = 0.0,
                 has_yaw: bool = True) -> None:
        self.spec = spec
        self.rng = rng
        self.has_yaw = has_yaw
        self.pitch_rad = spec.clamp_pitch(pitch_rad)
        self.yaw_rad = 0.0  # relative to the vehicle
        self.pitch_rate_rad_s = 0.0
        self.yaw_rate_rad_s = 0.0
        self.target_pitch_rad = self.pitch_rad
        self.target_yaw_rad = 0.0
        self.yaw_lock = False
        """target_yaw_rad is earth-frame (from north) instead of vehicle-relative."""
        self.rate_mode: tuple[float, float] | None = None
        """(pitch, yaw) rad/s when commanded by rate instead of by angle."""
        self.stall_pitch_rad: float | None = None
        self.stall_yaw_rad: float | None = None
        self.stalls = 0

    def point(self, pitch_rad: float, yaw_rad: float, yaw_lock: bool,
              vehicle_yaw_rad: float) -> None:
        """Go to an attitude (clamped to the limits); may stall on the way (the fault)."""
        self.rate_mode = None
        self.target_pitch_rad = self.spec.clamp_pitch(pitch_rad)
        self.target_yaw_rad = wrap_pi(yaw_rad) if self.has_yaw else 0.0
        self.yaw_lock = yaw_lock and self.has_yaw
        self.stall_pitch_rad = self.stall_yaw_rad = None
        p = self.spec.fail_probability
        if p > 0 and self.rng.random() < p:
            share = float(self.rng.uniform(0.2, 0.8))
            self.stall_pitch_rad = self.pitch_rad + share * (self.target_pitch_rad - self.pitch_rad)
            yaw_goal = self._yaw_goal(vehicle_yaw_rad)
            self.stall_yaw_rad = wrap_pi(self.yaw_rad + share * wrap_pi(yaw_goal - self.yaw_rad))
            self.stalls += 1

    def rate(self, pitch_rate_rad_s: float, yaw_rate_rad_s: float) -> None:
        """Move at these rates (each limited to the rate limit) until a limit or a new
        command."""
        limit = self.spec.rate_rad_s
        self.rate_mode = (min(max(pitch_rate_rad_s, -limit), limit),
                          min(max(yaw_rate_rad_s, -limit), limit) if self.has_yaw else 0.0)
        self.stall_pitch_rad = self.stall_yaw_rad = None

    def _yaw_goal(self, vehicle_yaw_rad: float) -> float:
        if self.yaw_lock:
            return wrap_pi(self.target_yaw_rad - vehicle_yaw_rad)
        return self.target_yaw_rad

    def step(self, dt_s: float, vehicle_yaw_rad: float) -> None:
        """Advance dt_s simulated seconds."""
        if dt_s <= 0:
            return
        if self.rate_mode is not None:
            pr, yr = self.rate_mode
            new_pitch = self.spec.clamp_pitch(self.pitch_rad + pr * dt_s)
            new_yaw = wrap_pi(self.yaw_rad + yr * dt_s)
        else:
            goal_p = self.target_pitch_rad if self.stall_pitch_rad is None else self.stall_pitch_rad
            goal_y = (self._yaw_goal(vehicle_yaw_rad) if self.stall_yaw_rad is None
                      else self.stall_yaw_rad)
            max_step = self.spec.rate_rad_s * dt_s
            new_pitch = self.pitch_rad + min(max(goal_p - self.pitch_rad, -max_step), max_step)
            dy = wrap_pi(goal_y - self.yaw_rad)
            new_yaw = wrap_pi(self.yaw_rad + min(max(dy, -max_step), max_step))
        self.pitch_rate_rad_s = (new_pitch - self.pitch_rad) / dt_s
        self.yaw_rate_rad_s = wrap_pi(new_yaw - self.yaw_rad) / dt_s
        self.pitch_rad, self.yaw_rad = new_pitch, new_yaw
