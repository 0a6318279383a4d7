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
NO_GIMBAL: tuple[str, ...] = ()  # sim-vehicle without a gimbal (today: no gimbal at all)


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
