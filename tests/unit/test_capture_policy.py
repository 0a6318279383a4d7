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
    assert chooser.best_seen_m == pytest.approx(0.15)
    # just after watching the bar is the best seen: 0.20 is not good enough yet...
    assert chooser.bar_m(learn_end) == pytest.approx(0.15)
    assert chooser.offer(_s(learn_end + 0.1, 0.20)) is Verdict.WAIT
    # ...the bar rises linearly to the tolerance at the window's end: at 5 s it is
    # 0.15 + (3 / 6) * (0.30 - 0.15) = 0.225
    assert chooser.bar_m(5.0) == pytest.approx(0.225)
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
