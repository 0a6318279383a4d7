"""Mission files for other tools: .plan (pinned by QGC's own files), .waypoints, GeoJSON.

Round trips path.csv -> file -> path within 1 mm and 1e-7 deg, the items each autopilot
gets, the refusals (no georef, unsupported items), and the two CLIs on real files.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mission.config import load_mission_config
from mission.errors import InputError
from mission.export import export_text, read_mission_file
from mission.georef import Georef
from mission.items import Command, acceptance_radius_m, build_mission, mission_path
from mission.path import read_path_csv
from mission.qgc_plan import format_plan, parse_plan
from mission.qgc_wpl import format_waypoints, parse_waypoints

ROOT = Path(__file__).resolve().parents[2]
QGC = ROOT / "tests/data/qgc"
DEMO = ROOT / "configs/demo.yaml"
SMALL_PATH = ROOT / "tests/integration/data/small_path.csv"
MM = 1e-3


@pytest.fixture(scope="module")
def demo():
    config = load_mission_config(DEMO)
    return config, Georef.from_config(config.georef, "demo")


def _same_path(a, b) -> None:
    assert len(a.rows) == len(b.rows)
    for ra, rb in zip(a.rows, b.rows, strict=True):
        assert rb.position_m == pytest.approx(ra.position_m, abs=MM)
        assert math.cos(rb.yaw_rad - ra.yaw_rad) == pytest.approx(1.0, abs=1e-12)
        assert (rb.hold_s, rb.capture) == (ra.hold_s, ra.capture)


# ------------------------------------------------------------------ QGC's own files


def test_qgc_simple_square_reads_as_a_path() -> None:
    plan, labels = parse_plan((QGC / "simple_square.plan").read_text(), "square.plan")
    assert plan.home_lla == (47.397742, 8.545594, 488.0) and plan.autopilot == "px4"
    assert [i.command for i in plan.items] == [22, 16, 16, 16, 16]
    assert labels[1] == "item 2 (doJumpId 2)"
    georef = Georef.from_config(type(load_mission_config(DEMO).georef)(
        origin_lat_deg=47.397742, origin_lon_deg=8.545594, origin_alt_m=488.0,
        x_bearing_rad=math.pi / 2), "square")
    path = mission_path(plan, georef, "square.plan", labels)
    assert len(path.rows) == 5 and not path.captures
    assert path.rows[0].position_m == pytest.approx((0.0, 0.0, 20.0), abs=MM)
    # 0.001 deg of latitude is 111.2 m at 47.4 deg; 0.001 deg of longitude 75.4 m.
    assert path.rows[1].position_m == pytest.approx((75.4, 111.2, 20.0), abs=0.1)


def _keys(document: dict) -> dict:
    mission = document["mission"]
    return {"top": set(document), "mission": set(mission),
            "fence": set(document["geoFence"]), "rally": set(document["rallyPoints"]),
            "nav_item": set(next(i for i in mission["items"] if i["command"] == 16))}


def test_our_plan_has_the_keys_and_types_of_qgcs(demo) -> None:
    config, georef = demo
    ours = json.loads(export_text("plan", read_path_csv(SMALL_PATH), config.vehicle, georef,
                                  "px4", None))
    qgc = json.loads((QGC / "simple_square.plan").read_text())
    assert _keys(ours) == _keys(qgc)
    for key in ("fileType", "version"):
        assert ours[key] == qgc[key]
    for key in ("version", "vehicleType", "globalPlanAltitudeMode", "firmwareType"):
        assert ours["mission"][key] == qgc["mission"][key]
    item = next(i for i in ours["mission"]["items"] if i["command"] == 16)
    assert item["frame"] == 3 and item["AltitudeMode"] == 1 and len(item["params"]) == 7
    assert item["Altitude"] == item["params"][6]


def test_a_qgc_plan_with_items_a_path_cannot_hold_is_refused(demo) -> None:
    _, georef = demo
    with pytest.raises(InputError) as error:
        read_mission_file(QGC / "PX4SITL-PX4-MultiRotor.plan", georef)
    message = str(error.value)
    assert "item 3 (doJumpId 3)" in message and "178 (DO_CHANGE_SPEED)" in message
    assert "PX4SITL-PX4-MultiRotor.plan" in message and "\n" not in message


@pytest.mark.parametrize(("change", "expected"), [
    (lambda d: d["mission"]["items"].append({"type": "ComplexItem",
                                             "complexItemType": "survey"}),
     "item 6: ComplexItem 'survey' is not supported"),
    (lambda d: d["mission"]["items"][1].update(frame=10), "frame 10"),
    (lambda d: d["mission"]["items"][1].update(params=[0, 0]), "expected 7 values"),
    (lambda d: d["mission"].pop("plannedHomePosition"), "missing key 'plannedHomePosition'"),
    (lambda d: d.update(fileType="Fence"), "not a QGroundControl plan"),
])
def test_bad_plans_are_one_line_naming_the_item(tmp_path: Path, demo, change,
                                                expected: str) -> None:
    document = json.loads((QGC / "simple_square.plan").read_text())
    change(document)
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps(document))
    with pytest.raises(InputError, match=expected):
        read_mission_file(bad, demo[1])


# ------------------------------------------------------------------ round trips


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_path_to_plan_and_waypoints_and_back(tmp_path: Path, demo, autopilot: str) -> None:
    config, georef = demo
    path = read_path_csv(SMALL_PATH)
    plan_file, wpl_file = tmp_path / "m.plan", tmp_path / "m.waypoints"
    plan_file.write_text(export_text("plan", path, config.vehicle, georef, autopilot, None))
    wpl_file.write_text(export_text("waypoints", path, config.vehicle, georef, autopilot, None))
    _same_path(path, read_mission_file(plan_file, georef))
    _same_path(path, read_mission_file(wpl_file, georef))
    from_plan, _ = parse_plan(plan_file.read_text(), "m.plan")
    from_wpl, _ = parse_waypoints(wpl_file.read_text(), "m.waypoints")
    assert len(from_plan.items) == len(from_wpl.items)
    for a, b in zip(from_plan.items, from_wpl.items, strict=True):
        assert (a.command, a.frame) == (b.command, b.frame)
        if a.command in (Command.NAV_WAYPOINT, Command.NAV_TAKEOFF):
            assert abs(a.params[4] - b.params[4]) < 1e-7 and abs(a.params[5] - b.params[5]) < 1e-7
            assert a.params[6] == pytest.approx(b.params[6], abs=0.01)
    assert from_wpl.home_lla[:2] == pytest.approx(from_plan.home_lla[:2], abs=1e-8)
    assert from_wpl.home_lla[2] == pytest.approx(from_plan.home_lla[2], abs=MM)


def test_the_take_off_point_is_home_and_the_first_row_its_height_above(demo) -> None:
    config, georef = demo
    plan = build_mission(read_path_csv(SMALL_PATH), config.vehicle, georef, "px4")
    # The demo georef puts the take-off point (12, 9.5, 0) at vehicle.yaml's home.
    assert plan.home_lla[:2] == pytest.approx((config.vehicle.home_lat_deg,
                                               config.vehicle.home_lon_deg), abs=1e-7)
    takeoff = plan.items[0]
    assert takeoff.command == Command.NAV_TAKEOFF
    assert takeoff.params[6] == pytest.approx(config.vehicle.takeoff_height_m, abs=MM)
    assert plan.items[-1].command == Command.NAV_LAND


def test_px4_waypoints_are_reached_within_the_hover_error(demo) -> None:
    """PX4 calls a waypoint reached when its estimate comes within param2 (horizontally):
    the demo vehicle settles at 0.10 m but hovers 0.2 m off (expected_hover_error_m), so
    its waypoints carry 0.2 m; a vehicle that settles at 0.3 m gets 0.3 m. ArduPilot
    ignores param2 (its WPNAV_RADIUS is set to settle_position_m): 0.10 m, as it flies."""
    config, georef = demo
    v = config.vehicle
    assert (v.settle_position_m, v.expected_hover_error_m) == (0.10, 0.2)
    path = read_path_csv(SMALL_PATH)

    def radii(vehicle, autopilot: str) -> set[float]:
        items = build_mission(path, vehicle, georef, autopilot).items
        return {i.params[1] for i in items if i.command == Command.NAV_WAYPOINT}
    assert acceptance_radius_m(v, "px4") == 0.2 and radii(v, "px4") == {0.2}
    assert acceptance_radius_m(v, "ardupilot") == 0.10 and radii(v, "ardupilot") == {0.10}
    loose = dataclasses.replace(v, settle_position_m=0.3)
    assert radii(loose, "px4") == {0.3} and radii(loose, "ardupilot") == {0.3}
    still = dataclasses.replace(v, expected_hover_error_m=0.0)
    assert radii(still, "px4") == {0.10}


def test_each_autopilot_gets_the_camera_and_yaw_items_it_executes(demo) -> None:
    config, georef = demo
    path = read_path_csv(SMALL_PATH)
    px4 = [int(i.command) for i in build_mission(path, config.vehicle, georef, "px4").items]
    ap = build_mission(path, config.vehicle, georef, "ardupilot").items
    # PX4: yaw in the waypoint, the image after it (after its hold).
    assert px4 == [22, 16, 2000, 16, 2000, 16, 2000, 16, 2000, 21]
    # ArduPilot: the yaw as CONDITION_YAW before the waypoint (flown on the way there),
    # the camera right after it: ArduPilot runs DO items once the waypoint (and its hold)
    # is complete.
    assert [int(i.command) for i in ap] == [22] + [115, 16, 115, 203, 16] * 4 + [21]
    assert ap[2].params[0] == 1.0  # the hold
    # Cloud yaw -90 deg (looking along -y) in an ENU cloud is a bearing of 180 deg.
    assert ap[1].params[0] == pytest.approx(180.0, abs=1e-3)
    assert ap[4].params[4] == 1.0  # shoot
    # ... then the same pose again, held for the whole turn from the previous row's yaw
    # (0 to -90 deg at 45 deg/s: 2 s, plus half a second, in whole seconds)
    stay = ap[5]
    assert stay.command == Command.NAV_WAYPOINT and stay.params[4:7] == ap[2].params[4:7]
    assert stay.params[0] == 3.0


def test_geojson_shows_the_path_captures_home_and_fence(demo) -> None:
    config, georef = demo
    path = read_path_csv(SMALL_PATH)
    fence = (np.array([8.0, 4.0, 0.5]), np.array([16.0, 10.0, 12.0]))
    document = json.loads(export_text("geojson", path, config.vehicle, georef, "px4", fence))
    kinds = [f["geometry"]["type"] for f in document["features"]]
    assert kinds == ["LineString"] + ["Point"] * (len(path.captures) + 1) + ["Polygon"]
    line = document["features"][0]["geometry"]["coordinates"]
    lla = georef.to_wgs84(np.array([path.rows[0].position_m]))[0]
    assert line[0][:2] == pytest.approx([lla[1], lla[0]], abs=1e-9)  # [lon, lat]
    ring = document["features"][-1]["geometry"]["coordinates"][0]
    assert len(ring) == 5 and ring[0] == ring[-1]
    # The fence is the flight volume grown by the margin: 9 m x 7 m at 0.5 m.
    corners = georef.from_wgs84(np.array([[lat, lon, 219.0] for lon, lat in ring[:4]]))
    extent = corners.max(axis=0) - corners.min(axis=0)
    margin = config.vehicle.geofence_margin_m
    assert extent[:2] == pytest.approx([8 + 2 * margin, 6 + 2 * margin], abs=MM)


def test_plan_round_trips_through_format_and_parse(demo) -> None:
    config, georef = demo
    plan = build_mission(read_path_csv(SMALL_PATH), config.vehicle, georef, "ardupilot",
                         (np.zeros(3), np.ones(3) * 10))
    again, _ = parse_plan(format_plan(plan), "x.plan")
    assert again.home_lla == plan.home_lla and again.fence_latlon == plan.fence_latlon
    assert again.autopilot == "ardupilot"
    for a, b in zip(plan.items, again.items, strict=True):
        assert (a.command, a.frame) == (b.command, b.frame)
        assert np.allclose(a.params, b.params, equal_nan=True)
    wpl, _ = parse_waypoints(format_waypoints(plan), "x.waypoints")
    assert len(wpl.items) == len(plan.items)


# ------------------------------------------------------------------ the CLIs


def run_module(*args: str) -> subprocess.CompletedProcess:
    """``python ARGS`` from the repository root, with it on the path."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          timeout=120, check=False, cwd=ROOT)


def test_convert_mission_and_check_mission_on_the_files(tmp_path: Path) -> None:
    csv = tmp_path / "path.csv"
    csv.write_text(SMALL_PATH.read_text())
    run = run_module("-m", "mission.convert_cli", str(csv), "--config", str(DEMO), "--to", "plan",
               "--autopilot", "ardupilot")
    assert run.returncode == 0, run.stderr
    assert "no geofence" in run.stdout
    plan = tmp_path / "path.plan"
    check = run_module("-m", "mission.cli", str(plan), "--config", str(DEMO), "--json")
    assert check.returncode == 0, check.stdout + check.stderr
    assert json.loads(check.stdout)["fit_to_fly"]
    back = tmp_path / "back.csv"
    run = run_module("-m", "mission.convert_cli", str(plan), "--config", str(DEMO), "--to", "csv",
               "--out", str(back))
    assert run.returncode == 0, run.stderr
    _same_path(read_path_csv(SMALL_PATH), read_path_csv(back))


def no_georef_mission(tmp_path: Path) -> Path:
    """The demo mission file without its georef section, in ``tmp_path``."""
    text = DEMO.read_text()
    mission = tmp_path / "nogeo.yaml"
    configs = ROOT / "configs"
    mission.write_text(text.split("georef:")[0].replace("camera.yaml", str(configs / "camera.yaml"))
                       .replace("planner.yaml", str(configs / "planner.yaml"))
                       .replace("vehicle.yaml", str(configs / "vehicle.yaml")))
    return mission


def test_exports_without_a_georef_refuse_in_one_line(tmp_path: Path) -> None:
    mission = no_georef_mission(tmp_path)
    run = run_module("-m", "mission.convert_cli", str(SMALL_PATH), "--config", str(mission), "--to",
               "geojson", "--out", str(tmp_path / "x.geojson"))
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "needs WGS-84 coordinates" in run.stderr
    assert "'georef'" in run.stderr and str(mission) in run.stderr
    assert not (tmp_path / "x.geojson").exists() and list(tmp_path.iterdir()) == [mission]
    run = run_module("-m", "mission.cli", str(QGC / "simple_square.plan"), "--config", str(mission))
    assert run.returncode == 2 and "needs WGS-84 coordinates" in run.stderr


def test_check_mission_refuses_an_unsupported_plan_with_exit_2() -> None:
    run = run_module("-m", "mission.cli", str(QGC / "PX4SITL-PX4-MultiRotor.plan"), "--config",
               str(DEMO))
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "item 3 (doJumpId 3)" in run.stderr and "DO_CHANGE_SPEED" in run.stderr


PITCHED_PATH = ROOT / "tests/integration/data/pitched_path.csv"


def test_a_pitched_path_gets_the_gimbal_items_each_autopilot_executes(demo) -> None:
    config, georef = demo
    path = read_path_csv(PITCHED_PATH)  # captures at rows 1-4: -0.3, 0.2, -0.6, 0 rad
    px4 = build_mission(path, config.vehicle, georef, "px4").items
    # PX4: the navigator takes gimbal control once (-2: the autopilot itself), then a
    # PITCHYAW before each capture row's waypoint (run once the previous row is done)
    assert [int(i.command) for i in px4] == ([22, 1001] + [1000, 16, 2000] * 4 + [21])
    assert px4[1].params[:4] == (-2.0, -2.0, -1.0, -1.0)
    pitchyaw = [i for i in px4 if i.command == Command.DO_GIMBAL_MANAGER_PITCHYAW]
    assert [p.params[0] for p in pitchyaw] == pytest.approx(
        [math.degrees(v) for v in (-0.3, 0.2, -0.6, 0.0)])
    assert all(p.params[4] == 8.0 and p.params[1] == 0.0 for p in pitchyaw)  # PITCH_LOCK
    # ArduPilot: DO_MOUNT_CONTROL (float degrees; AP_Mission keeps a PITCHYAW's pitch as
    # whole degrees) before the yaw and waypoint of each capture row
    ap = build_mission(path, config.vehicle, georef, "ardupilot").items
    assert [int(i.command) for i in ap] == [22] + [205, 115, 16, 115, 203, 16] * 4 + [21]
    mounts = [i for i in ap if i.command == Command.DO_MOUNT_CONTROL]
    assert mounts[0].params == pytest.approx((-17.188733853924695, 0, 0, 0, 0, 0, 2.0))
    assert all(math.isfinite(v) for i in ap for v in i.params if i.command == 205)
    # a level path gets none (it flies exactly as before)
    level = build_mission(read_path_csv(SMALL_PATH), config.vehicle, georef, "px4").items
    assert not [i for i in level if i.command in (1000, 1001, 205)]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_the_exports_keep_the_pitch(tmp_path: Path, demo, autopilot: str) -> None:
    config, georef = demo
    path = read_path_csv(PITCHED_PATH)
    for kind, name in (("plan", "m.plan"), ("waypoints", "m.waypoints")):
        out = tmp_path / name
        out.write_text(export_text(kind, path, config.vehicle, georef, autopilot, None))
        back = read_mission_file(out, georef)
        _same_path(path, back)
        assert [r.pitch_rad for r in back.rows] == pytest.approx(
            [r.pitch_rad for r in path.rows], abs=1e-6)


def test_tolerance_m_survives_path_csv_to_plan_and_back(demo, tmp_path: Path) -> None:
    """path.csv's tolerance_m rides in each camera item's "uavCapture" key (no MAVLink
    param holds it); a capture without one stays without one, on both autopilots."""
    rows = SMALL_PATH.read_text().splitlines()
    tolerances = ["", "0.1234", "", "0.35", "0.09"]  # row 0 and row 2's capture: none
    csv = tmp_path / "path.csv"
    csv.write_text("\n".join([rows[0] + ",tolerance_m"]
                             + [f"{r},{t}" for r, t in zip(rows[1:], tolerances, strict=True)])
                   + "\n")
    path = read_path_csv(csv)
    want = [r.tolerance_m for r in path.rows]
    assert want == [None, 0.1234, None, 0.35, 0.09]
    for autopilot in ("px4", "ardupilot"):
        run = run_module("-m", "mission.convert_cli", str(csv), "--config", str(DEMO), "--to",
                         "plan", "--autopilot", autopilot, "--out", str(tmp_path / "m.plan"))
        assert run.returncode == 0, run.stderr
        document = json.loads((tmp_path / "m.plan").read_text())
        extras = [i.get("uavCapture") for i in document["mission"]["items"]
                  if i["command"] in (Command.IMAGE_START_CAPTURE, Command.DO_DIGICAM_CONTROL)]
        assert extras == [{"tolerance_m": 0.1234}, None, {"tolerance_m": 0.35},
                          {"tolerance_m": 0.09}]
        back = tmp_path / f"back_{autopilot}.csv"
        run = run_module("-m", "mission.convert_cli", str(tmp_path / "m.plan"), "--config",
                         str(DEMO), "--to", "csv", "--out", str(back))
        assert run.returncode == 0, run.stderr
        assert [r.tolerance_m for r in read_path_csv(back).rows] == want
    camera = next(i for i, item in enumerate(document["mission"]["items"])
                  if item["command"] == Command.DO_DIGICAM_CONTROL)
    document["mission"]["items"][camera]["uavCapture"] = {"tolerance_m": -1}
    with pytest.raises(InputError, match=rf"item {camera + 1} .*uavCapture.tolerance_m.*"
                                         "positive"):
        parse_plan(json.dumps(document), "bad.plan")
