"""Georeference: the worked examples of docs/frames.md, against closed-form oracles.

The oracles are written here independently of pyproj: WGS-84 geodetic -> ECEF in closed
form, the ENU rotation matrix, and the UTM northing on the central meridian as 0.9996
times the meridian arc (numerically integrated). Everything agrees to a millimetre.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from mission.cloud import read_cloud
from mission.config import CloudSource, ConfigError, Georeference, load_mission_config
from mission.errors import InputError
from mission.georef import Georef

ROOT = Path(__file__).resolve().parents[2]
A_M, F = 6378137.0, 1 / 298.257223563  # WGS-84
E2 = F * (2 - F)
SITE = (49.5938, 17.2509, 219.0)  # the thesis's site (Olomouc), ellipsoidal height
MM = 1e-3


def _ecef(lat_deg: float, lon_deg: float, h_m: float) -> np.ndarray:
    p, lam = math.radians(lat_deg), math.radians(lon_deg)
    n = A_M / math.sqrt(1 - E2 * math.sin(p) ** 2)
    return np.array([(n + h_m) * math.cos(p) * math.cos(lam),
                     (n + h_m) * math.cos(p) * math.sin(lam),
                     (n * (1 - E2) + h_m) * math.sin(p)])


def _enu_rows(lat_deg: float, lon_deg: float) -> np.ndarray:
    p, lam = math.radians(lat_deg), math.radians(lon_deg)
    return np.array([[-math.sin(lam), math.cos(lam), 0.0],
                     [-math.sin(p) * math.cos(lam), -math.sin(p) * math.sin(lam), math.cos(p)],
                     [math.cos(p) * math.cos(lam), math.cos(p) * math.sin(lam), math.sin(p)]])


ORIGIN_ECEF = _ecef(*SITE)
ORIGIN_ECEF_LIST = [float(v) for v in ORIGIN_ECEF]
POINT_ENU = np.array([30.0, 40.0, 10.0])  # 30 m east, 40 m north, 10 m up of the site
POINT_ECEF = ORIGIN_ECEF + _enu_rows(*SITE[:2]).T @ POINT_ENU


def _geocentric() -> Georef:
    return Georef.from_config(Georeference(crs="EPSG:4978", crs_origin=tuple(ORIGIN_ECEF),
                                           altitude_datum="ellipsoid"), "test")


def test_worked_example_numbers() -> None:
    # The numbers quoted in docs/frames.md.
    assert ORIGIN_ECEF == pytest.approx([3956162.703, 1228489.307, 4833792.439], abs=MM)
    assert POINT_ECEF == pytest.approx([3956130.908, 1228510.847, 4833825.982], abs=MM)


def test_ecef_point_to_local_enu_to_wgs84_and_back() -> None:
    geo = _geocentric()
    assert geo.origin_lla == pytest.approx(SITE, abs=1e-9)
    local = geo.crs_to_cloud(POINT_ECEF[None], "test")
    assert local[0] == pytest.approx(POINT_ENU, abs=MM)
    lla = geo.to_wgs84(local)[0]
    assert lla[:2] == pytest.approx([49.59415963, 17.25131494], abs=1e-8)
    assert lla[2] == pytest.approx(229.0002, abs=MM)  # 0.2 mm of Earth curvature over 50 m
    assert _ecef(*lla) == pytest.approx(POINT_ECEF, abs=MM)  # the closed form agrees
    assert geo.from_wgs84(lla[None])[0] == pytest.approx(POINT_ENU, abs=MM)
    assert geo.cloud_to_crs(local)[0] == pytest.approx(POINT_ECEF, abs=MM)


def _meridian_arc_m(lat_deg: float) -> float:
    def integrand(p: float) -> float:
        return A_M * (1 - E2) / (1 - E2 * math.sin(p) ** 2) ** 1.5
    return quad(integrand, 0.0, math.radians(lat_deg), epsabs=1e-6)[0]


def test_utm_northing_on_the_central_meridian() -> None:
    # Zone 33N's central meridian is 15 E: easting 500 000 m, northing 0.9996 M(lat).
    origin = (500000.0, round(0.9996 * _meridian_arc_m(SITE[0]), 4), SITE[2])
    geo = Georef.from_config(Georeference(crs="EPSG:32633", crs_origin=origin,
                                          altitude_datum="ellipsoid"), "test")
    assert geo.origin_lla[0] == pytest.approx(SITE[0], abs=1e-8)  # 1e-8 deg ~ 1 mm
    assert geo.origin_lla[1] == pytest.approx(15.0, abs=1e-9)


def test_the_same_point_in_utm_and_in_ecef_lands_on_the_same_local_point() -> None:
    utm_origin = (662663.841, 5495902.723, 219.0)  # the site in EPSG:32633
    utm_point = (662692.628, 5495943.598, 229.0002)  # the point 30 E, 40 N, 10 up
    geo = Georef.from_config(Georeference(crs="EPSG:32633", crs_origin=utm_origin,
                                          altitude_datum="ellipsoid"), "test")
    assert geo.origin_lla == pytest.approx(SITE, abs=1e-8)
    local = geo.crs_to_cloud(np.array([utm_point]), "test")[0]
    assert local == pytest.approx(POINT_ENU, abs=MM)
    # The UTM grid is turned against true north (convergence ~1.7 deg here) and scaled.
    grid = np.subtract(utm_point, utm_origin)[:2]
    assert math.degrees(math.atan2(grid[0], grid[1]) - math.atan2(30, 40)) == \
        pytest.approx(-1.72, abs=0.01)
    lla = geo.to_wgs84(local[None])
    assert geo.cloud_to_crs(geo.from_wgs84(lla))[0] == pytest.approx(utm_point, abs=MM)


@pytest.mark.parametrize("bearing_deg", [90.0, 0.0, 30.0, -135.0])
def test_explicit_origin_turns_the_cloud_by_its_bearing(bearing_deg: float) -> None:
    explicit = Georef.from_config(Georeference(
        origin_lat_deg=SITE[0], origin_lon_deg=SITE[1], origin_alt_m=SITE[2],
        x_bearing_rad=math.radians(bearing_deg), altitude_datum="ellipsoid"), "test")
    b = math.radians(bearing_deg)
    # The cloud point along +x by 10 m, 2 m up, is 10 m along the bearing.
    lla = explicit.to_wgs84(np.array([[10.0, 0.0, 2.0]]))[0]
    enu = _enu_rows(*SITE[:2]) @ (_ecef(*lla) - ORIGIN_ECEF)
    assert enu == pytest.approx([10 * math.sin(b), 10 * math.cos(b), 2.0], abs=MM)
    assert explicit.from_wgs84(lla[None])[0] == pytest.approx([10.0, 0.0, 2.0], abs=MM)
    # A camera looking along +x looks along the bearing; cloud yaw +90 deg is 90 deg less.
    assert math.degrees(explicit.bearing_rad(0.0)) == pytest.approx(bearing_deg % 360)
    assert math.degrees(explicit.bearing_rad(math.pi / 2)) == \
        pytest.approx((bearing_deg - 90) % 360)
    assert explicit.yaw_from_bearing(explicit.bearing_rad(2.5)) == pytest.approx(2.5)


def test_crs_mode_is_enu_the_same_as_an_explicit_bearing_of_90() -> None:
    explicit = Georef.from_config(Georeference(
        origin_lat_deg=SITE[0], origin_lon_deg=SITE[1], origin_alt_m=SITE[2],
        x_bearing_rad=math.pi / 2, altitude_datum="ellipsoid"), "test")
    points = np.random.default_rng(3).uniform(-200, 200, (50, 3))
    diff = np.abs(explicit.to_wgs84(points) - _geocentric().to_wgs84(points))
    assert diff[:, :2].max() < 1e-10 and diff[:, 2].max() < MM


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(("georef", "message"), [
    ({"crs": "EPSG:999999", "crs_origin": [0, 0, 0]}, "'EPSG:999999' is not a CRS pyproj knows"),
    ({"crs": "EPSG:4326", "crs_origin": [17.2, 49.5, 200]}, "geographic (degrees)"),
    ({"crs": "EPSG:32633", "crs_origin": [17.2509, 49.5938, 219]}, "outside its area of use"),
    ({"crs": "EPSG:4978", "crs_origin": [17.2509, 49.5938, 219],
      "altitude_datum": "ellipsoid"}, "not near the Earth's surface"),
    ({"crs": "EPSG:4978", "crs_origin": ORIGIN_ECEF_LIST}, "set 'altitude_datum: ellipsoid'"),
    ({"crs": "EPSG:32633"}, "missing key 'crs_origin'"),
    ({"origin_lat_deg": 49.6, "origin_lon_deg": 17.3, "origin_alt_m": 219},
     "missing key 'x_bearing_deg'"),
    ({"crs": "EPSG:32633", "crs_origin": [662663, 5495902, 219], "origin_lat_deg": 49.6},
     "not both"),
])
def test_bad_georef_is_one_line_naming_the_key(tmp_path: Path, georef: dict,
                                               message: str) -> None:
    path = _mission_file(tmp_path, "cloud.ply", georef)
    with pytest.raises(ConfigError) as error:
        Georef.from_config(load_mission_config(path).georef, f"{path}: georef")
    assert message in str(error.value) and str(path) in str(error.value)
    assert "\n" not in str(error.value)


def _mission_file(tmp_path: Path, cloud: str, georef: dict) -> Path:
    import yaml

    text = yaml.safe_dump({
        "camera": str(ROOT / "configs/camera.yaml"), "planner": str(ROOT / "configs/planner.yaml"),
        "vehicle": str(ROOT / "configs/vehicle.yaml"), "cloud": {"path": cloud},
        "box": {"min_m": [-1, -1, 0], "max_m": [1, 1, 2]}, "georef": georef})
    path = tmp_path / "mission.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _write_xyz(path: Path, points: np.ndarray) -> None:
    lines = (f"{float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in points)
    path.write_text("".join(lines), encoding="utf-8")


def test_a_cloud_in_degrees_does_not_fit_its_utm_crs(tmp_path: Path) -> None:
    geo = Georef.from_config(Georeference(crs="EPSG:32633", crs_origin=(662663.841, 5495902.723,
                                                                        219.0)), "test")
    cloud = tmp_path / "degrees.xyz"
    lat_lon = np.column_stack([np.linspace(17.25, 17.26, 20), np.linspace(49.59, 49.60, 20),
                               np.full(20, 219.0)])
    _write_xyz(cloud, lat_lon)
    with pytest.raises(InputError, match="does not fit its CRS EPSG:32633.*area of use"):
        read_cloud(cloud, CloudSource(path=str(cloud)), geo)
    # The same cloud in metres reads, converted to the local frame.
    good = tmp_path / "metres.xyz"
    _write_xyz(good, np.array([[662663.841, 5495902.723, 219.0], [662692.628, 5495943.598,
                                                                    229.0002]]))
    points = read_cloud(good, CloudSource(path=str(good)), geo)
    assert points[1] == pytest.approx(POINT_ENU, abs=MM)


def test_plan_mission_refuses_a_cloud_that_does_not_fit_in_one_line(tmp_path: Path) -> None:
    cloud = tmp_path / "degrees.xyz"
    _write_xyz(cloud, np.column_stack([np.linspace(17.25, 17.26, 50),
                                       np.linspace(49.59, 49.60, 50), np.full(50, 219.0)]))
    path = _mission_file(tmp_path, cloud.name, {"crs": "EPSG:4978",
                                                "crs_origin": ORIGIN_ECEF_LIST,
                                                "altitude_datum": "ellipsoid"})
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-m", "planner.cli", "--config", str(path), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True, env=env,
                         timeout=120, check=False)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not fit its CRS EPSG:4978" in lines[0], run.stderr
    assert str(cloud) in lines[0]
    assert not (tmp_path / "out").exists()
