"""Stage 6: the plan's files: path.csv, plan.json, and optionally the padded path.

Everything is written into a temporary directory next to ``out`` and renamed into
place at the end, so a failure leaves no half-written plan (and an older plan in
``out`` survives until the new one is complete).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from mission.checks import hover_risks
from mission.georef import Georef
from mission.margins import CaptureMargins
from mission.path import MissionPath, PathRow, write_path_csv
from mission.trajectory import format_padded, plan_timing, sample, sample_pitch
from planner.constraints import (
    NAMES,
    UNITS,
    capture_axis_margins_m,
    capture_tolerance_m,
    p7_axis_margins,
)
from planner.pipeline import Plan
from planner.poses import RUNGS, cell_corners
from planner.verify import Verification

PATH_CSV = "path.csv"
PLAN_JSON = "plan.json"
PLAN_PNG = "plan.png"
PADDED_TXT = "path_padded.txt"
MIN_TOLERANCE_M = 1e-3
"""A capture tolerance is written no smaller than this (path.csv needs a positive one)."""


def capture_tolerances_m(plan: Plan) -> np.ndarray:
    """(k,) m per pose: how far the vehicle may be off before the photograph breaks the
    plan, the smaller of the P7 margin (the cell still inside the image) and the
    clearance it may spend (P1's margin plus the grid step it was proved with: the
    vehicle stays ``clearance_m`` from every obstacle)."""
    margins = plan.poses.poses.margins
    return capture_tolerance_m(margins["P7"], margins["P1"], plan.grid.step_m)


def capture_margins_m(plan: Plan) -> np.ndarray:
    """(k, 4) m per pose: the per-axis margins (along, up, depth, clear) that path.csv's
    margin columns carry (mission/margins.py); P7 split into its image axes on the same
    rectangle the planner chose the pose for."""
    poses = plan.poses.poses
    if len(poses) == 0:
        return np.zeros((0, 4))
    cfg = plan.config
    corners = cell_corners(plan.plane, poses.view_centre_uv_m, poses.view_half_m)
    across, up = p7_axis_margins(poses.position_m, poses.yaw_rad, corners, plan.plane.normal,
                                 cfg.camera, poses.pitch_rad)
    return capture_axis_margins_m(across, up, poses.margins, poses.distance_m,
                                  plan.grid.step_m, cfg.planner.max_gsd_m, cfg.camera)


def hover_section(plan: Plan) -> dict:
    """plan.json's ``hover``: the margin every capture was to keep, where it came from,
    the tolerances' and the worst-direction radii's minimum and median, and ``below``:
    the captures at risk from an error of that margin, judged as check-mission judges
    path.csv (``mission.checks.hover_risks``: with per-axis margins, the error pointing
    the worst way spends more than them). Each names its pose, cell, path row,
    tolerance, radius, the share ``use`` the error spends and what sets the radius."""
    margin = plan.poses.hover_margin_m
    tolerance = capture_tolerances_m(plan)
    risks = hover_risks(mission_path(plan), plan.config.vehicle, margin)
    radius = np.array([r.radius_m for r in risks])
    below = []
    for r in risks:
        pose = int(plan.path.pose[r.row])
        if r.use > 1.0:
            below.append({"pose": pose, "cell": int(plan.poses.poses.cell[pose]),
                          "path_row": r.row, "tolerance_m": round(float(tolerance[pose]), 4),
                          "radius_m": round(r.radius_m, 4), "use": round(r.use, 4),
                          "tightest": r.case})
    given = plan.config.planner.hover_margin_m
    return {"margin_m": margin,
            "from": "vehicle expected_hover_error_m" if given is None
            else "planner hover_margin_m",
            "tolerance_min_m": _num(tolerance.min()) if len(tolerance) else None,
            "tolerance_median_m": _num(np.median(tolerance)) if len(tolerance) else None,
            "radius_min_m": _num(radius.min()) if len(radius) else None,
            "radius_median_m": _num(np.median(radius)) if len(radius) else None,
            "below": sorted(below, key=lambda b: b["pose"])}


def path_pitch_rad(plan: Plan) -> np.ndarray:
    """(w,) camera pitch per path row: each capture row its pose's, every other row 0."""
    fp = plan.path
    pitch = np.zeros(len(fp.waypoints_m))
    pitch[fp.capture] = plan.poses.poses.pitch_rad[fp.pose[fp.capture]]
    return pitch


def mission_path(plan: Plan) -> MissionPath:
    """The flight path as path.csv rows: start, via-points, captures (with the hold and
    the tolerance and the pose's pitch), back at the start."""
    fp = plan.path
    hold = plan.config.vehicle.hold_s
    tolerance = capture_tolerances_m(plan)
    margins = capture_margins_m(plan)
    rows = tuple(PathRow(float(p[0]), float(p[1]), float(p[2]), float(y),
                         hold if c else 0.0, bool(c),
                         tolerance_m=_tolerance(tolerance, k) if c else None,
                         margins=_margins(margins, k) if c else None,
                         pitch_rad=float(t))
                 for p, y, c, k, t in zip(fp.waypoints_m, fp.yaw_rad, fp.capture, fp.pose,
                                          path_pitch_rad(plan), strict=True))
    return MissionPath(rows)


def _tolerance(tolerance_m: np.ndarray, pose: int) -> float | None:
    """Pose ``pose``'s tolerance (at least 1 mm: a pose with no margin to spend gets
    none), or None (the vehicle's default) where the margins are not finite."""
    if pose < 0 or pose >= len(tolerance_m):
        return None
    value = float(tolerance_m[pose])
    return round(max(value, MIN_TOLERANCE_M), 4) if math.isfinite(value) else None


def _margins(margins_m: np.ndarray, pose: int) -> CaptureMargins | None:
    """Pose ``pose``'s per-axis margins (each at least 1 mm, as the tolerance), or None
    where any is not finite (the flight client then judges by the tolerance alone)."""
    if pose < 0 or pose >= len(margins_m) or not np.isfinite(margins_m[pose]).all():
        return None
    return CaptureMargins(*(round(max(float(v), MIN_TOLERANCE_M), 4)
                            for v in margins_m[pose]))


def _num(x: float) -> float | None:
    return None if not math.isfinite(float(x)) else float(x)


def _list(a: np.ndarray, digits: int = 6) -> list:
    return np.round(np.asarray(a, dtype=float), digits).tolist()


def plan_document(plan: Plan, verification: Verification | None, cloud_path: Path,
                  straight_tour_m: float | None, georef: Georef | None = None) -> dict:
    """The content of plan.json: inputs, plane, cells, poses, rejections, tour, times;
    with a georeference, also every path row in WGS-84."""
    cfg = plan.config
    poses = plan.poses.poses
    plane = plan.plane
    cells = plan.cells
    timing = plan_timing(mission_path(plan), cfg.vehicle)
    tolerance = capture_tolerances_m(plan)
    doc = {
        "inputs": {
            "config": str(cfg.source),
            "cloud": str(cloud_path),
            "cloud_source": asdict(cfg.cloud),
            "box": asdict(cfg.box),
            "camera": asdict(cfg.camera),
            "planner": asdict(cfg.planner),
            "vehicle_hold_s": cfg.vehicle.hold_s,
            "position_tolerance_m": cfg.vehicle.settle_position_m,
            "start_m": list(cfg.planner.start_m),
            "flight_volume_m": {"min": _list(plan.flight_min_m), "max": _list(plan.flight_max_m)},
        },
        "frame": "cloud frame, meters, z up; yaw rad CCW from +x (camera view direction); "
                 "pitch rad, positive up",
        "plane": {
            "origin_m": _list(plane.origin_m), "normal": _list(plane.normal),
            "u": _list(plane.u), "v": _list(plane.v), "rms_m": plane.rms_m,
            "inliers": len(plane.inlier_index), "points_in_box": plane.box_count,
        },
        "cells": [
            {"index": i, "grid_ij": cells.grid_ij[i].tolist(),
             "centre_uv_m": _list(cells.centre_uv_m[i]), "half_m": _list(cells.half_m[i]),
             "centre_m": _list(plane.to_world(cells.centre_uv_m[i:i + 1])[0]),
             "tile_uv_m": [_list(cells.tile_lo_m[i]), _list(cells.tile_hi_m[i])],
             "inliers": int(cells.inliers[i]),
             "ladder": sorted({RUNGS[int(r)] for r in plan.poses.rung[poses.cell == i]}),
             "rejected": any(r.cell == i for r in plan.poses.rejected)}
            for i in range(len(cells))],
        "footprint_m": list(cells.footprint_m), "step_m": list(cells.step_m),
        "poses": [
            {"index": i, "cell": int(poses.cell[i]), "position_m": _list(poses.position_m[i]),
             "yaw_rad": float(poses.yaw_rad[i]), "pitch_rad": float(poses.pitch_rad[i]),
             "distance_m": float(poses.distance_m[i]),
             "ladder": RUNGS[int(plan.poses.rung[i])],
             "view_centre_uv_m": _list(poses.view_centre_uv_m[i]),
             "view_half_m": _list(poses.view_half_m[i]), "cost": float(poses.cost[i]),
             "margins": {k: _num(v[i]) for k, v in poses.margins.items()},
             "tolerance_m": _num(tolerance[i])}
            for i in range(len(poses))],
        "hover": hover_section(plan),
        "margin_units": {k: f"{NAMES[k]} ({UNITS[k]})" for k in NAMES},
        "rejected": [{"cell": r.cell, "constraint": r.constraint, "margin": _num(r.margin),
                      "detail": r.detail, "uncovered_area_m2": round(r.area_m2, 4),
                      "uncovered_polygon_uv_m": [list(c) for c in r.polygon_uv_m],
                      "uncovered_polygon_m": _list(plane.to_world(np.array(r.polygon_uv_m)))
                      if r.polygon_uv_m else []}
                     for r in plan.poses.rejected],
        "fixes": [{"cell": f.cell, "action": f.action, "outcome": f.outcome}
                  for f in plan.poses.fixes],
        "candidates_evaluated": plan.poses.candidates,
        "tour": {"order": plan.tour.order.tolist(), "weight_m": plan.tour.length_m,
                 "blocked_pairs": plan.tour.blocked_pairs, "searches": plan.tour.searches,
                 "searches_gave_up": plan.tour.gave_up,
                 "straight_line_ordered_path_m": straight_tour_m,
                 "note": "node 0 is the start, node i is pose i - 1"},
        "path": {"length_m": plan.path.length_m, "rows": len(plan.path.waypoints_m),
                 "captures": int(plan.path.capture.sum()),
                 "flight_time_s": timing.duration_s},
        "times_s": plan.times_s,
    }
    if georef is not None:
        lla = georef.to_wgs84(plan.path.waypoints_m)
        doc["georef"] = {**georef.describe(),
                         "path_wgs84": [[round(float(a), 9), round(float(b), 9),
                                         round(float(c), 4)] for a, b, c in lla],
                         "path_wgs84_columns": ["lat_deg", "lon_deg", "alt_m"]}
    if verification is not None:
        doc["verification"] = {
            "passed": verification.passed,
            "failures": [{**asdict(f), "margin": _num(f.margin), "message": str(f)}
                         for f in verification.failures],
            "coverage": verification.coverage,
            "coverage_error": verification.coverage_error,
            "covered_points": verification.covered_points,
            "tested_points": verification.total_points,
            "image_groups": verification.components,
            "min_segment_clearance_m": _num(verification.segment_clearance_m.min())
            if len(verification.segment_clearance_m) else None,
            "min_margins": {k: _num(np.min(v)) if len(v) else None
                            for k, v in verification.pose_margins.items()},
            "image_footprints_uv_m": _list(verification.footprints_uv_m, 4),
        }
    return doc


def write_plan(out: Path, plan: Plan, document: dict, padded_dt_s: float | None,
               plot: Callable[[Path], None] | None,
               extra: dict[str, str] | None = None) -> list[Path]:
    """Write the files into ``out`` atomically (temp dir + rename); returns their paths.

    ``extra`` maps more file names to their text (the exports)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp.", dir=out.parent))
    try:
        path = mission_path(plan)
        write_path_csv(tmp / PATH_CSV, path)
        (tmp / PLAN_JSON).write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
        if padded_dt_s is not None:
            vehicle = plan.config.vehicle
            text = format_padded(sample(path, vehicle, padded_dt_s),
                                 sample_pitch(path, vehicle, padded_dt_s))
            (tmp / PADDED_TXT).write_text(text, encoding="utf-8")
        if plot is not None:
            plot(tmp / PLAN_PNG)
        for name, text in (extra or {}).items():
            (tmp / name).write_text(text, encoding="utf-8")
        written = sorted(p.name for p in tmp.iterdir())
        tmp.chmod(0o755)
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, old / out.name)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return [out / name for name in written]
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
