"""The path as GeoJSON (RFC 7946) for a quick look on a map: line, captures, home, fence.

Positions are [lon, lat, alt] in WGS-84; ``alt`` is in the georef's datum (RFC 7946
asks for heights above the ellipsoid; the ``altitude_datum`` property says which).
"""

from __future__ import annotations

import json
import math

import numpy as np

from mission.georef import Georef
from mission.items import MissionPlan
from mission.path import MissionPath


def _position(lla: np.ndarray) -> list[float]:
    return [round(float(lla[1]), 9), round(float(lla[0]), 9), round(float(lla[2]), 4)]


def format_geojson(path: MissionPath, plan: MissionPlan, georef: Georef) -> str:
    """A FeatureCollection: the flight line, one point per capture, home and the fence."""
    lla = georef.to_wgs84(np.array([r.position_m for r in path.rows]))
    features = [{"type": "Feature", "properties": {"name": "flight path",
                                                   "rows": len(path.rows)},
                 "geometry": {"type": "LineString", "coordinates": [_position(p) for p in lla]}}]
    for image, row_index in enumerate(path.captures):
        row = path.rows[row_index]
        features.append({"type": "Feature", "properties": {
            "name": f"image {image}", "row": row_index, "hold_s": row.hold_s,
            "bearing_deg": round(math.degrees(float(georef.bearing_rad(row.yaw_rad))), 3)},
            "geometry": {"type": "Point", "coordinates": _position(lla[row_index])}})
    features.append({"type": "Feature", "properties": {"name": "home (take-off point)"},
                     "geometry": {"type": "Point",
                                  "coordinates": _position(np.array(plan.home_lla))}})
    if plan.fence_latlon:
        ring = [[round(lon, 9), round(lat, 9)] for lat, lon in plan.fence_latlon]
        features.append({"type": "Feature", "properties": {"name": "geofence"},
                         "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]}})
    document = {"type": "FeatureCollection",
                "properties": {"altitude_datum": georef.altitude_datum},
                "features": features}
    return json.dumps(document, indent=1) + "\n"
