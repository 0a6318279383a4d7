"""The pose constraints P1-P5 (and "the cell lies in the image") as vectorised margins.

Every function takes arrays of camera positions (n, 3), yaws (n,) and pitches (n,), or
(pose, point) pairs, and returns a margin per pose in the constraint's own unit: >= 0
means satisfied, and the value says by how much. ``poses.py`` uses them to choose, and
``verify.py`` calls them again on the finished plan; there is no other notion of valid.

The camera looks along its yaw, pitched up by its pitch (a gimbal on a multirotor: no
roll; pitch 0, the default, is the level camera), image x to the right (always
horizontal), image y up; ``a``, ``b`` are the tangent-plane image coordinates
(x / depth, y / depth), inside the frame when ``|a| <= tan(hfov / 2)`` and
``|b| <= tan(vfov / 2)``. A pitched view's footprint on a plane is a trapezoid: every
constraint below is evaluated on the actual view, not on a square-on footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.clearance import ClearanceIndex, clearance_m
from mission.config import Camera
from planner.cells import PlaneSamples
from planner.grid import Grid, Surround, rays_blocked, region_surround
from planner.plane import Plane

NAMES = {
    "P1": "clearance",
    "P2": "view angle",
    "P3": "resolution",
    "P4": "depth of field",
    "P5": "occlusion",
    "P7": "cell in image",
}
UNITS = {"P1": "m", "P2": "rad", "P3": "m/px", "P4": "m", "P5": "share", "P7": "m"}


@dataclass(frozen=True, slots=True)
class Projection:
    """Pairs (pose, point) seen by the pose's camera: a, b image tangents; depth along
    the optical axis (m); range_m the distance; cos_incidence between ray and normal."""

    a: np.ndarray
    b: np.ndarray
    depth_m: np.ndarray
    range_m: np.ndarray
    cos_incidence: np.ndarray


STEEP_VIEW = 0.5
"""A view whose horizontal part is below this share of its length (steeper than 60 deg
up or down, a ceiling or a floor) keeps the plane's yaw instead of turning toward its
target: the yaw toward a point almost straight above is ill-defined, and images of one
plane keep one orientation (their footprints stay aligned with the plane's u, v)."""


def yaw_facing(positions_m: np.ndarray, targets_m: np.ndarray) -> np.ndarray:
    """(n,) yaw (rad, CCW from +x) of a horizontal view from each position to its target."""
    d = np.asarray(targets_m) - np.asarray(positions_m)
    return np.arctan2(d[:, 1], d[:, 0])


def plane_yaw(plane: Plane) -> float:
    """The yaw whose image x axis (right) runs along the plane's u (rad)."""
    return float(math.atan2(plane.u[0], -plane.u[1]))


def wanted_pitch(positions_m: np.ndarray, targets_m: np.ndarray,
                 yaw_rad: np.ndarray) -> np.ndarray:
    """(n,) pitch (rad, positive up) that points the optical axis, at ``yaw_rad``, at
    each target (within the vertical plane of the yaw)."""
    d = np.asarray(targets_m) - np.asarray(positions_m)
    ahead = np.cos(yaw_rad) * d[:, 0] + np.sin(yaw_rad) * d[:, 1]
    return np.arctan2(d[:, 2], ahead)


def aim(positions_m: np.ndarray, targets_m: np.ndarray, plane: Plane,
        camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(yaw, pitch, wanted pitch) (n,) each, rad: the camera at each position pointed at
    its target as far as the gimbal allows.

    A level camera (``camera.pitches`` false) only turns toward the target (the thesis's
    front-facing camera; pitch 0). With a gimbal the view turns toward the target (or
    keeps ``plane_yaw`` when steeper than ``STEEP_VIEW``) and pitches at it, clipped to
    [gimbal_pitch_min, gimbal_pitch_max]; ``wanted`` is the unclipped pitch, so a
    failure can say which limit stopped it.
    """
    pos, tgt = np.asarray(positions_m), np.asarray(targets_m)
    yaw = yaw_facing(pos, tgt)
    if not camera.pitches:
        return yaw, np.zeros(len(pos)), wanted_pitch(pos, tgt, yaw)
    d = tgt - pos
    steep = np.hypot(d[:, 0], d[:, 1]) < STEEP_VIEW * np.linalg.norm(d, axis=1)
    yaw = np.where(steep, plane_yaw(plane), yaw)
    wanted = wanted_pitch(pos, tgt, yaw)
    return yaw, np.clip(wanted, camera.gimbal_pitch_min_rad, camera.gimbal_pitch_max_rad), \
        wanted


def camera_axes(yaw_rad: np.ndarray, pitch_rad: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) (n, 3) each: the optical axis and the image's x and y axes."""
    yaw = np.asarray(yaw_rad, dtype=float)
    pitch = np.zeros_like(yaw) if pitch_rad is None else np.asarray(pitch_rad, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    forward = np.column_stack([c * cp, s * cp, sp])
    right = np.column_stack([s, -c, np.zeros_like(c)])
    up = np.column_stack([-c * sp, -s * sp, cp])
    return forward, right, up


def project(positions_m: np.ndarray, yaw_rad: np.ndarray, points_m: np.ndarray,
            normal: np.ndarray, pitch_rad: np.ndarray | None = None) -> Projection:
    """Project points (m, 3) into the cameras at positions (m, 3), yaws (m,) and pitches
    (m,) (pairwise; no pitch: level cameras)."""
    d = points_m - positions_m
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    if pitch_rad is None:
        depth = c * d[:, 0] + s * d[:, 1]
        up = d[:, 2]
    else:
        cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
        ahead = c * d[:, 0] + s * d[:, 1]
        depth = cp * ahead + sp * d[:, 2]
        up = cp * d[:, 2] - sp * ahead
    right = s * d[:, 0] - c * d[:, 1]
    safe = np.where(depth > 1e-9, depth, np.nan)
    rng = np.linalg.norm(d, axis=1)
    cos_inc = np.abs(d @ normal) / np.maximum(rng, 1e-12)
    return Projection(right / safe, up / safe, depth, rng, cos_inc)


def in_frame(proj: Projection, camera: Camera) -> np.ndarray:
    """(m,) bool: the pair's point is inside the image (in front of the camera)."""
    th, tv = math.tan(camera.hfov_rad / 2), math.tan(camera.vfov_rad / 2)
    with np.errstate(invalid="ignore"):
        return (proj.depth_m > 0) & (np.abs(proj.a) <= th) & (np.abs(proj.b) <= tv)


def gsd_m(proj: Projection, camera: Camera) -> np.ndarray:
    """(m,) ground sample distance at each pair's point (m per pixel), conservative.

    A pixel subtends ``pitch / f`` rad at most (at the image centre); at range r it
    covers ``r * pitch / f`` across the ray, stretched by ``1 / cos(incidence)`` on the
    surface. The true value off-axis is smaller, never larger.
    """
    return (proj.range_m * camera.pixel_pitch_m / camera.focal_length_m
            / np.maximum(proj.cos_incidence, 1e-9))


def reduce_min(values: np.ndarray, owner: np.ndarray, n: int) -> np.ndarray:
    """(n,) smallest value per owner (inf where an owner has none)."""
    out = np.full(n, np.inf)
    np.minimum.at(out, owner, values)
    return out


def reduce_max(values: np.ndarray, owner: np.ndarray, n: int) -> np.ndarray:
    """(n,) largest value per owner (-inf where an owner has none)."""
    out = np.full(n, -np.inf)
    np.maximum.at(out, owner, values)
    return out


def p1_clearance_margin(index: ClearanceIndex, grid: Grid, positions_m: np.ndarray,
                        epsilon_m: float) -> np.ndarray:
    """(n,) m: clearance less epsilon, and no more than the depth inside the flight volume
    (outside it the margin is minus the distance to it)."""
    p = np.asarray(positions_m).reshape(-1, 3)
    inside = np.minimum(p - grid.flight_min_m, grid.flight_max_m - p).min(axis=1)
    return np.minimum(clearance_m(index, p) - epsilon_m, inside)


def p2_view_angle_margin(positions_m: np.ndarray, centres_m: np.ndarray, normal: np.ndarray,
                         max_angle_rad: float, yaw_rad: np.ndarray | None = None,
                         pitch_rad: np.ndarray | None = None) -> np.ndarray:
    """(n,) rad: the allowed angle less the larger of two angles to the plane normal:
    the ray from the cell centre to the camera (the thesis's view angle) and, when the
    pitch is given, the optical axis (reversed). A camera aimed at the centre has both
    equal; a gimbal stopped at its limit, or a level camera, looks past the centre."""
    d = np.asarray(positions_m) - np.asarray(centres_m)
    cos = (d @ normal) / np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    if pitch_rad is not None:
        forward = camera_axes(yaw_rad, pitch_rad)[0]
        axis = np.arccos(np.clip(-(forward @ normal), -1.0, 1.0))
        angle = np.maximum(angle, axis)
    return max_angle_rad - angle


def p3_resolution_margin(proj: Projection, owner: np.ndarray, n: int, camera: Camera,
                         max_gsd_m: float) -> np.ndarray:
    """(n,) m/px: the coarsest allowed GSD less the worst GSD over each pose's points."""
    return max_gsd_m - reduce_max(gsd_m(proj, camera), owner, n)


def p4_focus_margin(proj: Projection, owner: np.ndarray, n: int,
                    camera: Camera) -> np.ndarray:
    """(n,) m: how far inside the depth of field the worst point of each pose lies."""
    near, far = camera.depth_of_field_m()
    return reduce_min(np.minimum(proj.depth_m - near, far - proj.depth_m), owner, n)


@dataclass(frozen=True, slots=True)
class OcclusionSettings:
    """What counts as an obstacle on a view ray (P5)."""

    point_radius_m: float = 0.015
    """A ray passing closer than this to an obstacle point is blocked: about the range
    noise of a scan (a surface is a band of points this thick)."""
    surface_skip: float = 3.0
    """The last ``surface_skip * ransac_distance_m`` of a ray is not tested: the plane's
    own noisy points (outliers of the RANSAC fit) sit there."""
    max_hidden_share: float = 0.0
    """Share of a view's samples that may test as hidden."""
    standing_share: float = 0.15
    """A voxel whose obstacle points spread (std) along the plane normal by at least this
    share of the voxel edge stands on the plane (a reveal, a frame's side: points spread
    uniformly over a voxel give 0.29) rather than facing the camera (a noisy surface
    across the view: the noise, about 0.08 of a 0.2 m voxel)."""


def occlusion_surround(plane: Plane, samples: PlaneSamples, voxel_m: float, band_m: float,
                       settings: OcclusionSettings = OcclusionSettings()) -> Surround:
    """The region's outline for the ray tests: ``band_m`` the scan's noise band (the
    RANSAC inlier distance), the inliers' spacing from the plane raster ``samples``."""
    spacing = samples.pixel_m / math.sqrt(max(float(np.median(samples.count)), 1.0))
    return region_surround(plane.origin_m, plane.u, plane.v, plane.normal, plane.uv_m,
                           spacing, band_m, settings.point_radius_m,
                           settings.standing_share * voxel_m)


def occlusion_skip_m(plane_tolerance_m: float,
                     settings: OcclusionSettings = OcclusionSettings()) -> float:
    """How close to its target a view ray is not tested."""
    return settings.surface_skip * plane_tolerance_m


def p5_occlusion_margin(grid: Grid, positions_m: np.ndarray, points_m: np.ndarray,
                        owner: np.ndarray, n: int, skip_m: float,
                        settings: OcclusionSettings = OcclusionSettings()) -> np.ndarray:
    """(n,) share: the allowed hidden share less the share of each pose's points hidden
    by an obstacle. Pairs (positions_m[owner], points_m) are tested: voxels first, then
    exactly.
    """
    blocked = rays_blocked(grid, positions_m[owner], points_m, skip_m,
                           settings.point_radius_m)
    hidden = np.bincount(owner, weights=blocked.astype(float), minlength=n)
    total = np.maximum(np.bincount(owner, minlength=n), 1)
    return settings.max_hidden_share - hidden / total


def p7_axis_margins(positions_m: np.ndarray, yaw_rad: np.ndarray, corners_m: np.ndarray,
                    normal: np.ndarray, camera: Camera,
                    pitch_rad: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """((n,), (n,)) m: how far the cell's rectangle stays inside the image across (image x,
    along the wall) and up (image y), each the least over the cell's corners.

    corners_m (n, 4, 3): each pose's cell corners; the image's footprint is the trapezoid
    a pitched view cuts, so the test is on the corners' image coordinates. A camera
    shift of s along an image axis uses s of that axis's margin; a shift f toward the
    plane uses ``tan(fov / 2) * f`` of each (the footprint shrinks). Negative when a
    corner falls outside the frame or behind the camera.
    """
    n = len(positions_m)
    pos = np.repeat(np.asarray(positions_m), 4, axis=0)
    yaw = np.repeat(np.asarray(yaw_rad), 4)
    pitch = None if pitch_rad is None else np.repeat(np.asarray(pitch_rad), 4)
    proj = project(pos, yaw, corners_m.reshape(-1, 3), normal, pitch)
    th, tv = math.tan(camera.hfov_rad / 2), math.tan(camera.vfov_rad / 2)
    depth = proj.depth_m
    behind = -np.abs(depth) - 1.0
    across, up = ((t - np.abs(c)) * depth for t, c in ((th, proj.a), (tv, proj.b)))
    ok = depth > 0
    across = np.where(np.isfinite(across) & ok, across, behind)
    up = np.where(np.isfinite(up) & ok, up, behind)
    return across.reshape(n, 4).min(axis=1), up.reshape(n, 4).min(axis=1)


def p7_cell_margin(positions_m: np.ndarray, yaw_rad: np.ndarray, corners_m: np.ndarray,
                   normal: np.ndarray, camera: Camera,
                   pitch_rad: np.ndarray | None = None) -> np.ndarray:
    """(n,) m: how far (on the plane, roughly) the cell's rectangle stays inside the image,
    the smaller of the two ``p7_axis_margins``."""
    return np.minimum(*p7_axis_margins(positions_m, yaw_rad, corners_m, normal, camera,
                                       pitch_rad))


def capture_tolerance_m(p7_margin_m: np.ndarray, p1_margin_m: np.ndarray,
                        step_m: float) -> np.ndarray:
    """(n,) m: how far the vehicle may hover off a pose before its photograph breaks the
    plan, the smaller of the P7 margin (a shift along the plane moves the image by as
    much) and the clearance it may spend (P1's margin plus the path sampling step it was
    proved with: what is left beyond ``clearance_m``)."""
    return np.minimum(p7_margin_m, np.asarray(p1_margin_m) + step_m)


def capture_axis_margins_m(across_m: np.ndarray, up_m: np.ndarray, margins: dict,
                           distance_m: np.ndarray, step_m: float, max_gsd_m: float,
                           camera: Camera) -> np.ndarray:
    """(n, 4) m per pose: the margins of mission/margins.py ``CaptureMargins`` (along,
    up, depth, clear). ``across_m``, ``up_m``: ``p7_axis_margins``; ``margins``: the
    pose's P1, P3, P4. Depth, either way along the optical axis: toward the plane the
    footprint shrinks (``tan(fov / 2)`` of each image margin per metre), away the GSD
    grows as the distance (P3's margin over the worst GSD, times the distance) and
    either way the depth of field's margin (P4) is spent."""
    th, tv = math.tan(camera.hfov_rad / 2), math.tan(camera.vfov_rad / 2)
    p3 = np.asarray(margins["P3"])
    worst_gsd = np.maximum(max_gsd_m - p3, 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.minimum.reduce([np.asarray(across_m) / th, np.asarray(up_m) / tv,
                                   np.asarray(margins["P4"]),
                                   np.asarray(distance_m) * p3 / worst_gsd])
    clear = np.asarray(margins["P1"]) + step_m
    return np.stack([across_m, up_m, depth, clear], axis=1)


def capture_radius_m(axis_margins_m: np.ndarray) -> np.ndarray:
    """(n,) m per pose: the largest error within its per-axis margins (n, 4) (along, up,
    depth, clear: ``capture_axis_margins_m``) in every direction, mission/margins.py
    ``CaptureMargins.radius_m`` over arrays: the least of the clearance and the distances
    to the lines along / a + depth / b = 1 (a shift along an image axis and toward the
    wall together). The planner keeps its hover margin on this measure, the one
    check-mission and plan-mission warn by (``mission.checks.hover_risks``); the scalar
    ``capture_tolerance_m`` is larger by the depth's share (about 2 % on the demo).

    A candidate whose margin is <= 0 (it already breaks it) gets the smaller margin of
    the pair, so broken candidates rank below every other and by how much they break.
    """
    along, up, depth, clear = np.asarray(axis_margins_m, dtype=float).reshape(-1, 4).T
    return np.minimum.reduce([clear, _plane_distance_m(along, depth),
                              _plane_distance_m(up, depth)])


def _plane_distance_m(a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
    """(n,) distance from the origin to the line x / a + y / b = 1 where both are > 0,
    else the smaller of the two (<= 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = 1.0 / np.hypot(1.0 / a_m, 1.0 / b_m)
    return np.where((a_m > 0) & (b_m > 0), distance, np.minimum(a_m, b_m))
