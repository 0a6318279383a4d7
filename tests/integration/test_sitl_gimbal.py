"""fly-mission points the gimbal of the real autopilots (issue 10): ArduPilot Copter SITL
with a servo mount, PX4 SIH with its gimbal manager driving an AUX output.

Set up as a user would (GIMBAL_FACTS.md, docs/flying.md "Pointing the gimbal"): PX4
``MNT_MODE_IN 4`` (MAVLink gimbal v2 input) and ``MNT_MODE_OUT 0`` (AUX) at boot;
ArduPilot ``MNT1_TYPE 1`` (servo) and ``SERVO9_FUNCTION 7`` (mount tilt), then a reboot
(mount backends are created at boot). Each photograph's pitch is checked against the
autopilot's own GIMBAL_DEVICE_ATTITUDE_STATUS in fly-mission's .tlog. Skips, saying so,
when ../shared/sitl is absent.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.faults_support import flight_records, logged_captures
from tests.integration.sitl import (
    Sitl,
    read_tlog,
    running_sitl,
    set_param,
    skip_without_sitl,
    wait_ready,
)
from tests.integration.test_sitl_mission_mode import _mission_file

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

pytestmark = [pytest.mark.integration, skip_without_sitl()]
TEST_TIMEOUT_S = 300

ROOT = Path(__file__).resolve().parents[2]
PATH = Path(__file__).parent / "data" / "sitl_pitched_path.csv"
VEHICLE_YAML = ROOT / "configs" / "vehicle.yaml"
SLOTS = {"ardupilot": 1, "px4": 3}  # the slots test_sitl_flight.py uses without a camera
PITCH_TOLERANCE_RAD = math.radians(2.0)  # vehicle.yaml's gimbal_pitch_tolerance_deg
PX4_GIMBAL = ["--param", "MNT_MODE_IN=4", "--param", "MNT_MODE_OUT=0"]
PLANNED = {1: -0.3, 2: 0.2, 3: -0.6, 4: -1.2, 5: 0.3, 6: 0.0}  # the path's pitch by row


def _reboot(sitl: Sitl) -> None:
    """MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN p1 1: ArduPilot's SITL restarts in place."""
    conn = mavutil.mavlink_connection(sitl.link, source_system=255, source_component=190,
                                      dialect="ardupilotmega")
    try:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            conn.mav.command_long_send(sitl.system_id, 1, 246, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
            if ack is not None and ack.command == 246 and ack.result == 0:
                return
        raise RuntimeError("the SITL did not accept the reboot")
    finally:
        conn.close()


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def gimbal_sitl(request: pytest.FixtureRequest):
    """A real SITL with a camera and a gimbal, configured as its user would."""
    autopilot = request.param
    extra = PX4_GIMBAL if autopilot == "px4" else []
    with running_sitl(autopilot, SLOTS[autopilot], extra=extra) as sitl:
        if autopilot == "ardupilot":
            set_param(sitl, "MNT1_TYPE", 1)
            set_param(sitl, "SERVO9_FUNCTION", 7)
            _reboot(sitl)
            time.sleep(1.0)
            wait_ready(sitl, 60.0)
        yield sitl


def _gimbal_reports(tlog: Path) -> list[tuple[float, float]]:
    """(vehicle s, pitch rad) of every GIMBAL_DEVICE_ATTITUDE_STATUS the autopilot sent."""
    out = []
    for m in read_tlog(tlog):
        if m.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS" and m.get_srcSystem() != 255:
            w, x, y, z = m.q
            out.append((m.time_boot_ms / 1000.0,
                        math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))))
    return out


def test_a_pitched_path_is_flown_with_every_pitch_confirmed(gimbal_sitl: Sitl,
                                                          tmp_path: Path) -> None:
    log_dir = tmp_path / "log"
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "link.cli", str(PATH), "--config",
                           str(VEHICLE_YAML), "--log-dir", str(log_dir), "--link",
                           gimbal_sitl.link], cwd=ROOT, capture_output=True, text=True,
                          timeout=250)
    wall_s = time.monotonic() - started
    assert done.returncode == 0, done.stderr[-2000:]
    records = flight_records(log_dir)
    check = next(r for r in records if r["event"] == "gimbal_check")
    assert check["ok"] and check["pitch_min_rad"] <= -1.2 and check["pitch_max_rad"] >= 0.3
    captures = sorted(logged_captures(records), key=lambda c: c["row"])
    assert [c["row"] for c in captures] == [1, 2, 3, 4, 5, 6]
    planned = PLANNED
    reports = _gimbal_reports(log_dir / "flight.tlog")
    assert reports, "the autopilot reported the gimbal's attitude"
    for c in captures:
        assert c["pitch_commanded_rad"] == pytest.approx(planned[c["row"]])
        assert abs(c["pitch_measured_rad"] - planned[c["row"]]) <= PITCH_TOLERANCE_RAD
        # the autopilot's own last report before the trigger
        before = [p for t, p in reports if t <= c["time_s"]]
        assert before and abs(before[-1] - planned[c["row"]]) <= PITCH_TOLERANCE_RAD, (
            f"row {c['row']}: the SITL reported {before[-1:]} at the trigger")
    errors = [c["pitch_error_rad"] for c in captures]
    waits = [c["gimbal_waited_s"] for c in captures]
    for c in captures:
        print(f"row {c['row']}: commanded {math.degrees(c['pitch_commanded_rad']):.1f} deg, "
              f"measured {math.degrees(c['pitch_measured_rad']):.2f} deg, waited "
              f"{c['gimbal_waited_s']:.2f} s, {c['gimbal_commands']} command(s)")
    print(f"{gimbal_sitl.autopilot}: worst pitch error {math.degrees(max(errors)):.3f} deg, "
          f"settle waits {min(waits):.2f}-{max(waits):.2f} s, flight {wall_s:.0f} s wall")


def test_mission_mode_points_the_gimbal_with_the_vehicles_own_items(gimbal_sitl: Sitl,
                                                                  tmp_path: Path) -> None:
    """ArduPilot runs the uploaded DO_MOUNT_CONTROL items itself (AP_Mission), one before
    each capture row: every photograph at the planned pitch by the SITL's own reports."""
    if gimbal_sitl.autopilot != "ardupilot":
        pytest.skip("mission mode is flown on the real ArduPilot only (PX4 SIH in mission "
                    "mode is not tried in this project: docs/flying.md)")
    log_dir = tmp_path / "log"
    # demo.yaml with its georef at the SITL's home (the path starts at the demo's start)
    mission = _mission_file(tmp_path)
    done = subprocess.run([sys.executable, "-m", "link.cli", str(PATH), "--mode", "mission",
                           "--config", str(mission), "--log-dir", str(log_dir), "--link",
                           gimbal_sitl.link], cwd=ROOT, capture_output=True, text=True,
                          timeout=250)
    assert done.returncode == 0, done.stderr[-2000:]
    captures = sorted(logged_captures(flight_records(log_dir)), key=lambda c: c["row"])
    assert [c["row"] for c in captures] == [1, 2, 3, 4, 5, 6]
    # the SITL's own last gimbal report before each of its CAMERA_FEEDBACKs, in the
    # order the .tlog received them
    at_shot, last, timeline = [], None, []
    for m in read_tlog(log_dir / "flight.tlog"):
        kind = m.get_type()
        if kind == "GIMBAL_DEVICE_ATTITUDE_STATUS" and m.get_srcSystem() != 255:
            w, x, y, z = m.q
            last = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
            timeline.append((m.time_boot_ms, round(math.degrees(last), 1)))
        elif kind == "CAMERA_FEEDBACK":
            at_shot.append(last)
            timeline.append(("shot", m.img_idx))
        elif kind == "STATUSTEXT" and "Mission" in m.text:
            timeline.append(m.text)
    assert len(at_shot) == 6, timeline[-80:]
    for c in captures:  # the client logged the last report before each confirmation
        assert abs(c["pitch_measured_rad"] - PLANNED[c["row"]]) <= PITCH_TOLERANCE_RAD, c
    for row, pitch in zip(sorted(PLANNED), at_shot, strict=True):
        assert pitch is not None and abs(pitch - PLANNED[row]) <= PITCH_TOLERANCE_RAD, (
            f"row {row}: the SITL reported {pitch} before its photo: {timeline[-150:]}")
        print(f"mission row {row}: planned {math.degrees(PLANNED[row]):.1f} deg, reported "
              f"{math.degrees(pitch):.2f} deg before the shot")
