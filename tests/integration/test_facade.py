"""The facade demo (scenes/facade.py, configs/facade.yaml): planned with a pitching
camera, checked by check-mission on the tilted frustums, and refused by fly-mission
--dry-run before take-off on a vehicle without a gimbal (a pitched path never flies
level)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mission.config import load_mission_config
from mission.path import read_path_csv
from tests.integration.conftest import read_jsonl

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "configs" / "facade.yaml"
NO_GIMBAL = ("--sim-arg=--no-gimbal",)  # sim-vehicle without a gimbal


def _run(*args: str, timeout_s: float = 50) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout_s)


def test_facade_plan_check_and_dry_run(tmp_path: Path) -> None:
    out = tmp_path / "plan"
    done = _run("planner.cli", "--config", str(CONFIG), "--out", str(out))
    assert done.returncode == 0, done.stderr
    doc = json.loads((out / "plan.json").read_text())
    ver = doc["verification"]
    assert ver["passed"] and ver["coverage"] >= 0.995
    assert doc["inputs"]["planner"]["clearance_m"] == 1.0
    assert ver["min_segment_clearance_m"] >= 1.0
    # the lowest cells (their views reach the ground): seen from above the clearance,
    # looking down, never from the cell's own height
    ground_z = -doc["plane"]["origin_m"][2]  # v runs up the wall from the origin
    low = [p for p in doc["poses"]
           if p["view_centre_uv_m"][1] - p["view_half_m"][1] < ground_z + 0.3]
    assert low and all(p["pitch_rad"] < 0 for p in low)
    assert all(p["position_m"][2] > p["view_centre_uv_m"][1] - ground_z for p in low)
    # the repair ladder: tilted views and re-cut views did the work; whatever is left is
    # named with its area and outline
    rungs = {p["ladder"].split(" (")[0] for p in doc["poses"]}
    assert {"tilt and move", "re-cut view"} <= rungs
    for r in doc["rejected"]:
        assert r["constraint"] and r["uncovered_area_m2"] > 0
        assert len(r["uncovered_polygon_m"]) == 4 and len(r["uncovered_polygon_uv_m"]) == 4
    assert sum(r["uncovered_area_m2"] for r in doc["rejected"]) < 1.0
    path = read_path_csv(out / "path.csv")
    assert path.pitched and max(abs(r.pitch_rad) for r in path.rows) <= math.pi / 2
    cloud = load_mission_config(CONFIG).cloud_path
    box = ["-0.2", "-0.12", "0.05", "12.2", "0.12", "12.2", "0"]
    check = _run("mission.cli", str(out / "path.csv"), "--config", str(CONFIG), "--cloud",
                 str(cloud), "--box", *box, "--json")
    findings = json.loads(check.stdout)["findings"]
    coverage = [f["message"] for f in findings if f["code"] == "coverage"]
    assert coverage and float(coverage[0].split("%")[0]) >= 99.5, coverage
    # without the views each image answers for the samples it sees most centrally and
    # unoccluded: the railing, lamp post and cable hide nothing no other image sees
    assert check.returncode == 0, [f["message"] for f in findings if f["severity"] == "error"]
    # a vehicle without a gimbal is refused before take-off (tests/integration/
    # test_fly_gimbal.py flies pitched paths with one)
    fly = _run("link.cli", str(out / "path.csv"), "--config", str(CONFIG), "--dry-run",
               "--log-dir", str(tmp_path / "log"), *NO_GIMBAL, timeout_s=30)
    assert fly.returncode == 1
    lines = [ln for ln in fly.stderr.splitlines() if ln.startswith("fly-mission: error:")]
    assert len(lines) == 1 and "reports no gimbal" in lines[0], fly.stderr
    assert not [r for r in read_jsonl(tmp_path / "log" / "flight.jsonl")
                if r["event"] in ("armed", "takeoff_done")]


def test_facade_under_a_low_flight_ceiling_looks_up_at_the_gable(tmp_path: Path) -> None:
    """With the flight volume capped at 9 m (the gable's apex is at 12 m), the highest
    cells are photographed from below, looking up, and coverage still holds."""
    planner = yaml.safe_load((ROOT / "configs" / "planner_facade.yaml").read_text())
    planner["flight_volume_max_m"][2] = 9.0
    (tmp_path / "planner.yaml").write_text(yaml.safe_dump(planner))
    mission = yaml.safe_load(CONFIG.read_text())
    mission.update(camera=str(ROOT / "configs" / "camera_gimbal.yaml"),
                   planner="planner.yaml", vehicle=str(ROOT / "configs" / "vehicle.yaml"))
    mission["cloud"]["path"] = str(load_mission_config(CONFIG).cloud_path)
    config = tmp_path / "facade.yaml"
    config.write_text(yaml.safe_dump(mission))
    out = tmp_path / "plan"
    done = _run("planner.cli", "--config", str(config), "--out", str(out))
    assert done.returncode == 0, done.stderr
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verification"]["passed"] and doc["verification"]["coverage"] >= 0.995
    ground_z = -doc["plane"]["origin_m"][2]
    top = [p for p in doc["poses"] if p["view_centre_uv_m"][1] - ground_z > 9.5]
    assert top and all(p["pitch_rad"] > math.radians(10) for p in top)
    assert max(p["position_m"][2] for p in doc["poses"]) <= 9.0
