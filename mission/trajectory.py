"""Time-parameterised motion along the path within the vehicle's limits.

The vehicle stops at every row. Between two rows it moves along the straight segment
with a trapezoidal speed profile (triangular when the segment is too short to reach
cruise speed): the acceleration is at most ``max_accel_m_s2``, the horizontal part of
the velocity at most ``max_speed_h_m_s`` and the vertical part at most
``max_speed_v_m_s``. The yaw turns the short way round at a constant rate of at most
``max_yaw_rate_rad_s``, spread over the whole segment; when the turn needs longer than
the translation, the segment lasts the turn and the translation is slowed to match
(same profile, lower cruise speed), so position and yaw arrive together.

A capture row adds its ``hold_s`` of hovering after the arrival. ``sample`` turns the
whole mission into the thesis's padded ``x,y,z,yaw`` format: one pose every ``dt``,
hovers as repeated samples.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from itertools import pairwise

from mission.config import VehicleConfig
from mission.frames import CloudPose, wrap_pi
from mission.path import MissionPath, PathRow

Vec3 = tuple[float, float, float]
_ZERO_VELOCITY: Vec3 = (0.0, 0.0, 0.0)
# Lengths and angles below these are "no motion" (well under the CSV's 0.1 mm, 1 urad).
_TINY_M = 1e-9
_TINY_RAD = 1e-9
# Absorbs the rounding in ``hold / dt`` so an exact multiple is not rounded up a step.
_STEP_SLACK = 1e-9


def _pose(row: PathRow) -> CloudPose:
    return CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad)


@dataclass(frozen=True, slots=True)
class SegmentMotion:
    """The motion from one row to the next: rest to rest, along the straight segment.

    Along the segment the travelled distance ``s(t)`` accelerates at ``accel_m_s2`` to
    ``cruise_speed_m_s``, cruises, and decelerates symmetrically to rest at
    ``duration_s``; the yaw goes from ``start.yaw_rad`` by ``yaw_change_rad`` (in
    [-pi, pi), the short way) at a constant rate. Build it with ``segment_motion``.
    """

    start: CloudPose
    end: CloudPose
    length_m: float
    duration_s: float
    cruise_speed_m_s: float
    accel_m_s2: float
    yaw_change_rad: float

    @property
    def accel_time_s(self) -> float:
        """Time spent accelerating (and, symmetrically, decelerating)."""
        if self.length_m <= _TINY_M:
            return 0.0
        return self.cruise_speed_m_s / self.accel_m_s2

    @property
    def yaw_rate_rad_s(self) -> float:
        """The constant yaw rate of the turn (signed; 0 without a turn)."""
        return self.yaw_change_rad / self.duration_s if self.duration_s > 0 else 0.0

    def _distance(self, t_s: float) -> tuple[float, float]:
        """Travelled distance (m) and speed (m/s) along the segment at ``t_s``."""
        a, v, ta, total = (self.accel_m_s2, self.cruise_speed_m_s, self.accel_time_s,
                           self.duration_s)
        if t_s < ta:
            return 0.5 * a * t_s * t_s, a * t_s
        if t_s <= total - ta:
            return 0.5 * v * ta + v * (t_s - ta), v
        left = total - t_s
        return self.length_m - 0.5 * a * left * left, a * left

    def at(self, t_s: float) -> tuple[CloudPose, Vec3]:
        """Pose and velocity (m/s, cloud frame) ``t_s`` after leaving ``start``.

        Before 0 the vehicle is at ``start``, from ``duration_s`` on at ``end``, both at
        rest; the end pose is returned exactly (so hovers repeat identical samples).
        """
        if t_s <= 0 or self.duration_s <= 0:
            return (self.start if t_s <= 0 else self.end), _ZERO_VELOCITY
        if t_s >= self.duration_s:
            return self.end, _ZERO_VELOCITY
        yaw = wrap_pi(self.start.yaw_rad + self.yaw_change_rad * t_s / self.duration_s)
        if self.length_m <= _TINY_M:
            return CloudPose(self.start.x_m, self.start.y_m, self.start.z_m, yaw), \
                _ZERO_VELOCITY
        s, speed = self._distance(t_s)
        ux = (self.end.x_m - self.start.x_m) / self.length_m
        uy = (self.end.y_m - self.start.y_m) / self.length_m
        uz = (self.end.z_m - self.start.z_m) / self.length_m
        pose = CloudPose(self.start.x_m + s * ux, self.start.y_m + s * uy,
                         self.start.z_m + s * uz, yaw)
        return pose, (speed * ux, speed * uy, speed * uz)


    def acceleration(self, t_s: float) -> Vec3:
        """Acceleration (m/s2, cloud frame) ``t_s`` after leaving ``start`` (the profile's
        constant +a / 0 / -a along the segment; 0 outside it)."""
        if t_s <= 0 or t_s >= self.duration_s or self.length_m <= _TINY_M:
            return _ZERO_VELOCITY
        ta = self.accel_time_s
        along = (self.accel_m_s2 if t_s < ta
                 else -self.accel_m_s2 if t_s > self.duration_s - ta else 0.0)
        return tuple(along * (e - s) / self.length_m for e, s in
                     zip(self.end_m, self.start_m, strict=True))

    @property
    def start_m(self) -> Vec3:
        """``start``'s position."""
        return (self.start.x_m, self.start.y_m, self.start.z_m)

    @property
    def end_m(self) -> Vec3:
        """``end``'s position."""
        return (self.end.x_m, self.end.y_m, self.end.z_m)


def _speed_limit_along(dx: float, dy: float, dz: float, length_m: float,
                       limits: VehicleConfig) -> float:
    """Largest speed along the direction whose parts respect the h and v limits."""
    horizontal = math.hypot(dx, dy) / length_m  # share of the speed that is horizontal
    vertical = abs(dz) / length_m
    speed = math.inf
    if horizontal > 0:
        speed = min(speed, limits.max_speed_h_m_s / horizontal)
    if vertical > 0:
        speed = min(speed, limits.max_speed_v_m_s / vertical)
    return speed


def _rest_to_rest_s(length_m: float, speed_m_s: float, accel_m_s2: float) -> float:
    """Shortest time over ``length_m`` from rest to rest (trapezoid or triangle)."""
    if length_m <= _TINY_M:
        return 0.0
    if length_m >= speed_m_s * speed_m_s / accel_m_s2:
        return length_m / speed_m_s + speed_m_s / accel_m_s2
    return 2.0 * math.sqrt(length_m / accel_m_s2)


def _cruise_for(length_m: float, duration_s: float, accel_m_s2: float) -> float:
    """Cruise speed that covers ``length_m`` rest to rest in exactly ``duration_s``.

    Solves ``L / v + v / a = T`` for the smaller root; ``T`` is at least the shortest
    time, so the root is real (a zero discriminant is the triangular profile).
    """
    if length_m <= _TINY_M:
        return 0.0
    a, total = accel_m_s2, duration_s
    disc = max(0.0, a * a * total * total - 4.0 * a * length_m)
    return (a * total - math.sqrt(disc)) / 2.0


def segment_motion(a: PathRow, b: PathRow, limits: VehicleConfig) -> SegmentMotion:
    """The fastest rest-to-rest motion from row ``a`` to row ``b`` within ``limits``."""
    dx, dy, dz = b.x_m - a.x_m, b.y_m - a.y_m, b.z_m - a.z_m
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    yaw_change = wrap_pi(b.yaw_rad - a.yaw_rad)
    if abs(yaw_change) <= _TINY_RAD:
        yaw_change = 0.0
    accel = limits.max_accel_m_s2
    translate_s = 0.0
    if length > _TINY_M:
        top_speed = _speed_limit_along(dx, dy, dz, length, limits)
        translate_s = _rest_to_rest_s(length, top_speed, accel)
    turn_s = abs(yaw_change) / limits.max_yaw_rate_rad_s
    duration = max(translate_s, turn_s)
    return SegmentMotion(start=_pose(a), end=_pose(b), length_m=length,
                         duration_s=duration,
                         cruise_speed_m_s=_cruise_for(length, duration, accel),
                         accel_m_s2=accel, yaw_change_rad=yaw_change)


@dataclass(frozen=True, slots=True)
class PathTiming:
    """When the vehicle is where along the whole path.

    ``arrival_s[i]`` is when it comes to rest at row ``i`` (0 for the first row),
    ``departure_s[i]`` when it leaves (after ``hold_s`` on a capture row), and
    ``segments[i]`` the motion from row ``i`` to row ``i + 1``.
    """

    rows: tuple[PathRow, ...]
    segments: tuple[SegmentMotion, ...]
    arrival_s: tuple[float, ...]
    departure_s: tuple[float, ...]

    @property
    def duration_s(self) -> float:
        """Flight time along the path, holds included, captures themselves excluded."""
        return self.departure_s[-1] if self.departure_s else 0.0

    @property
    def segment_s(self) -> tuple[float, ...]:
        """Duration of each segment (one fewer than the rows)."""
        return tuple(seg.duration_s for seg in self.segments)

    def at(self, t_s: float) -> tuple[CloudPose, Vec3]:
        """Pose and velocity (cloud frame) ``t_s`` after leaving the first row."""
        if not self.rows:
            raise ValueError("an empty path has no pose")
        departed = bisect.bisect_right(self.departure_s, t_s)  # rows left behind by t_s
        if departed >= len(self.rows):
            return _pose(self.rows[-1]), _ZERO_VELOCITY
        if t_s >= self.arrival_s[departed]:  # hovering at that row
            return _pose(self.rows[departed]), _ZERO_VELOCITY
        return self.segments[departed - 1].at(t_s - self.departure_s[departed - 1])


def _hold_s(row: PathRow) -> float:
    return row.hold_s if row.capture else 0.0


def plan_timing(path: MissionPath, limits: VehicleConfig) -> PathTiming:
    """Segment motions, arrival and departure times of every row of ``path``."""
    rows = path.rows
    segments = tuple(segment_motion(a, b, limits) for a, b in pairwise(rows))
    arrival: list[float] = []
    departure: list[float] = []
    t = 0.0
    for i, row in enumerate(rows):
        if i > 0:
            t += segments[i - 1].duration_s
        arrival.append(t)
        t += _hold_s(row)
        departure.append(t)
    return PathTiming(rows=rows, segments=segments, arrival_s=tuple(arrival),
                      departure_s=tuple(departure))


def _steps(duration_s: float, dt_s: float) -> int:
    return max(0, math.ceil(duration_s / dt_s - _STEP_SLACK))


def sample(path: MissionPath, limits: VehicleConfig, dt_s: float) -> list[CloudPose]:
    """The path as one pose every ``dt_s``, the thesis's padded format.

    Each phase (a segment, a hold) is rounded up to whole steps so that a hold of
    ``hold_s`` becomes ``ceil(hold_s / dt_s)`` repeats of the row's exact pose after
    the arrival sample: reading it back with ``parse_padded(..., dt_s, hold_s)``
    finds the same captures. Segments are sampled at ``dt_s, 2 dt_s, ...`` after
    leaving a row and end exactly on the next row.
    """
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ValueError(f"dt must be a positive number of seconds, got {dt_s}")
    timing = plan_timing(path, limits)
    samples: list[CloudPose] = []
    for i, row in enumerate(path.rows):
        if i == 0:
            samples.append(_pose(row))
        samples.extend([_pose(row)] * _steps(_hold_s(row), dt_s))
        if i < len(timing.segments):
            seg = timing.segments[i]
            steps = _steps(seg.duration_s, dt_s)
            if steps == 0:  # a duplicate row: nothing moves, no sample to add
                continue
            samples.extend(seg.at(k * dt_s)[0] for k in range(1, steps))
            samples.append(seg.end)
    return samples


def format_padded(samples: list[CloudPose]) -> str:
    """Text of the padded format: headerless ``x,y,z,yaw`` lines (m, m, m, rad)."""
    return "".join(f"{p.x_m:.4f},{p.y_m:.4f},{p.z_m:.4f},{p.yaw_rad:.6f}\n" for p in samples)
