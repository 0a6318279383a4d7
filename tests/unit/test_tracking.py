"""Cross-track error against a segment, worked numbers."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from link.offboard import motion_setpoints
from link.tracking import SegmentTrack, SegmentWatch, cross_track_m
from mission.config import load_vehicle
from mission.frames import Alignment
from mission.path import PathRow
from mission.trajectory import segment_motion

VEHICLE_YAML = Path(__file__).resolve().parents[2] / "configs" / "vehicle.yaml"

A, B = (0.0, 0.0, -3.0), (4.0, 0.0, -3.0)


def test_distance_to_the_line_inside_the_segment() -> None:
    assert cross_track_m((2.0, 0.3, -3.0), A, B) == pytest.approx(0.3)
    assert cross_track_m((1.0, 0.3, -2.6), A, B) == pytest.approx(0.5)  # 0.3-0.4-0.5


def test_beyond_the_ends_it_is_the_distance_to_the_end() -> None:
    assert cross_track_m((5.0, 0.0, -3.0), A, B) == pytest.approx(1.0)  # overshoot
    assert cross_track_m((-0.3, 0.4, -3.0), A, B) == pytest.approx(0.5)


def test_a_zero_length_segment_is_a_point() -> None:
    assert cross_track_m((0.0, 3.0, 4.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == 5.0


def test_segment_track_keeps_worst_and_mean() -> None:
    track = SegmentTrack(row=3, a=A, b=B)
    for y in (0.1, 0.3, 0.2):
        track.add((2.0, y, -3.0))
    assert track.samples == 3
    assert track.max_m == pytest.approx(0.3)
    assert track.mean_m == pytest.approx(0.2)
    assert math.isclose(SegmentTrack(0, A, B).mean_m, 0.0)


def test_segment_watch_waits_for_the_arrival_after_the_motion() -> None:
    watch = SegmentWatch(SegmentTrack(1, A, B), end_s=10.0, limit_m=0.45, arrive_m=0.2)
    assert not watch.offer((2.0, 0.1, -3.0), now_s=5.0)  # under way, on the line
    assert not watch.offer((3.5, 0.0, -3.0), now_s=10.5)  # motion over, 0.5 m short
    assert not watch.arrived
    assert watch.offer((3.9, 0.0, -3.0), now_s=11.0)  # within 0.2 m of the end
    assert watch.arrived and not watch.off_track


def test_segment_watch_off_track_only_once_it_was_near_the_line() -> None:
    watch = SegmentWatch(SegmentTrack(1, A, B), end_s=10.0, limit_m=0.45, arrive_m=0.2)
    # still catching up with the previous motion, 0.9 m off: not this segment's fault
    assert not watch.offer((0.0, 0.9, -3.0), now_s=0.1)
    assert not watch.offer((0.5, 0.3, -3.0), now_s=0.5)  # now near the line
    assert watch.offer((1.0, 0.5, -3.0), now_s=1.0)  # and then 0.5 m off it
    assert watch.off_track
    # take-off and return are not planned segments: never off the track
    free = SegmentWatch(SegmentTrack(-1, A, B), end_s=1.0, limit_m=None, arrive_m=0.2)
    assert not free.offer((1.0, 2.0, -3.0), now_s=0.5) and not free.off_track


# ---------------------------------------------------------- feed-forward of the setpoints


def _ned(sp) -> tuple[float, float, float]:
    return (sp.pose.north_m, sp.pose.east_m, sp.pose.down_m)


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 30.0])
def test_setpoint_feed_forward_is_the_ned_derivative_of_the_position(heading_deg) -> None:
    # what goes out: NED velocity = d/dt of the NED position sent, NED acceleration = d/dt
    # of that velocity, in any heading of the cloud frame (mission.frames converts both)
    limits = dataclasses.replace(load_vehicle(VEHICLE_YAML), max_jerk_m_s3=2.0)
    motion = segment_motion(PathRow(12.0, 9.5, 1.5, 0.0, 0.0, False),
                            PathRow(13.0, 6.2, 3.1, 0.0, 0.0, False), limits)
    align = Alignment.for_path((12.0, 9.5, 1.5), 1.5, None, math.radians(heading_deg))
    at = motion_setpoints(motion, align, "acceleration")
    h = 1e-5
    for t in (0.2, 0.7, motion.duration_s / 2, motion.duration_s - 0.3):
        before, now, after = at(t - h), at(t), at(t + h)
        dpos = [(b - a) / (2 * h) for a, b in zip(_ned(before), _ned(after), strict=True)]
        dvel = [(b - a) / (2 * h) for a, b in zip(before.velocity_m_s, after.velocity_m_s,
                                                  strict=True)]
        assert dpos == pytest.approx(now.velocity_m_s, abs=1e-6)
        assert dvel == pytest.approx(now.accel_m_s2, abs=1e-4)
    climbing = at(motion.duration_s / 2)
    assert climbing.velocity_m_s[2] < 0  # up is negative down
    end = at(motion.duration_s + 1.0)  # after the motion: at rest at the end
    assert end.velocity_m_s == (0.0, 0.0, 0.0) and end.accel_m_s2 == (0.0, 0.0, 0.0)
    assert at(0.5).accel_m_s2 is not None
    assert motion_setpoints(motion, align, "velocity")(0.5).accel_m_s2 is None
    plain = motion_setpoints(motion, align, "none")(0.5)
    assert plain.velocity_m_s is None and plain.accel_m_s2 is None
