"""KML export (mission/kml.py): parsed back with xml.etree, coordinates against
mission/georef.py within 1e-7 deg, altitudes in the mode the datum allows, one Placemark
per capture with its row, bearing and pitch, and the two CLIs (convert-mission,
plan-mission refuse without a georef in one line)."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from mission.config import load_mission_config
from mission.export import export_text
from mission.georef import Georef
from mission.path import MissionPath, PathRow, read_path_csv
from tests.unit.test_mission_files import no_georef_mission, run_module

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs/demo.yaml"
SMALL_PATH = ROOT / "tests/integration/data/small_path.csv"
NS = {"k": "http://www.opengis.net/kml/2.2"}
DEG = 1e-7


def _pitched(path: MissionPath) -> MissionPath:
    rows = tuple(dataclasses.replace(r, pitch_rad=-0.1 * i) if r.capture else r
                 for i, r in enumerate(path.rows))
    return MissionPath(rows, path.source)


def _parse(text: str) -> ET.Element:
    root = ET.fromstring(text.encode("utf-8"))
    assert root.tag == "{http://www.opengis.net/kml/2.2}kml"  # the KML 2.2 namespace
    return root


def _coordinates(element: ET.Element) -> np.ndarray:
    text = element.find(".//k:coordinates", NS).text
    return np.array([[float(v) for v in triple.split(",")] for triple in text.split()])


@pytest.mark.parametrize("datum", ["amsl", "ellipsoid"])
def test_kml_line_and_captures_sit_where_georef_puts_them(datum: str) -> None:
    config = load_mission_config(DEMO)
    georef = Georef.from_config(dataclasses.replace(config.georef, altitude_datum=datum), "d")
    path = _pitched(read_path_csv(SMALL_PATH))
    fence = (np.array([8.0, 4.0, 0.5]), np.array([16.0, 10.0, 12.0]))
    root = _parse(export_text("kml", path, config.vehicle, georef, "px4", fence))
    lla = georef.to_wgs84(np.array([r.position_m for r in path.rows]))
    home_alt = georef.to_wgs84(np.array([[12.0, 9.5, 0.0]]))[0, 2]  # the take-off point
    want_mode = "absolute" if datum == "amsl" else "relativeToGround"
    want_alt = lla[:, 2] if datum == "amsl" else lla[:, 2] - home_alt
    marks = root.findall("k:Document/k:Placemark", NS)
    line = marks[0].find("k:LineString", NS)
    assert line.find("k:altitudeMode", NS).text == want_mode
    got = _coordinates(line)  # lon, lat, alt
    assert np.abs(got[:, 0] - lla[:, 1]).max() < DEG and np.abs(got[:, 1] - lla[:, 0]).max() < DEG
    assert got[:, 2] == pytest.approx(want_alt, abs=1e-3)
    description = root.find("k:Document/k:description", NS).text
    assert ("mean sea level" if datum == "amsl" else "take-off point") in description
    images = [m for m in marks if m.find("k:name", NS).text.startswith("image ")]
    assert len(images) == len(path.captures)
    for k, (mark, row_index) in enumerate(zip(images, path.captures, strict=True)):
        row = path.rows[row_index]
        data = {d.get("name"): d.find("k:value", NS).text
                for d in mark.findall("k:ExtendedData/k:Data", NS)}
        assert mark.find("k:name", NS).text == f"image {k}" and int(data["row"]) == row_index
        bearing = math.degrees(float(georef.bearing_rad(row.yaw_rad))) % 360.0
        assert float(data["bearing_deg"]) == pytest.approx(bearing, abs=1e-3)
        assert float(mark.find(".//k:IconStyle/k:heading", NS).text) == pytest.approx(
            bearing, abs=1e-3)
        assert float(data["pitch_deg"]) == pytest.approx(math.degrees(row.pitch_rad), abs=1e-3)
        point = mark.find("k:Point", NS)
        assert point.find("k:altitudeMode", NS).text == want_mode
        lon, lat, alt = _coordinates(point)[0]
        assert abs(lat - lla[row_index, 0]) < DEG and abs(lon - lla[row_index, 1]) < DEG
        assert alt == pytest.approx(want_alt[row_index], abs=1e-3)
    ring = _coordinates(marks[-1].find("k:Polygon", NS))
    assert len(ring) == 5 and (ring[0] == ring[-1]).all()


def test_convert_mission_to_kml_and_the_refusal_without_georef(tmp_path: Path) -> None:
    out = tmp_path / "m.kml"
    run = run_module("-m", "mission.convert_cli", str(SMALL_PATH), "--config", str(DEMO), "--to",
               "kml", "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert len(_parse(out.read_text()).findall("k:Document/k:Placemark", NS)) == 1 + 4 + 1
    mission = no_georef_mission(tmp_path)
    run = run_module("-m", "mission.convert_cli", str(SMALL_PATH), "--config", str(mission), "--to",
               "kml", "--out", str(tmp_path / "x.kml"))
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "--to kml needs WGS-84 coordinates" in run.stderr
    run = run_module("-m", "planner.cli", "--config", str(mission), "--out", str(tmp_path / "p"),
               "--export", "kml")
    assert run.returncode == 2 and run.stderr.count("\n") == 1
    assert "--export kml needs WGS-84 coordinates" in run.stderr
    assert not (tmp_path / "x.kml").exists() and not (tmp_path / "p").exists()


def test_kml_escapes_a_path_name_as_xml() -> None:
    config = load_mission_config(DEMO)
    georef = Georef.from_config(config.georef, "d")
    rows = read_path_csv(SMALL_PATH).rows
    path = MissionPath(tuple(PathRow(r.x_m, r.y_m, r.z_m, r.yaw_rad, r.hold_s, r.capture)
                             for r in rows), "a<b&c.csv")
    root = _parse(export_text("kml", path, config.vehicle, georef, "ardupilot", None))
    assert root.find("k:Document/k:name", NS).text == "a<b&c.csv"
    assert not root.findall(".//k:Polygon", NS)  # no fence given, none written
