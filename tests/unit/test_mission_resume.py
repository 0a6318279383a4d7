"""link.mission_resume: the earlier sessions' captures and the item a restart begins at,
on the demo's small path built as each autopilot's items."""

from __future__ import annotations

from pathlib import Path

import pytest

from link.mission_resume import earlier_captures, restart_item
from link.mission_transfer import vehicle_items
from mission.config import load_mission_config, load_vehicle_or_mission
from mission.georef import georef_of
from mission.items import CAMERA_COMMANDS, Command, build_mission
from mission.path import read_any

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs" / "demo.yaml"
SMALL = ROOT / "tests" / "integration" / "data" / "small_path.csv"


def _items(autopilot: str):
    vehicle = load_vehicle_or_mission(DEMO)
    mission = load_mission_config(DEMO)
    georef = georef_of(mission.georef, "demo")
    path = read_any(SMALL, None, vehicle.hold_s)
    items = vehicle_items(build_mission(path, vehicle, georef, autopilot), autopilot)
    return items, [i for i, it in enumerate(items) if it.command in CAMERA_COMMANDS]


def test_earlier_captures_learn_the_image_base_from_either_record():
    records = [{"event": "session_start"}, {"event": "mission_started", "image_base": 7},
               {"event": "capture", "index": 0, "row": 1, "image_index": 7, "mode": "mission",
                "confirmation": "camera_image_captured"},
               {"event": "capture", "index": 2, "row": 3, "image_index": 9, "mode": "mission",
                "confirmation": "camera_image_captured"}]
    got = earlier_captures(records)
    assert got.logged == frozenset({0, 2}) and got.image_base == 7
    only_start = earlier_captures(records[:2])
    assert only_start.logged == frozenset() and only_start.image_base == 7
    assert earlier_captures(records[:1]).image_base is None


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_restart_begins_on_the_leg_after_the_last_image_taken(autopilot: str):
    items, cameras = _items(autopilot)
    first = 1 if autopilot == "ardupilot" else 0
    assert restart_item(items, cameras, set(), first) == first
    assert restart_item(items, cameras, {1, 2}, first) == first  # capture 0 is missing
    seq = restart_item(items, cameras, {0, 1}, first)
    assert cameras[1] < seq < cameras[2]
    assert items[seq].command == Command.NAV_WAYPOINT
    # the waypoint of capture 2's row (row 3), not ArduPilot's stay at row 2
    shot = max(i for i in range(cameras[1]) if items[i].command == Command.NAV_WAYPOINT)
    assert items[seq].params[4:] != items[shot].params[4:]
    assert [i for i in range(cameras[1] + 1, seq)
            if items[i].command == Command.NAV_WAYPOINT
            and items[i].params[4:] != items[shot].params[4:]] == []
