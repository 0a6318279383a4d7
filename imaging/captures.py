"""What happened at each capture of a flight: the true pose (simulator state log), the pose
the flight client logged (flight.jsonl) and the planned pitch (path.csv).

The state log's NED pose is turned into the cloud frame with the same alignment the flight
client used (mission/frames.py). The camera's pitch is the gimbal's true pitch at the
shutter when the state log has it (``gimbal_pitch_rad``, positive up; null: no gimbal, the
camera is fixed level) and its yaw adds the gimbal's yaw relative to the vehicle; a log
without these keys (an older sim-vehicle) falls back to the planned pitch from path.csv
(``PathRow.pitch_rad`` where the path reader provides it, else 0).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

from imaging.pinhole import CameraPose
from mission.config import VehicleConfig
from mission.errors import InputError
from mission.frames import Alignment, NedSetpoint
from mission.path import MissionPath, read_path_csv

STATE_LOG_NAME = "sim_state.jsonl"
FLIGHT_LOG_NAME = "flight.jsonl"


@dataclass(frozen=True, slots=True)
class Capture:
    """One photograph the camera took."""

    image_index: int
    t_s: float
    """Simulated seconds since the simulator started."""
    true_pose: CameraPose
    logged_pose: CameraPose | None
    """The pose flight.jsonl recorded (the vehicle's estimate), None if not confirmed."""
    confirmed: bool
    wall_time: datetime | None
    """Session start wall time plus t_s (None without flight.jsonl)."""


def read_jsonl(path: Path) -> list[dict]:
    """Every JSON object of a JSONL file; a bad line is an InputError naming it."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read: {error}") from None
    records = []
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            raise InputError(f"{path}: line {number}: not JSON: {error.msg}") from None
        if not isinstance(record, dict):
            raise InputError(f"{path}: line {number}: expected a JSON object")
        records.append(record)
    return records


def _number(record: dict, key: str, where: str) -> float:
    value = record.get(key)
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise InputError(f"{where}: field '{key}' missing or not a number")
    return float(value)


def flight_path_csv(flight_log: list[dict], source: Path) -> Path:
    """The path.csv a flight flew, as its session_start recorded it."""
    for record in flight_log:
        if record.get("event") == "session_start" and isinstance(record.get("path"), str):
            return Path(record["path"])
    raise InputError(f"{source}: no session_start event naming the path")


def logged_poses(flight_log: list[dict], source: Path,
                 mission: MissionPath | None = None) -> dict[int, CameraPose]:
    """image_index -> the pose flight.jsonl logged at that capture (cloud frame)."""
    poses = {}
    for number, record in enumerate(flight_log, 1):
        if record.get("event") != "capture" or not isinstance(record.get("actual"), dict):
            continue
        where = f"{source}: record {number}"
        actual = record["actual"]
        row = record.get("row")
        pitch = 0.0
        if mission is not None and isinstance(row, int) and 0 <= row < len(mission.rows):
            pitch = float(getattr(mission.rows[row], "pitch_rad", 0.0))
        poses[int(_number(record, "image_index", where))] = CameraPose(
            _number(actual, "x_m", where), _number(actual, "y_m", where),
            _number(actual, "z_m", where), _number(actual, "yaw_rad", where), pitch)
    return poses


def _session_start(flight_log: list[dict]) -> datetime | None:
    for record in flight_log:
        if record.get("event") == "session_start" and isinstance(record.get("wall_time"), str):
            try:
                return datetime.fromisoformat(record["wall_time"])
            except ValueError:
                return None
    return None


def read_captures(flight_dir: Path, vehicle: VehicleConfig,
                  path_csv: Path | None = None) -> list[Capture]:
    """Every photograph taken in a dry run (state log ``capture`` with result 1), in order.

    A capture whose confirmation was lost still took a photograph: it is included, with
    ``confirmed`` False and no logged pose unless a retry confirmed it.
    """
    flight_dir = Path(flight_dir)
    state_path = flight_dir / STATE_LOG_NAME
    flight_path = flight_dir / FLIGHT_LOG_NAME
    for needed in (state_path, flight_path):
        if not needed.is_file():
            raise InputError(f"{needed}: missing (render-images needs a fly-mission --dry-run "
                             "log directory)")
    state = read_jsonl(state_path)
    flight = read_jsonl(flight_path)
    mission = read_path_csv(path_csv or flight_path_csv(flight, flight_path))
    alignment = Alignment.for_path(mission.rows[0].position_m, vehicle.takeoff_height_m,
                                   vehicle.origin_m, vehicle.heading_rad)
    logged = logged_poses(flight, flight_path, mission)
    rows = {int(r["image_index"]): r["row"] for r in flight
            if r.get("event") == "capture" and isinstance(r.get("row"), int)
            and isinstance(r.get("image_index"), int)}
    capture_rows = mission.captures
    start = _session_start(flight)
    captures: dict[int, Capture] = {}
    for number, record in enumerate(state, 1):
        if record.get("kind") != "capture" or record.get("result") != 1:
            continue
        where = f"{state_path}: line {number}"
        index = int(_number(record, "image_index", where))
        if index in captures:
            continue
        row = rows.get(index, capture_rows[index] if index < len(capture_rows) else None)
        pitch = float(getattr(mission.rows[row], "pitch_rad", 0.0)) if row is not None else 0.0
        gimbal_yaw = 0.0
        if "gimbal_pitch_rad" in record:  # the true gimbal attitude at the shutter
            pitch = (0.0 if record["gimbal_pitch_rad"] is None
                     else _number(record, "gimbal_pitch_rad", where))
            if record.get("gimbal_yaw_rad") is not None:
                gimbal_yaw = _number(record, "gimbal_yaw_rad", where)
        cloud = alignment.to_cloud(NedSetpoint(
            _number(record, "north_m", where), _number(record, "east_m", where),
            _number(record, "down_m", where), _number(record, "yaw_rad", where) + gimbal_yaw))
        t_s = _number(record, "t_s", where)
        wall = None
        if start is not None:
            wall = start + timedelta(seconds=t_s)
        captures[index] = Capture(
            image_index=index, t_s=t_s,
            true_pose=CameraPose(cloud.x_m, cloud.y_m, cloud.z_m, cloud.yaw_rad, pitch),
            logged_pose=logged.get(index), confirmed=index in logged, wall_time=wall)
    if not captures:
        raise InputError(f"{state_path}: no photograph was taken (no capture with result 1)")
    return [captures[i] for i in sorted(captures)]
