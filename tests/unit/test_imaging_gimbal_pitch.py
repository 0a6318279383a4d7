"""imaging/captures.py renders a capture with the gimbal's true pitch from the state log
(sim-vehicle's ``gimbal_pitch_rad``), falls back to the planned pitch without that key, and
takes null (no gimbal) as a level camera."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from imaging.captures import read_captures
from mission.config import load_mission_config

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs/demo.yaml"


def _flight(tmp_path: Path, gimbal: dict) -> Path:
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "path.csv"
    path.write_text("x,y,z,yaw,hold_s,capture,pitch\n9.5,2.0,3.0,-1.570796,1.0,1,-0.3\n")
    flight = tmp_path / "flight"
    flight.mkdir()
    (flight / "flight.jsonl").write_text(json.dumps(
        {"event": "session_start", "path": str(path)}) + "\n")
    record = {"kind": "capture", "t_s": 12.0, "image_index": 0, "result": 1,
              "north_m": 1.0, "east_m": 0.0, "down_m": -3.0, "yaw_rad": 0.0, **gimbal}
    (flight / "sim_state.jsonl").write_text(json.dumps(record) + "\n")
    return flight


@pytest.mark.parametrize(("gimbal", "expected"), [
    ({"gimbal_pitch_rad": -0.7, "gimbal_yaw_rad": 0.0}, -0.7),  # what the gimbal did
    ({}, -0.3),  # an older log: the planned pitch
    ({"gimbal_pitch_rad": None, "gimbal_yaw_rad": None}, 0.0),  # no gimbal: level
])
def test_capture_pitch_comes_from_the_state_log(tmp_path: Path, gimbal: dict,
                                                expected: float) -> None:
    vehicle = load_mission_config(DEMO).vehicle
    (capture,) = read_captures(_flight(tmp_path, gimbal), vehicle)
    assert capture.true_pose.pitch_rad == pytest.approx(expected)


def test_gimbal_yaw_turns_the_camera(tmp_path: Path) -> None:
    vehicle = load_mission_config(DEMO).vehicle
    (level,) = read_captures(_flight(tmp_path / "a", {"gimbal_pitch_rad": 0.0,
                                                      "gimbal_yaw_rad": 0.0}), vehicle)
    (turned,) = read_captures(_flight(tmp_path / "b", {"gimbal_pitch_rad": 0.0,
                                                       "gimbal_yaw_rad": 0.5}), vehicle)
    delta = math.remainder(turned.true_pose.yaw_rad - level.true_pose.yaw_rad, math.tau)
    assert abs(delta) == pytest.approx(0.5)
