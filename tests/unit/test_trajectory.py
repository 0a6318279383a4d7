"""Motion along the path: worked durations, limits never exceeded, yaw the short way."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.config import VehicleConfig, load_vehicle
from mission.path import MissionPath, PathRow, parse_padded
from mission.trajectory import (
    format_padded,
    plan_timing,
    sample,
    sample_pitch,
    segment_motion,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
BASE = load_vehicle(CONFIGS / "vehicle.yaml")
# Round numbers for the worked examples: 1.5 m/s h, 0.8 m/s v, 1 m/s^2, 45 deg/s; no
# jerk limit (the trapezoid) and no vertical acceleration limit unless JERKY says 2 m/s^3.
LIMITS = dataclasses.replace(BASE, max_speed_h_m_s=1.5, max_speed_v_m_s=0.8,
                             max_accel_m_s2=1.0, max_yaw_rate_rad_s=math.pi / 4,
                             max_jerk_m_s3=None, max_accel_v_m_s2=None)
JERKY = dataclasses.replace(LIMITS, max_jerk_m_s3=2.0)


def row(x: float, y: float, z: float, yaw: float = 0.0, hold: float = 0.0,
        capture: bool = False) -> PathRow:
    return PathRow(x, y, z, yaw, hold, capture)


def test_trapezoid_horizontal_worked() -> None:
    # 10 m at 1.5 m/s, 1 m/s^2: 1.5 s up, 1.5 s down (2.25 m), 7.75 m cruising (5.1667 s).
    seg = segment_motion(row(0, 0, 2), row(10, 0, 2), LIMITS)
    assert seg.duration_s == pytest.approx(10 / 1.5 + 1.5)
    assert seg.cruise_speed_m_s == pytest.approx(1.5)
    pose, vel = seg.at(1.0)  # accelerating: s = 0.5 m, v = 1 m/s
    assert (pose.x_m, vel[0]) == pytest.approx((0.5, 1.0))
    pose, vel = seg.at(seg.duration_s / 2)
    assert (pose.x_m, vel[0]) == pytest.approx((5.0, 1.5))


def test_triangle_short_segment_worked() -> None:
    # 1 m < v^2/a = 2.25 m: never reaches cruise; t = 2 sqrt(L/a) = 2 s, peak 1 m/s.
    seg = segment_motion(row(0, 0, 2), row(0, 1, 2), LIMITS)
    assert seg.duration_s == pytest.approx(2.0)
    pose, vel = seg.at(1.0)
    assert (pose.y_m, vel[1]) == pytest.approx((0.5, 1.0))


def test_vertical_and_diagonal_limits_worked() -> None:
    up = segment_motion(row(0, 0, 1), row(0, 0, 5), LIMITS)  # 4 m at 0.8 m/s
    assert up.duration_s == pytest.approx(4 / 0.8 + 0.8)
    # 3 m across, 4 m up: horizontal share 0.6 allows 2.5 m/s, vertical share 0.8
    # allows 1.0 m/s along the line -> 5 m at 1 m/s + 1 s of ramps = 6 s.
    diag = segment_motion(row(0, 0, 1), row(3, 0, 5), LIMITS)
    assert diag.cruise_speed_m_s == pytest.approx(1.0)
    assert diag.duration_s == pytest.approx(6.0)
    _, vel = diag.at(3.0)
    assert vel == pytest.approx((0.6, 0.0, 0.8))


def test_turn_longer_than_translation_stretches_the_segment() -> None:
    # 1 m needs 2 s; a half turn at 45 deg/s needs 4 s: the segment lasts 4 s, and the
    # translation is slowed (L/v + v/a = 4 -> v = 2 - sqrt(3) m/s) to end with the turn.
    seg = segment_motion(row(0, 0, 2, 0.0), row(1, 0, 2, math.pi - 1e-12), LIMITS)
    assert seg.duration_s == pytest.approx(4.0)
    assert seg.cruise_speed_m_s == pytest.approx(2 - math.sqrt(3))
    assert abs(seg.yaw_rate_rad_s) == pytest.approx(math.pi / 4)
    half, _ = seg.at(2.0)
    assert (half.x_m, half.yaw_rad) == pytest.approx((0.5, math.pi / 2))


def test_pure_turn_and_duplicate_rows() -> None:
    turn = segment_motion(row(1, 1, 2, 0.0), row(1, 1, 2, math.pi / 2), LIMITS)
    assert turn.duration_s == pytest.approx(2.0)
    pose, vel = turn.at(1.0)
    assert (pose.x_m, pose.yaw_rad, *vel) == pytest.approx((1, math.pi / 4, 0, 0, 0))
    same = segment_motion(row(1, 1, 2), row(1, 1, 2), LIMITS)
    assert same.duration_s == 0.0
    assert same.at(0.5)[0] == same.end


def test_yaw_wrap_takes_the_short_way() -> None:
    # From +3.0 to -3.0 rad: the short way is +0.283 rad across +-pi, not -6 rad.
    seg = segment_motion(row(0, 0, 2, 3.0), row(0, 0, 2, -3.0), LIMITS)
    assert seg.yaw_change_rad == pytest.approx(2 * math.pi - 6.0)
    assert seg.duration_s == pytest.approx((2 * math.pi - 6.0) / (math.pi / 4))
    yaws = [seg.at(t)[0].yaw_rad for t in np.linspace(0, seg.duration_s, 50)]
    assert all(abs(y) >= 3.0 - 1e-9 for y in yaws)
    assert all(-math.pi <= y <= math.pi for y in yaws)


def _check_limits(a: PathRow, b: PathRow, limits: VehicleConfig) -> None:
    seg = segment_motion(a, b, limits)
    n = 800
    ts = np.linspace(0.0, seg.duration_s, n + 1)
    states = [seg.at(float(t)) for t in ts]
    pos = np.array([[p.x_m, p.y_m, p.z_m] for p, _ in states])
    vel = np.array([v for _, v in states])
    yaw = np.unwrap([p.yaw_rad for p, _ in states])
    eps = 1e-6
    assert np.all(np.hypot(vel[:, 0], vel[:, 1]) <= limits.max_speed_h_m_s + eps)
    assert np.all(np.abs(vel[:, 2]) <= limits.max_speed_v_m_s + eps)
    assert np.allclose(pos[0], a.position_m) and np.allclose(pos[-1], b.position_m)
    assert np.allclose(vel[0], 0) and np.allclose(vel[-1], 0)
    if seg.duration_s > 0:
        dt = seg.duration_s / n
        accel = np.linalg.norm(np.diff(vel, axis=0), axis=1) / dt
        assert np.all(accel <= limits.max_accel_m_s2 * (1 + 1e-6) + eps)
        # velocity is the derivative of position (the trapezoid rule is exact on each
        # step but the two with a kink in the speed, off by at most a dt^2 / 8 there)
        kink = limits.max_accel_m_s2 * dt * dt / 8
        assert np.allclose(np.diff(pos, axis=0), (vel[1:] + vel[:-1]) / 2 * dt,
                           rtol=0, atol=kink + 1e-9)
        if limits.max_jerk_m_s3 is not None:
            # the acceleration (the feed-forward) is continuous, its jerk within the limit
            acc = np.array([seg.acceleration(float(t)) for t in ts])
            jerk = np.linalg.norm(np.diff(acc, axis=0), axis=1) / dt
            assert np.all(jerk <= limits.max_jerk_m_s3 * (1 + 1e-6) + eps)
            assert np.all(np.linalg.norm(acc, axis=1) <= limits.max_accel_m_s2 + eps)
            if limits.max_accel_v_m_s2 is not None:
                assert np.all(np.abs(acc[:, 2]) <= limits.max_accel_v_m_s2 + eps)
        yaw_rate = np.abs(np.diff(yaw)) / dt
        assert np.all(yaw_rate <= limits.max_yaw_rate_rad_s * (1 + 1e-6) + eps)
        turned = yaw[-1] - yaw[0]
        assert abs(turned) <= math.pi + 1e-6  # the short way


coord = st.floats(-20, 20, allow_nan=False)
angle = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(a=st.tuples(coord, coord, coord, angle), b=st.tuples(coord, coord, coord, angle),
       vh=st.floats(0.2, 10), vv=st.floats(0.1, 5), acc=st.floats(0.2, 10),
       yaw_rate=st.floats(0.1, 3), jerk=st.one_of(st.none(), st.floats(0.2, 50)),
       acc_v=st.one_of(st.none(), st.floats(0.1, 10)))
def test_limits_never_exceeded(a, b, vh, vv, acc, yaw_rate, jerk, acc_v) -> None:
    limits = dataclasses.replace(BASE, max_speed_h_m_s=vh, max_speed_v_m_s=vv,
                                 max_accel_m_s2=acc, max_yaw_rate_rad_s=yaw_rate,
                                 max_jerk_m_s3=jerk, max_accel_v_m_s2=acc_v)
    _check_limits(row(*a), row(*b), limits)


MISSION = MissionPath((
    row(0, 0, 2),
    row(10, 0, 2, math.pi / 2, hold=1.0, capture=True),
    row(10, 0, 5, -3.0, hold=2.0, capture=True),
    row(0, 0, 2, 0.0, hold=5.0),  # a via-point's hold_s does not count
))


def test_plan_timing_adds_holds_on_capture_rows() -> None:
    timing = plan_timing(MISSION, LIMITS)
    s0, s1, s2 = timing.segment_s
    assert s0 == pytest.approx(10 / 1.5 + 1.5)
    assert timing.arrival_s == pytest.approx((0.0, s0, s0 + 1.0 + s1, s0 + 3.0 + s1 + s2))
    assert timing.departure_s[1] == pytest.approx(s0 + 1.0)
    assert timing.duration_s == pytest.approx(s0 + s1 + s2 + 3.0)
    hover, vel = timing.at(s0 + 0.5)
    assert (hover.x_m, hover.yaw_rad, *vel) == pytest.approx((10, math.pi / 2, 0, 0, 0))
    mid, _ = timing.at(s0 / 2)
    assert mid.x_m == pytest.approx(5.0)
    assert timing.at(1e6)[0].x_m == 0.0


def test_sample_round_trips_through_the_padded_format() -> None:
    dt = 0.2
    samples = sample(MISSION, LIMITS, dt)
    assert samples[0].x_m == 0.0 and samples[-1].z_m == 2.0
    text = format_padded(samples)
    assert text.splitlines()[0] == "0.0000,0.0000,2.0000,0.000000"
    back = parse_padded(text, "padded", dt, LIMITS.hold_s)
    assert back.captures != ()
    captured = [back.rows[i] for i in back.captures]
    assert [(r.x_m, r.z_m) for r in captured] == [(10, 2), (10, 5)]
    assert [r.hold_s for r in captured] == pytest.approx([1.0, 2.0])
    # no sample is more than one step of motion (h and v speed limits) from the next
    steps = np.diff(np.array([[p.x_m, p.y_m, p.z_m] for p in samples]), axis=0)
    assert np.max(np.hypot(steps[:, 0], steps[:, 1])) <= LIMITS.max_speed_h_m_s * dt + 1e-9
    assert np.max(np.abs(steps[:, 2])) <= LIMITS.max_speed_v_m_s * dt + 1e-9


def test_padded_format_keeps_the_pitch() -> None:
    dt = 0.2
    pitched = MissionPath(tuple(dataclasses.replace(r, pitch_rad=-0.5) if r.capture else r
                                for r in MISSION.rows), "pitched")
    text = format_padded(sample(pitched, LIMITS, dt), sample_pitch(pitched, LIMITS, dt))
    assert len(text.splitlines()[0].split(",")) == 5
    back = parse_padded(text, "padded", dt, LIMITS.hold_s)
    assert [back.rows[i].pitch_rad for i in back.captures] == [-0.5, -0.5]
    assert back.rows[0].pitch_rad == 0.0
    level = format_padded(sample(MISSION, LIMITS, dt), sample_pitch(MISSION, LIMITS, dt))
    assert level == format_padded(sample(MISSION, LIMITS, dt))


def test_sample_rejects_bad_dt() -> None:
    with pytest.raises(ValueError):
        sample(MISSION, LIMITS, 0.0)


def test_acceleration_follows_the_trapezoid() -> None:
    # 6 m along x at 1.5 m/s cruise, 1 m/s2: accelerate 1.5 s, cruise, decelerate 1.5 s
    motion = segment_motion(row(0, 0, 2), row(6, 0, 2), LIMITS)
    assert motion.acceleration(0.5) == pytest.approx((1.0, 0.0, 0.0))
    assert motion.acceleration(motion.duration_s / 2) == pytest.approx((0.0, 0.0, 0.0))
    assert motion.acceleration(motion.duration_s - 0.5) == pytest.approx((-1.0, 0.0, 0.0))
    assert motion.acceleration(-1.0) == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------- jerk-limited profile


def test_s_curve_long_segment_worked() -> None:
    # 10 m at 1.5 m/s, 1 m/s^2, 2 m/s^3: the acceleration ramps 0.5 s up to 1 m/s^2 (v =
    # j t^2 / 2 = 0.25 m/s), holds 1 s (to 1.25 m/s), ramps 0.5 s down (1.5 m/s): a ramp of
    # v/a + a/j = 2 s over v * 2 / 2 = 1.5 m; cruise 7 m; T = L / v + 2 = 8.667 s, 0.5 s
    # longer than the trapezoid.
    seg = segment_motion(row(0, 0, 2), row(10, 0, 2), JERKY)
    assert seg.duration_s == pytest.approx(10 / 1.5 + 2.0)
    assert (seg.cruise_speed_m_s, seg.accel_m_s2, seg.accel_time_s) == pytest.approx(
        (1.5, 1.0, 2.0))
    pose, vel = seg.at(0.5)
    assert (pose.x_m, vel[0], seg.acceleration(0.5)[0]) == pytest.approx((2 * 0.5 ** 3 / 6,
                                                                          0.25, 1.0))
    assert seg.at(1.5)[1][0] == pytest.approx(1.25)
    pose, vel = seg.at(2.0)
    assert (pose.x_m, vel[0], seg.acceleration(2.0)[0]) == pytest.approx((1.5, 1.5, 0.0))
    assert seg.at(seg.duration_s / 2)[0].x_m == pytest.approx(5.0)
    assert seg.acceleration(seg.duration_s - 0.25)[0] == pytest.approx(-0.5)  # j * 0.25


def test_s_curve_short_segments_worked() -> None:
    # 1 m: the ramps still reach 1 m/s^2; v (v / a + a / j) = 1 -> v = (sqrt(17) - 1) / 4
    # = 0.781 m/s, T = 1 / v + v + 0.5 = 2.562 s (trapezoid: 2 s).
    one = segment_motion(row(0, 0, 2), row(0, 1, 2), JERKY)
    v = (math.sqrt(17) - 1) / 4
    assert one.cruise_speed_m_s == pytest.approx(v)
    assert one.duration_s == pytest.approx(1 / v + v + 0.5)
    # 0.25 m: jerk phases only, 2 v sqrt(v / j) = L -> v = 2^(-5/3) m/s, peak acceleration
    # sqrt(v j) = 2^(-1/3) = 0.794 m/s^2 (below the limit), T = 4 sqrt(v / j) = 2^(2/3) s.
    short = segment_motion(row(0, 0, 2), row(0.25, 0, 2), JERKY)
    assert short.cruise_speed_m_s == pytest.approx(2 ** (-5 / 3))
    assert short.accel_m_s2 == pytest.approx(2 ** (-1 / 3))
    assert short.duration_s == pytest.approx(2 ** (2 / 3))
    assert short.at(short.duration_s / 2)[0].x_m == pytest.approx(0.125)


def test_vertical_acceleration_limit_worked() -> None:
    # 2 m straight up, vertical acceleration at most 0.5 m/s^2 (ArduPilot's z axis
    # overshot at 1 m/s^2): ramp 0.8 / 0.5 + 0.5 / 2 = 1.85 s over 1.48 m, T = 2 / 0.8 + 1.85
    limits = dataclasses.replace(JERKY, max_accel_v_m_s2=0.5)
    up = segment_motion(row(0, 0, 1), row(0, 0, 3), limits)
    assert (up.accel_m_s2, up.duration_s) == pytest.approx((0.5, 2 / 0.8 + 1.85))
    assert up.acceleration(1.0)[2] == pytest.approx(0.5)
    # 3 m across, 4 m up: along the line at most 0.5 / 0.8 = 0.625 m/s^2, vertical 0.5
    diag = segment_motion(row(0, 0, 1), row(3, 0, 5), limits)
    assert diag.accel_m_s2 == pytest.approx(0.625)
    assert diag.acceleration(1.0) == pytest.approx((0.375, 0.0, 0.5))
    # level: the vertical limit does not apply
    assert segment_motion(row(0, 0, 1), row(3, 0, 1), limits).accel_m_s2 == 1.0


def test_s_curve_turn_stretches_the_segment() -> None:
    # the half turn needs 4 s; 1 m then cruises at the v where 1 / v + ramp(v) = 4 s
    seg = segment_motion(row(0, 0, 2, 0.0), row(1, 0, 2, math.pi - 1e-12), JERKY)
    assert seg.duration_s == pytest.approx(4.0)
    v = seg.cruise_speed_m_s
    ramp = v / seg.accel_m_s2 + seg.accel_m_s2 / 2.0
    assert 1 / v + ramp == pytest.approx(4.0)
    assert seg.at(4.0 - 1e-9)[0].x_m == pytest.approx(1.0)


def test_corner_of_90_degrees_is_taken_at_rest() -> None:
    # every row is a stop: at a 90 deg corner the speed is 0 from both sides (the corner
    # speed that cuts nothing), and position, velocity and acceleration are continuous.
    corner = MissionPath((row(0, 0, 2), row(2, 0, 2), row(2, 2, 2)))
    timing = plan_timing(corner, JERKY)
    t_corner = timing.arrival_s[1]
    for t in (t_corner - 1e-6, t_corner, t_corner + 1e-6):
        pose, vel = timing.at(t)
        assert (pose.x_m, pose.y_m) == pytest.approx((2.0, 0.0), abs=1e-6)
        assert math.hypot(*vel) == pytest.approx(0.0, abs=1e-6)
    a_in = timing.segments[0].acceleration(timing.segments[0].duration_s - 1e-6)
    a_out = timing.segments[1].acceleration(1e-6)
    assert math.hypot(*a_in) == pytest.approx(0.0, abs=1e-5)  # j * 1e-6
    assert math.hypot(*a_out) == pytest.approx(0.0, abs=1e-5)


@pytest.mark.parametrize("limits", [LIMITS, JERKY], ids=["trapezoid", "s-curve"])
def test_feed_forward_is_the_derivative_of_the_position(limits: VehicleConfig) -> None:
    # a climbing diagonal: central differences of the position are the velocity, of the
    # velocity the acceleration (the S-curve's to O(h^2); the trapezoid's but at its steps)
    seg = segment_motion(row(0, 0, 1), row(3, 1, 3), limits)
    h = 1e-5
    for t in np.linspace(0.01, seg.duration_s - 0.01, 97):
        p0, p1 = seg.at(t - h)[0], seg.at(t + h)[0]
        _, vel = seg.at(t)
        dpos = [(b - a) / (2 * h) for a, b in zip((p0.x_m, p0.y_m, p0.z_m),
                                                  (p1.x_m, p1.y_m, p1.z_m), strict=True)]
        assert dpos == pytest.approx(vel, abs=1e-6)
        if limits.max_jerk_m_s3 is not None:
            dvel = [(b - a) / (2 * h) for a, b in zip(seg.at(t - h)[1], seg.at(t + h)[1],
                                                      strict=True)]
            assert dvel == pytest.approx(seg.acceleration(t), abs=1e-4)
