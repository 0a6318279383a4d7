"""How far the flown track strays from the planned polyline, segment by segment.

The planner proves each straight segment between two rows clear of obstacles by its
clearance; the vehicle follows a moving setpoint with lag and cuts corners. The
cross-track error of a position is its distance from the segment being flown (the
closest point of the segment, so overshooting the end counts too). ``SegmentTrack``
keeps the worst and the mean of one segment for the flight log; the flight holds when
the error passes ``max_cross_track_m`` (vehicle.yaml, a share of the clearance).
Pure: no clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]


def cross_track_m(point: Vec3, a: Vec3, b: Vec3) -> float:
    """Distance (m) from ``point`` to the segment ``a``-``b`` (any one frame).

    >>> cross_track_m((1.0, 1.0, 0.0), (0.0, 0.0, 0.0), (2.0, 0.0, 0.0))
    1.0
    >>> cross_track_m((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), (2.0, 0.0, 0.0))
    1.0
    """
    ab = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    ap = (point[0] - a[0], point[1] - a[1], point[2] - a[2])
    length2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]
    t = 0.0 if length2 <= 0 else max(0.0, min(1.0, (ap[0] * ab[0] + ap[1] * ab[1]
                                                   + ap[2] * ab[2]) / length2))
    closest = (a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2])
    return math.dist(point, closest)


@dataclass(slots=True)
class SegmentTrack:
    """Cross-track statistics of one segment (``row``: the row it ends at)."""

    row: int
    a: Vec3
    b: Vec3
    samples: int = 0
    max_m: float = 0.0
    total_m: float = 0.0

    def add(self, point: Vec3) -> float:
        """Record one position; returns its cross-track error (m)."""
        error = cross_track_m(point, self.a, self.b)
        self.samples += 1
        self.total_m += error
        self.max_m = max(self.max_m, error)
        return error

    @property
    def mean_m(self) -> float:
        """Mean cross-track error (0 without samples)."""
        return self.total_m / self.samples if self.samples else 0.0


class SegmentWatch:
    """One flight of a segment's setpoint motion: is it off the track, has it arrived?

    ``offer`` each new position; done (True) when the vehicle is off the track (beyond
    ``limit_m``, once it has been within it: a vehicle still catching up with the
    previous motion, such as PX4's climb, is not off *this* track), or when the
    motion has ended (``now_s >= end_s``) and the vehicle is within ``arrive_m`` of the
    segment's end: a next segment started before the vehicle arrives cuts the corner.
    """

    def __init__(self, track: SegmentTrack, end_s: float, limit_m: float | None,
                 arrive_m: float) -> None:
        self.track = track
        self.end_s = end_s
        self.limit_m = limit_m  # None: not checked (take-off, return: not planned segments)
        self.arrive_m = arrive_m
        self.near = False
        self.off_track = False
        self.arrived = False

    def offer(self, position: Vec3 | None, now_s: float) -> bool:
        """Record ``position`` (None: no new sample); True when the wait is over."""
        if position is not None:
            error = self.track.add(position)
            limit = self.limit_m
            if limit is not None:
                self.near = self.near or error <= limit
                if self.near and error > limit:
                    self.off_track = True
                    return True
            self.arrived = math.dist(position, self.track.b) <= self.arrive_m
        return now_s >= self.end_s and self.arrived
