"""Cloud frame <-> local NED with worked numbers, an offset origin and yaw wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.frames import Alignment, CloudPose, NedSetpoint, view_offset, wrap_pi

PI = math.pi


def _ned(s: NedSetpoint) -> tuple[float, float, float, float]:
    return (s.north_m, s.east_m, s.down_m, s.yaw_rad)


def _cloud(p: CloudPose) -> tuple[float, float, float, float]:
    return (p.x_m, p.y_m, p.z_m, p.yaw_rad)


@pytest.mark.parametrize(("angle", "expected"), [
    (0.0, 0.0), (PI, -PI), (-PI, -PI), (3 * PI, -PI), (PI / 2, PI / 2),
    (-3 * PI / 2, PI / 2), (2 * PI, 0.0), (7.0, 7.0 - 2 * PI),
    (float(np.nextafter(-PI, -10)), -PI),  # just below -pi must not come back as +pi
    (float(np.nextafter(PI, 0)), -PI),  # within an ulp of pi: rounds to the same angle
])
def test_wrap_pi(angle: float, expected: float) -> None:
    wrapped = wrap_pi(angle)
    assert wrapped == pytest.approx(expected, abs=1e-12)
    assert -PI <= wrapped < PI


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_wrap_pi_range_and_equivalence(angle: float) -> None:
    wrapped = wrap_pi(angle)
    assert -PI <= wrapped < PI
    assert math.cos(wrapped) == pytest.approx(math.cos(angle), abs=1e-6)
    assert math.sin(wrapped) == pytest.approx(math.sin(angle), abs=1e-6)


def test_heading_0_is_enu() -> None:
    # Origin at (0,0,0): cloud x east, y north, z up.
    align = Alignment(origin_m=(0.0, 0.0, 0.0), heading_rad=0.0)
    # 3 m east, 4 m north, 2 m up, camera looking north (cloud yaw +90 deg).
    ned = align.to_ned(CloudPose(3.0, 4.0, 2.0, PI / 2))
    assert _ned(ned) == pytest.approx((4.0, 3.0, -2.0, 0.0))
    # looking along +x (east) is NED yaw +90 deg; along -y (south) is 180 deg
    assert align.to_ned(CloudPose(0, 0, 0, 0.0)).yaw_rad == pytest.approx(PI / 2)
    assert align.to_ned(CloudPose(0, 0, 0, -PI / 2)).yaw_rad == pytest.approx(-PI)


def test_heading_90_deg() -> None:
    # heading 90 deg: local east is the cloud's +y, local north is the cloud's -x.
    align = Alignment(origin_m=(0.0, 0.0, 0.0), heading_rad=PI / 2)
    ned = align.to_ned(CloudPose(1.0, 0.0, 0.0, 0.0))  # 1 m along +x, looking along +x
    assert _ned(ned) == pytest.approx((-1.0, 0.0, 0.0, -PI), abs=1e-12)  # south
    ned = align.to_ned(CloudPose(0.0, 2.0, 0.0, PI / 2))  # 2 m along +y, looking +y
    assert _ned(ned) == pytest.approx((0.0, 2.0, 0.0, PI / 2), abs=1e-12)  # east


def test_offset_origin_and_default_take_off_point() -> None:
    # Default: the vehicle arms takeoff_height_m below the first row.
    align = Alignment.for_path((12.0, 9.5, 1.5), 1.5, None, 0.0)
    assert align.origin_m == (12.0, 9.5, 0.0)
    first = align.to_ned(CloudPose(12.0, 9.5, 1.5, PI / 2))
    assert _ned(first) == pytest.approx((0.0, 0.0, -1.5, 0.0))
    window = align.to_ned(CloudPose(10.0, 5.0, 4.0, -PI / 2))  # 2 m west, 4.5 m south
    assert _ned(window) == pytest.approx((-4.5, -2.0, -4.0, -PI))
    # A configured origin wins over the default.
    fixed = Alignment.for_path((12.0, 9.5, 1.5), 1.5, (10.0, 10.0, -1.0), 0.0)
    assert fixed.origin_m == (10.0, 10.0, -1.0)
    assert _ned(fixed.to_ned(CloudPose(12.0, 9.5, 1.5, 0.0))) == pytest.approx(
        (-0.5, 2.0, -2.5, PI / 2))


def test_offset_origin_with_heading_30_deg() -> None:
    h = math.radians(30)
    align = Alignment(origin_m=(1.0, 2.0, 3.0), heading_rad=h)
    # A point 2 m along the direction 30 deg from +x is 2 m due east.
    p = CloudPose(1.0 + 2 * math.cos(h), 2.0 + 2 * math.sin(h), 4.0, h)
    assert _ned(align.to_ned(p)) == pytest.approx((0.0, 2.0, -1.0, PI / 2), abs=1e-12)


def test_yaw_wrap_at_plus_minus_pi() -> None:
    align = Alignment(origin_m=(0.0, 0.0, 0.0), heading_rad=0.0)
    # cloud yaw just past +pi and just below -pi (looking west) is NED yaw -90 deg
    for yaw in (PI + 1e-9, -PI - 1e-9, 3 * PI, -PI):
        assert align.to_ned(CloudPose(0, 0, 0, yaw)).yaw_rad == pytest.approx(-PI / 2)
    # NED yaw 180 and -180 deg (south) are both cloud yaw -90 deg
    for yaw in (PI, -PI):
        back = align.to_cloud(NedSetpoint(0, 0, 0, yaw))
        assert back.yaw_rad == pytest.approx(-PI / 2)
    # a heading of 350 deg and one of -10 deg are the same alignment
    a = Alignment(origin_m=(0, 0, 0), heading_rad=math.radians(350))
    b = Alignment(origin_m=(0, 0, 0), heading_rad=math.radians(-10))
    pose = CloudPose(3.0, -1.0, 2.0, 3.1)
    assert _ned(a.to_ned(pose)) == pytest.approx(_ned(b.to_ned(pose)), abs=1e-9)


def _same_angle(a: float, b: float) -> bool:
    return abs(wrap_pi(a - b)) < 1e-9


coord = st.floats(-1e4, 1e4, allow_nan=False)
angle = st.floats(-2 * PI, 2 * PI, allow_nan=False)


@given(x=coord, y=coord, z=coord, yaw=angle, ox=coord, oy=coord, oz=coord, heading=angle)
def test_round_trip_cloud_ned_cloud(x, y, z, yaw, ox, oy, oz, heading) -> None:
    align = Alignment(origin_m=(ox, oy, oz), heading_rad=heading)
    ned = align.to_ned(CloudPose(x, y, z, yaw))
    assert -PI <= ned.yaw_rad < PI
    back = align.to_cloud(ned)
    assert _cloud(back)[:3] == pytest.approx((x, y, z), abs=1e-7)
    assert _same_angle(back.yaw_rad, yaw)
    # distances are kept (a rotation and a translation)
    assert math.hypot(ned.north_m, ned.east_m) == pytest.approx(
        math.hypot(x - ox, y - oy), abs=1e-7)


@given(n=coord, e=coord, d=coord, yaw=angle, heading=angle)
def test_round_trip_ned_cloud_ned(n, e, d, yaw, heading) -> None:
    align = Alignment(origin_m=(5.0, -3.0, 1.0), heading_rad=heading)
    again = align.to_ned(align.to_cloud(NedSetpoint(n, e, d, yaw)))
    assert _ned(again)[:3] == pytest.approx((n, e, d), abs=1e-7)
    assert _same_angle(again.yaw_rad, yaw)


def test_vector_to_ned_turns_with_the_heading() -> None:
    # heading 0: cloud x east, y north, z up -> (north, east, down) = (y, x, -z)
    assert Alignment((0.0, 0.0, 0.0)).vector_to_ned((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)
    # heading 90 deg (east is 90 deg counter-clockwise from cloud +x): +x points south
    align = Alignment((5.0, 5.0, 0.0), math.pi / 2)
    n, e, d = align.vector_to_ned((1.0, 0.0, 0.0))
    assert (round(n, 12), round(e, 12), d) == (-1.0, 0.0, -0.0)
    # the same as the difference of two converted points
    a, b = align.to_ned(CloudPose(5.0, 5.0, 0.0, 0.0)), align.to_ned(CloudPose(6.0, 5.0, 0.0, 0.0))
    assert (b.north_m - a.north_m, b.east_m - a.east_m) == pytest.approx((n, e))


def test_view_offset_in_the_planned_cameras_axes() -> None:
    # looking along -y (the demo's wall): the camera's right is -x, forward -y
    planned = CloudPose(10.0, 6.0, 3.0, -PI / 2)
    o = view_offset(planned, CloudPose(10.1, 5.8, 3.05, 0.3))
    assert (o.right_m, o.up_m, o.forward_m) == pytest.approx((-0.1, 0.05, 0.2))
    # pitched up 0.1 rad: up and forward turn about the right axis
    p = view_offset(planned, CloudPose(10.1, 5.8, 3.05, 0.3), 0.1)
    assert p.right_m == pytest.approx(-0.1)
    assert p.up_m == pytest.approx(math.cos(0.1) * 0.05 - math.sin(0.1) * 0.2)
    assert p.forward_m == pytest.approx(math.cos(0.1) * 0.2 + math.sin(0.1) * 0.05)
