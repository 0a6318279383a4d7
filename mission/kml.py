"""The path as KML 2.2 (OGC 07-147r2) for Google Earth and the map viewers that read it.

One ``Document``: the flight line (a ``LineString`` through every row), one ``Placemark``
per capture (a ``Point`` with its row, bearing, pitch and hold as ``ExtendedData``, the
icon turned to the bearing), home and the geofence. Coordinates are ``lon,lat,alt``.

Altitudes follow the georef's datum, because no geoid grid ships with PROJ here
(docs/frames.md, "Heights"):

- ``amsl``: ``altitudeMode absolute``, the heights above mean sea level as the georef
  gives them; KML's ``absolute`` is "relative to sea level", so Google Earth draws the
  path where it is.
- ``ellipsoid``: ``altitudeMode relativeToGround`` with the heights above home (the
  take-off point, on the ground): an ellipsoidal height written as ``absolute`` would be
  drawn off by the geoid undulation (tens of metres), and KML has no ellipsoidal mode
  (``gx:absolute`` is not in 2.2). The document's description says which.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from mission.georef import Georef
from mission.items import MissionPlan
from mission.path import MissionPath

KML_NAMESPACE = "http://www.opengis.net/kml/2.2"
_DEGREE_DIGITS = 9  # 1e-9 deg is 0.1 mm
_METRE_DIGITS = 4


def altitude_mode(georef: Georef) -> str:
    """KML's ``altitudeMode`` for this georef's datum (see the module docstring)."""
    return "absolute" if georef.altitude_datum == "amsl" else "relativeToGround"


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    element = ET.SubElement(parent, f"{{{KML_NAMESPACE}}}{tag}")
    if text is not None:
        element.text = text
    return element


def _coordinates(lla: np.ndarray, alt_m: np.ndarray) -> str:
    return " ".join(f"{lon:.{_DEGREE_DIGITS}f},{lat:.{_DEGREE_DIGITS}f},{alt:.{_METRE_DIGITS}f}"
                    for (lat, lon, _), alt in zip(lla, alt_m, strict=True))


def _data(extended: ET.Element, name: str, value: str) -> None:
    data = _sub(extended, "Data")
    data.set("name", name)
    _sub(data, "value", value)


def _point(parent: ET.Element, mode: str, lla: np.ndarray, alt_m: float) -> None:
    point = _sub(parent, "Point")
    _sub(point, "altitudeMode", mode)
    _sub(point, "coordinates", _coordinates(lla[None, :], np.array([alt_m])))


def format_kml(path: MissionPath, plan: MissionPlan, georef: Georef) -> str:
    """The KML document of ``path`` (flight line, captures, home, fence)."""
    lla = georef.to_wgs84(np.array([r.position_m for r in path.rows]))
    home_alt_m = plan.home_lla[2]
    mode = altitude_mode(georef)
    alt = lla[:, 2] if mode == "absolute" else lla[:, 2] - home_alt_m
    ET.register_namespace("", KML_NAMESPACE)
    root = ET.Element(f"{{{KML_NAMESPACE}}}kml")
    doc = _sub(root, "Document")
    _sub(doc, "name", path.source)
    heights = ("metres above mean sea level" if mode == "absolute"
               else "metres above the take-off point (home, on the ground)")
    _sub(doc, "description", f"uav-capture path: {len(path.rows)} rows, "
                             f"{len(path.captures)} captures; altitudes in {heights}")
    line = _sub(doc, "Placemark")
    _sub(line, "name", "flight path")
    string = _sub(line, "LineString")
    _sub(string, "tessellate", "0")
    _sub(string, "altitudeMode", mode)
    _sub(string, "coordinates", _coordinates(lla, alt))
    bearings = np.degrees(georef.bearing_rad(np.array([r.yaw_rad for r in path.rows]))) % 360.0
    for image, row_index in enumerate(path.captures):
        row = path.rows[row_index]
        mark = _sub(doc, "Placemark")
        _sub(mark, "name", f"image {image}")
        style = _sub(_sub(mark, "Style"), "IconStyle")
        _sub(style, "heading", f"{bearings[row_index]:.3f}")
        extended = _sub(mark, "ExtendedData")
        _data(extended, "row", str(row_index))
        _data(extended, "bearing_deg", f"{bearings[row_index]:.3f}")
        _data(extended, "pitch_deg", f"{math.degrees(row.pitch_rad):.3f}")
        _data(extended, "hold_s", f"{row.hold_s:g}")
        _point(mark, mode, lla[row_index], float(alt[row_index]))
    home = _sub(doc, "Placemark")
    _sub(home, "name", "home (take-off point)")
    _point(home, mode, np.array(plan.home_lla), home_alt_m if mode == "absolute" else 0.0)
    if plan.fence_latlon:
        fence = _sub(doc, "Placemark")
        _sub(fence, "name", "geofence")
        polygon = _sub(fence, "Polygon")
        _sub(polygon, "altitudeMode", "clampToGround")
        ring = np.array([(lat, lon, 0.0) for lat, lon in plan.fence_latlon])
        ring = np.vstack([ring, ring[:1]])
        _sub(_sub(_sub(polygon, "outerBoundaryIs"), "LinearRing"), "coordinates",
             _coordinates(ring, np.zeros(len(ring))))
    ET.indent(root, space=" ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"
