"""The plane of interest and the area to cover, from plan.json (plan-mission's output)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imaging.pinhole import PlaneFrame
from mission.errors import InputError


@dataclass(frozen=True, slots=True)
class PlanTarget:
    """What the plan promised: the plane, the box's extent on it, the cells' tiles and the
    required ground resolution."""

    plane: PlaneFrame
    extent_m: tuple[float, float, float, float]
    """(a_min, b_min, a_max, b_max) of the area-of-interest box on the plane, m."""
    tiles_m: tuple[tuple[float, float, float, float], ...]
    """Each cell's tile (a_min, b_min, a_max, b_max): together the area that must be covered."""
    required_gsd_m: float


def _box_corners(box: dict) -> np.ndarray:
    lo, hi = np.asarray(box["min_m"], float), np.asarray(box["max_m"], float)
    centre = (lo + hi) / 2
    c, s = math.cos(box.get("yaw_rad", 0.0)), math.sin(box.get("yaw_rad", 0.0))
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    local = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                      for z in (lo[2], hi[2])]) - centre
    return local @ rot.T + centre


def read_plan(path: Path) -> PlanTarget:
    """Read plan.json; InputError naming the missing field."""
    try:
        plan = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: cannot read plan.json: {error}") from None
    try:
        p = plan["plane"]
        plane = PlaneFrame(tuple(p["origin_m"]), tuple(p["u"]), tuple(p["v"]))
        ab = plane.to_plane(_box_corners(plan["inputs"]["box"]))
        tiles = tuple((float(c["tile_uv_m"][0][0]), float(c["tile_uv_m"][0][1]),
                       float(c["tile_uv_m"][1][0]), float(c["tile_uv_m"][1][1]))
                      for c in plan.get("cells", []))
        gsd = float(plan["inputs"]["planner"]["max_gsd_m"])
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise InputError(f"{path}: field missing or malformed: {error}") from None
    extent = (float(ab[:, 0].min()), float(ab[:, 1].min()), float(ab[:, 0].max()),
              float(ab[:, 1].max()))
    return PlanTarget(plane, extent, tiles, gsd)
