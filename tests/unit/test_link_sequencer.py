"""The sequencer's decisions (link/sequencer.py, link/capture_step.py), worked numbers."""

from __future__ import annotations

import math

import pytest

from link import wire
from link.capture_policy import CapturePolicy, Chooser, Sample
from link.capture_step import Miss, View, pose_at_shot, pose_errors, sample_of, window_miss
from link.results import MissingCapture, MissReason
from link.sequencer import (
    AfterOutage,
    after_outage,
    first_pass,
    join_order,
    nearest_segment,
    revisit,
    via,
)
from link.telemetry import VehicleState
from mission.frames import Alignment, CloudPose, NedSetpoint, ViewOffset
from mission.margins import CaptureMargins

POLICY = CapturePolicy(ideal_error_m=0.10, tolerance_m=0.30, latency_s=0.5,
                       max_yaw_rad=math.radians(5.0), window_s=4.0)


def _miss(row: int, unconfirmed: bool = False) -> MissingCapture:
    return MissingCapture(0, row, "x", unconfirmed)


def test_first_pass_flies_to_the_last_capture_still_to_take() -> None:
    assert first_pass((2, 5, 9), frozenset()) == (list(range(10)), [2, 5, 9])
    assert first_pass((2, 5, 9), frozenset({9})) == (list(range(6)), [2, 5])  # --resume
    assert first_pass((2, 5, 9), frozenset({2, 5, 9})) == ([0], [])


def test_second_chance_goes_back_along_the_rows_to_the_farthest_miss() -> None:
    # at row 9, rows 2 and 5 missing: back to 2, photographing 5 on the way
    assert revisit([_miss(5), _miss(2)], 9) == [9, 8, 7, 6, 5, 4, 3, 2]
    # a miss ahead (the first pass was cut short there): forward to it
    assert revisit([_miss(11)], 9) == [9, 10, 11]
    # behind and ahead: the one behind first
    assert revisit([_miss(11), _miss(2)], 9)[-1] == 2
    # triggered and acked but unconfirmed: the camera may hold it, never retaken
    assert revisit([_miss(5, unconfirmed=True)], 9) == []
    assert revisit([], 9) == []


def test_after_an_outage_judge_the_fresh_state() -> None:
    pose = NedSetpoint(0.0, 0.0, -3.0, 0.0)
    assert after_outage(VehicleState(armed=False, pose=pose)) is AfterOutage.LANDED
    assert after_outage(VehicleState(armed=True, landed=wire.Landed.ON_GROUND,
                                     pose=pose)) is AfterOutage.LANDED
    assert after_outage(VehicleState(armed=True, landed=wire.Landed.IN_AIR)) \
        is AfterOutage.LANDED  # no position: nothing to take control at
    assert after_outage(VehicleState(armed=True, landed=wire.Landed.LANDING,
                                     pose=pose)) is AfterOutage.LANDING
    assert after_outage(VehicleState(armed=True, landed=wire.Landed.IN_AIR,
                                     pose=pose)) is AfterOutage.FLYING


def test_via_is_a_plain_row_through_the_pose() -> None:
    row = via(CloudPose(1.0, 2.0, 3.0, 0.5))
    assert (row.x_m, row.y_m, row.z_m, row.yaw_rad, row.hold_s, row.capture) == \
        (1.0, 2.0, 3.0, 0.5, 0.0, False)


def test_sample_error_speed_and_wrapped_yaw() -> None:
    target = NedSetpoint(0.0, 0.0, -5.0, 3.1)
    state = VehicleState(pose=NedSetpoint(0.3, 0.4, -5.0, -3.1), position_time_s=12.5,
                         velocity_m_s=(0.0, 0.06, 0.08), estimate_accuracy_m=0.2)
    sample = sample_of(target, state)
    assert sample.time_s == 12.5 and sample.error_m == pytest.approx(0.5)
    assert sample.speed_m_s == pytest.approx(0.1)
    assert sample.yaw_error_rad == pytest.approx(2 * math.pi - 6.2)  # across +-pi: 0.083
    assert sample.accuracy_m == 0.2
    assert sample_of(target, VehicleState(pose=target, position_time_s=1.0)) is None


def test_pose_errors_of_a_capture() -> None:
    pos, yaw = pose_errors(CloudPose(1.0, 2.0, 3.0, 0.0), CloudPose(1.3, 2.4, 3.0, -0.05))
    assert pos == pytest.approx(0.5) and yaw == pytest.approx(0.05)


def test_a_window_without_positions_is_no_position() -> None:
    miss = window_miss(Chooser(POLICY, 0.0))
    assert miss.kind is MissReason.NO_POSITION
    assert miss.text() == "no position from the vehicle during the 4 s window"


def test_a_window_never_in_tolerance_says_the_best_it_saw() -> None:
    chooser = Chooser(POLICY, 0.0)
    for t, error in ((1.0, 0.50), (2.0, 0.4567), (4.0, 0.60)):
        chooser.offer(Sample(time_s=t, error_m=error, speed_m_s=0.0, yaw_error_rad=0.0))
    miss = window_miss(chooser)
    assert miss.kind is MissReason.OUT_OF_TOLERANCE and miss.best_m == pytest.approx(0.4567)
    assert miss.text() == ("never within the tolerance of 0.30 m (yaw within 5.0 deg) during "
                           "the 4 s window; best 0.46 m")
    assert not miss.unconfirmed


def test_a_camera_miss_keeps_the_camera_s_words() -> None:
    miss = Miss(MissReason.NOT_CONFIRMED, camera="acknowledged, but no confirmation within "
                                                 "2 s", unconfirmed=True)
    assert miss.text() == "acknowledged, but no confirmation within 2 s" and miss.unconfirmed


# a path of four rows: along north 2 m, then east 2 m, then down 1 m (NED)
ROWS = [(0.0, 0.0, -2.0), (2.0, 0.0, -2.0), (2.0, 2.0, -2.0), (2.0, 2.0, -1.0)]


def test_nearest_segment_of_a_vehicle_taken_over_in_the_air() -> None:
    # 0.1 m east of the middle of segment 0-1
    assert nearest_segment(ROWS, (1.0, 0.1, -2.0)) == pytest.approx((0, 0.1))
    # hovering at row 2 exactly: the earlier of the two segments that meet there
    assert nearest_segment(ROWS, (2.0, 2.0, -2.0)) == (1, 0.0)
    # 0.3 m below the middle of the vertical segment 2-3 in north: 0.3 m off
    segment, off = nearest_segment(ROWS, (2.3, 2.0, -1.5))
    assert segment == 2 and off == pytest.approx(0.3)
    # a one-row path is its own segment
    assert nearest_segment(ROWS[:1], (0.0, 3.0, -2.0)) == (0, 3.0)


def test_join_order_goes_on_then_back_along_the_rows_only() -> None:
    # killed on segment 1-2 with captures 2 and 3 left: on from row 2
    assert join_order(1, [2, 3], 4) == [2, 3]
    # capture 1 left behind (missed earlier) and 3 ahead: on to 3, back to 1
    assert join_order(1, [1, 3], 4) == [2, 3, 2, 1]
    # only behind: back from the segment's start
    assert join_order(2, [1], 4) == [2, 1]
    # at row 2 (segment 1) with capture 2 still to take: joins at row 2 itself
    assert join_order(1, [2], 4) == [2]
    # nothing left: the nearer end, then the flight returns and lands
    assert join_order(1, [], 4) == [1]
    for order in (join_order(1, [1, 3], 4), join_order(0, [3], 4)):
        assert all(abs(a - b) == 1 for a, b in zip(order, order[1:], strict=False))


def test_the_sample_offset_is_in_the_planned_cameras_axes() -> None:
    # the demo's wall: the camera looks along -y (cloud), i.e. south; NED origin at the
    # take-off point (12, 9.5, 0), heading 0 (ENU). 0.1 m east, 0.2 m south, 0.05 m up of
    # the planned pose: 0.1 m to the camera's left, 0.2 m toward the wall, 0.05 m up
    align = Alignment((12.0, 9.5, 0.0), 0.0)
    planned = CloudPose(11.0, 6.0, 3.0, -math.pi / 2)
    target = align.to_ned(planned)
    state = VehicleState(pose=NedSetpoint(target.north_m - 0.2, target.east_m + 0.1,
                                          target.down_m - 0.05, target.yaw_rad),
                         position_time_s=3.0, velocity_m_s=(0.0, 0.0, 0.0))
    sample = sample_of(target, state, View(planned, 0.0, align))
    o = sample.offset
    assert (o.right_m, o.up_m, o.forward_m) == pytest.approx((-0.1, 0.05, 0.2))
    # against the demo's first capture's margins (along 0.2671, up 0.2001, depth 0.9958):
    # 0.1 / 0.2671 + 0.2 / 0.9958 = 0.575 of them, for an error of 0.229 m
    margins = CaptureMargins(0.2671, 0.2001, 0.9958, 0.6464)
    policy = CapturePolicy(0.10, 0.2001, 0.15, math.radians(2.0), 16.0, margins)
    assert sample.error_m == pytest.approx(0.2291, abs=1e-4)
    assert policy.use(sample) == pytest.approx(0.1 / 0.2671 + 0.2 / 0.9958)
    # and a miss of such a row names the share it saw
    chooser = Chooser(policy, 0.0)
    chooser.offer(Sample(1.0, 0.31, 0.0, 0.0, offset=ViewOffset(0.0, 0.25, 0.1)))
    assert window_miss(chooser).text().endswith("best 0.31 m, 135 % of its per-axis margins")


def test_the_logged_pose_is_the_report_nearest_the_shot_carried_on_to_it():
    # chosen at 22.594 s moving 5 cm/s north and 1 cm/s up; the camera shot at 22.761 s
    # (a loaded host's round trip); the latest report, at 23.0 s, is further from it
    chosen = VehicleState(pose=NedSetpoint(1.0, 2.0, -5.0, 0.3), position_time_s=22.594,
                          velocity_m_s=(0.05, 0.0, -0.01))
    latest = VehicleState(pose=NedSetpoint(1.02, 2.0, -5.004, 0.3), position_time_s=23.0,
                          velocity_m_s=(0.04, 0.0, 0.0))
    moved = pose_at_shot(chosen, latest, 22.761)  # 8.35 mm north, 1.67 mm up
    assert moved.north_m == pytest.approx(1.00835, abs=1e-9)
    assert moved.east_m == 2.0 and moved.yaw_rad == 0.3
    assert moved.down_m == pytest.approx(-5.00167, abs=1e-9)
    # shot at 22.95 s: the latest report is nearer, carried back 0.05 s
    back = pose_at_shot(chosen, latest, 22.95)
    assert back.north_m == pytest.approx(1.018, abs=1e-9) and back.down_m == -5.004
    # no shot time (CAMERA_FEEDBACK, the count's word), no velocity, or a confirmation
    # more than 1 s from every report (not this moment's shot): the chosen pose as it is
    assert pose_at_shot(chosen, latest, None) == chosen.pose
    assert pose_at_shot(chosen, latest, math.nan) == chosen.pose
    assert pose_at_shot(chosen, latest, 24.5) == chosen.pose
    still = VehicleState(pose=chosen.pose, position_time_s=22.594)
    assert pose_at_shot(still, still, 22.7) == chosen.pose
