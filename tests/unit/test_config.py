"""The one YAML loader: good files load, every bad file is a one-line ConfigError."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mission.config import (
    Camera,
    MissionConfig,
    PlannerParams,
    VehicleConfig,
    load_camera,
    load_mission_config,
    load_planner_params,
    load_vehicle,
    load_vehicle_or_mission,
    load_vehicle_or_mission_config,
)
from mission.errors import ConfigError, UserError

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"


def _yaml(name: str) -> dict:
    return yaml.safe_load((CONFIGS / name).read_text())


def _write(tmp_path: Path, name: str, data: object) -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def test_good_files_load_with_units_converted() -> None:
    cam = load_camera(CONFIGS / "camera.yaml")
    assert isinstance(cam, Camera)
    assert cam.hfov_rad == pytest.approx(math.radians(30.0))
    # focal length follows from the sensor width: (w/2) / tan(hfov/2)
    assert cam.focal_length_m == pytest.approx(0.0066 / math.tan(math.radians(15.0)))
    planner = load_planner_params(CONFIGS / "planner.yaml")
    assert planner.max_view_angle_rad == pytest.approx(math.radians(20.0))
    vehicle = load_vehicle(CONFIGS / "vehicle.yaml")
    assert vehicle.settle_yaw_rad == pytest.approx(math.radians(2.0))
    assert vehicle.heading_rad == 0.0
    # a field that is itself _deg (latitude) keeps its degrees
    assert vehicle.home_lat_deg == pytest.approx(49.5938)
    assert vehicle.home_lon_deg == pytest.approx(17.2509)


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.name)
def test_every_config_file_loads(path: Path) -> None:
    data = yaml.safe_load(path.read_text())
    loaders = {"camera.yaml": load_camera, "planner.yaml": load_planner_params,
               "vehicle.yaml": load_vehicle}
    kind = path.name.split("_")[0].removesuffix(".yaml") + ".yaml"  # camera_gimbal.yaml
    if kind in loaders:
        loaded = loaders[kind](path)
    elif isinstance(data, dict) and "vehicle" in data and "box" in data:
        loaded = load_mission_config(path)
        assert isinstance(loaded, MissionConfig)
        assert isinstance(load_vehicle_or_mission(path), VehicleConfig)
    else:
        pytest.fail(f"{path.name}: a config file no test knows how to load")
    assert loaded is not None


def test_mission_and_vehicle_both_accepted() -> None:
    assert isinstance(load_vehicle_or_mission_config(CONFIGS / "demo.yaml"), MissionConfig)
    assert isinstance(load_vehicle_or_mission_config(CONFIGS / "vehicle.yaml"), VehicleConfig)
    mission = load_mission_config(CONFIGS / "demo.yaml")
    assert isinstance(mission.planner, PlannerParams)
    assert mission.cloud_path.name == "church.ply"


def _bad_vehicle(tmp_path: Path, **changes: object) -> Path:
    data = _yaml("vehicle.yaml")
    for key, value in changes.items():
        if value is _DROP:
            del data[key]
        else:
            data[key] = value
    return _write(tmp_path, "vehicle.yaml", data)


_DROP = object()

BAD_VEHICLES = {
    "unknown key": ({"max_sped_h_m_s": 1.0}, "unknown key 'max_sped_h_m_s'"),
    "missing key": ({"max_accel_m_s2": _DROP}, "missing key 'max_accel_m_s2'"),
    "wrong type": ({"max_accel_m_s2": "fast"}, "key 'max_accel_m_s2': expected a number"),
    "bool is no number": ({"hold_s": True}, "key 'hold_s': expected a number"),
    "float for int": ({"capture_retries": 1.5}, "key 'capture_retries': expected a whole"),
    "out of range": ({"setpoint_rate_hz": 100}, "key 'setpoint_rate_hz': 100 is out of range"),
    "open bound": ({"max_accel_m_s2": 0}, "key 'max_accel_m_s2': 0 is out of range (0"),
    "null": ({"max_accel_m_s2": None}, "key 'max_accel_m_s2': must not be null"),
    "bad choice": ({"end_action": "crash"}, "key 'end_action': expected one of land, hover"),
    "bad vec3": ({"origin_m": [1, 2]}, "key 'origin_m': expected a list of three"),
    "inf": ({"hold_s": float("inf")}, "key 'hold_s': must be finite"),
    "deg range": ({"settle_yaw_deg": 181}, "key 'settle_yaw_deg': 181 is out of range"),
    "latitude range": ({"home_lat_deg": 91}, "key 'home_lat_deg': 91 is out of range"),
    "guided timeout under 4 setpoint periods": (
        {"setpoint_rate_hz": 10.0, "guided_timeout_s": 0.25},
        "key 'guided_timeout_s': 0.25 s is under 4 periods of setpoint_rate_hz 10 (0.4 s)"),
}


@pytest.mark.parametrize("case", BAD_VEHICLES, ids=list(BAD_VEHICLES))
def test_bad_vehicle_names_file_and_key(tmp_path: Path, case: str) -> None:
    changes, expected = BAD_VEHICLES[case]
    path = _bad_vehicle(tmp_path, **changes)
    with pytest.raises(ConfigError) as info:
        load_vehicle(path)
    message = str(info.value)
    assert str(path) in message
    assert expected in message
    assert "\n" not in message


def test_guided_timeout_against_the_setpoint_rate(tmp_path: Path) -> None:
    """Worked numbers: 4 periods are 0.2 s at 20 Hz (the default 0.25 s passes), 0.4 s
    at 10 Hz, 0.8 s at 5 Hz; the rule is off when nothing would be propagated."""
    assert load_vehicle(_bad_vehicle(tmp_path, setpoint_rate_hz=20.0,
                                     guided_timeout_s=0.2)).guided_timeout_s == 0.2
    assert load_vehicle(_bad_vehicle(tmp_path, setpoint_rate_hz=10.0,
                                     guided_timeout_s=0.4)).setpoint_rate_hz == 10.0
    with pytest.raises(ConfigError, match=r"0.7 s is under 4 periods of setpoint_rate_hz 5 "
                                          r"\(0.8 s\)"):
        load_vehicle(_bad_vehicle(tmp_path, setpoint_rate_hz=5.0, guided_timeout_s=0.7))
    for relaxed in ({"setpoint_feed_forward": "none"}, {"guided_timeout_s": None}):
        loaded = load_vehicle(_bad_vehicle(tmp_path, setpoint_rate_hz=5.0, **relaxed))
        assert loaded.setpoint_rate_hz == 5.0
    with pytest.raises(ConfigError, match="guided_timeout_s"):
        load_vehicle_or_mission(_bad_vehicle(tmp_path, setpoint_rate_hz=5.0))


def test_deg_keys_convert_and_keep_degrees_in_messages(tmp_path: Path) -> None:
    path = _bad_vehicle(tmp_path, heading_deg=90.0)
    assert load_vehicle(path).heading_rad == pytest.approx(math.pi / 2)
    path = _bad_vehicle(tmp_path, heading_deg=400.0)
    with pytest.raises(ConfigError, match=r"'heading_deg': 400.0 is out of range \[-360, 360\]"):
        load_vehicle(path)


@pytest.mark.parametrize(("text", "expected"), [
    ("a: [1, 2\n", "line"),
    ("- 1\n- 2\n", "expected a mapping of keys, got list"),
    ("", "expected a mapping of keys, got NoneType"),
    ("just text\n", "expected a mapping of keys, got str"),
])
def test_bad_yaml_and_not_a_mapping(tmp_path: Path, text: str, expected: str) -> None:
    path = _write(tmp_path, "vehicle.yaml", text)
    with pytest.raises(ConfigError, match=expected) as info:
        load_vehicle(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_vehicle(tmp_path / "nope.yaml")


@pytest.mark.parametrize(("changes", "expected"), [
    ({"focal_length_m": 0.025}, "give exactly one of 'hfov_deg' and 'focal_length_m'"),
    ({"hfov_deg": None}, "give exactly one of 'hfov_deg' and 'focal_length_m'"),
])
def test_camera_needs_exactly_one_of_hfov_and_focal_length(tmp_path: Path, changes: dict,
                                                           expected: str) -> None:
    data = {**_yaml("camera.yaml"), **changes}
    path = _write(tmp_path, "camera.yaml", data)
    with pytest.raises(ConfigError, match=expected) as info:
        load_camera(path)
    assert str(path) in str(info.value)


def test_gimbal_pitch_range(tmp_path: Path) -> None:
    assert not load_camera(CONFIGS / "camera.yaml").pitches
    data = {**_yaml("camera.yaml"), "gimbal_pitch_min_deg": -90, "gimbal_pitch_max_deg": 30}
    cam = load_camera(_write(tmp_path, "camera.yaml", data))
    assert cam.pitches and cam.gimbal_pitch_min_rad == pytest.approx(-math.pi / 2)
    assert cam.gimbal_pitch_max_rad == pytest.approx(math.radians(30))
    data = {**data, "gimbal_pitch_min_deg": 10, "gimbal_pitch_max_deg": -10}
    with pytest.raises(ConfigError, match=r"camera.yaml: key 'gimbal_pitch_min_deg': 10 is "
                                          r"above 'gimbal_pitch_max_deg' -10") as info:
        load_camera(_write(tmp_path, "camera.yaml", data))
    assert "\n" not in str(info.value)
    data = {**data, "gimbal_pitch_min_deg": -100}
    with pytest.raises(ConfigError, match=r"'gimbal_pitch_min_deg': -100 is out of range"):
        load_camera(_write(tmp_path, "camera.yaml", data))


def test_camera_from_focal_length(tmp_path: Path) -> None:
    data = {**_yaml("camera.yaml"), "hfov_deg": None, "focal_length_m": 0.0066}
    cam = load_camera(_write(tmp_path, "camera.yaml", data))
    assert cam.hfov_rad == pytest.approx(math.pi / 2)  # w/2 = f: 45 deg each side


def test_planner_cross_field_checks(tmp_path: Path) -> None:
    data = {**_yaml("planner.yaml"), "min_distance_m": 7.0}
    with pytest.raises(ConfigError, match="min_distance_m <= desired_distance_m"):
        load_planner_params(_write(tmp_path, "planner.yaml", data))
    data = {**_yaml("planner.yaml"), "flight_volume_min_m": [0, 0, 0]}
    with pytest.raises(ConfigError, match="both flight_volume_min_m and"):
        load_planner_params(_write(tmp_path, "planner.yaml", data))


def _mission(tmp_path: Path, **changes: object) -> Path:
    for name in ("camera.yaml", "planner.yaml", "vehicle.yaml"):
        (tmp_path / name).write_text((CONFIGS / name).read_text())
    data = {**_yaml("demo.yaml"), **changes}
    return _write(tmp_path, "mission.yaml", data)


@pytest.mark.parametrize(("changes", "expected"), [
    ({"extra": 1}, "unknown key 'extra'"),
    ({"box": {"min_m": [0, 0, 0], "max_m": [0, 1, 1]}}, "box: min_m must be below max_m"),
    ({"box": {"min_m": [0, 0, 0]}}, "box: missing key 'max_m'"),
    ({"cloud": {"path": "x.ply", "up_axis": "up"}}, "cloud: key 'up_axis': expected one of"),
    ({"camera": 3}, "key 'camera': expected a file path"),
    ({"vehicle": "missing.yaml"}, "missing.yaml: cannot read"),
])
def test_bad_mission_files(tmp_path: Path, changes: dict, expected: str) -> None:
    path = _mission(tmp_path, **changes)
    with pytest.raises(ConfigError, match=expected) as info:
        load_mission_config(path)
    assert "\n" not in str(info.value)


def test_mission_box_yaw_converted(tmp_path: Path) -> None:
    path = _mission(tmp_path, box={"min_m": [0, 0, 0], "max_m": [1, 1, 1], "yaw_deg": 90})
    assert load_mission_config(path).box.yaw_rad == pytest.approx(math.pi / 2)


def test_config_errors_are_user_errors() -> None:
    assert issubclass(ConfigError, UserError) and issubclass(ConfigError, ValueError)


def test_cli_bad_config_exits_2_without_traceback(tmp_path: Path) -> None:
    path_csv = tmp_path / "path.csv"
    path_csv.write_text("x,y,z,yaw,hold_s,capture\n0,0,1.5,0,0,0\n1,0,1.5,0,1,1\n")
    bad = _bad_vehicle(tmp_path, max_accel_m_s2="fast")
    result = subprocess.run([sys.executable, "-m", "mission.cli", str(path_csv), "--config",
                             str(bad)], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("check-mission: error: ")
    assert f"{bad}: key 'max_accel_m_s2'" in lines[0]
