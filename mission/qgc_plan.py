"""QGroundControl's ``.plan`` file (JSON), written and read.

The format is QGC's (docs/en/qgc-dev-guide/file_formats/plan.md; pinned by
``tests/data/qgc/``, files from QGC's own test data): top level ``fileType`` "Plan",
``version`` 1, ``groundStation``, ``mission``, ``geoFence`` and ``rallyPoints``. The
mission (``version`` 2) has ``firmwareType`` (MAV_AUTOPILOT: 12 PX4, 3 ArduPilot),
``vehicleType`` (2, quadrotor), ``cruiseSpeed``, ``hoverSpeed``,
``plannedHomePosition`` [lat, lon, alt] and ``items``: ``SimpleItem`` objects with
``command``, ``frame``, seven ``params`` (null for NaN), ``autoContinue`` and
``doJumpId`` (from 1). The geofence is one inclusion polygon, [lat, lon] corners.

A capture's ``tolerance_m`` (path.csv's column: the position error the photograph
allows) has no MAVLink param: it goes into the camera item as the extra key
``"uavCapture": {"tolerance_m": ...}``. QGroundControl's item loader reads the keys it
knows and ignores others, so the file still opens there; but QGC writes only its own keys
when it saves a plan, so a plan re-saved in QGC loses them (docs/flying.md says why no
param could hold it).
"""

from __future__ import annotations

import json
import math
from typing import Any

from mission.errors import InputError
from mission.items import CAMERA_COMMANDS, NAV_COMMANDS, Frame, MissionItem, MissionPlan

FIRMWARE = {"px4": 12, "ardupilot": 3}
VEHICLE_QUADROTOR = 2
ALTITUDE_MODE_RELATIVE = 1  # QGC's AltitudeMode: relative to home
EXTRA_KEY = "uavCapture"
"""Our key in a camera item: ``{"tolerance_m": metres}``."""


def _param(value: float) -> float | None:
    return None if not math.isfinite(value) else value


def format_plan(plan: MissionPlan) -> str:
    """The ``.plan`` text of ``plan``."""
    items = []
    tolerances = iter(plan.capture_tolerances_m)
    for i, item in enumerate(plan.items):
        entry: dict[str, Any] = {}
        if item.command in NAV_COMMANDS and item.frame == Frame.GLOBAL_RELATIVE_ALT:
            entry.update(AMSLAltAboveTerrain=None, Altitude=item.params[6],
                         AltitudeMode=ALTITUDE_MODE_RELATIVE)
        entry.update(autoContinue=item.autocontinue, command=int(item.command),
                     doJumpId=i + 1, frame=int(item.frame),
                     params=[_param(v) for v in item.params], type="SimpleItem")
        if item.command in CAMERA_COMMANDS:
            tolerance = next(tolerances, None)
            if tolerance is not None:
                entry[EXTRA_KEY] = {"tolerance_m": tolerance}
        items.append(entry)
    polygons = []
    if plan.fence_latlon:
        polygons.append({"inclusion": True, "polygon": [list(c) for c in plan.fence_latlon],
                         "version": 1})
    document = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": polygons, "version": 2},
        "groundStation": "uav-capture",
        "mission": {
            "cruiseSpeed": plan.cruise_speed_m_s,
            "firmwareType": FIRMWARE[plan.autopilot],
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": plan.cruise_speed_m_s,
            "items": items,
            "plannedHomePosition": list(plan.home_lla),
            "vehicleType": VEHICLE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(document, indent=4, allow_nan=False) + "\n"


def _get(mapping: Any, key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if not isinstance(mapping, dict) or key not in mapping:
        raise InputError(f"{where}: missing key '{key}'")
    value = mapping[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise InputError(f"{where}: key '{key}': expected {getattr(kind, '__name__', kind)}, "
                         f"got {json.dumps(value)[:40]}")
    return value


def _number(value: Any, where: str) -> float:
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where}: expected a number or null, got {json.dumps(value)[:40]}")
    return float(value)


def parse_plan(text: str, source: str, altitude_datum: str = "amsl"
               ) -> tuple[MissionPlan, tuple[str, ...]]:
    """Read ``.plan`` text: the mission and a label per item (``item 3 (doJumpId 3)``).

    Only ``SimpleItem`` items are read; a complex item (survey, corridor scan) is an
    ``InputError`` naming the item. Which commands a path can be made of is
    ``mission.items.mission_path``'s business.
    """
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise InputError(f"{source}: line {error.lineno}: not JSON: {error.msg}") from None
    if not isinstance(document, dict) or document.get("fileType") != "Plan":
        raise InputError(f"{source}: not a QGroundControl plan (no \"fileType\": \"Plan\")")
    if document.get("version") != 1:
        raise InputError(f"{source}: key 'version': expected 1, got "
                         f"{json.dumps(document.get('version'))}")
    mission = _get(document, "mission", dict, source)
    where = f"{source}: mission"
    if mission.get("version") != 2:
        raise InputError(f"{where}: key 'version': expected 2, got "
                         f"{json.dumps(mission.get('version'))}")
    firmware = mission.get("firmwareType")
    autopilot = next((k for k, v in FIRMWARE.items() if v == firmware), "px4")
    home = _get(mission, "plannedHomePosition", list, where)
    if len(home) != 3:
        raise InputError(f"{where}: key 'plannedHomePosition': expected [lat, lon, alt]")
    home_lla = tuple(_number(v, f"{where}: plannedHomePosition") for v in home)
    if not all(math.isfinite(v) for v in home_lla):
        raise InputError(f"{where}: key 'plannedHomePosition': must be three numbers")
    raw_items = _get(mission, "items", list, where)
    items, labels, tolerances = [], [], []
    for i, raw in enumerate(raw_items):
        jump = raw.get("doJumpId") if isinstance(raw, dict) else None
        label = f"item {i + 1}" + (f" (doJumpId {jump})" if jump is not None else "")
        at = f"{where}: {label}"
        kind = _get(raw, "type", str, at)
        if kind != "SimpleItem":
            complex_type = raw.get("complexItemType", kind)
            raise InputError(f"{at}: {kind} '{complex_type}' is not supported (only "
                             "SimpleItem mission items)")
        params = _get(raw, "params", list, at)
        if len(params) != 7:
            raise InputError(f"{at}: key 'params': expected 7 values, got {len(params)}")
        items.append(MissionItem(int(_get(raw, "command", int, at)),
                                 int(_get(raw, "frame", int, at)),
                                 tuple(_number(v, f"{at}: params") for v in params),
                                 bool(raw.get("autoContinue", True))))
        labels.append(label)
        if items[-1].command in CAMERA_COMMANDS:
            tolerances.append(_tolerance(raw.get(EXTRA_KEY), at))
    if not items:
        raise InputError(f"{where}: key 'items': no mission items")
    fence: tuple[tuple[float, float], ...] = ()
    polygons = document.get("geoFence", {}).get("polygons", [])
    if isinstance(polygons, list) and polygons and isinstance(polygons[0], dict):
        corners = polygons[0].get("polygon", [])
        fence = tuple((_number(c[0], f"{source}: geoFence"), _number(c[1], f"{source}: "
                                                                     "geoFence"))
                      for c in corners if isinstance(c, list) and len(c) == 2)
    speed = mission.get("cruiseSpeed", 1.0)
    return MissionPlan(home_lla=home_lla, items=tuple(items), autopilot=autopilot,
                       altitude_datum=altitude_datum, fence_latlon=fence,
                       cruise_speed_m_s=float(speed) if isinstance(speed, int | float) else 1.0,
                       capture_tolerances_m=tuple(tolerances) if any(
                           t is not None for t in tolerances) else ()), tuple(labels)


def _tolerance(extra: Any, where: str) -> float | None:
    """A camera item's ``uavCapture.tolerance_m``: None when absent, else a length > 0."""
    if extra is None:
        return None
    value = _get(extra, "tolerance_m", (int, float), f"{where}: key '{EXTRA_KEY}'")
    if not 0 < value < math.inf:
        raise InputError(f"{where}: key '{EXTRA_KEY}.tolerance_m': {value:g} is not a "
                         "positive length")
    return float(value)
