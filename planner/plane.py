"""Stage 1: the plane of interest, from the points inside the area-of-interest box.

RANSAC finds the dominant plane among the box's points; a total-least-squares fit
(SVD of the centred inliers) then refines it. Unlike the thesis's ``z = ax + by + c``
this represents a vertical wall, and it minimises the distance *to the plane*, not
along z. The normal is turned to the free side (the side the start position is on).
The plane carries a 2-D frame: ``u`` horizontal along the wall (to the right of a
viewer facing it), ``v`` up the wall, ``normal`` out of it; ``(u, v, normal)`` is
right-handed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.clearance import in_box
from mission.config import OrientedBox, PlannerParams
from mission.errors import InputError


@dataclass(frozen=True, slots=True)
class RansacSettings:
    """How hard RANSAC looks. All hypotheses are scored at once on a subsample."""

    hypotheses: int = 400
    """Random point triplets tried; 400 finds a plane holding >= 20 % of the points
    with probability 1 - (1 - 0.2**3)**400 > 0.96, and >= 30 % with > 0.99998."""
    score_points: int = 3_000
    """Points (a random subsample) each hypothesis is scored on."""
    refinements: int = 3
    """Rounds of (inliers of the current plane -> total-least-squares plane)."""
    vertical_tolerance: float = 0.999
    """|normal . z| above this counts as a horizontal plane: v is then taken along +y."""


@dataclass(frozen=True, slots=True)
class Plane:
    """The plane of interest and its inliers.

    origin_m (3,) a point on the plane (the inliers' centroid); normal (3,) unit, toward
    the free side; u (3,), v (3,) unit in-plane axes; inlier_index (k,) int indices into
    the cloud; uv_m (k, 2) the inliers' plane coordinates; rms_m the inliers' RMS
    distance to the plane; box_count the points inside the box.
    """

    origin_m: np.ndarray
    normal: np.ndarray
    u: np.ndarray
    v: np.ndarray
    inlier_index: np.ndarray
    uv_m: np.ndarray
    rms_m: float
    box_count: int

    def to_world(self, uv_m: np.ndarray, offset_m: np.ndarray | float = 0.0) -> np.ndarray:
        """(n, 3) points at plane coordinates ``uv_m`` (n, 2), ``offset_m`` along the normal."""
        uv = np.asarray(uv_m, dtype=float).reshape(-1, 2)
        off = np.broadcast_to(np.asarray(offset_m, dtype=float), (len(uv),))
        return (self.origin_m + uv[:, :1] * self.u + uv[:, 1:] * self.v
                + off[:, None] * self.normal)

    def to_plane(self, points_m: np.ndarray) -> np.ndarray:
        """(n, 3) -> (n, 3): u, v and signed distance along the normal."""
        d = np.asarray(points_m, dtype=float).reshape(-1, 3) - self.origin_m
        return np.column_stack([d @ self.u, d @ self.v, d @ self.normal])


def box_bounds_m(box: OrientedBox) -> tuple[np.ndarray, np.ndarray]:
    """(3,), (3,) the axis-aligned bounds of the oriented box (turned by yaw)."""
    lo, hi = np.array(box.min_m), np.array(box.max_m)
    centre = (lo + hi) / 2
    half = (hi - lo) / 2
    c, s = abs(math.cos(box.yaw_rad)), abs(math.sin(box.yaw_rad))
    reach = np.array([c * half[0] + s * half[1], s * half[0] + c * half[1], half[2]])
    return centre - reach, centre + reach


def box_mask(points_m: np.ndarray, box: OrientedBox) -> np.ndarray:
    """(n,) bool: which points lie in the oriented box (turned by yaw about its centre).

    The box's axis-aligned bounds are tested first, column by column; only the points
    inside them are turned into the box's frame.
    """
    lo, hi = np.array(box.min_m), np.array(box.max_m)
    centre = (lo + hi) / 2
    half = (hi - lo) / 2
    c, s = np.cos(box.yaw_rad), np.sin(box.yaw_rad)
    mask = in_box(points_m, *box_bounds_m(box))
    index = np.flatnonzero(mask)
    d = points_m[index] - centre
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
    mask[index] = (np.abs(local) <= half).all(axis=1)
    return mask


def _tls(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    return centroid, vt[2]


def _ransac(points: np.ndarray, threshold_m: float, rng: np.random.Generator,
            settings: RansacSettings) -> tuple[np.ndarray, np.ndarray] | None:
    """Best (point, normal) by inlier count on a subsample, all hypotheses at once."""
    n = len(points)
    triplets = points[rng.integers(0, n, size=(settings.hypotheses, 3))]
    normals = np.cross(triplets[:, 1] - triplets[:, 0], triplets[:, 2] - triplets[:, 0])
    length = np.linalg.norm(normals, axis=1)
    good = length > 1e-12
    if not good.any():
        return None
    normals = normals[good] / length[good, None]
    anchors = triplets[good, 0]
    sample = points[rng.integers(0, n, size=min(n, settings.score_points))]
    offsets = np.einsum("hj,hj->h", normals, anchors)
    distance = np.abs(sample @ normals.T - offsets)
    best = int(np.argmax((distance < threshold_m).sum(axis=0)))
    return anchors[best], normals[best]


def fit_plane(points_m: np.ndarray, box: OrientedBox, params: PlannerParams,
              rng: np.random.Generator, settings: RansacSettings = RansacSettings()) -> Plane:
    """Fit the plane of interest to the cloud's points (n, 3) inside ``box``.

    Raises ``InputError`` when the box holds too few points or no plane with at least
    ``params.min_plane_inliers`` inliers.
    """
    inside = np.flatnonzero(box_mask(points_m, box))
    if len(inside) == 0:
        raise InputError(f"no points inside the box (min {list(box.min_m)}, max "
                         f"{list(box.max_m)})")
    if len(inside) < params.min_plane_inliers:
        raise InputError(f"only {len(inside)} points inside the box, fewer than "
                         f"min_plane_inliers = {params.min_plane_inliers}")
    points = points_m[inside]
    found = _ransac(points, params.ransac_distance_m, rng, settings)
    if found is None:
        raise InputError("no plane in the box: its points are all on one line")
    anchor, normal = found
    mask = np.abs((points - anchor) @ normal) < params.ransac_distance_m
    for _ in range(settings.refinements):
        if mask.sum() < 3:
            break
        anchor, normal = _tls(points[mask])
        mask = np.abs((points - anchor) @ normal) < params.ransac_distance_m
    count = int(mask.sum())
    if count < params.min_plane_inliers:
        raise InputError(f"no plane in the box: the best plane has {count} inliers within "
                         f"{params.ransac_distance_m} m, fewer than min_plane_inliers = "
                         f"{params.min_plane_inliers}")
    inliers = points[mask]
    origin = inliers.mean(axis=0)
    if np.dot(normal, np.asarray(params.start_m) - origin) < 0:
        normal = -normal
    up = np.array([0.0, 0.0, 1.0])
    if abs(np.dot(normal, up)) > settings.vertical_tolerance:
        up = np.array([0.0, 1.0, 0.0])
    v = up - np.dot(up, normal) * normal
    v /= np.linalg.norm(v)
    u = np.cross(v, normal)
    d = inliers - origin
    uv = np.column_stack([d @ u, d @ v])
    rms = float(np.sqrt(np.mean((d @ normal) ** 2)))
    index = inside[mask]
    normal = np.array(normal)
    for a in (origin, normal, u, v, index, uv):
        a.setflags(write=False)
    return Plane(origin, normal, u, v, index, uv, rms, len(inside))
