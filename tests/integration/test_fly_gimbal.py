"""fly-mission points the gimbal (issue 10): against the real sim-vehicle process.

The pitch the camera had at each photograph is checked on the simulator's own state
log (its capture records carry the true gimbal pitch), not on what the client believed.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from mission.path import read_path_csv
from tests.integration.conftest import read_jsonl

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
PITCHED = DATA / "pitched_path.csv"
LEVEL = DATA / "small_path.csv"
VEHICLE_YAML = ROOT / "configs" / "vehicle.yaml"
SPEEDUP = 20
PITCH_TOLERANCE_RAD = math.radians(2.0)  # vehicle.yaml's gimbal_pitch_tolerance_deg
NO_GIMBAL = ("--sim-arg=--no-gimbal",)  # sim-vehicle without a gimbal


def _fly(tmp_path: Path, path: Path, *args: str, timeout_s: float = 60
         ) -> tuple[subprocess.CompletedProcess, Path]:
    log_dir = tmp_path / "log"
    cmd = [sys.executable, "-m", "link.cli", str(path), "--config", str(VEHICLE_YAML),
           "--log-dir", str(log_dir), "--dry-run", "--speedup", str(SPEEDUP), *args]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    return done, log_dir


def _never_armed(log_dir: Path) -> None:
    records = read_jsonl(log_dir / "flight.jsonl")
    assert not [r for r in records if r["event"] in ("armed", "takeoff_done", "capture")]
    states = [r for r in read_jsonl(log_dir / "sim_state.jsonl") if r["kind"] == "state"]
    assert states and not any(r["armed"] for r in states), "the vehicle never armed"


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_a_pitched_path_without_a_gimbal_is_refused_before_take_off(
        tmp_path: Path, autopilot: str) -> None:
    """No gimbal reported: one error line naming the row and the fix, exit 1, never armed;
    --force (which flies past check-mission's errors) does not fly it level."""
    done, log_dir = _fly(tmp_path, PITCHED, "--autopilot", autopilot, "--force",
                         *NO_GIMBAL, timeout_s=40)
    assert done.returncode == 1, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith("fly-mission: error:")]
    assert len(lines) == 1, done.stderr
    assert "pitched_path.csv: row 1: pitch -17.2 deg (3 captures pitch the camera), but the " \
           "vehicle reports no gimbal" in lines[0]
    assert ("MNT_MODE_IN" if autopilot == "px4" else "MNT1_TYPE") in lines[0]
    _never_armed(log_dir)
    # the level twin of the path flies as before on the same gimbal-less vehicle
    level = read_path_csv(LEVEL)
    assert [r.position_m for r in level.rows] == [r.position_m for r in
                                                  read_path_csv(PITCHED).rows]


def _sim_shots(log_dir: Path) -> list[dict]:
    """The simulator's own record of each photograph taken (true gimbal pitch)."""
    return [r for r in read_jsonl(log_dir / "sim_state.jsonl")
            if r["kind"] == "capture" and r["result"] == 1]


@pytest.mark.parametrize(("autopilot", "output"), [("px4", "mavlink"), ("px4", "aux"),
                                                   ("ardupilot", None)])
def test_a_pitched_path_is_flown_with_every_pitch_confirmed(tmp_path: Path, autopilot: str,
                                                            output: str | None) -> None:
    """Every capture pointed, settled and confirmed; the simulator's true pitch at each
    photograph within the tolerance; the log and the summary carry the pitch."""
    device = () if output is None else (f"--sim-arg=--px4-gimbal={output}",)
    done, log_dir = _fly(tmp_path, PITCHED, "--autopilot", autopilot, *device)
    assert done.returncode == 0, done.stderr
    path = read_path_csv(PITCHED)
    records = read_jsonl(log_dir / "flight.jsonl")
    captures = [r for r in records if r["event"] == "capture"]
    assert [c["row"] for c in captures] == list(path.captures)
    for c in captures:
        planned = path.rows[c["row"]].pitch_rad
        assert c["pitch_commanded_rad"] == pytest.approx(planned)
        assert abs(c["pitch_measured_rad"] - planned) <= PITCH_TOLERANCE_RAD
        assert c["gimbal_commands"] == 1, "pointed once, while flying to the row"
    shots = _sim_shots(log_dir)
    assert len(shots) == len(path.captures), "one image per capture"
    for row_index, shot in zip(path.captures, shots, strict=True):
        assert abs(shot["gimbal_pitch_rad"] - path.rows[row_index].pitch_rad) <= \
            PITCH_TOLERANCE_RAD, f"row {row_index}: true pitch {shot['gimbal_pitch_rad']}"
    assert "worst pitch error" in done.stderr


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_a_level_path_on_a_vehicle_with_a_gimbal_is_photographed_level(
        tmp_path: Path, autopilot: str) -> None:
    """ArduPilot's servo mount boots mid-range (about -30 deg in the stub, -35 on the real
    SITL): a level path that trusted the camera to be level would photograph the floor.
    The gimbal is pointed at 0 and every photograph is taken level; without a gimbal the
    same path still flies (a fixed camera is level)."""
    done, log_dir = _fly(tmp_path, LEVEL, "--autopilot", autopilot)
    assert done.returncode == 0, done.stderr
    shots = _sim_shots(log_dir)
    assert len(shots) == len(read_path_csv(LEVEL).captures)
    for shot in shots:
        assert abs(shot["gimbal_pitch_rad"]) <= PITCH_TOLERANCE_RAD, shot
    captures = [r for r in read_jsonl(log_dir / "flight.jsonl") if r["event"] == "capture"]
    assert all(c["pitch_commanded_rad"] == 0.0 for c in captures)
    fixed, _ = _fly(tmp_path / "fixed", LEVEL, "--autopilot", autopilot, *NO_GIMBAL)
    assert fixed.returncode == 0, fixed.stderr


def test_a_stalling_gimbal_is_retried_by_the_second_chance(tmp_path: Path) -> None:
    """--gimbal-fail: a stalled gimbal never triggers the camera; the capture is missing
    with its own reason and the second-chance pass takes it at the planned pitch."""
    done, log_dir = _fly(tmp_path, PITCHED, "--seed", "2", "--sim-arg=--gimbal-fail=0.5")
    path = read_path_csv(PITCHED)
    records = read_jsonl(log_dir / "flight.jsonl")
    misses = [r for r in records if r["event"] == "capture_missing"]
    assert misses and all(m["kind"] == "gimbal_not_settled" for m in misses), misses
    assert "not within 2.0 deg of the planned pitch" in misses[0]["reason"]
    assert [r for r in records if r["event"] == "revisit"], "a second chance was flown"
    for shot in _sim_shots(log_dir):  # the camera never fired at a wrong pitch
        assert any(abs(shot["gimbal_pitch_rad"] - path.rows[i].pitch_rad)
                   <= PITCH_TOLERANCE_RAD for i in path.captures), shot
    end = records[-1]
    captured = {r["row"] for r in records if r["event"] == "capture"}
    if done.returncode == 0:
        assert captured == set(path.captures)
    else:  # what the second chance could not take is reported, by row
        assert end["outcome"] == "incomplete" and set(end["missing"]) == \
            set(path.captures) - captured


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mission_mode_carries_the_pitch_in_gimbal_items(tmp_path: Path,
                                                        autopilot: str) -> None:
    """--mode mission: the vehicle itself runs the gimbal items before each capture row
    (PX4 DO_GIMBAL_MANAGER_PITCHYAW, ArduPilot DO_MOUNT_CONTROL); the simulator's true
    pitch at every photograph is the planned one, and the log records both."""
    log_dir = tmp_path / "log"
    cmd = [sys.executable, "-m", "link.cli", str(PITCHED), "--mode", "mission", "--config",
           str(ROOT / "configs" / "demo.yaml"), "--log-dir", str(log_dir), "--dry-run",
           "--speedup", str(SPEEDUP), "--autopilot", autopilot]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    path = read_path_csv(PITCHED)
    shots = _sim_shots(log_dir)
    assert len(shots) == len(path.captures)
    for row_index, shot in zip(path.captures, shots, strict=True):
        assert abs(shot["gimbal_pitch_rad"] - path.rows[row_index].pitch_rad) <= \
            PITCH_TOLERANCE_RAD, f"row {row_index}: true pitch {shot['gimbal_pitch_rad']}"
    captures = [r for r in read_jsonl(log_dir / "flight.jsonl") if r["event"] == "capture"]
    assert sorted(c["row"] for c in captures) == list(path.captures)
    for c in captures:
        planned = path.rows[c["row"]].pitch_rad
        assert c["pitch_commanded_rad"] == pytest.approx(planned)
        assert abs(c["pitch_measured_rad"] - planned) <= PITCH_TOLERANCE_RAD
