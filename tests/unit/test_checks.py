"""check_mission: each finding from a small crafted path; check-mission's exit codes."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mission import cli
from mission.checks import (
    CheckLimits,
    Finding,
    check_mission,
    check_tolerances,
    flight_time_s,
    flight_volume,
    hover_risks,
    is_fit_to_fly,
)
from mission.config import load_camera, load_planner_params, load_vehicle
from mission.frames import ViewOffset
from mission.margins import CaptureMargins
from mission.path import MissionPath, PathRow, format_path_csv

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
VEHICLE = load_vehicle(CONFIGS / "vehicle.yaml")
PLANNER = load_planner_params(CONFIGS / "planner.yaml")  # start_m (12, 9.5, 1.5), 0.6 m
START = PathRow(12.0, 9.5, 1.5, math.pi / 2, 0.0, False)
SHOT = PathRow(12.0, 5.0, 4.0, -math.pi / 2, 1.0, True)
GOOD = MissionPath((START, SHOT, START), "good.csv")


def _wall_and_floor() -> np.ndarray:
    """A wall in the plane y = -0.3 (x 0..24, z 0..12) and a floor z = 0, 0.1 m grid."""
    xs, zs = np.meshgrid(np.arange(0, 24.01, 0.1), np.arange(0, 12.01, 0.1))
    wall = np.column_stack([xs.ravel(), np.full(xs.size, -0.3), zs.ravel()])
    xs, ys = np.meshgrid(np.arange(0, 24.01, 0.1), np.arange(-0.3, 12.01, 0.1))
    floor = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    return np.vstack([wall, floor])


CLOUD = _wall_and_floor()


def _path(*rows: PathRow) -> MissionPath:
    return MissionPath(tuple(rows), "crafted.csv")


def _codes(findings: list[Finding], severity: str) -> set[tuple[str, int | None]]:
    return {(f.code, f.row) for f in findings if f.severity == severity}


def test_good_path_is_fit_to_fly() -> None:
    findings = check_mission(GOOD, VEHICLE, planner=PLANNER, cloud_points=CLOUD)
    assert _codes(findings, "error") == set()
    assert _codes(findings, "warning") == set()
    assert is_fit_to_fly(findings)
    infos = {f.code: f.message for f in findings if f.severity == "info"}
    assert infos["captures"] == "1 capture(s) in 3 rows"
    assert "closest approach at least 1.4" in infos["clearance"]  # z 1.5 over the floor
    assert "% of battery_budget_s 1200 s" in infos["battery"]


def test_errors_come_first() -> None:
    findings = check_mission(_path(START, START), VEHICLE)
    order = [f.severity for f in findings]
    assert order == sorted(order, key=["error", "warning", "info"].index)


def test_too_few_rows_and_no_captures() -> None:
    findings = check_mission(_path(START), VEHICLE)
    assert {("rows", None), ("captures", None)} <= _codes(findings, "error")
    assert not is_fit_to_fly(findings)


def test_start_row_must_not_capture_and_should_be_the_planner_start() -> None:
    first = dataclasses.replace(START, capture=True, hold_s=1.0)
    assert ("start", 0) in _codes(check_mission(_path(first, SHOT), VEHICLE), "error")
    moved = dataclasses.replace(START, x_m=13.0)
    findings = check_mission(_path(moved, SHOT), VEHICLE, planner=PLANNER)
    assert ("start", 0) in _codes(findings, "warning")
    assert "1.00 m from the planner's start_m" in next(f.message for f in findings
                                                         if f.code == "start")


def test_non_finite_values() -> None:
    bad = dataclasses.replace(SHOT, z_m=math.nan)
    assert ("not-finite", 1) in _codes(check_mission(_path(START, bad), VEHICLE), "error")


def test_yaw_values() -> None:
    degrees = dataclasses.replace(SHOT, yaw_rad=90.0)  # degrees by mistake
    outside = dataclasses.replace(SHOT, yaw_rad=4.0)
    findings = check_mission(_path(START, degrees, outside), VEHICLE)
    assert ("yaw", 1) in _codes(findings, "error")
    assert ("yaw", 2) in _codes(findings, "warning")
    assert ("yaw", 1) not in _codes(findings, "warning")


def test_pitch_against_the_gimbal_range() -> None:
    gimbal = load_camera(CONFIGS / "camera_gimbal.yaml")  # -90 .. +30 deg
    down = dataclasses.replace(SHOT, pitch_rad=-math.pi / 2)
    up = dataclasses.replace(SHOT, pitch_rad=math.radians(45))
    findings = check_mission(_path(START, down, up, START), VEHICLE, camera=gimbal)
    assert _codes(findings, "error") >= {("pitch", 2)} and ("pitch", 1) not in \
        _codes(findings, "error")
    assert "pitch 45.00 deg is beyond the camera's gimbal_pitch_max_deg = 30" in next(
        f.message for f in findings if f.code == "pitch")
    level = load_camera(CONFIGS / "camera.yaml")
    assert ("pitch", 1) in _codes(check_mission(_path(START, down), VEHICLE, camera=level),
                                  "error")
    assert ("pitch", 1) in _codes(check_mission(_path(START, down), VEHICLE), "warning")
    assert not [f for f in check_mission(GOOD, VEHICLE, camera=level) if f.code == "pitch"]


def test_hold_times() -> None:
    negative = dataclasses.replace(SHOT, hold_s=-1.0)
    short = dataclasses.replace(SHOT, hold_s=0.25)
    findings = check_mission(_path(START, negative, short), VEHICLE)
    assert ("hold", 1) in _codes(findings, "error")
    assert ("hold", 2) in _codes(findings, "warning")


def test_segment_lengths() -> None:
    far = dataclasses.replace(SHOT, x_m=12.0 + 40.0)
    findings = check_mission(_path(START, SHOT, SHOT, far), VEHICLE)
    assert ("segment-zero", 2) in _codes(findings, "warning")
    assert ("segment-long", 3) in _codes(findings, "warning")
    longer = CheckLimits(long_segment_m=50.0)
    assert ("segment-long", 3) not in _codes(
        check_mission(_path(START, SHOT, far), VEHICLE, limits=longer), "warning")


def test_altitude_above_take_off_and_below_the_ceiling() -> None:
    # take-off point: 1.5 m below the first row, z = 0
    low = dataclasses.replace(SHOT, z_m=-0.2)
    high = dataclasses.replace(SHOT, z_m=VEHICLE.max_altitude_m + 0.5)
    findings = check_mission(_path(START, low, high, SHOT), VEHICLE)
    assert {("altitude", 1), ("altitude", 2)} <= _codes(findings, "error")
    assert ("altitude", 3) not in _codes(findings, "error")
    message = next(f.message for f in findings if f.code == "altitude" and f.row == 2)
    assert "15.50 m above the take-off point, over max_altitude_m 15 m" in message
    # a configured origin moves the ground
    raised = dataclasses.replace(VEHICLE, origin_m=(12.0, 9.5, 4.5))
    assert ("altitude", 1) in _codes(check_mission(GOOD, raised), "error")


def test_geofence_from_planner_volume_with_margin() -> None:
    planner = dataclasses.replace(PLANNER, flight_volume_min_m=(0.0, 0.0, 0.0),
                                  flight_volume_max_m=(20.0, 10.0, 10.0))
    inside_margin = dataclasses.replace(SHOT, x_m=20.4)  # margin 0.5 m
    outside = dataclasses.replace(SHOT, x_m=21.0)
    findings = check_mission(_path(START, inside_margin, outside), VEHICLE, planner=planner)
    assert ("geofence", 2) in _codes(findings, "error")
    assert ("geofence", 1) not in _codes(findings, "error")
    message = next(f.message for f in findings if f.code == "geofence" and f.severity == "error")
    assert "0.50 m outside the flight volume" in message


def test_geofence_from_cloud_bounds_less_clearance() -> None:
    volume = flight_volume(PLANNER, CLOUD)
    assert volume is not None
    assert volume.min_m == pytest.approx((0.6, 0.3, 0.6))
    assert volume.max_m == pytest.approx((23.4, 11.4, 11.4))
    outside = dataclasses.replace(SHOT, y_m=12.5)  # 1.1 m beyond, margin 0.5
    findings = check_mission(_path(START, outside), VEHICLE, planner=PLANNER,
                             cloud_points=CLOUD)
    assert ("geofence", 1) in _codes(findings, "error")
    assert flight_volume(None, None) is None
    assert ("geofence", None) in _codes(check_mission(GOOD, VEHICLE), "info")


def test_flight_time_worked_numbers() -> None:
    limits = dataclasses.replace(VEHICLE, max_speed_h_m_s=1.5, max_speed_v_m_s=0.8,
                                 max_accel_m_s2=1.0, max_yaw_rate_rad_s=math.pi / 4,
                                 max_jerk_m_s3=2.0, max_accel_v_m_s2=0.5)
    a = PathRow(0.0, 0.0, 1.5, 0.0, 0.0, False)
    b = PathRow(10.0, 0.0, 1.5, 0.0, 1.0, True)
    t = flight_time_s(_path(a, b), limits)
    # the jerk-limited profile the client flies (mission.trajectory): a ramp to v takes
    # v / a + a / j and covers v times that over 2; 1.5 m climbing at 0.8 m/s and
    # 0.5 m/s^2: 1.85 s over 1.48 m, so it cruises
    climb = 1.5 / 0.8 + 0.8 / 0.5 + 0.5 / 2
    leg = 10 / 1.5 + 1.5 + 0.5
    assert t["takeoff_s"] == pytest.approx(climb)
    assert t["landing_s"] == pytest.approx(climb)
    assert t["path_s"] == pytest.approx(leg + 1.0)
    assert t["captures_s"] == pytest.approx(limits.capture_timeout_s)
    assert t["return_s"] == pytest.approx(leg)
    assert t["total_s"] == pytest.approx(2 * climb + 2 * leg + 1.0 + limits.capture_timeout_s)
    hovering = dataclasses.replace(limits, end_action="hover")
    assert flight_time_s(_path(a, b), hovering)["landing_s"] == 0.0


def test_battery_budget() -> None:
    total = flight_time_s(GOOD, VEHICLE)["total_s"]
    short = dataclasses.replace(VEHICLE, battery_budget_s=total * 0.9)
    tight = dataclasses.replace(VEHICLE, battery_budget_s=total / 0.9)
    assert ("battery", None) in _codes(check_mission(GOOD, short), "error")
    assert ("battery", None) in _codes(check_mission(GOOD, tight), "warning")
    assert ("battery", None) in _codes(check_mission(GOOD, VEHICLE), "info")


def test_clearance_at_rows_and_along_segments() -> None:
    near_wall = dataclasses.replace(SHOT, y_m=0.1)  # 0.4 m from the wall
    findings = check_mission(_path(START, near_wall, START), VEHICLE, planner=PLANNER,
                             cloud_points=CLOUD)
    assert ("clearance", 1) in _codes(findings, "error")
    # A pillar at x = 6 that both rows keep clear of but the segment passes through.
    pillar = np.column_stack([np.full(50, 6.0), np.full(50, 5.0), np.linspace(0, 5, 50)])
    cloud = np.vstack([CLOUD, pillar])
    a = PathRow(2.0, 5.0, 3.0, 0.0, 0.0, False)
    b = PathRow(10.0, 5.0, 3.0, 0.0, 1.0, True)
    findings = check_mission(_path(a, b), VEHICLE, planner=PLANNER, cloud_points=cloud)
    assert ("clearance-segment", 1) in _codes(findings, "error")
    assert {("clearance", 0), ("clearance", 1)}.isdisjoint(_codes(findings, "error"))


def test_clearance_needs_planner_params() -> None:
    findings = check_mission(GOOD, VEHICLE, cloud_points=CLOUD)
    assert ("clearance", None) in _codes(findings, "warning")


def test_finding_severity_is_checked() -> None:
    with pytest.raises(ValueError, match="severity"):
        Finding("fatal", "x", None, "no such severity")


# ------------------------------------------------------------------------------ CLI


def _write(tmp_path: Path, mission: MissionPath, name: str = "path.csv") -> Path:
    target = tmp_path / name
    target.write_text(format_path_csv(mission))
    return target


def test_cli_fit_to_fly_exit_0(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(ROOT)  # default --config configs/demo.yaml
    assert cli.main([str(_write(tmp_path, GOOD))]) == 0
    out = capsys.readouterr().out
    assert "severity" in out and "fit to fly (0 errors, 0 warnings)" in out


def test_cli_not_fit_exit_1_and_json(tmp_path: Path, capsys) -> None:
    path = _write(tmp_path, _path(START, dataclasses.replace(SHOT, z_m=40.0)))
    assert cli.main([str(path), "--config", str(CONFIGS / "vehicle.yaml"), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["fit_to_fly"] is False
    assert {"severity": "error", "code": "altitude", "row": 1} .items() <= \
        next(f for f in report["findings"] if f["code"] == "altitude").items()


def test_cli_with_cloud_file(tmp_path: Path, capsys) -> None:
    cloud = tmp_path / "site.xyz"
    np.savetxt(cloud, CLOUD[::7], fmt="%.3f")
    near = _path(START, dataclasses.replace(SHOT, y_m=0.1), START)
    code = cli.main([str(_write(tmp_path, near)), "--config", str(CONFIGS / "demo.yaml"),
                     "--cloud", str(cloud), "--json"])
    assert code == 1
    codes = {(f["code"], f["row"]) for f in json.loads(capsys.readouterr().out)["findings"]
             if f["severity"] == "error"}
    assert ("clearance", 1) in codes


def test_cli_padded_input(tmp_path: Path, capsys) -> None:
    pad = tmp_path / "pad.txt"
    pad.write_text("12,9.5,1.5,1.5708\n" + "12,5,4,-1.5708\n" * 6 + "12,9.5,1.5,1.5708\n")
    code = cli.main([str(pad), "--dt", "0.2", "--config", str(CONFIGS / "demo.yaml"),
                     "--json"])
    assert code == 0
    infos = [f for f in json.loads(capsys.readouterr().out)["findings"] if f["code"] == "captures"]
    assert infos[0]["message"] == "1 capture(s) in 3 rows"


@pytest.mark.parametrize(("args", "expected"), [
    (["--box", "0", "0", "0", "1", "1", "1", "0"], "--box needs --cloud"),
    (["--dt", "-1"], "--dt must be a positive number"),
    (["--cloud", "/nonexistent/site.ply"], "/nonexistent/site.ply: no such cloud file"),
])
def test_cli_bad_arguments_exit_2(tmp_path: Path, capsys, args: list[str],
                                  expected: str) -> None:
    path = _write(tmp_path, GOOD)
    assert cli.main([str(path), "--config", str(CONFIGS / "demo.yaml"), *args]) == 2
    assert expected in capsys.readouterr().err


def test_cli_box_needs_a_mission_config(tmp_path: Path, capsys) -> None:
    path = _write(tmp_path, GOOD)
    cloud = tmp_path / "site.xyz"
    np.savetxt(cloud, CLOUD[::50], fmt="%.3f")
    code = cli.main([str(path), "--config", str(CONFIGS / "vehicle.yaml"), "--cloud",
                     str(cloud), "--box", "0", "0", "0", "1", "1", "1", "0"])
    assert code == 2
    assert "--box needs a mission config" in capsys.readouterr().err


def test_cli_no_default_config(tmp_path: Path, monkeypatch, capsys) -> None:
    path = _write(tmp_path, GOOD)
    monkeypatch.chdir(tmp_path)
    assert cli.main([str(path)]) == 2
    assert "no --config given and configs/demo.yaml not found" in capsys.readouterr().err


def test_cli_help_ends_with_an_example(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "example:" in out and out.rstrip().splitlines()[-1].strip().startswith("check-mission")
    for option in ("--config", "--dt", "--cloud", "--up-axis", "--box", "--json"):
        assert option in out


def test_cli_malformed_csv_subprocess_exit_2_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "path.csv"
    bad.write_text("x,y,z,yaw,hold_s,capture\n12,9.5,1.5,0,0,0\n12,5,four,0,1,1\n")
    result = subprocess.run([sys.executable, "-m", "mission.cli", str(bad), "--config",
                             str(CONFIGS / "vehicle.yaml")], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 2
    assert result.stderr == (f"check-mission: error: {bad}: line 3, column 'z': not a number: "
                             "'four'\n")
    assert result.stdout == ""


def test_cli_exit_codes_subprocess(tmp_path: Path) -> None:
    good = _write(tmp_path, GOOD, "good.csv")
    bad = _write(tmp_path, _path(START, dataclasses.replace(SHOT, capture=False)), "bad.csv")
    run = [sys.executable, "-m", "mission.cli", "--config", str(CONFIGS / "demo.yaml")]
    assert subprocess.run([*run, str(good)], capture_output=True, cwd=ROOT,
                          timeout=60).returncode == 0
    result = subprocess.run([*run, str(bad)], capture_output=True, text=True, cwd=ROOT,
                            timeout=60)
    assert result.returncode == 1
    assert "NOT fit to fly (1 error" in result.stdout


def test_cli_uses_the_mission_cloud_settings_for_its_own_cloud(tmp_path: Path) -> None:
    for name in ("camera.yaml", "planner.yaml", "vehicle.yaml"):
        (tmp_path / name).write_text((CONFIGS / name).read_text())
    cloud = tmp_path / "site.xyz"
    cloud.write_text("0 0 0\n")
    mission_file = tmp_path / "mission.yaml"
    mission_file.write_text("camera: camera.yaml\nplanner: planner.yaml\nvehicle: "
                            "vehicle.yaml\ncloud: {path: site.xyz, up_axis: '-y'}\n"
                            "box: {min_m: [0, 0, 0], max_m: [1, 1, 1]}\n")
    mission = cli._load_config(mission_file)[1]
    assert cli._cloud_source(cloud, None, mission).up_axis == "-y"
    assert cli._cloud_source(cloud, "+x", mission).up_axis == "+x"
    assert cli._cloud_source(tmp_path / "other.xyz", None, mission).up_axis == "+z"


def _small_wall(tmp_path: Path) -> Path:
    """A 2 m x 2 m wall at y = 0 (2 cm grid) and two far points that set the bounds."""
    u, v = np.meshgrid(np.arange(0, 2.001, 0.02), np.arange(0, 2.001, 0.02))
    wall = np.column_stack([u.ravel(), np.zeros(u.size), v.ravel()])
    bounds = np.array([[-5.0, -2.0, -1.0], [7.0, 10.0, 6.0]])
    cloud = tmp_path / "wall.xyz"
    np.savetxt(cloud, np.vstack([wall, bounds]), fmt="%.3f")
    return cloud


BOX = ["--box", "0", "-0.1", "0", "2", "0.1", "2", "0"]


def test_cli_box_runs_the_planner_verification(tmp_path: Path, capsys) -> None:
    # One image 5.5 m in front of the wall (footprint 2.9 m x 2.2 m) covers all of it.
    start = PathRow(3.0, 5.5, 1.0, -math.pi / 2, 0.0, False)
    shot = PathRow(1.0, 5.5, 1.0, -math.pi / 2, 1.0, True)
    path = _write(tmp_path, _path(start, shot))
    args = [str(path), "--config", str(CONFIGS / "demo.yaml"), "--cloud",
            str(_small_wall(tmp_path)), *BOX, "--json"]
    assert cli.main(args) == 0
    found = json.loads(capsys.readouterr().out)["findings"]
    coverage = next(f for f in found if f["code"] == "coverage")
    assert coverage["severity"] == "info"
    assert coverage["message"].startswith("100.00% of 10201 plane points")
    # Looking away from the wall: the verification fails on that image's row.
    away = dataclasses.replace(shot, yaw_rad=math.pi / 2)
    args[0] = str(_write(tmp_path, _path(start, away), "away.csv"))
    assert cli.main(args) == 1
    errors = [f for f in json.loads(capsys.readouterr().out)["findings"]
              if f["severity"] == "error"]
    assert any(f["row"] == 1 and f["message"].startswith("planner verification: image 0")
               for f in errors)
    assert any(f["code"] == "coverage" for f in errors)


def test_margins_that_contradict_the_tolerance() -> None:
    margins = CaptureMargins(along_m=0.2671, up_m=0.2001, depth_m=0.9958, clear_m=0.6464)
    planned = dataclasses.replace(SHOT, tolerance_m=0.2001, margins=margins)
    assert _codes(check_mission(_path(START, planned, START), VEHICLE), "error") == set()
    # a tolerance of 0.25 m where the vertical margin is 0.2001 m: hand-edited
    edited = dataclasses.replace(planned, tolerance_m=0.25)
    findings = check_mission(_path(START, edited, START), VEHICLE)
    assert ("margins", 1) in _codes(findings, "error")
    message = next(f.message for f in findings if f.code == "margins")
    assert message.startswith("row 1: tolerance_m 0.2500 m exceeds its margins (along "
                              "0.2671, up 0.2001, clearance 0.6464 m)")
    via = dataclasses.replace(START, margins=margins)
    assert ("margins", 0) in _codes(check_mission(_path(via, planned, START), VEHICLE),
                                    "warning")


# along 0.30, up 0.20, depth 1.00, clearance 0.50 m: the planner's tolerance is 0.20 m
UP_BOUND = CaptureMargins(along_m=0.30, up_m=0.20, depth_m=1.00, clear_m=0.50)
CLEAR_BOUND = CaptureMargins(along_m=0.50, up_m=0.50, depth_m=2.00, clear_m=0.18)


def test_the_worst_direction_spends_the_error_over_the_margins_radius() -> None:
    """UP_BOUND: ``use`` of a still offset (r, u, f) is max(|r| / 0.3 + |f|, |u| / 0.2 +
    |f|, |o| / 0.5); over unit offsets the up term peaks at hypot(5, 1) = 5.099 in the
    direction (u, f) = (5, 1) / sqrt(26) (the along term at hypot(3.33, 1) = 3.48, the
    clearance one at 2), so the radius is 1 / sqrt(26) = 0.1961 m and a 0.20 m error
    spends 0.2 sqrt(26) = 1.0198: 0.1961 m up and 0.0392 m toward the wall, 0.1961 / 0.20
    + 0.0392 / 1.0. Within the 0.20 m tolerance, yet beyond the margins; 0.19 m: 0.969.
    CLEAR_BOUND: the clearance binds (0.18 m < 1 / hypot(2, 0.5) = 0.485 m): 1.111."""
    assert UP_BOUND.radius_m() == pytest.approx(1 / math.sqrt(26))
    assert UP_BOUND.worst_use(0.20) == pytest.approx(1.0198, abs=1e-4)
    assert UP_BOUND.worst_use(0.19) == pytest.approx(0.9688, abs=1e-4)
    worst = ViewOffset(right_m=0.0, up_m=0.2 * 5 / math.sqrt(26), forward_m=0.2 / math.sqrt(26))
    assert (worst.up_m, worst.forward_m) == pytest.approx((0.1961, 0.0392), abs=1e-4)
    assert UP_BOUND.use(worst) == pytest.approx(UP_BOUND.worst_use(0.20))
    rng = np.random.default_rng(7)
    for margins in (UP_BOUND, CLEAR_BOUND):
        for d in rng.normal(size=(20_000, 3)):
            d *= 0.20 / np.linalg.norm(d)
            assert margins.use(ViewOffset(*d)) <= margins.worst_use(0.20) + 1e-12
    assert UP_BOUND.tightest() == ("up 0.200 m with depth 1.000 m, 0.196 m in the worst "
                                   "direction")
    assert CLEAR_BOUND.worst_use(0.20) == pytest.approx(0.20 / 0.18)
    assert CLEAR_BOUND.tightest() == "clearance 0.180 m"
    along = CaptureMargins(along_m=0.19, up_m=0.40, depth_m=0.80, clear_m=0.50)
    assert along.tightest() == ("along 0.190 m with depth 0.800 m, 0.185 m in the worst "
                                "direction")  # 1 / hypot(1 / 0.19, 1 / 0.8) = 0.1849


def test_tolerance_warning_judges_margins_in_the_worst_direction() -> None:
    """The demo vehicle's expected_hover_error_m 0.2 m against four captures: UP_BOUND
    (tolerance 0.20 m: the scalar rule let it pass; its margins spend 1.02), a row with
    only tolerance_m 0.15 m (0.2 / 0.15 = 1.33), a row with neither (the vehicle's
    capture_tolerance_m 0.35 m: 0.57) and CLEAR_BOUND (1.11): three at risk, the
    tightest the scalar row; with margins alone the tightest names them."""
    assert VEHICLE.expected_hover_error_m == 0.2 and VEHICLE.capture_tolerance_m == 0.35
    up = dataclasses.replace(SHOT, tolerance_m=0.20, margins=UP_BOUND)
    scalar = dataclasses.replace(SHOT, tolerance_m=0.15)
    default = dataclasses.replace(SHOT, tolerance_m=None)
    clear = dataclasses.replace(SHOT, tolerance_m=0.18, margins=CLEAR_BOUND)
    path = _path(START, up, scalar, default, clear, START)
    risks = hover_risks(path, VEHICLE, 0.2)
    assert [(r.row, round(r.use, 4)) for r in risks] == [(1, 1.0198), (2, 1.3333),
                                                         (3, 0.5714), (4, 1.1111)]
    (finding,) = check_tolerances(path, VEHICLE)
    assert finding.severity == "warning" and "\n" not in finding.message
    assert finding.message.startswith(
        "3 of 4 captures allow less position error in their worst direction than the "
        "vehicle's expected_hover_error_m 0.20 m (rows 1, 2, 4; tightest row 2: "
        "tolerance 0.150 m, use 1.33): expect them")
    (finding,) = check_tolerances(_path(START, up, default, clear, START), VEHICLE)
    assert "(rows 1, 3; tightest row 3: clearance 0.180 m, use 1.11)" in finding.message
    (finding,) = check_tolerances(_path(START, up, default, START), VEHICLE)
    assert ("(rows 1; tightest row 1: up 0.200 m with depth 1.000 m, 0.196 m in the "
            "worst direction, use 1.02)") in finding.message
    calm = dataclasses.replace(VEHICLE, expected_hover_error_m=0.19)
    assert check_tolerances(_path(START, up, default, START), calm) == []
    assert check_tolerances(path, dataclasses.replace(VEHICLE, expected_hover_error_m=0.0)) == []
    assert ("tolerance", None) in _codes(check_mission(path, VEHICLE), "warning")
