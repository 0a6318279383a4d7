"""The voxel occupancy grid, its distance transform and the fast line-of-sight tests.

One grid at ``voxel_size_m`` covers the flight volume and the plane of interest with a
margin. ``occupied`` marks voxels holding any cloud point; ``occluder`` the same without
the plane's own inliers (what can block a view, P5). The Euclidean distance transform of
``occupied`` gives, for each voxel centre, the distance to the nearest occupied voxel
centre; a point anywhere in a voxel is then at least ``edt - 2 * half_diagonal`` from
every cloud point. ``free`` keeps the voxels where that bound leaves the clearance
epsilon plus half a sampling step, inside the flight volume: any straight segment whose
samples (at ``step_m``) all fall in free voxels keeps epsilon everywhere.

Space the scan never saw is not known to be free. The planner flies only inside the
flight volume (the config's, else the cloud's bounding box less the clearance) and
treats everything inside it that holds no point as air.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mission.clearance import ClearanceIndex, clearance_m


@dataclass(frozen=True, slots=True)
class Grid:
    """A voxel grid over the cloud frame.

    origin_m (3,) the lower corner of voxel (0, 0, 0); voxel_m its edge; occupied,
    occluder, free (nx, ny, nz) bool; edt_m (nx, ny, nz) float32; flight_min_m,
    flight_max_m (3,) the flight volume; clearance_m epsilon; step_m the sampling step
    of segment tests.
    """

    origin_m: np.ndarray
    voxel_m: float
    occupied: np.ndarray
    occluder: np.ndarray
    free: np.ndarray
    edt_m: np.ndarray
    flight_min_m: np.ndarray
    flight_max_m: np.ndarray
    clearance_m: float
    step_m: float
    occluder_keys: np.ndarray
    """(q,) sorted flat voxel index of every occluder point (for exact ray tests)."""
    occluder_points_m: np.ndarray
    """(q, 3) the occluder points in that order."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """(nx, ny, nz) voxels."""
        return self.occupied.shape

    @property
    def half_diagonal_m(self) -> float:
        """Half the voxel diagonal: the farthest a point lies from its voxel centre."""
        return self.voxel_m * math.sqrt(3) / 2

    def index_of(self, points_m: np.ndarray) -> np.ndarray:
        """(n, 3) int voxel indices (may be outside the grid)."""
        return np.floor((np.asarray(points_m) - self.origin_m) / self.voxel_m).astype(np.int64)

    def centre_of(self, index: np.ndarray) -> np.ndarray:
        """(n, 3) voxel centres of (n, 3) indices."""
        return self.origin_m + (np.asarray(index) + 0.5) * self.voxel_m

    def in_grid(self, index: np.ndarray) -> np.ndarray:
        """(n,) bool: the (n, 3) indices lie inside the grid."""
        return ((index >= 0) & (index < np.array(self.shape))).all(axis=-1)

    def lookup(self, array: np.ndarray, points_m: np.ndarray, outside: bool) -> np.ndarray:
        """(n,) values of a (nx, ny, nz) bool ``array`` at points; ``outside`` beyond the grid."""
        index = self.index_of(points_m)
        inside = self.in_grid(index)
        result = np.full(len(index), outside)
        i = index[inside]
        result[inside] = array[i[:, 0], i[:, 1], i[:, 2]]
        return result

    def in_flight_volume(self, points_m: np.ndarray) -> np.ndarray:
        """(n,) bool: the points lie inside the flight volume."""
        p = np.asarray(points_m)
        return ((p >= self.flight_min_m) & (p <= self.flight_max_m)).all(axis=-1)


def default_flight_volume(points_m: np.ndarray, clearance_m: float) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """The cloud's bounding box less the clearance on every side."""
    return points_m.min(axis=0) + clearance_m, points_m.max(axis=0) - clearance_m


def build_grid(points_m: np.ndarray, plane_index: np.ndarray, voxel_m: float,
               clearance_m: float, flight_min_m: np.ndarray, flight_max_m: np.ndarray,
               also_cover_min_m: np.ndarray, also_cover_max_m: np.ndarray) -> Grid:
    """Occupancy, occluders, distance transform and free space.

    points_m (n, 3) the whole cloud; plane_index (k,) the plane's inliers (not
    occluders); the grid covers the flight volume and ``also_cover`` (the plane) with a
    margin that holds every point able to matter for the clearance.
    """
    step = voxel_m / 2
    half_diag = voxel_m * math.sqrt(3) / 2
    reach = clearance_m + 2 * half_diag + step + voxel_m
    lo = np.minimum(flight_min_m, also_cover_min_m) - reach
    hi = np.maximum(flight_max_m, also_cover_max_m) + reach
    shape = tuple(int(s) for s in np.ceil((hi - lo) / voxel_m).astype(int))
    scaled = (points_m - lo) * (1.0 / voxel_m)
    inside = ((scaled >= 0) & (scaled < np.array(shape))).all(axis=1)
    index = scaled.astype(np.int32)
    flat = (index[:, 0] * np.int32(shape[1]) + index[:, 1]) * np.int32(shape[2]) + index[:, 2]
    occupied = np.zeros(int(np.prod(shape)), dtype=bool)
    occupied[flat[inside]] = True
    occluder = np.zeros_like(occupied)
    inside[plane_index] = False
    keys = flat[inside]
    occluder[keys] = True
    order = np.argsort(keys, kind="stable")
    keys = keys[order].astype(np.int64)
    occluder_points = points_m[inside][order]
    occupied = occupied.reshape(shape)
    occluder = occluder.reshape(shape)
    if occupied.any():
        edt = ndimage.distance_transform_edt(~occupied, sampling=voxel_m).astype(np.float32)
    else:
        edt = np.full(shape, np.inf, dtype=np.float32)
    centres = [lo[a] + (np.arange(shape[a]) + 0.5) * voxel_m for a in range(3)]
    in_volume = [(c >= flight_min_m[a]) & (c <= flight_max_m[a]) for a, c in enumerate(centres)]
    volume = in_volume[0][:, None, None] & in_volume[1][None, :, None] & in_volume[2][None, None]
    free = volume & (edt >= clearance_m + 2 * half_diag + step / 2)
    for a in (occupied, occluder, free, edt, keys, occluder_points):
        a.setflags(write=False)
    return Grid(lo, voxel_m, occupied, occluder, free, edt, np.asarray(flight_min_m, float),
                np.asarray(flight_max_m, float), clearance_m, step, keys, occluder_points)


def _samples(a: np.ndarray, b: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples along segments a[i] -> b[i] at a spacing <= step_m, ends included."""
    length = np.linalg.norm(b - a, axis=1)
    pieces = np.maximum(1, np.ceil(length / step_m)).astype(np.int64)
    owner = np.repeat(np.arange(len(a)), pieces + 1)
    first = np.concatenate([[0], np.cumsum(pieces + 1)[:-1]])
    k = np.arange(len(owner)) - np.repeat(first, pieces + 1)
    t = k / np.repeat(pieces, pieces + 1)
    return a[owner] + t[:, None] * (b - a)[owner], owner


def segments_clear(grid: Grid, exact: ClearanceIndex | None, a_m: np.ndarray,
                   b_m: np.ndarray) -> np.ndarray:
    """(m,) bool: each segment a[i] -> b[i] stays in the flight volume and keeps epsilon.

    Samples in free voxels pass on the grid's bound; the others (near obstacles or near
    the ends, which may sit closer to obstacles than the grid's bound allows) are checked
    exactly against ``exact`` when they lie inside its cropped region.
    """
    a = np.asarray(a_m, dtype=float).reshape(-1, 3)
    b = np.asarray(b_m, dtype=float).reshape(-1, 3)
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    samples, owner = _samples(a, b, grid.step_m)
    ok = grid.lookup(grid.free, samples, outside=False)
    doubt = ~ok & grid.in_flight_volume(samples)
    if exact is not None and doubt.any():
        need = grid.clearance_m + grid.step_m / 2
        if exact.reach_m >= need:
            ok[doubt] = clearance_m(exact, samples[doubt]) >= need
    clear = np.ones(len(a), dtype=bool)
    np.logical_and.at(clear, owner, ok)
    return clear


def rays_blocked(grid: Grid, origins_m: np.ndarray, targets_m: np.ndarray,
                 skip_m: float, radius_m: float, chunk: int = 200_000) -> np.ndarray:
    """(m,) bool: an obstacle point lies within ``radius_m`` of the ray origin -> target.

    Rays are first walked through the occluder voxels (at ``step_m``); only rays that
    meet one are tested exactly against the points in the voxels they met. The last
    ``skip_m`` before the target is not tested (the target's own surface and its noise).
    """
    o = np.asarray(origins_m, dtype=float).reshape(-1, 3)
    t = np.asarray(targets_m, dtype=float).reshape(-1, 3)
    blocked = np.zeros(len(o), dtype=bool)
    if len(o) == 0:
        return blocked
    direction = t - o
    length = np.linalg.norm(direction, axis=1)
    usable = np.maximum(length - skip_m, 0.0)
    unit = direction / np.maximum(length, 1e-12)[:, None]
    steps = int(np.ceil(usable.max() / grid.step_m)) + 1
    rows = max(1, chunk // steps)
    ts = np.arange(steps) * grid.step_m
    shape = np.array(grid.shape)
    occl = grid.occluder.ravel()
    for s in range(0, len(o), rows):
        e = min(len(o), s + rows)
        pts = o[s:e, None, :] + ts[None, :, None] * unit[s:e, None, :]
        valid = ts[None, :] <= usable[s:e, None]
        idx = np.floor((pts - grid.origin_m) / grid.voxel_m).astype(np.int64)
        inside = valid & ((idx >= 0) & (idx < shape)).all(axis=2)
        flat = np.where(inside, (idx[..., 0] * shape[1] + idx[..., 1]) * shape[2]
                        + idx[..., 2], 0)
        hit = inside & occl[flat]
        ray, _ = np.nonzero(hit)
        if len(ray) == 0:
            continue
        voxel = flat[hit]
        pair = np.unique(np.column_stack([ray, voxel]), axis=0)
        first = np.searchsorted(grid.occluder_keys, pair[:, 1], side="left")
        last = np.searchsorted(grid.occluder_keys, pair[:, 1], side="right")
        count = last - first
        owner = np.repeat(pair[:, 0], count) + s
        start = np.repeat(first - np.concatenate([[0], np.cumsum(count)[:-1]]), count)
        point = grid.occluder_points_m[start + np.arange(count.sum())]
        rel = point - o[owner]
        along = np.clip(np.einsum("ij,ij->i", rel, unit[owner]), 0.0, usable[owner])
        miss = np.linalg.norm(rel - along[:, None] * unit[owner], axis=1)
        close = miss < radius_m
        blocked[np.unique(owner[close])] = True
    return blocked
