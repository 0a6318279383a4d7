"""Mission files for other tools: which formats exist, how to write one, how to read one.

``plan`` (QGroundControl), ``waypoints`` (QGC WPL 110), ``geojson`` and ``kml`` all carry WGS-84
coordinates, so they need the mission file's ``georef``; without it they refuse with
one line. ``.plan`` and ``.waypoints`` read back into a path in the cloud frame
(``check-mission``, ``convert-mission``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mission.config import VehicleConfig
from mission.errors import InputError
from mission.geojson import format_geojson
from mission.georef import Georef
from mission.items import build_mission, mission_path
from mission.kml import format_kml
from mission.path import MissionPath
from mission.qgc_plan import format_plan, parse_plan
from mission.qgc_wpl import format_waypoints, parse_waypoints

EXPORTS = {"plan": ".plan", "waypoints": ".waypoints", "geojson": ".geojson", "kml": ".kml"}
MISSION_FILE_SUFFIXES = (".plan", ".waypoints")


def require_georef(georef: Georef | None, config_source: str, what: str) -> Georef:
    """``georef``, or the one-line refusal of an export or import that needs WGS-84."""
    if georef is None:
        raise InputError(f"{config_source}: {what} needs WGS-84 coordinates: add a 'georef' "
                         "section to the mission file (docs/frames.md)")
    return georef


def export_text(fmt: str, path: MissionPath, vehicle: VehicleConfig, georef: Georef,
                autopilot: str, fence_m: tuple[np.ndarray, np.ndarray] | None) -> str:
    """The text of ``path`` exported as ``fmt`` (a key of ``EXPORTS``)."""
    plan = build_mission(path, vehicle, georef, autopilot, fence_m)
    if fmt == "plan":
        return format_plan(plan)
    if fmt == "waypoints":
        return format_waypoints(plan)
    if fmt == "geojson":
        return format_geojson(path, plan, georef)
    if fmt == "kml":
        return format_kml(path, plan, georef)
    raise ValueError(f"unknown export format {fmt!r}")


def read_mission_file(file: Path, georef: Georef) -> MissionPath:
    """A ``.plan`` or ``.waypoints`` file as a path in the cloud frame of ``georef``."""
    file = Path(file)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{file}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{file}: cannot read: {getattr(error, 'strerror', None) or error}"
                         ) from None
    suffix = file.suffix.lower()
    if suffix == ".plan":
        plan, labels = parse_plan(text, str(file), georef.altitude_datum)
    elif suffix == ".waypoints":
        plan, labels = parse_waypoints(text, str(file), altitude_datum=georef.altitude_datum)
    else:
        raise InputError(f"{file}: not a mission file ({', '.join(MISSION_FILE_SUFFIXES)})")
    return mission_path(plan, georef, str(file), labels)
