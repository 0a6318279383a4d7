"""sim-vehicle's mission protocol and mission engine, driven by MAVSDK's mission_raw plugin.

MAVSDK (a client nobody here wrote) imports our exported .plan and .waypoints with its own
parsers, uploads them to sim-vehicle, downloads them back, and flies them in PX4's MISSION
and ArduPilot's AUTO mode, through a 10 s link outage. Where the vehicle was when each
image was taken is read from the simulator's own state log.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from mission.config import load_mission_config
from mission.export import export_text
from mission.frames import Alignment, CloudPose, wrap_pi
from mission.georef import Georef
from mission.items import MissionItem, MissionPlan, mission_path
from mission.path import read_path_csv
from mission.qgc_plan import parse_plan
from mission.qgc_wpl import parse_waypoints
from tests.integration.conftest import ROOT, free_udp_port, read_jsonl, start_sim
from tests.integration.test_sim_mavsdk import _connect, _poll

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action, ActionError  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw, MissionRawError  # noqa: E402
from mavsdk.plugins.param import Param  # noqa: E402

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 120.0
SPEEDUP = 5.0
DEMO = ROOT / "configs/demo.yaml"
SMALL_PATH = ROOT / "tests/integration/data/small_path.csv"
POSITION_TOLERANCE_M = 0.15
YAW_TOLERANCE_RAD = math.radians(3.0)


@pytest.fixture(scope="module")
def demo():
    config = load_mission_config(DEMO)
    return config, Georef.from_config(config.georef, "demo")


def _export(tmp_path: Path, demo, fmt: str, autopilot: str) -> Path:
    config, georef = demo
    out = tmp_path / f"mission.{fmt}"
    out.write_text(export_text(fmt, read_path_csv(SMALL_PATH), config.vehicle, georef,
                               autopilot, None))
    return out


def _ours(item: MissionItem) -> tuple:
    p = item.params
    return (int(item.command), int(item.frame), p[0], p[1], p[2], p[3], p[4], p[5], p[6])


def _theirs(item) -> tuple:
    """A MAVSDK raw item as (command, frame, params 1-4, lat, lon, alt) like ours."""
    x, y = item.x, item.y
    if item.frame in (0, 3, 5, 6):  # positions: degE7
        x, y = x / 1e7, y / 1e7
    return (item.command, item.frame, item.param1, item.param2, item.param3, item.param4,
            x, y, item.z)


def _assert_same_items(ours: list[tuple], theirs: list[tuple]) -> None:
    assert len(ours) == len(theirs)
    for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert a[:2] == b[:2], f"item {i}"
        for k in range(2, 6):
            assert (math.isnan(a[k]) and math.isnan(b[k])) or abs(a[k] - b[k]) < 1e-4, \
                f"item {i} param{k - 1}: {a[k]} != {b[k]}"
        if a[0] in (16, 21, 22):
            assert abs(a[6] - b[6]) < 1e-7 and abs(a[7] - b[7]) < 1e-7, f"item {i} lat/lon"
            assert abs(a[8] - b[8]) < 0.01, f"item {i} alt"


def _as_plan(raw_items, home: tuple[float, float, float], autopilot: str) -> MissionPlan:
    items = []
    for it in raw_items:
        t = _theirs(it)
        items.append(MissionItem(t[0], t[1], tuple(float(v) for v in t[2:])))
    return MissionPlan(home_lla=home, items=tuple(items), autopilot=autopilot)


def _assert_same_path(a, b) -> None:
    assert len(a.rows) == len(b.rows)
    for ra, rb in zip(a.rows, b.rows, strict=True):
        assert math.dist(ra.position_m, rb.position_m) < 0.01
        assert abs(wrap_pi(ra.yaw_rad - rb.yaw_rad)) < 1e-5
        assert (ra.hold_s, ra.capture) == (rb.hold_s, rb.capture)


def test_px4_plan_round_trip_through_mavsdk_and_the_vehicle(tmp_path: Path, demo) -> None:
    """path.csv -> .plan -> MAVSDK import -> upload -> download -> compare (1e-7 deg, 1 cm)."""
    _, georef = demo
    plan_file = _export(tmp_path, demo, "plan", "px4")
    ours, _ = parse_plan(plan_file.read_text(), str(plan_file))
    port = free_udp_port()
    with start_sim(["--link", f"udpout:127.0.0.1:{port}", "--speedup", str(SPEEDUP),
                    "--estimate-delay", "1"]):
        drone, system = _connect(port)
        try:
            raw = MissionRaw(system)
            imported = raw.import_qgroundcontrol_mission(str(plan_file))
            _assert_same_items([_ours(i) for i in ours.items],
                               [_theirs(i) for i in imported.mission_items])
            raw.upload_mission(imported.mission_items)
            downloaded = raw.download_mission()
            _assert_same_items([_ours(i) for i in ours.items],
                               [_theirs(i) for i in downloaded])
            back = mission_path(_as_plan(downloaded, ours.home_lla, "px4"), georef, "vehicle")
            _assert_same_path(read_path_csv(SMALL_PATH), back)
            # A mission the vehicle cannot fly is refused and the stored one survives.
            bad = list(imported.mission_items)
            bad[2] = type(bad[2])(bad[2].seq, 2, 115, 0, 1, 90.0, 10.0, 0.0, 0.0, 0, 0,
                                  0.0, 0)  # CONDITION_YAW: not in PX4's mission
            with pytest.raises(MissionRawError):
                raw.upload_mission(bad)
            assert [_theirs(i) for i in raw.download_mission()][2][0] == 2000
            raw.clear_mission()
            assert raw.download_mission() == []
        finally:
            drone.destroy()


def _import_waypoints(raw: MissionRaw, file: Path) -> list:
    """MAVSDK's import of a .waypoints for ArduPilot, without the duplicated home.

    MAVSDK puts its own home placeholder at seq 0 and also keeps the file's line 0 (home)
    as seq 1; only one home belongs in an ArduPilot mission.
    """
    items = list(raw.import_mission_planner_mission(str(file)).mission_items)
    if len(items) > 1 and items[1].command == 16 and items[1].frame == 0:
        items = items[:1] + items[2:]
    cls = type(items[0])
    return [cls(i, it.frame, it.command, it.current, it.autocontinue, it.param1, it.param2,
                it.param3, it.param4, it.x, it.y, it.z, it.mission_type)
            for i, it in enumerate(items)]


def test_ardupilot_waypoints_round_trip_home_in_seq_0(tmp_path: Path, demo) -> None:
    _, georef = demo
    wpl = _export(tmp_path, demo, "waypoints", "ardupilot")
    ours, _ = parse_waypoints(wpl.read_text(), str(wpl))
    port = free_udp_port()
    with start_sim(["--link", f"udpout:127.0.0.1:{port}", "--speedup", str(SPEEDUP),
                    "--estimate-delay", "1", "--autopilot", "ardupilot"]):
        drone, system = _connect(port)
        try:
            raw = MissionRaw(system)
            raw.upload_mission(_import_waypoints(raw, wpl))
            downloaded = raw.download_mission()
            # Seq 0 is ArduPilot's home; the mission follows it unchanged.
            assert downloaded[0].command == 16 and downloaded[0].frame == 0
            _assert_same_items([_ours(i) for i in ours.items],
                               [_theirs(i) for i in downloaded[1:]])
            back = mission_path(_as_plan(downloaded[1:], ours.home_lla, "ardupilot"), georef,
                                "vehicle")
            _assert_same_path(read_path_csv(SMALL_PATH), back)
        finally:
            drone.destroy()


def _arm_when_ready(action: Action) -> None:
    """Arm, retrying while the position estimate is not ready (sim time 1 s)."""
    deadline = time.monotonic() + 10.0
    while True:
        try:
            action.arm()
            return
        except ActionError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def _assert_flown(log: Path) -> None:
    """Every capture row photographed once, at its pose, and the vehicle landed (sim truth)."""
    config = load_mission_config(DEMO)
    path = read_path_csv(SMALL_PATH)
    align = Alignment.for_path(path.rows[0].position_m, config.vehicle.takeoff_height_m, None,
                               config.vehicle.heading_rad)
    records = read_jsonl(log)
    shots = [r for r in records if r["kind"] == "capture" and r["result"] == 1]
    assert len(shots) == len(path.captures)
    for row_index, shot in zip(path.captures, shots, strict=True):
        row = path.rows[row_index]
        want = align.to_ned(CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad))
        error_m = math.dist((shot["north_m"], shot["east_m"], shot["down_m"]),
                            (want.north_m, want.east_m, want.down_m))
        assert error_m < POSITION_TOLERANCE_M, f"row {row_index}: {error_m:.3f} m off"
        assert abs(wrap_pi(shot["yaw_rad"] - want.yaw_rad)) < YAW_TOLERANCE_RAD
    states = [r for r in records if r["kind"] == "state"]
    assert states[-1]["on_ground"] and not states[-1]["armed"]
    last = path.rows[-1]  # NAV_LAND at the last row
    want = align.to_ned(CloudPose(last.x_m, last.y_m, last.z_m, last.yaw_rad))
    assert np.hypot(states[-1]["north_m"] - want.north_m,
                    states[-1]["east_m"] - want.east_m) < 0.3


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mavsdk_flies_the_mission_through_a_10_s_outage(tmp_path: Path, demo,
                                                        autopilot: str) -> None:
    fmt = "plan" if autopilot == "px4" else "waypoints"
    file = _export(tmp_path, demo, fmt, autopilot)
    log = tmp_path / "state.jsonl"
    port = free_udp_port()
    # The outage starts 12 s (simulated) after boot, in the middle of the captures.
    # --ideal: the mission engine's poses are checked to POSITION_TOLERANCE_M on the truth;
    # with PX4-like wander its engine (as PX4's, NAV_ACC_RAD) waits for the estimate to
    # wander into the acceptance radius and shoots wherever the hold has drifted to.
    args = ["--link", f"udpout:127.0.0.1:{port}", "--speedup", str(SPEEDUP),
            "--estimate-delay", "1", "--autopilot", autopilot, "--state-log", str(log),
            "--state-log-rate", "20", "--outage", "14:10", "--ideal"]
    with start_sim(args):
        drone, system = _connect(port)
        try:
            raw, action = MissionRaw(system), Action(system)
            if autopilot == "ardupilot":
                param = Param(system)
                param.set_param_int("FS_OPTIONS", 2)  # continue AUTO on GCS loss
                param.set_param_float("WPNAV_RADIUS", 10.0)  # cm: reach each pose closely
                items = _import_waypoints(raw, file)
            else:
                # a waypoint's height acceptance, 0.8 m at factory: the .plan's 0.2 m
                Param(system).set_param_float("NAV_MC_ALT_RAD", 0.2)
                items = raw.import_qgroundcontrol_mission(str(file)).mission_items
            raw.upload_mission(items)
            _arm_when_ready(action)
            raw.start_mission()
            # Outage included, the vehicle finishes alone; MAVSDK reconnects after it.
            assert _poll(lambda: any(r.get("event") == "mission_complete"
                                     for r in read_jsonl(log)), 80.0), "mission not complete"
            assert _poll(lambda: (s := [r for r in read_jsonl(log) if r["kind"] == "state"])
                         and not s[-1]["armed"], 20.0), "not landed and disarmed"
        finally:
            drone.destroy()
    records = read_jsonl(log)
    reached = [r for r in records if r.get("event") == "mission_item"]
    assert reached, "the mission engine ran"
    outage = [r for r in records if r["kind"] == "state" and 14.0 <= r["t_s"] < 24.0]
    assert any(not r["on_ground"] and r["mode"] in ("MISSION", "AUTO") for r in outage), \
        "the vehicle flew its mission during the outage"
    _assert_flown(log)
