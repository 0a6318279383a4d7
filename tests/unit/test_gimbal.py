"""Gimbal pointing: the quaternion's pitch, the command parameters, the pre-flight verdict
and the messages, with worked numbers (issue 10)."""

from __future__ import annotations

import math

import pytest

from link import wire
from link.capture_step import Miss, pitch_fields
from link.gimbal import Pointing
from link.gimbal_check import judge, pitched_captures
from link.progress import pitch_summary
from link.results import CaptureRecord, FlightResult, MissReason, Outcome
from mission.frames import CloudPose
from mission.path import MissionPath, PathRow


def _q(yaw_deg: float, pitch_deg: float, roll_deg: float = 0.0) -> tuple[float, ...]:
    """q = qz(yaw) * qy(pitch) * qx(roll), the ZYX order (Hamilton w, x, y, z)."""
    cy, sy = math.cos(math.radians(yaw_deg) / 2), math.sin(math.radians(yaw_deg) / 2)
    cp, sp = math.cos(math.radians(pitch_deg) / 2), math.sin(math.radians(pitch_deg) / 2)
    cr, sr = math.cos(math.radians(roll_deg) / 2), math.sin(math.radians(roll_deg) / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def test_quaternion_pitch_as_the_real_autopilots_report_it() -> None:
    # PX4 1.15 SIH after PITCHYAW -30 deg: q = [0.9659, 0, -0.2588, 0] (GIMBAL_FACTS.md)
    assert math.degrees(wire.quaternion_pitch_rad(0.9659258, 0.0, -0.2588190, 0.0)) == \
        pytest.approx(-30.0, abs=1e-4)
    # ArduPilot 4.7 servo mount clamped at +20 deg: q = [0.9848, 0, 0.1736, 0]
    assert math.degrees(wire.quaternion_pitch_rad(0.98480775, 0.0, 0.17364818, 0.0)) == \
        pytest.approx(20.0, abs=1e-4)
    assert wire.quaternion_pitch_rad(1.0, 0.0, 0.0, 0.0) == 0.0


def test_quaternion_pitch_ignores_yaw_and_roll_and_scale() -> None:
    for yaw in (-170.0, 0.0, 90.0, 180.0):  # vehicle-frame or earth-frame yaw alike
        assert math.degrees(wire.quaternion_pitch_rad(*_q(yaw, -45.0))) == \
            pytest.approx(-45.0, abs=1e-9)
    assert math.degrees(wire.quaternion_pitch_rad(*_q(30.0, 12.5, 5.0))) == \
        pytest.approx(12.5, abs=1e-9)
    doubled = tuple(2 * v for v in _q(0.0, -60.0))
    assert math.degrees(wire.quaternion_pitch_rad(*doubled)) == pytest.approx(-60.0)
    straight_down = _q(0.0, -90.0)
    assert wire.quaternion_pitch_rad(*straight_down) == pytest.approx(-math.pi / 2)
    assert math.isnan(wire.quaternion_pitch_rad(0.0, 0.0, 0.0, 0.0))
    assert math.isnan(wire.quaternion_pitch_rad(math.nan, 0.0, 0.0, 0.0))


def test_command_parameters_are_degrees_with_the_right_flags() -> None:
    px4 = wire.gimbal_pitchyaw_params(math.radians(-30.0), nan_unused=True)
    assert px4[0] == pytest.approx(-30.0) and px4[1] == 0.0
    assert math.isnan(px4[2]) and math.isnan(px4[3])
    assert px4[4] == 8.0 and px4[6] == 0.0  # GIMBAL_MANAGER_FLAGS_PITCH_LOCK, all gimbals
    ardupilot = wire.gimbal_pitchyaw_params(math.radians(15.0), nan_unused=False)
    assert ardupilot[:4] == pytest.approx((15.0, 0.0, 0.0, 0.0))
    assert all(math.isfinite(v) for v in ardupilot)  # NaN kills ArduPilot's SITL
    assert wire.mount_control_params(math.radians(-20.0)) == pytest.approx(
        (-20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0))  # mode 2: MAVLINK_TARGETING
    assert wire.gimbal_configure_params()[:4] == (255.0, 190.0, -1.0, -1.0)


def _path(*pitches_deg: float | None) -> MissionPath:
    """Rows 0..n-1; a number is a capture at that pitch, None a via row (pitch 0)."""
    return MissionPath(tuple(
        PathRow(float(i), 0.0, 2.0, 0.0, 1.0, p is not None,
                pitch_rad=0.0 if p is None else math.radians(p))
        for i, p in enumerate(pitches_deg)), "path.csv")


def test_a_level_path_needs_no_gimbal() -> None:
    verdict = judge(_path(None, 0.0, 0.0), "px4", None)
    assert verdict.ok and not verdict.needed
    assert pitched_captures(_path(None, -10.0, 0.0, 20.0)) == (1, 3)


def test_no_gimbal_refuses_with_the_fix_per_autopilot() -> None:
    px4 = judge(_path(None, 0.0, -30.0, -45.0), "px4", None)
    assert not px4.ok and px4.needed and "\n" not in px4.message
    assert px4.message.startswith("path.csv: row 2: pitch -30.0 deg (2 captures pitch the "
                                  "camera), but the vehicle reports no gimbal")
    assert "MNT_MODE_IN 4" in px4.message and "gimbal_pitch_max_deg = 0" in px4.message
    ardupilot = judge(_path(None, 10.0), "ardupilot", None)
    assert "MNT1_TYPE" in ardupilot.message and "SERVOn_FUNCTION 7" in ardupilot.message


def test_a_pitch_outside_the_reported_range_is_refused() -> None:
    limits = (math.radians(-90.0), math.radians(20.0))  # ArduPilot's MNT1_PITCH_MIN/MAX
    assert judge(_path(None, -90.0, 20.0, 0.0), "ardupilot", limits).ok
    high = judge(_path(None, -30.0, 25.0, 40.0), "ardupilot", limits)
    assert not high.ok and high.message == (
        "path.csv: row 2: pitch 25.0 deg is outside the gimbal's reported range -90.0 .. "
        "20.0 deg (2 captures outside); plan with gimbal_pitch_min_deg / "
        "gimbal_pitch_max_deg within it")
    # a level capture of a pitched path is pointed too: a gimbal that cannot look level
    down_only = (math.radians(-90.0), math.radians(-10.0))
    assert "row 1: pitch 0.0 deg" in judge(_path(None, 0.0, -30.0), "px4", down_only).message


def test_the_miss_and_the_log_fields_of_a_gimbal_that_did_not_get_there() -> None:
    miss = Miss(MissReason.GIMBAL_NOT_SETTLED, window_s=5.0, pitch_rad=math.radians(-30.0),
                measured_rad=math.radians(-12.25), pitch_tolerance_rad=math.radians(2.0))
    assert miss.text() == ("gimbal at -12.2 deg, not within 2.0 deg of the planned pitch "
                           "-30.0 deg within 5 s")
    silent = Miss(MissReason.GIMBAL_NOT_SETTLED, window_s=5.0, pitch_rad=0.5,
                  pitch_tolerance_rad=0.01)
    assert silent.text().startswith("no gimbal attitude report, not within 0.6 deg")
    fields = pitch_fields(Pointing(-0.5, -0.49, True, 0.31, 1), -0.4925)
    assert fields == {"pitch_commanded_rad": -0.5, "pitch_measured_rad": -0.4925,
                      "pitch_error_rad": 0.0075, "gimbal_waited_s": 0.31,
                      "gimbal_commands": 1}
    assert pitch_fields(None, None) == {}


def test_the_summary_names_the_worst_pitch_error() -> None:
    pose = CloudPose(0.0, 0.0, 2.0, 0.0)

    def capture(row: int, commanded: float | None, measured: float | None) -> CaptureRecord:
        return CaptureRecord(index=row, row=row, planned=pose, actual=pose,
                             position_error_m=0.0, yaw_error_rad=0.0, time_s=1.0,
                             image_index=row, attempts=1, pitch_commanded_rad=commanded,
                             pitch_measured_rad=measured)

    result = FlightResult(Outcome.COMPLETED, "ok", (
        capture(1, math.radians(-30.0), math.radians(-29.6)),
        capture(3, math.radians(10.0), math.radians(10.75)),
        capture(5, None, None)), (), 3, 0, (), "landed", "px4", 10.0)
    assert pitch_summary(result) == "; worst pitch error 0.75 deg (row 3)"
    level = FlightResult(Outcome.COMPLETED, "ok", (capture(5, None, None),), (), 1, 0, (),
                         "landed", "px4", 10.0)
    assert pitch_summary(level) == ""
