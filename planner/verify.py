"""Stage 7: re-check a finished plan against the cloud, independently of how it was made.

Only the cloud, the config and the path (capture poses and waypoints) go in; the views
(the rectangle each image was meant to hold) are optional. The plane, the grid and the
clearance index are rebuilt here, and the constraint functions of ``constraints.py``
are applied to what the path actually does:

* P1 for every capture pose, and for every straight segment of the path (exact KD-tree
  distances, sampled, less half the sampling step), inside the flight volume;
* P2-P5 (and "the view lies in the image" when views are given) per image;
* P6 and P8 on the *actual* image footprints on the plane (the quadrilateral each
  image's corner rays cut from the plane, shrunk to the rectangle inside it), not on
  the nominal footprint at the working distance the cells were cut for;
* P7 as coverage: the share of plane-of-interest points that at least one image sees
  inside its frame, unoccluded, at the required resolution and in focus.

There is one function per check (``check_segments``, ``check_flight_volume``,
``check_images``, ``check_overlap``, ``check_coverage``); each unmet constraint is a
``Failure`` record (constraint, subject, index, row, margin, unit), so ``check-mission``
maps it to a path row without parsing text.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from mission.clearance import (
    ClearanceIndex,
    bounds_m,
    clearance_index,
    in_box,
    segment_clearance_m,
)
from mission.config import MissionConfig
from planner import constraints as C
from planner.cells import PlaneSamples, members_of, sample_plane
from planner.grid import Grid, build_grid, default_flight_volume, rays_blocked
from planner.plane import Plane, box_bounds_m, fit_plane

NAMES = {**C.NAMES, "P6": "overlap", "P8": "image groups", "coverage": "coverage",
         "volume": "flight volume"}
"""What each constraint of a ``Failure`` is called (P1-P5, P7 per image as in
``constraints.py``; P6, P8 and coverage on the actual footprints; the flight volume)."""
UNITS = {**C.UNITS, "P6": "share", "P8": "groups", "coverage": "share", "volume": "m"}
"""The unit of each constraint's margin."""

Subject = Literal["image", "segment", "row", "plan"]


@dataclass(frozen=True, slots=True)
class Failure:
    """One unmet constraint, as a value callers can act on (no text to parse back).

    ``index`` counts within ``subject``: images in capture order, segment i joins rows i
    and i + 1, rows of the path; None for the plan as a whole. ``row`` is the path row it
    concerns (an image's capture row, a segment's end row), None for the plan.
    ``margin`` (< 0) says by how much it is missed, in ``unit``.
    """

    constraint: str
    subject: Subject
    index: int | None
    row: int | None
    margin: float
    unit: str
    note: str = ""
    """The numbers as a reader wants them, e.g. "0.312 m < 0.5 m"."""

    def __str__(self) -> str:
        where = "plan" if self.index is None else f"{self.subject} {self.index}"
        note = f" ({self.note})" if self.note else ""
        return (f"{where}: {self.constraint} {NAMES[self.constraint]} margin "
                f"{self.margin:.4g} {self.unit}{note}")


@dataclass(frozen=True, slots=True)
class VerifySettings:
    """How thoroughly coverage is measured."""

    coverage_points: int = 30_000
    """Plane points (a seeded random subsample of the inliers) coverage is measured on;
    all of them when the plane has fewer, or when the verdict is within the sample's
    error (about +-0.05 % at 99.9 % confidence for a coverage near 99.95 %)."""
    confidence_z: float = 3.29
    """Normal quantile of the stated sampling error (3.29: 99.9 % two-sided)."""
    seed: int = 0
    """Seed of that subsample and of the plane fit."""
    required_coverage: float = 0.995
    """Share of plane points that must be covered."""
    tolerance: float = 1e-9
    """Margins above minus this count as met."""


@dataclass(frozen=True, slots=True)
class Verification:
    """What the check found. ``failures`` is empty when the plan passes."""

    pose_margins: dict[str, np.ndarray]
    segment_clearance_m: np.ndarray
    overlap_ok: np.ndarray
    components: int
    coverage: float
    """Share of plane points seen, every point ray-tested (the region's edge included)."""
    covered_points: int
    total_points: int
    footprints_uv_m: np.ndarray
    failures: tuple[Failure, ...] = field(default_factory=tuple)
    coverage_error: float = 0.0
    """Sampling error of ``coverage``: half-width of its Wilson interval at
    ``VerifySettings.confidence_z`` (0 when every plane point was tested)."""

    @property
    def passed(self) -> bool:
        """True when nothing failed."""
        return not self.failures


def footprint_corners(plane: Plane, positions_m: np.ndarray, yaw_rad: np.ndarray,
                      hfov_rad: float, vfov_rad: float,
                      pitch_rad: np.ndarray | None = None) -> np.ndarray:
    """(k, 4, 2) where each image's corner rays (bottom left, bottom right, top right, top
    left) meet the plane, in plane coordinates (NaN for a ray missing it): the actual,
    for a pitched view trapezoidal, footprint."""
    th, tv = math.tan(hfov_rad / 2), math.tan(vfov_rad / 2)
    forward, right, up = C.camera_axes(yaw_rad, pitch_rad)
    out = np.full((len(positions_m), 4, 2), np.nan)
    for i, (a, b) in enumerate(((-th, -tv), (th, -tv), (th, tv), (-th, tv))):
        ray = forward + a * right + b * up
        denom = ray @ plane.normal
        t = ((plane.origin_m - positions_m) @ plane.normal) / np.where(
            np.abs(denom) > 1e-12, denom, np.nan)
        t = np.where(t > 0, t, np.nan)
        out[:, i] = plane.to_plane(positions_m + t[:, None] * ray)[:, :2]
    return out


def image_footprints(plane: Plane, positions_m: np.ndarray, yaw_rad: np.ndarray,
                     hfov_rad: float, vfov_rad: float,
                     pitch_rad: np.ndarray | None = None) -> np.ndarray:
    """(k, 4) the rectangle (u_lo, v_lo, u_hi, v_hi) inside each image's footprint on the
    plane (inf-free only when every corner ray meets the plane in front of the camera).

    The image's x axis runs along +-u and its y axis along +-v (a wall seen from its free
    side, or a ceiling/floor at the plane's yaw); a pitched view's trapezoid gives the
    rectangle between its narrower sides.
    """
    corners = footprint_corners(plane, positions_m, yaw_rad, hfov_rad, vfov_rad, pitch_rad)
    bl, br, tr, tl = (corners[:, i] for i in range(4))
    out = np.full((len(positions_m), 4), np.nan)
    for axis, sides in ((0, ((bl, tl), (br, tr))), (1, ((bl, br), (tl, tr)))):
        edges = np.stack([np.stack([p[:, axis], q[:, axis]], axis=1) for p, q in sides],
                         axis=1)  # (k, side, corner): the two sides across this axis
        out[:, axis] = np.min(np.max(edges, axis=2), axis=1)
        out[:, axis + 2] = np.max(np.min(edges, axis=2), axis=1)
    return out


def overlap_graph(footprints: np.ndarray, overlap_x: float,
                  overlap_y: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, k) bool: images i, j overlap by at least the ratios along u and v (of the
    smaller image), and (k, k) the pair's margin: the smaller of (ratio - required) along
    u and v (share; NaN for an image without a footprint)."""
    lo_u, lo_v, hi_u, hi_v = (footprints[:, i] for i in range(4))
    w = hi_u - lo_u
    h = hi_v - lo_v
    inter_u = np.minimum(hi_u[:, None], hi_u[None]) - np.maximum(lo_u[:, None], lo_u[None])
    inter_v = np.minimum(hi_v[:, None], hi_v[None]) - np.maximum(lo_v[:, None], lo_v[None])
    ru = inter_u / np.minimum(w[:, None], w[None])
    rv = inter_v / np.minimum(h[:, None], h[None])
    link = (ru >= overlap_x) & (rv >= overlap_y)
    np.fill_diagonal(link, False)
    return np.nan_to_num(link, nan=False).astype(bool), np.minimum(ru - overlap_x,
                                                                   rv - overlap_y)


@dataclass(frozen=True, slots=True)
class _Context:
    """What every check needs: the rebuilt plane, grid and clearance index, and the images."""

    config: MissionConfig
    plane: Plane
    samples: PlaneSamples
    grid: Grid
    index: ClearanceIndex
    inliers: np.ndarray
    positions_m: np.ndarray
    """(k, 3) capture positions, in capture order."""
    yaw_rad: np.ndarray
    capture_rows: np.ndarray
    """(k,) the path row of each image."""
    tolerance: float
    pitch_rad: np.ndarray
    """(k,) camera pitch of each image."""


def _context(points_m: np.ndarray, config: MissionConfig, waypoints_m: np.ndarray,
             capture: np.ndarray, yaw_rad: np.ndarray, settings: VerifySettings,
             pitch_rad: np.ndarray | None = None) -> _Context:
    """Rebuild plane, grid and clearance index from the cloud alone (not the planner's).

    Only the points near the path and the box can matter (clearance within
    ``clearance_m + voxel`` of a waypoint, occluders between a camera and the plane, the
    plane's own points), so the cloud is cropped once to the path's and the box's bounds
    plus ``clearance_m`` and two voxels; the plane fit sees the same box points in the
    same order, hence the same plane. The flight volume comes from the whole cloud."""
    p = config.planner
    if p.flight_volume_min_m is not None:
        fmin, fmax = np.array(p.flight_volume_min_m), np.array(p.flight_volume_max_m)
    else:
        fmin, fmax = default_flight_volume(points_m, p.clearance_m)
    box_lo, box_hi = box_bounds_m(config.box)
    margin = p.clearance_m + 2 * p.voxel_size_m
    crop_lo = np.minimum(waypoints_m.min(axis=0), box_lo) - margin
    crop_hi = np.maximum(waypoints_m.max(axis=0), box_hi) + margin
    # an index gather: twice as fast as a boolean mask on the column-major cloud
    points_m = points_m[np.flatnonzero(in_box(points_m, crop_lo, crop_hi))]
    plane = fit_plane(points_m, config.box, p, np.random.default_rng(settings.seed))
    inliers = points_m[plane.inlier_index]
    inlier_lo, inlier_hi = bounds_m(inliers)
    cameras = waypoints_m[capture] if capture.any() else waypoints_m
    samples = sample_plane(plane, p.voxel_size_m)
    surround = C.occlusion_surround(plane, samples, p.voxel_size_m, p.ransac_distance_m)
    grid = build_grid(points_m, plane.inlier_index, p.voxel_size_m, p.clearance_m, fmin, fmax,
                      inlier_lo, inlier_hi, np.minimum(cameras.min(axis=0), inlier_lo),
                      np.maximum(cameras.max(axis=0), inlier_hi), surround, free_space=False)
    reach = p.clearance_m + grid.voxel_m
    index = clearance_index(points_m, waypoints_m.min(axis=0), waypoints_m.max(axis=0), reach)
    return _Context(config, plane, samples, grid, index, inliers, waypoints_m[capture],
                    yaw_rad[capture], np.flatnonzero(capture), settings.tolerance,
                    (np.zeros(len(waypoints_m)) if pitch_rad is None
                     else np.asarray(pitch_rad, dtype=float))[capture])


def check_segments(ctx: _Context, waypoints_m: np.ndarray) -> tuple[np.ndarray, list[Failure]]:
    """P1 along every straight segment: (w - 1,) clearance (m, sampled, less half the
    step) and a failure per segment closer than ``clearance_m``."""
    limit = ctx.config.planner.clearance_m
    seg = segment_clearance_m(ctx.index, waypoints_m[:-1], waypoints_m[1:], ctx.grid.step_m)
    failures = [Failure("P1", "segment", int(i), int(i) + 1, float(seg[i] - limit), "m",
                        f"{seg[i]:.3f} m < {limit:g} m")
                for i in np.flatnonzero(seg < limit - ctx.tolerance)]
    return seg, failures


def check_flight_volume(ctx: _Context, waypoints_m: np.ndarray) -> list[Failure]:
    """Every row inside the flight volume; the margin is the depth inside it (m, < 0
    outside)."""
    g = ctx.grid
    depth = np.minimum(waypoints_m - g.flight_min_m, g.flight_max_m - waypoints_m).min(axis=1)
    return [Failure("volume", "row", int(i), int(i), float(depth[i]), "m",
                    "outside the flight volume")
            for i in np.flatnonzero(~g.in_flight_volume(waypoints_m))]


def _unoccluded_owner(ctx: _Context, radius: np.ndarray) -> np.ndarray:
    """(n,) per plane sample the most central image (``radius`` (k, n), inf out of
    frame) whose ray to it is clear, -1 where none is: round by round, each open
    sample's next most central image."""
    k, n = radius.shape
    owner = np.full(n, -1)
    if k == 0:
        return owner
    order = np.argsort(radius, axis=0)
    framed = np.isfinite(np.take_along_axis(radius, order, axis=0))
    world = ctx.plane.to_world(ctx.samples.uv_m)
    skip = C.occlusion_skip_m(ctx.config.planner.ransac_distance_m)
    for rank in range(k):
        todo = np.flatnonzero((owner < 0) & framed[rank])
        if len(todo) == 0:
            break
        image = order[rank, todo]
        blocked = rays_blocked(ctx.grid, ctx.positions_m[image], world[todo], skip,
                               C.OcclusionSettings().point_radius_m)
        owner[todo[~blocked]] = image[~blocked]
    return owner


def _central_views(ctx: _Context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Without the planner's views: each image answers for the plane samples it sees most
    centrally and unoccluded (the planner's cells, reconstructed from the images alone);
    a sample no image in whose frame it lies can see goes to the most central one, whose
    P5 then fails. Returns the CSR (ptr, members) of samples per image and where each
    optical axis meets the plane."""
    cam, plane, samples = ctx.config.camera, ctx.plane, ctx.samples
    pos, yaw, k = ctx.positions_m, ctx.yaw_rad, len(ctx.positions_m)
    n = len(samples.uv_m)
    pair = C.project(np.repeat(pos, n, 0), np.repeat(yaw, n),
                     np.tile(plane.to_world(samples.uv_m), (k, 1)), plane.normal,
                     np.repeat(ctx.pitch_rad, n))
    th, tv = math.tan(cam.hfov_rad / 2), math.tan(cam.vfov_rad / 2)
    with np.errstate(invalid="ignore"):
        radius = np.maximum(np.abs(pair.a) / th, np.abs(pair.b) / tv)
    radius = np.where(C.in_frame(pair, cam), radius, np.inf).reshape(k, -1)
    best = np.argmin(radius, axis=0) if k else np.zeros(0, dtype=np.int64)
    seen = np.isfinite(radius.min(axis=0)) if k else np.zeros(0, dtype=bool)
    owner = _unoccluded_owner(ctx, radius)
    owner = np.where((owner < 0) & seen, best, owner)
    lists = [np.flatnonzero(owner == j) for j in range(k)]
    ptr = np.concatenate([[0], np.cumsum([len(m) for m in lists])]).astype(np.int64)
    members = np.concatenate(lists) if lists else np.zeros(0, np.int64)
    # P2 about where the optical axis meets the plane (the image's own centre)
    forward = C.camera_axes(yaw, ctx.pitch_rad)[0]
    along = ((plane.origin_m - pos) @ plane.normal) / np.where(
        np.abs(forward @ plane.normal) > 1e-12, forward @ plane.normal, np.nan)
    along = np.where(along > 0, along, np.nan)  # looking away: no centre, P2 fails
    return ptr, members, plane.to_plane(pos + along[:, None] * forward)[:, :2]


def check_images(ctx: _Context, views: tuple[np.ndarray, np.ndarray] | None
                 ) -> tuple[dict[str, np.ndarray], list[Failure]]:
    """P1-P5 per image (and P7 "the view lies in the image" when the views are given):
    the margins (k,) per constraint and a failure per unmet one."""
    p, cam, plane = ctx.config.planner, ctx.config.camera, ctx.plane
    pos, yaw, k = ctx.positions_m, ctx.yaw_rad, len(ctx.positions_m)
    pitch = ctx.pitch_rad
    margins: dict[str, np.ndarray] = {}
    margins["P1"] = C.p1_clearance_margin(ctx.index, ctx.grid, pos, p.clearance_m)
    if views is not None:
        centre_uv, half = views
        ptr, members = members_of(ctx.samples, centre_uv, half)
    else:
        ptr, members, centre_uv = _central_views(ctx)
        half = None
    owner = np.repeat(np.arange(k), np.diff(ptr))
    world = plane.to_world(ctx.samples.uv_m)
    margins["P2"] = C.p2_view_angle_margin(pos, plane.to_world(centre_uv), plane.normal,
                                           p.max_view_angle_rad, yaw, pitch)
    proj = C.project(pos[owner], yaw[owner], world[members], plane.normal, pitch[owner])
    margins["P3"] = C.p3_resolution_margin(proj, owner, k, cam, p.max_gsd_m)
    margins["P4"] = C.p4_focus_margin(proj, owner, k, cam)
    margins["P5"] = C.p5_occlusion_margin(ctx.grid, pos, world[members], owner, k,
                                          C.occlusion_skip_m(p.ransac_distance_m))
    if half is not None:
        from planner.poses import cell_corners  # the same rectangle corners as the planner
        margins["P7"] = C.p7_cell_margin(pos, yaw, cell_corners(plane, centre_uv, half),
                                         plane.normal, cam, pitch)
    failures = [Failure(name, "image", int(i), int(ctx.capture_rows[i]), float(values[i]),
                        UNITS[name])
                for name, values in margins.items()
                for i in np.flatnonzero(~(values >= -ctx.tolerance))]
    return margins, failures


def check_overlap(ctx: _Context) -> tuple[np.ndarray, np.ndarray, int, list[Failure]]:
    """P6 and P8 on the actual footprints: (k, 4) footprints, (k,) bool "another image
    overlaps it by the required ratios", the number of connected image groups, failures."""
    p, cam = ctx.config.planner, ctx.config.camera
    k = len(ctx.positions_m)
    foot = image_footprints(ctx.plane, ctx.positions_m, ctx.yaw_rad, cam.hfov_rad, cam.vfov_rad,
                            ctx.pitch_rad)
    link, pair_margin = overlap_graph(foot, p.overlap_x, p.overlap_y)
    overlap_ok = link.any(axis=1) if k > 1 else np.ones(k, dtype=bool)
    np.fill_diagonal(pair_margin, -np.inf)
    best = np.nan_to_num(pair_margin, nan=-np.inf).max(axis=1) if k > 1 else np.zeros(k)
    failures = [Failure("P6", "image", int(i), int(ctx.capture_rows[i]), float(best[i]),
                        UNITS["P6"], f"no other image overlaps it by {p.overlap_x:g} x "
                        f"{p.overlap_y:g}")
                for i in np.flatnonzero(~overlap_ok)]
    components = int(connected_components(csr_matrix(link), directed=False)[0]) if k else 0
    if components > 1:
        failures.append(Failure("P8", "plan", None, None, float(1 - components), UNITS["P8"],
                                f"the images form {components} unconnected groups"))
    return foot, overlap_ok, components, failures


def sampling_error(covered: int, tested: int, population: int, z: float) -> float:
    """Half-width of the Wilson score interval of the share ``covered / tested`` of a
    simple random sample of ``population`` points (finite-population corrected; 0 when
    the sample is the population). Unlike the normal interval it stays honest near 100 %.

    >>> round(sampling_error(59_970, 60_000, 800_000, 3.29), 5)
    0.00038
    >>> sampling_error(10, 10, 10, 3.29)
    0.0
    """
    if tested == 0 or tested >= population:
        return 0.0
    p = covered / tested
    n = tested / ((population - tested) / max(population - 1, 1))  # effective size
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    return float(max(abs(centre + half - p), abs(p - (centre - half))))


def check_coverage(ctx: _Context, settings: VerifySettings
                   ) -> tuple[float, int, int, list[Failure]]:
    """P7 as coverage: the share of (a seeded subsample of) the plane's points some image
    sees; returns (coverage, covered, tested, failures).

    The pass rule is on the sampled share; when ``required_coverage`` lies within the
    sample's error (``sampling_error`` at ``confidence_z``) the remaining points are
    tested too, so a borderline verdict is exact and any other is right at that
    confidence."""
    total = len(ctx.inliers)
    rng = np.random.default_rng(settings.seed)
    pick = rng.choice(total, size=min(total, settings.coverage_points), replace=False)

    def seen(index: np.ndarray) -> np.ndarray:
        return _covered(ctx.inliers[index], ctx.plane, ctx.positions_m, ctx.yaw_rad,
                        ctx.grid, ctx.config, ctx.pitch_rad)

    covered = seen(pick)
    error = sampling_error(int(covered.sum()), len(covered), total, settings.confidence_z)
    if len(pick) < total and abs(covered.mean() - settings.required_coverage) <= error:
        covered = np.concatenate([covered, seen(np.setdiff1d(np.arange(total), pick))])
    coverage = float(covered.mean()) if len(covered) else 0.0
    failures = []
    if coverage < settings.required_coverage:
        failures.append(Failure("coverage", "plan", None, None,
                                coverage - settings.required_coverage, UNITS["coverage"],
                                f"{coverage:.2%} < {settings.required_coverage:.1%}"))
    return coverage, int(covered.sum()), len(covered), failures


def verify_plan(points_m: np.ndarray, config: MissionConfig, waypoints_m: np.ndarray,
                capture: np.ndarray, yaw_rad: np.ndarray,
                views: tuple[np.ndarray, np.ndarray] | None = None,
                settings: VerifySettings = VerifySettings(),
                pitch_rad: np.ndarray | None = None) -> Verification:
    """Check the path (waypoints (w, 3), capture (w,) bool, yaw (w,), pitch (w,), none
    meaning level) against the cloud.

    ``views`` = (centre_uv (k, 2), half (k, 2)) per capture, in capture order, if known;
    without them each image's view is the set of plane samples it sees most centrally.
    """
    ctx = _context(points_m, config, waypoints_m, capture, yaw_rad, settings, pitch_rad)
    seg, seg_failures = check_segments(ctx, waypoints_m)
    volume_failures = check_flight_volume(ctx, waypoints_m)
    margins, image_failures = check_images(ctx, views)
    foot, overlap_ok, components, overlap_failures = check_overlap(ctx)
    coverage, covered, tested, coverage_failures = check_coverage(ctx, settings)
    failures = (seg_failures + volume_failures + image_failures + overlap_failures
                + coverage_failures)
    error = sampling_error(covered, tested, len(ctx.inliers), settings.confidence_z)
    return Verification(margins, seg, overlap_ok, components, coverage, covered, tested, foot,
                        tuple(failures), coverage_error=error)


def _covered(points: np.ndarray, plane: Plane, pos: np.ndarray, yaw: np.ndarray,
             grid: Grid, config: MissionConfig, pitch: np.ndarray) -> np.ndarray:
    """(n,) bool: some image sees the point in frame, sharp, fine enough and unoccluded."""
    p, cam = config.planner, config.camera
    n, k = len(points), len(pos)
    covered = np.zeros(n, dtype=bool)
    if k == 0 or n == 0:
        return covered
    uv = plane.to_plane(points)[:, :2]
    # candidate pairs: the point near the image's centre on the plane (generous), and
    # within the range at which the GSD can still be met (gsd >= range * pitch / f, so
    # no point farther than max_gsd * f / pitch is covered: the window drops none)
    pairs_i, pairs_j = [], []
    order = np.argsort(uv[:, 0])
    su = uv[order, 0]
    th, tv = math.tan(cam.hfov_rad / 2), math.tan(cam.vfov_rad / 2)
    reach = np.linalg.norm(pos - plane.to_world(plane.to_plane(pos)[:, :2]), axis=1)
    centre = plane.to_plane(pos)[:, :2]
    gsd_range = p.max_gsd_m * cam.focal_length_m / cam.pixel_pitch_m
    near, far = cam.depth_of_field_m()
    span = np.minimum(2 * reach * max(th, tv) + 1.0, gsd_range)[:, None]
    lo, hi = centre - span, centre + span
    # a pitched image's footprint lies off its camera: the corners' box (1 m generous),
    # within the GSD's range; a corner ray missing the plane keeps that range alone
    quad = footprint_corners(plane, pos, yaw, cam.hfov_rad, cam.vfov_rad, pitch)
    whole = ~np.isfinite(quad).all(axis=(1, 2))
    known = np.isfinite(quad)
    lo = np.where(whole[:, None], centre - gsd_range, np.maximum(
        centre - gsd_range, np.minimum(lo, np.where(known, quad, np.inf).min(axis=1) - 1.0)))
    hi = np.where(whole[:, None], centre + gsd_range, np.minimum(
        centre + gsd_range, np.maximum(hi, np.where(known, quad, -np.inf).max(axis=1) + 1.0)))
    for j in range(k):
        a, b = np.searchsorted(su, [lo[j, 0], hi[j, 0]])
        cand = order[a:b]
        cand = cand[(uv[cand, 1] >= lo[j, 1]) & (uv[cand, 1] <= hi[j, 1])]
        # the image's own tests, one camera at a time (no (pairs, 3) temporaries)
        proj = C.project(np.broadcast_to(pos[j], (len(cand), 3)), np.full(len(cand), yaw[j]),
                         points[cand], plane.normal, np.full(len(cand), pitch[j]))
        good = (C.in_frame(proj, cam) & (C.gsd_m(proj, cam) <= p.max_gsd_m)
                & (proj.depth_m >= near) & (proj.depth_m <= far))
        pairs_i.append(cand[good])
        pairs_j.append(np.full(int(good.sum()), j))
    pi = np.concatenate(pairs_i)
    pj = np.concatenate(pairs_j)
    skip = C.occlusion_skip_m(p.ransac_distance_m)
    settings = C.OcclusionSettings()
    # round by round: each point's next candidate image until one sees it
    order = np.lexsort((pj, pi))
    pi, pj = pi[order], pj[order]
    first = np.searchsorted(pi, np.arange(n))
    last = np.searchsorted(pi, np.arange(n), side="right")
    rank = 0
    while True:
        todo = np.flatnonzero(~covered & (first + rank < last))
        if len(todo) == 0:
            break
        j = pj[first[todo] + rank]
        blocked = rays_blocked(grid, pos[j], points[todo], skip, settings.point_radius_m)
        covered[todo[~blocked]] = True
        rank += 1
    return covered
