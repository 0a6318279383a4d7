"""The one place where the cloud frame meets the vehicle's local NED frame.

Cloud frame (the planner's): x, y horizontal, z up, meters; yaw counter-clockwise from
+x. Local NED (the vehicle's): north, east, down from the point where the vehicle's
estimator put its origin (where it armed); yaw clockwise from north.

The alignment says where that origin is in the cloud frame and how the cloud's axes
are turned against east: ``heading_rad`` is the angle from the cloud's +x axis to
east, counter-clockwise seen from above. With heading 0 the cloud is ENU (x east,
y north, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    wrapped = math.fmod(angle_rad + math.pi, 2 * math.pi)
    if wrapped < 0:
        wrapped += 2 * math.pi
    result = wrapped - math.pi
    # Just below -pi, fmod leaves -tiny and adding 2 pi rounds to 2 pi: that is -pi.
    return -math.pi if result >= math.pi else result


@dataclass(frozen=True, slots=True)
class CloudPose:
    """A position and camera yaw in the cloud frame."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class NedSetpoint:
    """A position and yaw in the vehicle's local NED frame."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class Alignment:
    """Where the local NED origin is in the cloud frame, and how the axes turn."""

    origin_m: tuple[float, float, float]
    heading_rad: float = 0.0

    @classmethod
    def for_path(cls, first_row_m: tuple[float, float, float], takeoff_height_m: float,
                 origin_m: tuple[float, float, float] | None,
                 heading_rad: float) -> Alignment:
        """The configured origin, or by default the take-off point below the first row."""
        if origin_m is None:
            x, y, z = first_row_m
            origin_m = (x, y, z - takeoff_height_m)
        return cls(origin_m=origin_m, heading_rad=heading_rad)

    def to_ned(self, pose: CloudPose) -> NedSetpoint:
        """Cloud-frame pose to local NED."""
        dx = pose.x_m - self.origin_m[0]
        dy = pose.y_m - self.origin_m[1]
        dz = pose.z_m - self.origin_m[2]
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        east = c * dx + s * dy
        north = -s * dx + c * dy
        # ENU yaw (from east, counter-clockwise) is cloud yaw less the heading;
        # NED yaw is measured from north, clockwise.
        yaw_ned = wrap_pi(math.pi / 2 - (pose.yaw_rad - self.heading_rad))
        return NedSetpoint(north_m=north, east_m=east, down_m=-dz, yaw_rad=yaw_ned)

    def to_cloud(self, ned: NedSetpoint) -> CloudPose:
        """Local NED pose to the cloud frame (the inverse of ``to_ned``)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        dx = c * ned.east_m - s * ned.north_m
        dy = s * ned.east_m + c * ned.north_m
        yaw_cloud = wrap_pi(math.pi / 2 - ned.yaw_rad + self.heading_rad)
        return CloudPose(x_m=self.origin_m[0] + dx, y_m=self.origin_m[1] + dy,
                         z_m=self.origin_m[2] - ned.down_m, yaw_rad=yaw_cloud)

    def vector_to_ned(self, v: tuple[float, float, float]) -> tuple[float, float, float]:
        """A cloud-frame vector (velocity m/s, acceleration m/s2) to (north, east, down)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return (-s * v[0] + c * v[1], c * v[0] + s * v[1], -v[2])


@dataclass(frozen=True, slots=True)
class ViewOffset:
    """A position's offset from a planned pose in that pose's camera axes (m): ``right_m``
    along image x (horizontal: along a wall faced square-on), ``up_m`` along image y
    (vertical for a level camera), ``forward_m`` along the optical axis (toward the
    wall)."""

    right_m: float
    up_m: float
    forward_m: float


def view_offset(planned: CloudPose, actual: CloudPose, pitch_rad: float = 0.0) -> ViewOffset:
    """Where ``actual`` is seen from ``planned``'s camera (yaw, and ``pitch_rad`` positive
    up): the same axes as the planner's projection (planner/constraints.py ``project``)."""
    dx, dy, dz = (actual.x_m - planned.x_m, actual.y_m - planned.y_m,
                  actual.z_m - planned.z_m)
    c, s = math.cos(planned.yaw_rad), math.sin(planned.yaw_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    ahead = c * dx + s * dy
    return ViewOffset(right_m=s * dx - c * dy, up_m=cp * dz - sp * ahead,
                      forward_m=cp * ahead + sp * dz)
