"""Cross-track error against a segment, worked numbers."""

from __future__ import annotations

import math

import pytest

from link.tracking import SegmentTrack, cross_track_m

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
