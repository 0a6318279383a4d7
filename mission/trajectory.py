"""Time-parameterised motion along the path within the vehicle's limits.

The vehicle stops at every row (a corner is taken at speed 0: no corner to cut). Between
two rows it moves along the straight segment with a jerk-limited speed profile: the
jerk is at most ``max_jerk_m_s3`` (none when null: the trapezoid, whose acceleration
steps), the acceleration at most ``max_accel_m_s2``, the horizontal part of the velocity
at most ``max_speed_h_m_s`` and the vertical part at most ``max_speed_v_m_s``; a short
segment peaks below them. An autopilot that shapes its own reference (ArduPilot's
position controller limits the jerk of the *total* acceleration, feed-forward included,
to PSC_JERK_XY/Z, 5 m/s3) then follows the feed-forward as it is, instead of smoothing
its steps and overshooting each stop (docs/flying.md, "Tracking"). The yaw turns the
short way round at a constant rate of at most ``max_yaw_rate_rad_s``, spread over the
whole segment; when the turn needs longer than the translation, the segment lasts the
turn and the translation is slowed to match (same profile, lower cruise speed), so
position and yaw arrive together.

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

    Along the segment the travelled distance ``s(t)`` follows a jerk-limited ("S-curve")
    speed profile: the acceleration ramps at ``jerk_m_s3`` up to ``accel_m_s2`` (the peak
    reached, at most the limit), holds, ramps back to 0 at ``cruise_speed_m_s``; cruise;
    then the mirror image down to rest at ``duration_s``. Position, velocity and
    acceleration are continuous; with ``jerk_m_s3`` infinite it is the trapezoid (the
    acceleration steps). The yaw goes from ``start.yaw_rad`` by ``yaw_change_rad`` (in
    [-pi, pi), the short way) at a constant rate. Build it with ``segment_motion``.
    """

    start: CloudPose
    end: CloudPose
    length_m: float
    duration_s: float
    cruise_speed_m_s: float
    accel_m_s2: float
    yaw_change_rad: float
    jerk_m_s3: float = math.inf

    @property
    def accel_time_s(self) -> float:
        """Time spent getting to cruise speed (and, symmetrically, back to rest)."""
        if self.length_m <= _TINY_M:
            return 0.0
        return _ramp_s(self.cruise_speed_m_s, self.accel_m_s2, self.jerk_m_s3)

    @property
    def yaw_rate_rad_s(self) -> float:
        """The constant yaw rate of the turn (signed; 0 without a turn)."""
        return self.yaw_change_rad / self.duration_s if self.duration_s > 0 else 0.0

    def _ramp(self, tau_s: float) -> tuple[float, float, float]:
        """Distance, speed and acceleration ``tau_s`` into the ramp from rest to cruise."""
        v, a, j = self.cruise_speed_m_s, self.accel_m_s2, self.jerk_m_s3
        ramp = self.accel_time_s
        tj = a / j  # each jerk phase (0 for the trapezoid)
        if tau_s < tj:
            return j * tau_s ** 3 / 6.0, j * tau_s * tau_s / 2.0, j * tau_s
        if tau_s <= ramp - tj:
            u = tau_s - tj
            v1 = a * tj / 2.0
            return a * tj * tj / 6.0 + v1 * u + a * u * u / 2.0, v1 + a * u, a
        u = ramp - tau_s  # the last jerk phase mirrors the first about the ramp's middle
        return v * ramp / 2.0 - (v * u - j * u ** 3 / 6.0), v - j * u * u / 2.0, j * u

    def _distance(self, t_s: float) -> tuple[float, float, float]:
        """Travelled distance (m), speed (m/s) and acceleration along the segment."""
        ramp, total, v = self.accel_time_s, self.duration_s, self.cruise_speed_m_s
        if t_s < ramp:
            return self._ramp(t_s)
        if t_s <= total - ramp:
            return v * ramp / 2.0 + v * (t_s - ramp), v, 0.0
        s, speed, accel = self._ramp(total - t_s)
        return self.length_m - s, speed, -accel

    def _unit(self) -> Vec3:
        return tuple((e - s) / self.length_m for e, s in
                     zip(self.end_m, self.start_m, strict=True))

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
        s, speed, _ = self._distance(t_s)
        ux, uy, uz = self._unit()
        pose = CloudPose(self.start.x_m + s * ux, self.start.y_m + s * uy,
                         self.start.z_m + s * uz, yaw)
        return pose, (speed * ux, speed * uy, speed * uz)

    def acceleration(self, t_s: float) -> Vec3:
        """Acceleration (m/s2, cloud frame) ``t_s`` after leaving ``start``: the derivative
        of ``at``'s velocity (0 outside the motion)."""
        if t_s <= 0 or t_s >= self.duration_s or self.length_m <= _TINY_M:
            return _ZERO_VELOCITY
        along = self._distance(t_s)[2]
        return tuple(along * u for u in self._unit())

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


def _accel_limit_along(dx: float, dy: float, dz: float, length_m: float,
                       limits: VehicleConfig) -> float:
    """Largest acceleration along the direction: ``max_accel_m_s2``, and its vertical part
    at most ``max_accel_v_m_s2`` when that is set."""
    vertical = abs(dz) / length_m
    accel = limits.max_accel_m_s2
    if limits.max_accel_v_m_s2 is not None and vertical > 0:
        accel = min(accel, limits.max_accel_v_m_s2 / vertical)
    return accel


def _peak_accel(speed_m_s: float, accel_m_s2: float, jerk_m_s3: float) -> float:
    """The acceleration a ramp to ``speed_m_s`` reaches: the limit, or less when the jerk
    phases alone get there (``a^2 / j > v``: then ``a = sqrt(v j)``)."""
    return min(accel_m_s2, math.sqrt(speed_m_s * jerk_m_s3))


def _ramp_s(speed_m_s: float, peak_m_s2: float, jerk_m_s3: float) -> float:
    """Duration of the ramp from rest to ``speed_m_s`` peaking at ``peak_m_s2``."""
    if speed_m_s <= 0:
        return 0.0
    return speed_m_s / peak_m_s2 + peak_m_s2 / jerk_m_s3


def _rest_to_rest_s(length_m: float, speed_m_s: float, accel_m_s2: float,
                    jerk_m_s3: float) -> float:
    """Time over ``length_m`` rest to rest cruising at ``speed_m_s``: ``L / v + ramp``
    (the two ramps cover ``v * ramp``, at the mean speed v / 2)."""
    peak = _peak_accel(speed_m_s, accel_m_s2, jerk_m_s3)
    return length_m / speed_m_s + _ramp_s(speed_m_s, peak, jerk_m_s3)


def _top_speed(length_m: float, speed_m_s: float, accel_m_s2: float,
               jerk_m_s3: float) -> float:
    """The highest cruise speed (at most ``speed_m_s``) whose two ramps fit in
    ``length_m``: ``v * ramp(v) <= L``."""
    a, j = accel_m_s2, jerk_m_s3
    if speed_m_s * _ramp_s(speed_m_s, _peak_accel(speed_m_s, a, j), j) <= length_m:
        return speed_m_s
    # the ramps reach the acceleration limit: v (v / a + a / j) = L
    v = a / 2.0 * (-a / j + math.sqrt((a / j) ** 2 + 4.0 * length_m / a))
    if v * j >= a * a:
        return v
    return (length_m * math.sqrt(j) / 2.0) ** (2.0 / 3.0)  # jerk phases only: 2 v sqrt(v/j)


def _cruise_for(length_m: float, duration_s: float, top_m_s: float, accel_m_s2: float,
                jerk_m_s3: float) -> float:
    """Cruise speed (at most ``top_m_s``) that covers ``length_m`` rest to rest in exactly
    ``duration_s`` (at least the shortest time).

    ``L / v + ramp(v)`` falls as v grows up to the top speed, so bisection finds it.
    """
    if length_m <= _TINY_M:
        return 0.0
    lo, hi = 0.0, top_m_s
    for _ in range(100):
        mid = (lo + hi) / 2.0
        if mid <= 0 or _rest_to_rest_s(length_m, mid, accel_m_s2, jerk_m_s3) > duration_s:
            lo = mid
        else:
            hi = mid
    return hi


def segment_motion(a: PathRow, b: PathRow, limits: VehicleConfig) -> SegmentMotion:
    """The fastest rest-to-rest motion from row ``a`` to row ``b`` within ``limits``
    (speed, acceleration, vertical acceleration and jerk when set, yaw rate)."""
    dx, dy, dz = b.x_m - a.x_m, b.y_m - a.y_m, b.z_m - a.z_m
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    yaw_change = wrap_pi(b.yaw_rad - a.yaw_rad)
    if abs(yaw_change) <= _TINY_RAD:
        yaw_change = 0.0
    accel = limits.max_accel_m_s2
    jerk = math.inf if limits.max_jerk_m_s3 is None else limits.max_jerk_m_s3
    translate_s = top = 0.0
    if length > _TINY_M:
        accel = _accel_limit_along(dx, dy, dz, length, limits)
        top = _top_speed(length, _speed_limit_along(dx, dy, dz, length, limits), accel,
                         jerk)
        translate_s = _rest_to_rest_s(length, top, accel, jerk)
    turn_s = abs(yaw_change) / limits.max_yaw_rate_rad_s
    duration = max(translate_s, turn_s)
    cruise = top if duration <= translate_s else _cruise_for(length, duration, top,
                                                             accel, jerk)
    return SegmentMotion(start=_pose(a), end=_pose(b), length_m=length,
                         duration_s=duration, cruise_speed_m_s=cruise,
                         accel_m_s2=_peak_accel(cruise, accel, jerk) if cruise else accel,
                         yaw_change_rad=yaw_change, jerk_m_s3=jerk)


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
    return [pose for pose, _ in _samples(path, limits, dt_s)]


def sample_pitch(path: MissionPath, limits: VehicleConfig, dt_s: float) -> list[float]:
    """The camera pitch (rad) of each of ``sample``'s poses: the row's while it holds,
    the next row's on the way to it."""
    return [path.rows[row].pitch_rad for _, row in _samples(path, limits, dt_s)]


def _samples(path: MissionPath, limits: VehicleConfig,
             dt_s: float) -> list[tuple[CloudPose, int]]:
    """``sample``'s poses, each with the row whose camera pitch applies."""
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise ValueError(f"dt must be a positive number of seconds, got {dt_s}")
    timing = plan_timing(path, limits)
    samples: list[tuple[CloudPose, int]] = []
    for i, row in enumerate(path.rows):
        if i == 0:
            samples.append((_pose(row), i))
        samples.extend([(_pose(row), i)] * _steps(_hold_s(row), dt_s))
        if i < len(timing.segments):
            seg = timing.segments[i]
            steps = _steps(seg.duration_s, dt_s)
            if steps == 0:  # a duplicate row: nothing moves, no sample to add
                continue
            samples.extend((seg.at(k * dt_s)[0], i + 1) for k in range(1, steps))
            samples.append((seg.end, i + 1))
    return samples


def format_padded(samples: list[CloudPose], pitch_rad: list[float] | None = None) -> str:
    """Text of the padded format: headerless ``x,y,z,yaw`` lines (m, m, m, rad), with a
    fifth ``pitch`` column (rad) when some sample's pitch is not 0."""
    if pitch_rad is None or not any(pitch_rad):
        return "".join(f"{p.x_m:.4f},{p.y_m:.4f},{p.z_m:.4f},{p.yaw_rad:.6f}\n"
                       for p in samples)
    return "".join(f"{p.x_m:.4f},{p.y_m:.4f},{p.z_m:.4f},{p.yaw_rad:.6f},{t:.6f}\n"
                   for p, t in zip(samples, pitch_rad, strict=True))
