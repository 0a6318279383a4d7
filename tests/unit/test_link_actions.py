"""The actions' decisions (link/actions.py) from telemetry states, worked numbers."""

from __future__ import annotations

import pytest

from link import wire
from link.actions import (
    LAND_MARGIN_S,
    LAND_SPEED_M_S,
    MODE_CONFIRM_S,
    MODE_TRIES,
    RETRY_PAUSE_MAX_S,
    down_and_disarmed,
    in_air,
    land_deadline_s,
    landing_shown,
    next_pause_s,
    shows_mode,
)
from link.autopilots import ARDUPILOT, PX4
from link.telemetry import VehicleState
from mission.frames import NedSetpoint


def _at(down_m: float) -> NedSetpoint:
    return NedSetpoint(1.0, 2.0, down_m, 0.0)


def test_mode_is_confirmed_only_by_the_heartbeat_showing_it() -> None:
    offboard = shows_mode(PX4, "OFFBOARD")
    assert offboard(VehicleState(custom_mode=6 << 16))  # PX4 main mode 6
    assert not offboard(VehicleState(custom_mode=(4 << 16) | (3 << 24)))  # AUTO.LOITER
    assert not offboard(VehicleState())  # no heartbeat yet
    guided = shows_mode(ARDUPILOT, "GUIDED")
    assert guided(VehicleState(custom_mode=4)) and not guided(VehicleState(custom_mode=5))
    # an unshown mode costs at most 3 tries of 3 s before the flight is refused
    assert (MODE_TRIES, MODE_CONFIRM_S) == (3, 3.0)


def test_landing_is_shown_by_the_land_mode_or_by_disarming() -> None:
    shown = landing_shown(ARDUPILOT)
    assert shown(VehicleState(armed=True, custom_mode=9))  # LAND
    assert shown(VehicleState(armed=False, custom_mode=4))  # disarmed in GUIDED
    assert not shown(VehicleState(armed=True, custom_mode=4))


def test_in_air_by_landed_state_or_by_height() -> None:
    assert in_air(VehicleState(landed=wire.Landed.IN_AIR))
    assert in_air(VehicleState(landed=wire.Landed.LANDING, pose=_at(0.0)))
    assert not in_air(VehicleState(landed=wire.Landed.ON_GROUND, pose=_at(-0.1)))
    # 0.3 m above home: in the air whatever "landed" says (IN_AIR_BELOW_M = 0.2)
    assert in_air(VehicleState(landed=wire.Landed.ON_GROUND, pose=_at(-0.3)))
    assert not in_air(VehicleState(landed=wire.Landed.UNDEFINED))


def test_landing_ends_disarmed_and_not_in_the_air() -> None:
    assert down_and_disarmed(VehicleState(armed=False, landed=wire.Landed.ON_GROUND))
    assert down_and_disarmed(VehicleState(armed=False))  # no extended state: UNDEFINED
    assert not down_and_disarmed(VehicleState(armed=False, landed=wire.Landed.IN_AIR))
    assert not down_and_disarmed(VehicleState(armed=True, landed=wire.Landed.ON_GROUND))


def test_landing_deadline_grows_with_height() -> None:
    assert (LAND_SPEED_M_S, LAND_MARGIN_S) == (0.3, 20.0)
    # 6 m up: 6 / 0.3 = 20 s of descent + 20 s margin
    assert land_deadline_s(VehicleState(pose=_at(-6.0))) == pytest.approx(40.0)
    assert land_deadline_s(VehicleState()) == pytest.approx(20.0)  # no position
    assert land_deadline_s(VehicleState(pose=_at(0.5))) == pytest.approx(20.0)  # below home


def test_retry_backoff_doubles_up_to_four_seconds() -> None:
    pauses = [0.5]
    for _ in range(4):
        pauses.append(next_pause_s(pauses[-1]))
    assert pauses == [0.5, 1.0, 2.0, 4.0, 4.0] and RETRY_PAUSE_MAX_S == 4.0
