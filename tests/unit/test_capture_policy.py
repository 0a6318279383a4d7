"""The capture policy: the best moment of a window, worked numbers."""

from __future__ import annotations

import math

import pytest

from link.capture_policy import (
    LEARN_SHARE,
    CapturePolicy,
    Chooser,
    Sample,
    Verdict,
    capture_tolerance_m,
)
from mission.frames import ViewOffset
from mission.margins import CaptureMargins

POLICY = CapturePolicy(ideal_error_m=0.10, tolerance_m=0.30, latency_s=0.5,
                       max_yaw_rad=math.radians(2.0), window_s=8.0)


def _s(t: float, error: float, speed: float = 0.0, yaw: float = 0.0,
       accuracy: float | None = None) -> Sample:
    return Sample(time_s=t, error_m=error, speed_m_s=speed, yaw_error_rad=yaw,
                  accuracy_m=accuracy)


def test_score_adds_the_motion_during_the_latency() -> None:
    # 0.05 m off, moving 0.2 m/s, 0.5 s to the exposure: 0.05 + 0.1
    assert POLICY.score_m(_s(0.0, 0.05, 0.2)) == pytest.approx(0.15)


def test_an_ideal_sample_is_taken_at_once() -> None:
    chooser = Chooser(POLICY, start_s=100.0)
    assert chooser.offer(_s(100.1, 0.08, 0.02)) is Verdict.TAKE  # 0.08 + 0.01 <= 0.10


def test_the_ideal_is_never_below_the_estimators_own_accuracy() -> None:
    # 0.18 m off: not ideal by settle_position_m, but the estimator says it knows the
    # position only to 0.2 m: better cannot be told apart from noise
    assert Chooser(POLICY, 0.0).offer(_s(0.1, 0.18)) is Verdict.WAIT
    assert Chooser(POLICY, 0.0).offer(_s(0.1, 0.18, accuracy=0.2)) is Verdict.TAKE
    # ...but an accuracy beyond the tolerance does not loosen it past the tolerance
    assert POLICY.ideal_m(_s(0.1, 0.0, accuracy=0.9)) == pytest.approx(0.30)


def test_watch_then_take_the_first_as_good_as_the_best_seen() -> None:
    chooser = Chooser(POLICY, start_s=0.0)
    learn_end = LEARN_SHARE * POLICY.window_s  # 2 s
    for t, error in ((0.5, 0.25), (1.0, 0.15), (1.5, 0.22)):
        assert chooser.offer(_s(t, error)) is Verdict.WAIT  # watching
    # thresholds are shares of the tolerance (no margins: score / 0.30)
    assert chooser.best_seen == pytest.approx(0.15 / 0.30)
    # just after watching the bar is the best seen: 0.20 is not good enough yet...
    assert chooser.bar(learn_end) == pytest.approx(0.5)
    assert chooser.offer(_s(learn_end + 0.1, 0.20)) is Verdict.WAIT
    # ...the bar rises linearly to the tolerance at the window's end: at 5 s it is
    # 0.15 + (3 / 6) * (0.30 - 0.15) = 0.225 m, a use of 0.75
    assert chooser.bar(5.0) == pytest.approx(0.225 / 0.30)
    assert chooser.offer(_s(5.0, 0.22)) is Verdict.TAKE


def test_a_window_without_a_sample_within_tolerance_gives_up() -> None:
    chooser = Chooser(POLICY, start_s=0.0)
    verdicts = [chooser.offer(_s(t / 2, 0.35)) for t in range(0, 17)]  # 0 .. 8 s
    assert verdicts[-1] is Verdict.GIVE_UP
    assert set(verdicts[:-1]) == {Verdict.WAIT}
    assert chooser.best_sample is None
    assert chooser.lowest_m == pytest.approx(0.35)


def test_a_sample_with_the_yaw_off_never_qualifies() -> None:
    chooser = Chooser(POLICY, start_s=0.0)
    assert chooser.offer(_s(0.1, 0.0, yaw=math.radians(3.0))) is Verdict.WAIT
    assert chooser.offer(_s(8.0, 0.0, yaw=math.radians(3.0))) is Verdict.GIVE_UP


def test_the_row_tolerance_wins_over_the_default() -> None:
    assert capture_tolerance_m(0.13, 0.35) == 0.13
    assert capture_tolerance_m(None, 0.35) == 0.35


# The demo's full-cell captures look like this: the vertical image margin (0.20 m) is the
# scalar tolerance, along the wall there is 0.30 m, along the optical axis 1.0 m.
MARGINS = CaptureMargins(along_m=0.30, up_m=0.20, depth_m=1.00, clear_m=0.60)
AXES = CapturePolicy(ideal_error_m=0.10, tolerance_m=0.20, latency_s=0.5,
                     max_yaw_rad=math.radians(2.0), window_s=8.0, margins=MARGINS)


def _o(t: float, right: float, up: float, forward: float, speed: float = 0.0) -> Sample:
    return Sample(time_s=t, error_m=math.sqrt(right ** 2 + up ** 2 + forward ** 2),
                  speed_m_s=speed, yaw_error_rad=0.0, offset=ViewOffset(right, up, forward))


def test_a_021_m_error_mostly_along_the_wall_is_within_the_margins() -> None:
    # 0.18 m along, 0.05 m up, 0.10 m toward the wall: 0.212 m off, beyond the 0.20 m
    # tolerance; along the wall it spends 0.18 / 0.30 + 0.10 / 1.0 = 0.70 of its margins
    sample = _o(0.0, 0.18, 0.05, 0.10)
    assert sample.error_m == pytest.approx(0.2119, abs=1e-4)
    assert AXES.use(sample) == pytest.approx(0.70)
    # the scalar policy (no margins) would call it 1.06 of its tolerance
    no_axes = CapturePolicy(0.10, 0.20, 0.5, math.radians(2.0), 8.0)
    assert no_axes.use(sample) == pytest.approx(0.2119 / 0.20, abs=1e-3)


def test_the_same_error_up_or_toward_the_wall_breaks_the_plan() -> None:
    # 0.21 m straight up: 0.21 / 0.20 of the vertical margin
    assert AXES.use(_o(0.0, 0.0, 0.21, 0.0)) == pytest.approx(1.05)
    # 0.25 m along and 0.20 m toward the wall: the footprint shrinks too,
    # 0.25 / 0.30 + 0.20 / 1.0 = 1.033
    assert AXES.use(_o(0.0, 0.25, 0.0, 0.20)) == pytest.approx(1.0333, abs=1e-4)


def test_the_motion_during_the_latency_counts_on_every_axis() -> None:
    # 0.10 m along at 0.2 m/s, 0.5 s to the exposure: 0.1 m more each way
    # along: 0.20 / 0.30 + 0.10 / 1.0 = 0.767; up: 0.10 / 0.20 + 0.1 = 0.6;
    # clearance: 0.20 / 0.60
    assert AXES.use(_o(0.0, 0.10, 0.0, 0.0, speed=0.2)) == pytest.approx(0.7667, abs=1e-4)


def test_a_window_of_along_wall_error_is_taken_with_margins_and_missed_without() -> None:
    samples = [_o(t / 2, 0.21, 0.02, 0.0) for t in range(0, 17)]  # 0 .. 8 s
    with_axes = Chooser(AXES, 0.0)
    verdicts = [with_axes.offer(s) for s in samples]
    # 0.21 / 0.30 = 0.70 of its margins: taken once the watching share is over
    assert Verdict.TAKE in verdicts and verdicts.index(Verdict.TAKE) == 4  # at 2.0 s
    scalar = Chooser(CapturePolicy(0.10, 0.20, 0.5, math.radians(2.0), 8.0), 0.0)
    assert [scalar.offer(s) for s in samples][-1] is Verdict.GIVE_UP
    assert scalar.lowest_use == pytest.approx(math.hypot(0.21, 0.02) / 0.20)


def test_the_margins_radius_is_the_largest_error_safe_every_way() -> None:
    # the line x / 0.20 + y / 1.0 = 1 is 1 / hypot(5, 1) = 0.196 m from the origin
    assert MARGINS.radius_m() == pytest.approx(0.1961, abs=1e-4)


def test_with_margins_the_ideal_is_a_share_of_the_tolerance() -> None:
    # PX4 SIH reports 0.29 m accuracy, beyond the 0.20 m tolerance: the ideal is the
    # whole tolerance, so the first sample within the margins (0.26 m off, 0.87 of
    # them: 0.24 / 0.30 + 0.07 / 1.0) is taken at once, not watched
    far = Sample(time_s=0.1, error_m=math.hypot(0.24, 0.08, 0.07), speed_m_s=0.0,
                 yaw_error_rad=0.0, accuracy_m=0.29, offset=ViewOffset(0.24, 0.08, 0.07))
    assert AXES.use(far) == pytest.approx(0.87)
    assert Chooser(AXES, 0.0).offer(far) is Verdict.TAKE
    # without an accuracy the ideal is settle_position_m, 0.10 / 0.20 = half the margins
    plain = Sample(time_s=0.1, error_m=far.error_m, speed_m_s=0.0, yaw_error_rad=0.0,
                   offset=far.offset)
    assert Chooser(AXES, 0.0).offer(plain) is Verdict.WAIT
    # 0.199 m off, within the 0.20 m tolerance, but 0.19 m up and 0.06 m toward the wall:
    # 0.19 / 0.20 + 0.06 / 1.0 = 1.01 of the vertical margin (the footprint shrinks
    # too); the scalar tolerance took it at once, the margins never do
    up = Sample(time_s=0.1, error_m=math.hypot(0.19, 0.06), speed_m_s=0.0,
                yaw_error_rad=0.0, accuracy_m=0.29, offset=ViewOffset(0.0, 0.19, 0.06))
    assert AXES.use(up) == pytest.approx(1.01)
    assert Chooser(AXES, 0.0).offer(up) is Verdict.WAIT
    scalar = CapturePolicy(0.10, 0.20, 0.5, math.radians(2.0), 8.0)
    assert Chooser(scalar, 0.0).offer(up) is Verdict.TAKE
