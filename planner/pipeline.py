"""The planner's stages in order, timed: cloud (n, 3) + config -> Plan.

This is the one place that calls the clock; each stage is a pure function of its
inputs. ``plan_mission`` raises ``UserError`` for bad input (no plane, a start inside an
obstacle, an impossible camera, no path between two poses).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from mission.clearance import ClearanceIndex, bounds_m, clearance_index, clearance_m
from mission.config import MissionConfig
from mission.errors import ConfigError, InputError
from planner.cells import Cells, PlaneSamples, decompose, sample_plane
from planner.constraints import occlusion_surround
from planner.grid import Grid, build_grid, default_flight_volume, grid_reach_m
from planner.paths import FlightPath, build_flight_path
from planner.plane import Plane, fit_plane
from planner.poses import CandidateLattice, PoseResult, choose_poses
from planner.tour import Tour, TourSettings, plan_tour

PLANE_SEED = 0
"""Seed of the RANSAC generator: a plan is reproducible bit for bit."""


@dataclass(frozen=True, slots=True)
class Plan:
    """Everything a finished plan holds (see ``planner.output`` for the files)."""

    config: MissionConfig
    plane: Plane
    samples: PlaneSamples
    cells: Cells
    poses: PoseResult
    tour: Tour
    path: FlightPath
    grid: Grid
    exact: ClearanceIndex
    flight_min_m: np.ndarray
    flight_max_m: np.ndarray
    home_yaw_rad: float
    names: list[str]
    times_s: dict[str, float]


def check_camera(config: MissionConfig) -> None:
    """An impossible camera is a ``ConfigError``: the resolution unreachable at any
    allowed distance."""
    cam, p = config.camera, config.planner
    best = cam.gsd_m(p.min_distance_m)
    if best > p.max_gsd_m:
        raise ConfigError(f"{config.source}: impossible camera: max_gsd_m = {p.max_gsd_m:g} m "
                          f"is unreachable, the GSD at min_distance_m = {p.min_distance_m:g} m "
                          f"is already {best:.3g} m")


def check_gimbal(plane: Plane, config: MissionConfig) -> None:
    """A plane no allowed view can face is a ``ConfigError`` naming the gimbal limit:
    square-on it needs pitch ``asin(-normal_z)`` (a ceiling +90 deg, a floor -90 deg),
    and P2 allows up to ``max_view_angle`` off that."""
    cam, p = config.camera, config.planner
    need = math.asin(max(-1.0, min(1.0, -float(plane.normal[2]))))
    slack = p.max_view_angle_rad
    if need - slack > cam.gimbal_pitch_max_rad + 1e-9:
        key, limit = "gimbal_pitch_max_deg", cam.gimbal_pitch_max_rad
    elif need + slack < cam.gimbal_pitch_min_rad - 1e-9:
        key, limit = "gimbal_pitch_min_deg", cam.gimbal_pitch_min_rad
    else:
        return
    raise ConfigError(f"{config.source}: camera: key '{key}' = {math.degrees(limit):g} "
                      f"cannot face the plane: a square-on view needs pitch "
                      f"{math.degrees(need):.0f} deg (at most {math.degrees(slack):g} deg off "
                      "with max_view_angle_deg)")


def flight_volume(points_m: np.ndarray, config: MissionConfig) -> tuple[np.ndarray,
                                                                        np.ndarray]:
    """The config's flight volume, else the cloud's bounds less the clearance."""
    p = config.planner
    if p.flight_volume_min_m is not None:
        return np.array(p.flight_volume_min_m), np.array(p.flight_volume_max_m)
    return default_flight_volume(points_m, p.clearance_m)


def candidate_region(plane: Plane, cells: Cells, config: MissionConfig) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
    """Bounding box of everywhere a candidate pose can be, and the start (with a gimbal,
    also the tilted candidates' in-plane reach)."""
    p, cam = config.planner, config.camera
    slack = np.array([p.max_distance_m * math.tan(cam.hfov_rad / 2),
                      p.max_distance_m * math.tan(cam.vfov_rad / 2)])
    if cam.pitches:  # the gimbal's candidates stand off the normal by the view angle
        slack = np.maximum(slack, p.max_distance_m * math.sin(p.max_view_angle_rad))
    lo = (cells.centre_uv_m - cells.half_m).min(axis=0) - slack
    hi = (cells.centre_uv_m + cells.half_m).max(axis=0) + slack
    corners = [plane.to_world(np.array([[u, v]]), d)[0] for u in (lo[0], hi[0])
               for v in (lo[1], hi[1]) for d in (p.min_distance_m, p.max_distance_m)]
    corners.append(np.array(p.start_m))
    corners = np.array(corners)
    return corners.min(axis=0), corners.max(axis=0)


def hover_margin_m(config: MissionConfig) -> float:
    """The capture tolerance every pose should keep (m): the planner's ``hover_margin_m``,
    else the vehicle's ``expected_hover_error_m``, the error check-mission and
    plan-mission hold each capture's margins against in its worst direction
    (``mission.checks.hover_risks``)."""
    given = config.planner.hover_margin_m
    return config.vehicle.expected_hover_error_m if given is None else given


def node_names(plan_poses: PoseResult, start_m: tuple[float, float, float]) -> list[str]:
    """How errors name the tour's nodes: the start, then each pose."""
    names = [f"the start {[round(float(c), 2) for c in start_m]}"]
    for i, (cell, pos) in enumerate(zip(plan_poses.poses.cell, plan_poses.poses.position_m,
                                        strict=True)):
        names.append(f"pose {i} (cell {int(cell)}) at {[round(float(c), 2) for c in pos]}")
    return names


def plan_mission(points_m: np.ndarray, config: MissionConfig,
                 lattice: CandidateLattice = CandidateLattice(),  # noqa: B008 (frozen)
                 tour_settings: TourSettings = TourSettings()) -> Plan:  # noqa: B008 (frozen)
    """Run stages 1-5 on the cloud (n, 3, cloud frame)."""
    p = config.planner
    times: dict[str, float] = {}
    clock = time.perf_counter
    check_camera(config)
    t = clock()
    plane = fit_plane(points_m, config.box, p, np.random.default_rng(PLANE_SEED))
    times["plane"] = clock() - t
    check_gimbal(plane, config)
    t = clock()
    samples = sample_plane(plane, p.voxel_size_m)
    cells = decompose(plane, samples, config.camera, p)
    times["cells"] = clock() - t
    t = clock()
    fmin, fmax = flight_volume(points_m, config)
    start = np.array(p.start_m)
    if not ((start >= fmin) & (start <= fmax)).all():
        raise InputError(f"start_m {list(p.start_m)} is outside the flight volume "
                         f"{fmin.round(2).tolist()} .. {fmax.round(2).tolist()}")
    inlier_lo, inlier_hi = bounds_m(points_m[plane.inlier_index])
    region_lo, region_hi = candidate_region(plane, cells, config)
    surround = occlusion_surround(plane, samples, p.voxel_size_m, p.ransac_distance_m)
    # the exact index's KD-tree is built without the GIL: on a second core, beside the
    # grid (the two read the cloud only; same inputs, same results as one after the other)
    with ThreadPoolExecutor(max_workers=1) as pool:
        future = pool.submit(clearance_index, points_m, region_lo, region_hi,
                             grid_reach_m(p.voxel_size_m, p.clearance_m))
        grid = build_grid(points_m, plane.inlier_index, p.voxel_size_m, p.clearance_m, fmin,
                          fmax, inlier_lo, inlier_hi, np.minimum(region_lo, inlier_lo),
                          np.maximum(region_hi, inlier_hi), surround)
        exact = future.result()
    start_clear = float(clearance_m(exact, start[None])[0])
    if start_clear < p.clearance_m:
        raise InputError(f"start_m {list(p.start_m)} is inside an obstacle: the nearest "
                         f"point is {start_clear:.3f} m away, closer than clearance_m = "
                         f"{p.clearance_m:g} m")
    times["grid"] = clock() - t
    t = clock()
    hover = hover_margin_m(config)
    result = choose_poses(plane, cells, samples, grid, exact, config.camera, p,
                          max(config.vehicle.settle_position_m,
                              config.vehicle.expected_hover_error_m, hover), lattice, hover)
    times["poses"] = clock() - t
    t = clock()
    nodes = np.vstack([start[None], result.poses.position_m])
    tour = plan_tour(grid, exact, nodes, tour_settings)
    times["tour"] = clock() - t
    t = clock()
    home_yaw = float(math.atan2(-plane.normal[1], -plane.normal[0]))
    names = node_names(result, p.start_m)
    path = build_flight_path(grid, exact, nodes, tour.order, result.poses.yaw_rad, home_yaw,
                             tour.detours, names)
    times["paths"] = clock() - t
    return Plan(config, plane, samples, cells, result, tour, path, grid, exact, fmin, fmax,
                home_yaw, names, times)
