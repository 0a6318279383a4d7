"""fly-mission --mode mission against the real sim-vehicle: the autopilot flies the upload.

The demo's small path in both flavours (every capture confirmed, at its pose, by the
simulator's own record), through a 10 s link outage, and a mission the vehicle refuses.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from mission.path import read_path_csv
from tests.integration.conftest import ROOT, read_jsonl
from tests.integration.test_fly_mission import SMALL_PATH, _assert_captures_on_pose

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 90
DEMO = ROOT / "configs" / "demo.yaml"
SPEEDUP = 10
PITCHED = Path(__file__).parent / "data" / "pitched_path.csv"
PITCH_TOLERANCE_RAD = math.radians(2.0)  # vehicle.yaml's gimbal_pitch_tolerance_deg
PITCHYAW = 1000  # MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW


IDEAL_PX4 = "--sim-arg=--ideal"
"""Mission mode on the PX4 flavour flies an ideal vehicle: PX4's mission engine (and the
stub's) moves on from a waypoint once the estimate is within the acceptance radius
(param2, the larger of settle_position_m and expected_hover_error_m: 0.2 m; in height
NAV_MC_ALT_RAD, which the client sets to the same) and the hold is over, then shoots.
With PX4-like wander (the default) the small path takes 23-32 s instead of 21 s, and the
photograph is where the hold drifted to; the capture policy of offboard mode does not
apply, and the tests here check the items' sequence and poses."""


def _fly(tmp_path: Path, *args: str, path: Path = SMALL_PATH
         ) -> tuple[subprocess.CompletedProcess, Path]:
    log_dir = tmp_path / "log"
    cmd = [sys.executable, "-m", "link.cli", str(path), "--mode", "mission",
           "--config", str(DEMO), "--log-dir", str(log_dir), "--dry-run", "--speedup",
           str(SPEEDUP), "--sim-arg=--state-log-rate=50", *args]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=80)
    return done, log_dir


def _events(log_dir: Path, name: str) -> list[dict]:
    return [r for r in read_jsonl(log_dir / "flight.jsonl") if r.get("event") == name]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mission_mode_confirms_every_capture_at_its_pose(tmp_path: Path, autopilot: str):
    done, log_dir = _fly(tmp_path, "--autopilot", autopilot,
                         *([IDEAL_PX4] if autopilot == "px4" else []))
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    _assert_captures_on_pose(log_dir)
    assert _events(log_dir, "mission_uploaded")
    sim = read_jsonl(log_dir / "sim_state.jsonl")
    mode = "MISSION" if autopilot == "px4" else "AUTO"
    states = [r for r in sim if r["kind"] == "state" and not r["on_ground"]]
    assert states and all(r["mode"] == mode for r in states), "flown by the autopilot alone"
    assert not [r for r in sim if r.get("event") == "command" and r["command"] == 84], \
        "mission mode sends no offboard setpoints"


def test_px4_mission_mode_photographs_a_pitched_path_at_its_poses(tmp_path: Path):
    """The pitched path in PX4 mission mode: the navigator itself sends each capture row's
    DO_GIMBAL_MANAGER_PITCHYAW (after the take-off, in path order), and the simulator's
    truth at every photograph is the planned pose (ideal vehicle: within 0.15 m, slower
    than 0.1 m/s, heading within 3 deg) with the planned pitch (within 2 deg)."""
    done, log_dir = _fly(tmp_path, IDEAL_PX4, path=PITCHED)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    _assert_captures_on_pose(log_dir, PITCHED)
    path = read_path_csv(PITCHED)
    planned = [path.rows[i].pitch_rad for i in path.captures]
    sim = read_jsonl(log_dir / "sim_state.jsonl")
    started = next(r["t_s"] for r in sim if r.get("event") == "mission_item")
    pointed = [r["target_pitch_rad"] for r in sim if r.get("event") == "gimbal_command"
               and r["command"] == PITCHYAW and r["t_s"] > started]
    assert pointed[:len(planned)] == pytest.approx(planned), pointed
    shots = [r for r in sim if r["kind"] == "capture" and r["result"] == 1]
    got = [s["gimbal_pitch_rad"] for s in shots]
    assert got == pytest.approx(planned, abs=PITCH_TOLERANCE_RAD), got
    assert min(planned) < -0.5 and max(planned) > 0.1, "the path really pitches"


def test_px4_mission_mode_through_a_10_s_outage(tmp_path: Path):
    done, log_dir = _fly(tmp_path, "--outage", "12:10", IDEAL_PX4)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    _assert_captures_on_pose(log_dir)  # the vehicle's own record: all taken at the pose
    lost, back = _events(log_dir, "link_lost"), _events(log_dir, "link_recovered")
    assert lost and back and back[0]["lost_s"] >= 5.0
    captures = _events(log_dir, "capture")
    assert any(c["recovered"] for c in captures), "confirmations asked for after the outage"


def test_ardupilot_mission_mode_through_a_10_s_outage(tmp_path: Path):
    done, log_dir = _fly(tmp_path, "--autopilot", "ardupilot", "--outage", "16:10")
    # The mission completes. ArduPilot sends CAMERA_FEEDBACK once, so the images taken
    # while the link was down are proven by the img_idx of the next one (which counts
    # every image), and logged by their index, without a pose.
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr
    assert _events(log_dir, "mission_over") and _events(log_dir, "link_recovered")
    sim = read_jsonl(log_dir / "sim_state.jsonl")
    shots = [r for r in sim if r["kind"] == "capture" and r["result"] == 1]
    assert len(shots) == 4, "the vehicle took every image"
    confirmed = _events(log_dir, "capture")
    assert sorted(c["image_index"] for c in confirmed) == sorted(s["image_index"] for s in shots)
    away = [c for c in confirmed if c["confirmation"] == "camera_feedback_index"]
    assert away and all(c["recovered"] and c["actual"] is None for c in away)
    outage = [r for r in sim if r["kind"] == "state" and 16.0 <= r["t_s"] < 26.0]
    assert any(not r["on_ground"] and r["mode"] == "AUTO" for r in outage)
    final = [r for r in sim if r["kind"] == "state"][-1]
    assert final["on_ground"] and not final["armed"]


def test_a_mission_the_vehicle_refuses_is_exit_1_and_never_flown(tmp_path: Path):
    done, log_dir = _fly(tmp_path, "--sim-arg=--mission-capacity=5")
    assert done.returncode == 1
    assert "NO_SPACE" in done.stderr and "cleared" in done.stderr
    sim = read_jsonl(log_dir / "sim_state.jsonl")
    assert not [r for r in sim if r.get("event") == "armed" and r.get("armed")]
    stored = [r for r in sim if r.get("event") == "mission_stored"]
    assert all(r["count"] == 0 for r in stored), "nothing half-uploaded is left"


def test_mission_mode_without_a_georef_is_bad_input(tmp_path: Path):
    cmd = [sys.executable, "-m", "link.cli", str(SMALL_PATH), "--mode", "mission", "--config",
           str(ROOT / "configs" / "vehicle.yaml"), "--dry-run"]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "georef" in done.stderr


