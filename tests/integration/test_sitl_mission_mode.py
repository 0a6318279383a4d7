"""The demo mission in mission mode on the real ArduPilot Copter SITL (issue 13).

plan-mission plans the demo (the session's one plan); the mission file's georef is moved
to the SITL's home so that the take-off point is where the SITL stands; fly-mission
--mode mission uploads it, and ArduCopter flies it itself. Where each photograph was
taken is read from the SITL's own CAMERA_FEEDBACK messages in fly-mission's .tlog.
Skips, saying so, without ../shared/sitl. Instance: ``UAV_SITL_INSTANCE_BASE`` (slot 0).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mission.config import Georeference, load_mission_config
from mission.georef import Georef
from mission.path import read_path_csv
from tests.integration.sitl import read_tlog, running_sitl, skip_without_sitl

pytestmark = [pytest.mark.integration, skip_without_sitl()]
TEST_TIMEOUT_S = 240
ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs" / "demo.yaml"
SITL_HOME = (43.675655, 4.631443, 24.0)  # arducopter-sitl's --home
SLOT = 0  # tests run one after the other; each stops its SITL
CAPTURE_TOLERANCE_M = 0.15
"""The SITL's own position at each photograph vs the planned pose (it hovers within cm)."""


def _mission_file(tmp_path: Path) -> Path:
    """demo.yaml with absolute paths and its georef moved to the SITL's home."""
    config = load_mission_config(DEMO)
    at_home = Georef.from_config(Georeference(
        origin_lat_deg=SITL_HOME[0], origin_lon_deg=SITL_HOME[1], origin_alt_m=SITL_HOME[2],
        x_bearing_rad=math.pi / 2), "sitl home")
    takeoff = np.array(config.planner.start_m) - [0.0, 0.0, config.vehicle.takeoff_height_m]
    lat, lon, _ = at_home.to_wgs84(-takeoff[None])[0]  # the cloud's origin, seen from home
    data = yaml.safe_load(DEMO.read_text())
    for key in ("camera", "planner", "vehicle"):
        data[key] = str(DEMO.parent / data[key])
    data["cloud"]["path"] = str((DEMO.parent / data["cloud"]["path"]).resolve())
    data["georef"] = {"origin_lat_deg": float(lat), "origin_lon_deg": float(lon),
                      "origin_alt_m": SITL_HOME[2], "x_bearing_deg": 90.0}
    out = tmp_path / "mission.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def test_the_demo_mission_in_mission_mode_on_real_arducopter(tmp_path: Path,
                                                             demo_plan_once) -> None:
    mission = _mission_file(tmp_path)
    # the session's demo plan: a georef changes only the plan's WGS-84 outputs, never
    # path.csv (checked byte for byte against a plan with this mission file)
    path_csv = demo_plan_once.out / "path.csv"
    path = read_path_csv(path_csv)
    log_dir = tmp_path / "log"
    with running_sitl("ardupilot", SLOT) as sitl:
        flown = subprocess.run([sys.executable, "-m", "link.cli", str(path_csv), "--mode",
                                "mission", "--config", str(mission), "--link", sitl.link,
                                "--log-dir", str(log_dir)], cwd=ROOT, capture_output=True,
                               text=True, timeout=200)
    assert flown.returncode == 0, flown.stdout[-3000:] + flown.stderr
    georef = Georef.from_config(load_mission_config(mission).georef, "test")
    messages = read_tlog(log_dir / "flight.tlog")
    feedback = [m for m in messages if m.get_type() == "CAMERA_FEEDBACK"]
    assert len(feedback) == len(path.captures), "one photograph per capture row"
    home_alt = georef.to_wgs84(np.array([[12.0, 9.5, 0.0]]))[0, 2]
    for row_index, shot in zip(path.captures, feedback, strict=True):
        row = path.rows[row_index]
        where = georef.from_wgs84(np.array([[shot.lat / 1e7, shot.lng / 1e7,
                                             home_alt + shot.alt_rel]]))[0]
        error_m = math.dist(where, row.position_m)
        assert error_m < CAPTURE_TOLERANCE_M, f"row {row_index}: {error_m:.3f} m off"
    modes = {m.custom_mode for m in messages if m.get_type() == "HEARTBEAT"
             and m.get_srcComponent() == 1 and m.base_mode & 128}
    assert 3 in modes, "flown in AUTO"
    assert not [m for m in messages if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
