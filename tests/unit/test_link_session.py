"""The session's watch decisions (link/session.py) with worked numbers, no vehicle."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from link.autopilots import ARDUPILOT, PX4
from link.results import Outcome
from link.session import Abort, LinkLost, control_lost, low_battery, ned_distance_m
from mission.config import load_vehicle
from mission.frames import NedSetpoint

VEHICLE = dataclasses.replace(load_vehicle(Path(__file__).parents[2] / "configs" /
                                           "vehicle.yaml"),
                              battery_min_percent=25.0, battery_budget_s=600.0)


def test_ned_distance_is_3d_and_ignores_yaw() -> None:
    # 3-4-12-13: 3 m north, 4 m east, 12 m up
    assert ned_distance_m(NedSetpoint(0.0, 0.0, 0.0, 0.0),
                          NedSetpoint(3.0, 4.0, -12.0, 1.0)) == pytest.approx(13.0)


def test_low_battery_by_percent_then_by_flight_time() -> None:
    assert low_battery(24.4, 10.0, VEHICLE) == "24 % < 25 %"
    assert low_battery(25.0, 600.0, VEHICLE) is None  # at the limits, not past them
    assert low_battery(30.0, 600.5, VEHICLE) == "flight time budget of 600 s used"
    assert low_battery(None, None, VEHICLE) is None  # no battery report, not flying yet
    assert low_battery(20.0, 700.0, VEHICLE) == "20 % < 25 %"  # the battery is said first


class _Gap:
    """A recent link gap of ``gap_s``, counting how often it was asked."""

    def __init__(self, gap_s: float) -> None:
        self.gap_s = gap_s
        self.asked = 0

    def __call__(self) -> float:
        self.asked += 1
        return self.gap_s


def test_in_the_control_mode_nothing_is_lost_and_the_gap_not_asked() -> None:
    gap = _Gap(9.0)
    assert control_lost(PX4, PX4.modes["OFFBOARD"], gap) is None
    assert control_lost(ARDUPILOT, 4, gap) is None  # GUIDED
    assert gap.asked == 0


def test_hold_after_a_link_hiccup_is_a_link_loss() -> None:
    # 0.6 s of silence (> LINK_HICCUP_S = 0.5) just before PX4 showed HOLD: its
    # offboard-loss failsafe, taken back as after an outage
    assert isinstance(control_lost(PX4, PX4.modes["HOLD"], _Gap(0.6)), LinkLost)


def test_hold_without_a_hiccup_or_another_mode_is_a_refusal() -> None:
    error = control_lost(PX4, PX4.modes["HOLD"], _Gap(0.4))
    assert isinstance(error, Abort) and error.outcome is Outcome.REFUSED
    assert str(error) == ("the vehicle left OFFBOARD for HOLD (its failsafe or a pilot "
                          "took over)")
    gap = _Gap(9.0)
    error = control_lost(ARDUPILOT, 6, gap)  # RTL: a failsafe, whatever the link did
    assert isinstance(error, Abort) and "left GUIDED for RTL" in str(error)
    assert gap.asked == 0
    assert "for UNKNOWN(77)" in str(control_lost(ARDUPILOT, 77, gap))


def test_a_disarm_under_control_ends_the_flight_once_it_was_seen_armed() -> None:
    from link.session import disarmed_in_control

    assert disarmed_in_control(seen_armed=False, armed=False) is None  # not shown armed yet
    assert disarmed_in_control(seen_armed=True, armed=True) is None
    error = disarmed_in_control(seen_armed=True, armed=False)
    assert isinstance(error, Abort) and error.outcome is Outcome.REFUSED
    assert "disarmed during the flight" in str(error)
